"""Issue 4 done-when on the linear plant: ordering of the presets and the 2dof targets on the circle."""

from __future__ import annotations

import pytest

from cosim.controllers.loading import make_controller
from cosim.control.nominal import NominalPlant

from linear_plant import CircleReference, run_circle

NOMINAL = NominalPlant.canonical()


def _figures(name: str, scenario: str) -> dict[str, float]:
    return run_circle(make_controller(name, 1e-3, NOMINAL), scenario, encoder_resolution_m=1e-6).figures_um()


@pytest.fixture(scope="module", params=["dc_disturbance", "model_error"])
def figures(request):
    return request.param, {name: _figures(name, request.param) for name in ("p", "ccc", "ccc_dob", "2dof")}


def test_mean_contour_error_falls_from_p_to_ccc_to_ccc_dob(figures):
    _, f = figures
    assert f["p"]["contour_mean_um"] > f["ccc"]["contour_mean_um"] > f["ccc_dob"]["contour_mean_um"]


def test_2dof_reaches_the_targets(figures):
    _, f = figures
    two = f["2dof"]
    assert two["contour_mean_um"] <= 2.0
    assert two["contour_mean_um"] * 50 <= f["ccc_dob"]["contour_mean_um"]
    assert two["contour_max_um"] <= 10.0


def test_paper_regime_under_the_load():
    """docs/reference.md: under ccc the load offset dominates; the observer removes it (Table 1 magnitudes)."""
    f = {name: _figures(name, "dc_disturbance") for name in ("ccc", "ccc_dob")}
    assert 3000 < f["ccc"]["tracking_mean_um"] < 8000  # paper 5.2 mm
    assert f["ccc_dob"]["tracking_mean_um"] < 0.7 * f["ccc"]["tracking_mean_um"]  # paper 45 %
    assert 2000 < f["ccc_dob"]["tracking_mean_um"] < 4000  # paper 2.3 mm: the lag F / Kv remains


def test_reference_generator_is_the_canonical_circle():
    ref = CircleReference()
    assert ref.motion_end_s == pytest.approx(0.2 + 0.05 + (2 * 3.141592653589793 * 0.02 - 0.00125) / 0.05)
    from cosim.control.controller import Reference
    r = Reference()
    ref.fill(0.1, r)
    assert (r.x, r.y, r.vx, r.vy, r.tx, r.ty) == (0.02, 0.0, -0.0, 0.0, -0.0, 1.0)
    ref.fill(1.5, r)
    assert (r.x**2 + r.y**2) ** 0.5 == pytest.approx(0.02)
    assert (r.vx**2 + r.vy**2) ** 0.5 == pytest.approx(0.05)
    assert (r.ax**2 + r.ay**2) ** 0.5 == pytest.approx(0.05**2 / 0.02)
    assert r.x * r.vx + r.y * r.vy == pytest.approx(0.0, abs=1e-15)  # CCW tangent
    assert r.x * r.vy - r.y * r.vx > 0

"""The sweep's plot: units on the axes, the controller and scenario in the title, one unstable point does not
wash out the colours (log scale, clipped and marked), failed points marked."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim.studies.sweep import table
from cosim.studies.sweep.table import OFF_SCALE_FACTOR, plot_sweep, swept_label


def _capture(monkeypatch) -> dict:
    import matplotlib.figure

    seen: dict = {}
    real = matplotlib.figure.Figure.savefig

    def keep(self, *args, **kwargs):
        seen["figure"] = self
        return real(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    return seen


def _grid_rows(unstable: bool = True, failed: bool = True) -> list[dict]:
    rows = []
    for a in (0.002, 0.004, 0.008):
        for b in (0.8, 1.0, 1.2, 1.5):
            row = {"index": len(rows), "controller.tau_s": a, "J_scale": b, "status": "completed",
                   "contour_error_mean_mm": 2e-4 * (1 + 50 * a) * b}
            if unstable and (a, b) == (0.002, 1.5):
                row["contour_error_mean_mm"] = 3.0  # a loop gone unstable: 3 mm against ~0.3 µm
            if failed and (a, b) == (0.008, 0.8):
                row.update(status="failed", contour_error_mean_mm=None, error="fmi2Error")
            rows.append(row)
    return rows


def test_swept_names_carry_their_units():
    assert swept_label("feed") == "feed [m/s]"
    assert swept_label("controller.tau_s") == "controller.tau_s [s]"
    assert swept_label("plant.J_x") == "plant.J_x [kg m²]"
    assert swept_label("plant.d_x") == "plant.d_x [N m]"
    assert swept_label("controller.bandwidth_rad_s") == "controller.bandwidth_rad_s [rad/s]"
    assert swept_label("J_scale") == "J_scale [× nominal J]"


def test_heat_map_title_units_colour_scale_and_marks(tmp_path, monkeypatch):
    seen = _capture(monkeypatch)
    rows = _grid_rows()
    [path] = plot_sweep(rows, ["controller.tau_s", "J_scale"], tmp_path, context="controller ccc_dob, scenario nominal")
    assert path.stat().st_size > 0
    figure = seen["figure"]
    ax, colourbar = figure.get_axes()
    assert "controller ccc_dob, scenario nominal" in ax.get_title() and "[µm]" in ax.get_title()
    assert "mm]" not in ax.get_title()
    assert ax.get_xlabel() == "controller.tau_s [s]" and ax.get_ylabel() == "J_scale [× nominal J]"
    assert "µm" in colourbar.get_ylabel() and "log" in colourbar.get_ylabel()
    mesh = ax.collections[0]
    finite = [v for r in rows if r["status"] == "completed" for v in [r["contour_error_mean_mm"] * 1e3]]
    median = float(np.median(finite))
    # the colours span the stable points and the clip, not the 3 mm outlier
    assert mesh.norm.vmax == pytest.approx(OFF_SCALE_FACTOR * median)
    assert mesh.norm.vmin == pytest.approx(min(finite))
    labels = [line.get_label() for line in ax.get_lines()]
    assert any("off scale" in label for label in labels) and any("failed" in label for label in labels)
    texts = [t.get_text() for t in ax.texts]
    assert "3e+03 ▲" in texts and len(texts) == 11  # every finished cell states its value


def test_values_within_a_decade_stay_linear(tmp_path, monkeypatch):
    seen = _capture(monkeypatch)
    plot_sweep(_grid_rows(unstable=False, failed=False), ["controller.tau_s", "J_scale"], tmp_path)
    from matplotlib.colors import LogNorm

    assert not isinstance(seen["figure"].get_axes()[0].collections[0].norm, LogNorm)


def test_a_line_sweep_over_feed_has_units_and_marks_the_failed_point(tmp_path, monkeypatch):
    seen = _capture(monkeypatch)
    rows = [{"index": k, "feed": f, "status": "completed", "contour_error_mean_mm": 1e-3 * f} for k, f in
            enumerate((0.05, 0.1, 0.2))]
    rows.append({"index": 3, "feed": 0.4, "status": "failed", "contour_error_mean_mm": None})
    plot_sweep(rows, ["feed"], tmp_path, context="controller p")
    ax = seen["figure"].get_axes()[0]
    assert ax.get_xlabel() == "feed [m/s]" and "[µm]" in ax.get_ylabel()
    assert any("failed" in line.get_label() for line in ax.get_lines())


def test_the_sweep_command_names_what_every_point_shares():
    from cosim.master.runner import RunConfig
    from cosim.studies.sweep import describe_base

    base = RunConfig(controller="ccc", scenario="dc_disturbance", params={"nonlinear": False})
    text = describe_base(base, ["J_scale"])
    assert "controller ccc" in text and "scenario dc_disturbance" in text and "nonlinear=False" in text
    assert "scenario" not in describe_base(base, ["scenario"])

"""The presets' control laws in both loops (compiled and Python) against closed form, on the linear plant: what
the comparison of the two loops in test_fast_loop.py cannot see, since both would share a mistake.

- ``ccc``: ``u = clip(kp e + c)``, ``c = gp eps n`` with ``n`` a unit normal and ``eps = n . e`` (linear estimate);
  the circular estimate on the circle is the exact contour error (the osculating circle is the path);
- ``ccc_dob``: ``u = clip(kp e + c - d_hat)`` where the command is inside its limit, and ``d_hat`` settles at the
  load over the torque constant (the plant is the nominal model);
- ``2dof``: the feedforward ``Pn^-1`` of the reference, ``(J a + B v) / (K lead)``, and ahead by ``s`` samples
  (the velocity and acceleration extrapolated ``s T`` ahead).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim import native
from cosim.master.runner import RunConfig, run

LOOPS = ["compiled", "python"]
U_MAX = 10.0
STEP_S = 1e-3


def _run(monkeypatch, loop: str, controller: str, params: dict | None = None, stop_time_s: float = 1.0, **config):
    if loop == "python":
        monkeypatch.setenv("COSIM_NATIVE", "0")
    elif native.library() is None:
        pytest.skip("no C compiler: the compiled loop is not built")
    report = run(RunConfig(controller=controller, controller_params=dict(params or {}), out=None, plot=False,
                           progress=False, stop_time_s=stop_time_s, params={"nonlinear": False, **config.pop(
                               "plant", {})}, **config))
    assert report.summary["loop"] == loop
    ts = {name: np.asarray(values, dtype=float) for name, values in report.timeseries.items()}
    return ts, report.summary


@pytest.mark.parametrize("loop", LOOPS)
def test_the_ccc_law_with_the_linear_estimate(monkeypatch, loop):
    ts, summary = _run(monkeypatch, loop, "ccc", stop_time_s=0.6, plant={"x0": 0.1, "y0": -0.2})
    p = summary["controller"]["parameters"]
    e_x, e_y, eps = ts["error_x"], ts["error_y"], ts["contour_estimate"]
    n_x, n_y = ts["ccc_x"] / p["gp_x"], ts["ccc_y"] / p["gp_y"]  # eps * n
    np.testing.assert_allclose(n_x ** 2 + n_y ** 2, eps ** 2, rtol=1e-9, atol=1e-30)  # |n| = 1
    np.testing.assert_allclose(n_x * e_x + n_y * e_y, eps ** 2, rtol=1e-9, atol=1e-30)  # eps = n . e
    np.testing.assert_allclose(ts["u_x"], np.clip(p["kp_x"] * e_x + ts["ccc_x"], -U_MAX, U_MAX), rtol=1e-12,
                               atol=1e-15)
    np.testing.assert_allclose(ts["u_y"], np.clip(p["kp_y"] * e_y + ts["ccc_y"], -U_MAX, U_MAX), rtol=1e-12,
                               atol=1e-15)
    # a start 80 mm right of and 200 mm below the path: X at its negative limit, Y at its positive one
    assert np.count_nonzero(ts["u_x"] == -U_MAX) > 10 and np.count_nonzero(ts["u_y"] == U_MAX) > 10
    # before the motion the reference stands at (R, 0) heading +y: n = (-1, 0), eps = -e_x
    still = ts["time"] < 0.19
    np.testing.assert_allclose(eps[still], -e_x[still], rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("loop", LOOPS)
def test_the_circular_estimate_on_the_circle_is_the_exact_contour_error(monkeypatch, loop):
    ts, summary = _run(monkeypatch, loop, "ccc", {"contour_estimate": "circular", "ccc_gain_ratio": 0.5})
    moving = ts["time"] > 0.21
    assert np.max(np.abs(ts["contour_error"][moving])) > 1e-5
    np.testing.assert_allclose(np.abs(ts["contour_estimate"][moving]), np.abs(ts["contour_error"][moving]),
                               rtol=1e-9, atol=1e-15)
    p = summary["controller"]["parameters"]
    assert p["gp_x"] == pytest.approx(0.5 * p["kp_x"], rel=1e-15)
    np.testing.assert_allclose(ts["u_x"], np.clip(p["kp_x"] * ts["error_x"] + ts["ccc_x"], -U_MAX, U_MAX),
                               rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("loop", LOOPS)
def test_the_dob_takes_the_estimate_off_the_command_and_settles_at_the_load(monkeypatch, loop):
    ts, summary = _run(monkeypatch, loop, "ccc_dob", scenario="dc_disturbance")
    p, nominal = summary["controller"]["parameters"], summary["nominal_model"]
    for axis in ("x", "y"):
        u, d_hat = ts[f"u_{axis}"], ts[f"d_hat_{axis}"]
        law = p[f"kp_{axis}"] * ts[f"error_{axis}"] + ts[f"ccc_{axis}"] - d_hat
        inside = np.abs(law) < U_MAX
        assert inside.mean() > 0.9
        np.testing.assert_allclose(u[inside], law[inside], rtol=1e-12, atol=1e-12)
        np.testing.assert_array_equal(u[~inside], np.sign(law[~inside]) * U_MAX)
        load_V = ts[f"d_{axis}"][-1] / nominal[f"K_{axis}"]  # the load in volts of command
        assert d_hat[-1] == pytest.approx(load_V, rel=2e-3)
        assert d_hat[0] == 0.0  # the observer starts from rest


@pytest.mark.parametrize("loop", LOOPS)
@pytest.mark.parametrize("advance_steps", [0.0, 2.0])
def test_the_2dof_feedforward_is_the_inverse_nominal_plant(monkeypatch, loop, advance_steps):
    params = {"friction_ff": False, "compliance_ff": False, "ff_advance_steps": advance_steps}
    ts, summary = _run(monkeypatch, loop, "2dof", params)
    nominal = summary["nominal_model"]
    lead = nominal["lead_m_per_rad"]
    steady = (ts["time"] > 0.3) & (ts["time"] < 0.95)  # constant feed, away from the ramp's corners
    ahead_s = advance_steps * STEP_S
    for axis in ("x", "y"):
        s = ts[f"{axis}_ref"]
        v = np.gradient(s, STEP_S)
        a = np.gradient(v, STEP_S)
        # on the circle at constant feed, v and a ahead by s T: a rotation by w s T of the present ones
        w = 0.05 / 0.02
        turn = w * ahead_s
        v_ahead = v * math.cos(turn) + (a / w) * math.sin(turn)
        a_ahead = a * math.cos(turn) - (v * w) * math.sin(turn)
        expected = (nominal[f"J_{axis}"] * a_ahead + nominal[f"B_{axis}"] * v_ahead) / (nominal[f"K_{axis}"] * lead)
        scale = np.max(np.abs(expected[steady]))
        assert np.max(np.abs(ts[f"u_ff_{axis}"][steady] - expected[steady])) < 2e-4 * scale

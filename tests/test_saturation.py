"""The command limit in both loops (compiled and Python), against the control law in closed form: a start far
from the path drives one axis to -u_max and the other to +u_max."""

from __future__ import annotations

import numpy as np
import pytest

from cosim import native
from cosim.master.runner import RunConfig, run

LOOPS = ["compiled", "python"]


def _run(monkeypatch, loop: str, controller: str, stop_time_s: float = 0.3):
    if loop == "python":
        monkeypatch.setenv("COSIM_NATIVE", "0")
    elif native.library() is None:
        pytest.skip("no C compiler: the compiled loop is not built")
    report = run(RunConfig(controller=controller, params={"x0": 0.1, "y0": -0.2, "nonlinear": False}, out=None,
                           plot=False, progress=False, stop_time_s=stop_time_s))
    assert report.summary["loop"] == loop
    return report


@pytest.mark.parametrize("loop", LOOPS)
def test_the_p_law_saturates_at_both_limits_as_its_closed_form_says(monkeypatch, loop):
    """``u = clip(kp e, -u_max, u_max)`` on every sample: 80 mm behind in X (e < 0), 200 mm ahead in Y (e > 0)."""
    report = _run(monkeypatch, loop, "p")
    ts, params = report.timeseries, report.summary["controller"]["parameters"]
    u_max = 10.0
    for axis in ("x", "y"):
        expected = np.clip(params[f"kp_{axis}"] * ts[f"error_{axis}"], -u_max, u_max)
        np.testing.assert_array_equal(ts[f"u_{axis}"], expected)
    assert ts["u_x"][0] == -u_max and ts["u_y"][0] == u_max
    assert np.count_nonzero(ts["u_x"] == -u_max) > 10 and np.count_nonzero(ts["u_y"] == u_max) > 10


@pytest.mark.parametrize("loop", LOOPS)
@pytest.mark.parametrize("controller", ["ccc", "ccc_dob", "2dof"])
def test_every_preset_holds_its_command_within_the_limit_on_both_sides(monkeypatch, loop, controller):
    report = _run(monkeypatch, loop, controller)
    ts = report.timeseries
    assert np.all(np.abs(ts["u_x"]) <= 10.0) and np.all(np.abs(ts["u_y"]) <= 10.0)
    assert ts["u_x"][0] == -10.0 and ts["u_y"][0] == 10.0  # the first command: at the limit on the error's side
    at_limit = report.summary["health"]["axes"]["x"]["saturation_fraction"]
    assert at_limit == pytest.approx(np.count_nonzero(np.abs(ts["u_x"]) >= 10.0) / len(ts["u_x"]), abs=0.01)

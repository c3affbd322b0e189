"""`cosim check` on the real FMU: degraded controllers fail the reference cases with the right metric
named, a stale golden file fails with the worst time, the check is deterministic, the JUnit report
has one test case per case."""

from __future__ import annotations

import dataclasses
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from cosim.cli.check import main
from cosim.studies.check import CaseResult, load_case, read_timeseries, run_case

ROOT = Path(__file__).resolve().parents[1]
CI = ROOT / "ci"
FMU = ROOT / "fmus" / "xytable.fmu"

pytestmark = pytest.mark.skipif(not FMU.is_file(), reason="fmus/xytable.fmu not built")


def run_reference_case(name: str, out: Path, controller: str | None = None, **controller_params) -> CaseResult:
    """Run ``ci/NAME.toml`` as committed, or degraded: another controller or extra controller parameters.

    A degraded run skips the golden comparison (it would fail too; its own test is below) to save its plots.
    """
    case = load_case(CI / f"{name}.toml")
    if controller is None and not controller_params:
        return run_case(case, out)
    run = dict(case.run)
    if controller is not None:
        run["controller"] = controller
    run["controller_params"] = {**run.get("controller_params", {}), **controller_params}
    return run_case(dataclasses.replace(case, run=run, golden=None), out)


def failed_metrics(result: CaseResult) -> set[str]:
    assert result.error is None, result.error
    return {c.metric for c in result.limits if not c.passed}


def test_the_paper_case_passes_as_committed(tmp_path):
    result = run_reference_case("circle_dc_disturbance_ccc_dob", tmp_path)
    assert result.passed, result.failure_messages()
    assert [b.signal for b in result.golden] == ["x", "y", "contour_error"]
    assert all(b.max_difference <= b.value_tolerance for b in result.golden)
    assert not list((tmp_path / "circle_dc_disturbance_ccc_dob").glob("*.png"))  # plots only for failures


def test_dob_off_fails_the_tracking_error(tmp_path):
    # ccc_dob without its observer is ccc: the load's offset comes back (Table 1: tracking 5.2 vs 2.3 mm)
    result = run_reference_case("circle_dc_disturbance_ccc_dob", tmp_path, controller="ccc")
    failed = failed_metrics(result)
    assert {"tracking_error_mean_mm", "contour_error_mean_mm"} <= failed
    tracking = next(c for c in result.limits if c.metric == "tracking_error_mean_mm")
    assert tracking.measured > tracking.limit.max + 0.5  # mm: far out, not a rounding matter
    assert tracking.message.startswith("tracking_error_mean = ") and "exceeds its limit" in tracking.message
    # the contour estimate (eq. 12, what the controller sees) has limits too
    assert {w.signal for w in result.worst_points} == {"tracking_error", "contour_error", "contour_error_estimate"}


def test_ccc_gain_zero_fails_the_contour_error_only(tmp_path):
    result = run_reference_case("circle_model_error_ccc_dob", tmp_path, ccc_gain_ratio=0.0)
    failed = failed_metrics(result)
    assert {"contour_error_mean_mm", "contour_error_max_mm"} <= failed
    assert "tracking_error_mean_mm" not in failed  # the CCC acts across the path, not along it
    worst = result.worst_points[0]
    assert worst.signal == "contour_error"
    # the worst point lies on the table's path: near the 20 mm circle, at a time inside the motion
    assert np.hypot(worst.x_m, worst.y_m) == pytest.approx(0.020, abs=0.002)
    assert 0.2 < worst.time_s < 2.74
    message = "\n".join(result.failure_messages())
    assert f"at t = {worst.time_s:.4f} s" in message
    plot = tmp_path / "circle_model_error_ccc_dob" / "worst_window_contour_error.png"
    assert str(plot) in result.plots and plot.stat().st_size > 10_000


def test_ccc_gain_halved_fails_the_contour_error_mean(tmp_path):
    result = run_reference_case("circle_dc_disturbance_ccc_dob", tmp_path, ccc_gain_ratio=0.5)
    failed = failed_metrics(result)
    assert "contour_error_mean_mm" in failed
    assert "tracking_error_mean_mm" not in failed
    mean = next(c for c in result.limits if c.metric == "contour_error_mean_mm")
    # worse by tens of microns, well beyond the 4 µm margin
    assert mean.measured - mean.limit.max > 0.010


SMALL_CASE = """
description = "a small, short circle for the tests"
fmu = "{fmu}"
controller = "ccc_dob"
trajectory = "circle:radius=0.005"
scenario = "dc_disturbance"
step = 0.001
[params]
nonlinear = false
[limits]
contour_error_mean_mm = {{ max = 1.0 }}
tracking_error_mean_mm = {{ max = 10.0 }}
[golden]
file = "golden/{name}_ref.csv"
signals = ["x", "y", "contour_error"]
interval_s = 0.01
time_tolerance_s = 0.001
abs_tolerance = 5e-6
[golden.tolerance.contour_error]
abs_tolerance = 2e-6
"""


def test_update_then_check_is_deterministic_and_catches_a_stale_golden_file(tmp_path, capsys):
    cases = tmp_path / "cases"
    (cases / "golden").mkdir(parents=True)
    for name in ("a_small", "b_small"):
        (cases / f"{name}.toml").write_text(SMALL_CASE.format(fmu=FMU.as_posix(), name=name))

    # no golden file yet: the case fails and says how to write one
    out0 = tmp_path / "out0"
    assert main([str(cases / "a_small.toml"), "--out", str(out0), "--jobs", "1"]) == 1
    assert "--update" in capsys.readouterr().out

    out1 = tmp_path / "out1"
    assert main([str(cases), "--update", "--out", str(out1), "--jobs", "2"]) == 0
    golden = cases / "golden" / "b_small_ref.csv"
    assert golden.read_text().splitlines()[0] == '"time","x","y","contour_error"'
    reference = read_timeseries(golden)
    np.testing.assert_allclose(np.diff(reference["time"]), 0.01, atol=1e-9)

    # make b's golden stale: 20 µm more contour error at t = 0.5 s
    lines = golden.read_text().splitlines()
    row = next(k for k, line in enumerate(lines) if line.startswith("0.5,"))
    cells = lines[row].split(",")
    original = float(cells[3])
    stale = original + 20e-6
    cells[3] = repr(stale)
    lines[row] = ",".join(cells)
    golden.write_text("\n".join(lines) + "\n")

    out2 = tmp_path / "out2"
    junit, summary = tmp_path / "junit.xml", tmp_path / "summary.md"
    code = main([str(cases), "--out", str(out2), "--jobs", "2", "--junit", str(junit), "--summary", str(summary)])
    printed = capsys.readouterr().out
    assert code == 1

    # deterministic: the same run in two processes and in two invocations gives the same bytes
    first = (out1 / "a_small" / "timeseries.csv").read_bytes()
    assert (out2 / "a_small" / "timeseries.csv").read_bytes() == first
    assert (out2 / "b_small" / "timeseries.csv").read_bytes() == first

    assert "FAILED b_small" in printed and "FAILED a_small" not in printed
    assert "golden contour_error: 1 of" in printed and "worst at t = 0.5 s" in printed
    # the band's lower edge at 0.5 s: the stale golden interpolated 1 ms either side (10 ms samples), less 2 µm
    before, after = reference["contour_error"][row - 2], reference["contour_error"][row]
    lower = min(stale, 0.9 * stale + 0.1 * before, 0.9 * stale + 0.1 * after) - 2e-6
    assert f"{(lower - original) * 1e6:.3f} µm outside the band" in printed
    assert (out2 / "b_small" / "golden_contour_error.png").is_file()

    suite = ET.parse(junit).getroot().find("testsuite")
    testcases = suite.findall("testcase")
    assert [t.get("name") for t in testcases] == ["a_small", "b_small"]
    assert testcases[0].find("failure") is None
    failure = testcases[1].find("failure")
    assert failure.get("message").startswith("golden contour_error")
    assert "t = 0.5 s" in failure.get("message")
    assert "## cosim check: 1 of 2 cases passed, 1 failed" in summary.read_text()


def test_a_case_whose_run_fails_is_an_error_not_a_crash(tmp_path):
    case = load_case(CI / "circle_nominal_p.toml")
    broken = dataclasses.replace(case, run={**case.run, "controller_params": {"no_such_gain": 1.0}})
    result = run_case(broken, tmp_path)
    assert not result.passed
    assert "no_such_gain" in result.error

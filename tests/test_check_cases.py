"""Case files, the ci/ folder and the reports of `cosim check` (no FMU runs)."""

from __future__ import annotations

import argparse
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from cosim.studies.check import (METRIC_SIGNALS, BandResult, CaseResult, Limit, LimitResult, WorstPoint, discover_cases,
                         junit_xml, load_case, markdown_summary, suggested_limit, format_table)
from cosim.cli.check import register_cli
from cosim.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
CI = ROOT / "ci"
#: Metrics every reference case bounds.
KEY_METRICS = {"contour_error_mean_mm", "contour_error_max_mm", "tracking_error_mean_mm"}

CASE = """
description = "a test case"
fmu = "../fmus/xytable.fmu"
controller = "ccc_dob"
trajectory = "parts/p.nc:rapid=0.2"
scenario = "dc_disturbance"
step = 0.001
[params]
nonlinear = false
[limits]
contour_error_mean_mm = { max = 0.2 }
tracking_error_mean_mm = 3.2
error_samples = { min = 100, max = 3000 }
[golden]
file = "golden/t_ref.csv"
signals = ["x", "contour_error"]
time_tolerance_s = 0.001
abs_tolerance = 5e-6
[golden.tolerance.contour_error]
abs_tolerance = 2e-6
"""


def write_case(folder: Path, text: str = CASE, name: str = "t") -> Path:
    path = folder / "cases" / f"{name}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_case_file_is_read_with_paths_relative_to_it(tmp_path):
    case = load_case(write_case(tmp_path))
    folder = tmp_path / "cases"
    assert case.name == "t" and case.description == "a test case"
    assert case.run["fmu"] == folder / "../fmus/xytable.fmu"
    assert case.run["trajectory"] == f"{folder / 'parts/p.nc'}:rapid=0.2"
    assert case.run["scenario"] == "dc_disturbance" and case.run["step_s"] == 0.001
    assert case.run["params"] == {"nonlinear": False}
    assert case.limits == (Limit("contour_error_mean_mm", max=0.2), Limit("tracking_error_mean_mm", max=3.2),
                           Limit("error_samples", max=3000.0, min=100.0))
    assert case.golden.file == folder / "golden/t_ref.csv"
    x, contour = case.golden.bands
    assert (x.abs_tolerance, x.time_tolerance_s) == (5e-6, 0.001)
    assert (contour.abs_tolerance, contour.time_tolerance_s) == (2e-6, 0.001)


@pytest.mark.parametrize("change, words", [
    (("scenario =", "scenaro ="), ["scenaro", "scenario"]),
    (("[limits]\n", "[limits]\ncontour_error_max_mm = { maximum = 1 }\n"), ["limits.contour_error_max_mm"]),
    (("abs_tolerance = 2e-6", "abs_tol = 2e-6"), ["abs_tol", "abs_tolerance"]),
    (("signals = [\"x\", \"contour_error\"]", "signals = []"), ["signals"]),
    (("step = 0.001", "step = \"fast\""), ["step"]),
    (("time_tolerance_s = 0.001", "time_tolerance_s = -1"), ["time_tolerance_s"]),
])
def test_bad_case_files_are_config_errors_naming_the_key(tmp_path, change, words):
    path = write_case(tmp_path, CASE.replace(*change))
    with pytest.raises(ConfigError) as info:
        load_case(path)
    for word in words:
        assert word in str(info.value)


def test_a_case_needs_limits(tmp_path):
    text = CASE.split("[limits]")[0]
    with pytest.raises(ConfigError, match="limits"):
        load_case(write_case(tmp_path, text))


def test_discovery_sorts_filters_and_rejects_empty_selections(tmp_path):
    for name in ("b_circle", "a_square", "c_circle_2dof"):
        write_case(tmp_path, name=name)
    folder = tmp_path / "cases"
    assert [c.name for c in discover_cases([folder])] == ["a_square", "b_circle", "c_circle_2dof"]
    assert [c.name for c in discover_cases([folder], "circle")] == ["b_circle", "c_circle_2dof"]
    assert [c.name for c in discover_cases([folder], "*_2dof")] == ["c_circle_2dof"]
    with pytest.raises(ConfigError, match="no case matches"):
        discover_cases([folder], "star")
    with pytest.raises(ConfigError, match="missing does not exist"):
        discover_cases([tmp_path / "missing"])


def test_every_reference_case_is_complete():
    cases = discover_cases([CI])
    assert len(cases) >= 10
    for case in cases:
        assert case.description, case.name
        assert Path(case.run["fmu"]).resolve() == (ROOT / "fmus" / "xytable.fmu").resolve(), case.name
        if case.circular_test is not None:  # a circular test: limits on the ISO 230-4 figures, no golden
            iso = {"circular_deviation_cw_um", "circular_deviation_ccw_um", "bidirectional_circular_deviation_um",
                   "radial_deviation_max_um", "circular_hysteresis_um", "squareness_um_per_m"}
            assert iso <= {limit.metric for limit in case.limits}, case.name
            assert case.golden is None and "trajectory" not in case.run, case.name
            continue
        assert KEY_METRICS <= {limit.metric for limit in case.limits}, case.name
        assert all(limit.max is not None and limit.max > 0 for limit in case.limits), case.name
        assert case.golden is not None and case.golden.file.is_file(), f"{case.name}: golden file missing"
        assert case.golden.file.parent == CI / "golden"
        assert case.golden.file.name == f"{case.name}_ref.csv"
        header = case.golden.file.read_text().splitlines()[0]
        assert header == ",".join(f'"{n}"' for n in ("time", *case.golden.signals)), case.name
        spec = str(case.run["trajectory"])
        if ".nc" in spec:
            assert Path(spec.split(":")[0]).is_file(), case.name


def test_reference_cases_cover_the_issue_list():
    cases = {c.name: c for c in discover_cases([CI])}
    runs = [c.run for c in cases.values() if c.circular_test is None]
    linear_circles = {(r["controller"], r["scenario"]) for r in runs
                      if r["trajectory"] == "circle" and r["params"].get("nonlinear") is False}
    for controller in ("ccc_dob", "2dof", "ccc"):
        for scenario in ("dc_disturbance", "model_error"):
            assert (controller, scenario) in linear_circles
    assert any(r["controller"] == "p" for r in runs)
    trajectories = " ".join(str(r["trajectory"]) for r in runs)
    for kind in ("square", "line:angle_deg=30", "eight", ".nc"):
        assert kind in trajectories
    assert any(r["trajectory"] == "circle" and r["params"].get("nonlinear") is True for r in runs)


def test_limits_are_bands_of_the_rule_around_their_measured_value():
    """Every limit of ci/ is the band rule's (docs/check.md) around the value its comment states: at least
    ±0.5 % and twice the perturbation's spread wide, and narrow enough that a 3 % change of any figure fails."""
    from cosim.studies.check import BAND_FRACTION, SPREAD_FACTOR, suggested_band

    bands = one_percent_fails = 0
    for path in sorted(CI.glob("*.toml")):
        for line in path.read_text().splitlines():
            if "# measured" not in line:
                continue
            metric = line.split("=")[0].strip()
            low = float(line.split("min =")[1].split(",")[0])
            high = float(line.split("max =")[1].split("}")[0])
            comment = line.split("# measured")[1]
            measured = float(comment.split(",")[0])
            spread = float(comment.split("moved it")[1]) if "moved it" in comment else 0.0
            half = (high - low) / 2.0
            assert low < measured < high, (path.name, line)
            assert half >= BAND_FRACTION * abs(measured) * (1 - 1e-6) and half >= SPREAD_FACTOR * spread * 0.99
            assert (low, high) == pytest.approx(suggested_band(metric, measured, spread), rel=1e-4)  # comment rounded
            for change in (0.97, 1.03):  # a 3 % change either way fails
                assert not low <= measured * change <= high, (path.name, line, change)
            bands += 1
            one_percent_fails += not low <= measured * 1.01 <= high and not low <= measured * 0.99 <= high
    assert bands >= 19 * 8  # every run case has its eight figures, the circular test its ten
    assert one_percent_fails >= 0.9 * bands


def _results() -> list[CaseResult]:
    good = CaseResult("good_case", "ci/good_case.toml", "out/good_case",
                      limits=[LimitResult(Limit("contour_error_mean_mm", max=0.002), 0.001, True)], wall_time_s=1.5)
    bad = CaseResult("bad_case", "ci/bad_case.toml", "out/bad_case",
                     limits=[LimitResult(Limit("contour_error_mean_mm", max=0.002), 0.007, False,
                                         "contour_error_mean_mm = 7.000 µm exceeds its limit 2.000 µm by 5.000 µm")],
                     golden=[BandResult("x", False, 10, 2, 1.25, 0.02, 0.0201, 9e-5, 1e-4, 1e-5, 0.001,
                                        "golden x: 2 of 10 samples outside the band; worst at t = 1.25 s")],
                     worst_points=[WorstPoint("contour_error", 1.25, 1.1e-5, 0.02, 0.001)], wall_time_s=2.0)
    broken = CaseResult("broken_case", "ci/broken_case.toml", "out/broken_case", error="the run failed: FMU error <&>")
    return [good, bad, broken]


def test_junit_has_one_testcase_per_case_and_is_valid_xml(tmp_path):
    path = tmp_path / "junit.xml"
    path.write_text(junit_xml(_results()))
    root = ET.parse(path).getroot()
    suite = root.find("testsuite")
    assert (suite.get("tests"), suite.get("failures"), suite.get("errors")) == ("3", "1", "1")
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert list(cases) == ["good_case", "bad_case", "broken_case"]
    assert cases["good_case"].find("failure") is None and cases["good_case"].find("error") is None
    failure = cases["bad_case"].find("failure")
    assert failure.get("message").startswith("contour_error_mean_mm = 7.000 µm exceeds")
    assert "worst contour_error 11.000 µm at t = 1.2500 s" in failure.text
    assert "golden x" in failure.text
    assert cases["broken_case"].find("error").get("message") == "the run failed: FMU error <&>"


def test_table_and_markdown_report_each_failure():
    table = format_table(_results())
    assert "FAILED bad_case" in table and "FAILED broken_case" in table
    assert "1 of 3 cases passed, 2 failed" in table
    md = markdown_summary(_results())
    assert md.startswith("## cosim check: 1 of 3 cases passed, 2 failed")
    assert "| `bad_case` | **FAIL** | 7.000 µm |" in md
    assert "### bad_case failed" in md and "golden x" in md


def test_register_cli_adds_the_check_subcommand():
    parser = argparse.ArgumentParser(prog="cosim")
    register_cli(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["check", "ci", "--junit", "j.xml", "--summary", "s.md", "--update", "--jobs", "2",
                              "--out", "o", "-k", "circle"])
    assert args.cases == [Path("ci")] and args.junit == Path("j.xml") and args.summary == Path("s.md")
    assert args.update and args.jobs == 2 and args.out == Path("o") and args.pattern == "circle"
    assert callable(args.func)
    assert set(METRIC_SIGNALS.values()) <= {"tracking_error", "contour_error", "contour_error_estimate",
                                            "error_x", "error_y"}


def test_rewrite_limits_sets_the_bands_and_keeps_every_other_line(tmp_path):
    from cosim.studies.check import rewrite_limits

    path = write_case(tmp_path)
    path.write_text(path.read_text().replace("[limits]\n", "[limits]\nsteps = { min = 10 }  # fixed: the plan\n"))
    before = path.read_text().splitlines()
    measured = [LimitResult(Limit("contour_error_mean_mm", max=0.2), 0.0100, True),
                LimitResult(Limit("error_samples", max=3000.0, min=100.0), 2000.0, True),
                LimitResult(Limit("steps", min=10.0), 2739.0, True)]
    assert rewrite_limits(path, measured, {"error_samples": 20.0}) == 2
    after = path.read_text().splitlines()
    changed = [(b, a) for b, a in zip(before, after) if b != a]
    assert changed == [("contour_error_mean_mm = { max = 0.2 }",
                        "contour_error_mean_mm = { min = 0.00995, max = 0.01005 }  # measured 0.01, ±0.50 %"),
                       ("error_samples = { min = 100, max = 3000 }",
                        "error_samples = { min = 1960, max = 2040 }  # measured 2000, ±2.00 %, perturbation moved it 20")]
    assert load_case(path).limits[1] == Limit("contour_error_mean_mm", max=0.01005, min=0.00995)
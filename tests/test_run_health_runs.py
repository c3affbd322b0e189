"""Run health on real runs of the bundled table: healthy reference runs stay silent; an unstable design, a
saturated and a diverged run say so, with their status, exit code 15 and every file written."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.master.runner import RunConfig, run

ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "fmus" / "xytable.fmu"


def quick_run(tmp_path: Path, **fields):
    fields.setdefault("fmu", FMU)
    return run(RunConfig(out=tmp_path / "out", plot=False, progress=False, **fields))


@pytest.mark.parametrize("preset", ["p", "ccc", "ccc_dob", "2dof"])
def test_every_preset_on_the_canonical_circle_is_warning_free(tmp_path, preset):
    report = quick_run(tmp_path, controller=preset, timeseries_format="none")
    s = report.summary
    assert report.exit_code == 0 and s["status"] == "completed"
    assert s["warnings"] == [] and s["notes"] == []
    assert s["health"]["status"] == "healthy"
    assert s["design_check"]["verdict"] == "stable"
    for axis in "xy":
        assert s["health"]["axes"][axis]["saturation_fraction"] == 0.0
        assert s["design_check"]["axes"][axis]["rigid"]["phase_margin_deg"] > 30.0


def test_the_canonical_run_records_its_health_figures(tmp_path):
    s = quick_run(tmp_path).summary
    assert s["contour_error_mean_um"] == pytest.approx(190.08, abs=0.01)
    h = s["health"]
    assert h["path_size_m"] == pytest.approx(0.04, rel=1e-6)  # the circle's diameter
    assert h["peak_contour_error_m"] == pytest.approx(s["contour_error_max_mm"] * 1e-3, rel=1e-12)
    assert h["peak_contour_error_fraction"] == pytest.approx(h["peak_contour_error_m"] / h["path_size_m"])
    assert h["start_offset_m"] == 0.0  # x0, y0 put the table on the circle's start point
    assert h["axes"]["x"]["position_resolution_m"] == pytest.approx(1e-6, rel=1e-6)  # the encoder's count


def test_an_unstable_design_is_said_before_the_run_and_its_run_saturates(tmp_path, capsys, caplog):
    out = tmp_path / "tau"
    code = main(["run", "--fmu", str(FMU), "--controller-param", "tau_s=0.002", "--no-plot", "--out", str(out)])
    err = capsys.readouterr().err
    s = json.loads((out / "summary.json").read_text())
    assert code == 15 and s["exit_code"] == 15 and s["status"] == "saturated"
    assert s["design_check"]["verdict"] == "poorly damped"
    assert "poorly damped on the nominal model" in s["warnings"][0]
    assert s["health"]["axes"]["x"]["saturation_fraction"] > 0.5
    assert "cosim: error: the run saturated: the x command was at its limit" in err
    assert (out / "timeseries.csv").is_file() and s["rows_written"] == s["steps"] + 1
    said = [r.getMessage() for r in caplog.records]
    assert said.index(s["warnings"][0]) < said.index(s["health"]["reasons"][0])  # up front, then the verdict


def test_a_diverged_run_has_its_status_exit_code_and_all_its_files(tmp_path):
    """A motor wired the wrong way round (K_x < 0): positive feedback, the table runs away (about 1.9 m)."""
    report = quick_run(tmp_path, params={"K_x": -0.49})
    s = report.summary
    assert report.exit_code == 15 and s["status"] == "diverged" and s["complete"] is True
    assert s["error"].startswith("the run diverged: the contour error reached")
    assert s["health"]["peak_contour_error_fraction"] > 1.0
    assert {p.name for p in (tmp_path / "out").iterdir()} >= {"summary.json", "timeseries.csv"}
    assert s["rows_written"] == s["steps_planned"] + 1


def test_a_saturated_axis_below_the_status_threshold_is_a_warning(tmp_path):
    s = quick_run(tmp_path, controller="2dof", controller_params={"tau_motor_s": 0.001},
                  timeseries_format="none").summary
    fraction = s["health"]["axes"]["x"]["saturation_fraction"]
    assert 0.02 < fraction < 0.5 and s["status"] == "completed"
    assert f"the x command was at its limit (+-10 V) in {fraction:.1%} of the samples" in " ".join(s["warnings"])


def test_records_state_what_was_used(tmp_path):
    s = quick_run(tmp_path, controller="ccc_dob", timeseries_format="none").summary
    assert s["controller"]["parameters"]["dob_sensor_used"] == "table"
    s = quick_run(tmp_path, controller="2dof", timeseries_format="none",
                  controller_params={"coulomb_friction_x_N": 12.5}).summary
    assert s["controller"]["parameters"]["dob_sensor_used"] == "motor"
    assert s["mechanics"]["coulomb_friction_x_N"] == 12.5  # the value that ran, not the catalogue's 40 N
    assert s["mechanics"] == s["controller"]["parameters"]["mechanics_used"]


def test_the_circular_test_records_the_jerk_it_used():
    from cosim.studies.circular_test import CircularTest
    from cosim.trajectories.shapes import DEFAULT_JERK_M_S3

    base = RunConfig()
    assert CircularTest(run=base).describe()["jerk_m_s3"] == DEFAULT_JERK_M_S3 == 100.0
    assert CircularTest(run=base, jerk_m_s3="none").describe()["jerk_m_s3"] is None
    assert CircularTest(run=base, jerk_m_s3=50.0).describe()["jerk_m_s3"] == 50.0


def test_a_run_with_no_mechanics_known_says_so_in_one_line(tmp_path, caplog):
    copy = tmp_path / "table_copy.fmu"
    shutil.copy(FMU, copy)
    s = quick_run(tmp_path, fmu=copy, timeseries_format="none").summary
    assert s["status"] == "completed" and s["warnings"] == []
    assert len(s["notes"]) == 1 and s["notes"][0].startswith("no mechanics are known for the FMU table_copy.fmu")
    assert s["notes"][0] in [r.getMessage() for r in caplog.records]
    assert s["mechanics"] == {}


def test_the_run_help_example_is_a_sane_design(capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "e.g. tau_s=0.01 " in " ".join(capsys.readouterr().out.split()) + " "  # stable: test_design_check


def test_a_sweep_records_each_points_status_and_warnings(tmp_path):
    from cosim.studies.sweep.study import sweep
    from cosim.studies.sweep.points import grid_points, parse_axis

    base = RunConfig(fmu=FMU, stop_time_s=1.0)
    rows = sweep(base, grid_points([parse_axis("plant.K_x=0.49,-0.49")]), tmp_path / "sweep", workers=1,
                 progress=False)
    assert [r["status"] for r in rows] == ["completed", "diverged"]
    assert rows[0]["warnings"] == "" and "the run left any sane bound" in rows[1]["warnings"]
    table = (tmp_path / "sweep" / "sweep.csv").read_text()
    assert "diverged" in table.splitlines()[2] and ",warnings," in table.splitlines()[0]


def test_a_diverged_check_case_fails_with_the_reason(tmp_path):
    from cosim.studies.check import load_case, run_case

    case_file = tmp_path / "wrong_sign.toml"
    case_file.write_text(f'description = "motor wired the wrong way"\nfmu = "{FMU}"\ncontroller = "p"\n'
                         '[params]\nK_x = -0.49\n[limits]\ncontour_error_mean_mm = { max = 1e9 }\n')
    result = run_case(load_case(case_file), tmp_path / "check")
    assert not result.passed and result.run_status == "diverged"
    assert result.error.startswith("the run diverged: the contour error reached")
    assert result.limits == []  # a diverged run's figures are not compared


def test_a_passed_check_case_lists_its_warnings():
    from cosim.studies.check.reports import format_table
    from cosim.studies.check.runs import CaseResult

    quiet = CaseResult("quiet", "ci/quiet.toml", "out/quiet")
    noisy = CaseResult("noisy", "ci/noisy.toml", "out/noisy", warnings=["the y error oscillates at 3.94 Hz"])
    text = format_table([quiet, noisy])
    assert "WARNINGS noisy (ci/noisy.toml):\n  the y error oscillates at 3.94 Hz" in text
    assert "WARNINGS quiet" not in text and "2 of 2 cases passed" in text

"""Messages that say what happened, once, on the right stream, in the user's words (issue 26)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli import main

REPO = Path(__file__).resolve().parents[1]
COMMAND = [sys.executable, "-c", "from cosim.cli import console_main; console_main()"]


def cosim(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(COMMAND + list(args), capture_output=True, text=True, timeout=120, cwd=cwd)


def test_a_run_refused_by_the_fmu_prints_no_result_line_and_its_error_once(tmp_path):
    proc = cosim("run", "--param", "J_x=-1", "--stop-time", "0.01", "--no-plot", "--out", "r", cwd=tmp_path)
    assert proc.returncode == 7
    assert "steps of" not in proc.stdout and "-> r" not in proc.stdout
    assert proc.stderr.count("is out of range") == 1  # quoted in the error, not logged a second time
    assert "cosim: error: xytable.fmu (xytable): fmi2SetReal(J_x=-1) returned fmi2Error" in proc.stderr


def test_an_fmu_error_that_no_error_quotes_is_still_logged(caplog):
    """The messages held back are logged when the instance closes, so none is lost."""
    import logging

    from cosim.fmi.logger import MessageLog

    log = MessageLog("held", ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending"))
    with caplog.at_level(logging.ERROR, logger="cosim.fmu"):
        log(3, b"logStatusError", b"first")
        assert not caplog.records
        assert "first" in log.text()  # quoted: logged, marked as quoted
        log(3, b"logStatusError", b"second")
        log.close()
    messages = [(r.getMessage(), getattr(r, "cosim_quoted", None)) for r in caplog.records]
    assert messages == [("logStatusError: first", True), ("logStatusError: second", False)]


@pytest.mark.parametrize("command, typo, meant", [("run", "--stoptime", "--stop-time"),
                                                  ("sweep", "--gird", "--grid"),
                                                  ("circular-test", "--raduis-mm", "--radius-mm"),
                                                  ("identify", "--travle", "--travel")])
def test_a_mistyped_option_gets_the_subcommands_usage_and_the_nearest_option(capsys, command, typo, meant):
    with pytest.raises(SystemExit) as stop:
        main([command, f"{typo}=1"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert f"usage: cosim {command}" in err
    assert f"{typo}: did you mean {meant}?" in err
    assert f"`cosim {command} --help` lists its options" in err


def test_an_unknown_trajectory_is_plain_text_with_the_kinds_and_the_nearest(tmp_path, capsys):
    assert main(["run", "--trajectory", "cirlce", "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "unknown trajectory 'cirlce'. Did you mean 'circle'?" in err
    assert "circle, line, square, rectangle, star, eight" in err
    for markup in ("``", "::", ":="):
        assert markup not in err


def test_check_on_a_missing_folder_says_it_does_not_exist(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "nowhere does not exist" in err and "neither" not in err


def test_the_help_says_both_fmi_versions(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    assert "FMI 2.0 and 3.0 Co-Simulation plant FMUs" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "FMI 2.0 or 3.0 Co-Simulation plant FMU" in " ".join(capsys.readouterr().out.split())


def test_a_failed_circular_test_writes_its_error_to_stderr(tmp_path, capsys):
    assert main(["circular-test", "--param", "J_x=-1", "--no-plot", "--out", str(tmp_path / "c")]) == 7
    captured = capsys.readouterr()
    assert "cosim: error: the CW run failed" in captured.err
    assert "cosim: error" not in captured.out


def test_plant_template_does_not_overwrite_a_plant_file_without_force(tmp_path, capsys):
    plant = tmp_path / "plant.toml"
    plant.write_text("# filled in by hand\n")
    fmu = str(REPO / "fmus" / "xytable.fmu")
    assert main(["plant", "--fmu", fmu, "--template", "--out", str(plant)]) == 2
    err = capsys.readouterr().err
    assert f"--out {plant} exists" in err and "--force" in err
    assert plant.read_text() == "# filled in by hand\n"
    assert main(["plant", "--fmu", fmu, "--template", "--out", str(plant), "--force"]) == 0
    assert "[signals]" in plant.read_text()
    assert main(["plant", "--fmu", fmu, "--template", "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_check_names_a_metric_as_its_value_is_shown(tmp_path, capsys, monkeypatch):
    """contour_error_mean_mm is shown in µm, so it is named without its _mm (a _um metric keeps its name)."""
    from cosim.studies.check.units import format_metric, metric_label

    assert metric_label("contour_error_mean_mm") == "contour_error_mean"
    assert metric_label("circular_deviation_cw_um") == "circular_deviation_cw_um"
    assert format_metric("contour_error_mean_mm", 0.0123) == "12.300 µm"
    monkeypatch.chdir(tmp_path)
    assert main(["check", str(REPO / "ci" / "circle_nominal_p.toml"), "--out", "chk"]) == 0
    out = capsys.readouterr().out
    assert "contour_error_mean " in out and "_mm " not in out and " µm" in out


def test_a_run_that_draws_no_plots_says_why(tmp_path, capsys):
    import json

    out = tmp_path / "open"
    assert main(["run", "--controller", "none", "--stop-time", "0.1", "--out", str(out)]) == 0
    assert "no plots: an open-loop run has no reference to draw its path against" in capsys.readouterr().out
    assert "open-loop" in json.loads((out / "summary.json").read_text())["plots_not_drawn"]
    assert not list(out.glob("*.png"))
    out = tmp_path / "npy"
    assert main(["run", "--stop-time", "0.1", "--timeseries", "npy", "--out", str(out)]) == 0
    assert "no plots: the plots are drawn from timeseries.csv" in capsys.readouterr().out
    assert main(["run", "--stop-time", "0.1", "--timeseries", "npy", "--no-plot", "--out", str(out)]) == 0
    assert "no plots" not in capsys.readouterr().out  # not asked for


def test_the_circular_test_table_is_aligned_and_says_when_it_has_no_tool_point(tmp_path):
    from cosim.studies.circular_test import format_table

    figures = {"circular_deviation_cw_um": 543.878, "radial_deviation_max_um": 415.092,
               "radial_deviation_min_um": -128.796, "squareness_um_per_m": 48.231,
               "uncertainty_um": {"squareness_um_per_m": 0.559}, "not_resolved": {"backlash_x_um": "no fit"}}
    result = {"status": "completed", **figures, "feedback": dict(figures),
              "tool_point_source": "x, y: the plant outputs no x_true, y_true, so ..."}
    lines = format_table(result).splitlines()
    given = ("circular deviation G, CW [", "radial deviation F (max", "radial deviation F (min)", "squareness")
    points = {line.index(".") for line in lines if line.startswith(given)}
    assert len(points) == 1  # the decimal points of the first column line up, the longest label included
    assert lines[0].rstrip().endswith("feedback") and "tool point*" in lines[0]
    assert "* the plant outputs no tool point (x_true, y_true): this column repeats the feedback" in lines
    result["tool_point_source"] = "x_true, y_true (the plant's tool point)"
    text = format_table(result)
    assert "tool point*" not in text and "repeats the feedback" not in text


@pytest.mark.parametrize("spec, words", [("circle:feed=-0.2", "trajectory circle: feed = -0.2 is out of range"),
                                         ("circle:feed_m_s=-0.2", "trajectory circle: feed_m_s = -0.2 is out"),
                                         ("square:side=1e4", "trajectory square: side = 10000.0 is out of range")])
def test_trajectory_value_errors_name_the_key_as_written(spec, words):
    from cosim.errors import ConfigError
    from cosim.trajectories import from_spec

    with pytest.raises(ConfigError) as error:
        from_spec(spec)
    assert words in str(error.value)

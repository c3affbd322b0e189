"""Mistakes caught before anything runs or is written, told in the user's words: the option they typed, the
valid choices and the nearest one (issue 26)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from cosim.cli import main
from controllers.loading import keyword_parameters
from cosim.controllers import PRESETS

QUICK = ["--stop-time", "0.01", "--no-plot"]


def error_of(capsys) -> str:
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    return captured.err


# -- sweep: the base run and every swept name and value checked once ------------------------------------------
@pytest.mark.parametrize("options, code, words", [
    (["--controller", "cc_dob", "--grid", "J_scale=1,2"], 2, ["unknown controller 'cc_dob'", "'ccc_dob'"]),
    (["--grid", "plant.J_xx=1e-4,2e-4"], 2, ["no parameter named 'J_xx'", "'J_x'"]),
    (["--grid", "controller.tau=0.01,0.02"], 2, ["no parameter named 'tau'", "'tau_s'"]),
    (["--grid", "scenario=nominal,dc_disturbanc"], 2, ["scenario='dc_disturbanc'", "'dc_disturbance'"]),
    (["--grid", "controller.tau_s=0.01,-1"], 2, ["controller.tau_s=-1", "tau_s must be > 0"]),
    (["--grid", "J_scale=1", "--stop-time", "0"], 2, ["--stop-time must be a positive number"]),
    (["--grid", "J_scale=1", "--stop-time", "2e5"], 2, ["more than the limit of 1e+08", "--max-steps 200000000"]),
])
def test_a_sweep_with_a_mistake_runs_no_point_and_keeps_the_previous_sweep(tmp_path, monkeypatch, capsys, options,
                                                                         code, words):
    monkeypatch.chdir(tmp_path)
    previous = tmp_path / "s"
    assert main(["sweep", "--grid", "J_scale=1", "--stop-time", "0.01", "--out", str(previous)]) == 0
    before = (previous / "sweep.csv").read_text()
    capsys.readouterr()
    assert main(["sweep", "--stop-time", "0.01", *options, "--out", str(previous)]) == code
    err = error_of(capsys)
    assert "the sweep was not started" in err or "--stop-time" in err
    for word in words:
        assert word in err
    assert (previous / "sweep.csv").read_text() == before
    assert json.loads((previous / "summary.json").read_text())["status"] == "completed"


def test_every_option_a_sweep_message_names_is_a_sweep_option(capsys):
    """The step budget's advice names --stop-time, --step and --max-steps: sweep has each."""
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    for option in ("--stop-time", "--step", "--max-steps", "--grid", "--random"):
        assert option in text


def test_a_sweep_that_varies_nothing_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--stop-time", "0.01", "--out", "s"]) == 2
    assert "--grid" in error_of(capsys)
    assert not (tmp_path / "s").exists()


# -- start and stop ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("stop", ["0", "-1", "nan", "inf"])
def test_a_stop_time_that_is_not_after_the_start_leaves_the_previous_result(tmp_path, capsys, stop):
    out = tmp_path / "r"
    assert main(["run", *QUICK, "--out", str(out)]) == 0
    before = (out / "summary.json").read_text()
    capsys.readouterr()
    assert main(["run", "--stop-time", stop, "--no-plot", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "--stop-time must be a positive number of seconds" in captured.err
    assert str(out) not in captured.out  # no "0 steps -> OUT" line for a refused run
    assert (out / "summary.json").read_text() == before


# -- controller names and parameters ----------------------------------------------------------------------------
def test_an_unknown_controller_parameter_names_the_nearest_and_lists_the_valid_ones(tmp_path, capsys):
    assert main(["run", *QUICK, "--controller-param", "tau=0.01", "--out", str(tmp_path / "r")]) == 2
    err = error_of(capsys)
    assert "no parameter named 'tau' (--controller-param tau=...)" in err
    assert "did you mean 'tau_s'" in err
    assert "unexpected keyword" not in err
    for name in ("tau_s", "tau_motor_s", "q_order", "ccc_gain_ratio", "bandwidth_rad_s", "kp_x"):
        assert name in err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_the_listed_parameters_are_those_each_preset_accepts(preset):
    """Every name the message lists builds the preset; a name it does not list is refused."""
    from controllers.loading import make_controller
    from cosim.control.nominal import NominalPlant
    from cosim.errors import ConfigError

    names = keyword_parameters(PRESETS[preset])
    assert "bandwidth_rad_s" in names and len(names) == len(set(names))
    for name in names:
        try:
            make_controller(preset, 1e-3, NominalPlant.canonical(), {name: None})
        except ConfigError as exc:
            assert "no parameter named" not in str(exc)
    with pytest.raises(ConfigError, match="no parameter named 'not_a_parameter'"):
        make_controller(preset, 1e-3, NominalPlant.canonical(), {"not_a_parameter": 1.0})


def test_preset_names_ignore_case_and_a_misspelled_one_gets_the_nearest(tmp_path, capsys):
    assert main(["run", *QUICK, "--controller", "2DOF", "--out", str(tmp_path / "r")]) == 0
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["status"] == "completed"
    capsys.readouterr()
    assert main(["run", *QUICK, "--controller", "cc_dob", "--out", str(tmp_path / "r2")]) == 2
    assert "did you mean 'ccc_dob'" in error_of(capsys)


@pytest.mark.parametrize("sample_time", ["1e-300", "0.0015"])
def test_a_controller_sample_time_that_is_not_a_multiple_of_the_step_is_a_clean_exit_2(tmp_path, capsys,
                                                                                      sample_time):
    assert main(["run", *QUICK, "--controller-sample-time", sample_time, "--out", str(tmp_path / "r")]) == 2
    err = error_of(capsys)
    assert "--controller-sample-time" in err and "whole multiple of the communication step (--step)" in err
    assert "AssertionError" not in err
    assert not (tmp_path / "r").exists()


def test_a_huge_controller_sample_time_is_a_clean_exit_2(tmp_path, capsys):
    assert main(["run", *QUICK, "--controller-sample-time", "1e300", "--out", str(tmp_path / "r")]) == 2
    assert "cannot be designed for a sample time of 1e+300 s" in error_of(capsys)


# -- files ------------------------------------------------------------------------------------------------------
def test_a_missing_fmu_is_not_told_to_build_the_bundled_plant(tmp_path, capsys):
    assert main(["run", *QUICK, "--fmu", str(tmp_path / "vendor.fmu"), "--out", str(tmp_path / "r")]) == 3
    err = error_of(capsys)
    assert "vendor.fmu does not exist" in err and "build-fmu" not in err
    model = tmp_path / "mymodel"
    model.mkdir()
    (model / "modelDescription.xml").write_text("<fmiModelDescription/>")
    assert main(["run", *QUICK, "--fmu", str(tmp_path / "mymodel.fmu"), "--out", str(tmp_path / "r")]) == 3
    assert f"cosim build-fmu {model}" in error_of(capsys)

"""Hostile values are messages with exit code 2, never tracebacks, and runs too long for their command are refused
by the one step budget before anything runs (issue 26)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.values import INT64_RANGE

HUGE = "9" * 400
NOMINAL = """[nominal]
kind = "rotary"
J_x = {J_x}
B_x = 0.0094
K_x = 0.49
J_y = 0.0003
B_y = 0.0091
K_y = 0.49
lead_m_per_rad = 0.00159155
u_max = 10

[mechanics]
moving_mass_x_kg = {mass}
"""


def identified(tmp_path: Path, J_x: str = "0.000436", mass: str = "20") -> Path:
    path = tmp_path / "identified.toml"
    path.write_text(NOMINAL.format(J_x=J_x, mass=mass))
    return path


def refused(capsys, *words: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for word in words:
        assert word in err
    return err


@pytest.mark.parametrize("J_x, mass, key", [(HUGE, "20", "nominal.J_x"), ("0.000436", HUGE, "mechanics.moving_mass_x_kg"),
                                            ("-" + HUGE, "20", "nominal.J_x")])
def test_integers_beyond_64_bits_in_a_toml_file_name_the_key(tmp_path, capsys, J_x, mass, key):
    path = identified(tmp_path, J_x, mass)
    assert main(["run", "--identified", str(path), "--stop-time", "0.01", "--no-plot", "--out",
                 str(tmp_path / "r")]) == 2
    refused(capsys, f"{path}: {key}", "(400 digits) is an integer beyond 64 bits")
    assert main(["analyze", "--identified", str(path), "--out", str(tmp_path / "a")]) == 2
    refused(capsys, key, "beyond 64 bits")
    assert not (tmp_path / "r").exists()


def test_the_64_bit_range_is_kept_and_its_edges_are_accepted(tmp_path):
    from cosim.config import parse_value
    from cosim.errors import ConfigError

    low, high = INT64_RANGE
    assert (low, high) == (-(2 ** 63), 2 ** 63 - 1)
    assert parse_value(str(high)) == high and parse_value(str(low)) == low
    for text in (str(high + 1), str(low - 1)):
        with pytest.raises(ConfigError, match="beyond 64 bits"):
            parse_value(text)


@pytest.mark.parametrize("command", [["run", "--param"], ["run", "--nominal"], ["run", "--controller-param"]])
def test_integers_beyond_64_bits_on_the_command_line_name_the_option(tmp_path, capsys, command):
    name = {"--param": "J_x", "--nominal": "J_x", "--controller-param": "tau_s"}[command[1]]
    assert main([*command, f"{name}={HUGE}", "--stop-time", "0.01", "--no-plot", "--out", str(tmp_path / "r")]) == 2
    refused(capsys, f"{command[1]} {name}: ", "beyond 64 bits")


def test_a_sweep_value_beyond_64_bits_names_the_axis(tmp_path, capsys):
    assert main(["sweep", "--grid", f"plant.J_x=1e-4,{HUGE}", "--out", str(tmp_path / "s")]) == 2
    refused(capsys, "--grid plant.J_x: ", "beyond 64 bits")


def test_a_nominal_model_whose_filters_overflow_is_a_message(tmp_path, capsys):
    path = identified(tmp_path, J_x="1e300")
    assert main(["analyze", "--identified", str(path), "--out", str(tmp_path / "a")]) == 2
    refused(capsys, "cannot be designed", "J_x 1e+300", "coefficients overflow")
    assert main(["run", "--nominal", "J_x=1e300", "--stop-time", "0.01", "--no-plot", "--out",
                 str(tmp_path / "r")]) == 2
    refused(capsys, "J_x 1e+300")


# -- identify ---------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("travel", ["100", "1e300"])
def test_identify_refuses_a_travel_beyond_its_step_budget_before_it_runs(tmp_path, capsys, travel):
    assert main(["identify", "--axes", "x", "--no-plot", "--travel", travel, "--out", str(tmp_path / "i")]) == 2
    refused(capsys, "the experiment of axis x would take more than 1e+06 communication steps",
            f"--travel {float(travel):g} m is in metres", "--max-steps")
    assert not (tmp_path / "i").exists()


def test_identify_checks_every_axis_before_the_first_runs(tmp_path, capsys):
    """The y axis is refused (a heavy prior makes its jogs slow: about 27 000 steps against 9 850 for x) before
    the x axis's experiment runs."""
    out = tmp_path / "i"
    assert main(["identify", "--axes", "x,y", "--no-plot", "--nominal", "J_y=0.03", "--max-steps", "20000",
                 "--out", str(out)]) == 2
    refused(capsys, "the experiment of axis y would take more than 2e+04")
    assert not out.exists()


def test_identify_max_steps_allows_a_longer_experiment(tmp_path, capsys):
    out = tmp_path / "i"
    assert main(["identify", "--axes", "x", "--no-plot", "--param", "nonlinear=false", "--max-steps", "9000",
                 "--out", str(out)]) == 2  # the default experiment takes about 9 850 steps
    refused(capsys, "more than 9e+03")
    assert main(["identify", "--axes", "x", "--no-plot", "--param", "nonlinear=false", "--max-steps", "20000",
                 "--out", str(out)]) == 0
    assert (out / "identified.toml").is_file()


def test_identify_refuses_a_step_too_long_for_its_multisine(tmp_path, capsys):
    assert main(["identify", "--axes", "x", "--no-plot", "--step", "1e300", "--out", str(tmp_path / "i")]) == 2
    refused(capsys, "--step 1e+300 s is too long for the multisine", "below 0.2 s")


# -- circular test ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("step", ["0", "nan", "-1e-3", "inf"])
def test_circular_test_refuses_a_step_that_is_not_a_positive_time(tmp_path, capsys, step):
    assert main(["circular-test", f"--step={step}", "--no-plot", "--out", str(tmp_path / "c")]) == 2
    refused(capsys, "--step must be a positive number of seconds")
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("option, value, unit", [("--feed-mm-s", "0", "mm/s"), ("--radius-mm", "-3", "mm"),
                                                 ("--accel", "nan", "m/s²")])
def test_circular_test_errors_name_the_option_typed_in_its_unit(tmp_path, capsys, option, value, unit):
    assert main(["circular-test", f"{option}={value}", "--no-plot", "--out", str(tmp_path / "c")]) == 2
    err = refused(capsys, f"{option} must be a positive number of {unit}, got {float(value):g}")
    assert "_m_s" not in err and "radius_m" not in err


def test_circular_test_refuses_a_radius_beyond_its_step_budget(tmp_path, capsys):
    assert main(["circular-test", "--radius-mm", "1e5", "--accel", "100", "--no-plot", "--out",
                 str(tmp_path / "c")]) == 2
    err = refused(capsys, "the circular test (cw, ccw) would take 5.03e+07 communication steps", "--radius-mm",
                  "--max-steps 5026")
    assert "--stop-time" not in err  # only options circular-test has
    assert not (tmp_path / "c").exists()


# -- identify with an FMU that hangs or ends the process --------------------------------------------------------
COMMAND = [sys.executable, "-c", "from cosim.cli import console_main; console_main()"]
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def faulty_fmu(tmp_path_factory) -> Path:
    from cosim.fmi.build import build_fmu

    return build_fmu(REPO / "fmus" / "faulty", tmp_path_factory.mktemp("faulty") / "faulty.fmu")


def identify_faulty(fmu: Path, out: Path, fault: int, *extra: str) -> list[str]:
    return ["identify", "--fmu", str(fmu), "--axes", "x", "--no-plot", "--param", f"fault={fault}", "--param",
            "fault_time=0.2", "--out", str(out), *extra]


def test_identify_of_an_fmu_calling_exit_says_so_and_keeps_the_previous_result(faulty_fmu, tmp_path):
    out = tmp_path / "idf"
    assert main(identify_faulty(faulty_fmu, out, 0)) == 0
    before = (out / "identified.toml").read_text()
    proc = subprocess.run(COMMAND + identify_faulty(faulty_fmu, out, 7), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 9, proc.stderr
    assert "called exit(3) (or os._exit) during an identification experiment" in proc.stderr
    assert "--isolate" in proc.stderr
    assert (out / "identified.toml").read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["idf"]  # no staging folder, no lock left


def test_identify_isolated_reports_a_crash_and_a_hang_within_its_timeout(faulty_fmu, tmp_path, capsys):
    out = tmp_path / "idf"
    assert main(identify_faulty(faulty_fmu, out, 7, "--isolate")) == 9
    refused(capsys, "axis x: the isolated process running faulty.fmu", "Identify wrote nothing")
    assert main(identify_faulty(faulty_fmu, out, 5, "--isolate", "--timeout", "2")) == 10
    err = refused(capsys, "axis x: the run exceeded its timeout of 2 s")
    assert "results up to it are kept" not in err
    assert not out.exists()
    assert main(identify_faulty(faulty_fmu, out, 0, "--timeout", "2")) == 2
    refused(capsys, "--timeout needs --isolate")

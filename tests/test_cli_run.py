"""The command line on the real FMU: through main(argv) and through the installed `cosim` script."""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main

ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "fmus" / "xytable.fmu"
REQUIRED_COLUMNS = {"time", "x_ref", "y_ref", "x", "y", "u_x", "u_y", "tracking_error", "contour_error"}
REQUIRED_SUMMARY = {"tracking_error_mean_mm", "tracking_error_max_mm", "tracking_error_rms_mm",
                    "contour_error_mean_mm", "contour_error_max_mm", "contour_error_rms_mm",
                    "contour_error_estimate_mean_mm", "steps", "step_size_s", "wall_time_s"}

pytestmark = pytest.mark.skipif(not FMU.is_file(), reason="fmus/xytable.fmu not built")


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as fh:
        header = next(csv.reader(fh))
    return header, np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def test_run_writes_the_result_directory(tmp_path):
    out = tmp_path / "run"
    code = main(["run", "--fmu", str(FMU), "--controller", "ccc_dob", "--param", "nonlinear=false",
                 "--stop-time", "0.5", "--out", str(out), "--no-plot"])
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert REQUIRED_SUMMARY <= set(summary)
    assert summary["status"] == "completed" and summary["steps"] == 500 and summary["step_size_s"] == 0.001
    assert summary["fmu"]["guid"] and summary["controller"]["name"] == "ccc_dob"
    assert summary["parameters"]["nonlinear"] is False
    header, data = read_csv(out / "timeseries.csv")
    assert REQUIRED_COLUMNS <= set(header)
    assert data.shape[0] == 501
    np.testing.assert_allclose(data[:, 0], np.arange(501) * 1e-3, rtol=1e-12, atol=0)
    # the table starts where the trajectory starts (x0, y0 set by the master)
    assert data[0, header.index("x")] == pytest.approx(data[0, header.index("x_ref")], abs=1e-6)


def test_open_loop_input_file_matches_the_closed_form_of_eq3(tmp_path):
    inputs = tmp_path / "in.csv"
    inputs.write_text('"time","u_x","u_y"\n0,2.0,-1.0\n10,2.0,-1.0\n')
    out = tmp_path / "open"
    code = main(["run", "--fmu", str(FMU), "--controller", "none", "--input", str(inputs), "--stop-time", "0.3",
                 "--param", "nonlinear=false", "--param", "encoder_resolution=0", "--out", str(out), "--no-plot"])
    assert code == 0
    header, data = read_csv(out / "timeseries.csv")
    t = data[:, 0]
    J, B, K, lead = 4.36e-4, 9.4e-3, 0.49, 0.01 / (2 * math.pi)
    # J w' + B w = K u from rest: theta = K u / B (t - J/B (1 - exp(-B t / J)))
    theta = K * 2.0 / B * (t - J / B * (1 - np.exp(-B * t / J)))
    np.testing.assert_allclose(data[:, header.index("x")], lead * theta, rtol=1e-7, atol=1e-12)
    assert set(header) >= {"theta_x", "omega_x", "theta_y", "omega_y"}  # open loop records every output


def test_config_file_with_flags_overriding(tmp_path):
    config = tmp_path / "case.toml"
    config.write_text(f'fmu = "{FMU}"\ncontroller = "p"\nstop_time = 0.2\nout = "from-config"\n'
                      '[params]\nnonlinear = false\n')
    code = main(["run", "--config", str(config), "--stop-time", "0.1", "--no-plot"])
    assert code == 0
    summary = json.loads((tmp_path / "from-config" / "summary.json").read_text())
    assert summary["steps"] == 100 and summary["controller"]["name"] == "p"
    assert summary["parameters"]["nonlinear"] is False


def test_unknown_config_key_is_refused_with_a_suggestion(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text('controler = "p"\n')
    assert main(["run", "--config", str(config)]) == 2
    assert "Did you mean 'controller'" in capsys.readouterr().err


def test_bad_toml_is_refused(tmp_path, capsys):
    config = tmp_path / "bad.toml"
    config.write_text('controller = "p\n')
    assert main(["run", "--config", str(config)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_unknown_parameter_suggests_close_matches(tmp_path, capsys):
    code = main(["run", "--fmu", str(FMU), "--param", "J_z=1e-3", "--out", str(tmp_path), "--no-plot"])
    assert code == 4
    err = capsys.readouterr().err
    assert "J_z" in err and "Did you mean" in err and "Traceback" not in err


def test_stop_time_that_is_not_whole_steps_is_refused(tmp_path, capsys):
    code = main(["run", "--fmu", str(FMU), "--controller", "none", "--stop-time", "0.0105", "--out", str(tmp_path)])
    assert code == 2
    assert "whole number" in capsys.readouterr().err


def test_installed_script_runs_info_and_run(tmp_path):
    script = shutil.which("cosim") or str(Path(sys.executable).parent / "cosim")
    info = subprocess.run([script, "info", "--fmu", str(FMU)], capture_output=True, text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    assert "u_x" in info.stdout and "encoder_resolution" in info.stdout
    run = subprocess.run([script, "run", "--fmu", str(FMU), "--stop-time", "0.05", "--out", str(tmp_path / "r"),
                          "--no-plot"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "r" / "summary.json").is_file()


def test_the_documented_example_controller_runs(tmp_path):
    out = tmp_path / "ex"
    code = main(["run", "--fmu", str(FMU), "--controller", str(ROOT / "examples" / "feedforward_p_controller.py"),
                 "--controller-param", "kp_V_per_m=300", "--param", "nonlinear=false", "--stop-time", "0.6",
                 "--out", str(out), "--no-plot"])
    assert code == 0
    header, data = read_csv(out / "timeseries.csv")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"]["parameters"] == {"kp_V_per_m": 300.0}
    # the recorded signal is the error the controller saw, in µm
    np.testing.assert_allclose(data[:, header.index("e_x_um")],
                               (data[:, header.index("x_ref")] - data[:, header.index("x")]) * 1e6, atol=1e-5)


def test_fmu_error_shows_its_own_log_and_reaches_python_logging(tmp_path, capsys, caplog):
    with caplog.at_level("ERROR", logger="cosim.fmu"):
        code = main(["run", "--fmu", str(FMU), "--param", "J_x=-1", "--out", str(tmp_path), "--no-plot"])
    assert code == 7
    err = capsys.readouterr().err
    assert "fmi2Error" in err and "J_x" in err and "-1" in err  # the FMU's own message, with the number
    assert any(r.name.startswith("cosim.fmu.") and "J_x" in r.getMessage() for r in caplog.records)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["exit_code"] == 7


def test_the_controllers_page_shows_the_example_controller_file_as_it_is():
    code = (ROOT / "examples" / "feedforward_p_controller.py").read_text()
    body = code[code.index("from cosim.controller import"):]
    assert f"```python\n{body}```" in (ROOT / "docs" / "controllers.md").read_text()


def test_the_documented_input_table_runs_open_loop_and_steps_where_it_says(tmp_path):
    out = tmp_path / "open"
    assert main(["run", "--fmu", str(FMU), "--controller", "none", "--input", str(ROOT / "examples" / "inputs.csv"),
                 "--stop-time", "2", "--out", str(out), "--no-plot"]) == 0
    header, data = read_csv(out / "timeseries.csv")
    t, u_x, u_y = data[:, 0], data[:, header.index("u_x")], data[:, header.index("u_y")]
    on = (t >= 0.1 - 1e-9) & (t < 1.0 - 1e-9)  # a repeated time is a step: the second row holds from it
    np.testing.assert_array_equal(u_x[on], 1.0)
    np.testing.assert_array_equal(u_y[on], -0.5)
    np.testing.assert_array_equal(u_x[~on], 0.0)
    assert "0.1,0.0,0.0\n0.1,1.0,-0.5" in (ROOT / "docs" / "cli.md").read_text().replace("\r", "")

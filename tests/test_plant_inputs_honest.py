"""No plant-file input silently ignored or misread: driven inputs, contradicting units, the start position, and
a lightly damped axis whose ringing the run reports at the frequency theory gives."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import ConfigError
from cosim.master.runner import RunConfig, run
from cosim.studies.check import read_timeseries


def plant_run(plant: Path, out: Path, **fields):
    return run(RunConfig(plant=plant, out=out, plot=False, progress=False, **fields))


def edited(vendor: Path, tmp_path: Path, old: str, new: str, name: str = "edited.toml") -> Path:
    text = (vendor / "linear_axes.toml").read_text()
    assert old in text
    path = tmp_path / name
    path.write_text(text.replace(old, new).replace('file = "LinearAxis.fmu"', f'file = "{vendor / "LinearAxis.fmu"}"'))
    return path


def test_a_param_on_an_input_that_signals_drive_is_refused_naming_the_signal(vendor, tmp_path, capsys):
    code = main(["run", "--plant", str(vendor / "linear_axes.toml"), "--param", "x_axis.load_force=0.5",
                 "--out", str(tmp_path / "out"), "--no-plot"])
    err = capsys.readouterr().err
    assert code == 2
    assert "x_axis.load_force is the FMU input that [signals] maps to d_x" in err
    assert "--param d_x=VALUE" in err and "--scenario dc_disturbance" in err
    assert not (tmp_path / "out").exists()


def test_a_param_on_a_command_input_is_refused(vendor, tmp_path):
    with pytest.raises(ConfigError, match="the controller drives u_x"):
        plant_run(vendor / "linear_axes.toml", tmp_path / "out", params={"x_axis.drive_force": 1.0})


def test_param_d_x_holds_a_load_on_a_plant_file(vendor, tmp_path):
    report = plant_run(vendor / "linear_axes.toml", tmp_path / "out", params={"d_x": 0.25}, stop_time_s=0.5)
    assert report.exit_code == 0
    columns = read_timeseries(tmp_path / "out" / "timeseries.csv")
    assert np.all(columns["d_x"] == 0.25) and np.all(columns["d_y"] == 0.0)
    # the observer sees the load: 0.25 x the file's gain (628.3 N per unit) / Kf (307.9 N/V) in volts at rest
    assert columns["d_hat_x"][-1] == pytest.approx(0.25 * 628.3185307179585 / 307.8760800517997, rel=0.05)


def test_sweeps_refuse_a_driven_input_up_front_and_sweep_the_load_signal(vendor, tmp_path):
    from cosim.studies.sweep.study import sweep
    from cosim.studies.sweep.points import grid_points, parse_axis

    base = RunConfig(plant=vendor / "linear_axes.toml", stop_time_s=0.5)
    with pytest.raises(ConfigError, match=r"--grid plant.x_axis.load_force: x_axis.load_force is the FMU input"):
        sweep(base, grid_points([parse_axis("plant.x_axis.load_force=0,200")]), tmp_path / "bad", workers=1,
              progress=False)
    rows = sweep(base, grid_points([parse_axis("plant.d_x=0,0.5")]), tmp_path / "good", workers=1, progress=False)
    assert [r["status"] for r in rows] == ["completed", "completed"]
    assert rows[0]["tracking_error_max_mm"] != rows[1]["tracking_error_max_mm"]


def test_a_unit_that_contradicts_the_fmus_is_refused_unless_it_says_so(vendor, tmp_path):
    old = 'x = { fmu = "x_axis", variable = "carriage_position" }'
    wrong = edited(vendor, tmp_path, old, old[:-2] + ', unit = "mm" }', "wrong.toml")
    with pytest.raises(ConfigError, match=r'unit = "mm" contradicts the unit LinearAxis.fmu declares for '
                                          r"'carriage_position'.*unit_override = true"):
        plant_run(wrong, tmp_path / "out")
    same = edited(vendor, tmp_path, old, old[:-2] + ', unit = "m" }', "same.toml")  # agrees: accepted
    assert plant_run(same, tmp_path / "out", stop_time_s=0.3).exit_code == 0
    meant = edited(vendor, tmp_path, old, old[:-2] + ', unit = "mm", unit_override = true }', "meant.toml")
    report = plant_run(meant, tmp_path / "out")  # runs as told: the loop sees x 1000 times too large
    assert report.summary["plant"]["signals"]["x"]["gain"] == pytest.approx(1e-3)
    assert report.exit_code == 15


def test_a_plant_without_a_start_mapping_warns_naming_x0_and_y0(vendor, tmp_path):
    text = (vendor / "linear_axes.toml").read_text()
    lines = [line for line in text.splitlines() if not line.startswith(("x0 =", "y0 ="))]
    path = tmp_path / "no_start.toml"
    path.write_text("\n".join(lines).replace('file = "LinearAxis.fmu"', f'file = "{vendor / "LinearAxis.fmu"}"'))
    s = plant_run(path, tmp_path / "out", timeseries_format="none").summary
    assert s["health"]["start_offset_m"] == pytest.approx(0.02, abs=1e-9)  # circle from (20, 0) mm, FMU at (0, 0)
    warning = s["warnings"][0]
    assert warning.startswith("the plant started 20 mm away from the reference's start point")
    assert "add x0 and y0 to its [signals]" in warning


SPRING = """
[plant]
name = "Two lightly damped axes: a spring to ground the nominal model does not know"
order = ["x_axis", "y_axis"]

[fmu.x_axis]
file = "{fmu}"
parameters = {{ mass = 172.0, damping = 37.8, stiffness = 83200.0 }}

[fmu.y_axis]
file = "{fmu}"
parameters = {{ mass = 118.0, damping = 31.3, stiffness = 57000.0 }}

[nominal]
kind = "linear"
mass_x = 172.0
mass_y = 118.0
damping_x = 37.8
damping_y = 31.3
force_constant_x = 307.9
force_constant_y = 307.9

[signals]
u_x = {{ fmu = "x_axis", variable = "drive_force", gain = 307.9, gain_unit = "N/V" }}
u_y = {{ fmu = "y_axis", variable = "drive_force", gain = 307.9, gain_unit = "N/V" }}
x = {{ fmu = "x_axis", variable = "carriage_position" }}
y = {{ fmu = "y_axis", variable = "carriage_position" }}
x0 = {{ fmu = "x_axis", variable = "start_position" }}
y0 = {{ fmu = "y_axis", variable = "start_position" }}
"""


def test_a_lightly_damped_axis_rings_at_the_closed_loop_frequency(vendor, tmp_path):
    """``p`` on a mass (172 kg) with a spring to ground (83.2 kN/m, 3.5 Hz, damping ratio 0.005): the loop
    closes ``m s^2 + c s + k + Kp Kf`` (4.73 Hz, damping ratio 0.004), which the design check cannot see
    (it knows no spring) but finds the loop on the undamped mass poorly damped."""
    path = tmp_path / "spring.toml"
    path.write_text(SPRING.format(fmu=vendor / "LinearAxis.fmu"))
    report = plant_run(path, tmp_path / "out", controller="p", timeseries_format="none")
    s = report.summary
    kp = s["controller"]["parameters"]["kp_x"]
    expected_Hz = math.sqrt((83200.0 + kp * 307.9) / 172.0) / (2 * math.pi)
    oscillation = s["health"]["axes"]["x"]["oscillation"]
    assert oscillation is not None
    assert oscillation["frequency_Hz"] == pytest.approx(expected_Hz, abs=0.1)
    assert any(w.startswith(f"the x error oscillates at {oscillation['frequency_Hz']:.3g} Hz") for w in s["warnings"])
    assert s["design_check"]["verdict"] == "poorly damped"
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["health"]["axes"]["x"]["oscillation"]

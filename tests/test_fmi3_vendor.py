"""An FMI 3.0 vendor-style stage (pythonfmu3, its own names, units and types) through a plant file.

``tests/vendor_models/stage3.py`` is the physics of xytable.fmu with ``nonlinear=false`` (J dω/dt + B ω = τ,
solved exactly over each step), exported as FMI 3.0 with torques in mN.m (from a Float64Type), inertia in
g.cm2, damping in mN.m.s/rad, carriage positions in mm and motor angles in deg. Run through
``stage3.toml`` it must agree with xytable.fmu's linear mode (``nonlinear=false, encoder_resolution=0``),
driven by the same controller settings through a plant file of its own, to 1e-6 mm in the mean and
maximum errors, for ``ccc_dob`` and ``2dof`` in all three scenarios. The two differ only by rounding (the
vendor model computes in its own units and in Python): the positions differ by
~1e-11 m, the error statistics by less than 1e-8 mm (``benchmarks/bench_fmi3.py --agreement`` prints them).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.fmi import FmuArchive
from cosim.master.runner import RunConfig, run
from vendor_models.build import HERE, build_model3
from plant_files import NOMINAL_TOML

pytest.importorskip("pythonfmu3")
ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "fmus" / "xytable.fmu"
TOLERANCE_MM = 1e-6
METRICS = ("tracking_error_mean_mm", "tracking_error_max_mm", "contour_error_mean_mm", "contour_error_max_mm")

NATIVE_PLANT = """
[plant]
name = "xytable.fmu, linear mode"
[fmu.table]
file = "{fmu}"
parameters = {{ nonlinear = false, encoder_resolution = 0.0 }}
{nominal}[signals]
u_x = "u_x"
u_y = "u_y"
d_x = "d_x"
d_y = "d_y"
x = "x"
y = "y"
theta_x = "theta_x"
theta_y = "theta_y"
x0 = "x0"
y0 = "y0"
[model_parameters]
J_x = "J_x"
J_y = "J_y"
B_x = "B_x"
B_y = "B_y"
"""


@pytest.fixture(scope="module")
def stage3(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("stage3")
    build_model3("stage3.py", folder)
    (folder / "stage3.toml").write_text((HERE / "stage3.toml").read_text())
    (folder / "native.toml").write_text(NATIVE_PLANT.format(fmu=FMU.as_posix(), nominal=NOMINAL_TOML))
    return folder


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def series(out: Path) -> dict[str, np.ndarray]:
    with (out / "timeseries.csv").open() as fh:
        header = next(csv.reader(fh))
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
    return {name: data[:, k] for k, name in enumerate(header)}


@pytest.mark.skipif(not FMU.is_file(), reason="fmus/xytable.fmu not built")
@pytest.mark.parametrize("scenario", ["nominal", "dc_disturbance", "model_error"])
@pytest.mark.parametrize("controller", ["ccc_dob", "2dof"])
def test_the_fmi3_stage_agrees_with_the_linear_xytable(stage3, tmp_path, controller, scenario):
    reports = {}
    for name in ("native", "stage3"):
        reports[name] = run(RunConfig(plant=stage3 / f"{name}.toml", controller=controller, scenario=scenario,
                                      out=tmp_path / name, plot=False, progress=False))
        assert reports[name].outcome.error is None, reports[name].outcome.error
    native, vendor = summary(tmp_path / "native"), summary(tmp_path / "stage3")
    assert vendor["fmu"]["fmi_version"] == "3.0" and native["fmu"]["fmi_version"] == "2.0"
    assert vendor["steps"] == native["steps"] > 2000  # the whole canonical circle
    for key in METRICS:
        assert abs(vendor[key] - native[key]) <= TOLERANCE_MM, (key, vendor[key], native[key])
    assert native["contour_error_max_mm"] > 1e-4  # a non-trivial comparison
    a, b = series(tmp_path / "native"), series(tmp_path / "stage3")
    for name, atol in (("x", 1e-9), ("y", 1e-9), ("theta_x", 1e-6)):  # 1 nm; 1 µrad = 1.6 nm of table travel
        np.testing.assert_allclose(b[name], a[name], rtol=0, atol=atol, err_msg=name)
    if scenario == "dc_disturbance":
        assert np.all(b["d_x"] == a["d_x"]) and np.any(a["d_x"] != 0.0)


def test_integer_and_boolean_outputs_of_an_fmi3_fmu_are_recorded(stage3, tmp_path):
    fmu = stage3 / "XYStage3.fmu"
    commands = tmp_path / "u.csv"
    commands.write_text("time,drive_torque_x,drive_torque_y\n0,300.0,0\n1,300.0,0\n")
    out = tmp_path / "open"
    assert main(["run", "--fmu", str(fmu), "--controller", "none", "--input", str(commands), "--stop-time", "0.5",
                 "--no-plot", "--out", str(out)]) == 0
    data = series(out)
    angle_rad = np.radians(data["motor_angle_x"])
    np.testing.assert_array_equal(data["revolutions_x"], np.floor(angle_rad / (2 * np.pi)))
    assert data["revolutions_x"][-1] >= 1  # it turned
    assert data["at_rest"][0] == 1.0 and np.all(data["at_rest"][1:] == 0.0)


def test_terminate_simulation_stops_the_run_keeping_the_rows(stage3, tmp_path, capsys):
    out = tmp_path / "limit"
    code = main(["run", "--plant", str(stage3 / "stage3.toml"), "--controller", "ccc", "--param",
                 "travel_limit=19.5", "--no-plot", "--out", str(out)])  # the circle starts at x = 20 mm
    err = capsys.readouterr().err
    assert code == 14, err
    assert "terminateSimulation = true" in err and "travel limit of 19.5 mm" in err
    result = summary(out)
    assert result["status"] == "failed" and result["exit_code"] == 14
    rows = series(out)
    assert 0 < len(rows["time"]) < result["steps_planned"]
    assert rows["x"][0] * 1e3 > 19.5  # the dwell at the start point is beyond the limit: the first step ends it


def test_a_pythonfmu3_fmu_that_needs_its_tool_runs_with_a_warning(stage3, tmp_path, capsys, caplog):
    tool = tmp_path / "tool"
    fmu = build_model3("stage3.py", tool, needsExecutionTool=True)  # pythonfmu3's default export
    (tool / "stage3.toml").write_text((stage3 / "stage3.toml").read_text())
    assert main(["info", "--fmu", str(fmu)]) == 0
    text = capsys.readouterr().out
    assert "cosim cannot run this FMU here" not in text and "warning        it says needsExecutionTool=true" in text
    runs = {}
    for name, folder in (("tool", tool), ("standalone", stage3)):
        out = tmp_path / f"run_{name}"
        caplog.clear()
        with caplog.at_level("WARNING", logger="cosim.fmu"):
            assert main(["run", "--plant", str(folder / "stage3.toml"), "--controller", "2dof", "--no-plot",
                         "--out", str(out)]) == 0
        runs[name] = (caplog.text, series(out))
    assert "needsExecutionTool=true" in runs["tool"][0] and "needsExecutionTool" not in runs["standalone"][0]
    for column, values in runs["standalone"][1].items():
        assert np.array_equal(runs["tool"][1][column], values), column  # the flag changes nothing else
    with FmuArchive(fmu, runnable=False) as archive:
        assert not archive.run_problems and archive.run_warnings
        assert "--no-external-tool" in archive.instantiation_hint()
    with FmuArchive(stage3 / "XYStage3.fmu", runnable=False) as archive:
        assert not archive.run_warnings and archive.instantiation_hint() == ""


"""Plant files on the compiled loop give the Python loop's results bit for bit.

Each plant structure of the docs (one FMU with converted signals, one FMU per axis, inputs fed by several
signals, connected FMUs, stepped both ways round) runs twice, with the native helpers and with
``COSIM_NATIVE=0`` (:class:`cosim.plants.mapped.MappedPlant` in Python); every value of the time series must be
the same. The structures are built on the bundled ``xytable.fmu`` (FMI 2.0, C) and on the vendor-style
pythonfmu FMUs of ``tests/vendor_models`` (FMI 2.0 and 3.0).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from cosim import native
from cosim.controllers.loading import make_controller
from cosim.master.algorithm import Master, SignalMap
from cosim.master.runner import RunConfig, run
from cosim.plants import mapped
from cosim.plants.units import Affine
from fakes import Keep
from plant_files import NOMINAL_TOML

REPO = Path(__file__).resolve().parents[1]
FMU = REPO / "fmus" / "xytable.fmu"
pytestmark = [pytest.mark.skipif(native.library() is None, reason="no C compiler for the native helpers"),
              pytest.mark.skipif(not FMU.is_file(), reason="fmus/xytable.fmu not built")]

NOMINAL = NOMINAL_TOML

#: Plant files over xytable.fmu, one per structure (the FMU's file name is filled in).
XYTABLE_PLANTS = {
    # one FMU, every X signal with its sign flipped: the loop is the same, the conversions are not the identity
    "one_fmu_signs": """
[plant]
name = "signs"
[fmu.table]
file = "{fmu}"
parameters = {{ nonlinear = false }}
{nominal}
[signals]
u_x = {{ variable = "u_x", sign = -1 }}
u_y = "u_y"
d_x = {{ variable = "d_x", sign = -1 }}
d_y = "d_y"
x = {{ variable = "x", sign = -1 }}
y = "y"
theta_x = {{ variable = "theta_x", sign = -1 }}
theta_y = "theta_y"
x0 = {{ variable = "x0", sign = -1 }}
y0 = "y0"
[model_parameters]
J_x = "J_x"
J_y = "J_y"
B_x = "B_x"
B_y = "B_y"
""",
    # one instance per axis, commands through a gain
    "one_per_axis": """
[plant]
name = "one per axis"
order = ["ax", "ay"]
[fmu.ax]
file = "{fmu}"
[fmu.ay]
file = "{fmu}"
parameters = {{ J_y = 3.3e-4 }}
{nominal}
[signals]
u_x = {{ fmu = "ax", variable = "u_x", gain = 1.25 }}
u_y = {{ fmu = "ay", variable = "u_y", gain = 0.8 }}
d_x = {{ fmu = "ax", variable = "d_x" }}
d_y = {{ fmu = "ay", variable = "d_y" }}
x = {{ fmu = "ax", variable = "x" }}
y = {{ fmu = "ay", variable = "y" }}
theta_x = {{ fmu = "ax", variable = "theta_x" }}
theta_y = {{ fmu = "ay", variable = "theta_y" }}
x0 = {{ fmu = "ax", variable = "x0" }}
y0 = {{ fmu = "ay", variable = "y0" }}
[model_parameters]
J_x = {{ fmu = "ax", variable = "J_x" }}
J_y = {{ fmu = "ay", variable = "J_y" }}
B_x = {{ fmu = "ax", variable = "B_x" }}
B_y = {{ fmu = "ay", variable = "B_y" }}
""",
    # the load and the command summed onto one input
    "summed_inputs": """
[plant]
name = "summed"
[fmu.table]
file = "{fmu}"
{nominal}
[signals]
u_x = "u_x"
u_y = "u_y"
d_x = {{ variable = "u_x", gain = 2.0, gain_unit = "V.N-1.m-1" }}
d_y = {{ variable = "u_y", gain = -3.0, gain_unit = "V.N-1.m-1" }}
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
""",
    # two instances in a loop of connections (one of them one step late), one input fed by a signal and a
    # connection
    "connected": """
[plant]
name = "connected"
order = [{order}]
[fmu.a]
file = "{fmu}"
[fmu.b]
file = "{fmu}"
{nominal}
[signals]
u_x = {{ fmu = "a", variable = "u_x" }}
u_y = {{ fmu = "b", variable = "u_y" }}
d_x = {{ fmu = "a", variable = "d_x" }}
d_y = {{ fmu = "b", variable = "d_y" }}
x = {{ fmu = "a", variable = "x" }}
y = {{ fmu = "b", variable = "y" }}
theta_x = {{ fmu = "a", variable = "theta_x" }}
theta_y = {{ fmu = "b", variable = "theta_y" }}
x0 = {{ fmu = "a", variable = "x0" }}
y0 = {{ fmu = "b", variable = "y0" }}
[model_parameters]
J_x = {{ fmu = "a", variable = "J_x" }}
J_y = {{ fmu = "b", variable = "J_y" }}
B_x = {{ fmu = "a", variable = "B_x" }}
B_y = {{ fmu = "b", variable = "B_y" }}

[[connections]]
from = "a.omega_x"
to = "b.d_y"
gain = 2e-4
gain_unit = "N.m.s/rad"

[[connections]]
from = "b.omega_y"
to = "a.d_x"
gain = -1e-4
gain_unit = "N.m.s/rad"
""",
}


def xytable_plant(folder: Path, structure: str, order: str = '"a", "b"', fmu: Path = FMU,
                  second_fmu: Path | None = None) -> Path:
    """The plant file of ``structure``; ``second_fmu`` for the second instance (``[fmu.b]``, ``[fmu.ay]``)."""
    text = XYTABLE_PLANTS[structure].format(fmu=fmu, nominal=NOMINAL, order=order)
    if second_fmu is not None:
        for name in ("b", "ay"):
            text = text.replace(f'[fmu.{name}]\nfile = "{fmu}"', f'[fmu.{name}]\nfile = "{second_fmu}"')
    path = folder / f"{structure}.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def xytable3(tmp_path_factory) -> Path:
    """The FMI 3.0 build of the bundled table (the same model.c)."""
    from cosim.fmi.build import build_fmu

    return build_fmu(REPO / "fmus" / "xytable", tmp_path_factory.mktemp("fmi3") / "xytable3.fmu", fmi_version="3.0")


def both_ways(tmp_path: Path, monkeypatch, **fields) -> tuple[np.ndarray, np.ndarray]:
    """The time series with the native helpers and in Python; asserts which loop each took."""
    results = []
    for setting, loop in (("1", "compiled"), ("0", "python")):
        monkeypatch.setenv("COSIM_NATIVE", setting)
        out = tmp_path / loop
        report = run(RunConfig(out=out, plot=False, progress=False, timeseries_format="npy", **fields))
        assert report.outcome.error is None, report.outcome.error
        summary = json.loads((out / "summary.json").read_text())
        assert summary["loop"] == loop
        results.append(np.load(out / "timeseries.npy"))
    return results[0], results[1]


@pytest.mark.parametrize("structure, order", [("one_fmu_signs", ""), ("one_per_axis", ""), ("summed_inputs", ""),
                                              ("connected", '"a", "b"'), ("connected", '"b", "a"')])
@pytest.mark.parametrize("controller, scenario", [("ccc_dob", "dc_disturbance"), ("2dof", "model_error"),
                                                  ("p", "nominal")])
def test_xytable_plant_files_compiled_equal_python(tmp_path, monkeypatch, structure, order, controller, scenario):
    plant = xytable_plant(tmp_path, structure, order)
    fast, slow = both_ways(tmp_path, monkeypatch, plant=plant, controller=controller, scenario=scenario,
                           stop_time_s=0.5)
    assert fast.shape == slow.shape and fast.shape[0] == 501
    np.testing.assert_array_equal(fast, slow)
    assert np.ptp(fast[:, 1]) > 1e-3  # the reference moved: not a trivial run


@pytest.mark.parametrize("structure", ["one_per_axis", "connected"])
def test_fmi3_and_mixed_fmi2_fmi3_plant_files_compiled_equal_python(tmp_path, monkeypatch, xytable3, structure):
    for name, (first, second) in {"fmi3": (xytable3, xytable3), "mixed": (FMU, xytable3)}.items():
        plant = xytable_plant(tmp_path, structure, fmu=first, second_fmu=second)
        fast, slow = both_ways(tmp_path / name, monkeypatch, plant=plant, controller="ccc_dob",
                               scenario="dc_disturbance", stop_time_s=0.3)
        np.testing.assert_array_equal(fast, slow)


def test_an_open_loop_plant_file_runs_compiled_with_the_python_results(tmp_path, monkeypatch):
    commands = tmp_path / "u.csv"
    commands.write_text("time,u_x,u_y\n0,1.0,-0.5\n0.1,-2.0,0.5\n1,-2.0,0.5\n")
    plant = xytable_plant(tmp_path, "connected")
    fast, slow = both_ways(tmp_path, monkeypatch, plant=plant, controller="none", input_csv=commands,
                           stop_time_s=0.3)
    np.testing.assert_array_equal(fast, slow)


def failing_both_ways(tmp_path: Path, monkeypatch, plant: Path, controller: str, stop_time_s: float,
                      **config) -> tuple[int, str, np.ndarray, dict]:
    """Run ``plant`` compiled and in Python, assert both stop alike (exit code, error, rows), and return the
    compiled run's (exit code, error, rows, summary)."""
    runs = []
    for setting in ("1", "0"):
        monkeypatch.setenv("COSIM_NATIVE", setting)
        out = tmp_path / setting
        report = run(RunConfig(plant=plant, controller=controller, out=out, plot=False, progress=False,
                               timeseries_format="npy", stop_time_s=stop_time_s, **config))
        runs.append((report.exit_code, str(report.outcome.error), np.load(out / "timeseries.npy"),
                     json.loads((out / "summary.json").read_text())))
    (code, error, rows, summary), (py_code, py_error, py_rows, py_summary) = runs
    assert summary["loop"] == "compiled" and py_summary["loop"] == "python"
    assert code == py_code != 0 and error == py_error
    np.testing.assert_array_equal(rows, py_rows)
    return code, error, rows, summary


FAULTY_PLANT = """
[plant]
name = "one per axis, the Y one failing"
order = ["ax", "ay"]
[fmu.ax]
file = "{fmu}"
[fmu.ay]
file = "{fmu}"
parameters = {{ fault = {fault}, fault_time = 0.2 }}
{nominal}
[signals]
u_x = {{ fmu = "ax", variable = "u_x", gain = 1.25 }}
u_y = {{ fmu = "ay", variable = "u_y" }}
d_x = {{ fmu = "ax", variable = "d_x" }}
d_y = {{ fmu = "ay", variable = "d_y" }}
x = {{ fmu = "ax", variable = "x" }}
y = {{ fmu = "ay", variable = "y" }}
x0 = {{ fmu = "ax", variable = "x0" }}
y0 = {{ fmu = "ay", variable = "y0" }}
"""


@pytest.mark.parametrize("fault", [1, 2, 3])  # fmi2Discard, fmi2Error, fmi2Fatal in the second instance's step
def test_a_failing_instance_stops_the_compiled_loop_where_the_python_loop_stops(tmp_path, monkeypatch, fault):
    from cosim.fmi.build import build_fmu

    faulty = build_fmu(REPO / "fmus" / "faulty", tmp_path / "faulty.fmu")
    plant = tmp_path / "faulty.toml"
    plant.write_text(FAULTY_PLANT.format(fmu=faulty, nominal=NOMINAL, fault=fault))
    _, error, rows, _ = failing_both_ways(tmp_path, monkeypatch, plant, "ccc_dob", 0.4)
    assert "ay" in error
    assert rows.shape[0] == 201  # up to the step that failed, t = 0.2 s


THREE_INSTANCES = """
[plant]
name = "one per axis and a third driven by X that loads Y, one of them failing"
order = ["ax", "ay", "az"]
[fmu.ax]
file = "{fmu}"
{ax}
[fmu.ay]
file = "{fmu}"
{ay}
[fmu.az]
file = "{fmu}"
{az}
{nominal}
[signals]
u_x = {{ fmu = "ax", variable = "u_x" }}
u_y = {{ fmu = "ay", variable = "u_y" }}
x = {{ fmu = "ax", variable = "x" }}
y = {{ fmu = "ay", variable = "y" }}

[[connections]]
from = "ax.x"
to = "az.u_x"
gain = 50.0
gain_unit = "V/m"

[[connections]]
from = "az.x"
to = "ay.d_y"
gain = 1e-3
gain_unit = "N.m/m"
"""


@pytest.mark.parametrize("failing", ["ax", "az"])  # the first and the third of three (the second: above)
def test_a_failing_first_or_third_instance_stops_the_compiled_loop_where_the_python_loop_stops(
        tmp_path, monkeypatch, failing):
    from cosim.fmi.build import build_fmu

    faulty = build_fmu(REPO / "fmus" / "faulty", tmp_path / "faulty.fmu")
    fault = "parameters = { fault = 2, fault_time = 0.1 }"
    plant = tmp_path / "three.toml"
    plant.write_text(THREE_INSTANCES.format(fmu=faulty, nominal=NOMINAL,
                                            **{name: fault if name == failing else "" for name in ("ax", "ay", "az")}))
    _, error, rows, _ = failing_both_ways(tmp_path, monkeypatch, plant, "ccc", 0.2)
    assert failing in error and "fmi2DoStep" in error
    assert rows.shape[0] == 101  # up to the step that failed, t = 0.1 s


ONE_MOTOR_ANGLE_NAN = """
[plant]
name = "a motor angle on X, one that is NaN on Y"
order = ["ax", "ay", "aw"]
[fmu.ax]
file = "{fmu}"
[fmu.ay]
file = "{fmu}"
[fmu.aw]
file = "{fmu}"
parameters = {{ fault = 4, fault_time = 0.0 }}
{nominal}
[signals]
u_x = {{ fmu = "ax", variable = "u_x" }}
u_y = {{ fmu = "ay", variable = "u_y" }}
x = {{ fmu = "ax", variable = "x" }}
y = {{ fmu = "ay", variable = "y" }}
theta_x = {{ fmu = "ax", variable = "x", gain = 628.0, gain_unit = "rad/m" }}
theta_y = {{ fmu = "aw", variable = "y", gain = 628.0, gain_unit = "rad/m" }}
"""


def test_one_motor_angle_that_is_nan_leaves_the_observer_on_the_scales_as_in_python(tmp_path, monkeypatch):
    """dob_sensor = auto takes the motor encoders only when both angles are finite: with theta_y NaN the first
    sample observes the scales, and the run stops at that row with its command (compiled as in Python)."""
    from cosim.fmi.build import build_fmu

    faulty = build_fmu(REPO / "fmus" / "faulty", tmp_path / "faulty.fmu")
    plant = tmp_path / "nan_angle.toml"
    plant.write_text(ONE_MOTOR_ANGLE_NAN.format(fmu=faulty, nominal=NOMINAL))
    _, error, rows, summary = failing_both_ways(tmp_path, monkeypatch, plant, "ccc_dob", 0.05,
                                                controller_params={"dob_sensor": "auto"})
    assert rows.shape[0] == 1 and "theta_y" in error
    columns = summary["columns"]
    assert np.isfinite(rows[0, columns.index("u_x")]) and np.isfinite(rows[0, columns.index("u_y")])


def test_conversions_with_offsets_are_applied_as_in_python(tmp_path, monkeypatch):
    """Unit offsets (°C-like) on inputs, outputs and connections: the plant files above have none."""
    from cosim.control.nominal import NominalPlant
    from cosim.plants.plantfile import load_plant_file
    from cosim.trajectories import canonical_circle

    def shifted(route_or_connection, offset):
        a = route_or_connection.affine
        return dataclasses.replace(route_or_connection, affine=Affine(a.gain, a.offset + offset))

    rows = []
    for setting in ("1", "0"):
        monkeypatch.setenv("COSIM_NATIVE", setting)
        with load_plant_file(xytable_plant(tmp_path, "connected")) as description:
            inputs = {name: shifted(r, 0.25) for name, r in description.inputs.items()}
            outputs = {name: shifted(r, -1e-3) for name, r in description.outputs.items()}
            connections = [shifted(c, 0.125) for c in description.connections]
            plant = mapped.MappedPlant(description.fmus, inputs, outputs, connections,
                                       input_names=description.input_names, output_names=description.output_names)
            keep = Keep()
            master = Master(plant, 1e-3, 0.3, make_controller("ccc", 1e-3, NominalPlant.canonical()),
                            canonical_circle(), observers=[keep], signals=SignalMap())
            outcome = master.run({})
            assert outcome.error is None and master.loop == ("compiled" if setting == "1" else "python")
            rows.append(np.vstack(keep.parts))
    np.testing.assert_array_equal(rows[0], rows[1])


def test_the_compiled_plant_loop_transcribes_the_present_python_code():
    """fast_loop.c's mapped_* functions transcribe MappedPlant's per-step methods. After a change to them, change
    fast_loop.c the same way and set TRANSCRIBED_FINGERPRINT in cosim/plants/mapped.py to the value below. Whether
    the change is right is for tests/test_mapped_closed_form.py to say (the conversions, sums and stepping order
    against a hand computation)."""
    assert native.code_fingerprint(mapped.TRANSCRIBED) == mapped.TRANSCRIBED_FINGERPRINT


def test_a_changed_plant_loop_falls_back_to_python(tmp_path, monkeypatch):
    monkeypatch.setattr(mapped, "TRANSCRIBED_FINGERPRINT", "not the code's")
    plant = xytable_plant(tmp_path, "one_per_axis")
    out = tmp_path / "run"
    report = run(RunConfig(plant=plant, controller="ccc", out=out, plot=False, progress=False, stop_time_s=0.05))
    assert report.outcome.error is None
    assert json.loads((out / "summary.json").read_text())["loop"] == "python"


# -------------------------------------------------------------------------------------- vendor FMUs (pythonfmu)

VENDOR_CASES = [
    ("torque_table.toml", "ccc_dob", "dc_disturbance"),   # one FMU: gains, mm and deg by the FMU's units
    ("torque_table.toml", "2dof", "model_error"),
    ("linear_axes.toml", "ccc", "dc_disturbance"),        # one per axis
    ("amplifier_table.toml", "ccc_dob", "dc_disturbance"),  # two connected FMUs
    ("amplifier_table_summed.toml", "ccc_dob", "dc_disturbance"),  # a signal and a connection on one input
]


@pytest.mark.parametrize("plant_file, controller, scenario", VENDOR_CASES)
def test_vendor_plant_files_compiled_equal_python(vendor, tmp_path, monkeypatch, plant_file, controller, scenario):
    pytest.importorskip("pythonfmu")
    if plant_file == "amplifier_table_summed.toml":
        text = (vendor / "amplifier_table.toml").read_text()
        for axis in "xy":
            text = text.replace(f'd_{axis} = {{ fmu = "table", variable = "load_{axis}", scale = 1.0 }}',
                                f'd_{axis} = {{ fmu = "table", variable = "tau_{axis}" }}')
        (vendor / plant_file).write_text(text)
    fast, slow = both_ways(tmp_path, monkeypatch, plant=vendor / plant_file, controller=controller,
                           scenario=scenario, stop_time_s=0.4)
    np.testing.assert_array_equal(fast, slow)
    assert np.ptp(fast[:, 1]) > 1e-3


# ------------------------------------------------------------------------------------------------ --isolate

@pytest.mark.parametrize("structure", ["one_fmu_signs", "connected"])
def test_an_isolated_plant_file_steps_compiled_chunks_in_one_child_with_the_same_results(tmp_path, structure):
    plant = xytable_plant(tmp_path, structure)
    runs = []
    for isolate in (False, True):
        out = tmp_path / f"isolate-{isolate}"
        report = run(RunConfig(plant=plant, controller="ccc_dob", scenario="dc_disturbance", out=out, plot=False,
                               progress=False, timeseries_format="npy", stop_time_s=0.5, isolate=isolate))
        assert report.outcome.error is None, report.outcome.error
        runs.append((np.load(out / "timeseries.npy"), json.loads((out / "summary.json").read_text())))
    (direct, direct_summary), (isolated, isolated_summary) = runs
    assert direct_summary["loop"] == isolated_summary["loop"] == "compiled"
    assert isolated_summary["isolate"] is True
    np.testing.assert_array_equal(isolated, direct)


def test_a_crash_of_one_instance_of_an_isolated_plant_file_keeps_the_rows_before_it(tmp_path):
    from cosim.errors import FmuCrash
    from cosim.fmi.build import build_fmu

    faulty = build_fmu(REPO / "fmus" / "faulty", tmp_path / "faulty.fmu")
    plant = tmp_path / "crashing.toml"
    plant.write_text(FAULTY_PLANT.format(fmu=faulty, nominal=NOMINAL, fault=6))  # segfault in ay's step at 0.2 s
    healthy = tmp_path / "healthy.toml"
    healthy.write_text(FAULTY_PLANT.format(fmu=faulty, nominal=NOMINAL, fault=0))
    common = dict(controller="ccc_dob", plot=False, progress=False, timeseries_format="npy", stop_time_s=0.4,
                  isolate=True, timeout_s=60.0)
    report = run(RunConfig(plant=plant, out=tmp_path / "crash", **common))
    assert isinstance(report.outcome.error, FmuCrash) and report.exit_code == FmuCrash.exit_code
    message = str(report.outcome.error)
    assert "crashing.toml" in message and "fmi2DoStep(t=0.2 s" in message and "(step 200)" in message
    run(RunConfig(plant=healthy, out=tmp_path / "healthy", **common))
    kept, reference = (np.load(tmp_path / name / "timeseries.npy") for name in ("crash", "healthy"))
    assert kept.shape[0] == 201  # the rows up to the one whose step crashed, as in process
    np.testing.assert_array_equal(kept, reference[:201])


def python_only_plant(path: str):
    """A plant file's plant for an isolated child, without a compiled loop (as after a changed fingerprint)."""
    from cosim.plants.plantfile.description import plant_in_child

    plant, close = plant_in_child(path, {})
    plant.compiled_loop = lambda *args, **kwargs: None
    return plant, close


def test_an_isolated_plant_without_a_compiled_loop_steps_per_request_with_the_same_results(tmp_path):
    import functools

    from cosim.control.nominal import NominalPlant
    from cosim.fmi.isolation import IsolatedPlant
    from cosim.plants.plantfile import load_plant_file
    from cosim.trajectories import canonical_circle

    path = xytable_plant(tmp_path, "connected")
    runs = []
    for isolated in (False, True):
        with load_plant_file(path) as description:
            plant = description.build_plant()
            if isolated:
                plant = IsolatedPlant.of_plant(functools.partial(python_only_plant, str(path)), plant.input_names,
                                               plant.output_names, path, "connected", plant.describe(), native=True)
            keep = Keep()
            master = Master(plant, 1e-3, 0.2, make_controller("ccc", 1e-3, NominalPlant.canonical()),
                            canonical_circle(), observers=[keep])
            outcome = master.run({})
            assert outcome.error is None
            runs.append((master.loop, np.vstack(keep.parts)))
    assert [loop for loop, _ in runs] == ["compiled", "python"]
    np.testing.assert_array_equal(runs[1][1], runs[0][1])

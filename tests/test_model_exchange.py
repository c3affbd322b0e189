"""Model Exchange FMUs, integrated by CVode inside each communication step.

* ``cosim build-fmu --model-exchange`` builds of the project's own models: the ME xytable agrees with its CS
  build (the linear plant solved exactly, the nonlinear one at a 1 µs internal step) within the solver's
  tolerance; the ME harmonic oscillator (fmus/oscillator) matches its closed form within 1e-3 (and far better).
* FMI 3.0 Model Exchange models of pythonfmu3: a bouncing ball (tests/vendor_models/bouncing_ball3.py) bounces
  at its closed-form impact times (state events); a ramp (switched_ramp3.py) turns round exactly at a time
  event between two communication points.
* Which interface runs: CS when both exist, unless ``--interface me``; an ME-only FMU runs as ME.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import FmuFileError
from cosim.fmi import FmuArchive, FmuSlave
from cosim.fmi.build import build_fmu

ROOT = Path(__file__).resolve().parents[1]
STEP_S = 1e-3
NO_QUANTISATION = {"encoder_resolution": 0.0}


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("me_builds")
    return {name: build_fmu(ROOT / "fmus" / name, folder / f"{name}-me.fmu", model_exchange=True)
            for name in ("xytable", "oscillator")}


def open_loop(fmu: Path, inputs: dict[str, np.ndarray], outputs: list[str], parameters: dict, step_s: float,
              interface: str | None = None, tolerance: float | None = None) -> np.ndarray:
    """The outputs at t = 0, h, 2h, ... with ``inputs`` (one row per step) held over each step."""
    names = list(inputs)
    n = len(next(iter(inputs.values()))) if inputs else 0
    with FmuArchive(fmu, interface=interface, tolerance=tolerance) as archive:
        slave = FmuSlave(archive, inputs=names, outputs=outputs)
        slave.start(0.0, None, parameters)
        block = np.zeros((n + 1, len(names) + len(outputs)))
        for column, name in enumerate(names):
            block[:n, column] = inputs[name]
        slave.bind(block, 0, len(names))
        slave.read_outputs(0)
        try:
            for k in range(n):
                slave.write_inputs(k)
                slave.do_step(k * step_s, step_s)
                slave.read_outputs(k + 1)
        finally:
            slave.close()
    return block[:, len(names):]


def commands(n: int) -> dict[str, np.ndarray]:
    """A command that changes every 20 steps (the held inputs jump at communication points)."""
    k = np.arange(n)
    return {"u_x": 1.5 * np.sign(np.sin(2 * np.pi * k / 40)) + 0.2, "u_y": -0.8 * np.cos(2 * np.pi * k / 60)}


@pytest.mark.parametrize("tolerance", [1e-6, 1e-8])
def test_the_linear_me_xytable_agrees_with_its_exact_cs_build_within_the_tolerance(built, tolerance):
    parameters = {"nonlinear": False, **NO_QUANTISATION}
    u = commands(150)
    cs = open_loop(built["xytable"], u, ["x", "y"], parameters, STEP_S)
    me = open_loop(built["xytable"], u, ["x", "y"], parameters, STEP_S, interface="me", tolerance=tolerance)
    scale = np.max(np.abs(cs))
    assert scale > 1e-3  # it moved
    assert np.max(np.abs(me - cs)) <= 100 * tolerance * scale  # measured: 20 (1e-6) and 51 (1e-8) x tol x scale


def test_the_nonlinear_me_xytable_agrees_with_the_cs_build_at_a_fine_internal_step(built):
    tolerance = 1e-8
    u = commands(100)
    fine = open_loop(built["xytable"], u, ["x", "y"], {**NO_QUANTISATION, "internal_step": 1e-6}, STEP_S)
    me = open_loop(built["xytable"], u, ["x", "y"], NO_QUANTISATION, STEP_S, interface="me", tolerance=tolerance)
    scale = np.max(np.abs(fine))
    assert scale > 1e-3
    assert np.max(np.abs(me - fine)) <= 100 * tolerance * scale  # measured: 11 x tol x scale


def oscillator_closed_form(force: np.ndarray, omega: float, x0: float, v0: float, step_s: float) -> np.ndarray:
    """x at every communication point, with the force held over each step (a rotation about f / omega^2)."""
    x, v, out = x0, v0, [x0]
    for f in force:
        centre = f / omega**2
        c, s = math.cos(omega * step_s), math.sin(omega * step_s)
        x, v = centre + (x - centre) * c + v / omega * s, -(x - centre) * omega * s + v * c
        out.append(x)
    return np.array(out)


def test_the_me_oscillator_matches_its_closed_form(built):
    n, step_s, omega = 200, 0.01, 2 * math.pi
    force = np.where(np.arange(n) < 100, 0.0, 3.0)  # a step of the drive at t = 1 s
    parameters = {"omega": omega, "x0": 1.0, "v0": 0.5}
    expected = oscillator_closed_form(force, omega, 1.0, 0.5, step_s)
    me = open_loop(built["oscillator"], {"f": force}, ["x"], parameters, step_s, interface="me")[:, 0]
    cs = open_loop(built["oscillator"], {"f": force}, ["x"], parameters, step_s)[:, 0]
    assert np.max(np.abs(me - expected)) < 1e-3
    assert np.max(np.abs(me - expected)) < 1e-4  # what the default tolerance 1e-6 gives: ~1e-5 here
    np.testing.assert_allclose(cs, expected, rtol=0, atol=1e-12)  # the CS step is the closed form


def bouncing_ball_height(t_s: float, h0: float = 1.0, g: float = 9.81, e: float = 0.7) -> float:
    impact_s, speed = math.sqrt(2 * h0 / g), e * math.sqrt(2 * g * h0)
    if t_s < impact_s:
        return h0 - 0.5 * g * t_s**2
    while t_s > impact_s + 2 * speed / g:
        impact_s, speed = impact_s + 2 * speed / g, e * speed
    dt = t_s - impact_s
    return speed * dt - 0.5 * g * dt**2


def test_an_fmi3_me_bouncing_ball_bounces_at_its_closed_form_times(tmp_path):
    pytest.importorskip("pythonfmu3")
    from vendor_models.build import build_model3

    fmu = build_model3("bouncing_ball3.py", tmp_path)
    n, step_s = 150, 0.01
    with FmuArchive(fmu, interface="me", tolerance=1e-8) as archive:
        assert archive.fmi_major == 3 and archive.interface == "me"
        slave = FmuSlave(archive, inputs=[], outputs=["h", "v"])
        slave.start(0.0, None, {})
        block = np.zeros((n + 1, 2))
        slave.bind(block, 0, 0)
        slave.read_outputs(0)
        for k in range(n):
            slave.do_step(k * step_s, step_s)
            slave.read_outputs(k + 1)
        assert slave._instance.integrator.events == [0, 2, 0]  # two impacts before t = 1.5 s, as state events
        slave.close()
    expected = np.array([bouncing_ball_height(k * step_s) for k in range(n + 1)])
    assert np.max(np.abs(block[:, 0] - expected)) < 1e-4


def test_cs_runs_when_both_exist_unless_me_is_asked(built, tmp_path, capsys):
    with FmuArchive(built["xytable"]) as archive:
        assert archive.interface == "cs"
    with FmuArchive(built["xytable"], interface="me") as archive:
        assert archive.interface == "me" and archive.describe()["tolerance"] == 1e-6
    with pytest.raises(FmuFileError, match="no Model Exchange interface"):
        FmuArchive(ROOT / "fmus" / "xytable.fmu", interface="me")
    for interface in ("cs", "me"):
        out = tmp_path / interface
        assert main(["run", "--fmu", str(built["xytable"]), "--interface", interface, "--stop-time", "0.3",
                     "--no-plot", "--out", str(out)]) == 0
        summary = json.loads((out / "summary.json").read_text())
        assert summary["fmu"]["interface"] == interface
    capsys.readouterr()


def test_an_me_only_fmu_runs_as_me_and_is_described_so(built, tmp_path, capsys):
    from vendor_models.build import edited_copy

    me_only = edited_copy(built["xytable"], tmp_path / "me_only.fmu",
                          lambda xml: re.sub(r"<CoSimulation.*?</CoSimulation>", "", xml, flags=re.S))
    assert main(["info", "--fmu", str(me_only)]) == 0
    assert "run as         Model Exchange, integrated by CVode inside each step" in capsys.readouterr().out
    out = tmp_path / "run"
    assert main(["run", "--fmu", str(me_only), "--stop-time", "0.3", "--no-plot", "--out", str(out),
                 "--tolerance", "1e-7"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fmu"]["interface"] == "me" and summary["fmu"]["tolerance"] == 1e-7
    with pytest.raises(FmuFileError, match="no Co-Simulation interface"):
        FmuArchive(me_only, interface="cs")


def test_a_plant_file_runs_an_fmu_as_me_isolated_too(built, tmp_path):
    from cosim.master.runner import RunConfig, run
    from cosim.studies.check import read_timeseries

    plant = tmp_path / "plant.toml"
    plant.write_text(f"""[plant]
name = "xytable, Model Exchange"
[fmu.table]
file = "{built['xytable'].as_posix()}"
interface = "me"
tolerance = 1e-9
parameters = {{ nonlinear = false, encoder_resolution = 0.0 }}
[nominal]
kind = "rotary"
[signals]
u_x = "u_x"
u_y = "u_y"
x = "x"
y = "y"
x0 = "x0"
y0 = "y0"
""")
    common = dict(plant=plant, controller="ccc_dob", stop_time_s=0.4, plot=False, progress=False)
    inline = run(RunConfig(out=tmp_path / "a", **common))
    isolated = run(RunConfig(out=tmp_path / "b", isolate=True, **common))
    assert inline.outcome.error is None and isolated.outcome.error is None
    a, b = read_timeseries(tmp_path / "a" / "timeseries.csv"), read_timeseries(tmp_path / "b" / "timeseries.csv")
    for column in a:
        assert np.array_equal(a[column], b[column]), column
    cs = plant.read_text().replace('interface = "me"\n', "")
    (tmp_path / "cs.toml").write_text(cs)
    reference = run(RunConfig(out=tmp_path / "c", **{**common, "plant": tmp_path / "cs.toml"}))
    assert reference.outcome.error is None
    c = read_timeseries(tmp_path / "c" / "timeseries.csv")
    assert np.max(np.abs(a["x"] - c["x"])) < 1e-9 * 100 * np.max(np.abs(c["x"]))


def test_a_sweep_runs_the_me_interface_and_each_point_equals_its_run_alone(built, tmp_path):
    import cosim

    gains = [10.0, 30.0]
    table = cosim.sweep(grid={"controller.bandwidth_rad_s": gains}, fmu=built["xytable"], controller="p",
                        stop_time_s=0.3, workers=1, out=tmp_path / "sweep", run_options={"interface": "me"})
    assert len(table) == 2 and table.ok
    for row, bandwidth in zip(table.rows, gains):
        alone = cosim.simulate(fmu=built["xytable"], controller="p", controller_params={"bandwidth_rad_s": bandwidth},
                               stop_time_s=0.3, interface="me")
        assert alone.summary["fmu"]["interface"] == "me"
        for metric in ("contour_error_mean_mm", "tracking_error_mean_mm", "steps"):
            assert row[metric] == alone.summary[metric], metric


def test_an_fmi3_me_time_event_off_the_step_grid_is_hit_exactly(tmp_path):
    pytest.importorskip("pythonfmu3")
    from vendor_models.build import build_model3

    fmu = build_model3("switched_ramp3.py", tmp_path)
    n, step_s, switch_s = 50, 0.01, 0.2345
    with FmuArchive(fmu, interface="me") as archive:
        slave = FmuSlave(archive, inputs=[], outputs=["x", "a"])
        slave.start(0.0, None, {"t_switch": switch_s})
        block = np.zeros((n + 1, 2))
        slave.bind(block, 0, 0)
        slave.read_outputs(0)
        for k in range(n):
            slave.do_step(k * step_s, step_s)
            slave.read_outputs(k + 1)
        assert slave._instance.integrator.events == [1, 0, 0]  # one time event
        slave.close()
    t = np.arange(n + 1) * step_s
    np.testing.assert_allclose(block[:, 0], np.where(t < switch_s, t, 2 * switch_s - t), rtol=0, atol=1e-12)
    assert list(block[23:26, 1]) == [1.0, -1.0, -1.0]  # the switch inside the step from 0.23 to 0.24


def test_fmi2_state_events_of_the_me_oscillator_count_its_zero_crossings(built):
    n, step_s, omega, x0, v0 = 200, 0.01, 2 * math.pi, 1.0, 0.5
    parameters = {"omega": omega, "x0": x0, "v0": v0}
    # x = R cos(omega t - phi): zeros where omega t - phi = pi/2 + k pi
    phi = math.atan2(v0 / omega, x0)
    t = np.arange(n + 1) * step_s
    expected = np.floor((omega * t - phi - math.pi / 2) / math.pi) + 1
    with FmuArchive(built["oscillator"], interface="me") as archive:
        slave = FmuSlave(archive, inputs=["f"], outputs=["x", "crossings"])
        slave.start(0.0, None, parameters)
        block = np.zeros((n + 1, 3))
        slave.bind(block, 0, 1)
        slave.read_outputs(0)
        for k in range(n):
            slave.write_inputs(k)
            slave.do_step(k * step_s, step_s)
            slave.read_outputs(k + 1)
        assert slave._instance.integrator.events == [0, 4, 0]  # four state events in 2 s, no other
        slave.close()
    assert np.array_equal(block[:, 2], expected)
    cs = open_loop(built["oscillator"], {"f": np.zeros(n)}, ["x", "crossings"], parameters, step_s)
    assert np.array_equal(cs[:, 1], expected)

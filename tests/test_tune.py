"""cosim tune on plants the tests build (LabAxis.fmu, tests/vendor_models/lab_axis.py): a lightly damped axis
(spring to ground, damping ratio 0.005), a soft screw (two-mass, first mode near 40 Hz, motor encoder) and one
step of dead time. The X axis is the one under test; Y is a plain 20 kg axis.

The margins of what is written are checked here on the measured frequency response with an open loop assembled
independently of cosim.tuning (from the preset's own observer polynomials); the tuned run is compared with a
grid of the same preset over the issue's span, bandwidth_rad_s 10-80 x tau 2-20 ms, that holds the best point of
each plant's finer grid in benchmarks/bench_tune.py (30 rad/s x 8 ms on the soft screw and the delay; 10 rad/s x
2 ms on the light axis).
"""

from __future__ import annotations

import json
import logging
import math

import numpy as np
import pytest

import cosim
from cosim.cli import main
from cosim.control.tuned import load_tuned
from cosim.errors import ConfigError, TuningError
from lab_plants import lab_plant_file

pytest.importorskip("pythonfmu")

NOISE = {"noise_std": 1e-7, "seed": 7}
PLANTS = {
    # k = 2e4 N/m on 20 kg: 5 Hz; c = 2 * 0.005 * sqrt(k m) = 6.3 N s/m
    "light": ({"m1": 20.0, "c1": 6.3, "k_ground": 2e4}, False),
    # 8 kg motor side, 12 kg table, k = 3e5 N/m: sqrt(k (1/m1 + 1/m2)) / 2 pi = 40 Hz
    "screw": ({"m1": 8.0, "m2": 12.0, "k12": 3e5, "c12": 100.0, "c1": 100.0}, True),
    "delay": ({"m1": 20.0, "c1": 100.0, "delay_steps": 1}, False),
}
#: The grid of the comparison (the issue's span, 10-80 rad/s x 2-20 ms).
GRID_BANDWIDTHS = (10.0, 20.0, 30.0, 40.0, 80.0)
GRID_TAUS = (0.002, 0.005, 0.008, 0.02)


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    from vendor_models.build import build_model

    folder = tmp_path_factory.mktemp("tune_lab")
    build_model("lab_axis.py", folder)
    plants = {}
    for name, (params, motor) in PLANTS.items():
        plant = lab_plant_file(folder, name, {**NOISE, **params}, motor_encoder=motor)
        out = folder / f"id_{name}"
        assert main(["identify", "--plant", str(plant), "--out", str(out), "--no-plot"]) == 0
        plants[name] = (plant, out / "identified.toml")
    return folder, plants


@pytest.fixture(scope="module")
def tuned(lab):
    """Each plant tuned once (2dof on the canonical circle): name -> (Tuned or the TuningError, out folder)."""
    folder, plants = lab
    results = {}
    for name, (plant, identified) in plants.items():
        out = folder / f"tuned_{name}"
        try:
            results[name] = (cosim.tune(plant=plant, identified=identified, out=out), out)
        except TuningError as exc:
            results[name] = (exc, out)
    return results


def measured_margins(tuned_file, identified):
    """Gain margin [dB], phase margin [deg] and modulus margin of each axis of the tuned design on the measured
    lines, along and across the path (the worse), from the preset's observer filters and ``L = (C P + F P_obs) /
    (1 - Q)`` written out here."""
    from cosim.controllers.loading import make_controller

    tuned = load_tuned(tuned_file)
    controller = make_controller(tuned.preset, 1e-3, tuned.nominal, tuned.parameters)
    with np.load(identified.parent / "frequency_response.npz") as data:
        lines = {key: data[key] for key in data.files}
    margins = {}
    for axis in ("x", "y"):
        f_Hz, table = lines[f"{axis}.frequency_Hz"], lines[f"{axis}.table"]
        motor = lines.get(f"{axis}.motor", table)
        z_inv = np.exp(-2j * math.pi * f_Hz * 1e-3)
        loop = controller.axis_loop(axis)
        powers = z_inv[:, None] ** np.arange(len(loop.den))[None, :]
        q = (powers @ loop.u_num) / (powers @ loop.den)
        f = (powers @ loop.y_num) / (powers @ loop.den)
        if loop.observer_sensor == "motor":
            a = loop.blend_alpha  # the scale blended in below 1 / blend_time_s
            w_table = a / (1.0 - (1.0 - a) * z_inv)
            observed = w_table * table + (1.0 - w_table) * motor
        else:
            observed = table
        worst = None
        for gain in (loop.kp_V_per_m, loop.kp_V_per_m + loop.gp_V_per_m):
            L = (gain * table + f * observed) / (1.0 - q)
            modulus = float(np.min(np.abs(1.0 + L)))
            phase_deg = np.degrees(np.unwrap(np.angle(L)))
            log_mag = np.log10(np.abs(L))
            pm = gm = math.inf
            for i in range(len(L) - 1):  # interpolated between neighbouring lines
                if np.sign(log_mag[i]) != np.sign(log_mag[i + 1]):  # |L| = 1
                    w = log_mag[i] / (log_mag[i] - log_mag[i + 1])
                    at = phase_deg[i] + w * (phase_deg[i + 1] - phase_deg[i])
                    pm = min(pm, 180.0 - abs((at + 180.0) % 360.0 - 180.0))
                offset = (phase_deg[i:i + 2] + 180.0) % 360.0 - 180.0  # phase from -180 deg, wrapped
                if np.sign(offset[0]) != np.sign(offset[1]) and abs(offset[0] - offset[1]) < 180.0:
                    w = offset[0] / (offset[0] - offset[1])
                    at = log_mag[i] + w * (log_mag[i + 1] - log_mag[i])
                    if at < 0.0:
                        gm = min(gm, -20.0 * at)
            m = (gm, pm, modulus)
            worst = m if worst is None else tuple(min(u, v) for u, v in zip(worst, m))
        margins[axis] = worst
    return margins


@pytest.fixture(scope="module")
def grid_best(lab):
    """Per plant, the best mean contour error [um] of the grid among the runs with no health warning (the
    standard the tuned run meets), computed once."""
    _, plants = lab
    logging.getLogger("cosim").setLevel(logging.ERROR)
    best = {}
    try:
        for name, (plant, identified) in plants.items():
            tau_key = "tau_motor_s" if PLANTS[name][1] else "tau_s"
            clean = []
            for bandwidth in GRID_BANDWIDTHS:
                for tau in GRID_TAUS:
                    r = cosim.simulate(plant=plant, controller="2dof", identified=identified, plot=False,
                                       controller_params={"bandwidth_rad_s": bandwidth, tau_key: tau})
                    if r.ok and r.summary["health"]["status"] == "healthy" and not r.summary["health"]["warnings"]:
                        clean.append(r.summary["contour_error_mean_um"])
            best[name] = min(clean, default=math.inf)
    finally:
        logging.getLogger("cosim").setLevel(logging.NOTSET)
    return best


@pytest.mark.parametrize("name", ["light", "screw", "delay"])
def test_the_tuned_design_meets_the_margins_on_the_measured_response_and_is_within_20_percent_of_the_grid(
        lab, tuned, grid_best, name):
    _, plants = lab
    plant, identified = plants[name]
    result, out = tuned[name]
    assert isinstance(result, cosim.Tuned), result
    for axis, (gm, pm, modulus) in measured_margins(out / "tuned.toml", identified).items():
        assert gm >= 6.0 and pm >= 40.0 and modulus >= 0.5, (axis, gm, pm, modulus)
    run = cosim.simulate(plant=plant, tuned=out / "tuned.toml", plot=False)
    assert run.ok and run.summary["health"]["status"] == "healthy"
    assert run.summary["health"]["warnings"] == []
    assert run.summary["tuned"]["parameters"] == result.parameters
    assert run.summary["contour_error_mean_um"] == pytest.approx(result.after["trajectory"]["contour_error_mean_um"])
    assert math.isfinite(grid_best[name])
    assert run.summary["contour_error_mean_um"] <= 1.2 * grid_best[name]


def test_the_written_files_hold_the_model_the_preset_and_the_figures(lab, tuned):
    result, out = tuned["screw"]
    data = json.loads((out / "tuned.json").read_text())
    assert data["written"] is True
    assert set(data["margins"]) == {"x", "y"}
    for axis in data["margins"].values():
        assert axis["meets"] and axis["measured"]["phase_margin_deg"] >= 40.0
    tables = load_tuned(out / "tuned.toml")
    assert tables.preset == "2dof" and tables.parameters == result.parameters
    assert tables.nominal.mechanics.x.screw_stiffness == pytest.approx(3e5, rel=0.01)
    assert (out / "loop_shapes.png").is_file() and (out / "proof" / "tuned" / "circular_test.json").is_file()
    after, before = data["after"]["trajectory"], data["before"]["trajectory"]
    assert after["healthy"] and after["contour_error_mean_um"] <= before["contour_error_mean_um"]
    assert result.save(out / "copy.toml").read_text() == (out / "tuned.toml").read_text()


def test_the_dead_time_is_identified_and_sets_the_feedforward_advance_of_its_axis(lab, tuned):
    _, plants = lab
    _, identified = plants["delay"]
    plant = load_tuned_or_identified(identified)
    assert plant.mechanics.x.dead_time == pytest.approx(1e-3, rel=0.15)
    assert plant.mechanics.y.dead_time is None
    assert plant.x.J == pytest.approx(20.0, rel=0.02)  # not biased by the delay
    result, out = tuned["delay"]
    assert isinstance(result, cosim.Tuned), result
    data = json.loads((out / "tuned.json").read_text())
    assert data["identified_model"]["x"]["structure"] == "rigid + dead time"
    params = data["parameters"]
    # the observer's nominal model and the feedforward both take the x axis's one sample
    assert (params["dob_delay_steps_x"], params["dob_delay_steps_y"]) == (1, 0)
    assert params["ff_advance_steps_x"] - params["ff_advance_steps_y"] == 1.0


def load_tuned_or_identified(path):
    from cosim.control.identified import load_identified

    return load_identified(path)


def test_the_open_loop_on_a_model_response_is_the_loop_of_the_analysis(lab):
    """``open_loop_on`` given the model's own response reproduces ``1/S - 1`` of DiscreteLoop."""
    from cosim.controllers.loading import make_controller
    from cosim.tuning.margins import model_loop, open_loop_on
    from cosim.tuning.model import axis_model, model_response

    _, plants = lab
    nominal = load_tuned_or_identified(plants["screw"][1])
    controller = make_controller("2dof", 1e-3, nominal, {"dob_sensor": "motor"})
    model = axis_model(nominal.x, nominal.mechanics.x, 1e-3)
    loop = model_loop(controller, "x", model)
    omega = np.geomspace(1.0, 3000.0, 300)
    table, motor = model_response(model, omega, 1e-3)
    expected = 1.0 / loop.responses(omega)["S"] - 1.0
    np.testing.assert_allclose(open_loop_on(loop, omega, table, motor), expected, rtol=1e-8)


def test_a_dead_time_delays_the_model_by_whole_samples():
    from cosim.control.mechanics import AxisMechanics
    from cosim.control.nominal import NominalAxis
    from cosim.tuning.model import axis_model, model_response

    axis = NominalAxis(J=20.0, B=100.0, K=100.0, lead_m_per_rad=1.0, u_max=10.0)
    omega = np.geomspace(1.0, 2000.0, 50)
    rigid, _ = model_response(axis_model(axis, AxisMechanics(), 1e-3), omega, 1e-3)
    late = axis_model(axis, AxisMechanics(dead_time=2.1e-3), 1e-3)
    delayed, _ = model_response(late, omega, 1e-3)
    assert late.delay_steps == 2 and late.structure == "rigid + dead time"
    np.testing.assert_allclose(delayed, rigid * np.exp(-2j * omega * 1e-3), rtol=1e-10)


def test_tuned_files_are_checked_and_conflicts_named(tmp_path, lab):
    _, plants = lab
    plant, identified = plants["delay"]
    bad = tmp_path / "bad.toml"
    bad.write_text(identified.read_text())
    with pytest.raises(ConfigError, match=r"\[controller\]"):
        cosim.simulate(plant=plant, tuned=bad, plot=False)
    good = tmp_path / "good.toml"
    good.write_text(identified.read_text() + '\n[controller]\npreset = "2dof"\nbandwidth_rad_s = 15.0\n')
    with pytest.raises(ConfigError, match="not both"):
        cosim.simulate(plant=plant, tuned=good, identified=identified, plot=False)
    with pytest.raises(ConfigError, match="'p'"):
        cosim.simulate(plant=plant, tuned=good, controller="p", plot=False)
    with pytest.raises(ConfigError, match="--tuned"):
        cosim.simulate(plant=plant, identified=good, plot=False)
    run = cosim.simulate(plant=plant, tuned=good, controller_params={"tau_s": 0.01}, plot=False,
                         stop_time_s=0.2)
    parameters = run.summary["controller"]["parameters"]
    assert parameters["bandwidth_rad_s"] == 15.0 and parameters["tau_s"] == 0.01
    assert run.summary["tuned"]["file"] == str(good)


def test_cosim_tune_exits_non_zero_with_the_reason_when_nothing_meets_the_margins(tmp_path, lab, monkeypatch,
                                                                                    capsys):
    from cosim.tuning import margins

    _, plants = lab
    plant, identified = plants["screw"]
    monkeypatch.setattr(margins, "MIN_PHASE_MARGIN_DEG", 89.0)  # a phase margin no design of the grid has
    code = main(["tune", "--plant", str(plant), "--identified", str(identified), "--out", str(tmp_path / "t")])
    assert code == 16 == TuningError.exit_code
    err = capsys.readouterr().err
    assert "no design meets the margins" in err and "phase margin" in err
    assert not (tmp_path / "t" / "tuned.toml").exists()
    assert json.loads((tmp_path / "t" / "tuned.json").read_text())["written"] is False


def test_a_check_case_runs_its_tuned_file(tmp_path, lab, tuned, capsys):
    _, plants = lab
    plant, _ = plants["screw"]
    result, out = tuned["screw"]
    limit_mm = 1.5 * result.after["trajectory"]["contour_error_mean_um"] * 1e-3
    case = tmp_path / "cases" / "tuned_screw.toml"
    case.parent.mkdir()
    case.write_text(f'description = "the tuned soft screw"\nplant = "{plant}"\ntuned = "{out / "tuned.toml"}"\n'
                    f'trajectory = "circle"\n\n[limits]\ncontour_error_mean_mm = {{ max = {limit_mm!r} }}\n')
    assert main(["check", str(case.parent), "--out", str(tmp_path / "check")]) == 0
    summary = json.loads((tmp_path / "check" / "tuned_screw" / "summary.json").read_text())  # the case's run
    assert summary["tuned"]["parameters"] == result.parameters

"""Dual feedback, friction feedforward and compliance compensation of the presets (issue 5, nonlinear plant)."""

from __future__ import annotations

import dataclasses
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.control.controller import Measurement, Reference
from cosim.controllers.loading import make_controller
from cosim.controllers._blocks import DobAxis, friction_feedforward
from cosim.errors import ConfigError
from cosim.control.mechanics import PlantMechanics
from cosim.control.nominal import NominalPlant
from cosim.plants.bundled import bundled_nominal
from cosim.control.qfilter import UmenoHoriQ

from linear_plant import LinearAxis, run_circle

NOMINAL = NominalPlant.canonical()
T = 1e-3
FMU = Path(__file__).resolve().parents[1] / "fmus" / "xytable.fmu"
#: The canonical model with the bundled table's catalogue mechanics (its own description, fmus/xytable.toml).
CATALOGUE = dataclasses.replace(NOMINAL, mechanics=bundled_nominal(
    FMU.with_suffix(".toml"), {"nonlinear": True, "friction": True, "compliance": True, "backlash": True}).mechanics)


def test_friction_model_integrates_each_travel_exactly():
    """For a constant speed the bristle law integrates in closed form, whatever the sample partition."""
    fc, fs, vs, pre = 40.0, 60.0, 1e-3, 1e-5
    speed = 0.05  # g = Fc + (Fs - Fc) / (1 + (v/vs)^2)
    g = fc + (fs - fc) / (1.0 + (speed / vs) ** 2)
    one, many = friction_feedforward(fc, fs, vs, pre), friction_feedforward(fc, fs, vs, pre)
    one(0.0, speed)
    many(0.0, speed)
    travel = 30e-6
    f_one = one(travel, speed)
    for k in range(1, 301):
        f_many = many(travel * k / 300, speed)
    assert f_many == pytest.approx(f_one, rel=1e-12)
    sigma0 = fc / pre
    assert f_one == pytest.approx(g * (1.0 - math.exp(-travel * sigma0 / g)), rel=1e-12)  # from rest, z = 0
    # reverse by d from the sliding state: F = -g + (F0 + g) exp(-d sigma0 / g)
    one(1.0, speed)  # far: sliding, F = g
    assert one(1.0, speed) == pytest.approx(g, rel=1e-12)  # no travel: force held
    d = 1.0 - (1.0 - 7e-6)  # the travel as the floats see it
    assert one(1.0 - d, -speed) == pytest.approx(-g + 2.0 * g * math.exp(-d * sigma0 / g), rel=1e-9)


def test_friction_model_breaks_away_at_the_static_force():
    f = friction_feedforward(40.0, 60.0, 1e-3, 1e-5)
    f(0.0, 0.0)
    assert f(1e-3, 0.0) == pytest.approx(60.0, rel=1e-9)  # at low speed: the static force
    assert f(2e-3, 1.0) == pytest.approx(40.0 + 20.0 / (1.0 + 1e6), rel=1e-6)  # fast: Coulomb


def test_observer_leaves_a_known_compensation_out_of_its_estimate():
    """u_known is applied but not seen as the observer's command: on a plant without friction the observer
    estimates it (d_hat -> u_known) and the applied command returns to what the loop asks for."""
    dob = DobAxis(UmenoHoriQ(tau_s=0.004), NOMINAL.x, T)
    plant = LinearAxis(NOMINAL.x, T)
    kp = 200.0
    for _ in range(3000):
        y = plant.position_m
        d_hat, u = dob.step(y, -kp * y, 10.0, 0.3)
        plant.step(u)
    assert d_hat == pytest.approx(0.3, rel=1e-6)
    assert abs(u) < 1e-6 and abs(plant.position_m) < 1e-9
    # saturated: the applied command is clamped with the compensation included
    dob.reset()
    d_hat, u = dob.step(0.0, 9.9, 10.0, 0.3)
    assert u == 10.0


def test_a_delayed_observer_filters_the_command_delayed_by_whole_samples():
    """With dob_delay_steps = d the observer's command input is ``Q z^-d``: at a fixed position, its estimate is
    ``-Q`` of the applied command d samples earlier (checked with scipy's lfilter on the undelayed ``Q``)."""
    from scipy import signal

    plain = DobAxis(UmenoHoriQ(tau_s=0.004), NOMINAL.x, T)
    late = DobAxis(UmenoHoriQ(tau_s=0.004), NOMINAL.x, T, delay_steps=2)
    assert late.delay_steps == 2 and late.u_num[0] == late.u_num[1] == 0.0
    commands = np.random.default_rng(3).uniform(-1.0, 1.0, 300)
    applied, estimates = [], []
    for u_c in commands:
        d_hat, u = late.step(0.0, u_c, 10.0)
        applied.append(u)
        estimates.append(d_hat)
    delayed = np.concatenate([np.zeros(2), applied[:-2]])
    expected = -signal.lfilter(plain.u_num, plain.den, delayed)
    np.testing.assert_allclose(estimates, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(estimates, commands - np.asarray(applied), atol=1e-12)  # u = u_c - d_hat


def test_dob_delay_steps_per_axis_reach_the_loop_of_each_axis():
    c = make_controller("ccc_dob", T, NOMINAL, {"dob_delay_steps_x": 1})
    assert c.parameters()["dob_delay_steps_x"] == 1 and c.parameters()["dob_delay_steps_y"] == 0
    x, y = c.axis_loop("x"), c.axis_loop("y")
    np.testing.assert_array_equal(x.u_num, np.concatenate([[0.0], y.u_num]))
    with pytest.raises(ConfigError, match="dob_delay_steps"):
        make_controller("2dof", T, NOMINAL, {"dob_delay_steps": -1})


def _outputs(controller, theta: bool):
    ref = Reference(x=0.01, y=0.002, vx=0.03, vy=-0.01, ax=0.1, ay=0.2, tx=0.95, ty=-0.31)
    outs = []
    for k in range(50):
        ref.x += 3e-5
        x, y = ref.x - 1e-5 * math.sin(k), ref.y + 2e-6 * k
        meas = Measurement(x=x, y=y)
        if theta:
            meas.theta_x, meas.theta_y = (x + 1e-6) / NOMINAL.x.lead_m_per_rad, y / NOMINAL.y.lead_m_per_rad
        outs.append(controller.update(k * T, ref, meas))
    return np.array(outs)


@pytest.mark.parametrize("name", ["ccc_dob", "2dof"])
def test_auto_sensor_takes_the_motor_encoder_when_present(name):
    auto = make_controller(name, T, NOMINAL, {"dob_sensor": "auto"})
    np.testing.assert_array_equal(_outputs(auto, True), _outputs(make_controller(name, T, NOMINAL,
                                                                                  {"dob_sensor": "motor"}), True))
    auto.reset()
    assert auto.uses_motor_encoder is None
    np.testing.assert_array_equal(_outputs(auto, False), _outputs(make_controller(name, T, NOMINAL,
                                                                                   {"dob_sensor": "table"}), False))
    assert auto.uses_motor_encoder is False
    assert not np.array_equal(_outputs(make_controller(name, T, NOMINAL, {"dob_sensor": "table"}), True),
                              _outputs(make_controller(name, T, NOMINAL, {"dob_sensor": "motor"}), True))


def test_motor_sensor_without_motor_angles_is_a_config_error():
    c = make_controller("ccc_dob", T, NOMINAL, {"dob_sensor": "motor"})
    with pytest.raises(ConfigError, match="theta_x"):
        c.update(0.0, Reference(), Measurement())


@pytest.mark.parametrize("params", [{"dob_sensor": "scale"}, {"tau_motor_s": 0}, {"blend_time_s": -1},
                                    {"screw_stiffness_x_N_m": 0}, {"friction_ff": "maybe"},
                                    {"presliding_travel_x_m": -1}, {"moving_mass_y_kg": "heavy"}])
def test_invalid_new_parameters_raise_config_error(params):
    with pytest.raises(ConfigError):
        make_controller("2dof", T, CATALOGUE, params)


@pytest.mark.parametrize("params, missing", [({"friction_ff": True}, "coulomb_friction_x_N"),
                                             ({"compliance_ff": "true"}, "moving_mass_x_kg"),
                                             ({"compliance_ff": True, "moving_mass_x_kg": 20}, "screw_stiffness_x_N_m")])
def test_a_term_switched_on_without_its_numbers_is_a_config_error(params, missing):
    with pytest.raises(ConfigError, match=missing):
        make_controller("2dof", T, NOMINAL, params)


def test_without_plant_knowledge_every_mechanical_term_is_off_and_recorded():
    c = make_controller("2dof", T, NOMINAL)
    p = c.parameters()
    assert p["mechanics_used"] == {}
    for axis in "xy":
        assert p["compensation"][axis]["friction_ff"] == {"on": False}
        assert p["compensation"][axis]["compliance_ff"] == {"on": False}
        assert any("unknown" in note for note in p["compensation"][axis]["notes"])
    # no friction, no deflection: the command is the model feedforward plus feedback only
    ref = Reference(x=0.0, y=0.0, vx=0.05, vy=0.0, ax=0.0, ay=0.0, tx=1.0, ty=0.0)
    u_ff = c.update(0.0, ref, Measurement(x=0.0, y=0.0, theta_x=0.0, theta_y=0.0))[2]
    assert u_ff == pytest.approx(NOMINAL.x.B * 0.05 / (NOMINAL.x.K * NOMINAL.x.lead_m_per_rad), rel=1e-12)


def test_the_terms_use_the_numbers_of_the_plant_knowledge_and_parameters_override_them():
    c = make_controller("2dof", T, CATALOGUE, {"coulomb_friction_y_N": 12.5, "compliance_ff": False})
    p = c.parameters()
    fx, fy = p["compensation"]["x"]["friction_ff"], p["compensation"]["y"]["friction_ff"]
    assert fx == {"on": True, "coulomb_friction_N": 40.0, "static_friction_N": 60.0, "stribeck_velocity_m_s": 1e-3,
                  "presliding_travel_m": 1e-5, "viscous_friction_N_s_m": 0.0}
    assert fy["coulomb_friction_N"] == 12.5 and p["mechanics_overridden"] == ["coulomb_friction_y_N"]
    assert p["mechanics_used"]["coulomb_friction_y_N"] == 12.5
    assert p["compensation"]["x"]["compliance_ff"] == {"on": False}
    on = make_controller("2dof", T, CATALOGUE).parameters()["compensation"]["y"]["compliance_ff"]
    assert on == {"on": True, "moving_mass_kg": 8.0, "screw_stiffness_N_m": 3e6, "backlash_m": 2e-6,
                  "backlash_force_N": 2.0}


def test_stated_zero_friction_turns_the_friction_term_off():
    frictionless = dataclasses.replace(NOMINAL, mechanics=PlantMechanics.from_table(
        {"coulomb_friction_x_N": 0.0, "coulomb_friction_y_N": 0.0}))
    terms = make_controller("2dof", T, frictionless).parameters()["compensation"]
    assert terms["x"]["friction_ff"] == {"on": False} and "states no friction" in terms["x"]["notes"][0]


def test_friction_without_presliding_travel_reverses_at_once():
    f = friction_feedforward(40.0, 40.0, None, 0.0, viscous_N_s_m=100.0)
    f(0.0, 0.0)
    assert f(1e-9, 0.01) == pytest.approx(40.0 + 1.0)
    assert f(0.0, -0.01) == pytest.approx(-40.0 - 1.0)


def test_deflection_is_spring_plus_half_the_backlash():
    c = make_controller("2dof", T, CATALOGUE, {"backlash_x_m": 2e-6, "backlash_force_N": 2.0})
    term, m, k = c.terms["x"], 20.0, 7e6
    assert term.deflection_m(0.0, 0.0) == 0.0
    assert term.deflection_m(0.0, 40.0) == pytest.approx(40.0 / k + 1e-6 * 40.0 / math.sqrt(1604.0), rel=1e-12)
    assert term.deflection_m(2.0, 0.0) == pytest.approx(m * 2.0 / k + 1e-6 * 40.0 / math.sqrt(1604.0), rel=1e-12)
    assert term.deflection_m(0.0, -40.0) == -term.deflection_m(0.0, 40.0)


def test_compliance_compensation_shifts_the_observer_input_by_the_modelled_deflection():
    """At rest with the motor ahead of the table by exactly the modelled deflection, the observer sees no motion."""
    params = {"compliance_ff": True, "friction_ff": False, "blend_time_s": 0.0, "feedforward": False,
              "bandwidth_rad_s": 1e-9, "ccc_gain_ratio": 0.0}
    ref = Reference(x=0.0, y=0.0, ax=0.5, ay=0.0)  # held acceleration, no motion: F = m a, no friction
    still = make_controller("2dof", T, CATALOGUE, params)
    deflection = still.terms["x"].deflection_m(0.5, 0.0)
    lead = NOMINAL.x.lead_m_per_rad
    for k in range(5):
        out = still.update(k * T, ref, Measurement(x=0.0, y=0.0, theta_x=deflection / lead, theta_y=0.0))
    assert abs(out[4]) < 1e-9  # d_hat_x
    assert deflection == pytest.approx(10.0 / 7e6 + 1e-6 * 10.0 / math.sqrt(104.0), rel=1e-12)


@pytest.mark.parametrize("name, sensor, theta, used, warns", [
    ("2dof", "auto", True, "motor", False), ("2dof", "auto", False, "table", True),
    ("ccc_dob", "table", True, "table", False), ("ccc_dob", "auto", False, "table", True)])
def test_the_sensor_actually_used_is_recorded_and_a_fallback_warns(name, sensor, theta, used, warns, caplog):
    c = make_controller(name, T, NOMINAL, {"dob_sensor": sensor})
    assert c.parameters()["dob_sensor_used"] is None
    with caplog.at_level(logging.WARNING, logger="cosim.controllers"):
        _outputs(c, theta)
    assert c.parameters()["dob_sensor_used"] == used and c.parameters()["dob_sensor"] == sensor
    assert any("table scale" in r.getMessage() for r in caplog.records) == warns


def test_2dof_targets_hold_without_a_motor_encoder_only_with_the_fast_observer():
    """The scale-only fallback is robust (15 ms) but slower: the record of what it costs on the linear plant."""
    fallback = run_circle(make_controller("2dof", T, NOMINAL, {"friction_ff": False}), "model_error",
                          motor_encoder=False).figures_um()
    dual = run_circle(make_controller("2dof", T, NOMINAL), "model_error").figures_um()
    assert dual["contour_mean_um"] <= 2.0 and dual["contour_max_um"] <= 10.0
    assert fallback["contour_mean_um"] <= 2.0


@pytest.fixture(scope="module")
def nonlinear_runs(tmp_path_factory):
    from cosim.master.runner import RunConfig, run

    out = tmp_path_factory.mktemp("nonlinear")
    results = {}
    for controller, scenario in (("ccc", "dc_disturbance"), ("ccc_dob", "dc_disturbance"), ("2dof", "dc_disturbance"),
                                 ("ccc_dob", "nominal")):
        config = RunConfig(fmu=FMU, controller=controller, scenario=scenario, params={}, out=out / f"{controller}-{scenario}",
                           plot=False, progress=False)
        results[controller, scenario] = run(config).summary
    return results


def test_on_the_nonlinear_plant_the_observer_is_stable_and_2dof_reaches_5_um(nonlinear_runs):
    """Issue 5 on the plant with its effects on (compliant screw, friction, backlash, ...)."""
    dob = nonlinear_runs["ccc_dob", "dc_disturbance"]
    ccc = nonlinear_runs["ccc", "dc_disturbance"]
    assert dob["contour_error_mean_mm"] < 0.5 * ccc["contour_error_mean_mm"]
    assert dob["tracking_error_mean_mm"] < ccc["tracking_error_mean_mm"]
    nominal = nonlinear_runs["ccc_dob", "nominal"]  # the default `cosim run`
    assert nominal["contour_error_max_mm"] < 0.5 and nominal["tracking_error_max_mm"] < 5.0
    assert nonlinear_runs["2dof", "dc_disturbance"]["contour_error_mean_mm"] <= 0.005


def test_deflection_feedforward_moves_the_motor_through_the_modelled_deflection():
    """Constant jerk j, no friction: delta = m a / k grows at m j / k, so the command is Bn/(Kn lead) · m j / k
    (Pn^-1 of a ramp), exactly, from the central differences with the extrapolated acceleration."""
    from cosim.controllers._blocks import deflection_feedforward

    c = make_controller("2dof", T, CATALOGUE, {"friction_ff": False})
    term = c.terms["x"]
    acc_gain, vel_gain = NOMINAL.x.J / (NOMINAL.x.K * NOMINAL.x.lead_m_per_rad), \
        NOMINAL.x.B / (NOMINAL.x.K * NOMINAL.x.lead_m_per_rad)
    step = deflection_feedforward(term, T, acc_gain, vel_gain)
    jerk = 50.0
    for k in range(6):
        t = k * T
        delta, u = step(jerk * t**3 / 6, jerk * t**2 / 2, jerk * t, 0.0)
    m, kk, b = 20.0, 7e6, 2e-6
    force = m * jerk * 5 * T
    assert delta == pytest.approx(force / kk + 0.5 * b * force / math.sqrt(force**2 + 4.0), rel=1e-12)
    rigid = make_controller("2dof", T, dataclasses.replace(CATALOGUE, mechanics=PlantMechanics.from_table(
        {"moving_mass_x_kg": 20.0, "screw_stiffness_x_N_m": 7e6})), {"friction_ff": False}).terms["x"]
    step = deflection_feedforward(rigid, T, acc_gain, vel_gain)
    for k in range(6):
        t = k * T
        delta, u = step(jerk * t**3 / 6, jerk * t**2 / 2, jerk * t, 0.0)
    assert u == pytest.approx(vel_gain * m * jerk / kk, rel=1e-9)
    off = deflection_feedforward(make_controller("2dof", T, NOMINAL).terms["x"], T, acc_gain, vel_gain)
    assert off(0.0, 0.1, 1.0, 0.0) == (0.0, 0.0)

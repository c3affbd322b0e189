"""cosim analyze on the two-mass plant: the compliant screw's model, and the loops it predicts, against simulation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from cosim import analysis as analyze
from cosim.control.controller import Measurement, Reference
from cosim.controllers.loading import make_controller
from cosim.control.nominal import NominalPlant

from linear_plant import LinearAxis, TwoMassAxis

NOMINAL = NominalPlant.canonical()
T = 1e-3
SCREW = analyze.TWO_MASS_DEFAULTS


def _plant(name: str = "x", **kwargs) -> TwoMassAxis:
    s = SCREW[name]
    return TwoMassAxis(getattr(NOMINAL, name), s.table_mass_kg, s.stiffness_N_m, s.damping_N_s_m, T, **kwargs)


@pytest.mark.parametrize("name", ["x", "y"])
def test_mode_frequency_is_the_undamped_two_mass_eigenvalue(name):
    s = SCREW[name]
    frictionless = dataclasses.replace(getattr(NOMINAL, name), B=0.0)
    undamped = TwoMassAxis(frictionless, s.table_mass_kg, s.stiffness_N_m, 0.0, T)
    eig = np.linalg.eigvals(undamped.continuous)
    assert np.max(np.abs(eig.imag)) / (2 * math.pi) == pytest.approx(s.mode_frequency_Hz(getattr(NOMINAL, name)),
                                                                      rel=1e-9)
    assert 99.0 < s.mode_frequency_Hz(getattr(NOMINAL, name)) < 102.0  # the FMU README's 100.2 / 100.9 Hz


def test_zoh_two_mass_plant_matches_the_simulated_axis():
    rng = np.random.default_rng(3)
    u = rng.normal(size=300)
    plant = _plant("x")
    table, motor = [], []
    for value in u:
        table.append(plant.position_m)
        motor.append(plant.lead * plant.motor_angle_rad)
        plant.step(float(value))
    num_t, num_m, den = analyze.zoh_two_mass_plant(NOMINAL.x, SCREW["x"], T)
    # outputs at step k depend on inputs up to k-1: the transfer functions are strictly proper
    np.testing.assert_allclose(signal.lfilter(num_t, den, u), table, atol=1e-12 * np.max(np.abs(table)))
    np.testing.assert_allclose(signal.lfilter(num_m, den, u), motor, atol=1e-12 * np.max(np.abs(motor)))


def _rest_response(controller, plant: TwoMassAxis, steps: int) -> np.ndarray:
    """X axis held at 0 from an initial offset on the two-mass plant (Y rigid, at rest); u_x per step."""
    plant_y = LinearAxis(NOMINAL.y, T)
    ref, meas = Reference(), Measurement()
    u = np.empty(steps)
    for k in range(steps):
        meas.x, meas.y = plant.position_m, plant_y.position_m
        meas.theta_x, meas.theta_y = plant.motor_angle_rad, plant_y.theta
        out = controller.update(k * T, ref, meas)
        plant.step(out[0])
        plant_y.step(out[1])
        u[k] = out[0]
    return u


def test_table_observer_at_4_ms_excites_the_screw_mode_at_the_predicted_rate():
    """The bug of issue 5: tau = 4 ms on the table scale is unstable on the ~100 Hz screw; the rate is the pole's."""
    c = make_controller("ccc_dob", T, NOMINAL, {"tau_s": 0.004})
    predicted = analyze.discrete_loop(c, "x", NOMINAL.x, screw=SCREW["x"]).spectral_radius()
    assert predicted > 1.1
    u = _rest_response(c, _plant("x", x0_m=1e-30), 400)
    assert np.max(np.abs(u)) < 10.0  # still linear (unsaturated)
    # late in the run the growing pole pair dominates: u[k] = a1 u[k-1] + a2 u[k-2], |pole| = sqrt(-a2)
    late = u[300:] / np.max(np.abs(u[300:]))
    (a1, a2), *_ = np.linalg.lstsq(np.vstack([late[1:-1], late[:-2]]).T, late[2:], rcond=None)
    assert math.sqrt(-a2) == pytest.approx(predicted, rel=1e-4)


@pytest.mark.parametrize("params", [{}, {"dob_sensor": "motor", "tau_motor_s": 0.002}])
def test_robust_observers_settle_on_the_two_mass_plant(params):
    c = make_controller("ccc_dob", T, NOMINAL, params)
    assert analyze.discrete_loop(c, "x", NOMINAL.x, screw=SCREW["x"]).spectral_radius() < 1.0
    u = np.abs(_rest_response(c, _plant("x", x0_m=1e-6), 3000))
    assert np.max(u[-200:]) < 1e-3 * np.max(u)


@pytest.mark.parametrize("params,freq_hz", [({}, 3.0), ({}, 40.0), ({"blend_time_s": 0.0}, 20.0),
                                             ({"blend_time_s": 0.005}, 90.0)])
def test_dual_feedback_command_response_matches_a_two_mass_simulation(params, freq_hz):
    """2dof: position loop on the table scale, observer on the motor encoder blended with the scale."""
    c = make_controller("2dof", T, NOMINAL, {**params, "feedforward": False, "friction_ff": False})
    plant, plant_y = _plant("x"), LinearAxis(NOMINAL.y, T)
    ref, meas = Reference(tx=1.0, ty=0.0), Measurement()  # path along x: no CCC on x
    n = int(round(max(12 / freq_hz, 1.5) / T))
    t = np.arange(n) * T
    r = 1e-4 * np.sin(2 * np.pi * freq_hz * t)
    y = np.empty(n)
    for k in range(n):
        ref.x = r[k]
        meas.x, meas.y = plant.position_m, plant_y.position_m
        meas.theta_x, meas.theta_y = plant.motor_angle_rad, plant_y.theta
        y[k] = meas.x
        out = c.update(t[k], ref, meas)
        plant.step(out[0])
        plant_y.step(out[1])
    last = t >= t[-1] - 4 / freq_hz
    basis = np.vstack([np.sin(2 * np.pi * freq_hz * t[last]), np.cos(2 * np.pi * freq_hz * t[last])]).T
    a, b = np.linalg.lstsq(basis, y[last], rcond=None)[0]
    loop = analyze.discrete_loop(c, "x", NOMINAL.x, screw=SCREW["x"])
    assert loop.spectral_radius() < 1.0
    predicted = loop.responses(np.array([2 * np.pi * freq_hz]))["G_up"][0]
    assert complex(a, b) / 1e-4 == pytest.approx(predicted, rel=1e-6)


def test_tau_study_with_the_screw_rejects_the_old_default_and_accepts_the_new():
    def evaluate(spec, params):
        return analyze.evaluate_tau(make_controller(spec, T, NOMINAL, params), NOMINAL, 1e-6, 0.1, (0.5, 2.0),
                                    SCREW, (0.5, 2.0))

    old, new, motor = evaluate("ccc_dob", {"tau_s": 0.004}), evaluate("ccc_dob", {}), evaluate("2dof", {})
    assert not old.acceptable and old.stable_stiffness_range is None
    assert new.acceptable and new.tau_s == 0.015
    assert new.stable_stiffness_range[0] <= 0.5 and new.stable_stiffness_range[1] >= 2.0
    assert motor.acceptable and motor.tau_s == 0.004  # the 2dof observer runs on the motor encoder
    # without the screw the old default passes: the rigid analysis alone missed the mode
    rigid = analyze.evaluate_tau(make_controller("ccc_dob", T, NOMINAL, {"tau_s": 0.004}), NOMINAL, 1e-6, 0.1,
                                 (0.5, 2.0))
    assert rigid.acceptable


def test_screw_parameters_from_params():
    screws = analyze.screws_from_params({"screw_stiffness_x": "3.5e6", "table_mass_y": 4})
    assert screws["x"].stiffness_N_m == 3.5e6 and screws["x"].table_mass_kg == 20.0
    assert screws["y"].table_mass_kg == 4.0 and screws["y"].damping_N_s_m == 470.0
    from cosim.errors import ConfigError
    with pytest.raises(ConfigError):
        analyze.screws_from_params({"screw_damping_x": -1})
    with pytest.raises(ConfigError):
        analyze.zoh_two_mass_plant(NOMINAL.x, analyze.TwoMassAxis(1000.0, 7e6, 1.0), T)  # heavier than J

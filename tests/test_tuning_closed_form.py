"""The tuner's numbers against independent computations: the identified model's ZOH responses against the
matrix exponential of the equations of motion (computed here), the dead time in whole samples, the open loop at
measured lines against the loop's own polynomials, and the margin criteria at their thresholds."""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.analysis.loops import DiscreteLoop
from cosim.control.mechanics import AxisMechanics
from cosim.control.nominal import NominalAxis, NominalPlant
from cosim.identification.responses import MeasuredResponse
from cosim.tuning import margins
from cosim.tuning.model import axis_model, model_response

STEP_S = 1e-3
AXIS = NominalAxis(J=4.4e-4, B=9e-3, K=0.49, lead_m_per_rad=0.01 / (2 * math.pi))
OMEGA = 2 * math.pi * np.array([1.0, 7.0, 40.0, 150.0, 333.0])


def zoh_response(a, b, c, omega=OMEGA, step_s=STEP_S):
    """C (zI - Ad)^-1 Bd from the matrix exponential of [[A, B], [0, 0]] step_s."""
    n = len(a)
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n], aug[:n, n] = a * step_s, b * step_s
    e = expm(aug)
    ad, bd = e[:n, :n], e[:n, n]
    z = np.exp(1j * omega * step_s)
    return np.array([[c_row @ np.linalg.solve(zk * np.eye(n) - ad, bd) for zk in z] for c_row in np.atleast_2d(c)])


# -- the model --------------------------------------------------------------------------------------------------
def test_a_rigid_axis_is_the_zoh_of_J_th_dd_plus_B_th_d_equals_K_u():
    model = axis_model(AXIS, AxisMechanics(), STEP_S)
    assert model.structure == "rigid" and model.delay_steps == 0 and model.pm_num is None
    a = np.array([[0.0, 1.0], [0.0, -AXIS.B / AXIS.J]])
    expected = zoh_response(a, np.array([0.0, AXIS.K / AXIS.J]), [AXIS.lead_m_per_rad, 0.0])[0]
    table, motor = model_response(model, OMEGA, STEP_S)
    np.testing.assert_allclose(table, expected, rtol=1e-7)
    np.testing.assert_allclose(motor, table)


def test_a_spring_to_ground_in_N_per_m_at_the_table():
    k = 2e4
    model = axis_model(AXIS, AxisMechanics(ground_stiffness=k), STEP_S)
    assert model.structure == "rigid + spring to ground" and model.pm_num is None
    L = AXIS.lead_m_per_rad
    a = np.array([[0.0, 1.0], [-k * L * L / AXIS.J, -AXIS.B / AXIS.J]])
    expected = zoh_response(a, np.array([0.0, AXIS.K / AXIS.J]), [L, 0.0])[0]
    np.testing.assert_allclose(model_response(model, OMEGA, STEP_S)[0], expected, rtol=1e-7)
    # at low frequency the spring holds the table: K lead / (k lead^2) per volt
    static = model_response(model, np.array([1e-3]), STEP_S)[0][0]
    assert static.real == pytest.approx(AXIS.K * L / (k * L * L), rel=1e-4)


def test_a_two_mass_axis_from_its_moving_mass_screw_stiffness_and_damping():
    m, k, c = 20.0, 7e6, 300.0
    model = axis_model(AXIS, AxisMechanics(moving_mass=m, screw_stiffness=k, screw_damping=c,
                                           ground_stiffness=5e3), STEP_S)
    assert model.structure == "two-mass"  # the screw wins over a spring to ground
    L = AXIS.lead_m_per_rad
    j_m = AXIS.J - m * L * L
    a = np.array([[0, 1, 0, 0], [-k * L * L / j_m, -(AXIS.B + c * L * L) / j_m, k * L / j_m, c * L / j_m],
                  [0, 0, 0, 1], [k * L / m, c * L / m, -k / m, -c / m]], dtype=float)
    expected = zoh_response(a, np.array([0.0, AXIS.K / j_m, 0.0, 0.0]), [[0, 0, 1.0, 0], [L, 0, 0, 0]])
    table, motor = model_response(model, OMEGA, STEP_S)
    np.testing.assert_allclose(table, expected[0], rtol=1e-6)
    np.testing.assert_allclose(motor, expected[1], rtol=1e-6)
    # a screw not fully known is no two-mass axis
    assert axis_model(AXIS, AxisMechanics(moving_mass=m, screw_stiffness=k), STEP_S).structure == "rigid"


@pytest.mark.parametrize("dead_time_s, steps", [(1.4e-3, 1), (1.6e-3, 2), (0.4e-3, 0), (3e-3, 3)])
def test_the_dead_time_delays_the_model_by_whole_samples(dead_time_s, steps):
    plain = axis_model(AXIS, AxisMechanics(ground_stiffness=2e4), STEP_S)
    delayed = axis_model(AXIS, AxisMechanics(ground_stiffness=2e4, dead_time=dead_time_s), STEP_S)
    assert delayed.delay_steps == steps
    assert delayed.structure == ("rigid + spring to ground + dead time" if steps else "rigid + spring to ground")
    z = np.exp(1j * OMEGA * STEP_S)
    np.testing.assert_allclose(model_response(delayed, OMEGA, STEP_S)[0],
                               model_response(plain, OMEGA, STEP_S)[0] * z ** -steps, rtol=1e-9)


# -- the open loop at measured lines ---------------------------------------------------------------------------
def hand_loop(h=None):
    """C = 2000 V/m, F = (0.3 z - 0.1) / (z - 0.5), Q = 0.2 / (z - 0.5), plant of no consequence here."""
    return DiscreteLoop(gain_V_per_m=2000.0, f_num=np.array([0.3, -0.1]), q_num=np.array([0.0, 0.2]),
                        den=np.array([1.0, -0.5]), p_num=np.array([1.0]), p_den=np.array([1.0]), K=AXIS.K,
                        sample_time_s=STEP_S, h_num=None if h is None else np.array([h]),
                        h_den=None if h is None else np.array([1.0]))


def test_the_open_loop_at_measured_lines_is_C_P_plus_F_P_observed_over_1_minus_Q():
    table = np.array([1e-3 + 2e-4j, -3e-5 + 1e-5j, 2e-6 - 4e-6j, 1e-7j, -5e-8 + 0j])
    motor = table * (1.2 - 0.1j)
    z = np.exp(1j * OMEGA * STEP_S)
    F, Q = (0.3 * z - 0.1) / (z - 0.5), 0.2 / (z - 0.5)
    np.testing.assert_allclose(margins.open_loop_on(hand_loop(), OMEGA, table),
                               (2000.0 * table + F * table) / (1 - Q), rtol=1e-12)
    # the observer on the motor encoder (weight 0 on the table) and a blend of 0.25 on the table
    np.testing.assert_allclose(margins.open_loop_on(hand_loop(h=0.0), OMEGA, table, motor),
                               (2000.0 * table + F * motor) / (1 - Q), rtol=1e-12)
    np.testing.assert_allclose(margins.open_loop_on(hand_loop(h=0.25), OMEGA, table, motor),
                               (2000.0 * table + F * (0.25 * table + 0.75 * motor)) / (1 - Q), rtol=1e-12)


# -- the criteria --------------------------------------------------------------------------------------------------
GOOD = {"stable": True, "spectral_radius": 0.9, "gain_margin_dB": 6.0, "phase_margin_deg": 40.0, "peak_S": 2.0}


def test_the_modulus_margin_is_one_over_the_peak_of_S():
    assert margins.with_modulus({"peak_S": 1.6, "a": 1})["modulus_margin"] == pytest.approx(0.625)
    assert margins.with_modulus({"peak_S": 1.6, "a": 1})["a"] == 1
    assert margins.with_modulus({"peak_S": None})["modulus_margin"] is None
    assert margins.with_modulus({})["modulus_margin"] is None
    assert margins.with_modulus({"peak_S": 0.0})["modulus_margin"] is None


def test_the_criteria_are_met_at_their_thresholds_and_missed_just_below():
    assert (margins.MIN_GAIN_MARGIN_DB, margins.MIN_PHASE_MARGIN_DEG, margins.MIN_MODULUS_MARGIN) == (6.0, 40.0, 0.5)
    assert margins.CRITERIA == {"min_gain_margin_dB": 6.0, "min_phase_margin_deg": 40.0, "min_modulus_margin": 0.5}
    at = margins.with_modulus(GOOD)
    assert margins.shortfalls(at) == []
    assert margins.slack(at) == pytest.approx(1.0)
    below = margins.with_modulus({**GOOD, "gain_margin_dB": 5.9, "phase_margin_deg": 39.0, "peak_S": 2.5})
    assert margins.shortfalls(below) == ["gain margin 5.9 dB < 6", "phase margin 39 deg < 40",
                                         "modulus margin 0.4 < 0.5"]
    assert margins.slack(below) == pytest.approx(0.4 / 0.5)


def test_an_unstable_loop_or_an_unknown_modulus_margin_misses():
    unstable = margins.with_modulus({**GOOD, "stable": False, "spectral_radius": 1.01234})
    assert margins.shortfalls(unstable) == ["unstable (closed-loop pole radius 1.0123)"]
    assert margins.slack(unstable) == -math.inf
    unknown = {**GOOD, "modulus_margin": None}
    assert margins.shortfalls(unknown) == ["modulus margin unknown < 0.5"]
    # margins that are not there (no crossover) are no shortfall and no slack
    none = {"stable": True, "gain_margin_dB": None, "phase_margin_deg": None, "modulus_margin": 1.0}
    assert margins.shortfalls(none) == [] and margins.slack(none) == pytest.approx(2.0)
    assert margins.slack({"stable": None}) == math.inf


def test_the_slack_is_the_smallest_margin_over_its_threshold():
    m = {"stable": True, "gain_margin_dB": 12.0, "phase_margin_deg": 50.0, "modulus_margin": 0.8}
    assert margins.slack(m) == pytest.approx(min(12 / 6, 50 / 40, 0.8 / 0.5))
    m["gain_margin_dB"] = 7.0
    assert margins.slack(m) == pytest.approx(7 / 6)


# -- one axis -----------------------------------------------------------------------------------------------------
def test_the_margins_of_an_axis_on_its_model_and_on_its_measured_lines_agree():
    """The p preset on a rigid axis: the open loop at lines given by the model's own response has the margins of
    the loop's polynomials (within the lines' resolution)."""
    from cosim.controllers.loading import make_controller

    nominal = NominalPlant(AXIS, AXIS)
    controller = make_controller("p", STEP_S, nominal, {"bandwidth_rad_s": 10.0})
    model = axis_model(AXIS, AxisMechanics(), STEP_S)
    f = np.geomspace(0.5, 499.0, 4000)
    table, _ = model_response(model, 2 * math.pi * f, STEP_S)
    result = margins.axis_margins(controller, "x", model, MeasuredResponse(f, table, None))
    on_model, on_lines = result["model"], result["measured"]
    assert on_model["stable"] and result["meets"] and result["shortfalls"] == []
    assert on_lines["phase_margin_deg"] == pytest.approx(on_model["phase_margin_deg"], rel=1e-3)
    assert on_lines["gain_margin_dB"] == pytest.approx(on_model["gain_margin_dB"], rel=1e-3)
    assert on_lines["modulus_margin"] == pytest.approx(on_model["modulus_margin"], rel=1e-3)
    assert on_lines["gain_crossover_Hz"] == pytest.approx(on_model["gain_crossover_Hz"], rel=1e-3)
    without = margins.axis_margins(controller, "x", model, None)
    assert without["measured"] is None and without["model"] == on_model


def test_an_axis_that_misses_names_where():
    from cosim.controllers.loading import make_controller

    nominal = NominalPlant(AXIS, AXIS)
    controller = make_controller("p", STEP_S, nominal, {"bandwidth_rad_s": 10.0})
    model = axis_model(AXIS, AxisMechanics(dead_time=0.2), STEP_S)  # 200 samples: 55 deg at the crossover
    f = np.geomspace(0.5, 499.0, 2000)
    table, _ = model_response(model, 2 * math.pi * f, STEP_S)
    result = margins.axis_margins(controller, "x", model, MeasuredResponse(f, table, None))
    assert not result["meets"]
    model_side = [s for s in result["shortfalls"] if s.startswith("model: ")]
    assert model_side and [s.replace("model: ", "measured: ") for s in model_side] == \
        [s for s in result["shortfalls"] if s.startswith("measured: ")]
    assert margins.shortfalls(result["model"]) == [s[len("model: "):] for s in model_side]


def test_the_table_weight_defaults_to_one_and_divides_by_its_denominator():
    """No weight: the observer sees the table (the motor response is not read); a weight 0.5 / 2 = 0.25."""
    table = np.array([1e-3 + 2e-4j, -3e-5 + 1e-5j, 2e-6 - 4e-6j, 1e-7j, -5e-8 + 0j])
    motor = 3.0 * table
    z = np.exp(1j * OMEGA * STEP_S)
    F, Q = (0.3 * z - 0.1) / (z - 0.5), 0.2 / (z - 0.5)
    np.testing.assert_allclose(margins.open_loop_on(hand_loop(), OMEGA, table, motor),
                               (2000.0 * table + F * table) / (1 - Q), rtol=1e-12)
    loop = dataclasses.replace(hand_loop(), h_num=np.array([0.5]), h_den=np.array([2.0]))
    np.testing.assert_allclose(margins.open_loop_on(loop, OMEGA, table, motor),
                               (2000.0 * table + F * (0.25 * table + 0.75 * motor)) / (1 - Q), rtol=1e-12)


def test_a_loop_whose_one_minus_Q_vanishes_gives_inf_and_nan_without_a_warning():
    """Q = 0.5 / (z - 0.5) is 1 at z = 1 (0 Hz): L is infinite there, or not a number where the plant is 0 too."""
    loop = dataclasses.replace(hand_loop(), q_num=np.array([0.0, 0.5]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        values = margins.open_loop_on(loop, np.array([0.0, 0.0, 10.0]), np.array([1e-3, 0.0, 1e-3]))
    assert np.isinf(values[0]) and np.isnan(values[1]) and np.isfinite(values[2])


def test_the_model_loop_is_the_axis_loop_with_the_models_polynomials():
    from cosim.analysis.loops import discrete_loop
    from cosim.controllers.loading import make_controller

    y_axis = NominalAxis(J=3e-4, B=9.1e-3, K=0.49, lead_m_per_rad=AXIS.lead_m_per_rad)
    controller = make_controller("ccc", STEP_S, NominalPlant(AXIS, y_axis), {"bandwidth_rad_s": 20.0})
    model = axis_model(y_axis, AxisMechanics(moving_mass=8.0, screw_stiffness=3e6, screw_damping=200.0), STEP_S)
    for across in (False, True):
        loop = margins.model_loop(controller, "y", model, across_path=across)
        reference = discrete_loop(controller, "y", y_axis, across_path=across)
        assert loop.gain_V_per_m == reference.gain_V_per_m
        np.testing.assert_array_equal(loop.p_num, model.p_num)
        np.testing.assert_array_equal(loop.p_den, model.p_den)
        np.testing.assert_array_equal(loop.pm_num, model.pm_num)
    x_model = axis_model(AXIS, AxisMechanics(), STEP_S)
    x_loop = margins.model_loop(controller, "x", x_model)
    assert x_loop.gain_V_per_m == discrete_loop(controller, "x", AXIS).gain_V_per_m
    assert x_loop.gain_V_per_m != margins.model_loop(controller, "y", x_model).gain_V_per_m  # its own J
    assert margins.model_loop(controller, "y", model, across_path=True).gain_V_per_m > \
        margins.model_loop(controller, "y", model).gain_V_per_m  # the CCC gain adds across the path


def test_the_margins_of_an_axis_are_the_worse_of_along_and_across_the_path():
    from cosim.analysis.margins import open_loop_margins
    from cosim.controllers.loading import make_controller

    controller = make_controller("ccc", STEP_S, NominalPlant(AXIS, AXIS), {"bandwidth_rad_s": 10.0,
                                                                           "ccc_gain_ratio": 4.0})
    model = axis_model(AXIS, AxisMechanics(ground_stiffness=2e4), STEP_S)
    each = [margins.with_modulus(open_loop_margins(margins.model_loop(controller, "x", model, across_path=a)))
            for a in (False, True)]
    assert margins.slack(each[1]) < margins.slack(each[0])  # more gain across the path: less margin
    result = margins.axis_margins(controller, "x", model, None)
    assert result["model"] == each[1]
    # on lines given by the model's own response the across-path loop is the worse one too
    f = np.geomspace(0.5, 499.0, 4000)
    table, _ = model_response(model, 2 * math.pi * f, STEP_S)
    measured = margins.axis_margins(controller, "x", model, MeasuredResponse(f, table, None))["measured"]
    assert measured["phase_margin_deg"] == pytest.approx(each[1]["phase_margin_deg"], rel=1e-3)
    assert measured["modulus_margin"] == pytest.approx(each[1]["modulus_margin"], rel=1e-3)


def test_an_observer_on_the_motor_encoder_reads_the_measured_motor_response():
    """2dof on a two-mass axis with its observer on the motor encoder: the margins on lines given by the model's
    table and motor responses are those of the model (which carries both), not those of the table alone."""
    from cosim.controllers.loading import make_controller

    controller = make_controller("2dof", STEP_S, NominalPlant(AXIS, AXIS), {"bandwidth_rad_s": 20.0,
                                                                            "dob_sensor": "motor"})
    model = axis_model(AXIS, AxisMechanics(moving_mass=20.0, screw_stiffness=2e6, screw_damping=100.0), STEP_S)
    f = np.geomspace(0.5, 499.0, 6000)
    table, motor = model_response(model, 2 * math.pi * f, STEP_S)
    result = margins.axis_margins(controller, "x", model, MeasuredResponse(f, table, motor))
    table_only = margins.axis_margins(controller, "x", model, MeasuredResponse(f, table, table))
    on_model, on_lines = result["model"], result["measured"]
    # (the peak of S sits on a sharp resonance: the lines find it to a few 0.1 %)
    assert on_lines["modulus_margin"] == pytest.approx(on_model["modulus_margin"], rel=5e-3)
    assert on_lines["phase_margin_deg"] == pytest.approx(on_model["phase_margin_deg"], rel=5e-3)
    assert table_only["measured"]["modulus_margin"] != pytest.approx(on_model["modulus_margin"], rel=5e-2)

"""identify_axis on an experiment simulated here, without an FMU: the profile and the experiment's controller of
cosim.identification.experiments drive a linear axis (mass, viscous damper, Coulomb friction, a spring to ground)
integrated in this file: the linear part exactly for a command held over each step (zero-order hold), the friction
implicitly per step, the position read through a quantising encoder with noise. The estimates must land within
three stated standard deviations of the values simulated.

The records are simulated once per module (fixtures); identify_axis runs inside each test, so that the mutation
tool's coverage sees it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.control.controller import Measurement, Reference
from cosim.control.nominal import NominalAxis, NominalPlant
from cosim.identification import estimators as est
from cosim.identification.experiments import (AxisRecord, ExperimentController, ExperimentSettings,
                                              build_profile)

STEP_S = 1e-3
FORCE_CONSTANT = 100.0  # N/V: a linear axis, lead 1 m/rad
Q_M = 1e-6  # encoder resolution [m]
LEAD = 0.01 / (2 * math.pi)  # m/rad


def simulate(mass=20.0, damping=100.0, coulomb=8.0, ground=0.0, noise_m=2e-7, seed=1, v_eps=1e-5,
             travel_m=0.06, K=FORCE_CONSTANT, lead=1.0, motor_q_rad=None):
    """The experiment of axis x on ``m x'' + c x' + k x = (K / lead) u - F_c tanh(x'/v_eps)`` (table coordinates;
    the nominal axis ``J = m lead^2``, ``B = c lead^2``); a rigid screw with a motor encoder of ``motor_q_rad``
    (``None``: no motor encoder). Returns the AxisRecord."""
    axis = NominalAxis(J=mass * lead ** 2, B=damping * lead ** 2, K=K, lead_m_per_rad=lead)
    nominal = NominalPlant(axis, axis)
    settings = ExperimentSettings(travel_m=travel_m, excitation_fraction=0.02).for_axis(axis)
    profile, multisine, frf_speed = build_profile("x", axis, (0.0, 0.0), settings)
    controller = ExperimentController(STEP_S, nominal, profile, multisine, 2 * math.pi * settings.loop_bandwidth_Hz)
    n = math.ceil(profile.end_s / STEP_S - 1e-9) + 1
    t = np.arange(n) * STEP_S
    p_ref, v_ref, a_ref = profile.axis_reference(t)
    # exact step of (x, v) for a force held over the step: Phi, and Gamma for a unit force
    a = np.array([[0.0, 1.0, 0.0], [-ground / mass, -damping / mass, 1.0 / mass], [0.0, 0.0, 0.0]])
    phi = expm(a * STEP_S)
    rng = np.random.default_rng(seed)
    x, v = 0.0, 0.0
    u_col, x_col, theta_col = np.zeros(n), np.zeros(n), np.zeros(n)
    for i in range(n):
        reading = round((x + noise_m * rng.standard_normal()) / Q_M) * Q_M
        theta = math.nan if motor_q_rad is None else round(x / lead / motor_q_rad) * motor_q_rad
        ref = Reference(x=p_ref[i], vx=v_ref[i], ax=a_ref[i])
        u = controller.update(t[i], ref, Measurement(x=reading, y=0.0, theta_x=theta))[0]
        u_col[i], x_col[i], theta_col[i] = u, reading, theta
        # the friction held over the step, chosen so that it is F_c tanh of the velocity it leaves (implicit)
        x_free, v_free = phi[:2, :2] @ [x, v] + phi[:2, 2] * K / lead * u
        gain = phi[1, 2]
        low, high = v_free - gain * coulomb, v_free + gain * coulomb
        for _ in range(50):
            mid = 0.5 * (low + high)
            if mid - v_free + gain * coulomb * math.tanh(mid / v_eps) > 0:
                high = mid
            else:
                low = mid
        friction = coulomb * math.tanh(0.5 * (low + high) / v_eps)
        x, v = x_free - phi[0, 2] * friction, v_free - gain * friction
    data = {"time": t, "u_x": u_col, "x": x_col, "x_ref": p_ref}
    if motor_q_rad is not None:
        data["theta_x"] = theta_col
    return AxisRecord("x", data, profile, multisine, frf_speed, STEP_S, 0.0)


def within(estimate, truth, sigmas=3.0):
    return abs(estimate.value - truth) <= sigmas * estimate.std


@pytest.fixture(scope="module")
def sprung_record():
    return simulate(ground=2e4)


def test_a_simulated_axis_with_a_spring_to_ground_is_identified_within_its_uncertainty(sprung_record):
    result = est.identify_axis(sprung_record, FORCE_CONSTANT, 1.0, "linear", prior_J=20.0)
    assert result.axis == "x" and result.kind == "linear" and result.K == FORCE_CONSTANT
    assert result.lead_m_per_rad == 1.0
    dyn = result.dynamics
    assert dyn.structure == "rigid + spring to ground"
    assert within(dyn.J, 20.0), dyn.J
    assert within(dyn.ground_stiffness, 2e4), dyn.ground_stiffness
    assert (dyn.J.unit, result.B.unit) == ("kg", "N s/m")
    # the jogs, with the spring's force taken off, give the damper and the Coulomb friction
    assert within(result.B, 100.0), result.B
    assert result.B.value == pytest.approx(result.friction.viscous.value)
    assert result.B.std == pytest.approx(result.friction.viscous.std)
    assert within(result.friction.coulomb, 8.0), result.friction.coulomb
    assert abs(result.friction.offset.value) <= 3 * result.friction.offset.std
    assert result.friction.static is None
    assert result.backlash is None and result.motor_sensor is None and math.isnan(result.backlash_misfit_m)

    # the spring's uncertainty is carried into the friction: the jogs' friction less a spring one standard
    # deviation stiffer moves by its sensitivity, added in quadrature to the fit's own uncertainty
    mass, k = dyn.J.value, dyn.ground_stiffness
    plain = est.fit_friction(est.friction_points(sprung_record, FORCE_CONSTANT, mass, k.value))
    stiffer = est.fit_friction(est.friction_points(sprung_record, FORCE_CONSTANT, mass, k.value + k.std))
    for name in ("coulomb", "viscous", "offset"):
        mine, theirs, moved = getattr(result.friction, name), getattr(plain, name), getattr(stiffer, name)
        assert mine.value == pytest.approx(theirs.value, rel=1e-9)
        assert mine.std == pytest.approx(math.hypot(theirs.std, moved.value - theirs.value), rel=1e-6)
        assert mine.unit == theirs.unit

    # the encoder: readings of noise 0.2 um rounded to 1 um, whose deviation is 0.1-0.3 um
    sensor = result.table_sensor
    assert sensor.resolution.value == pytest.approx(Q_M, rel=1e-6)
    assert sensor.finest_step == pytest.approx(Q_M, rel=1e-6)
    rest = [w for w in sprung_record.profile.windows if w.kind == "rest"][0]
    at_rest = sprung_record.data["x"][sprung_record.indices(rest)]
    assert sensor.noise_at_rest.value == pytest.approx(np.std(at_rest), rel=1e-9)
    assert 0.1e-6 < sensor.noise_at_rest.value < 0.3e-6 and sensor.drift_at_rest is None
    # the frequency response's lines carry that reading deviation
    again = est.frequency_response(sprung_record, 1.0, sensor.reading_std(), 0.0)
    np.testing.assert_allclose(result.frf.table_std, again.table_std, rtol=1e-12)
    assert result.frf.motor is None


@pytest.fixture(scope="module")
def rotary_record():
    return simulate(mass=20.0, damping=100.0, coulomb=8.0, K=0.49, lead=LEAD, motor_q_rad=2 * math.pi / 2 ** 12,
                    seed=3)


def test_a_rotary_axis_with_a_motor_encoder_is_identified_in_rotary_units(rotary_record):
    """The same axis on a 10 mm screw: J = m lead^2 and B = c lead^2 at the motor, the friction at the table, the
    motor encoder's resolution in rad, and the response of the motor channel (a rigid screw: the table's)."""
    result = est.identify_axis(rotary_record, 0.49, LEAD, "rotary")
    dyn = result.dynamics
    assert dyn.structure == "rigid"
    assert within(dyn.J, 20.0 * LEAD ** 2), dyn.J
    assert dyn.J.unit == "kg m^2" and result.B.unit == "N m s/rad"
    assert within(result.B, 100.0 * LEAD ** 2), result.B
    assert result.B.value == pytest.approx(result.friction.viscous.value * LEAD ** 2)
    assert result.B.std == pytest.approx(result.friction.viscous.std * LEAD ** 2)
    assert within(result.friction.coulomb, 8.0), result.friction.coulomb
    assert within(result.friction.viscous, 100.0), result.friction.viscous
    motor = result.motor_sensor
    assert motor.resolution.value == pytest.approx(2 * math.pi / 2 ** 12, rel=1e-6)
    assert motor.resolution.unit == "rad" and motor.noise_at_rest.unit == "rad"
    assert motor.noise_at_rest.value == 0.0  # a noiseless motor encoder at rest
    frf = result.frf
    agree = np.abs(frf.motor / frf.table - 1) <= 3 * np.hypot(frf.table_std, frf.motor_std)
    assert agree.mean() > 0.95, agree.mean()
    again = est.frequency_response(rotary_record, LEAD, result.table_sensor.reading_std(),
                                   LEAD * motor.reading_std())
    np.testing.assert_allclose(result.frf.motor_std, again.motor_std, rtol=1e-12)
    np.testing.assert_allclose(result.frf.table_std, again.table_std, rtol=1e-12)
    assert result.backlash is None  # a rigid screw has no stiffness to take off


def test_a_frictionless_axis_without_a_spring_gets_a_rigid_model_and_zero_friction():
    record = simulate(coulomb=0.0, seed=2)
    result = est.identify_axis(record, FORCE_CONSTANT, 1.0, "linear")
    assert result.dynamics.structure == "rigid" and result.dynamics.ground_stiffness is None
    assert within(result.dynamics.J, 20.0) and within(result.B, 100.0)
    assert abs(result.friction.coulomb.value) <= 3 * result.friction.coulomb.std + 3 * result.friction.rms_residual_N

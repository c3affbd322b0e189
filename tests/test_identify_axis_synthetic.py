"""identify_axis on an experiment simulated here, without an FMU: the profile and the experiment's controller of
cosim.identification.experiments drive a linear axis (mass, viscous damper, Coulomb friction, a spring to ground)
integrated in this file: the linear part exactly for a command held over each step (zero-order hold), the friction
implicitly per step, the position read through a quantising encoder with noise. The estimates must land within
three stated standard deviations of the values simulated."""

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


def simulate(mass=20.0, damping=100.0, coulomb=8.0, ground=0.0, noise_m=2e-7, seed=1, v_eps=1e-5,
             travel_m=0.06):
    """The experiment of axis x on ``m x'' + c x' + k x = K u - F_c tanh(x'/v_eps)``; returns the AxisRecord."""
    axis = NominalAxis(J=mass, B=damping, K=FORCE_CONSTANT, lead_m_per_rad=1.0)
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
    u_col, x_col = np.zeros(n), np.zeros(n)
    for i in range(n):
        reading = round((x + noise_m * rng.standard_normal()) / Q_M) * Q_M
        ref = Reference(x=p_ref[i], vx=v_ref[i], ax=a_ref[i])
        u = controller.update(t[i], ref, Measurement(x=reading, y=0.0))[0]
        u_col[i], x_col[i] = u, reading
        # the friction held over the step, chosen so that it is F_c tanh of the velocity it leaves (implicit)
        x_free, v_free = phi[:2, :2] @ [x, v] + phi[:2, 2] * FORCE_CONSTANT * u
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
    return AxisRecord("x", data, profile, multisine, frf_speed, STEP_S, 0.0)


def within(estimate, truth, sigmas=3.0):
    return abs(estimate.value - truth) <= sigmas * estimate.std


@pytest.fixture(scope="module")
def sprung_record():
    return simulate(ground=2e4)


@pytest.fixture(scope="module")
def sprung(sprung_record):
    return est.identify_axis(sprung_record, FORCE_CONSTANT, 1.0, "linear", prior_J=20.0)


def test_a_simulated_axis_with_a_spring_to_ground_is_identified_within_its_uncertainty(sprung):
    result = sprung
    assert result.axis == "x" and result.kind == "linear" and result.K == FORCE_CONSTANT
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


def test_the_springs_uncertainty_is_carried_into_the_friction(sprung, sprung_record):
    """The jogs' friction less a spring one standard deviation stiffer moves by its sensitivity: the stated
    uncertainty is the fit's own and that shift in quadrature, so at least the shift."""
    result = sprung
    record = sprung_record
    mass = result.dynamics.J.value
    k = result.dynamics.ground_stiffness
    points = est.friction_points(record, FORCE_CONSTANT, mass, k.value)
    plain = est.fit_friction(points)
    stiffer = est.fit_friction(est.friction_points(record, FORCE_CONSTANT, mass, k.value + k.std))
    for name in ("coulomb", "viscous", "offset"):
        mine, theirs, moved = getattr(result.friction, name), getattr(plain, name), getattr(stiffer, name)
        assert mine.value == pytest.approx(theirs.value, rel=1e-9)
        assert mine.std == pytest.approx(math.hypot(theirs.std, moved.value - theirs.value), rel=1e-6)


def test_the_encoder_and_the_noise_at_rest_are_measured(sprung):
    sensor = sprung.table_sensor
    assert sensor.resolution.value == pytest.approx(Q_M, rel=1e-6)
    assert sensor.finest_step == pytest.approx(Q_M, rel=1e-6)
    # readings of noise 0.2 um rounded to 1 um: the rounded Gaussian's deviation, 0.1-0.3 um
    assert 0.1e-6 < sensor.noise_at_rest.value < 0.3e-6
    assert sensor.drift_at_rest is None
    # the frequency response's line uncertainties use that reading deviation
    assert sprung.frf.table_std.min() > 0 and sprung.frf.motor is None


def test_a_frictionless_axis_without_a_spring_gets_a_rigid_model_and_zero_friction():
    result = est.identify_axis(simulate(coulomb=0.0, seed=2), FORCE_CONSTANT, 1.0, "linear")
    assert result.dynamics.structure == "rigid" and result.dynamics.ground_stiffness is None
    assert within(result.dynamics.J, 20.0) and within(result.B, 100.0)
    assert abs(result.friction.coulomb.value) <= 3 * result.friction.coulomb.std + 3 * result.friction.rms_residual_N

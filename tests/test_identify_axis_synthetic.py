"""identify_axis on experiments simulated here, without an FMU: the profile and the experiment's controller of
cosim.identification.experiments drive an axis integrated in this file (a rigid one with a viscous damper,
Coulomb friction and a spring to ground, or a motor and a table on a compliant screw): the linear part exactly
for a command held over each step (zero-order hold), the Coulomb friction on the table implicitly per step, the
positions read through quantising encoders. The estimates must land within three stated standard deviations of
the values simulated, and each part of the result must be what the estimator it comes from gives on the record.

The records are simulated once per module (fixtures); identify_axis runs inside each test, so that the mutation
tool's coverage sees it.
"""

from __future__ import annotations

import dataclasses
import math
import types

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.control.controller import Measurement, Reference
from cosim.control.nominal import NominalAxis, NominalPlant
from cosim.identification import estimators as est
from cosim.identification.experiments import (AxisRecord, ExperimentController, ExperimentSettings, Window,
                                              build_profile)

FORCE_CONSTANT = 100.0  # N/V: a linear axis, lead 1 m/rad
Q_M = 1e-6  # table encoder resolution [m]
LEAD = 0.01 / (2 * math.pi)  # m/rad of the rotary axes
MOTOR_Q_RAD = 2 * math.pi / 2 ** 14


@dataclasses.dataclass(frozen=True)
class Axis:
    """The simulated axis in table coordinates: ``K / lead`` N per volt on a total mass ``mass`` (``table`` of it
    behind a screw of ``screw_k``, ``screw_c``; ``table = 0``: rigid), a damper ``damping`` [N s/m] at the motor,
    Coulomb friction ``coulomb`` [N] on the table, a spring ``ground`` [N/m] from the table to the frame."""

    mass: float = 20.0
    damping: float = 100.0
    coulomb: float = 8.0
    ground: float = 0.0
    table: float = 0.0
    screw_k: float = 0.0
    screw_c: float = 0.0
    K: float = FORCE_CONSTANT
    lead: float = 1.0

    def matrices(self):
        """(A, B for the command, B for a force on the table, index of table position, of table velocity,
        motor angle as a row of the state)."""
        f = self.K / self.lead
        if not self.table:
            a = np.array([[0.0, 1.0], [-self.ground / self.mass, -self.damping / self.mass]])
            return a, np.array([0.0, f / self.mass]), np.array([0.0, 1.0 / self.mass]), 0, 1, \
                np.array([1.0 / self.lead, 0.0])
        motor = self.mass - self.table  # [kg] at the table: J_m / lead^2
        k, c, m = self.screw_k, self.screw_c, self.table
        # state (x_m, v_m, s, v): the motor's travel lead theta and the table's
        a = np.array([[0, 1, 0, 0], [-k / motor, -(self.damping + c) / motor, k / motor, c / motor], [0, 0, 0, 1],
                      [k / m, c / m, -(k + self.ground) / m, -c / m]], dtype=float)
        return a, np.array([0.0, f / motor, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 1.0 / m]), 2, 3, \
            np.array([1.0 / self.lead, 0.0, 0.0, 0.0])

    def nominal(self) -> NominalAxis:
        return NominalAxis(J=self.mass * self.lead ** 2, B=self.damping * self.lead ** 2, K=self.K,
                           lead_m_per_rad=self.lead)


def simulate(plant: Axis, noise_m=2e-7, seed=1, v_eps=1e-5, travel_m=0.06, step_s=1e-3, motor_q_rad=None):
    """The experiment of axis x on ``plant``; the table read to ``Q_M`` with noise ``noise_m``, the motor angle to
    ``motor_q_rad`` (``None``: no motor encoder). Returns the AxisRecord."""
    axis = plant.nominal()
    settings = ExperimentSettings(travel_m=travel_m, excitation_fraction=0.02, step_s=step_s).for_axis(axis)
    profile, multisine, frf_speed = build_profile("x", axis, (0.0, 0.0), settings)
    controller = ExperimentController(step_s, NominalPlant(axis, axis), profile, multisine,
                                      2 * math.pi * settings.loop_bandwidth_Hz)
    n = math.ceil(profile.end_s / step_s - 1e-9) + 1
    t = np.arange(n) * step_s
    p_ref, v_ref, a_ref = profile.axis_reference(t)
    a, b_u, b_f, i_s, i_v, c_motor = plant.matrices()
    size = len(a)
    aug = np.zeros((size + 2, size + 2))
    aug[:size, :size], aug[:size, size], aug[:size, size + 1] = a, b_u, b_f
    phi = expm(aug * step_s)
    ad, gu, gf = phi[:size, :size], phi[:size, size], phi[:size, size + 1]
    rng = np.random.default_rng(seed)
    state = np.zeros(size)
    u_col, x_col, theta_col = np.zeros(n), np.zeros(n), np.zeros(n)
    for i in range(n):
        reading = round((state[i_s] + noise_m * rng.standard_normal()) / Q_M) * Q_M
        theta = math.nan if motor_q_rad is None else round(c_motor @ state / motor_q_rad) * motor_q_rad
        ref = Reference(x=p_ref[i], vx=v_ref[i], ax=a_ref[i])
        u = controller.update(t[i], ref, Measurement(x=reading, y=0.0, theta_x=theta))[0]
        u_col[i], x_col[i], theta_col[i] = u, reading, theta
        # the friction held over the step, chosen so that it is F_c tanh of the table velocity it leaves
        free = ad @ state + gu * u
        gain = gf[i_v]  # a friction force F lowers the table velocity at the step's end by gain F
        low, high = free[i_v] - gain * plant.coulomb, free[i_v] + gain * plant.coulomb
        for _ in range(50):
            mid = 0.5 * (low + high)
            if mid - free[i_v] + gain * plant.coulomb * math.tanh(mid / v_eps) > 0:
                high = mid
            else:
                low = mid
        state = free - gf * plant.coulomb * math.tanh(0.5 * (low + high) / v_eps)
    data = {"time": t, "u_x": u_col, "x": x_col, "x_ref": p_ref}
    if motor_q_rad is not None:
        data["theta_x"] = theta_col
    return AxisRecord("x", data, profile, multisine, frf_speed, step_s, 0.0)


def within(estimate, truth, sigmas=3.0):
    return abs(estimate.value - truth) <= sigmas * estimate.std


def same_estimate(a, b, rel=1e-9):
    if a is None or b is None:
        assert a is b
        return
    assert a.value == pytest.approx(b.value, rel=rel) and a.std == pytest.approx(b.std, rel=rel) and a.unit == b.unit


def with_windows(record, windows, **data):
    """``record`` with other windows and some columns replaced (a copy)."""
    return dataclasses.replace(record, profile=types.SimpleNamespace(windows=windows),
                               data={**record.data, **data})


# -- a rigid axis on a spring to ground --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def sprung_record():
    return simulate(Axis(ground=2e4))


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
    assert sensor.resolution.value == pytest.approx(Q_M, rel=1e-6) and sensor.resolution.unit == "m"
    assert sensor.finest_step == pytest.approx(Q_M, rel=1e-6)
    rest = [w for w in sprung_record.profile.windows if w.kind == "rest"][0]
    at_rest = sprung_record.data["x"][sprung_record.indices(rest)]
    assert sensor.noise_at_rest.value == pytest.approx(np.std(at_rest), rel=1e-9)
    assert sensor.noise_at_rest.unit == "m"
    assert 0.1e-6 < sensor.noise_at_rest.value < 0.3e-6 and sensor.drift_at_rest is None
    # the frequency response's lines carry that reading deviation
    again = est.frequency_response(sprung_record, 1.0, sensor.reading_std(), 0.0)
    np.testing.assert_allclose(result.frf.table_std, again.table_std, rtol=1e-12)
    assert result.frf.motor is None
    # the pre-sliding travel is fit_presliding's on the final friction curve
    presliding, _ = est.fit_presliding(sprung_record, result.friction, FORCE_CONSTANT, dyn.J.value, 1.0)
    same_estimate(result.presliding, presliding)


def test_an_axis_whose_response_cannot_be_fitted_keeps_its_friction_from_the_jogs(sprung_record):
    """Noise of 2 cm on the rest and the multisine passes: no line is measured to 10 %, the dynamics are unknown
    with the reason, and the jogs are read without an inertia (no prior J) and without a spring."""
    record = sprung_record
    x = record.data["x"].copy()
    rng = np.random.default_rng(0)
    for w in record.profile.windows:
        if w.kind in ("frf", "rest"):
            sl = record.indices(w)
            x[sl] += 2e-2 * rng.standard_normal(sl.stop - sl.start)
    doctored = with_windows(record, list(record.profile.windows), x=x)
    result = est.identify_axis(doctored, FORCE_CONSTANT, 1.0, "linear")
    dyn = result.dynamics
    assert dyn.structure == "none" and "lines of the frequency response" in dyn.structure_reason
    assert math.isnan(dyn.J.value) and dyn.J.unit == "kg" and dyn.B_dynamic.unit == "N s/m"
    assert dyn.fitted_band_Hz == (result.frf.frequency_Hz[0], result.frf.frequency_Hz[-1])
    plain = est.fit_friction(est.friction_points(doctored, FORCE_CONSTANT, 0.0, 0.0))
    for name in ("coulomb", "viscous", "offset"):
        same_estimate(getattr(result.friction, name), getattr(plain, name))
    assert result.presliding is None and result.backlash is None
    # with a prior J the jogs lose its inertia (the windows still settle a little)
    prior = est.identify_axis(doctored, FORCE_CONSTANT, 1.0, "linear", prior_J=20.0)
    with_mass = est.fit_friction(est.friction_points(doctored, FORCE_CONSTANT, 20.0, 0.0))
    same_estimate(prior.friction.coulomb, with_mass.coulomb)
    assert prior.friction.coulomb.value != plain.coulomb.value


# -- a motor and a table on a compliant screw -------------------------------------------------------------------
TWO_MASS = Axis(mass=20.0 + 80.0, damping=300.0, coulomb=8.0, table=20.0, screw_k=2e7, screw_c=400.0, K=0.49,
                lead=LEAD)


@pytest.fixture(scope="module")
def two_mass_record():
    return simulate(TWO_MASS, motor_q_rad=MOTOR_Q_RAD, seed=3)


def test_a_two_mass_rotary_axis_with_a_motor_encoder(two_mass_record):
    """J = (motor + table) lead^2 and B at the motor in rotary units; the resonance, the table's mass and the
    screw within their uncertainty; no backlash simulated, none measured; every part what its estimator gives."""
    record = two_mass_record
    result = est.identify_axis(record, 0.49, LEAD, "rotary")
    dyn = result.dynamics
    assert dyn.structure == "two-mass", dyn.candidates
    a, *_ = TWO_MASS.matrices()
    mode = max(np.linalg.eigvals(a), key=lambda e: e.imag)
    truths = {"J": TWO_MASS.mass * LEAD ** 2, "resonance_frequency": abs(mode) / (2 * math.pi),
              "resonance_damping": -mode.real / abs(mode), "moving_mass": 20.0, "screw_stiffness": 2e7,
              "screw_damping": 400.0}
    for name, truth in truths.items():
        assert within(getattr(dyn, name), truth, 3.5), (name, getattr(dyn, name), truth)
    assert dyn.J.unit == "kg m^2" and result.B.unit == "N m s/rad"
    assert within(result.B, 300.0 * LEAD ** 2), result.B
    assert result.B.value == pytest.approx(result.friction.viscous.value * LEAD ** 2)
    assert result.B.std == pytest.approx(result.friction.viscous.std * LEAD ** 2)
    assert within(result.friction.coulomb, 8.0), result.friction.coulomb
    # the motor encoder and the response of its channel
    motor = result.motor_sensor
    assert motor.resolution.value == pytest.approx(MOTOR_Q_RAD, rel=1e-6)
    assert motor.resolution.unit == "rad" and motor.noise_at_rest.unit == "rad"
    assert motor.noise_at_rest.value == 0.0  # a noiseless motor encoder at rest
    again = est.frequency_response(record, LEAD, result.table_sensor.reading_std(), LEAD * motor.reading_std())
    np.testing.assert_allclose(result.frf.motor_std, again.motor_std, rtol=1e-12)
    np.testing.assert_allclose(result.frf.table_std, again.table_std, rtol=1e-12)
    # the jogs read with the identified inertia, no spring
    plain = est.fit_friction(est.friction_points(record, 0.49 / LEAD, dyn.J.value / LEAD ** 2, 0.0))
    same_estimate(result.friction.coulomb, plain.coulomb)
    # the backlash: fit_backlash's with the identified screw, and within its uncertainty of the 0 simulated
    backlash, misfit = est.fit_backlash(record, result.friction, dyn.screw_stiffness, LEAD)
    same_estimate(result.backlash, backlash)
    assert result.backlash_misfit_m == pytest.approx(misfit, rel=1e-9)
    assert abs(result.backlash.value) <= 3 * result.backlash.std + 3 * misfit
    presliding, _ = est.fit_presliding(record, result.friction, 0.49 / LEAD, dyn.J.value, LEAD)
    assert presliding is not None
    same_estimate(result.presliding, presliding)


# -- another step ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def rotary_record():
    """A rigid rotary axis without friction sampled every 2 ms, with a motor encoder."""
    return simulate(Axis(mass=20.0, damping=100.0, coulomb=0.0, K=0.49, lead=LEAD), motor_q_rad=MOTOR_Q_RAD,
                    step_s=2e-3, seed=2)


def test_a_drift_at_rest_is_measured_per_second_at_a_2_ms_step(rotary_record):
    """Both encoders drifting at rest (added to the record): the drift is in m/s and rad/s of the record's own
    step."""
    record = rotary_record
    rest = [w for w in record.profile.windows if w.kind == "rest"][0]
    sl = record.indices(rest)
    t = record.data["time"][sl]
    x, theta = record.data["x"].copy(), record.data["theta_x"].copy()
    x[sl] += np.round(40e-6 * t / Q_M) * Q_M  # 40 um/s
    theta[sl] += np.round(40e-6 / LEAD * t / MOTOR_Q_RAD) * MOTOR_Q_RAD
    doctored = with_windows(record, list(record.profile.windows), x=x, theta_x=theta)
    result = est.identify_axis(doctored, 0.49, LEAD, "rotary")
    assert result.dynamics.structure == "rigid"
    assert within(result.dynamics.J, 20.0 * LEAD ** 2) and within(result.B, 100.0 * LEAD ** 2)
    table, motor = result.table_sensor.drift_at_rest, result.motor_sensor.drift_at_rest
    assert table.unit == "m/s" and motor.unit == "rad/s"
    assert within(table, 40e-6), table
    assert within(motor, 40e-6 / LEAD), motor
    assert abs(result.friction.coulomb.value) <= 3 * result.friction.coulomb.std + 3 * result.friction.rms_residual_N


def test_the_creep_is_read_from_the_jogs_up_to_twice_the_slowest_and_the_rest_may_be_missing(rotary_record):
    """Doctored readings of both encoders: the slowest jogs read one level (no grid there), the jogs at twice that
    speed the grid, the next ones (labelled 2.8 times the slowest) read off the grid, and there is no rest window.
    The grids are still found, from the jogs at twice the slowest speed alone, and the noise at rest is unknown."""
    record = rotary_record
    x, theta = record.data["x"].copy(), record.data["theta_x"].copy()
    jogs = [w for w in record.profile.windows if w.kind == "jog"]
    slowest = min(abs(w.speed_m_s) for w in jogs)
    windows = []
    for w in record.profile.windows:
        if w.kind == "rest":
            continue
        sl = record.indices(w)
        if w.kind == "jog" and abs(w.speed_m_s) == slowest:
            x[sl], theta[sl] = x[sl][0], theta[sl][0]
        if w.kind == "jog" and abs(w.speed_m_s) == 4 * slowest:
            x[sl] += 0.4 * Q_M
            theta[sl] += 0.4 * MOTOR_Q_RAD
            w = Window("jog", w.start_s, w.end_s, math.copysign(2.8 * slowest, w.speed_m_s))
        windows.append(w)
    doctored = with_windows(record, windows, x=x, theta_x=theta)
    result = est.identify_axis(doctored, 0.49, LEAD, "rotary")
    for sensor, q in ((result.table_sensor, Q_M), (result.motor_sensor, MOTOR_Q_RAD)):
        assert sensor.resolution is not None and sensor.resolution.value == pytest.approx(q, rel=1e-6)
        assert math.isnan(sensor.noise_at_rest.value) and sensor.drift_at_rest is None

"""The friction and frequency-response fits on synthetic data whose truth the test knows: friction points drawn
from a known curve with known noise, frequency responses computed here with scipy's zero-order hold from a
rigid, sprung, delayed or two-mass axis, with known relative noise on each line. The values must lie within three
stated standard deviations of the truth, and the stated standard deviation must be the spread of the estimate
when the experiment is repeated with other noise seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import cont2discrete

from cosim.identification import estimators as est
from cosim.identification.estimators import FrictionPoints, FrequencyResponse
from cosim.identification.experiments import Multisine

STEP_S = 1e-3
K = 0.5  # N m/V
LEAD = 0.01 / (2 * math.pi)  # m/rad
J, B = 5e-4, 1e-2  # kg m^2, N m s/rad
LINES_HZ = Multisine.design(0.25, (4.0, 400.0), 0.1).frequencies_Hz
SIGMA = 0.01  # relative noise of each line


def spread_ratio(values, stds, truth):
    """The observed scatter over seeds against the mean stated standard deviation, and the worst error in sigmas."""
    values, stds = np.asarray(values, dtype=float), np.asarray(stds, dtype=float)
    return np.std(values, ddof=1) / np.mean(stds), float(np.max(np.abs(values - truth) / stds))


# -- friction ---------------------------------------------------------------------------------------------------
SPEEDS = np.array([5e-4, 1e-3, 2e-3, 4e-3, 8e-3, 1.6e-2, 3.2e-2, 6.4e-2])
V = np.concatenate([SPEEDS, -SPEEDS])


def friction_points(seed, F0=0.7, Fc=12.0, b=150.0, Fs=None, vs=None, sigma=0.2):
    rng = np.random.default_rng(seed)
    shape = Fc if Fs is None else Fc + (Fs - Fc) / (1 + (np.abs(V) / vs) ** 2)
    force = F0 + np.sign(V) * shape + b * V + sigma * rng.standard_normal(len(V))
    return FrictionPoints(V.copy(), force, np.full(len(V), sigma))


def test_coulomb_viscous_and_offset_and_their_uncertainties_over_noise_seeds():
    """Weighted least squares on 16 points of known sigma: the stated deviations are the textbook
    sigma sqrt((A^T A)^-1) scaled by the residuals, and the spread over 30 seeds."""
    fits = [est.fit_friction(friction_points(seed)) for seed in range(30)]
    assert all(f.static is None and f.stribeck_velocity is None for f in fits)
    a = np.column_stack([np.ones_like(V), np.sign(V), V])
    textbook = 0.2 * np.sqrt(np.diag(np.linalg.inv(a.T @ a)))
    for k, (name, truth) in enumerate((("offset", 0.7), ("coulomb", 12.0), ("viscous", 150.0))):
        values = [getattr(f, name).value for f in fits]
        stds = [getattr(f, name).std for f in fits]
        assert np.mean(stds) == pytest.approx(textbook[k], rel=0.15), name
        ratio, worst = spread_ratio(values, stds, truth)  # 13 degrees of freedom scale each fit: Student's t
        assert 0.7 < ratio < 1.5 and worst < 5.0, (name, ratio, worst)
    assert (fits[0].coulomb.unit, fits[0].viscous.unit, fits[0].offset.unit) == ("N", "N s/m", "N")
    # the curve and its residual
    f = fits[0]
    np.testing.assert_allclose(f.force_N(V), f.offset.value + np.sign(V) * f.coulomb.value + f.viscous.value * V)
    assert f.rms_residual_N == pytest.approx(np.sqrt(np.mean((f.force_N(V) - f.points.force_N) ** 2)))
    assert 0.1 < f.rms_residual_N < 0.3
    assert f.points.force_N is fits[0].points.force_N


def test_a_stribeck_rise_is_resolved_with_static_friction_and_velocity_within_their_uncertainty():
    Fs, vs = 18.0, 2e-3
    fits = [est.fit_friction(friction_points(seed, Fs=Fs, vs=vs, sigma=0.1)) for seed in range(10)]
    assert all(f.static is not None for f in fits)
    for name, truth in (("static", Fs), ("stribeck_velocity", vs), ("coulomb", 12.0), ("viscous", 150.0)):
        values = [getattr(f, name).value for f in fits]
        stds = [getattr(f, name).std for f in fits]
        ratio, worst = spread_ratio(values, stds, truth)
        assert 0.5 < ratio < 1.8 and worst < 3.5, (name, ratio, worst)
    f = fits[0]
    assert f.static.unit == "N" and f.stribeck_velocity.unit == "m/s"
    shape = f.coulomb.value + (f.static.value - f.coulomb.value) / (1 + (V / f.stribeck_velocity.value) ** 2)
    np.testing.assert_allclose(f.force_N(V), f.offset.value + np.sign(V) * shape + f.viscous.value * V)


def test_a_rise_within_the_noise_or_at_speeds_not_measured_is_no_stribeck_term():
    assert est.fit_friction(friction_points(1, Fs=12.3, vs=2e-3, sigma=0.5)).static is None
    # a rise below the slowest jog: the velocity is not within the measured speeds
    assert est.fit_friction(friction_points(1, Fs=30.0, vs=2e-5, sigma=0.1)).static is None


def test_fewer_than_three_jogs_give_no_friction_estimate():
    points = FrictionPoints(np.array([1e-3, -1e-3]), np.array([10.0, -10.0]), np.array([0.1, 0.1]))
    with pytest.raises(ValueError, match="fewer than three settled jogs"):
        est.fit_friction(points)
    three = FrictionPoints(np.array([1e-3, -1e-3, 2e-3]), np.array([10.1, -9.9, 10.2]), np.array([0.1] * 3))
    assert est.fit_friction(three).coulomb.value == pytest.approx(10.0, abs=0.2)


def test_noiseless_points_are_weighted_by_a_floor_not_by_zero():
    points = FrictionPoints(V.copy(), 3.0 * np.sign(V) + 20.0 * V, np.zeros(len(V)))
    fit = est.fit_friction(points)
    assert fit.coulomb.value == pytest.approx(3.0, rel=1e-6) and fit.viscous.value == pytest.approx(20.0, rel=1e-6)
    assert fit.coulomb.std < 1e-6


# -- frequency response --------------------------------------------------------------------------------------------
def zoh(a, b, c, f=LINES_HZ, delay_steps=0):
    """C (zI - Ad)^-1 Bd z^-d at the lines, from scipy's zero-order hold."""
    ad, bd, *_ = cont2discrete((a, b[:, None], c, np.zeros((len(c), 1))), STEP_S, method="zoh")
    z = np.exp(2j * math.pi * f * STEP_S)
    g = np.array([[(c @ np.linalg.solve(zk * np.eye(len(a)) - ad, bd))[i, 0] for zk in z] for i in range(len(c))])
    return g * z ** (-delay_steps)


def noisy(g, rng, sigma=SIGMA):
    """The response with complex relative noise of RMS ``sigma`` on every line."""
    return g * (1 + sigma / math.sqrt(2) * (rng.standard_normal(len(g)) + 1j * rng.standard_normal(len(g))))


def rigid_axis(ground_N_m=0.0):
    k = ground_N_m * LEAD ** 2
    return np.array([[0.0, 1.0], [-k / J, -B / J]]), np.array([0.0, K / J]), np.array([[LEAD, 0.0]])


def rigid_frf(seed, ground_N_m=0.0, delay_steps=0, sigma=SIGMA):
    g = zoh(*rigid_axis(ground_N_m), delay_steps=delay_steps)[0]
    return FrequencyResponse(LINES_HZ, noisy(g, np.random.default_rng(seed), sigma), np.full(len(LINES_HZ), sigma),
                             None, None)


def test_a_rigid_axis_gets_J_and_B_within_their_uncertainty_over_noise_seeds():
    fits = [est.fit_dynamics(rigid_frf(seed), K, LEAD, B, STEP_S) for seed in range(8)]
    assert all(d.structure == "rigid" for d in fits)
    for name, truth in (("J", J), ("B_dynamic", B)):
        ratio, worst = spread_ratio([getattr(d, name).value for d in fits], [getattr(d, name).std for d in fits],
                                    truth)
        assert 0.5 < ratio < 1.8 and worst < 3.5, (name, ratio, worst)
    d = fits[0]
    assert d.J.unit == "kg m^2" and d.B_dynamic.unit == "N m s/rad"
    assert d.resonance_frequency is None and d.ground_stiffness is None and d.dead_time is None
    assert d.fitted_band_Hz == (LINES_HZ[0], LINES_HZ[-1])
    assert [c["name"] for c in d.candidates] == ["rigid", "rigid + dead time", "rigid + spring to ground",
                                                 "rigid + spring to ground + dead time"]
    assert "no other structure" in d.structure_reason
    table, motor = d.model(LINES_HZ)
    assert motor is None
    np.testing.assert_allclose(table, zoh(*rigid_axis())[0], rtol=0.01)
    # the weighted residual of a right model is the noise's: each component sigma / sqrt(2) over sigma
    assert d.rms_log_residual == pytest.approx(1 / math.sqrt(2), rel=0.15)
    assert d.candidates[0]["rms_weighted_log_residual"] == pytest.approx(d.rms_log_residual)


def test_a_linear_axis_is_fitted_in_its_own_units():
    units = est.NOMINAL_UNITS["linear"]
    d = est.fit_dynamics(rigid_frf(3), K, LEAD, B, STEP_S, units=units)
    assert d.J.unit == "kg" and d.B_dynamic.unit == "N s/m"


def test_one_step_of_dead_time_is_measured_within_its_uncertainty():
    fits = [est.fit_dynamics(rigid_frf(seed, delay_steps=1), K, LEAD, B, STEP_S) for seed in range(6)]
    assert all(d.structure == "rigid + dead time" for d in fits)
    values, stds = [d.dead_time.value for d in fits], [d.dead_time.std for d in fits]
    ratio, worst = spread_ratio(values, stds, STEP_S)
    assert 0.4 < ratio < 2.0 and worst < 3.5, (ratio, worst)
    assert fits[0].dead_time.unit == "s"
    assert all(abs(d.J.value - J) < 3.5 * d.J.std for d in fits)
    assert "Bayesian information criterion" in fits[0].structure_reason
    table, _ = fits[0].model(LINES_HZ)
    np.testing.assert_allclose(table, zoh(*rigid_axis(), delay_steps=1)[0], rtol=0.01)


def test_a_spring_to_ground_is_measured_in_N_per_m_within_its_uncertainty():
    k = 2e4
    fits = [est.fit_dynamics(rigid_frf(seed, ground_N_m=k), K, LEAD, B, STEP_S) for seed in range(6)]
    assert all(d.structure == "rigid + spring to ground" for d in fits)
    ratio, worst = spread_ratio([d.ground_stiffness.value for d in fits], [d.ground_stiffness.std for d in fits], k)
    assert 0.4 < ratio < 2.0 and worst < 3.5, (ratio, worst)
    assert fits[0].ground_stiffness.unit == "N/m"
    assert all(abs(d.J.value - J) < 3.5 * d.J.std for d in fits)


def test_a_spring_the_lines_do_not_resolve_is_not_chosen():
    """A spring of 2000 N/m (its resonance 0.3 Hz, far below the lowest line at 4 Hz): the sprung fit is rejected
    as not resolved, and the rigid axis is chosen."""
    d = est.fit_dynamics(rigid_frf(2, ground_N_m=2e3), K, LEAD, B, STEP_S)
    assert d.structure == "rigid" and d.ground_stiffness is None
    rejected = {c["name"]: c["rejected"] for c in d.candidates}
    assert rejected["rigid"] is None
    assert "spring to ground is not resolved" in rejected["rigid + spring to ground"], rejected
    assert "dead time is not resolved" in rejected["rigid + dead time"], rejected


# -- two-mass --------------------------------------------------------------------------------------------------
JM, M, KS, CS, CT = 3e-4, 20.0, 7e6, 300.0, 50.0  # motor [kg m^2], table [kg], screw [N/m], [N s/m], table damper


def two_mass_axis():
    """J_m th'' = K u - B th' - lead F, m s'' = F - c_t s', F = k (lead th - s) + c (lead th' - s')."""
    L = LEAD
    a = np.array([[0, 1, 0, 0], [-KS * L * L / JM, -(B + CS * L * L) / JM, KS * L / JM, CS * L / JM], [0, 0, 0, 1],
                  [KS * L / M, CS * L / M, -KS / M, -(CS + CT) / M]], dtype=float)
    return a, np.array([0.0, K / JM, 0.0, 0.0]), np.array([[0, 0, 1.0, 0], [L, 0, 0, 0]])


def two_mass_frf(seed, motor=True, delay_steps=0):
    table, motor_g = zoh(*two_mass_axis(), delay_steps=delay_steps)
    rng = np.random.default_rng(seed)
    std = np.full(len(LINES_HZ), SIGMA)
    if not motor:
        return FrequencyResponse(LINES_HZ, noisy(table, rng), std, None, None)
    return FrequencyResponse(LINES_HZ, noisy(table, rng), std, noisy(motor_g, rng), std)


def true_mode():
    mode = max(np.linalg.eigvals(two_mass_axis()[0]), key=lambda e: e.imag)
    return abs(mode) / (2 * math.pi), -mode.real / abs(mode)


def test_a_two_mass_axis_gets_every_number_within_its_uncertainty_over_noise_seeds():
    """The resonance as the pole pair's modulus and damping ratio (a damped, stable pole: a positive ratio), the
    total inertia, the table's mass, the screw's stiffness and damping, and the table's damper in B_dynamic."""
    f_r, zeta = true_mode()
    fits = [est.fit_dynamics(two_mass_frf(seed), K, LEAD, B, STEP_S) for seed in range(8)]
    assert all(d.structure == "two-mass" for d in fits)
    truths = {"J": JM + M * LEAD ** 2, "resonance_frequency": f_r, "resonance_damping": zeta, "moving_mass": M,
              "screw_stiffness": KS, "screw_damping": CS}
    for name, truth in truths.items():
        ratio, worst = spread_ratio([getattr(d, name).value for d in fits], [getattr(d, name).std for d in fits],
                                    truth)
        assert 0.4 < ratio < 2.0 and worst < 3.5, (name, ratio, worst)
    d = fits[0]
    assert d.resonance_damping.value > 0 and d.dead_time is None
    assert (d.B_dynamic.value - B) / LEAD ** 2 == pytest.approx(CT, rel=0.2)  # the table's damper at the motor
    assert d.B_dynamic.unit == "N m s/rad" and 0 <= d.B_dynamic.std < d.B_dynamic.value
    assert d.fitted_band_Hz == (LINES_HZ[0], LINES_HZ[-1])
    assert d.rms_log_residual == pytest.approx(1 / math.sqrt(2), rel=0.15)  # the noise's, as for a rigid axis
    rejected = {c["name"]: c["rejected"] for c in d.candidates}
    assert rejected["two-mass"] is None
    assert rejected["two-mass + dead time"] == "the dead time is not resolved (below three standard deviations)"
    units = {name: getattr(d, name).unit for name in truths}
    assert units == {"J": "kg m^2", "resonance_frequency": "Hz", "resonance_damping": "", "moving_mass": "kg",
                     "screw_stiffness": "N/m", "screw_damping": "N s/m"}
    table, motor = d.model(LINES_HZ)
    true_table, true_motor = zoh(*two_mass_axis())
    np.testing.assert_allclose(table, true_table, rtol=0.02)
    np.testing.assert_allclose(motor, true_motor, rtol=0.02)
    names = [c["name"] for c in d.candidates]
    assert names[-2:] == ["two-mass", "two-mass + dead time"]


def test_a_two_mass_axis_with_one_and_a_half_steps_of_dead_time():
    d = est.fit_dynamics(two_mass_frf(1, delay_steps=1.5), K, LEAD, B, STEP_S)
    assert d.structure == "two-mass + dead time"
    assert abs(d.dead_time.value - 1.5 * STEP_S) < 3 * d.dead_time.std and d.dead_time.unit == "s"
    f_r, zeta = true_mode()
    assert abs(d.resonance_frequency.value - f_r) < 3 * d.resonance_frequency.std
    assert abs(d.resonance_damping.value - zeta) < 3 * d.resonance_damping.std


def test_a_two_mass_axis_without_a_motor_encoder_gets_its_resonance_only():
    f_r, zeta = true_mode()
    d = est.fit_dynamics(two_mass_frf(2, motor=False), K, LEAD, B, STEP_S)
    assert d.structure == "two-mass"
    assert d.moving_mass is None and d.screw_stiffness is None and d.screw_damping is None
    assert abs(d.resonance_frequency.value - f_r) < 3.5 * d.resonance_frequency.std
    assert abs(d.resonance_damping.value - zeta) < 3.5 * d.resonance_damping.std
    table, motor = d.model(LINES_HZ)
    assert motor is None
    np.testing.assert_allclose(table, zoh(*two_mass_axis())[0], rtol=0.02)


def test_a_resonance_below_the_peak_ratio_is_not_fitted():
    d = est.fit_dynamics(two_mass_frf(1), K, LEAD, B, STEP_S, peak_ratio=1e6)
    assert d.resonance_frequency is None
    assert all(not c["name"].startswith("two-mass") for c in d.candidates)


# -- too few lines ---------------------------------------------------------------------------------------------
def test_lines_worse_than_ten_percent_are_left_out_and_too_few_refuse_the_fit():
    frf = rigid_frf(1)
    std = np.full(len(LINES_HZ), 0.5)
    std[:8] = est.MAX_LINE_STD  # exactly at the limit: still used
    d = est.fit_dynamics(FrequencyResponse(LINES_HZ, frf.table, std, None, None), K, LEAD, B, STEP_S)
    assert d.fitted_band_Hz == (LINES_HZ[0], LINES_HZ[7])
    std[7] = 0.2
    with pytest.raises(ValueError, match="only 7 lines .* better than 10 %"):
        est.fit_dynamics(FrequencyResponse(LINES_HZ, frf.table, std, None, None), K, LEAD, B, STEP_S)


def test_an_axis_that_cannot_be_fitted_has_every_number_unknown():
    frf = rigid_frf(1)
    d = est.unresolved_dynamics("why", frf, est.NOMINAL_UNITS["linear"])
    assert math.isnan(d.J.value) and math.isnan(d.J.std) and d.J.unit == "kg"
    assert math.isnan(d.B_dynamic.value) and d.B_dynamic.unit == "N s/m"
    assert d.structure == "none" and d.structure_reason == "why" and math.isnan(d.rms_log_residual)
    assert math.isnan(d.B_dynamic.std)
    assert d.fitted_band_Hz == (LINES_HZ[0], LINES_HZ[-1])
    table, motor = d.model(LINES_HZ[:3])
    assert table.shape == (3,) and np.isnan(table).all() and motor is None
    assert d.resonance_frequency is None and d.screw_stiffness is None


@pytest.mark.parametrize("scale", [1.0, 0.01])
def test_the_points_are_weighted_by_their_own_uncertainty_with_a_floor(scale):
    """Points of different uncertainty: the fit is the weighted least squares of the three terms (computed here
    with numpy), a point stated exact weighted as one of 0.1 % of the largest force (also below 1 N)."""
    rng = np.random.default_rng(4)
    sigma = np.where(np.abs(V) < 3e-3, 1.0, 0.05) * scale
    sigma[-1] = 0.0
    force = (0.7 + np.sign(V) * 12.0 + 150.0 * V) * scale + np.maximum(sigma, 0.01 * scale) * rng.standard_normal(len(V))
    fit = est.fit_friction(FrictionPoints(V.copy(), force, sigma))
    weight = 1.0 / np.maximum(sigma, 1e-3 * np.max(np.abs(force)))
    a = np.column_stack([np.ones_like(V), np.sign(V), V])
    q = np.linalg.lstsq(a * weight[:, None], force * weight, rcond=None)[0]
    np.testing.assert_allclose([fit.offset.value, fit.coulomb.value, fit.viscous.value], q, rtol=1e-6)
    residual = (a @ q - force) * weight
    cov = np.linalg.inv((a * weight[:, None]).T @ (a * weight[:, None])) * (residual @ residual) / (len(V) - 3)
    np.testing.assert_allclose([fit.offset.std, fit.coulomb.std, fit.viscous.std], np.sqrt(np.diag(cov)), rtol=1e-4)


def test_a_stribeck_velocity_below_the_slowest_jog_but_within_a_third_of_it_is_resolved():
    """The Stribeck velocity may lie down to 0.3 times the slowest jog (its rise still shows there)."""
    fit = est.fit_friction(friction_points(5, Fs=40.0, vs=3e-4, sigma=0.02))
    assert fit.static is not None, "not resolved"
    assert abs(fit.stribeck_velocity.value - 3e-4) < 3 * fit.stribeck_velocity.std
    assert abs(fit.static.value - 40.0) < 3 * fit.static.std

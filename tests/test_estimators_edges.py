"""The estimators where their rules and numerics decide: the matrix exponential of a diagonal matrix against
``exp`` of its entries at norms where a shorter Taylor series would show, the weighted friction fit with a
Stribeck rise against scipy's ``curve_fit`` on the same weighted problem, a resonance above the excited band
(refused with its reason), and a response that leads (no negative dead time)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import curve_fit

import test_estimators_fits as fits
from cosim.identification import estimators as est
from cosim.identification.estimators import FrequencyResponse, FrictionPoints


@pytest.mark.parametrize("entries", [(-1.2, 0.3), (-10.0, 0.5), (-0.3, 0.2)])
def test_the_matrix_exponential_of_a_diagonal_matrix_is_exp_of_its_entries(entries):
    """Twelve Taylor terms after scaling to a norm of 1/4: the remainder is below 1e-17. At a norm of 1.2 (or a
    scaled argument of 1.25) it would be about 1e-9, which this tolerance shows."""
    m = np.diag(entries)
    expected = np.diag([math.exp(e) for e in entries])
    np.testing.assert_allclose(est._expm(m), expected, rtol=1e-13, atol=0)


def stribeck(v, f0, fc, b, ds, vs):
    return f0 + np.sign(v) * (fc + ds / (1 + (np.abs(v) / vs) ** 2)) + b * v


def test_a_stribeck_fit_of_points_of_unequal_uncertainty_is_the_weighted_least_squares():
    """Points with uncertainties of 0.05-0.4 N (above the fit's floor): the fitted curve, static friction
    ``F_c + dF_s``, the Stribeck velocity and their deviations are those of scipy's weighted least squares of the
    same model (``curve_fit``, its covariance scaled by the residuals, propagated to ``F_c + dF_s``)."""
    v = fits.V
    rng = np.random.default_rng(11)
    sigma = np.where(np.abs(v) < 3e-3, 0.4, 0.05)
    truth = (0.7, 12.0, 150.0, 6.0, 2e-3)
    force = stribeck(v, *truth) + sigma * rng.standard_normal(v.size)
    fit = est.fit_friction(FrictionPoints(v.copy(), force, sigma))
    assert fit.static is not None and fit.stribeck_velocity is not None
    q, cov = curve_fit(stribeck, v, force, p0=truth, sigma=sigma, absolute_sigma=False)
    np.testing.assert_allclose([fit.offset.value, fit.coulomb.value, fit.viscous.value], q[:3], rtol=1e-6)
    assert fit.static.value == pytest.approx(q[1] + q[3], rel=1e-6, abs=0)
    assert fit.stribeck_velocity.value == pytest.approx(q[4], rel=1e-5, abs=0)
    std = np.sqrt(np.diag(cov))
    np.testing.assert_allclose([fit.offset.std, fit.coulomb.std, fit.viscous.std], std[:3], rtol=1e-3)
    static_std = math.sqrt(cov[1, 1] + cov[3, 3] + 2 * cov[1, 3])
    assert fit.static.std == pytest.approx(static_std, rel=1e-3, abs=0)
    assert fit.stribeck_velocity.std == pytest.approx(std[4], rel=1e-3, abs=0)


def test_a_resonance_above_the_excited_band_is_refused_with_its_reason():
    """The two-mass axis (resonance 101.8 Hz) excited up to 88 Hz: the lines below rise towards the resonance,
    the two-mass fit finds it, and refuses it as lying outside the band."""
    lines = fits.LINES_HZ[fits.LINES_HZ <= 90.0]
    table, motor = fits.zoh(*fits.two_mass_axis(), f=lines)
    rng = np.random.default_rng(0)
    std = np.full(lines.size, fits.SIGMA)
    frf = FrequencyResponse(lines, fits.noisy(table, rng), std, fits.noisy(motor, rng), std)
    d = est.fit_dynamics(frf, fits.K, fits.LEAD, fits.B, fits.STEP_S)
    assert d.fitted_band_Hz == (lines[0], lines[-1]) == (4.0, 88.0)
    f_r, _ = fits.true_mode()
    rejected = {c["name"]: c["rejected"] for c in d.candidates}
    for name in ("two-mass", "two-mass + dead time"):
        reason = rejected[name]
        assert reason.startswith("its resonance (") and reason.endswith(" Hz) lies outside the excited band (4-88 Hz)")
        assert float(reason.split("(")[1].split(" Hz")[0]) == pytest.approx(f_r, rel=2e-3)
    assert not d.structure.startswith("two-mass")


def test_a_response_that_leads_gets_no_negative_dead_time():
    """Half a step of advance on the two-mass axis: the dead time is bounded at zero, so the fit with a dead time
    ends at the fit without one (the same residual)."""
    d = est.fit_dynamics(fits.two_mass_frf(0, delay_steps=-0.5), fits.K, fits.LEAD, fits.B, fits.STEP_S)
    rms = {c["name"]: c["rms_weighted_log_residual"] for c in d.candidates}
    assert rms["two-mass + dead time"] == pytest.approx(rms["two-mass"], rel=1e-4, abs=0)
    assert d.dead_time is None or d.dead_time.value >= 0.0


def two_mass(jm, m, ks, cs, ct):
    """The test module's two-mass axis with other numbers (the same equations of motion)."""
    L, b = fits.LEAD, fits.B
    a = np.array([[0, 1, 0, 0], [-ks * L * L / jm, -(b + cs * L * L) / jm, ks * L / jm, cs * L / jm], [0, 0, 0, 1],
                  [ks * L / m, cs * L / m, -ks / m, -(cs + ct) / m]], dtype=float)
    return a, np.array([0.0, fits.K / jm, 0.0, 0.0]), np.array([[0, 0, 1.0, 0], [L, 0, 0, 0]])


def test_the_two_mass_fit_of_a_heavy_table_reaches_the_least_squares_optimum():
    """A table four times heavier (80 kg: 40 % of the inertia; resonance 61 Hz), where the fit's starts lie
    farther from the answer: its weighted residual is the minimum of the same weighted log-response problem,
    solved here from the truth in the axis' own numbers (motor inertia, table mass, screw stiffness and damping,
    table damper) with scipy's ZOH."""
    truth = np.array([fits.JM, 80.0, fits.KS, fits.CS, fits.CT])
    rng = np.random.default_rng(0)
    table, motor = fits.zoh(*two_mass(*truth))
    std = np.full(fits.LINES_HZ.size, fits.SIGMA)
    frf = FrequencyResponse(fits.LINES_HZ, fits.noisy(table, rng), std, fits.noisy(motor, rng), std)
    d = est.fit_dynamics(frf, fits.K, fits.LEAD, fits.B, fits.STEP_S)
    assert d.structure == "two-mass"

    def residuals(log_q):
        model = fits.zoh(*two_mass(*np.exp(log_q)))
        parts = []
        for g, measured in zip(model, (frf.table, frf.motor)):
            r = np.log(g / measured)
            parts += [r.real / fits.SIGMA, (np.mod(r.imag + math.pi, 2 * math.pi) - math.pi) / fits.SIGMA]
        return np.concatenate(parts)

    from scipy.optimize import least_squares
    best = least_squares(residuals, np.log(truth), xtol=1e-12, ftol=1e-12)
    # the estimator's fits end by scipy's default ftol (a cost change below 1e-8 of itself), which on this
    # narrow valley is 1.5e-4 above the minimum in RMS; a start that ends in another valley is 4e-3 or more above
    assert d.rms_log_residual == pytest.approx(math.sqrt(np.mean(best.fun ** 2)), rel=5e-4, abs=0)
    jm, m, ks, cs, _ = np.exp(best.x)
    for estimate, optimum in ((d.J, jm + m * fits.LEAD ** 2), (d.moving_mass, m), (d.screw_stiffness, ks)):
        assert abs(estimate.value - optimum) < 0.5 * estimate.std, (estimate, optimum)


@pytest.mark.parametrize("vs, rise, resolved", [(1.6e-2, 2.0, True), (2e-3, 0.5, False)])
def test_a_stribeck_rise_is_kept_by_its_criteria_computed_independently(vs, rise, resolved):
    """The rules, with the rise's and the velocity's deviations from curve_fit of the same weighted model: a rise
    between 3 and 4 of its deviations with a velocity known to 18 % is kept; one above 3 deviations whose
    velocity is known only to 57 % (more than half itself) is not."""
    points = fits.friction_points(1, Fs=12.0 + rise, vs=vs, sigma=0.2)
    q, cov = curve_fit(stribeck, fits.V, points.force_N, p0=(0.7, 12.0, 150.0, rise, vs), sigma=points.force_std_N)
    ratio, vs_rel = q[3] / math.sqrt(cov[3, 3]), math.sqrt(cov[4, 4]) / q[4]
    if resolved:
        assert 3.0 < ratio < 4.0 and vs_rel < 0.5
    else:
        assert ratio > 3.0 and 0.5 < vs_rel < 1.5
    assert 0.3 * np.abs(fits.V).min() <= q[4] <= np.abs(fits.V).max()
    fit = est.fit_friction(points)
    assert (fit.static is not None) is resolved
    if resolved:
        assert fit.static.value == pytest.approx(q[1] + q[3], rel=1e-5, abs=0)


def test_a_stribeck_rise_that_does_not_halve_the_misfit_is_not_kept():
    """64 jogs with 0.2 N of noise and a rise of 0.7 N: 3.6 deviations, its velocity known to 27 %, but the
    Stribeck terms leave 64 % of the misfit of the curve without them (computed here): not kept."""
    speeds = np.geomspace(5e-4, 6.4e-2, 32)
    v = np.concatenate([speeds, -speeds])
    force = stribeck(v, 0.7, 12.0, 150.0, 0.7, 1.6e-2) + 0.2 * np.random.default_rng(7).standard_normal(v.size)
    sigma = np.full(v.size, 0.2)
    q, cov = curve_fit(stribeck, v, force, p0=(0.7, 12.0, 150.0, 0.7, 1.6e-2), sigma=sigma)
    a = np.column_stack([np.ones_like(v), np.sign(v), v])
    plain = np.linalg.lstsq(a, force, rcond=None)[0]
    misfit = np.sum((stribeck(v, *q) - force) ** 2) / np.sum((a @ plain - force) ** 2)
    assert q[3] / math.sqrt(cov[3, 3]) > 3.0 and math.sqrt(cov[4, 4]) / q[4] < 0.5 and 0.5 < misfit < 0.7
    assert est.fit_friction(FrictionPoints(v, force, sigma)).static is None


def test_a_rigid_axis_with_a_motor_encoder_models_both_channels():
    """On a rigid axis the motor encoder reads the table's response (lead theta = s)."""
    g = fits.zoh(*fits.rigid_axis())[0]
    rng = np.random.default_rng(1)
    std = np.full(fits.LINES_HZ.size, fits.SIGMA)
    frf = FrequencyResponse(fits.LINES_HZ, fits.noisy(g, rng), std, fits.noisy(g, rng), std)
    d = est.fit_dynamics(frf, fits.K, fits.LEAD, fits.B, fits.STEP_S)
    assert d.structure == "rigid"
    table, motor = d.model(fits.LINES_HZ)
    np.testing.assert_array_equal(motor, table)
    np.testing.assert_allclose(table, g, rtol=0.01)


"""The estimators' building blocks against closed forms and independent computations (scipy, hand-built
records): least-squares covariance, linear propagation, the matrix exponential, the zero-order-hold response,
the two-mass equations of motion, the log residuals and the information criterion, the sensor grid and noise,
the frequency response of periods built by hand, the backlash and the pre-sliding travel of hand-built jogs."""

from __future__ import annotations

import math
import types

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.signal import cont2discrete

from cosim.identification import estimators as est
from cosim.identification.estimators import Estimate
from cosim.identification.experiments import Multisine, Window

STEP_S = 1e-3


# -- Estimate ---------------------------------------------------------------------------------------------------
def test_an_estimate_has_its_relative_uncertainty_and_its_dict():
    assert Estimate(-4.0, 1.0, "N").relative_std == 0.25
    assert Estimate(0.0, 1.0, "N").relative_std == math.inf
    assert Estimate(2.0, 0.5, "kg").to_dict() == {"value": 2.0, "std": 0.5, "unit": "kg"}


# -- least squares ------------------------------------------------------------------------------------------------
def test_the_covariance_of_a_straight_line_fit_is_the_textbook_one():
    """y = a x + b: cov = (A^T A)^-1 RSS / (n - 2), as numpy's polyfit states it."""
    rng = np.random.default_rng(1)
    x = np.linspace(0.0, 3.0, 12)
    y = 2.0 * x + 1.0 + 0.1 * rng.standard_normal(len(x))
    (slope, intercept), cov_np = np.polyfit(x, y, 1, cov=True)
    design = np.column_stack([x, np.ones_like(x)])
    residuals = design @ [slope, intercept] - y
    np.testing.assert_allclose(est._covariance(design, residuals), cov_np, rtol=1e-9)


def test_the_covariance_of_a_fit_with_no_spare_point_or_no_residual():
    """n = p: the degrees of freedom are taken as 1; a residual of exactly 0: the scale is 1e-30, not 0."""
    design = np.array([[1.0, 0.0], [0.0, 2.0]])
    np.testing.assert_allclose(est._covariance(design, np.array([3.0, 4.0])), np.diag([25.0, 25.0 / 4]))
    design = np.array([[1.0, 0.0], [0.0, 2.0], [1.0, 1.0]])
    np.testing.assert_allclose(est._covariance(design, np.array([1.0, 2.0, 2.0])),
                               np.linalg.inv(design.T @ design) * 9.0)
    tiny = est._covariance(design, np.zeros(3))
    np.testing.assert_allclose(tiny, np.linalg.inv(design.T @ design) * 1e-30, rtol=1e-12)


def test_propagation_is_the_gradient_sandwich():
    """f(p) = (p0 p1, p0^2, p2^2): the standard deviations sqrt(g C g^T) with the analytic gradient; a parameter
    at 0 is stepped by 1e-12, so that a quadratic's zero slope there stays zero."""
    cov = np.array([[0.04, 0.01, 0.0], [0.01, 0.09, 0.0], [0.0, 0.0, 0.25]])
    p = np.array([2.0, -3.0, 0.0])

    def f(q):
        return np.array([q[0] * q[1], q[0] ** 2, q[2] ** 2])

    grad = np.array([[p[1], p[0], 0.0], [2 * p[0], 0.0, 0.0], [0.0, 0.0, 0.0]])
    expected = np.sqrt(np.einsum("ij,jk,ik->i", grad, cov, grad))
    got = est._propagate(f, p, cov)
    np.testing.assert_allclose(got[:2], expected[:2], rtol=1e-5)
    assert got[2] < 1e-9
    # a scalar function and a negative parameter
    assert est._propagate(lambda q: q[0] ** 3, np.array([-2.0]), np.array([[0.01]]))[0] == \
        pytest.approx(12.0 * 0.1, rel=1e-5)


# -- discretisation --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("scale", [0.1, 0.2, 1.2, 3.0, 400.0])
def test_the_matrix_exponential_is_scipys(scale):
    rng = np.random.default_rng(2)
    m = rng.standard_normal((4, 4))
    m *= scale / np.abs(m).sum(axis=0).max()
    np.testing.assert_allclose(est._expm(m), expm(m), rtol=1e-10, atol=1e-12 * np.abs(expm(m)).max())


def test_the_zero_order_hold_response_is_scipys_discretisation():
    """A damped oscillator, two outputs: C (zI - Ad)^-1 Bd with scipy's ZOH."""
    a = np.array([[0.0, 1.0], [-(2 * math.pi * 30) ** 2, -2 * 0.05 * 2 * math.pi * 30]])
    b = np.array([0.0, 3.0])
    c = np.array([[1.0, 0.0], [0.5, 2e-3]])
    ad, bd, *_ = cont2discrete((a, b[:, None], c, np.zeros((2, 1))), STEP_S, method="zoh")
    f = np.array([1.0, 10.0, 29.0, 31.0, 200.0])
    z = np.exp(2j * math.pi * f * STEP_S)
    expected = np.array([[(c @ np.linalg.solve(zk * np.eye(2) - ad, bd))[i, 0] for zk in z] for i in range(2)])
    np.testing.assert_allclose(est._zoh_response(a, b, c, f, STEP_S), expected, rtol=1e-9)


def test_the_two_mass_matrices_are_the_equations_of_motion():
    """J_m th'' = K u - B th' - lead F, m s'' = F - c_t s', F = k (lead th - s) + c (lead th' - s'), with
    m = share J / lead^2, k = m w_a^2, c = 2 zeta sqrt(k m)."""
    J, B, K, lead, share, w_a, zeta, c_t = 5e-4, 1e-2, 0.5, 0.01 / (2 * math.pi), 0.4, 2 * math.pi * 150, 0.03, 40.0
    m = share * J / lead ** 2
    j_m = J - m * lead ** 2
    k = m * w_a ** 2
    c = 2 * zeta * math.sqrt(k * m)
    a, b = est._two_mass_matrices(J, B, K, lead, share, w_a, zeta, c_t)
    rng = np.random.default_rng(3)
    for _ in range(3):
        th, om, s, v = rng.standard_normal(4) * [1.0, 10.0, lead, 10 * lead]
        u = rng.standard_normal()
        F = k * (lead * th - s) + c * (lead * om - v)
        expected = [om, (K * u - B * om - lead * F) / j_m, v, (F - c_t * v) / m]
        np.testing.assert_allclose(a @ [th, om, s, v] + b * u, expected, rtol=1e-9, atol=1e-9)
    # an undamped screw on a free table: the antiresonance is w_a, the resonance w_a / sqrt(1 - share)
    a, _ = est._two_mass_matrices(J, 0.0, K, lead, share, w_a, 0.0, 0.0)
    freqs = sorted(abs(e.imag) for e in np.linalg.eigvals(a))
    assert freqs[-1] == pytest.approx(w_a / math.sqrt(1 - share), rel=1e-9)


def test_the_rigid_matrices_are_J_th_dd_plus_B_th_d_equals_K_u():
    a, b = est._rigid_matrices(2.0, 3.0, 5.0)
    np.testing.assert_allclose(a @ [7.0, 11.0] + b * 13.0, [11.0, (5.0 * 13.0 - 3.0 * 11.0) / 2.0])


def test_a_table_damper_at_the_motor_is_c_lead_squared():
    assert est.p_table_damping(300.0, 0.002) == pytest.approx(300.0 * 4e-6)


# -- residuals and the criterion --------------------------------------------------------------------------------
def test_log_residuals_are_log_magnitude_and_wrapped_phase_over_the_uncertainty():
    measured = np.array([1.0 + 0j, 2.0 + 0j, -1.0 + 0j])
    model = np.array([math.e * np.exp(0.2j), 2.0 * np.exp(-3.0j), 1j])
    std = np.array([0.5, 1e-4, 0.1])  # the middle one below the 0.2 % floor
    r = est._log_residuals(model, measured, std)
    w = np.array([2.0, 500.0, 10.0])
    np.testing.assert_allclose(r[:3], [1.0 * 2.0, 0.0, 0.0], atol=1e-12)
    # phases: 0.2; -3.0; the model leads -1 by -pi/2 (i = -1 * exp(-i pi/2)), wrapped into [-pi, pi)
    np.testing.assert_allclose(r[3:], np.array([0.2, -3.0, -math.pi / 2]) * w, rtol=1e-12)
    wrapped = est._log_residuals(np.array([np.exp(3.5j)]), np.array([1.0 + 0j]), np.array([1.0]))
    assert wrapped[1] == pytest.approx(3.5 - 2 * math.pi)


def test_the_information_criterion_is_n_log_rss_over_n_plus_p_log_n():
    r = np.array([1.0, -2.0, 2.0, 0.5])
    assert est._bic(r, 3) == pytest.approx(4 * math.log(9.25 / 4) + 3 * math.log(4))
    assert est._bic(np.zeros(5), 1) == pytest.approx(5 * math.log(1e-300 / 5) + math.log(5))


def test_resolved_is_more_than_three_standard_deviations():
    assert est._resolved(3.01, 1.0) and not est._resolved(3.0, 1.0) and not est._resolved(-4.0, 1.0)
    assert not est._resolved(5.0, math.nan) and not est._resolved(5.0, math.inf)


# -- sensors ---------------------------------------------------------------------------------------------------
def test_an_encoder_grid_is_found_and_its_readings_carry_q_over_root_12():
    q = 1e-6
    creep = np.round(np.linspace(0.0, 40e-6, 800) / q) * q + 5e-6
    sensor = est.sensor_estimate(creep, np.full(100, 5e-6), "m", STEP_S)
    assert sensor.resolution.value == pytest.approx(q, rel=1e-9)
    assert sensor.resolution.std < 1e-9 * q and sensor.resolution.unit == "m"
    assert sensor.finest_step == pytest.approx(q, rel=1e-9)
    assert sensor.noise_at_rest.value == 0.0 and sensor.drift_at_rest is None
    assert sensor.reading_std() == pytest.approx(q / math.sqrt(12))


def test_readings_off_the_grid_or_too_few_levels_have_no_resolution():
    q = 1e-6
    off = np.round(np.linspace(0.0, 40e-6, 800) / q) * q
    off[100:] += 0.03 * q  # the upper levels 3 % of a count off the grid
    assert est.sensor_estimate(off, None, "m").resolution is None
    few = np.repeat(np.arange(5) * q, 20)  # 4 steps: too few to call it a grid
    assert est.sensor_estimate(few, None, "m").resolution is None
    five = np.repeat(np.arange(6) * q, 20)
    assert est.sensor_estimate(five, None, "m").resolution.value == pytest.approx(q)
    sparse = np.concatenate([np.arange(4) * q, 3 * q + np.arange(1, 5) * 4 * q])  # most steps 4 counts
    assert est.sensor_estimate(sparse, None, "m").resolution is None
    nothing = est.sensor_estimate(np.full(10, 1.0), None, "m")
    assert math.isnan(nothing.finest_step) and nothing.resolution is None
    assert math.isnan(nothing.noise_at_rest.value) and math.isnan(nothing.noise_at_rest.std)
    assert nothing.reading_std() == 0.0  # no grid, no noise known


def test_the_resolution_uncertainty_is_the_scatter_of_the_finest_steps_over_root_n():
    q = 1e-6
    steps = q * np.array([1.0, 1.005, 0.995, 1.01, 0.99, 1.0, 1.0, 1.005])
    levels = np.concatenate([[0.0], np.cumsum(steps)])
    # the levels are off an exact grid by less than 2 % of a count
    sensor = est.sensor_estimate(np.repeat(levels, 3), None, "m")
    assert sensor.resolution.value == pytest.approx(float(np.median(steps)), rel=1e-9)
    assert sensor.resolution.std == pytest.approx(steps.std() / math.sqrt(len(steps)), rel=1e-6)


def test_noise_at_rest_and_its_uncertainty_over_noise_seeds():
    """White noise of sigma at rest: the stated noise is sigma within its uncertainty sigma / sqrt(2 (n - 1)),
    and that uncertainty is the spread of the estimate over 60 seeds."""
    sigma, n = 2e-7, 400
    values, stds = [], []
    for seed in range(60):
        rest = 1e-3 + sigma * np.random.default_rng(seed).standard_normal(n)
        noise = est.sensor_estimate(np.zeros(3), rest, "m", STEP_S).noise_at_rest
        values.append(noise.value)
        stds.append(noise.std)
    assert np.mean(stds) == pytest.approx(sigma / math.sqrt(2 * (n - 1)), rel=0.02)
    assert np.mean(values) == pytest.approx(sigma, abs=3 * np.mean(stds) / math.sqrt(60))
    assert np.std(values, ddof=1) == pytest.approx(np.mean(stds), rel=0.25)


def test_a_drift_at_rest_its_uncertainty_over_seeds_and_the_noise_about_it():
    """A slope of 3 sigma-of-slope is drift: its stated uncertainty is the spread of the slope over seeds, and the
    noise is the scatter about the line, not about the mean."""
    sigma, n, step = 1e-7, 500, 2e-3
    t = (np.arange(n) - 0.5 * (n - 1)) * step
    slope_std = sigma / math.sqrt(float(t @ t))
    slopes, stds, noises = [], [], []
    for seed in range(40):
        rest = 2e-3 + 20 * slope_std * t + sigma * np.random.default_rng(100 + seed).standard_normal(n)
        sensor = est.sensor_estimate(np.zeros(3), rest, "m", step)
        assert sensor.drift_at_rest is not None and sensor.drift_at_rest.unit == "m/s"
        slopes.append(sensor.drift_at_rest.value)
        stds.append(sensor.drift_at_rest.std)
        noises.append(sensor.noise_at_rest.value)
    assert np.mean(stds) == pytest.approx(slope_std, rel=0.05)
    assert np.mean(slopes) == pytest.approx(20 * slope_std, abs=3 * slope_std / math.sqrt(40))
    assert np.std(slopes, ddof=1) == pytest.approx(slope_std, rel=0.3)
    assert np.mean(noises) == pytest.approx(sigma, rel=0.02)
    # the same noise without the drift: no drift reported, a step of 1 ms by default
    still = est.sensor_estimate(np.zeros(3), 2e-3 + sigma * np.random.default_rng(1).standard_normal(n), "m")
    assert still.drift_at_rest is None and still.noise_at_rest.value == pytest.approx(sigma, rel=0.1)
    # a drift on a rest that reads one value (a coarse encoder) is no drift
    assert est.sensor_estimate(np.zeros(3), np.full(n, 1e-3), "m").drift_at_rest is None
    assert math.isnan(est.sensor_estimate(np.zeros(3), np.zeros(3), "m").noise_at_rest.value)
    four = est.sensor_estimate(np.zeros(3), np.array([0.0, 1.0, 0.0, 1.0]), "m")
    assert four.noise_at_rest.value == pytest.approx(0.5)


def test_one_readings_deviation_is_quantisation_and_noise_in_quadrature():
    q, noise = 1e-6, 2e-7
    sensor = est.SensorEstimate(Estimate(q, 0.0, "m"), Estimate(noise, 0.0, "m"), q)
    assert sensor.reading_std() == pytest.approx(math.hypot(q / math.sqrt(12), noise))
    assert est.SensorEstimate(None, Estimate(noise, 0.0, "m"), q).reading_std() == pytest.approx(noise)


# -- a record built by hand -----------------------------------------------------------------------------------
def hand_record(columns: dict[str, np.ndarray], windows: list[Window], multisine: Multisine | None = None,
                axis: str = "x"):
    """An AxisRecord-like object: the columns of axis ``axis`` and the windows; nothing simulated."""
    n = len(next(iter(columns.values())))
    names = {"u": f"u_{axis}", "position": axis, "motor_angle": f"theta_{axis}", "ref": f"{axis}_ref"}
    data = {"time": np.arange(n) * STEP_S, **{names[k]: v for k, v in columns.items()}}
    return types.SimpleNamespace(axis=axis, data=data, step_s=STEP_S, multisine=multisine,
                                 profile=types.SimpleNamespace(windows=windows),
                                 column=lambda name: data.get(names[name]),
                                 indices=lambda w: slice(round(w.start_s / STEP_S), round(w.end_s / STEP_S)))


def periods_record(multisine: Multisine, gains: list[complex], u_scales: list[float], noise_m: float = 0.0,
                   seed: int = 0, motor_gain: complex | None = None, lead: float = 1.0, axis: str = "x"):
    """One frf window of len(gains) periods after a period that is not read; period p's response is
    ``gains[p]`` times the command, which is ``u_scales[p]`` times the multisine; the reference a ramp."""
    n = round(multisine.period_s / STEP_S)
    one = multisine.samples(n, STEP_S)
    spectrum = np.fft.rfft(one)
    u_parts, x_parts = [np.zeros(n)], [np.zeros(n)]
    m_parts = [np.zeros(n)]

    def at_lines(g):
        full = np.zeros(len(spectrum), dtype=complex)
        full[multisine.harmonics] = g
        return full

    for g, s in zip(gains, u_scales):
        u_parts.append(s * one)
        x_parts.append(np.fft.irfft(at_lines(g) * s * spectrum, n))
        m_parts.append(np.fft.irfft(at_lines(motor_gain if motor_gain is not None else g) * s * spectrum, n))
    u = np.concatenate(u_parts)
    ref = 0.02 * np.arange(len(u)) * STEP_S - 0.01
    rng = np.random.default_rng(seed)
    x = ref + np.concatenate(x_parts) + noise_m * rng.standard_normal(len(u))
    theta = (ref + np.concatenate(m_parts) + noise_m * rng.standard_normal(len(u))) / lead
    end = len(u) * STEP_S
    windows = [Window("jog", 0.0, n * STEP_S, 0.02), Window("frf", n * STEP_S, end, 0.02)]
    return hand_record({"u": u, "position": x, "motor_angle": theta, "ref": ref}, windows, multisine, axis)


def test_the_response_of_periods_built_by_hand_is_the_mean_output_over_the_mean_command():
    """Periods of gains G(1+d), G(1-d), G and commands 1, 2, 1: the response is mean(y)/mean(u) =
    G (1 + d + 2 - 2d + 1) / 4 = G (1 - d/4), not the mean of the ratios (G)."""
    ms = Multisine.design(0.1, (10.0, 200.0), 0.5)
    G, d = 2e-3 * np.exp(-1j * 0.7), 0.3
    record = periods_record(ms, [G * (1 + d), G * (1 - d), G], [1.0, 2.0, 1.0], motor_gain=3 * G, lead=0.5)
    frf = est.frequency_response(record, 0.5)
    np.testing.assert_allclose(frf.frequency_Hz, ms.frequencies_Hz)
    np.testing.assert_allclose(frf.table, G * (1 - d / 4), rtol=1e-9)
    np.testing.assert_allclose(frf.motor, 3 * G, rtol=1e-9)
    np.testing.assert_allclose(frf.motor_std, 0.0, atol=1e-9)


def test_the_scatter_of_the_periods_is_the_lines_uncertainty():
    """Gains G(1+d), G(1-d), G with equal commands: the mean is G, the magnitudes of the periods' relative
    deviations d, d, 0, whose standard deviation (ddof 1) is d / sqrt(3), over sqrt(3) periods: d / 3 at every line.
    (The spread of the magnitudes, not their RMS: see docs/contributing.md on what this leaves out.)"""
    ms = Multisine.design(0.1, (10.0, 200.0), 0.5)
    G, d = 1e-3 * np.exp(1j * 2.0), 0.06
    frf = est.frequency_response(periods_record(ms, [G * (1 + d), G * (1 - d), G], [1.0] * 3), 1.0)
    np.testing.assert_allclose(frf.table, G, rtol=1e-9)
    np.testing.assert_allclose(frf.table_std, d / 3, rtol=1e-6)


def test_the_noise_floor_of_a_line_is_sigma_root_n_over_the_output_over_root_periods():
    """Noiseless periods, a stated reading noise sigma: every line's uncertainty is sigma sqrt(n) / |Y| /
    sqrt(P), the relative deviation of the mean of P periods of white noise (rfft of n samples: E|N|^2 = n
    sigma^2)."""
    ms = Multisine.design(0.2, (5.0, 100.0), 0.5)
    n = round(ms.period_s / STEP_S)
    G = 1e-4
    frf = est.frequency_response(periods_record(ms, [G] * 4, [1.0] * 4), 1.0, table_noise_m=1e-7,
                                 motor_noise_m=3e-7)
    y = np.abs(G * np.fft.rfft(ms.samples(n, STEP_S))[ms.harmonics])
    np.testing.assert_allclose(frf.table_std, 1e-7 * math.sqrt(n) / y / 2.0, rtol=1e-6)
    np.testing.assert_allclose(frf.motor_std, 3e-7 * math.sqrt(n) / y / 2.0, rtol=1e-6)


def test_the_stated_line_uncertainty_matches_the_spread_over_noise_seeds():
    """Reading noise sigma on the table and the motor: over 30 seeds, the RMS relative error of each line's mean
    is the stated uncertainty (the scatter of the periods adds about 10 % in quadrature)."""
    ms = Multisine.design(0.1, (10.0, 300.0), 0.5)
    G = 5e-5 * np.exp(-1j * np.linspace(0.1, 2.0, len(ms.harmonics)))
    errors, stated = [], []
    for seed in range(30):
        record = periods_record(ms, [G] * 6, [1.0] * 6, noise_m=2e-7, seed=seed, lead=2.0)
        frf = est.frequency_response(record, 2.0, table_noise_m=2e-7, motor_noise_m=2e-7)
        errors.append(np.abs(frf.table / G - 1))
        errors.append(np.abs(frf.motor / G - 1))
        stated += [frf.table_std, frf.motor_std]
    ratio = np.sqrt(np.mean(np.square(errors))) / np.mean(stated)
    assert 0.8 < ratio < 1.05, ratio


def test_a_frequency_response_needs_two_periods_and_reads_only_frf_windows():
    ms = Multisine.design(0.1, (10.0, 200.0), 0.5)
    record = periods_record(ms, [1e-3], [1.0])
    with pytest.raises(ValueError, match="fewer than two multisine periods"):
        est.frequency_response(record, 1.0)
    without_motor = periods_record(ms, [1e-3, 1e-3], [1.0, 1.0], axis="y")
    del without_motor.data["theta_y"]
    frf = est.frequency_response(without_motor, 1.0)
    assert frf.motor is None and frf.motor_std is None
    np.testing.assert_allclose(frf.table, 1e-3, rtol=1e-9)


# -- backlash -----------------------------------------------------------------------------------------------------
def backlash_record(backlash_m, k_N_m, d0_m, forces_N, speeds, noise_m=0.0, seed=0, lead=1e-3, samples=200):
    """Jog windows in which the motor leads the table by d0 + sign(v) b / 2 + F / k (the table's position a
    ramp), and a friction fit whose points carry F (+ its viscous part) at each window's velocity."""
    rng = np.random.default_rng(seed)
    table, motor, windows = [], [], []
    for i, (force, v) in enumerate(zip(forces_N, speeds)):
        t = np.arange(samples) * STEP_S
        x = 0.01 + v * t
        lead_by = d0_m + math.copysign(0.5 * backlash_m, v) + force / k_N_m
        table.append(x)
        motor.append((x + lead_by + noise_m * rng.standard_normal(samples)) / lead)
        windows.append(Window("jog", i * samples * STEP_S, (i + 1) * samples * STEP_S, v))
    viscous = 30.0
    points = est.FrictionPoints(np.array(speeds), np.array(forces_N) + viscous * np.array(speeds), np.ones(len(speeds)))
    friction = est.FrictionFit(coulomb=Estimate(10.0, 0.1, "N"), viscous=Estimate(viscous, 1.0, "N s/m"),
                               offset=Estimate(0.0, 0.1, "N"), static=None, stribeck_velocity=None, points=points,
                               rms_residual_N=0.0)
    record = hand_record({"u": np.zeros(len(speeds) * samples), "position": np.concatenate(table),
                          "motor_angle": np.concatenate(motor)}, windows)
    return record, friction


SPEEDS = [0.001, -0.001, 0.004, -0.004, 0.016, -0.016]
FORCES = [12.0, -11.0, 13.0, -12.5, 15.0, -14.0]


def test_the_backlash_of_hand_built_jogs_is_found_exactly():
    b, k = 3e-6, 2e6
    record, friction = backlash_record(b, k, 1e-6, FORCES, SPEEDS)
    value, misfit = est.fit_backlash(record, friction, Estimate(k, 0.0, "N/m"), 1e-3)
    assert value.value == pytest.approx(b, rel=1e-6) and value.unit == "m"
    assert value.std < 1e-6 * b and misfit < 1e-6 * b
    # the stiffness's uncertainty propagates: db/dk = d/dk mean-difference of F/k over the two directions
    sk = 2e5
    with_std, _ = est.fit_backlash(record, friction, Estimate(k, sk, "N/m"), 1e-3)
    pos = np.array(FORCES)[np.array(SPEEDS) > 0].mean()
    neg = np.array(FORCES)[np.array(SPEEDS) < 0].mean()
    # b = mean(offset+) - mean(offset-) - (pos - neg) / k, its change over one standard deviation of k
    assert with_std.std == pytest.approx((pos - neg) / (k * (k + sk)) * sk, rel=1e-6)
    assert with_std.value == pytest.approx(b, rel=1e-6)


def test_the_backlash_uncertainty_is_its_spread_over_noise_seeds():
    b, k = 3e-6, 2e6
    values, stds, misfits = [], [], []
    for seed in range(40):
        record, friction = backlash_record(b, k, 1e-6, FORCES, SPEEDS, noise_m=5e-7, seed=seed, samples=20)
        value, misfit = est.fit_backlash(record, friction, Estimate(k, 0.0, "N/m"), 1e-3)
        values.append(value.value)
        stds.append(value.std)
        misfits.append(misfit)
    # each window's mean carries 5e-7 / sqrt(20); b is the difference of two means of three windows
    expected = 5e-7 / math.sqrt(20) * math.sqrt(2 / 3)
    assert np.std(values, ddof=1) == pytest.approx(expected, rel=0.3)
    assert np.sqrt(np.mean(np.square(stds))) == pytest.approx(expected, rel=0.3)
    assert np.mean(values) == pytest.approx(b, abs=3 * expected / math.sqrt(40))
    # the misfit is the RMS residual of six windows less two parameters
    assert np.sqrt(np.mean(np.square(misfits))) == pytest.approx(5e-7 / math.sqrt(20) * math.sqrt(4 / 6), rel=0.3)


def test_no_backlash_without_a_motor_encoder_a_stiffness_or_both_directions():
    record, friction = backlash_record(3e-6, 2e6, 0.0, FORCES, SPEEDS)
    k = Estimate(2e6, 0.0, "N/m")
    assert est.fit_backlash(record, friction, None, 1e-3)[0] is None
    assert est.fit_backlash(record, friction, Estimate(0.0, 0.0, "N/m"), 1e-3)[0] is None
    one_way, friction_one = backlash_record(3e-6, 2e6, 0.0, [12.0] * 4, [0.001, 0.002, 0.004, 0.008])
    assert est.fit_backlash(one_way, friction_one, k, 1e-3)[0] is None
    three, friction_three = backlash_record(3e-6, 2e6, 0.0, FORCES[:3], SPEEDS[:3])
    assert est.fit_backlash(three, friction_three, k, 1e-3)[0] is None
    short, friction_short = backlash_record(3e-6, 2e6, 0.0, FORCES, SPEEDS, samples=9)
    assert est.fit_backlash(short, friction_short, k, 1e-3)[0] is None
    del record.data["theta_x"]
    none, misfit = est.fit_backlash(record, friction, k, 1e-3)
    assert none is None and math.isnan(misfit)
    four, friction_four = backlash_record(3e-6, 2e6, 0.0, FORCES[:4], SPEEDS[:4])
    assert est.fit_backlash(four, friction_four, k, 1e-3)[0].value == pytest.approx(3e-6, rel=1e-6)


# -- pre-sliding ------------------------------------------------------------------------------------------------
def presliding_record(s0s, speeds, F_c=10.0, F_start=-8.0, viscous=50.0, mass=4.0, force_per_volt=100.0,
                      samples=400, lead=1e-3, motor=True, wobble=0.0, motor_only=False, x0=0.01):
    """Reversal windows at speed ``v`` (after 20 samples at rest at ``x0``), the travel ``|v| t + B sin(w t)`` with
    ``B w = wobble |v|`` at 10 Hz (``motor_only``: the motor wobbles, the table travels ``|v| t``), the friction
    rising from ``F_start`` to ``F_c`` over the table's travel with length ``s0`` (the bristle law); the command
    carries that force, the viscous part at the window's speed and the mass times the motor's acceleration.
    ``samples`` may be one per window."""
    u, x, theta, windows = [], [], [], []
    pad = 20
    counts = samples if isinstance(samples, (list, tuple)) else [samples] * len(s0s)
    base = 0
    for s0, v, count in zip(s0s, speeds, counts):
        t = np.arange(count) * STEP_S
        sign = math.copysign(1.0, v)
        w = 2 * math.pi * 10.0
        wobble_m = wobble * abs(v) / w * np.sin(w * t)
        accel = -wobble * abs(v) * w * np.sin(w * t)
        travel = abs(v) * t + (0.0 if motor_only else wobble_m)
        force = F_c - (F_c - F_start) * np.exp(-travel / s0)
        u.append(np.zeros(pad))
        x.append(np.full(pad, x0))
        theta.append(np.full(pad, x0 / lead))
        u.append(sign * (force + viscous * abs(v) + mass * accel) / force_per_volt)
        x.append(x0 + sign * travel)
        theta.append((x0 + sign * (abs(v) * t + wobble_m)) / lead)
        windows.append(Window("reversal", (base + pad) * STEP_S, (base + pad + count) * STEP_S, v))
        base += pad + count
    columns = {"u": np.concatenate(u), "position": np.concatenate(x)}
    if motor:
        columns["motor_angle"] = np.concatenate(theta)
    friction = est.FrictionFit(coulomb=Estimate(F_c, 0.1, "N"), viscous=Estimate(viscous, 1.0, "N s/m"),
                               offset=Estimate(0.0, 0.1, "N"), static=None, stribeck_velocity=None,
                               points=est.FrictionPoints(np.zeros(0), np.zeros(0), np.zeros(0)), rms_residual_N=0.0)
    return hand_record(columns, windows), friction, mass * lead ** 2


def test_the_presliding_travel_of_hand_built_reversals_is_the_bristle_length():
    """Without a Stribeck rise g(v) = F_c, so the pre-sliding travel is s0; three windows of s0 = 20, 25 and 40 um
    give their median and the standard error std / sqrt(3)."""
    s0s = np.array([20e-6, 25e-6, 40e-6])
    record, friction, J = presliding_record(s0s, [0.002, -0.002, 0.004])
    value, curves = est.fit_presliding(record, friction, 100.0, J, 1e-3)
    assert value.unit == "m" and len(curves) == 3
    assert value.value == pytest.approx(25e-6, rel=0.02)
    assert value.std == pytest.approx(s0s.std(ddof=1) / math.sqrt(3), rel=0.05)
    travel, force = curves[0]
    assert force[-1] == pytest.approx(10.0, rel=0.01) and travel[0] < 2e-5  # the curve starts at the reversal


def test_presliding_with_a_stribeck_rise_divides_by_the_sliding_friction_at_that_speed():
    """g(v) = F_c + (F_s - F_c) / (1 + (v / v_s)^2): the travel is s0 F_c / g(v)."""
    s0, v, F_c, F_s, v_s = 30e-6, 0.002, 10.0, 14.0, 0.002
    g = F_c + (F_s - F_c) / (1 + (v / v_s) ** 2)
    record, friction, J = presliding_record([s0], [v], F_c=g, motor=False)
    friction = est.FrictionFit(coulomb=Estimate(F_c, 0.1, "N"), viscous=friction.viscous,
                               offset=Estimate(0.5, 0.1, "N"), static=Estimate(F_s, 0.1, "N"),
                               stribeck_velocity=Estimate(v_s, 1e-4, "m/s"), points=friction.points, rms_residual_N=0)
    # the offset is taken off g(v) as computed from the curve (force_N includes it)
    value, _ = est.fit_presliding(record, friction, 100.0, J, 1e-3)
    assert value.value == pytest.approx(s0 * F_c / g, rel=0.03)
    assert value.std == pytest.approx(value.value)  # one window: its own value as uncertainty


def test_the_mass_is_taken_off_the_presliding_force():
    """A window whose speed oscillates: the command carries m a besides friction, and the estimate is still s0
    (and not without the mass)."""
    s0, v, mass, lead = 30e-6, -0.002, 400.0, 1e-3
    record, friction, J = presliding_record([s0], [v], mass=mass, lead=lead, wobble=0.5)
    value, _ = est.fit_presliding(record, friction, 100.0, J, lead)
    assert value.value == pytest.approx(s0, rel=0.02)
    assert est.fit_presliding(record, friction, 100.0, 0.0, lead)[0].value != pytest.approx(s0, rel=0.2)


def test_fast_reversals_or_none_give_no_presliding_travel():
    record, friction, J = presliding_record([30e-6, 30e-6], [0.001, 0.0041])
    value, curves = est.fit_presliding(record, friction, 100.0, J, 1e-3)
    assert len(curves) == 1  # the second runs faster than 4.01 times the slowest
    record.profile.windows = [Window("jog", w.start_s, w.end_s, w.speed_m_s) for w in record.profile.windows]
    assert est.fit_presliding(record, friction, 100.0, J, 1e-3) == (None, [])
    short, friction, J = presliding_record([30e-6], [0.001], samples=31)
    assert est.fit_presliding(short, friction, 100.0, J, 1e-3)[0] is None
    long_s0, friction, J = presliding_record([5e-3], [0.001])  # no build-up within the window
    assert est.fit_presliding(long_s0, friction, 100.0, J, 1e-3)[0] is None


def test_the_motor_encoder_gives_the_acceleration_and_the_table_the_travel():
    """The motor wobbles, the table does not (a compliant screw): the inertia is the motor's acceleration times
    the mass, the bristle law runs over the table's travel."""
    s0, lead = 30e-6, 1e-3
    record, friction, J = presliding_record([s0], [0.002], mass=400.0, lead=lead, wobble=0.5, motor_only=True)
    assert est.fit_presliding(record, friction, 100.0, J, lead)[0].value == pytest.approx(s0, rel=0.02)


def test_reversals_at_up_to_4_01_times_the_slowest_are_read_in_any_order():
    slowest = 0.002
    record, friction, J = presliding_record([30e-6] * 4, [slowest, 4.02 * slowest, -4.01 * slowest, -slowest])
    value, curves = est.fit_presliding(record, friction, 100.0, J, 1e-3)
    assert len(curves) == 3 and value.value == pytest.approx(30e-6, rel=0.02)


def test_a_reversal_needs_twenty_samples_after_the_edges_and_a_build_up_within_half_its_travel():
    """A window of 30 samples keeps 30 + 2 - 12 = 20 (enough), one of 29 keeps 19 (not); a window whose fit
    finds no build-up is skipped, and the windows after it are still read."""
    record, friction, J = presliding_record([5e-6], [0.002], samples=30)
    assert est.fit_presliding(record, friction, 100.0, J, 1e-3)[0].value == pytest.approx(5e-6, rel=0.05)
    record, friction, J = presliding_record([5e-6], [0.002], samples=29)
    assert est.fit_presliding(record, friction, 100.0, J, 1e-3)[0] is None
    record, friction, J = presliding_record([5e-6, 5e-3, 30e-6], [0.002, 0.002, 0.002], samples=[29, 400, 400])
    value, curves = est.fit_presliding(record, friction, 100.0, J, 1e-3)
    assert len(curves) == 1 and value.value == pytest.approx(30e-6, rel=0.02)


def test_a_small_friction_builds_up_from_below_zero_to_above_zero():
    record, friction, J = presliding_record([30e-6], [-0.002], F_c=0.5, F_start=-0.4)
    assert est.fit_presliding(record, friction, 100.0, J, 1e-3)[0].value == pytest.approx(30e-6, rel=0.02)


def test_two_reversals_give_the_standard_error_of_their_two_values():
    record, friction, J = presliding_record([20e-6, 30e-6], [0.002, -0.002])
    value, _ = est.fit_presliding(record, friction, 100.0, J, 1e-3)
    assert value.value == pytest.approx(25e-6, rel=0.02)  # the median of two is their mean
    assert value.std == pytest.approx(10e-6 / 2, rel=0.05)  # |a - b| / sqrt(2) / sqrt(2)


def test_the_backlash_reads_the_jog_windows_of_ten_samples_or_more_that_the_friction_points_read():
    """A rest window first and a jog window of 9 samples among those of 10: neither is a friction point nor read by
    the backlash (which pairs its windows with the friction points in order)."""
    b, k = 3e-6, 2e6
    speeds = [0.001, -0.001, 0.002, -0.002, 0.004, -0.004]
    forces = [12.0, -11.0, 12.5, -11.5, 13.0, -12.5]
    record, friction = backlash_record(b, k, 1e-6, forces, speeds, samples=10)
    x, theta = record.data["x"], record.data["theta_x"]
    rest = Window("rest", 0.0, 0.02, 0.0)
    n = len(x)
    short = Window("jog", (n + 20) * STEP_S, (n + 29) * STEP_S, 0.003)
    record.data["x"] = np.concatenate([np.full(20, 0.01), x, np.zeros(9)])
    record.data["theta_x"] = np.concatenate([np.full(20, 0.01 / 1e-3), theta, np.full(9, 5.0)])
    record.data["u_x"] = np.zeros(n + 29)
    record.data["time"] = np.arange(n + 29) * STEP_S
    shifted = [Window(w.kind, w.start_s + 0.02, w.end_s + 0.02, w.speed_m_s) for w in record.profile.windows]
    record.profile.windows = [rest, *shifted[:3], short, *shifted[3:]]
    value, _ = est.fit_backlash(record, friction, Estimate(k, 0.0, "N/m"), 1e-3)
    assert value is not None and value.value == pytest.approx(b, rel=1e-6)


def test_a_soft_screw_still_gives_a_backlash():
    """Any positive stiffness is taken off, 0.5 N/m too."""
    record, friction = backlash_record(3e-6, 0.5, 1e-6, FORCES, SPEEDS)
    value, _ = est.fit_backlash(record, friction, Estimate(0.5, 0.0, "N/m"), 1e-3)
    assert value.value == pytest.approx(3e-6, rel=1e-4)


def test_a_missing_level_is_on_the_grid_and_the_resolution_spread_reads_the_finest_steps_only():
    """Levels 0..5 and 7..10 counts (the 6th never read): a grid of q, its spread from the one-count steps (all
    exact: 0), not from the two-count step."""
    q = 1e-6
    levels = q * np.array([0, 1, 2, 3, 4, 5, 7, 8, 9, 10], dtype=float)
    sensor = est.sensor_estimate(np.repeat(levels, 4), None, "m")
    assert sensor.resolution.value == pytest.approx(q, rel=1e-12)
    assert sensor.resolution.std < 1e-12 * q


def test_a_block_of_levels_off_the_grid_is_no_grid_and_the_grid_may_start_anywhere():
    q = 1e-6
    off = q * np.array([0, 1, 2, 3, 4, 5.3, 6.3, 7.3, 8.3], dtype=float)  # all steps 1 count but one of 1.3
    assert est.sensor_estimate(np.repeat(off, 3), None, "m").resolution is None
    shifted = q * (0.37 + np.arange(12, dtype=float))  # a grid whose zero is not a count
    assert est.sensor_estimate(np.repeat(shifted, 3), None, "m").resolution.value == pytest.approx(q, rel=1e-9)


def test_the_drift_is_per_second_of_a_1_ms_step_by_default():
    n = 400
    rest = 1e-3 + 5e-6 * np.arange(n) * 1e-3 + 1e-8 * np.random.default_rng(2).standard_normal(n)
    drift = est.sensor_estimate(np.zeros(3), rest, "m").drift_at_rest
    assert drift.value == pytest.approx(5e-6, rel=0.05)


def test_the_backlash_uncertainty_is_the_regressions_with_n_minus_2_degrees_of_freedom():
    """Offsets disturbed by a fixed pattern: the stated deviation is sqrt(((A^T A)^-1)_bb RSS / (n - 2)), computed
    here with numpy's lstsq."""
    b, k = 3e-6, 2e6
    record, friction = backlash_record(b, k, 1e-6, FORCES, SPEEDS)
    pattern = np.array([2e-7, -1e-7, 0.0, 3e-7, -2e-7, 1e-7])
    lead = 1e-3
    for i, w in enumerate(record.profile.windows):
        record.data["theta_x"][record.indices(w)] += pattern[i] / lead
    value, misfit = est.fit_backlash(record, friction, Estimate(k, 0.0, "N/m"), lead)
    signs = np.sign(SPEEDS)
    a = np.column_stack([np.ones(6), 0.5 * signs])
    y = 1e-6 + 0.5 * b * signs + pattern  # the motor's lead less F / k
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    residual = y - a @ coef
    assert value.value == pytest.approx(coef[1], rel=1e-6)
    assert value.std == pytest.approx(math.sqrt(np.linalg.inv(a.T @ a)[1, 1] * (residual @ residual) / 4), rel=1e-6)
    assert misfit == pytest.approx(math.sqrt(np.mean(residual ** 2)), rel=1e-6)


def test_the_resolution_is_the_median_of_the_finest_steps_not_of_all():
    """A creep that mostly skips a level (steps of 1, 1, then 2 counts): the grid is the one-count step."""
    q = 1e-6
    levels = q * np.array([0, 1, 2, 4, 6, 8, 10, 12], dtype=float)
    assert est.sensor_estimate(np.repeat(levels, 3), None, "m").resolution.value == pytest.approx(q, rel=1e-12)


def test_a_drift_between_three_and_four_deviations_and_its_figures_in_closed_form():
    """Rest readings a line of slope s plus a fixed pattern: the line's residual is the pattern's own, so its
    deviation (ddof 2) is the noise, over sqrt(t.t) the slope's deviation; a slope of 3.5 of those is drift."""
    n, step = 200, 1e-3
    t = (np.arange(n) - 0.5 * (n - 1)) * step
    pattern = 1e-7 * np.sin(np.arange(n) * 2.1)
    fitted = np.polyval(np.polyfit(t, pattern, 1), t)
    resid = pattern - fitted
    slope_std = np.std(resid, ddof=2) / math.sqrt(float(t @ t))
    sensor = est.sensor_estimate(np.zeros(3), 1e-3 + 3.5 * slope_std * t + pattern, "m", step)
    assert sensor.drift_at_rest is not None
    assert sensor.drift_at_rest.value == pytest.approx(3.5 * slope_std + np.polyfit(t, pattern, 1)[0], rel=1e-6)
    assert sensor.drift_at_rest.std == pytest.approx(slope_std, rel=1e-9)
    assert sensor.noise_at_rest.value == pytest.approx(np.std(resid, ddof=2), rel=1e-9)
    assert sensor.noise_at_rest.std == pytest.approx(np.std(resid, ddof=2) / math.sqrt(2 * (n - 1)), rel=1e-9)


def test_a_friction_curve_with_static_friction_but_no_stribeck_velocity_is_coulomb_and_viscous():
    points = est.FrictionPoints(np.zeros(0), np.zeros(0), np.zeros(0))
    fit = est.FrictionFit(coulomb=Estimate(10.0, 0.1, "N"), viscous=Estimate(50.0, 1.0, "N s/m"),
                          offset=Estimate(0.5, 0.1, "N"), static=Estimate(15.0, 0.1, "N"), stribeck_velocity=None,
                          points=points, rms_residual_N=0.0)
    np.testing.assert_allclose(fit.force_N(np.array([-0.01, 0.02])), [0.5 - 10.0 - 0.5, 0.5 + 10.0 + 1.0])

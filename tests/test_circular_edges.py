"""The ballbar diagnostics at the edges of their rules, on round or elliptic paths sampled by hand: the sample
counts the fit needs (16 per trace, four per fitted number, eight per direction outside the reversal zones), the
lost motion and the scaling mismatch where the fit is exact, and the uncertainties of a path whose noise repeats
every quarter turn (the X and Y problems are then the same problem turned by 90 deg, so both axes' figures and
uncertainties must agree to rounding), and against the variance of the linearised least squares."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.metrics import circular
from cosim.metrics.circular import Circle, CircleTrace, diagnose

R = 0.02  # [m]
FEED = 0.05  # [m/s]
OMEGA = FEED / R
NOMINAL = Circle(0.0, 0.0, R)


def ring(direction: int, angles_deg, radius_x_m: float = R, radius_y_m: float = R, backlash_m=(0.0, 0.0),
         noise_m=None) -> CircleTrace:
    """Samples at the polar angles ``angles_deg`` of one revolution (in the order travelled), on the ellipse of
    semi-axes ``radius_x_m``, ``radius_y_m``; each axis reads half its backlash behind its drive (against the
    travel), and ``noise_m`` is added to the radius."""
    angles = np.radians(np.sort(np.asarray(angles_deg, dtype=float)))
    t = angles / OMEGA
    phi = direction * angles
    radial = np.zeros(angles.size) if noise_m is None else np.asarray(noise_m, dtype=float)
    x = (radius_x_m + radial) * np.cos(phi)
    y = (radius_y_m + radial) * np.sin(phi)
    travel_x, travel_y = -np.sign(np.sin(phi)) * direction, np.sign(np.cos(phi)) * direction
    x = x - 0.5 * backlash_m[0] * travel_x
    y = y - 0.5 * backlash_m[1] * travel_y
    return CircleTrace(t, x, y, direction, FEED)


def outside_zones(n: int) -> np.ndarray:
    """``n`` angles [deg] none of which lies within 3 deg before or 30 deg after an axis reversal (along either
    travel: 33-57 deg past each quarter)."""
    per_quarter = -(-n // 4)
    quarter = np.linspace(36.0, 54.0, per_quarter)
    return np.concatenate([quarter + 90.0 * k for k in range(4)])[:n]


def test_a_trace_of_sixteen_samples_is_enough_and_eight_outside_the_zones_are():
    """CCW: 16 samples, 8 of them 5-25 deg after a reversal (inside the default zones); CW: 40 samples outside
    them. 8 + 40 = 48 = 4 x (5 + 5 + 2) fitted numbers: the fit runs, and on round paths it leaves nothing."""
    inside = np.concatenate([np.array([8.0, 22.0]) + 90.0 * k for k in range(4)])
    ccw = ring(1, np.concatenate([inside, outside_zones(8)]))
    assert ccw.t_s.size == 16
    cw = ring(-1, outside_zones(40))
    d = diagnose([cw, ccw], NOMINAL)
    assert d.residual_rms_um == pytest.approx(0.0, abs=1e-6)
    assert d.backlash_x_um == pytest.approx(0.0, abs=1e-6) and d.backlash_y_um == pytest.approx(0.0, abs=1e-6)
    assert d.centre_offset_um["ccw"] == pytest.approx([0.0, 0.0], abs=1e-6)
    # seven outside the zones in one direction are too few, however many the other has
    seven = ring(1, np.concatenate([inside, np.array([9.0]), outside_zones(7)]))
    assert seven.t_s.size == 16
    with pytest.raises(ValueError, match="leave too few samples to fit"):
        diagnose([ring(-1, outside_zones(41)), seven], NOMINAL)
    # 15 samples are too few for a trace at all
    with pytest.raises(ValueError, match="at least 16 samples per direction"):
        diagnose([cw, ring(1, outside_zones(15))], NOMINAL)


@pytest.mark.parametrize("cyclic_period_m, fitted", [(None, 12), (0.005, 16)])
def test_four_samples_per_fitted_number_are_needed_outside_the_zones(cyclic_period_m, fitted):
    """Both directions: 5 numbers per ellipse, 2 lost motions, 4 more with a cyclic error: 4 x 12 = 48 or
    4 x 16 = 64 samples outside the zones are enough, one fewer is not."""
    half = 2 * fitted
    d = diagnose([ring(-1, outside_zones(half)), ring(1, outside_zones(half))], NOMINAL,
                 cyclic_period_m=cyclic_period_m)
    assert d.residual_rms_um == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match=r"reversal zones \(-3 to \+30 deg\) leave too few samples"):
        diagnose([ring(-1, outside_zones(half)), ring(1, outside_zones(half - 1))], NOMINAL,
                 cyclic_period_m=cyclic_period_m)


@pytest.mark.parametrize("cyclic_period_m, fitted", [(None, 7), (0.005, 11)])
def test_one_direction_needs_four_samples_per_fitted_number(cyclic_period_m, fitted):
    n = 4 * fitted
    d = diagnose([ring(1, outside_zones(n))], NOMINAL, cyclic_period_m=cyclic_period_m)
    assert d.residual_rms_um == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="leave too few samples to fit"):
        diagnose([ring(1, outside_zones(n - 1))], NOMINAL, cyclic_period_m=cyclic_period_m)


def quarter_periodic(seed: int, sigma_m: float, per_quarter: int = 900) -> np.ndarray:
    """Radial noise that repeats every quarter turn (``4 * per_quarter`` samples a revolution)."""
    return np.tile(sigma_m * np.random.default_rng(seed).standard_normal(per_quarter), 4)


QUARTER_GRID_DEG = (np.arange(3600) + 0.5) * 0.1  # a grid the quarter turn maps onto itself


def test_lost_motion_of_both_axes_is_read_exactly_when_the_path_is_round_outside_the_zones():
    """Each axis reads 6 um (X) and 2.5 um (Y) behind its drive; the steps lie in the reversal zones, so the model
    with these lost motions taken out is the round path itself."""
    traces = [ring(d, QUARTER_GRID_DEG, backlash_m=(6e-6, 2.5e-6)) for d in (-1, 1)]
    d = diagnose(traces, NOMINAL)
    assert d.backlash_x_um == pytest.approx(6.0, rel=1e-9, abs=0)
    assert d.backlash_y_um == pytest.approx(2.5, rel=1e-9, abs=0)
    assert d.residual_rms_um == pytest.approx(0.0, abs=1e-7)


def test_the_scaling_mismatch_of_an_exact_ellipse():
    """X travels 3 um more and Y 3 um less than the radius: eps_x - eps_y = 6 um / 20 mm = 300 um/m."""
    traces = [ring(d, QUARTER_GRID_DEG, radius_x_m=R + 3e-6, radius_y_m=R - 3e-6) for d in (-1, 1)]
    d = diagnose(traces, NOMINAL)
    assert d.scaling_mismatch_um_per_m == pytest.approx(6e-6 / R * 1e6, rel=1e-9, abs=0)
    assert d.servo_mismatch_ms == pytest.approx(0.0, abs=1e-9)


def test_uncertainties_are_those_of_the_linearised_fit_and_agree_across_the_axes():
    """White radial noise of 0.2 um repeating every quarter turn, lost motions of 3 um on both axes. About a near
    circle the residual of each point moves with the centre as (-cos, -sin), with the ellipse's shape as
    (1, cos 2 phi, sin 2 phi) and with each lost motion as half its travel times the axis' direction cosine; the
    fit's uncertainties are those of that linear problem (correlation length 1 for white noise): the lost
    motions' directly, the servo mismatch ``-(a_ccw - a_cw) / (R w)`` and the scaling mismatch
    ``2 (b_ccw + b_cw) / 2 / R`` from the sin 2 phi and cos 2 phi terms ``a``, ``b`` of each direction. By the
    quarter-turn symmetry X's and Y's figures are the same (to the fit's convergence)."""
    traces = [ring(d, QUARTER_GRID_DEG, backlash_m=(3e-6, 3e-6), noise_m=quarter_periodic(5, 0.2e-6))
              for d in (-1, 1)]
    d = diagnose(traces, NOMINAL)
    # the same to the fit's convergence (finite-difference Jacobians, about 1e-6 of the value here)
    assert d.backlash_x_um == pytest.approx(d.backlash_y_um, rel=1e-5, abs=0)
    sx, sy = d.uncertainty_um["backlash_x_um"], d.uncertainty_um["backlash_y_um"]
    assert sx == pytest.approx(sy, rel=1e-3, abs=0)

    def columns_of(tr, k, n_dir):
        phi = np.arctan2(tr.y_m, tr.x_m)
        reversals = circular._reversals(tr, OMEGA, circular.REVERSAL_ZONE_DEG)
        block = np.zeros((phi.size, 5 * n_dir + 2))
        block[:, 5 * k:5 * k + 5] = np.column_stack([-np.cos(phi), -np.sin(phi), np.ones_like(phi),
                                                     np.cos(2 * phi), np.sin(2 * phi)])
        block[:, 5 * n_dir] = 0.5 * reversals.travel_x * np.cos(phi)
        block[:, 5 * n_dir + 1] = 0.5 * reversals.travel_y * np.sin(phi)
        return block[reversals.use]

    a = np.vstack([columns_of(tr, k, len(traces)) for k, tr in enumerate(traces)])  # k = 0: CW, 1: CCW
    rms_m = d.residual_rms_um * 1e-6
    cov = np.linalg.inv(a.T @ a) * rms_m ** 2 * a.shape[0] / (a.shape[0] - a.shape[1])
    assert circular._correlation_length(np.random.default_rng(5).standard_normal(900)) == 1.0
    assert sx == pytest.approx(math.sqrt(cov[10, 10]) * 1e6, rel=5e-4, abs=0)
    assert sy == pytest.approx(math.sqrt(cov[11, 11]) * 1e6, rel=5e-4, abs=0)
    assert 0.0 < sx < 0.2  # 0.2 um noise over thousands of points
    servo = np.zeros(12)
    servo[[9, 4]] = -1.0 / (R * OMEGA), 1.0 / (R * OMEGA)
    assert d.uncertainty_um["servo_mismatch_ms"] == pytest.approx(math.sqrt(servo @ cov @ servo) * 1e3, rel=1e-4,
                                                                  abs=0)
    scaling = np.zeros(12)
    scaling[[3, 8]] = 1.0 / R
    assert d.uncertainty_um["scaling_mismatch_um_per_m"] == pytest.approx(
        math.sqrt(scaling @ cov @ scaling) * 1e6, rel=2e-3, abs=0)


def test_the_centre_offsets_are_from_a_nominal_centre_off_the_origin():
    """Round paths about (10 mm + 3 um, -20 mm - 4 um) against a nominal circle about (10 mm, -20 mm)."""
    nominal = Circle(0.01, -0.02, R)
    traces = []
    for direction in (-1, 1):
        tr = ring(direction, QUARTER_GRID_DEG)
        traces.append(CircleTrace(tr.t_s, tr.x_m + 0.01 + 3e-6, tr.y_m - 0.02 - 4e-6, direction, FEED))
    d = diagnose(traces, nominal)
    assert d.lsc_centre_offset_x_um == pytest.approx(3.0, abs=1e-6)
    assert d.lsc_centre_offset_y_um == pytest.approx(-4.0, abs=1e-6)
    for name in ("cw", "ccw"):
        assert d.centre_offset_um[name] == pytest.approx([3.0, -4.0], abs=1e-6)
    assert d.residual_rms_um == pytest.approx(0.0, abs=1e-6)


# -- the radius on the hysteresis grid ------------------------------------------------------------------------------
def test_a_sample_a_whole_turn_after_the_first_starts_the_next_revolution():
    """Two revolutions sampled every 0.1 deg from 0 deg, and the sample at 720 deg: the second revolution (2 um
    out) peaks sharply at 0 deg (1 um over 0.1 deg on each side). At 0 deg the radius is the mean of the two
    revolutions' samples there, each revolution starting with its own sample at a whole turn."""
    k = np.arange(7201)
    angles = np.radians(0.1 * k)
    second = (k >= 3600) & (k < 7200)
    radius = R + np.where(second, 2e-6, 0.0) + np.where(k == 3600, 1e-6, 0.0)
    trace = CircleTrace(angles / OMEGA, radius * np.cos(angles), radius * np.sin(angles), 1, FEED)
    grid = np.radians([0.0, 90.0])
    profile = circular.radius_on_grid_m(trace, (0.0, 0.0), grid)
    # the third "revolution" is the last sample alone: fewer than 8 samples, left out
    np.testing.assert_allclose(profile, [R + 0.5 * (2e-6 + 1e-6), R + 1e-6], rtol=0, atol=1e-15)


def test_eight_samples_make_a_revolution_and_seven_do_not():
    angles = np.radians(np.arange(8) * 45.0 + 10.0)
    radius = R + 1e-6 * np.arange(8)
    trace = CircleTrace(angles / OMEGA, radius * np.cos(angles), radius * np.sin(angles), 1, FEED)
    profile = circular.radius_on_grid_m(trace, (0.0, 0.0), np.radians([10.0, 55.0]))
    np.testing.assert_allclose(profile, [R, R + 1e-6], rtol=0, atol=1e-15)
    short = CircleTrace(trace.t_s[:7], trace.x_m[:7], trace.y_m[:7], 1, FEED)
    with pytest.raises(ValueError, match="no revolution"):
        circular.radius_on_grid_m(short, (0.0, 0.0), np.radians([10.0]))


def test_the_radius_between_the_last_and_the_first_sample_wraps_around_the_turn():
    """Samples at 0.05-359.95 deg of R + 10 um sin(phi): at 0 deg the radius is interpolated between the
    samples at -0.05 and +0.05 deg, R exactly (not the first sample's, held)."""
    angles = np.radians(QUARTER_GRID_DEG)
    radius = R + 10e-6 * np.sin(angles)
    trace = CircleTrace(angles / OMEGA, radius * np.cos(angles), radius * np.sin(angles), 1, FEED)
    profile = circular.radius_on_grid_m(trace, (0.0, 0.0), np.array([0.0]))
    assert profile[0] == pytest.approx(R, rel=0, abs=1e-15)


def test_a_cyclic_error_of_y_in_cosine_and_sine_is_read_at_its_amplitude():
    """Y reads 0.6 um cos + 0.3 um sin of 2 pi y / 5 mm too far (X is right): its amplitude is hypot(0.6, 0.3)."""
    period = 0.005
    traces = []
    for direction in (-1, 1):
        tr = ring(direction, QUARTER_GRID_DEG)
        wy = 2 * math.pi * tr.y_m / period
        traces.append(CircleTrace(tr.t_s, tr.x_m, tr.y_m + 0.6e-6 * np.cos(wy) + 0.3e-6 * np.sin(wy), direction, FEED))
    d = diagnose(traces, NOMINAL, cyclic_period_m=period)
    assert d.cyclic_error_y_um == pytest.approx(math.hypot(0.6, 0.3), rel=2e-3, abs=0)
    assert d.cyclic_error_x_um == pytest.approx(0.0, abs=2e-3)
    assert d.residual_rms_um < 2e-3


def test_the_reversal_zones_follow_each_axis_own_reversal():
    """Y leads X by 10 deg (y = R sin(phi + 10 deg)): X reverses at 0 and 180 deg, Y at 80 and 260 deg, and the
    zones span 3 deg before to 30 deg after each, along the travel."""
    phi = np.radians(QUARTER_GRID_DEG)
    lead = math.radians(10.0)
    trace = CircleTrace(phi / OMEGA, R * np.cos(phi), R * np.sin(phi + lead), 1, FEED)
    rev = circular._reversals(trace, OMEGA, (3.0, 30.0))
    np.testing.assert_array_equal(rev.travel_x, -np.sign(np.sin(phi)))
    np.testing.assert_array_equal(rev.travel_y, np.sign(np.cos(phi + lead)))
    degrees = QUARTER_GRID_DEG
    in_zone = np.zeros(degrees.size, dtype=bool)
    for reversal in (0.0, 180.0, 80.0, 260.0):
        past = np.mod(degrees - reversal + 90.0, 180.0) - 90.0
        in_zone |= (past >= -3.0) & (past <= 30.0)
    np.testing.assert_array_equal(rev.use, ~in_zone)


# -- the spikes: which samples make a spike's length ---------------------------------------------------------------
def spike_at_zero(residual_of_past, step_deg: float = 0.1) -> circular.ReversalSpike:
    """The spike after X's reversal at 0 deg of a CCW round path sampled every ``step_deg`` (half a step off the
    reversal), whose residual is ``residual_of_past(past_deg)`` within 45 deg after that reversal and 0 elsewhere."""
    angles = (np.arange(round(360.0 / step_deg)) + 0.5) * step_deg
    trace = ring(1, angles)
    past = np.where(angles < 180.0, angles, angles - 360.0)
    residual = np.where((past > 0) & (past < 45.0), residual_of_past(past), 0.0)
    spikes = circular._spikes(trace, np.radians(angles), residual)
    assert (spikes[0].axis, spikes[0].angle_deg) == ("x", 0.0)
    return spikes[0]


def test_a_spike_is_the_run_of_samples_around_its_peak_down_to_half_its_height():
    """3 um from 1.05 to 2.95 deg, a gap of 1.5 deg, then the 4 um peak at 4.45 deg followed by exactly half of it
    (2 um) up to 6.45 deg: the spike is the second run alone, 4.45 to 6.45 deg plus one step."""
    def residual(past):
        r = np.where((past > 1.0) & (past < 3.0), 3e-6, 0.0)
        r = np.where((past > 4.4) & (past < 4.5), 4e-6, r)
        return np.where((past > 4.5) & (past < 6.5), 2e-6, r)
    spike = spike_at_zero(residual)
    assert spike.height_um == pytest.approx(4.0, rel=1e-12, abs=0)
    assert spike.length_deg == pytest.approx(6.45 - 4.45 + 0.1, rel=1e-9, abs=0)
    period_s = 2 * math.pi * R / FEED
    assert spike.length_ms == pytest.approx(spike.length_deg / 360.0 * period_s * 1e3, rel=1e-9, abs=0)


def test_a_spike_whose_peak_ends_its_run():
    """Half the height from 1.05 to 2.95 deg, then 4.45 to 6.35 deg, then the peak at 6.45 deg: the second run."""
    def residual(past):
        r = np.where((past > 1.0) & (past < 3.0), 2e-6, 0.0)
        r = np.where((past > 4.4) & (past < 6.4), 2e-6, r)
        return np.where((past > 6.4) & (past < 6.5), 4e-6, r)
    assert spike_at_zero(residual).length_deg == pytest.approx(6.45 - 4.45 + 0.1, rel=1e-9, abs=0)


def test_samples_a_step_and_a_half_apart_are_two_runs_when_sampled_coarsely():
    """Sampled every degree, the runs break where samples above half the height lie more than 1.5 steps apart:
    0.5-2.5 deg, one sample below, then 4.5-5.5 deg with the peak. The spike is 4.5 to 5.5 deg plus a step."""
    def residual(past):
        r = np.where((past > 0) & (past < 3.0), 3e-6, 0.0)
        return np.where((past > 4.0) & (past < 6.0), 4e-6, r)
    spike = spike_at_zero(residual, step_deg=1.0)
    assert spike.length_deg == pytest.approx(5.5 - 4.5 + 1.0, rel=1e-9, abs=0)


def test_a_spike_at_the_floor_has_a_length_and_one_just_below_has_none():
    at_floor = circular.SPIKE_FLOOR_UM / 1e6
    assert at_floor * 1e6 == circular.SPIKE_FLOOR_UM  # exactly at it
    spike = spike_at_zero(lambda past: np.where((past > 2.0) & (past < 3.0), at_floor, 0.0))
    assert spike.length_deg == pytest.approx(1.0, rel=1e-9, abs=0)
    below = spike_at_zero(lambda past: np.where((past > 2.0) & (past < 3.0), at_floor * (1 - 5e-7), 0.0))
    assert below.length_deg == 0.0 and below.length_ms == 0.0


# -- the least-squares circle -------------------------------------------------------------------------------------
def test_the_least_squares_circle_of_three_points_is_their_circumcircle():
    """(0, 0), (4, 0), (0, 3) mm: the hypotenuse is a diameter, centre (2, 1.5) mm, radius 2.5 mm."""
    c = circular.least_squares_circle(np.array([0.0, 4e-3, 0.0]), np.array([0.0, 0.0, 3e-3]))
    assert (c.centre_x_m, c.centre_y_m, c.radius_m) == pytest.approx((2e-3, 1.5e-3, 2.5e-3), rel=1e-12, abs=0)


def test_the_least_squares_circle_of_a_short_noisy_arc_is_the_minimum_of_the_radial_deviations():
    """200 points on 60 deg of a 20 mm circle about (3, -4) mm with 0.5 um of radial noise: the centre and radius
    minimise the sum of squared radial deviations (scipy's least squares, from the true circle, to 1e-15)."""
    from scipy.optimize import least_squares
    rng = np.random.default_rng(3)
    phi = np.radians(np.linspace(10.0, 70.0, 200))
    r = R + 0.5e-6 * rng.standard_normal(phi.size)
    x, y = 3e-3 + r * np.cos(phi), -4e-3 + r * np.sin(phi)
    c = circular.least_squares_circle(x, y)
    ref = least_squares(lambda p: np.hypot(x - p[0], y - p[1]) - p[2], [3e-3, -4e-3, R], xtol=1e-15, ftol=1e-15,
                        gtol=1e-15, x_scale=[1e-3, 1e-3, 1e-3])
    np.testing.assert_allclose([c.centre_x_m, c.centre_y_m, c.radius_m], ref.x, rtol=0, atol=1e-12)


# -- squareness and cyclic error where the model is exact ----------------------------------------------------------
def test_the_squareness_of_a_sheared_round_path_is_its_shear():
    """The Y axis leans by 50 urad: (x, y) = (X + sin(g) Y, cos(g) Y) of a round path in both directions."""
    gamma = 50e-6
    traces = []
    for direction in (-1, 1):
        tr = ring(direction, QUARTER_GRID_DEG)
        traces.append(CircleTrace(tr.t_s, tr.x_m + math.sin(gamma) * tr.y_m, math.cos(gamma) * tr.y_m, direction,
                                  FEED))
    d = diagnose(traces, NOMINAL)
    assert d.squareness_um_per_m == pytest.approx(gamma * 1e6, rel=1e-9, abs=0)


def test_cyclic_errors_of_both_axes_that_the_model_holds_exactly():
    """Each axis reads a cyclic error of its own reading (X: 0.7 cos + 0.4 sin, Y: 0.5 cos - 0.2 sin um over 5 mm),
    the readings solved here so that the reading minus its error is the round path: the amplitudes are exact."""
    period = 0.005
    traces = []
    for direction in (-1, 1):
        tr = ring(direction, QUARTER_GRID_DEG)
        x, y = tr.x_m.copy(), tr.y_m.copy()
        for _ in range(60):  # x = X + e(x): a contraction (|e'| <= 2 pi 0.8 um / 5 mm)
            wx, wy = 2 * math.pi * x / period, 2 * math.pi * y / period
            x = tr.x_m + 0.7e-6 * np.cos(wx) + 0.4e-6 * np.sin(wx)
            y = tr.y_m + 0.5e-6 * np.cos(wy) - 0.2e-6 * np.sin(wy)
        traces.append(CircleTrace(tr.t_s, x, y, direction, FEED))
    d = diagnose(traces, NOMINAL, cyclic_period_m=period)
    assert d.cyclic_error_x_um == pytest.approx(math.hypot(0.7, 0.4), rel=1e-9, abs=0)
    assert d.cyclic_error_y_um == pytest.approx(math.hypot(0.5, 0.2), rel=1e-9, abs=0)

"""ISO 230-4 figures and ballbar diagnostics of hand-built paths whose figures are known in closed form: reversal
transients after every axis reversal, several revolutions of different transients, a path off the nominal
centre, CW inside CCW; and the pieces of the fit (the algebraic ellipse, the radius of an ellipse, the squareness's
uncertainty) against their formulas."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.metrics import circular
from cosim.metrics.circular import Circle, CircleTrace, circular_hysteresis_m, diagnose, iso_230_4

R = 0.02  # nominal radius [m]
FEED = 0.05  # [m/s]
SAMPLES = 3600  # per revolution: one every 0.1 deg, on the hysteresis grid
TRANSIENT_DEG = 4.2  # support of each reversal transient, after the reversal along the travel


def transient(past_deg: np.ndarray) -> np.ndarray:
    """A raised cosine of unit height over the TRANSIENT_DEG after a reversal (peak at half of it), else 0."""
    inside = (past_deg >= 0.0) & (past_deg <= TRANSIENT_DEG)
    return np.where(inside, 0.5 * (1.0 - np.cos(2 * math.pi * past_deg / TRANSIENT_DEG)), 0.0)


def path(direction: int, base_um: float, heights_um: list[float], centre_m=(0.0, 0.0)) -> tuple[CircleTrace, np.ndarray]:
    """``len(heights_um)`` revolutions about ``centre_m`` at radius ``R + base_um``, with a transient of
    ``heights_um[k]`` after each of the four axis reversals of revolution k. Returns the trace and each sample's
    radius about ``centre_m`` [m] (as built, not measured)."""
    k = np.arange(SAMPLES * len(heights_um))
    phi = direction * 2 * math.pi * k / SAMPLES
    phi_deg = np.mod(np.degrees(phi), 360.0)
    height = np.repeat(heights_um, SAMPLES)
    bumps = np.zeros(k.size)
    for reversal_deg in (0.0, 90.0, 180.0, 270.0):
        past = np.mod(direction * (phi_deg - reversal_deg) + 180.0, 360.0) - 180.0
        bumps += transient(past)
    radius = R + (base_um + height * bumps) * 1e-6
    t = k * (2 * math.pi * R / FEED) / SAMPLES
    trace = CircleTrace(t, centre_m[0] + radius * np.cos(phi), centre_m[1] + radius * np.sin(phi), direction, FEED)
    return trace, radius


# CCW 1 um outside the nominal radius with transients of 3, 4, 5 um; CW 1 um inside with 8, 9, 10 um; both about a
# centre 3 um right of and 4 um below the nominal one. Each revolution is the same under a quarter turn about the
# centre, so the least-squares centre is that centre.
CENTRE = (3e-6, -4e-6)
CCW_HEIGHTS, CW_HEIGHTS = [3.0, 4.0, 5.0], [8.0, 9.0, 10.0]


def both_paths():
    ccw, r_ccw = path(1, 1.0, CCW_HEIGHTS, CENTRE)
    cw, r_cw = path(-1, -1.0, CW_HEIGHTS, CENTRE)
    return cw, ccw, r_cw, r_ccw


def test_iso_figures_of_paths_with_reversal_transients_over_revolutions_off_centre():
    """G: the span of radii about the centre, the largest transient (5 and 10 um); G(b): the largest CW radius
    (+9 um) to the smallest (-1 um); H: on the radius averaged over the revolutions (transients 4 and 9 um) the
    difference CCW - CW is +6 um at the CCW transients and 1 - 8 = -7 um at the CW ones, so H = 7 um (a signed
    difference would read 6)."""
    cw, ccw, r_cw, r_ccw = both_paths()
    figures = iso_230_4([cw, ccw], Circle(0.0, 0.0, R))
    assert figures["circular_deviation_ccw_um"] == pytest.approx(5.0, abs=1e-6)
    assert figures["circular_deviation_cw_um"] == pytest.approx(10.0, abs=1e-6)
    assert figures["bidirectional_circular_deviation_um"] == pytest.approx(10.0, abs=1e-6)
    assert figures["circular_hysteresis_um"] == pytest.approx(7.0, abs=1e-6)
    assert circular_hysteresis_m(ccw, cw) * 1e6 == pytest.approx(7.0, abs=1e-6)
    # F about the nominal centre, by the law of cosines from the radius as built about the true centre
    radii, angles = np.concatenate([r_cw, r_ccw]), np.concatenate([np.arctan2(cw.y_m - CENTRE[1], cw.x_m - CENTRE[0]),
                                                                   np.arctan2(ccw.y_m - CENTRE[1], ccw.x_m - CENTRE[0])])
    c, angle_c = math.hypot(*CENTRE), math.atan2(CENTRE[1], CENTRE[0])
    distance = np.sqrt(radii ** 2 + c ** 2 + 2 * radii * c * np.cos(angles - angle_c))
    assert figures["radial_deviation_max_um"] == pytest.approx((distance.max() - R) * 1e6, abs=1e-7)
    assert figures["radial_deviation_min_um"] == pytest.approx((distance.min() - R) * 1e6, abs=1e-7)
    assert figures["radial_deviation_um"] == figures["radial_deviation_max_um"]


def test_one_direction_has_no_bidirectional_figures():
    _, ccw, _, _ = both_paths()
    figures = iso_230_4([ccw], Circle(0.0, 0.0, R))
    assert figures["circular_deviation_ccw_um"] == pytest.approx(5.0, abs=1e-6)
    assert figures["circular_deviation_cw_um"] is None
    assert figures["bidirectional_circular_deviation_um"] is None and figures["circular_hysteresis_um"] is None


def test_radial_deviation_of_a_path_inside_the_circle_is_the_inner_one():
    """Radius R - 3 um with 1 um transients: F_max = -2 um (no point outside), F_min = -3 um, and F, the larger in
    magnitude, is -3 um."""
    ccw, _ = path(1, -3.0, [1.0])
    figures = iso_230_4([ccw], Circle(0.0, 0.0, R))
    assert figures["radial_deviation_max_um"] == pytest.approx(-2.0, abs=1e-9)
    assert figures["radial_deviation_min_um"] == pytest.approx(-3.0, abs=1e-9)
    assert figures["radial_deviation_um"] == pytest.approx(-3.0, abs=1e-9)


def test_radial_deviation_on_a_tie_is_the_outward_one():
    """Four points 0.5 m out and 0.5 m in about a unit circle: F_max = +0.5, F_min = -0.5 exactly."""
    x, y = np.array([1.5, 0.0, -0.5, 0.0]), np.array([0.0, 1.0, 0.0, -1.0])
    tie = CircleTrace(np.arange(4.0), x, y, 1, 1.0)
    figures = iso_230_4([tie], Circle(0.0, 0.0, 1.0))
    assert figures["radial_deviation_max_um"] == 0.5e6 and figures["radial_deviation_min_um"] == -0.5e6
    assert figures["radial_deviation_um"] == 0.5e6


@pytest.mark.parametrize("lobe_deg", [0.5, 20.0, 200.0, 359.5])
def test_hysteresis_finds_a_lobe_anywhere_on_the_circle(lobe_deg):
    """CW 3 um inside CCW within a Gaussian lobe at ``lobe_deg``, equal elsewhere: H = 3 um (a lobe moves the
    least-squares centre a little; H is taken about it, so to 1 %)."""
    k = np.arange(SAMPLES)

    def lobed(direction, depth_um):
        phi = direction * 2 * math.pi * k / SAMPLES
        off = np.mod(np.degrees(phi) - lobe_deg + 180.0, 360.0) - 180.0
        r = R - depth_um * 1e-6 * np.exp(-0.5 * (off / 3.0) ** 2)
        return CircleTrace(k * 1e-3, r * np.cos(phi), r * np.sin(phi), direction, FEED)

    assert circular_hysteresis_m(lobed(-1, 3.0), lobed(1, 0.0)) * 1e6 == pytest.approx(3.0, rel=0.01)


def test_diagnostics_of_reversal_transients_on_round_paths():
    """Round paths with transients inside the reversal zones: the fitted model is the round path itself, so what
    it leaves is the transient alone. Each spike is the largest transient of its direction (5 and 10 um) at its
    reversal; its length (where it exceeds half its height: 1.05-3.15 deg after the reversal, the samples from
    1.1 to 3.1 deg plus one step) is 2.1 deg; the mean radius is the base plus the transients' mean (each raised
    cosine of h sums to 21 h over its 42 samples, four per revolution); the centre is 3 um right, 4 um down."""
    cw, ccw, _, _ = both_paths()
    d = diagnose([cw, ccw], Circle(0.0, 0.0, R))
    assert d.residual_rms_um == pytest.approx(0.0, abs=1e-6)
    assert d.backlash_x_um == pytest.approx(0.0, abs=1e-6) and d.backlash_y_um == pytest.approx(0.0, abs=1e-6)
    assert d.scaling_mismatch_um_per_m == pytest.approx(0.0, abs=1e-3)
    for name, heights in (("ccw", CCW_HEIGHTS), ("cw", CW_HEIGHTS)):
        assert [(s.axis, s.angle_deg) for s in d.spikes[name]] == [("x", 0.0), ("y", 90.0), ("x", 180.0),
                                                                    ("y", 270.0)]
        lsc_radius = R + ((1.0 if name == "ccw" else -1.0) + 4 * 21 * np.mean(heights) / SAMPLES) * 1e-6
        period_s = 2 * math.pi * lsc_radius / FEED
        trace = ccw if name == "ccw" else cw
        for spike in d.spikes[name]:
            assert spike.height_um == pytest.approx(max(heights), abs=1e-6)
            # the span 1.1 to 3.1 deg after the reversal, seen from the nominal centre (3 um + 4 um away)
            first, last = (_sample_after(trace, spike.angle_deg, delta, revolution=2) for delta in (1.1, 3.1))
            span_deg = math.degrees(trace.direction * (math.atan2(trace.y_m[last], trace.x_m[last])
                                                       - math.atan2(trace.y_m[first], trace.x_m[first])))
            assert spike.length_deg == pytest.approx(span_deg + 0.1 * R / lsc_radius, abs=1e-9)
            assert spike.length_ms == pytest.approx(spike.length_deg / 360.0 * period_s * 1e3, rel=1e-12)
        assert d.centre_offset_um[name] == pytest.approx([3.0, -4.0], abs=1e-6)
        assert d.mean_radius_deviation_um[name] == pytest.approx((lsc_radius - R) * 1e6, abs=1e-6)
    assert d.lsc_centre_offset_x_um == pytest.approx(3.0, abs=1e-6)
    assert d.lsc_centre_offset_y_um == pytest.approx(-4.0, abs=1e-6)


def _sample_after(trace: CircleTrace, reversal_deg: float, delta_deg: float, revolution: int) -> int:
    """The index of the sample ``delta_deg`` past the reversal at ``reversal_deg`` along the travel."""
    step = round((reversal_deg + trace.direction * delta_deg) / 0.1) % SAMPLES
    return revolution * SAMPLES + (step if trace.direction > 0 else (SAMPLES - step) % SAMPLES)


def test_a_spike_below_the_floor_has_no_length():
    ccw, _ = path(1, 0.0, [0.5 * circular.SPIKE_FLOOR_UM])
    cw, _ = path(-1, 0.0, [0.0])
    spikes = diagnose([cw, ccw], Circle(0.0, 0.0, R)).spikes
    assert all(s.length_deg == 0.0 and s.length_ms == 0.0 for s in spikes["ccw"] + spikes["cw"])
    assert spikes["ccw"][0].height_um == pytest.approx(0.5 * circular.SPIKE_FLOOR_UM, abs=1e-6)


# -- the pieces of the fit -----------------------------------------------------------------------------------------
def _ellipse_points(cx, cy, q, n=400):
    """Points on {p : (p - c)^T Q^-1 (p - c) = 1}: c + L (cos a, sin a) with L L^T = Q, crowded towards a = 0 so
    that their mean is not the centre."""
    a = 2 * math.pi * (np.arange(n) / n) ** 1.5
    lower = np.linalg.cholesky(q)
    p = lower @ np.vstack([np.cos(a), np.sin(a)])
    return cx + p[0], cy + p[1]


@pytest.mark.parametrize("cx, cy, q", [(0.3, -0.2, [[4e-4, 1e-4], [1e-4, 2e-4]]),
                                       (-1e-3, 5e-3, [[4.1e-4, -3e-5], [-3e-5, 3.9e-4]]),
                                       (0.0, 0.0, [[4.0, 1.5], [1.5, 2.0]])])
def test_the_algebraic_ellipse_of_points_on_an_ellipse_is_that_ellipse(cx, cy, q):
    x, y = _ellipse_points(cx, cy, np.array(q))
    start = circular._algebraic_ellipse(x, y)
    np.testing.assert_allclose(start[:2], [cx, cy], rtol=0, atol=1e-9 * math.sqrt(q[0][0]))
    np.testing.assert_allclose(start[2:], [q[0][0], q[0][1], q[1][1]], rtol=1e-9, atol=1e-12 * q[0][0])


def test_the_radius_of_an_ellipse_along_a_direction():
    """Semi-axes 2 m and 1 m turned by 30 deg: along its axes the radius is 2 and 1, between them
    1 / sqrt(cos^2 / 4 + sin^2 / 1) of the angle from the major axis."""
    turn = math.radians(30.0)
    rotation = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    q = rotation @ np.diag([4.0, 1.0]) @ rotation.T
    angles = turn + np.array([0.0, math.pi / 2, 0.4, -1.1, math.pi])
    scale = np.array([1.0, 3.0, 0.01, 7.0, 2.0])  # the direction counts, not the length
    radius = circular._ellipse_radius(scale * np.cos(angles), scale * np.sin(angles), q[0, 0], q[0, 1], q[1, 1])
    off = angles - turn
    np.testing.assert_allclose(radius, 1.0 / np.sqrt(np.cos(off) ** 2 / 4.0 + np.sin(off) ** 2), rtol=1e-12)
    at_centre = circular._ellipse_radius(np.zeros(1), np.zeros(1), 4e-4, 0.0, 4e-4)
    assert np.all(np.isfinite(at_centre))


def _autocorrelation_length(r: np.ndarray) -> int:
    """The first lag at which sum r_i r_(i+k) / sum r_i^2 falls below 1/e (a direct sum, not an FFT)."""
    r = r - r.mean()
    power = float(r @ r)
    for lag in range(1, r.size):
        if float(r[:-lag] @ r[lag:]) / power < 1 / math.e:
            return lag
    return r.size


def test_the_squareness_uncertainty_of_a_lobed_path_in_closed_form():
    """CCW with 0.2 um lobes of order 6, CW round, both about a nominal centre away from the origin: the mirrored
    CW minus CCW is -a cos 6 phi on the 3600 grid angles, orthogonal to the model's columns (1, cos, sin,
    R sin 2 phi), so it is the residual whole: sigma = sqrt(a^2 N / 2 / (N - 4) * L * 2 / (R^2 N)) with L its
    correlation length. The estimate itself is 0 (the lobes have no fundamental)."""
    a = 0.2e-6
    centre = (0.013, -0.021)
    k = np.arange(SAMPLES)
    phi = 2 * math.pi * k / SAMPLES
    t = k * (2 * math.pi * R / FEED) / SAMPLES
    r_ccw = R + a * np.cos(6 * phi)
    ccw = CircleTrace(t, centre[0] + r_ccw * np.cos(phi), centre[1] + r_ccw * np.sin(phi), 1, FEED)
    cw = CircleTrace(t, centre[0] + R * np.cos(-phi), centre[1] + R * np.sin(-phi), -1, FEED)
    nominal = Circle(centre[0], centre[1], R)
    omega = FEED / R
    estimate, sigma = circular._squareness([cw, ccw], nominal, omega)
    grid = np.arange(0.0, 2 * math.pi, circular.HYSTERESIS_GRID_RAD)
    n = grid.size
    assert n == SAMPLES
    length = _autocorrelation_length(a * np.cos(6 * grid))
    assert sigma == pytest.approx(math.sqrt(a * a * n / 2 / (n - 4) * length * 2 / (R * R * n)), rel=1e-6, abs=0.0)
    assert estimate == pytest.approx(0.0, abs=1e-12)
    d = diagnose([cw, ccw], nominal)
    assert d.uncertainty_um["squareness_um_per_m"] == pytest.approx(sigma * 1e6, rel=1e-12)


def test_the_correlation_length_of_white_and_of_slow_residuals():
    rng = np.random.default_rng(5)
    white = rng.standard_normal(4000)
    assert circular._correlation_length(white) == _autocorrelation_length(white) == 1
    slow = np.cos(2 * math.pi * np.arange(1000) / 250.0)
    assert circular._correlation_length(slow) == _autocorrelation_length(slow)
    assert circular._correlation_length(np.ones(10)) == 1.0  # no power
    assert circular._correlation_length(np.array([1.0, -1.0, 1.0])) == 1.0  # too short


# -- what cannot be evaluated -------------------------------------------------------------------------------------
def test_a_least_squares_circle_needs_three_points_off_a_line():
    with pytest.raises(ValueError, match="at least 3 points"):
        circular.least_squares_circle(np.array([0.0, 1.0]), np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="at least 3 points"):
        circular.least_squares_circle(np.array([0.0, 1.0, 2.0]), np.array([0.0, 1.0]))
    for x, y in ((np.zeros(5), np.zeros(5)), (np.arange(5.0), 2 * np.arange(5.0) + 1)):
        with pytest.raises(ValueError, match="on a line"):
            circular.least_squares_circle(x, y)
    bent = np.arange(5.0)  # a line bent by 1e-12 of its length: a circle a million times its size
    with pytest.raises(ValueError, match="on a line"):
        circular.least_squares_circle(bent, 1e-12 * (bent - 2.0) ** 2)


def test_diagnostics_refuse_short_traces_and_zones_that_leave_too_little():
    cw, ccw, _, _ = both_paths()
    short = CircleTrace(ccw.t_s[:15], ccw.x_m[:15], ccw.y_m[:15], 1, FEED)
    with pytest.raises(ValueError, match="at least 16 samples"):
        diagnose([cw, short], Circle(0.0, 0.0, R))
    with pytest.raises(ValueError, match="at least 16 samples"):
        diagnose([], Circle(0.0, 0.0, R))
    with pytest.raises(ValueError, match=r"reversal zones \(-40 to \+50 deg\) leave too few samples"):
        diagnose([cw, ccw], Circle(0.0, 0.0, R), reversal_zone_deg=(40.0, 50.0))


def test_a_reversal_the_trace_does_not_pass_has_no_spike():
    """An arc from 120 to 150 deg passes no reversal window (5 deg before to 45 deg after, along the travel) but
    that of 90 deg: the other three spikes are NaN."""
    _, ccw, _, _ = both_paths()
    arc = (np.arange(ccw.t_s.size) % SAMPLES >= 1200) & (np.arange(ccw.t_s.size) % SAMPLES < 1500)
    arc &= np.arange(ccw.t_s.size) < SAMPLES
    trace = CircleTrace(ccw.t_s[arc], ccw.x_m[arc], ccw.y_m[arc], 1, FEED)
    spikes = circular._spikes(trace, circular.polar(trace.x_m, trace.y_m, (0.0, 0.0))[0], np.zeros(arc.sum()))
    assert [math.isnan(s.height_um) for s in spikes] == [True, False, True, True]
    for spike, (angle, axis) in zip(spikes, circular.REVERSALS_DEG):
        assert (spike.axis, spike.angle_deg) == (axis, angle)
    assert all(math.isnan(v) for s in spikes[::2] for v in (s.length_deg, s.length_ms))


# -- cyclic error, propagation, resolution -----------------------------------------------------------------------
def test_a_cyclic_error_of_each_axis_is_read_at_its_amplitude():
    """Round paths whose X reads 0.7 um cos + 0.4 um sin of 2 pi x / 5 mm too far, and Y 0.5 um sin of 2 pi y / 5 mm:
    the amplitudes are hypot(0.7, 0.4) and 0.5 um, and the fit leaves nothing."""
    period = 0.005
    traces = []
    for direction in (-1, 1):
        trace, _ = path(direction, 0.0, [0.0, 0.0])
        x, y = trace.x_m, trace.y_m
        wx, wy = 2 * math.pi * x / period, 2 * math.pi * y / period
        x = x + 0.7e-6 * np.cos(wx) + 0.4e-6 * np.sin(wx)
        y = y + 0.5e-6 * np.sin(wy)
        traces.append(CircleTrace(trace.t_s, x, y, direction, FEED))
    d = diagnose(traces, Circle(0.0, 0.0, R), cyclic_period_m=period)
    assert d.cyclic_period_mm == pytest.approx(5.0)
    assert d.cyclic_error_x_um == pytest.approx(math.hypot(0.7, 0.4), rel=2e-3)
    assert d.cyclic_error_y_um == pytest.approx(0.5, rel=2e-3)
    assert d.residual_rms_um < 2e-3
    plain = diagnose(traces, Circle(0.0, 0.0, R))
    assert plain.cyclic_error_x_um is None and plain.cyclic_period_mm is None


def test_propagation_of_a_nonlinear_function_is_its_first_order_sigma():
    """f(v) = v0^2 v1 at (3, -2) with covariance [[0.04, 0.01], [0.01, 0.09]]: grad = (2 v0 v1, v0^2)."""
    values, cov = np.array([3.0, -2.0]), np.array([[0.04, 0.01], [0.01, 0.09]])
    gradient = np.array([2 * 3.0 * -2.0, 9.0])
    expected = math.sqrt(gradient @ cov @ gradient)
    assert circular._propagate(lambda v: v[0] ** 2 * v[1], values, cov) == pytest.approx(expected, rel=1e-5)
    assert circular._propagate(lambda v: v[0] ** 2 * v[1], [3, -2], cov) == pytest.approx(expected, rel=1e-5)
    small = np.array([2e-4, 1.0])  # a small value gets a step relative to itself
    grad_small = np.array([2 * 2e-4, 4e-8])
    assert circular._propagate(lambda v: v[0] ** 2 * v[1], small, cov) == pytest.approx(
        math.sqrt(grad_small @ cov @ grad_small), rel=1e-4)


def test_what_resolves_a_diagnostic_at_the_edges_of_its_criteria():
    resolution = circular._resolution
    assert resolution(math.nan, 1.0, "squareness_um_per_m") is None
    # lost motion: negative beyond its 3 sigma and the 1 um floor is not physical; exactly at it, it is resolved
    reason = resolution(-2.5, 0.4, "backlash_x_um")
    assert reason.startswith("negative lost motion (-2.5 ± 1.2 µm, 3 sigma) is not physical")
    assert resolution(-1.75, 0.25, "backlash_y_um") is None
    assert resolution(-2.0, 0.4, "backlash_x_um").startswith("the ballbar model does not fit well enough: -2 ± 1.2")
    # the rest: 3 sigma above half the value (and the unit's floor) is not resolved; exactly half is
    assert resolution(1.0, 0.15, "servo_mismatch_ms") is None
    assert resolution(1.0, 0.18, "servo_mismatch_ms").startswith("the ballbar model does not fit well enough: 1 ± 0.54")
    assert resolution(2.0, 1.0 / 3.0, "servo_mismatch_ms") is None
    assert resolution(0.0, 0.6, "squareness_um_per_m") is None  # 3 sigma within the 2 um/m floor
    assert resolution(0.0, 0.7, "squareness_um_per_m") is not None

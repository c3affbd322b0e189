"""ISO 230-4 figures and ballbar diagnostics against closed-form traces (cosim.metrics.circular)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.metrics.circular import (
    Circle,
    CircleTrace,
    bidirectional_circular_deviation_m,
    circular_deviation_m,
    circular_hysteresis_m,
    diagnose,
    iso_230_4,
    least_squares_circle,
    radial_deviation_m,
)

R, F = 0.02, 0.05  # radius [m], feed [m/s]
NOMINAL = Circle(0.0, 0.0, R)


def trace(direction: int, *, gamma: float = 0.0, lag_x_s: float = 0.0, lag_y_s: float = 0.0,
          backlash_x_m: float = 0.0, backlash_y_m: float = 0.0, scale_x: float = 0.0, scale_y: float = 0.0,
          centre_m: tuple[float, float] = (0.0, 0.0), cyclic_x_m: float = 0.0, period_m: float = 0.01,
          step_s: float = 1e-3) -> CircleTrace:
    """One revolution of a table whose axes lag the circle, lose motion at their reversals (semi-closed loop:
    the table lags its drive by half the backlash against the travel), scale wrongly, carry a cyclic error and
    are out of square by gamma (the Y axis leaning towards +X)."""
    w = F / R
    t = np.arange(0.0, 2 * math.pi / w, step_s)
    a = direction * w * t
    s_x = R * np.cos(a - direction * w * lag_x_s)
    s_y = R * np.sin(a - direction * w * lag_y_s)
    s_x -= backlash_x_m / 2 * np.sign(-direction * np.sin(a))
    s_y -= backlash_y_m / 2 * np.sign(direction * np.cos(a))
    s_x = s_x * (1 + scale_x) + centre_m[0] + cyclic_x_m * np.sin(2 * math.pi * s_x / period_m)
    s_y = s_y * (1 + scale_y) + centre_m[1]
    return CircleTrace(t, s_x + s_y * math.sin(gamma), s_y * math.cos(gamma), direction, F)


def both(**errors) -> list[CircleTrace]:
    return [trace(-1, **errors), trace(1, **errors)]


def test_least_squares_circle_of_points_on_a_circle_is_that_circle() -> None:
    phi = np.linspace(0, 2 * math.pi, 50, endpoint=False)
    fit = least_squares_circle(0.003 + 0.05 * np.cos(phi), -0.002 + 0.05 * np.sin(phi))
    assert (fit.centre_x_m, fit.centre_y_m, fit.radius_m) == pytest.approx((0.003, -0.002, 0.05), abs=1e-15)
    with pytest.raises(ValueError):
        least_squares_circle([0.0, 1.0, 2.0], [0.0, 1.0, 2.0])


def test_least_squares_circle_minimises_the_radial_deviations() -> None:
    """A perturbed circle: moving the fitted centre or radius only increases the sum of squared deviations."""
    rng = np.random.default_rng(3)
    phi = np.sort(rng.uniform(0, 2 * math.pi, 400))
    r = R + 5e-6 * np.sin(3 * phi) + 1e-6 * rng.standard_normal(phi.size)
    x, y = 1e-4 + r * np.cos(phi), r * np.sin(phi)
    fit = least_squares_circle(x, y)

    def cost(cx, cy, radius):
        return float(np.sum((np.hypot(x - cx, y - cy) - radius) ** 2))

    best = cost(fit.centre_x_m, fit.centre_y_m, fit.radius_m)
    for dx, dy, dr in ((1e-7, 0, 0), (0, 1e-7, 0), (0, 0, 1e-7), (-1e-7, 0, 0), (0, -1e-7, 0), (0, 0, -1e-7)):
        assert cost(fit.centre_x_m + dx, fit.centre_y_m + dy, fit.radius_m + dr) > best


def test_a_perfect_circle_reads_zero_for_every_figure() -> None:
    traces = both()
    figures = iso_230_4(traces, NOMINAL)
    for key, value in figures.items():
        assert abs(value) < 1e-6, key
    d = diagnose(traces, NOMINAL, cyclic_period_m=0.01).to_dict()
    for key in ("squareness_um_per_m", "servo_mismatch_ms", "backlash_x_um", "backlash_y_um",
                "scaling_mismatch_um_per_m", "lsc_centre_offset_x_um", "lsc_centre_offset_y_um",
                "cyclic_error_x_um", "cyclic_error_y_um", "residual_rms_um"):
        assert abs(d[key]) < 1e-6, key
    assert all(abs(s["height_um"]) < 1e-6 and s["length_deg"] == 0 for v in d["spikes"].values() for s in v)


def test_an_offset_centre_is_radial_deviation_but_not_circular_deviation() -> None:
    """A circle of the right radius about (3, -4) um: G = 0, F = +-5 um, the LSC offset is (3, -4) um."""
    traces = both(centre_m=(3e-6, -4e-6))
    figures = iso_230_4(traces, NOMINAL)
    assert figures["circular_deviation_cw_um"] == pytest.approx(0.0, abs=1e-6)
    assert figures["radial_deviation_max_um"] == pytest.approx(5.0, abs=2e-3)
    assert figures["radial_deviation_min_um"] == pytest.approx(-5.0, abs=2e-3)
    d = diagnose(traces, NOMINAL)
    assert (d.lsc_centre_offset_x_um, d.lsc_centre_offset_y_um) == pytest.approx((3.0, -4.0), abs=1e-6)


def test_squareness_reads_in_um_per_m_and_the_same_in_both_directions() -> None:
    """gamma = 50 urad: r = R (1 + gamma/2 sin 2phi), so G = R gamma = 1 um, no hysteresis, 50 um/m."""
    traces = both(gamma=50e-6)
    figures = iso_230_4(traces, NOMINAL)
    assert figures["circular_deviation_cw_um"] == pytest.approx(1.0, rel=1e-3)
    assert figures["circular_hysteresis_um"] == pytest.approx(0.0, abs=1e-3)
    d = diagnose(traces, NOMINAL)
    assert d.squareness_um_per_m == pytest.approx(50.0, rel=1e-3)
    assert abs(d.servo_mismatch_ms) < 1e-3 and abs(d.backlash_x_um) < 1e-3


@pytest.mark.parametrize("lag_x_s, lag_y_s", [(0.010, 0.015), (0.0542, 0.0759)])
def test_servo_mismatch_reads_the_lag_difference_and_turns_with_the_direction(lag_x_s, lag_y_s) -> None:
    """Y lagging X by dt: r - R = -+ F dt/2 sin 2phi (CCW, CW), hysteresis F dt; also for the lags of a P loop."""
    traces = both(lag_x_s=lag_x_s, lag_y_s=lag_y_s)
    d = diagnose(traces, NOMINAL)
    assert d.servo_mismatch_ms == pytest.approx((lag_y_s - lag_x_s) * 1e3, rel=1e-3)
    assert abs(d.squareness_um_per_m) < 1e-2
    assert abs(d.backlash_x_um) < 0.05 and abs(d.backlash_y_um) < 0.05
    dt = lag_y_s - lag_x_s
    assert iso_230_4(traces, NOMINAL)["circular_hysteresis_um"] == pytest.approx(F * dt * 1e6, rel=0.01)
    swapped = diagnose(both(lag_x_s=lag_y_s, lag_y_s=lag_x_s), NOMINAL)
    assert swapped.servo_mismatch_ms == pytest.approx(-d.servo_mismatch_ms, rel=1e-3)


def test_backlash_reads_the_lost_motion_of_each_axis() -> None:
    """The radius steps by the axis' backlash at its reversals; G = max of the two for a pure step."""
    traces = both(backlash_x_m=10e-6, backlash_y_m=4e-6)
    d = diagnose(traces, NOMINAL)
    assert d.backlash_x_um == pytest.approx(10.0, rel=1e-3)
    assert d.backlash_y_um == pytest.approx(4.0, rel=1e-3)
    assert abs(d.servo_mismatch_ms) < 1e-3 and abs(d.squareness_um_per_m) < 1e-2


def test_scaling_mismatch_and_cyclic_error() -> None:
    d = diagnose(both(scale_x=20e-6), NOMINAL)
    assert d.scaling_mismatch_um_per_m == pytest.approx(20.0, rel=1e-3)
    d = diagnose(both(cyclic_x_m=0.5e-6), NOMINAL, cyclic_period_m=0.01)
    assert d.cyclic_error_x_um == pytest.approx(0.5, rel=0.02)
    assert d.cyclic_error_y_um == pytest.approx(0.0, abs=0.01)
    assert diagnose(both(), NOMINAL).cyclic_error_x_um is None


def test_every_error_at_once_is_told_apart() -> None:
    traces = both(gamma=50e-6, lag_x_s=0.010, lag_y_s=0.015, backlash_x_m=10e-6, backlash_y_m=4e-6,
                  scale_x=20e-6)
    d = diagnose(traces, NOMINAL)
    assert d.squareness_um_per_m == pytest.approx(50.0, rel=0.01)
    assert d.servo_mismatch_ms == pytest.approx(5.0, rel=0.01)
    assert d.backlash_x_um == pytest.approx(10.0, rel=0.02)
    assert d.backlash_y_um == pytest.approx(4.0, rel=0.02)


def test_a_reversal_spike_is_found_at_its_reversal_with_its_height_and_length() -> None:
    """A 3 um outward bump, 2 deg wide at half height, 5 deg after the Y reversal at 90 deg of the CCW pass."""
    traces = both()
    ccw = traces[1]
    phi = np.mod(np.arctan2(ccw.y_m, ccw.x_m), 2 * math.pi)
    bump = 3e-6 * np.exp(-0.5 * ((np.degrees(phi) - 95.0) / (2.0 / 2.3548)) ** 2)
    scale = 1 + bump / R
    traces[1] = CircleTrace(ccw.t_s, ccw.x_m * scale, ccw.y_m * scale, 1, F)
    spikes = {s["angle_deg"]: s for s in diagnose(traces, NOMINAL).to_dict()["spikes"]["ccw"]}
    assert spikes[90.0]["axis"] == "y"
    assert spikes[90.0]["height_um"] == pytest.approx(3.0, rel=0.02)
    assert spikes[90.0]["length_deg"] == pytest.approx(2.0, abs=0.3)
    assert spikes[90.0]["length_ms"] == pytest.approx(math.radians(spikes[90.0]["length_deg"]) * R / F * 1e3)
    assert all(abs(spikes[a]["height_um"]) < 0.05 for a in (0.0, 180.0, 270.0))


def test_figures_of_separate_functions_agree() -> None:
    traces = both(gamma=50e-6, backlash_x_m=10e-6)
    figures = iso_230_4(traces, NOMINAL)
    cw, ccw = traces
    assert figures["circular_deviation_cw_um"] == pytest.approx(circular_deviation_m(cw.x_m, cw.y_m) * 1e6)
    assert figures["bidirectional_circular_deviation_um"] == pytest.approx(
        bidirectional_circular_deviation_m(traces) * 1e6)
    assert figures["circular_hysteresis_um"] == pytest.approx(circular_hysteresis_m(cw, ccw) * 1e6)
    f_max, f_min = radial_deviation_m(np.concatenate([cw.x_m, ccw.x_m]), np.concatenate([cw.y_m, ccw.y_m]),
                                      NOMINAL)
    assert figures["radial_deviation_um"] == pytest.approx(max(f_max, f_min, key=abs) * 1e6)


def test_one_direction_gives_no_hysteresis_squareness_or_mismatch() -> None:
    figures = iso_230_4([trace(1)], NOMINAL)
    assert figures["circular_deviation_cw_um"] is None and figures["circular_hysteresis_um"] is None
    d = diagnose([trace(1, backlash_x_m=10e-6)], NOMINAL)
    assert math.isnan(d.squareness_um_per_m) and math.isnan(d.servo_mismatch_ms)
    assert d.backlash_x_um == pytest.approx(10.0, rel=0.05)


# -- beyond first order, transients, and what cannot be resolved -----------------------------------------
R_FAST, F_FAST = 0.012, 0.15  # the circle where large lags bend the path far beyond first order


def lagged(direction: int, *, gamma: float, lag_x_s: float, lag_y_s: float, gain_x: float, gain_y: float,
           glitch_m: float = 0.0, backlash_x_m: float = 0.0, noise_m: float = 0.0, seed: int = 0,
           step_s: float = 1e-3) -> CircleTrace:
    """Two linear loops of any order on the circle R_FAST at F_FAST: each axis follows with its own gain and lag
    (their frequency response at F/R), the Y axis out of square by gamma; optionally a decaying glitch after each
    axis reversal, against the travel (as friction leaves), lost motion of X at its reversals, and white noise
    on both axes."""
    w = F_FAST / R_FAST
    t = np.arange(0.0, 2 * math.pi / w, step_s)
    a = direction * w * t
    s_x = gain_x * R_FAST * np.cos(a - direction * w * lag_x_s)
    s_y = gain_y * R_FAST * np.sin(a - direction * w * lag_y_s)
    s_x = s_x - backlash_x_m / 2 * np.sign(-direction * np.sin(a - direction * w * lag_x_s))
    if glitch_m:
        for axis, sign_of_travel in (("x", -direction * np.sign(np.sin(a))), ("y", direction * np.sign(np.cos(a)))):
            flips = np.flatnonzero(np.diff(sign_of_travel) != 0) + 1
            since = np.full(t.size, np.inf)
            for i in flips:
                since[i:] = t[i:] - t[i]
            bump = glitch_m * np.exp(-since / 0.01) * sign_of_travel
            if axis == "x":
                s_x = s_x - bump
            else:
                s_y = s_y - bump
    rng = np.random.default_rng(seed)
    s_x = s_x + noise_m * rng.standard_normal(t.size)
    s_y = s_y + noise_m * rng.standard_normal(t.size)
    return CircleTrace(t, s_x + s_y * math.sin(gamma), s_y * math.cos(gamma), direction, F_FAST)


LOOPS = {"p": dict(lag_x_s=0.0542, lag_y_s=0.0759, gain_x=0.86, gain_y=0.78),
         "ccc_dob": dict(lag_x_s=0.040, lag_y_s=0.051, gain_x=0.93, gain_y=0.90)}


@pytest.mark.parametrize("loop", sorted(LOOPS))
def test_squareness_and_servo_mismatch_hold_far_beyond_first_order(loop: str) -> None:
    """Lags of 0.5-0.95 rad of the circle and gains of 0.78-0.93: the path is an ellipse far from the circle,
    whose shape a first-order model misreads by 15 % or more. The ellipse fit reads it exactly."""
    errors = dict(gamma=48.5e-6, **LOOPS[loop])
    nominal = Circle(0.0, 0.0, R_FAST)
    d = diagnose([lagged(-1, **errors), lagged(1, **errors)], nominal)
    assert d.squareness_um_per_m == pytest.approx(48.5, rel=1e-3)
    assert d.servo_mismatch_ms == pytest.approx((errors["lag_y_s"] - errors["lag_x_s"]) * 1e3, rel=1e-3)
    gains = errors["gain_x"] - errors["gain_y"]
    assert d.scaling_mismatch_um_per_m == pytest.approx(gains * 1e6, rel=1e-3)
    assert abs(d.backlash_x_um) < 0.01 and abs(d.backlash_y_um) < 0.01
    assert d.not_resolved == {}


def test_reversal_transients_leave_squareness_alone() -> None:
    """A 5 um glitch decaying over 10 ms after every reversal, the mirror way in CW: squareness within 1 %, and
    its stated uncertainty covers what is left."""
    errors = dict(gamma=48.5e-6, glitch_m=5e-6, **LOOPS["ccc_dob"])
    d = diagnose([lagged(-1, **errors), lagged(1, **errors)], Circle(0.0, 0.0, R_FAST))
    assert d.squareness_um_per_m == pytest.approx(48.5, rel=0.01)
    assert abs(d.squareness_um_per_m - 48.5) <= 3 * d.uncertainty_um["squareness_um_per_m"] + 1e-3


def test_stated_uncertainties_cover_the_scatter_over_noise_seeds() -> None:
    """White noise of 0.3 um on each axis, 40 seeds: the estimates scatter about the truth within their stated
    3 sigma, and the stated sigma is the size of the scatter (within a factor of 2.5)."""
    nominal = Circle(0.0, 0.0, R_FAST)
    truth = {"squareness_um_per_m": 48.5, "backlash_x_um": 8.0}
    estimates, sigmas = {k: [] for k in truth}, {k: [] for k in truth}
    for seed in range(40):
        errors = dict(gamma=48.5e-6, noise_m=0.3e-6, backlash_x_m=8e-6, **LOOPS["ccc_dob"])
        traces = [lagged(direction, seed=seed * 2 + (direction > 0), **errors) for direction in (-1, 1)]
        d = diagnose(traces, nominal).to_dict()
        for key in truth:
            estimates[key].append(d[key])
            sigmas[key].append(d["uncertainty_um"][key])
    for key, true in truth.items():
        e, s = np.array(estimates[key]), np.array(sigmas[key])
        assert np.all(np.isfinite(e)), key
        assert np.mean(np.abs(e - true) <= 3 * s) >= 0.95, key
        assert 1 / 2.5 < np.median(s) / np.std(e) < 2.5, key


def test_negative_lost_motion_is_not_resolved_but_said_why() -> None:
    """A path that leads at its X reversals (a step the wrong way) is no backlash: NaN, with the reason."""
    d = diagnose(both(backlash_x_m=-10e-6, backlash_y_m=4e-6), NOMINAL)
    assert math.isnan(d.backlash_x_um)
    assert "not physical" in d.not_resolved["backlash_x_um"]
    assert d.backlash_y_um == pytest.approx(4.0, rel=1e-3) and "backlash_y_um" not in d.not_resolved
    assert d.to_dict()["not_resolved"].keys() == {"backlash_x_um"}


def test_a_shape_the_model_does_not_hold_leaves_the_figure_unresolved() -> None:
    """A three-lobed path of 20 um (no error of the ballbar model) over a 0.5 um backlash step: the fit cannot
    tell the step from the lobes, so the backlash is not resolved rather than a number."""
    traces = []
    for tr in both(backlash_x_m=0.5e-6):
        a = np.arctan2(tr.y_m, tr.x_m)
        lobes = 1 + 20e-6 / R * np.cos(3 * a) * np.abs(np.sin(2 * a))
        traces.append(CircleTrace(tr.t_s, tr.x_m * lobes, tr.y_m * lobes, tr.direction, tr.feed_m_s))
    d = diagnose(traces, NOMINAL)
    assert "backlash_x_um" in d.not_resolved and math.isnan(d.backlash_x_um)

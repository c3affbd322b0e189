"""ISO 230-4 figures on traces built by hand, where each figure is known in closed form: a CW path inside the CCW
one with a lobe (hysteresis is the largest absolute difference), a path off centre, several revolutions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.metrics.circular import (Circle, CircleTrace, circular_deviation_m, circular_hysteresis_m, iso_230_4,
                                    radial_deviation_m, radius_on_grid_m)

R = 0.02
FEED = 0.05


def hand_trace(direction: int, radius_um, revolutions: int = 1, samples: int = 7201, phase0: float = 0.0,
               centre=(0.0, 0.0)) -> CircleTrace:
    """A trace whose radius at polar angle phi is ``R + radius_um(phi) * 1e-6``."""
    phi = phase0 + direction * np.linspace(0.0, 2 * math.pi * revolutions, samples * revolutions, endpoint=False)
    r = R + np.asarray(radius_um(np.mod(phi, 2 * math.pi))) * 1e-6
    t = np.arange(phi.size) * (2 * math.pi * R / FEED) / samples
    return CircleTrace(t, centre[0] + r * np.cos(phi), centre[1] + r * np.sin(phi), direction, FEED)


def test_hysteresis_is_the_largest_absolute_difference_not_the_largest_signed_one():
    """CW runs 3 um inside CCW, with a 1 um lobe of order 3: the difference is -3 + cos 3phi, from -4 to -2 um."""
    cw = hand_trace(-1, lambda p: -3.0 + np.cos(3 * p))
    ccw = hand_trace(+1, lambda p: 0.0 * p)
    assert circular_hysteresis_m(cw, ccw) * 1e6 == pytest.approx(4.0, abs=2e-3)
    assert circular_hysteresis_m(ccw, cw) * 1e6 == pytest.approx(4.0, abs=2e-3)
    assert iso_230_4([cw, ccw], Circle(0.0, 0.0, R))["circular_hysteresis_um"] == pytest.approx(4.0, abs=2e-3)


def test_hysteresis_where_the_paths_cross():
    """CW = 0.5 + 2 cos 2phi um, CCW = 0: the difference runs from -1.5 to 2.5 um, so H = 2.5 um (an ellipse
    moves no centre)."""
    cw = hand_trace(-1, lambda p: 0.5 + 2.0 * np.cos(2 * p))
    ccw = hand_trace(+1, lambda p: 0.0 * p)
    assert circular_hysteresis_m(cw, ccw) * 1e6 == pytest.approx(2.5, abs=2e-3)


def test_the_radius_on_a_grid_averages_the_revolutions_and_follows_the_direction():
    grid = np.linspace(0.0, 2 * math.pi, 13, endpoint=False)
    for direction in (-1, 1):
        one = hand_trace(direction, lambda p: 2.0 * np.cos(p - 0.3))
        three = hand_trace(direction, lambda p: 2.0 * np.cos(p - 0.3), revolutions=3, phase0=1.0)
        expected = R + 2e-6 * np.cos(grid - 0.3)
        np.testing.assert_allclose(radius_on_grid_m(one, (0.0, 0.0), grid), expected, atol=2e-12)
        np.testing.assert_allclose(radius_on_grid_m(three, (0.0, 0.0), grid), expected, atol=2e-12)


def test_a_trace_shorter_than_a_revolution_part_is_refused():
    short = hand_trace(1, lambda p: 0.0 * p, samples=7)
    with pytest.raises(ValueError, match="the trace holds no revolution to evaluate"):
        radius_on_grid_m(short, (0.0, 0.0), np.array([0.0]))


def test_deviations_of_a_path_off_the_nominal_centre():
    """A perfect circle of radius R + 1 um centred 3 um off in x: G = 0 about its own LSC; about the nominal centre
    F_max = +4 um (at phi = 0) and F_min = -2 um (at phi = 180 deg)."""
    trace = hand_trace(1, lambda p: 0.0 * p + 1.0, centre=(3e-6, 0.0))
    assert circular_deviation_m(trace.x_m, trace.y_m) == pytest.approx(0.0, abs=1e-12)
    f_max, f_min = radial_deviation_m(trace.x_m, trace.y_m, Circle(0.0, 0.0, R))
    assert f_max * 1e6 == pytest.approx(4.0, abs=1e-6) and f_min * 1e6 == pytest.approx(-2.0, abs=1e-6)


def test_circular_deviation_is_the_span_of_radii_about_the_least_squares_centre():
    trace = hand_trace(1, lambda p: 1.5 * np.cos(2 * p) + 0.5 * np.sin(5 * p))
    radii = np.hypot(trace.x_m, trace.y_m)
    assert circular_deviation_m(trace.x_m, trace.y_m) == pytest.approx(np.ptp(radii), rel=1e-6)

"""Streaming error statistics against closed forms, and chunked exactly as whole: one-sample and two-sample
chunks, ties of the maximum, the window's edges, integer samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.metrics.statistics import ErrorStatistics, error_statistics

T = np.linspace(0.0, 1.0, 101)


def ramp_chunks(sizes, t=T, e_x=None):
    """A reference at rest at the origin and a position ``x = -e_x``: tracking error ``|e_x|``."""
    e_x = 2e-3 * t if e_x is None else e_x
    zeros = np.zeros_like(t)
    arrays = (t, zeros, zeros, -e_x, zeros, np.abs(e_x), 0.5 * e_x)
    start = 0
    for size in sizes:
        yield tuple(a[start:start + size] for a in arrays)
        start += size


def test_a_ramp_gives_its_closed_form_figures():
    """e = 2 mm/s * t over 1 s: mean 1 mm, rms 2/sqrt(3) mm (discretely: the sample mean of squares), max 2 mm,
    IAE 1 mm s (trapezoids are exact on a ramp)."""
    stats = ErrorStatistics((0.0, 1.0))
    stats.add(*next(ramp_chunks([101])))
    s = stats.summary()
    e = 2e-3 * T
    assert s["e_x_mean_mm"] == pytest.approx(1.0, rel=1e-12)
    assert s["e_x_rms_mm"] == pytest.approx(math.sqrt(np.mean(e * e)) * 1e3, rel=1e-12)
    assert s["e_x_max_mm"] == pytest.approx(2.0, rel=1e-12)
    assert s["e_x_iae_mm_s"] == pytest.approx(1.0, rel=1e-12)
    assert s["e_x_iae_um_s"] == pytest.approx(1000.0, rel=1e-12)
    assert s["e_x_signed_mean_um"] == pytest.approx(1000.0, rel=1e-12)
    assert s["contour_error_estimate_signed_mean_um"] == pytest.approx(500.0, rel=1e-12)
    assert s["tracking_error_iae_um_s"] == pytest.approx(1000.0, rel=1e-12)
    assert s["error_samples"] == 101


@pytest.mark.parametrize("sizes", [[1] * 101, [2] * 50 + [1], [1, 2, 3, 95], [50, 51]])
def test_any_chunking_gives_the_figures_of_the_whole(sizes):
    whole = ErrorStatistics((0.0, 1.0))
    whole.add(*next(ramp_chunks([101])))
    streamed = ErrorStatistics((0.0, 1.0))
    for chunk in ramp_chunks(sizes):
        streamed.add(*chunk)
    a, b = whole.summary(), streamed.summary()
    assert a.keys() == b.keys()
    for key in a:
        assert b[key] == pytest.approx(a[key], rel=1e-12, abs=1e-15), key


def test_the_worst_contour_error_is_the_first_of_equal_maxima_in_any_chunk():
    e = np.array([0.0, 3e-6, 1e-6, 3e-6, 2e-6])
    t = np.arange(5) * 0.1
    for sizes in ([5], [1, 1, 1, 1, 1], [2, 3], [3, 2]):
        stats = ErrorStatistics((0.0, 1.0))
        for chunk in ramp_chunks(sizes, t=t, e_x=e):
            stats.add(*chunk)
        s = stats.summary()
        assert s["contour_error_max_time_s"] == pytest.approx(0.1), sizes  # the sample at index 1
        assert s["contour_error_max_x_m"] == pytest.approx(-3e-6) and s["contour_error_max_y_m"] == 0.0


def test_the_worst_contour_error_at_the_very_first_sample():
    e = np.array([5e-6, 1e-6, 2e-6])
    stats = ErrorStatistics((0.0, 1.0))
    stats.add(*next(ramp_chunks([3], t=np.array([0.0, 0.1, 0.2]), e_x=e)))
    assert stats.summary()["contour_error_max_time_s"] == 0.0


def test_the_window_counts_its_edges_and_may_be_one_instant():
    s = error_statistics(*next(ramp_chunks([101])), window_s=(0.25, 0.75))
    assert s["error_samples"] == 51 and s["e_x_max_mm"] == pytest.approx(1.5, rel=1e-12)
    assert s["e_x_iae_mm_s"] == pytest.approx(0.5, rel=1e-12)  # integral of 2t from 0.25 to 0.75
    one = error_statistics(*next(ramp_chunks([101])), window_s=(0.5, 0.5))
    assert one["error_samples"] == 1 and one["e_x_mean_mm"] == pytest.approx(1.0, rel=1e-12)
    assert one["e_x_iae_mm_s"] == 0.0
    with pytest.raises(ValueError, match=r"the window must have end >= start, got \(1.0, 0.5\)"):
        ErrorStatistics((1.0, 0.5))


def test_no_sample_in_the_window_gives_nan():
    s = error_statistics(*next(ramp_chunks([101])), window_s=(2.0, 3.0))
    assert s["error_samples"] == 0 and math.isnan(s["e_x_mean_mm"]) and math.isnan(s["contour_error_max_time_s"])


def test_integer_samples_are_summed_in_floating_point():
    """Errors of 4e9 (integer counts) square beyond int64: the statistics must not wrap."""
    t = np.arange(3, dtype=np.int64)
    big = np.full(3, 4_000_000_000, dtype=np.int64)
    zeros = np.zeros(3, dtype=np.int64)
    s = error_statistics(t, zeros, zeros, -big, zeros, big, big, window_s=(0, 2))
    assert s["e_x_rms_mm"] == pytest.approx(4e12, rel=1e-12)
    assert s["e_x_iae_mm_s"] == pytest.approx(8e12, rel=1e-12)


def test_chunks_of_unequal_lengths_are_refused():
    stats = ErrorStatistics((0.0, 1.0))
    with pytest.raises(ValueError, match="all arrays of a chunk must have the length of t_s"):
        stats.add(T, T, T, T, T, T, T[:-1])

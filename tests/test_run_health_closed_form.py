"""Run health's pieces against closed form or an independent computation: the error envelope's bins and its
exponential growth, the Blackman-Harris window, the amplitude of a sine on a spectral line, the peak's position
between lines, the thresholds at their edges, and the per-axis figures of a hand-built run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal.windows import blackmanharris

from cosim.metrics import health
from cosim.metrics.health import HealthMonitor, _Envelope, _Spectrum

STEP_S = 1e-3


# -- the error envelope --------------------------------------------------------------------------------------------
def test_the_envelope_holds_the_peak_of_each_bin():
    t = np.arange(0.0, 0.2, STEP_S)  # 200 samples: ten bins of 20 ms
    a = np.abs(np.sin(37.0 * t)) + 0.01 * np.arange(t.size) % 0.3
    envelope = _Envelope(bin_s=0.02, max_bins=64)
    envelope.add(t[:77], a[:77])
    envelope.add(t[77:], a[77:])
    expected = [a[(t >= 0.02 * k - 1e-12) & (t < 0.02 * (k + 1) - 1e-12)].max() for k in range(10)]
    np.testing.assert_array_equal(envelope.peaks, expected)
    assert envelope.t0 == 0.0


def test_too_many_bins_are_merged_in_pairs_into_bins_twice_as_wide():
    t = np.arange(0.0, 1.0, 0.01)  # 100 samples, one per bin of 10 ms; 8 bins at most
    a = np.random.default_rng(3).random(t.size)
    envelope = _Envelope(bin_s=0.01, max_bins=8)
    for k in range(0, t.size, 7):
        envelope.add(t[k:k + 7], a[k:k + 7])
    width = 0.01 * 2 ** math.ceil(math.log2(t.size / 8))  # doubled until 100 samples fit into 8 bins: 0.16 s
    assert envelope.bin_s == pytest.approx(width)
    index = np.floor(t / width + 1e-9).astype(int)
    np.testing.assert_array_equal(envelope.peaks, [a[index == k].max() for k in range(index.max() + 1)])


def test_a_non_finite_error_counts_as_zero_in_the_envelope():
    envelope = _Envelope(bin_s=0.01, max_bins=8)
    envelope.add(np.array([0.0, 0.001, 0.011, 0.012]), np.array([np.nan, 0.5, np.inf, 0.25]))
    np.testing.assert_array_equal(envelope.peaks, [0.5, 0.25])
    envelope.add(np.zeros(0), np.zeros(0))
    np.testing.assert_array_equal(envelope.peaks, [0.5, 0.25])


@pytest.mark.parametrize("rate_1_s", [2.0, -1.5])
def test_the_growth_of_an_exponential_envelope_is_its_rate_and_factor(rate_1_s):
    """Every bin's peak of ``A exp(r t)`` lies at the same place in its bin, so the slope of log(peaks) is r
    exactly; the factor is exp(r * width * (n - 1)) over the n bins of the last third."""
    t = np.arange(1200) * 2.0 ** -10  # 32 samples per bin of 2^-5 s, without rounding at the bins' edges
    envelope = _Envelope(bin_s=2.0 ** -5, max_bins=1024)
    envelope.add(t, 1e-5 * np.exp(rate_1_s * t))
    rate, factor, last = envelope.growth()
    bins = envelope.peaks.size - 1  # the last (perhaps partial) bin is left out
    n = max(4, math.ceil(bins / 3))
    assert rate == pytest.approx(rate_1_s, rel=1e-9)
    assert factor == pytest.approx(math.exp(rate_1_s * 2.0 ** -5 * (n - 1)), rel=1e-9)
    assert last == envelope.peaks[-2]


def test_the_growth_against_the_speed_is_the_slower_of_the_two():
    """An error growing at 3/s while the reference speed grows at 1/s grows against the speed at 2/s."""
    t = np.arange(1200) * 2.0 ** -10
    error, speed = _Envelope(bin_s=2.0 ** -5), _Envelope(bin_s=2.0 ** -5)
    error.add(t, 1e-5 * np.exp(3.0 * t))
    speed.add(t, 1e-2 * np.exp(1.0 * t))
    rate, _, _ = error.growth(speed)
    bins = error.peaks.size - 1
    n = max(4, math.ceil(bins / 3))
    peaks, v = error.peaks[:-1], speed.peaks[:-1]
    ratio = (peaks / (v + health.SPEED_FLOOR_FRACTION * v.max()))[-n:]
    expected = np.polyfit((np.arange(n) + 0.5) * 2.0 ** -5, np.log(ratio), 1)[0]
    assert rate == pytest.approx(expected, rel=1e-9)
    assert 2.0 < rate < 2.1  # against the speed (plus its floor of 1 % of the peak): a little over 3 - 1
    assert error.growth(_Envelope())[0] == pytest.approx(3.0, rel=1e-9)  # no speed known: the error's own


def test_fewer_than_four_bins_have_no_growth():
    envelope = _Envelope(bin_s=0.02)
    rate, factor, last = envelope.growth()
    assert math.isnan(rate) and math.isnan(factor) and math.isnan(last)
    envelope.add(np.array([0.0, 0.021, 0.041]), np.array([1.0, 2.0, 3.0]))
    rate, factor, last = envelope.growth()
    assert math.isnan(rate) and math.isnan(factor) and last == 3.0


def test_a_flat_zero_envelope_does_not_grow():
    envelope = _Envelope(bin_s=0.02)
    envelope.add(np.arange(0.0, 0.5, STEP_S), np.zeros(500))
    assert envelope.growth()[0] == pytest.approx(0.0, abs=1e-9)


# -- the spectrum --------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 16, 101, 2000])
def test_the_window_is_the_symmetric_four_term_blackman_harris(n):
    np.testing.assert_allclose(health._window(n), blackmanharris(n, sym=True), rtol=0, atol=1e-15)


@pytest.mark.parametrize("line, amplitude", [(40, 3e-5), (123, 1.0)])
def test_a_sine_on_a_spectral_line_reads_its_amplitude(line, amplitude):
    """A sine of ``line`` periods per segment reads its amplitude there, whatever the phase and the offset; Welch
    segments overlap by half, so 2 s of samples in 0.5 s segments make 7 of them."""
    segment = 500
    t = np.arange(2000) * STEP_S
    values = 0.3 + amplitude * np.sin(2 * math.pi * line / (segment * STEP_S) * t + 0.7)
    spectrum = _Spectrum(segment)
    for k in range(0, t.size, 333):
        spectrum.add(values[k:k + 333])
    assert spectrum.segments == 7
    measured = spectrum.amplitude()
    assert measured.size == segment // 2 + 1
    assert measured[line] == pytest.approx(amplitude, rel=5e-3)
    assert measured[0] < 1e-6 * amplitude + 1e-12  # the mean taken out of every segment
    assert np.argmax(measured) == line


def test_a_run_shorter_than_a_segment_is_one_zero_padded_segment():
    spectrum = _Spectrum(1000)
    values = np.sin(2 * math.pi * 25.0 * np.arange(400) * STEP_S)
    spectrum.add(values)
    assert spectrum.segments == 0
    amplitude = spectrum.amplitude()
    assert spectrum.segments == 1
    window = blackmanharris(400, sym=True)
    expected = np.abs(np.fft.rfft((values - values.mean()) * window, n=1000)) / (window.sum() / 2.0)
    np.testing.assert_allclose(amplitude, expected, rtol=1e-12, atol=1e-15)
    too_short = _Spectrum(1000)
    too_short.add(values[:15])
    np.testing.assert_array_equal(too_short.amplitude(), np.zeros(501))
    sixteen = _Spectrum(1000)  # 16 samples are enough for a spectrum
    sixteen.add(values[:16])
    window = blackmanharris(16, sym=True)
    expected = np.abs(np.fft.rfft((values[:16] - values[:16].mean()) * window, n=1000)) / (window.sum() / 2.0)
    np.testing.assert_allclose(sixteen.amplitude(), expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("true_line", [20.0, 20.3, 19.6])
def test_the_peak_between_lines_of_a_gaussian_is_found_exactly(true_line):
    """The log of a Gaussian is a parabola, so the parabola through three log amplitudes finds its vertex."""
    k = np.arange(40)
    amplitude = np.exp(-((k - true_line) ** 2) / (2 * 1.7 ** 2))
    peak = int(np.argmax(amplitude))
    assert peak + health._peak_offset(amplitude, peak) == pytest.approx(true_line, abs=1e-12)


def test_the_peak_offset_is_zero_at_the_ends_on_zeros_on_a_valley_and_on_a_straight_line():
    amplitude = np.array([1.0, 2.0, 4.0, 2.0, 1.0])
    assert health._peak_offset(amplitude, 0) == 0.0 and health._peak_offset(amplitude, 4) == 0.0
    assert health._peak_offset(np.array([0.0, 1.0, 0.5]), 1) == 0.0
    assert health._peak_offset(np.array([1.0, 2.0, 4.0, 0.0, 1.0]), 2) == 0.0  # a zero on the right
    assert health._peak_offset(np.array([2.0, 1.5, 2.5]), 1) == 0.0  # a valley has no vertex to find
    assert health._peak_offset(np.array([1.0, 2.0, 4.0]), 1) == 0.0  # a straight line in log neither
    # the next line but one does not count
    a, b, c = np.log([1.0, 3.0, 2.0])
    assert health._peak_offset(np.array([1.0, 3.0, 2.0, 0.0]), 1) == pytest.approx(0.5 * (a - c) / (a - 2 * b + c))
    assert health._peak_offset(np.array([1.0, 4.0, 1.0 + 1e-300]), 1) == pytest.approx(0.0, abs=1e-12)
    # a vertex further away than half a line (the line is no local maximum) is clipped to half a line
    assert health._peak_offset(np.array([1.0, 2.0, 3.9]), 1) == 0.5
    assert health._peak_offset(np.array([3.9, 2.0, 1.0]), 1) == -0.5
    assert health._peak_offset(np.array([1.0, 1.1, 1e-3]), 1) == pytest.approx(
        0.5 * (0.0 - math.log(1e-3)) / (0.0 - 2 * math.log(1.1) + math.log(1e-3)))


def test_local_maxima_and_flanks_as_a_loop_computes_them():
    amplitude = np.array([3.0, 1.0, 2.0, 2.0, 0.5, 7.0, 6.0, 6.0, 1.0, 0.0, 4.0, 2.0, 3.0, 5.0, 1.0, 9.0, 2.0,
                          8.0, 3.0, 1.0, 2.0, 6.0, 1.0, 3.0, 2.0, 5.0, 0.2, 4.0])
    n = amplitude.size
    maxima = [all(amplitude[k] >= amplitude[j] for j in (k - 1, k + 1) if 0 <= j < n) for k in range(n)]
    np.testing.assert_array_equal(health._local_maxima(amplitude), maxima)
    flanks = []
    for k in range(n):
        offset = max(health.OSCILLATION_FLANK_LINES, round(health.OSCILLATION_FLANK * k))
        flanks.append(min(amplitude[max(k - offset, 0)], amplitude[min(k + offset, n - 1)]))
    np.testing.assert_array_equal(health._flanks(amplitude), flanks)


# -- the monitor on hand-built runs ---------------------------------------------------------------------------------
def _line_run(samples: int = 3000):
    """A straight move along x, 0 to 50 mm: the path's size is 50 mm."""
    t = np.arange(samples) * STEP_S
    return t, np.linspace(0.0, 0.05, samples), np.zeros(samples)


def test_the_per_axis_figures_of_a_hand_built_run():
    t, x_ref, y_ref = _line_run()
    rng = np.random.default_rng(7)
    e_x, e_y = 1e-5 * rng.standard_normal(t.size), 2e-5 * np.cos(3.0 * t)
    contour = np.where(np.arange(t.size) == 100, -3e-4, 1e-5)
    contour[200] = np.nan
    m = HealthMonitor(STEP_S, t.size, {"x": 10.0, "y": 5.0})
    m.add(t[:1234], x_ref[:1234], y_ref[:1234], e_x[:1234], e_y[:1234], contour_error_m=contour[:1234])
    m.add(t[1234:], x_ref[1234:], y_ref[1234:], e_x[1234:], e_y[1234:], contour_error_m=contour[1234:])
    v = m.verdict()
    assert v["path_size_m"] == pytest.approx(0.05, rel=1e-12, abs=0.0)
    assert v["axes"]["x"]["error_rms_m"] == pytest.approx(math.sqrt(np.mean(e_x ** 2)), rel=1e-12, abs=0.0)
    assert v["axes"]["y"]["error_rms_m"] == pytest.approx(math.sqrt(np.mean(e_y ** 2)), rel=1e-12, abs=0.0)
    assert v["axes"]["x"]["error_peak_m"] == np.max(np.abs(e_x))
    assert v["axes"]["y"]["error_peak_m"] == np.max(np.abs(e_y))
    assert v["peak_tracking_error_m"] == pytest.approx(np.max(np.hypot(e_x, e_y)), rel=1e-15, abs=0.0)
    assert v["peak_tracking_error_fraction"] == pytest.approx(np.max(np.hypot(e_x, e_y)) / 0.05, rel=1e-12, abs=0.0)
    assert v["peak_contour_error_m"] == 3e-4  # the magnitude, the NaN left out
    assert v["peak_contour_error_fraction"] == pytest.approx(3e-4 / 0.05)
    assert v["start_offset_m"] == pytest.approx(math.hypot(e_x[0], e_y[0]), rel=1e-15, abs=0.0)
    assert v["axes"]["x"]["command_limit_V"] == 10.0 and v["axes"]["y"]["command_limit_V"] == 5.0
    assert v["axes"]["x"]["saturation_fraction"] == 0.0  # a limit, no commands given
    assert v["axes"]["x"]["position_resolution_m"] is None  # no positions given
    assert v["status"] == "healthy" and v["warnings"] == [] and v["reasons"] == []


def test_the_path_size_is_the_larger_side_the_given_size_or_the_floor():
    t = np.arange(10) * STEP_S
    m = HealthMonitor(STEP_S, 10, {"x": 10.0, "y": 10.0})
    assert m.path_size_m == health.PATH_SIZE_FLOOR_M  # nothing streamed yet
    m.add(t, np.linspace(0.0, 0.002, 10), np.linspace(1.0, 1.003, 10), np.zeros(10), np.zeros(10))
    assert m.path_size_m == pytest.approx(0.003, rel=1e-9)
    point = HealthMonitor(STEP_S, 10, {"x": 10.0, "y": 10.0})
    point.add(t, np.full(10, 0.1), np.full(10, 0.1), np.zeros(10), np.zeros(10))
    assert point.path_size_m == health.PATH_SIZE_FLOOR_M
    given = HealthMonitor(STEP_S, 10, {"x": 10.0, "y": 10.0}, path_size_m=0.5)
    given.add(t, np.linspace(0.0, 0.002, 10), np.zeros(10), np.zeros(10), np.zeros(10))
    assert given.path_size_m == 0.5


def _saturation_verdict(at_limit: int, samples: int = 1000, level: float = 1.0):
    t, x_ref, y_ref = _line_run(samples)
    u = np.zeros(samples)
    u[:at_limit] = -10.0 * level
    m = HealthMonitor(STEP_S, samples, {"x": 10.0, "y": 10.0})
    m.add(t, x_ref, y_ref, np.zeros(samples), np.zeros(samples), u_x=u, u_y=np.zeros(samples))
    return m.verdict()


def test_the_saturation_thresholds_at_their_edges():
    """At |u| >= 0.999 u_max a sample is at the limit; 2 % of them warn, 50 % saturate the run."""
    assert _saturation_verdict(500, level=0.999)["axes"]["x"]["saturation_fraction"] == 0.5
    assert _saturation_verdict(500, level=0.9989)["axes"]["x"]["saturation_fraction"] == 0.0
    below, warn = _saturation_verdict(19), _saturation_verdict(20)
    assert below["warnings"] == [] and below["status"] == "healthy"
    assert warn["status"] == "healthy" and warn["warnings"] == [
        "the x command was at its limit (+-10 V) in 2.0% of the samples: the axis ran open loop there"]
    assert warn["reasons"] == []
    almost, saturated = _saturation_verdict(499), _saturation_verdict(500)
    assert almost["status"] == "healthy" and len(almost["warnings"]) == 1
    assert saturated["status"] == "saturated"
    assert saturated["reasons"] == saturated["warnings"] == [
        "the x command was at its limit (+-10 V) in 50% of the samples: the loop was not in control of the axis"]


def _contour_verdict(peak_m: float):
    t, x_ref, y_ref = _line_run(1000)
    m = HealthMonitor(STEP_S, 1000, {"x": 10.0, "y": 10.0}, path_size_m=0.5)  # a power of two: exact fractions
    m.add(t, x_ref, y_ref, np.zeros(1000), np.zeros(1000), contour_error_m=np.full(1000, peak_m))
    return m.verdict()


def test_the_contour_thresholds_at_their_edges():
    """A fifth of the path's size warns, the whole of it is a divergence."""
    assert _contour_verdict(0.0999)["warnings"] == []
    warn = _contour_verdict(0.1)
    assert warn["status"] == "healthy" and warn["warnings"] == ["the contour error reached 100 mm, 20% of the path's "
                                                                "size (500 mm)"]
    assert _contour_verdict(0.4999)["status"] == "healthy"
    diverged = _contour_verdict(0.5)
    assert diverged["status"] == "diverged" and diverged["reasons"] == diverged["warnings"]
    assert "reached 500 mm, more than the path's size (500 mm)" in diverged["reasons"][0]


def test_the_start_offset_threshold_at_its_edge():
    t, x_ref, y_ref = _line_run(1000)
    for offset_m, warned in ((0.99 * 5e-4, False), (5e-4, True)):  # 1 % of 50 mm
        m = HealthMonitor(STEP_S, 1000, {"x": 10.0, "y": 10.0}, path_size_m=0.05)
        e = np.zeros(1000)
        e[0] = 0.6 * offset_m
        f = np.zeros(1000)
        f[0] = 0.8 * offset_m
        m.add(t, x_ref, y_ref, e, f)
        v = m.verdict()
        assert v["start_offset_m"] == pytest.approx(offset_m, rel=1e-12, abs=0.0)
        assert bool(v["warnings"]) is warned


def test_the_resolution_is_the_smallest_change_of_the_measured_position_across_chunks():
    t, x_ref, y_ref = _line_run(1000)
    count = 2.5e-7
    position = np.round(x_ref * 2e-3 / count) * count  # 0.1 um per sample: steps of 0 or one count
    position[500:] -= 0.5 * count  # half a count, at a chunk's edge
    m = HealthMonitor(STEP_S, 1000, {"x": 10.0, "y": 10.0})
    m.add(t[:500], x_ref[:500], y_ref[:500], np.zeros(500), np.zeros(500), x=position[:500], y=np.zeros(500))
    m.add(t[500:], x_ref[500:], y_ref[500:], np.zeros(500), np.zeros(500), x=position[500:], y=np.zeros(500))
    v = m.verdict()
    steps = np.abs(np.diff(position))
    assert v["axes"]["x"]["position_resolution_m"] == pytest.approx(steps[steps > 1e-15].min(), rel=1e-9)
    assert v["axes"]["x"]["position_resolution_m"] == pytest.approx(0.5 * count, rel=1e-6)
    assert v["axes"]["y"]["position_resolution_m"] is None  # never moved


# -- the envelope's edges -------------------------------------------------------------------------------------------
def test_the_envelope_bins_from_the_first_sample_whenever_the_run_starts():
    t = 5.0 + np.arange(60) * 2.0 ** -10  # bins of 2^-5 s: 32 samples each
    a = np.arange(60, dtype=float)[::-1]
    envelope = _Envelope(bin_s=2.0 ** -5, max_bins=64)
    envelope.add(t, a)
    assert envelope.t0 == 5.0
    np.testing.assert_array_equal(envelope.peaks, [a[:32].max(), a[32:].max()])


@pytest.mark.parametrize("chunk", [1, 2, 9])
def test_one_sample_past_the_last_bin_merges_the_bins(chunk):
    """Nine samples, one per bin of 10 ms, at most 8 bins: the ninth makes the bins 20 ms wide, 5 of them."""
    t = np.arange(9) * 0.01
    a = np.array([5.0, 1.0, 2.0, 7.0, 3.0, 3.5, 0.5, 0.25, 4.0])
    envelope = _Envelope(bin_s=0.01, max_bins=8)
    for k in range(0, 9, chunk):
        envelope.add(t[k:k + chunk], a[k:k + chunk])
    assert envelope.bin_s == 0.02
    np.testing.assert_array_equal(envelope.peaks, [5.0, 7.0, 3.5, 0.5, 4.0])


def test_bins_merge_from_the_first_sample_of_a_late_run():
    t = 5.0 + np.arange(9) * 2.0 ** -6  # the test above, 5 s later
    a = np.array([5.0, 1.0, 2.0, 7.0, 3.0, 3.5, 0.5, 0.25, 4.0])
    envelope = _Envelope(bin_s=2.0 ** -6, max_bins=8)
    envelope.add(t[:8], a[:8])
    envelope.add(t[8:], a[8:])
    assert envelope.bin_s == 2.0 ** -5
    np.testing.assert_array_equal(envelope.peaks, [5.0, 7.0, 3.5, 0.5, 4.0])


def test_single_sample_chunks_give_the_envelope_of_the_whole():
    t = np.arange(50) * 2.0 ** -8
    a = np.random.default_rng(11).random(50)
    whole, single = _Envelope(bin_s=2.0 ** -6, max_bins=8), _Envelope(bin_s=2.0 ** -6, max_bins=8)
    whole.add(t, a)
    for k in range(50):
        single.add(t[k:k + 1], a[k:k + 1])
    np.testing.assert_array_equal(single.peaks, whole.peaks)
    assert single.bin_s == whole.bin_s and whole.peaks.size <= 8


@pytest.mark.parametrize("bins", [4, 5, 7])
def test_the_growth_of_a_few_bins(bins):
    """Four bins are enough (all of them are used); from five on the last, perhaps partial, is left out, and the
    window is at least four bins: the factor spans three bin widths."""
    width = 2.0 ** -5
    t = np.arange(32 * bins) * 2.0 ** -10
    envelope = _Envelope(bin_s=width)
    envelope.add(t, np.exp(2.0 * t))
    rate, factor, last = envelope.growth()
    used = bins if bins == 4 else bins - 1
    n = max(4, math.ceil(used / 3))
    assert rate == pytest.approx(2.0, rel=1e-9)
    assert factor == pytest.approx(math.exp(2.0 * width * (n - 1)), rel=1e-9)
    assert last == envelope.peaks[used - 1]


def test_the_growth_is_fitted_over_the_last_third_only():
    """Flat over the first two thirds of the bins, growing at 4/s over the last third: the rate is 4/s."""
    width = 2.0 ** -5
    t = np.arange(32 * 31) * 2.0 ** -10  # 31 bins: the last (30 full ones used) third starts at bin 20
    start = 20 * width
    a = np.where(t < start, 1.0, np.exp(4.0 * (t - start + 2.0 ** -10)))
    envelope = _Envelope(bin_s=width)
    envelope.add(t, a)
    assert envelope.growth()[0] == pytest.approx(4.0, rel=1e-9)


def test_a_reference_standing_still_leaves_the_error_growth_alone():
    t = np.arange(1200) * 2.0 ** -10
    error, still = _Envelope(bin_s=2.0 ** -5), _Envelope(bin_s=2.0 ** -5)
    error.add(t, 1e-5 * np.exp(3.0 * t))
    still.add(t, np.zeros(t.size))
    assert error.growth(still)[0] == pytest.approx(3.0, rel=1e-9)


# -- the monitor's edges --------------------------------------------------------------------------------------------
def test_the_spectrum_segment_is_two_seconds_within_16_samples_and_the_run():
    for step_s, total, segment in ((1e-3, 10, 16), (1e-3, 16, 16), (1e-3, 17, 17), (1e-3, 100, 100),
                                   (1e-3, 10 ** 6, 2000), (1e-6, 10 ** 7, 1 << 16), (0.5, 100, 16)):
        m = HealthMonitor(step_s, total, {"x": 10.0, "y": 10.0})
        assert m._error_spectrum["x"].segment == segment
        assert m._reference_spectrum["y"].segment == segment


def test_an_empty_run_has_a_verdict_without_figures():
    v = HealthMonitor(STEP_S, 1000, {"x": 10.0, "y": 10.0}).verdict()
    assert v["status"] == "healthy" and v["warnings"] == [] and v["start_offset_m"] is None
    assert v["error_growth_rate_1_s"] is None and v["axes"]["x"]["error_rms_m"] is None
    assert v["axes"]["x"]["saturation_fraction"] is None and v["axes"]["x"]["oscillation"] is None


def test_a_short_run_has_no_growth_rate():
    t, x_ref, y_ref = _line_run(50)  # 50 ms: fewer than four bins of 20 ms
    m = HealthMonitor(STEP_S, 50, {"x": 10.0, "y": 10.0})
    m.add(t, x_ref, y_ref, np.full(50, 1e-6), np.zeros(50))
    v = m.verdict()
    assert v["error_growth_rate_1_s"] is None
    assert v["axes"]["x"]["error_rms_m"] == pytest.approx(1e-6, rel=1e-12, abs=0.0)


def test_the_reference_speed_is_streamed_across_chunks():
    """The speed envelope holds the peak of |dr/dt| per bin, 0 at the first sample, whatever the chunks."""
    t = np.arange(400) * 2.0 ** -10
    x_ref = 0.02 * np.cos(3.0 * t ** 2) + 0.001
    y_ref = 0.01 * np.sin(2.0 * t) - 0.002
    speed = np.concatenate(([0.0], np.hypot(np.diff(x_ref), np.diff(y_ref)) / 2.0 ** -10))
    index = np.floor(t / 0.02).astype(int)
    expected = [speed[index == k].max() for k in range(index.max() + 1)]
    for chunk in (1, 7, 400):
        m = HealthMonitor(2.0 ** -10, 400, {"x": 10.0, "y": 10.0})
        for k in range(0, 400, chunk):
            m.add(t[k:k + chunk], x_ref[k:k + chunk], y_ref[k:k + chunk], np.zeros(len(t[k:k + chunk])),
                  np.zeros(len(t[k:k + chunk])))
        np.testing.assert_allclose(m._speed.peaks, expected, rtol=1e-12, atol=0.0)


def test_an_error_that_grows_with_the_reference_speed_is_no_divergence():
    """The reference speeds up at 5/s and the error grows with it (a lag): against the speed it does not grow;
    alone it would (a factor of 27 over the last third, to 30 % of the path)."""
    t = np.arange(2000) * STEP_S
    x_ref = 1e-6 * np.exp(5.0 * t)  # to 22 mm: the path's size stays the given 40 mm
    e = 0.3 * 0.04 * np.exp(5.0 * (t - t[-1]))
    m = HealthMonitor(STEP_S, t.size, {"x": 10.0, "y": 10.0}, path_size_m=0.04)
    m.add(t, x_ref, np.zeros(t.size), e, np.zeros(t.size))
    v = m.verdict()
    assert v["status"] == "healthy" and v["path_size_m"] == 0.04
    rate, factor, last = m._envelope.growth()  # the error alone
    assert rate == pytest.approx(5.0, rel=1e-3) and factor > 10.0 and last > 0.25 * 0.04


def test_a_saturated_run_that_diverges_reports_the_divergence_first():
    """Growth at 8/s, the X command at its limit throughout, the contour error beyond the path: the divergence by
    growth, then by the contour error, then the saturation; each reason once among the warnings."""
    t = np.arange(2000) * STEP_S
    size = 0.04
    e = 0.3 * size * np.exp(8.0 * (t - t[-1]))
    m = HealthMonitor(STEP_S, t.size, {"x": 10.0, "y": 10.0}, path_size_m=size)
    m.add(t, np.linspace(0.0, 0.01, t.size), np.zeros(t.size), e, np.zeros(t.size), u_x=np.full(t.size, -10.0),
          u_y=np.zeros(t.size), contour_error_m=1.5 * size * t / t[-1])
    v = m.verdict()
    rate, factor, last = m._envelope.growth(m._speed)
    assert v["status"] == "diverged"
    assert [r.split(" ")[1] for r in v["reasons"]] == ["tracking", "contour", "x"]
    assert v["reasons"][0] == (f"the tracking error grew by a factor of {factor:.3g} at {rate:.3g}/s until the end "
                               f"of the run, to {last * 1e3:.4g} mm: the loop diverged")
    assert sorted(v["warnings"]) == sorted(v["reasons"])


def test_the_oscillation_between_spectral_lines_and_its_warning():
    """A sine 0.4 lines above line 60 of the 2 s segment (30.2 Hz): the parabola through the log amplitudes puts it
    within a twentieth of a line; the warning states it in Hz and um."""
    t = np.arange(6000) * STEP_S
    amplitude = 20e-6
    e_x = 1e-4 * np.sin(2 * math.pi * 0.4 * t) + amplitude * np.sin(2 * math.pi * 30.2 * t)
    m = HealthMonitor(STEP_S, t.size, {"x": 10.0, "y": 10.0}, path_size_m=0.04)
    m.add(t, 0.02 * np.cos(2 * math.pi * 0.4 * t), 0.02 * np.sin(2 * math.pi * 0.4 * t), e_x, np.zeros(t.size))
    v = m.verdict()
    osc = v["axes"]["x"]["oscillation"]
    assert osc["frequency_resolution_Hz"] == pytest.approx(0.5, rel=1e-12)
    assert osc["frequency_Hz"] == pytest.approx(30.2, abs=0.025)
    assert (f"the x error oscillates at {osc['frequency_Hz']:.3g} Hz ({osc['amplitude_m'] * 1e6:.3g} um amplitude)"
            in v["warnings"][0])
    assert osc["amplitude_m"] == pytest.approx(amplitude, rel=0.2)


def test_the_resolution_floor_scales_with_the_path():
    """Changes below 1e-9 of the path's size are rounding: with a 0.5 m path, 5e-10 m is not a step, 1e-9 m is."""
    t, x_ref, y_ref = _line_run(4)
    m = HealthMonitor(STEP_S, 4, {"x": 10.0, "y": 10.0}, path_size_m=0.5)
    m.add(t, x_ref, y_ref, np.zeros(4), np.zeros(4), x=np.array([0.0, 5e-10, 5e-10, 1.5e-9]), y=np.zeros(4))
    assert m.verdict()["axes"]["x"]["position_resolution_m"] == pytest.approx(1e-9, rel=1e-6)


def test_the_resolution_across_single_sample_chunks_and_a_chunk_edge():
    """Steps of 3 um within the chunks and of 1 um across their edge: 1 um."""
    chunks = [np.array([0.0, 3.0, 6.0, 9.0]) * 1e-6, np.array([10.0, 13.0, 16.0]) * 1e-6]
    m = HealthMonitor(STEP_S, 7, {"x": 10.0, "y": 10.0})
    for k, position in enumerate(chunks):
        t = (np.arange(position.size) + 4 * k) * STEP_S
        m.add(t, t, t, np.zeros(position.size), np.zeros(position.size), x=position, y=position)
    assert m.verdict()["axes"]["x"]["position_resolution_m"] == pytest.approx(1e-6, rel=1e-9)
    single = HealthMonitor(STEP_S, 7, {"x": 10.0, "y": 10.0})
    for k, value in enumerate(np.concatenate(chunks)):
        one = np.array([k * STEP_S])
        single.add(one, one, one, np.zeros(1), np.zeros(1), x=np.array([value]), y=np.array([value]))
    assert single.verdict()["axes"]["x"]["position_resolution_m"] == pytest.approx(1e-6, rel=1e-9)

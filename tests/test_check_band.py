"""The golden band of `cosim check` and the limit checks, on synthetic signals (no FMU)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.studies.check import (Limit, SignalBand, band_limits, check_limits, compare_with_band, decimate,
                         metric_signal, read_timeseries, suggested_band, worst_point, write_golden)


def test_band_of_a_ramp_is_the_ramp_shifted_by_the_time_tolerance():
    # g(t) = a t: over [t - tau, t + tau] its extremes are a (t - tau) and a (t + tau)
    t = np.arange(0.0, 1.0001, 0.01)
    a, tau, tol = 0.05, 0.003, 2e-6
    lower, upper = band_limits(t, a * t, tau, tol)
    inner = slice(1, -1)  # at the ends the interpolant is held, not extrapolated
    np.testing.assert_allclose(lower[inner], a * (t[inner] - tau) - tol, rtol=0, atol=1e-15)
    np.testing.assert_allclose(upper[inner], a * (t[inner] + tau) + tol, rtol=0, atol=1e-15)


def test_band_takes_the_golden_samples_inside_the_time_window():
    # a spike at one golden sample widens the band of its neighbours within the time tolerance
    t = np.arange(0.0, 0.1001, 0.001)
    g = np.zeros_like(t)
    g[50] = 1.0
    lower, upper = band_limits(t, g, 0.002, 0.0)
    assert np.all(upper[48:53] == 1.0)
    assert upper[47] < 1e-9 and upper[53] < 1e-9  # (up to the rounding of the window's edge times)
    assert np.all(lower == 0.0)


def test_identical_signal_passes_with_zero_band():
    t_run = np.arange(0.0, 2.0005, 0.001)
    y_run = 0.02 * np.sin(2 * np.pi * t_run)
    columns = decimate({"time": t_run, "y": y_run}, 0.01)
    result = compare_with_band(t_run, y_run, columns["time"], columns["y"], SignalBand("y"))
    assert result.passed and result.outside == 0 and result.max_difference == 0.0
    assert result.samples == 201


def test_bump_is_reported_at_its_time_with_its_excess_over_the_band():
    t_run = np.arange(0.0, 2.0005, 0.001)
    golden = 1e-4 * np.cos(3 * t_run)
    run = golden + 10e-6 * np.exp(-(((t_run - 1.23) / 0.01) ** 2))  # 10 µm bump at t = 1.23 s
    ref = decimate({"time": t_run, "e": golden}, 0.01)
    band = SignalBand("contour_error", time_tolerance_s=0.0, abs_tolerance=2e-6)
    result = compare_with_band(t_run, run, ref["time"], ref["e"], band)
    assert not result.passed
    assert result.worst_time_s == pytest.approx(1.23, abs=1e-9)
    assert result.excess == pytest.approx(10e-6 - 2e-6, rel=1e-6)
    assert result.max_difference == pytest.approx(10e-6, rel=1e-6)
    assert "contour_error" in result.message and "t = 1.23 s" in result.message
    assert "8.000 µm outside the band" in result.message
    # the samples 10 ms either side see exp(-1) * 10 µm = 3.7 µm, also outside a 2 µm band
    assert result.outside == 3


def test_time_tolerance_absorbs_a_shifted_step_and_no_more():
    t = np.arange(0.0, 1.0005, 0.001)
    golden = np.where(t >= 0.5, 1e-3, 0.0)
    shifted = np.where(t >= 0.503, 1e-3, 0.0)  # the event comes 3 ms late
    late = compare_with_band(t, shifted, t, golden, SignalBand("x", time_tolerance_s=0.002, abs_tolerance=1e-6))
    assert not late.passed
    assert late.outside == 1  # only t = 0.502 s is more than 2 ms from the golden step
    assert late.worst_time_s == pytest.approx(0.502)
    ok = compare_with_band(t, shifted, t, golden, SignalBand("x", time_tolerance_s=0.003, abs_tolerance=1e-6))
    assert ok.passed


def test_relative_tolerance_is_a_fraction_of_the_golden_range():
    t = np.linspace(0.0, 1.0, 101)
    golden = 0.01 * t  # range 10 mm
    band = SignalBand("x", rel_tolerance=0.001, abs_tolerance=1e-6)  # 10 µm + 1 µm
    assert compare_with_band(t, golden + 10.9e-6, t, golden, band).passed
    result = compare_with_band(t, golden + 11.1e-6, t, golden, band)
    assert not result.passed and result.value_tolerance == pytest.approx(11e-6)


def test_a_run_shorter_than_the_golden_file_fails():
    t = np.arange(0.0, 1.0005, 0.01)
    result = compare_with_band(t[:51], np.zeros(51), t, np.zeros_like(t), SignalBand("x", abs_tolerance=1.0))
    assert not result.passed
    assert result.outside == 50
    assert "ended" in result.message


def test_golden_file_round_trip_in_cross_check_layout(tmp_path):
    t = np.round(np.arange(0.0, 0.5005, 0.001), 12)
    columns = {"time": t, "x": 0.02 * np.cos(t), "y": 0.02 * np.sin(t), "u_x": np.ones_like(t)}
    path = write_golden(tmp_path / "g_ref.csv", columns, ["x", "y"], 0.01)
    assert path.read_text().splitlines()[0] == '"time","x","y"'
    back = read_timeseries(path)
    assert list(back) == ["time", "x", "y"]
    np.testing.assert_allclose(back["time"], np.arange(0.0, 0.5005, 0.01), atol=1e-12)
    np.testing.assert_allclose(back["x"], 0.02 * np.cos(back["time"]), rtol=1e-8)


def test_limit_failure_names_the_metric_and_the_excess():
    summary = {"contour_error_mean_mm": 0.0153, "tracking_error_mean_mm": 0.0020, "error_samples": 2500}
    limits = [Limit("contour_error_mean_mm", max=0.0103), Limit("tracking_error_mean_mm", max=0.0030),
              Limit("error_samples", min=2600)]
    contour, tracking, samples = check_limits(summary, limits)
    assert not contour.passed and tracking.passed and not samples.passed
    assert contour.message.startswith("contour_error_mean = 15.300 µm exceeds its limit 10.300 µm by 5.000 µm")
    assert "below its minimum" in samples.message


def test_missing_or_unmeasured_metric_fails_with_a_hint():
    summary = {"contour_error_mean_mm": 0.01, "contour_error_max_mm": None}
    typo, nan = check_limits(summary, [Limit("contour_eror_mean_mm", max=1.0), Limit("contour_error_max_mm", max=1.0)])
    assert not typo.passed and "contour_error_mean_mm" in typo.message
    assert not nan.passed and math.isnan(nan.measured)


@pytest.mark.parametrize("metric, measured, spread, band", [
    ("contour_error_mean_mm", 0.01, 0.0, (0.00995, 0.01005)),            # 10 µm: ±0.5 %
    ("contour_error_mean_mm", 0.01, 1e-4, (0.0098, 0.0102)),              # twice the spread when wider
    ("contour_error_mean_mm", 1e-8, 0.0, (-9e-08, 1.1e-07)),              # the 0.1 nm floor of a length
    ("contour_error_iae_um_s", 0.0, 0.0, (-1e-4, 1e-4)),                  # in µm s
    ("servo_mismatch_ms", 12.0, 0.0, (11.94, 12.06)),                     # no length: 0.5 % only
    ("contour_error_mean_mm", 0.123456, 0.0, (0.122838, 0.124074)),       # outwards, to 1/100 of the decade
    ("feedback_squareness_um_per_m", -0.5, 0.0, (-0.5025, -0.4975)),
])
def test_band_rule(metric, measured, spread, band):
    low, high = suggested_band(metric, measured, spread)
    assert (low, high) == pytest.approx(band, rel=1e-9, abs=1e-15)
    assert low <= measured <= high
    if (high - low) / 2 < 0.0051 * abs(measured):  # the 0.5 % band: a 1 % change either way fails
        assert not low <= measured * 1.01 <= high and not low <= measured * 0.99 <= high


def test_metric_signals_and_worst_point():
    assert metric_signal("contour_error_mean_mm") == "contour_error"
    assert metric_signal("contour_error_estimate_max_um") == "contour_error_estimate"
    assert metric_signal("e_x_rms_mm") == "error_x"
    assert metric_signal("steps") is None
    t = np.arange(0.0, 1.0, 0.001)
    e = np.sin(7 * t) * 1e-5
    columns = {"time": t, "contour_error": e, "x": np.cos(t), "y": np.sin(t)}
    worst = worst_point(columns, "contour_error", (0.0, 0.3))  # |sin(7 t)| peaks at t = pi/14
    assert worst.time_s == pytest.approx(math.pi / 14, abs=1e-3)
    assert worst.x_m == pytest.approx(math.cos(worst.time_s))
    assert "at t = 0.224" in worst.describe()

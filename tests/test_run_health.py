"""metrics/health.py on synthetic runs whose saturation, growth and oscillation are known by construction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.metrics import health
from cosim.metrics.health import HealthMonitor

STEP_S = 1e-3
RADIUS_M = 0.02


def circle_run(duration_s: float = 6.0, f_circle_Hz: float = 0.4):
    """Time and the reference of a circle of 20 mm radius at ``f_circle_Hz`` revolutions per second."""
    t = np.arange(0.0, duration_s, STEP_S)
    phase = 2.0 * math.pi * f_circle_Hz * t
    return t, RADIUS_M * np.cos(phase), RADIUS_M * np.sin(phase)


def feed(monitor: HealthMonitor, t, x_ref, y_ref, e_x, e_y, chunk: int = 4096, **columns) -> None:
    """Stream the run in chunks, as the master does."""
    for k in range(0, t.size, chunk):
        part = slice(k, k + chunk)
        monitor.add(t[part], x_ref[part], y_ref[part], e_x[part], e_y[part],
                    **{name: None if value is None else value[part] for name, value in columns.items()})


def monitor_for(t, u_max=10.0) -> HealthMonitor:
    return HealthMonitor(STEP_S, t.size, {"x": u_max, "y": u_max}, path_size_m=2 * RADIUS_M)


def test_a_lag_error_that_follows_the_reference_is_healthy():
    t, x_ref, y_ref = circle_run()
    lag_s = 0.05  # e = reference - (reference delayed): a loop's lag, at the reference's own frequency
    start = np.clip(t / 0.2, 0.0, 1.0)  # the plant starts where the reference does
    e_x = start * (x_ref - RADIUS_M * np.cos(2 * math.pi * 0.4 * (t - lag_s)))
    e_y = start * (y_ref - RADIUS_M * np.sin(2 * math.pi * 0.4 * (t - lag_s)))
    m = monitor_for(t)
    feed(m, t, x_ref, y_ref, e_x, e_y)
    verdict = m.verdict()
    assert verdict["status"] == "healthy" and verdict["warnings"] == []
    assert verdict["axes"]["x"]["oscillation"] is None
    assert verdict["path_size_m"] == pytest.approx(2 * RADIUS_M)


@pytest.mark.parametrize("f0_Hz, amplitude_m", [(3.5, 50e-6), (29.0, 5e-6), (96.5, 20e-6)])
def test_an_oscillation_the_reference_lacks_is_found_at_its_frequency_and_amplitude(f0_Hz, amplitude_m):
    t, x_ref, y_ref = circle_run()
    e_x = 1e-4 * np.sin(2 * math.pi * 0.4 * t) + amplitude_m * np.sin(2 * math.pi * f0_Hz * t)
    e_y = 1e-4 * np.cos(2 * math.pi * 0.4 * t)
    m = monitor_for(t)
    feed(m, t, x_ref, y_ref, e_x, e_y)
    verdict = m.verdict()
    osc = verdict["axes"]["x"]["oscillation"]
    assert osc is not None and verdict["axes"]["y"]["oscillation"] is None
    assert osc["frequency_Hz"] == pytest.approx(f0_Hz, abs=0.05)
    assert osc["amplitude_m"] == pytest.approx(amplitude_m, rel=0.2)  # the window's scalloping: < 20 % off-line
    assert f"{osc['frequency_Hz']:.3g} Hz" in verdict["warnings"][0]
    assert verdict["status"] == "healthy"  # an oscillation is a warning, not a failed run


def test_a_decaying_transient_of_a_well_damped_loop_is_no_oscillation():
    t, x_ref, y_ref = circle_run()
    zeta, f0 = 0.35, 3.9  # the hump of a well-damped step response is wide
    w = 2 * math.pi * f0
    transient = 1e-4 * np.exp(-zeta * w * t) * np.sin(w * math.sqrt(1 - zeta ** 2) * t)
    m = monitor_for(t)
    feed(m, t, x_ref, y_ref, transient, np.zeros_like(t))
    assert m.verdict()["axes"]["x"]["oscillation"] is None


def test_a_lightly_damped_ringing_is_an_oscillation():
    t, x_ref, y_ref = circle_run()
    zeta, f0 = 0.005, 3.5
    w = 2 * math.pi * f0
    ringing = 1e-4 * np.exp(-zeta * w * t) * np.sin(w * math.sqrt(1 - zeta ** 2) * t)
    m = monitor_for(t)
    feed(m, t, x_ref, y_ref, ringing, np.zeros_like(t))
    osc = m.verdict()["axes"]["x"]["oscillation"]
    assert osc is not None and osc["frequency_Hz"] == pytest.approx(f0, abs=0.05)


def test_a_one_count_limit_cycle_is_quantisation_not_an_oscillation():
    t, x_ref, y_ref = circle_run()
    count = 1e-6
    position = np.round((x_ref + count * np.sign(np.sin(2 * math.pi * 98.0 * t))) / count) * count
    m = monitor_for(t)
    feed(m, t, x_ref, y_ref, x_ref - position, np.zeros_like(t), x=position, y=np.round(y_ref / count) * count)
    verdict = m.verdict()
    assert verdict["axes"]["x"]["position_resolution_m"] == pytest.approx(count, rel=1e-6)
    assert verdict["axes"]["x"]["oscillation"] is None


def test_the_saturation_fraction_counts_the_samples_at_the_limit():
    t, x_ref, y_ref = circle_run(duration_s=2.0)
    u_x = np.zeros_like(t)
    u_x[:300] = 10.0
    u_x[300:500] = -10.0
    u_x[500:520] = 9.0  # below the limit
    u_y = np.full_like(t, -10.0)
    m = monitor_for(t)
    feed(m, t, x_ref, y_ref, np.zeros_like(t), np.zeros_like(t), u_x=u_x, u_y=u_y)
    verdict = m.verdict()
    assert verdict["axes"]["x"]["saturation_fraction"] == pytest.approx(500 / t.size, abs=1e-15)
    assert verdict["axes"]["y"]["saturation_fraction"] == 1.0
    assert verdict["status"] == "saturated"
    assert any("the x command was at its limit (+-10 V) in 25.0% of the samples" in w for w in verdict["warnings"])


def test_an_unknown_command_limit_gives_no_saturation_figure():
    t, x_ref, y_ref = circle_run(duration_s=1.0)
    m = HealthMonitor(STEP_S, t.size, {"x": None, "y": None})
    feed(m, t, x_ref, y_ref, np.zeros_like(t), np.zeros_like(t), u_x=np.full_like(t, 10.0), u_y=np.zeros_like(t))
    assert m.verdict()["axes"]["x"]["saturation_fraction"] is None


@pytest.mark.parametrize("rate_1_s, status", [(3.0, "healthy"), (8.0, "diverged")])
def test_exponential_growth_is_measured_and_fast_growth_is_a_divergence(rate_1_s, status):
    """Over the last third of a 2 s run the error grows by exp(rate * 0.66 s): 7.4 (below the factor of 10 that
    makes a divergence) at 3/s, 200 at 8/s."""
    t, x_ref, y_ref = circle_run(duration_s=2.0)
    e_x = 0.3 * 2 * RADIUS_M * np.exp(rate_1_s * (t - t[-1]))  # ends beyond DIVERGED_GROWTH_FRACTION of the path
    m = monitor_for(t)
    feed(m, t, x_ref, y_ref, e_x, np.zeros_like(t))
    verdict = m.verdict()
    assert verdict["error_growth_rate_1_s"] == pytest.approx(rate_1_s, rel=0.02)
    assert verdict["status"] == status
    if status == "diverged":
        assert verdict["reasons"][0].startswith("the tracking error grew by a factor of")


def test_a_lag_that_ramps_with_the_feed_is_no_divergence():
    """A run stopped while the feed ramps up: the error grows as fast as the reference speed does."""
    t = np.arange(0.0, 0.3, STEP_S)
    s = 0.5 * 1.0 * np.clip(t - 0.2, 0.0, None) ** 2  # 1 m/s^2 from t = 0.2 s
    v = np.clip(t - 0.2, 0.0, None)
    m = HealthMonitor(STEP_S, t.size, {"x": 10.0, "y": 10.0}, path_size_m=0.04)
    feed(m, t, RADIUS_M - s, np.zeros_like(t), v / 20.0, np.zeros_like(t))  # lag v / Kv, Kv = 20 1/s
    assert m.verdict()["status"] == "healthy"


def test_an_offset_that_stays_when_the_motion_stops_is_no_divergence():
    t, x_ref, y_ref = circle_run(duration_s=3.0)
    hold = t > 2.0
    x_ref = np.where(hold, x_ref[np.argmax(hold)], x_ref)
    y_ref = np.where(hold, y_ref[np.argmax(hold)], y_ref)
    e = np.where(hold, 0.012, 0.012 * np.abs(np.sin(2 * math.pi * 0.4 * t)))
    m = monitor_for(t)
    feed(m, t, x_ref, y_ref, e, np.zeros_like(t))
    assert m.verdict()["status"] == "healthy"


def test_a_contour_error_beyond_the_path_size_is_a_divergence_and_a_large_one_a_warning():
    t, x_ref, y_ref = circle_run(duration_s=1.0)
    zeros = np.zeros_like(t)
    for peak_m, status, words in ((0.05, "diverged", "left any sane bound"), (0.01, "healthy", "25% of the path")):
        m = monitor_for(t)
        feed(m, t, x_ref, y_ref, zeros, zeros, contour_error_m=np.linspace(0.0, peak_m, t.size))
        verdict = m.verdict()
        assert verdict["status"] == status
        assert verdict["peak_contour_error_fraction"] == pytest.approx(peak_m / 0.04)
        assert words in verdict["warnings"][-1]


def test_a_start_away_from_the_reference_is_a_warning_with_the_hint():
    t, x_ref, y_ref = circle_run(duration_s=1.0)
    e_x = np.where(t < 0.5, x_ref, 0.0)  # the plant starts at (0, 0), the reference at (R, 0)
    m = monitor_for(t)
    feed(m, t, x_ref, y_ref, e_x, y_ref * (t < 0.5))
    verdict = m.verdict("; map x0 and y0")
    assert verdict["start_offset_m"] == pytest.approx(RADIUS_M)
    assert verdict["warnings"][0] == ("the plant started 20 mm away from the reference's start point (50% of the "
                                      "path's size); map x0 and y0")


def test_the_verdict_does_not_depend_on_the_chunking():
    t, x_ref, y_ref = circle_run()
    rng = np.random.default_rng(1)
    e_x = 1e-4 * np.sin(2 * math.pi * 7.0 * t) + 1e-6 * rng.standard_normal(t.size)
    e_y = 1e-3 * np.exp(0.5 * t) * 1e-2
    u = 10.0 * np.sign(np.sin(2 * math.pi * 1.3 * t)) * (rng.random(t.size) < 0.1)
    verdicts = []
    for chunk in (t.size, 4096, 1000, 333):
        m = monitor_for(t)
        feed(m, t, x_ref, y_ref, e_x, e_y, chunk=chunk, u_x=u, u_y=u)
        verdicts.append(m.verdict())
    for v in verdicts[1:]:
        assert v["warnings"] == verdicts[0]["warnings"]
        assert v["axes"]["x"]["saturation_fraction"] == verdicts[0]["axes"]["x"]["saturation_fraction"]
        assert v["axes"]["x"]["oscillation"]["frequency_Hz"] == pytest.approx(
            verdicts[0]["axes"]["x"]["oscillation"]["frequency_Hz"], abs=1e-9)
        assert v["error_growth_rate_1_s"] == pytest.approx(verdicts[0]["error_growth_rate_1_s"], rel=1e-9)


def test_a_long_run_keeps_bounded_state():
    m = HealthMonitor(STEP_S, 10_000_000, {"x": 10.0, "y": 10.0}, path_size_m=0.04)
    block = np.arange(0.0, 100.0, STEP_S)
    for k in range(5):  # 500 s of samples
        t = block + 100.0 * k
        m.add(t, np.cos(t), np.sin(t), 1e-5 * np.cos(t), 1e-5 * np.sin(t))
    assert len(m._envelope.peaks) <= health.ENVELOPE_BINS
    assert m._error_spectrum["x"].segment == round(health.SPECTRUM_SEGMENT_S / STEP_S)
    assert m._error_spectrum["x"]._buffer.size < m._error_spectrum["x"].segment
    assert m.verdict()["status"] == "healthy"


def test_the_median_of_the_oscillation_floor_is_numpys():
    from cosim.metrics.health import _median

    rng = np.random.default_rng(5)
    for size in [*range(1, 30), 511, 512]:
        values = rng.lognormal(size=size)
        assert _median(values) == float(np.median(values))
    assert np.isnan(_median(np.array([1.0, np.nan, 2.0])))

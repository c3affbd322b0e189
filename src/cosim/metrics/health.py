"""Run health: whether a closed-loop run's result is physically meaningful, from its streamed samples.

:class:`HealthMonitor` takes the run chunk by chunk (as :class:`cosim.metrics.statistics.ErrorStatistics`
does) and keeps only bounded state: counters, a fixed number of error-envelope bins and one spectrum segment
per signal. :meth:`HealthMonitor.verdict` then says, per axis, how often the command sat at its limit, how
large the error got against the size of the path, whether the error grew exponentially, and whether it holds
an oscillation that the reference does not have. The thresholds below are explained in docs/run-health.md.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

#: A sample is "at the command limit" when ``|u| >= SATURATION_LEVEL * u_max``.
SATURATION_LEVEL = 0.999
#: Fraction of the samples at the command limit from which a run gets a warning.
SATURATION_WARN_FRACTION = 0.02
#: Fraction of the samples at the command limit from which the loop is not in control (status ``saturated``).
SATURATED_FRACTION = 0.5
#: Peak exact contour error, as a fraction of the path size, from which a run gets a warning.
CONTOUR_WARN_FRACTION = 0.2
#: Peak exact contour error, as a fraction of the path size, from which the run left any sane bound
#: (status ``diverged``): the table is further from the path than the path is large.
DIVERGED_CONTOUR_FRACTION = 1.0
#: Distance of the plant's first sample from the reference's, as a fraction of the path size, from which
#: the run gets a warning (the plant did not start where the reference does).
START_OFFSET_FRACTION = 0.01
#: Smallest path size used for the fractions [m] (a reference that holds one point has size 0).
PATH_SIZE_FLOOR_M = 1e-3
#: Width of the first error-envelope bins [s]; bins are merged in pairs to keep at most ENVELOPE_BINS.
ENVELOPE_BIN_S = 0.02
ENVELOPE_BINS = 1024
#: The tracking error envelope's growth is fitted over this last fraction of the run.
GROWTH_WINDOW_FRACTION = 1.0 / 3.0
#: Exponential growth rate of the error envelope from which the error is said to grow [1/s].
GROWTH_RATE_1_S = 1.0
#: The reference speed is floored at this fraction of its peak when it normalises the error's growth.
SPEED_FLOOR_FRACTION = 0.01
#: Growth over the fit window, and final envelope as a fraction of the path size, from which a growing
#: error means divergence (status ``diverged``).
DIVERGED_GROWTH_FACTOR = 10.0
DIVERGED_GROWTH_FRACTION = 0.25
#: Length of one spectrum segment [s] (frequency resolution 1 / SPECTRUM_SEGMENT_S) and its most samples.
SPECTRUM_SEGMENT_S = 2.0
SPECTRUM_MAX_SAMPLES = 1 << 16
#: An oscillation: a spectral line of the error at least OSCILLATION_PROMINENCE times the median of the
#: error's spectrum, OSCILLATION_REFERENCE_RATIO times the reference's line at that frequency, and with an
#: amplitude of at least OSCILLATION_RMS_FRACTION of the error's RMS.
OSCILLATION_PROMINENCE = 20.0
OSCILLATION_REFERENCE_RATIO = 10.0
OSCILLATION_RMS_FRACTION = 0.05
#: ... and at least this many steps of the position measurement's resolution (seen in the data as its smallest
#: change): a limit cycle of one or two encoder counts is quantisation, not a resonance.
OSCILLATION_MIN_COUNTS = 2.0
#: Changes of the measured position smaller than this fraction of the path size are rounding, not resolution.
RESOLUTION_FLOOR_FRACTION = 1e-9
#: ... and at least OSCILLATION_SHARPNESS times the spectrum at OSCILLATION_FLANK of its frequency (at least
#: OSCILLATION_FLANK_LINES lines, beyond the window's main lobe) on one side at least (the other may hold the
#: motion's own low frequencies), and a local maximum: a narrow line is a lightly damped or sustained
#: oscillation, a wide hump the transient of a well-damped loop.
OSCILLATION_SHARPNESS = 4.0
OSCILLATION_FLANK = 0.25
OSCILLATION_FLANK_LINES = 5
#: Lowest frequency looked at, in frequency bins (the lowest bins hold the run's trend).
OSCILLATION_FIRST_BIN = 3

AXES = ("x", "y")


class _Envelope:
    """Peak ``|e|`` per time bin, bins doubled in width (merged in pairs) whenever there are too many."""

    def __init__(self, bin_s: float = ENVELOPE_BIN_S, max_bins: int = ENVELOPE_BINS) -> None:
        self.bin_s = bin_s
        self.max_bins = max_bins
        self._peaks = np.zeros(0)
        self.t0: float | None = None

    @property
    def peaks(self) -> np.ndarray:
        return self._peaks

    def add(self, t: np.ndarray, a: np.ndarray) -> None:
        if t.size == 0:
            return
        if self.t0 is None:
            self.t0 = float(t[0])
        index = np.floor((t - self.t0) / self.bin_s).astype(np.int64)
        while index[-1] >= self.max_bins:  # merge in pairs: twice the width, half the bins
            pairs = np.zeros(2 * ((self._peaks.size + 1) // 2))
            pairs[:self._peaks.size] = self._peaks
            self._peaks = pairs.reshape(-1, 2).max(axis=1)
            self.bin_s *= 2.0
            index = np.floor((t - self.t0) / self.bin_s).astype(np.int64)
        need = int(index[-1]) + 1
        if need > self._peaks.size:
            self._peaks = np.concatenate((self._peaks, np.zeros(need - self._peaks.size)))
        a = np.where(np.isfinite(a), a, 0.0)  # a non-finite sample ends the run; it says nothing of the growth
        starts = np.flatnonzero(np.diff(index, prepend=index[0] - 1))  # times are in order: one run per bin
        np.maximum.at(self._peaks, index[starts], np.maximum.reduceat(a, starts))

    def growth(self, speed: "_Envelope | None" = None) -> tuple[float, float, float]:
        """(growth rate [1/s], growth factor over the fit window, last bin's peak) of the error envelope fitted
        over the last :data:`GROWTH_WINDOW_FRACTION` of the bins; NaN with fewer than four bins.

        With ``speed`` (the reference speed's envelope, binned alike) the error must also grow against the
        reference speed (plus :data:`SPEED_FLOOR_FRACTION` of its peak): an error that grows only as fast as
        the motion (a loop's lag while the feed ramps up) is no divergence, nor one that stays while the
        motion stops (a steady offset); the slower of the two rates is returned.
        """
        peaks = self._peaks[:-1] if self._peaks.size > 4 else self._peaks  # the last bin may be partial
        if len(peaks) < 4:
            return math.nan, math.nan, float(peaks[-1]) if len(peaks) else math.nan
        n = max(4, int(math.ceil(len(peaks) * GROWTH_WINDOW_FRACTION)))
        rate = self._rate(peaks[-n:])
        if speed is not None:
            v = np.zeros(len(peaks))
            known = speed.peaks[:len(peaks)]
            v[:known.size] = known
            if v.max() > 0.0:  # the slower of the two growths: both must grow
                rate = min(rate, self._rate((peaks / (v + SPEED_FLOOR_FRACTION * v.max()))[-n:]))
        return rate, math.exp(rate * self.bin_s * (n - 1)), float(peaks[-1])

    def _rate(self, window: np.ndarray) -> float:
        """Least-squares slope of ``log(window)`` against the bins' times [1/s]."""
        floor = max(float(np.max(window)) * 1e-9, 1e-300)
        t = (np.arange(window.size) + 0.5) * self.bin_s
        return float(np.polyfit(t, np.log(np.maximum(window, floor)), 1)[0])


def _window(n: int) -> np.ndarray:
    """The 4-term Blackman-Harris window of ``n`` samples: its side lobes (below -92 dB) keep a reference of
    20 mm at 0.4 Hz from leaking more than a fraction of a micrometre into the lines a few hertz away."""
    phase = 2.0 * math.pi * np.arange(n) / max(n - 1, 1)
    return 0.35875 - 0.48829 * np.cos(phase) + 0.14128 * np.cos(2 * phase) - 0.01168 * np.cos(3 * phase)


class _Spectrum:
    """Averaged power spectrum (Welch: windowed segments, half overlapping) of one streamed signal."""

    def __init__(self, segment: int) -> None:
        self.segment = segment
        self.window = _window(segment)
        self.power = np.zeros(segment // 2 + 1)
        self.segments = 0
        self._buffer = np.empty(0)

    def add(self, values: np.ndarray) -> None:
        self._buffer = np.concatenate((self._buffer, values))
        hop = self.segment // 2
        while self._buffer.size >= self.segment:
            self._accumulate(self._buffer[:self.segment], self.window)
            self._buffer = self._buffer[hop:]

    def _accumulate(self, values: np.ndarray, window: np.ndarray) -> None:
        spectrum = np.fft.rfft((values - values.mean()) * window, n=self.segment)
        self.power += np.abs(spectrum) ** 2 / (np.sum(window) / 2.0) ** 2
        self.segments += 1

    def amplitude(self) -> np.ndarray:
        """Amplitude of a sine at each frequency line [unit of the signal]; a run shorter than one segment is
        taken as one zero-padded segment."""
        if self.segments == 0 and self._buffer.size >= 16:
            self._accumulate(self._buffer, _window(self._buffer.size))
        return np.sqrt(self.power / max(self.segments, 1))


def _peak_offset(amplitude: np.ndarray, k: int) -> float:
    """Where the peak at line ``k`` lies between the lines, from a parabola through the log amplitudes of
    ``k - 1, k, k + 1`` (-0.5 to 0.5 lines)."""
    if not 0 < k < amplitude.size - 1 or np.any(amplitude[k - 1:k + 2] <= 0.0):
        return 0.0
    a, b, c = np.log(amplitude[k - 1:k + 2])
    curvature = a - 2.0 * b + c
    return float(np.clip(0.5 * (a - c) / curvature, -0.5, 0.5)) if curvature < 0.0 else 0.0


def _local_maxima(amplitude: np.ndarray) -> np.ndarray:
    """Whether each line is at least as high as its two neighbours."""
    padded = np.concatenate(([-np.inf], amplitude, [-np.inf]))
    return (amplitude >= padded[:-2]) & (amplitude >= padded[2:])


def _flanks(amplitude: np.ndarray) -> np.ndarray:
    """The smaller of the spectrum's values at ``k * (1 -+ OSCILLATION_FLANK)`` (at least
    :data:`OSCILLATION_FLANK_LINES` away) for
    every line ``k`` (beyond the ends: the end value)."""
    k = np.arange(amplitude.size)
    offset = np.maximum(OSCILLATION_FLANK_LINES, np.round(OSCILLATION_FLANK * k)).astype(int)
    below = amplitude[np.clip(k - offset, 0, amplitude.size - 1)]
    above = amplitude[np.clip(k + offset, 0, amplitude.size - 1)]
    return np.minimum(below, above)


@dataclasses.dataclass
class _AxisState:
    at_limit: int = 0
    samples: int = 0
    sum_sq: float = 0.0
    peak_abs_m: float = 0.0
    resolution_m: float = math.inf  # smallest change of the measured position seen
    last_position_m: float | None = None


class HealthMonitor:
    """Streams a closed-loop run and judges its result.

    Parameters
    ----------
    step_s : float
        Time between samples [s] (sets the spectrum's segment length).
    total_samples : int
        Samples the run will have (a shorter run gets a shorter segment).
    u_max : dict
        Command limit per axis [V] (``{"x": 10.0, "y": 10.0}``); an axis without one (``None``) gets no
        saturation figure.
    path_size_m : float or None
        The size of the whole path [m] (the larger side of its bounding box); ``None``: the extent of the
        reference streamed (a run that ends early then sees only the part it ran).
    """

    def __init__(self, step_s: float, total_samples: int, u_max: dict[str, float | None],
                 path_size_m: float | None = None) -> None:
        self.step_s = float(step_s)
        self.u_max = dict(u_max)
        self.given_path_size_m = path_size_m
        self._speed = _Envelope()
        self._last_ref: tuple[float, float] | None = None
        segment = int(min(SPECTRUM_MAX_SAMPLES, max(16, min(total_samples, round(SPECTRUM_SEGMENT_S / step_s)))))
        self._axes = {a: _AxisState() for a in AXES}
        self._envelope = _Envelope()  # of the tracking error |(e_x, e_y)|: an axis's error crosses zero
        self._error_spectrum = {a: _Spectrum(segment) for a in AXES}
        self._reference_spectrum = {a: _Spectrum(segment) for a in AXES}
        self._ref_min = np.full(2, np.inf)
        self._ref_max = np.full(2, -np.inf)
        self.peak_contour_error_m = 0.0
        self.peak_tracking_error_m = 0.0
        #: Distance of the plant's first sample (after its initialisation) from the reference's [m].
        self.start_offset_m: float | None = None

    def add(self, t_s, x_ref, y_ref, e_x, e_y, u_x=None, u_y=None, contour_error_m=None, x=None, y=None) -> None:
        """One chunk of samples (1-D arrays of equal length, SI units).

        Parameters
        ----------
        t_s : array_like
            Time [s].
        x_ref, y_ref : array_like
            Reference position [m].
        e_x, e_y : array_like
            Axis errors, reference minus actual [m].
        u_x, u_y : array_like or None
            Commands [V].
        contour_error_m : array_like or None
            Exact contour error [m].
        x, y : array_like or None
            Measured position [m] (its smallest change is the resolution that an oscillation must exceed).
        """
        t = np.asarray(t_s, dtype=float).ravel()
        refs = (np.asarray(x_ref, dtype=float).ravel(), np.asarray(y_ref, dtype=float).ravel())
        errors = (np.asarray(e_x, dtype=float).ravel(), np.asarray(e_y, dtype=float).ravel())
        commands = (u_x, u_y)
        positions = (x, y)
        for k, axis in enumerate(AXES):
            ref, err = refs[k], errors[k]
            state = self._axes[axis]
            if positions[k] is not None:
                self._track_resolution(state, np.asarray(positions[k], dtype=float).ravel())
            state.samples += err.size
            state.sum_sq += float(np.dot(err, err))
            if err.size:
                state.peak_abs_m = max(state.peak_abs_m, float(np.max(np.abs(err))))
                self._ref_min[k] = min(self._ref_min[k], float(np.min(ref)))
                self._ref_max[k] = max(self._ref_max[k], float(np.max(ref)))
            limit = self.u_max.get(axis)
            if commands[k] is not None and limit:
                u = np.asarray(commands[k], dtype=float).ravel()
                state.at_limit += int(np.count_nonzero(np.abs(u) >= SATURATION_LEVEL * limit))
            self._error_spectrum[axis].add(err)
            self._reference_spectrum[axis].add(ref)
        if t.size:
            before = self._last_ref or (float(refs[0][0]), float(refs[1][0]))  # speed 0 at the first sample
            xr = np.concatenate(([before[0]], refs[0]))
            yr = np.concatenate(([before[1]], refs[1]))
            self._speed.add(t, np.hypot(np.diff(xr), np.diff(yr)) / self.step_s)  # binned as the errors are
            self._last_ref = (float(refs[0][-1]), float(refs[1][-1]))
        if t.size and self.start_offset_m is None:
            self.start_offset_m = float(math.hypot(errors[0][0], errors[1][0]))
        tracking = np.hypot(*errors)
        self._envelope.add(t, tracking)
        if t.size:
            self.peak_tracking_error_m = max(self.peak_tracking_error_m, float(np.max(tracking)))
            if contour_error_m is not None:
                ce = np.asarray(contour_error_m, dtype=float).ravel()
                ce = ce[np.isfinite(ce)]
                if ce.size:
                    self.peak_contour_error_m = max(self.peak_contour_error_m, float(np.max(np.abs(ce))))

    def _track_resolution(self, state: _AxisState, position: np.ndarray) -> None:
        if position.size == 0:
            return
        if state.last_position_m is not None:
            position = np.concatenate(([state.last_position_m], position))
        state.last_position_m = float(position[-1])
        steps = np.abs(np.diff(position))
        steps = steps[np.isfinite(steps) & (steps > RESOLUTION_FLOOR_FRACTION * self.path_size_m)]
        if steps.size:
            state.resolution_m = min(state.resolution_m, float(np.min(steps)))

    @property
    def path_size_m(self) -> float:
        """The larger side of the reference's bounding box [m] (at least :data:`PATH_SIZE_FLOOR_M`)."""
        extent = self._ref_max - self._ref_min
        size = float(np.max(extent)) if np.all(np.isfinite(extent)) else 0.0
        return max(size, self.given_path_size_m or 0.0, PATH_SIZE_FLOOR_M)

    def _oscillation(self, axis: str) -> dict[str, float] | None:
        """The strongest spectral line of the error that the reference lacks, if it stands out."""
        error = self._error_spectrum[axis].amplitude()
        reference = self._reference_spectrum[axis].amplitude()
        state = self._axes[axis]
        rms = math.sqrt(state.sum_sq / state.samples) if state.samples else 0.0
        band = slice(OSCILLATION_FIRST_BIN, error.size)
        e, r = error[band], reference[band]
        if e.size < 4 or rms == 0.0:
            return None
        floor = _median(e)
        counts = OSCILLATION_MIN_COUNTS * (state.resolution_m if math.isfinite(state.resolution_m) else 0.0)
        candidate = ((e >= OSCILLATION_PROMINENCE * floor) & (e >= OSCILLATION_REFERENCE_RATIO * r)
                     & (e >= OSCILLATION_RMS_FRACTION * rms) & (e >= counts)
                     & (e >= OSCILLATION_SHARPNESS * _flanks(error)[band]) & _local_maxima(error)[band])
        if not candidate.any():
            return None
        k = int(np.argmax(np.where(candidate, e, 0.0)))
        segment = self._error_spectrum[axis].segment
        line = k + OSCILLATION_FIRST_BIN + _peak_offset(error, k + OSCILLATION_FIRST_BIN)
        return {"frequency_Hz": line / (segment * self.step_s),
                "amplitude_m": float(e[k]), "reference_amplitude_m": float(r[k]),
                "frequency_resolution_Hz": 1.0 / (segment * self.step_s)}

    def verdict(self, start_hint: str = "") -> dict[str, Any]:
        """The run's health, keyed for ``summary.json``.

        ``status`` (``healthy``, ``saturated`` or ``diverged``), ``warnings`` (one sentence each), ``reasons``
        (those of them that set the status), the path size, the start offset, the peak errors and the tracking
        error's growth rate, and per axis the fraction of samples at the command limit, the error's RMS and
        peak, the position resolution seen and any oscillation (``frequency_Hz``, ``amplitude_m``). See
        docs/run-health.md.

        ``start_hint`` ends the warning of a plant that started away from the reference (how to fix it).
        """
        size = self.path_size_m
        warnings: list[str] = []
        reasons: list[str] = []  # the warnings that set the status
        status = "healthy"
        axes: dict[str, Any] = {}
        contour_fraction = self.peak_contour_error_m / size
        offset = self.start_offset_m
        if offset is not None and offset >= START_OFFSET_FRACTION * size:
            warnings.append(f"the plant started {offset * 1e3:.4g} mm away from the reference's start point "
                            f"({offset / size:.0%} of the path's size){start_hint}")
        for axis in AXES:
            state = self._axes[axis]
            limit = self.u_max.get(axis)
            fraction = state.at_limit / state.samples if (limit and state.samples) else None
            oscillation = self._oscillation(axis)
            axes[axis] = {
                "command_limit_V": limit, "saturation_fraction": fraction,
                "error_rms_m": math.sqrt(state.sum_sq / state.samples) if state.samples else None,
                "error_peak_m": state.peak_abs_m,
                "position_resolution_m": state.resolution_m if math.isfinite(state.resolution_m) else None,
                "oscillation": oscillation,
            }
            if fraction is not None and fraction >= SATURATED_FRACTION:
                status = "diverged" if status == "diverged" else "saturated"
                reasons.append(f"the {axis} command was at its limit (+-{limit:g} V) in {fraction:.0%} of the "
                               "samples: the loop was not in control of the axis")
                warnings.append(reasons[-1])
            elif fraction is not None and fraction >= SATURATION_WARN_FRACTION:
                warnings.append(f"the {axis} command was at its limit (+-{limit:g} V) in {fraction:.1%} of the "
                                "samples: the axis ran open loop there")
            if oscillation is not None:
                warnings.append(f"the {axis} error oscillates at {oscillation['frequency_Hz']:.3g} Hz "
                                f"({oscillation['amplitude_m'] * 1e6:.3g} um amplitude), a frequency the reference "
                                "does not have: a lightly damped resonance or a limit cycle (e.g. friction hunting)")
        rate, factor, last = self._envelope.growth(self._speed)
        if (math.isfinite(rate) and rate >= GROWTH_RATE_1_S and factor >= DIVERGED_GROWTH_FACTOR
                and last >= DIVERGED_GROWTH_FRACTION * size):
            status = "diverged"
            reasons.insert(0, f"the tracking error grew by a factor of {factor:.3g} at {rate:.3g}/s until the end "
                              f"of the run, to {last * 1e3:.4g} mm: the loop diverged")
            warnings.append(reasons[0])
        if contour_fraction >= DIVERGED_CONTOUR_FRACTION:
            status = "diverged"
            reasons.append(f"the contour error reached {self.peak_contour_error_m * 1e3:.4g} mm, more than the "
                           f"path's size ({size * 1e3:.4g} mm): the run left any sane bound")
            warnings.append(reasons[-1])
        elif contour_fraction >= CONTOUR_WARN_FRACTION:
            warnings.append(f"the contour error reached {self.peak_contour_error_m * 1e3:.4g} mm, "
                            f"{contour_fraction:.0%} of the path's size ({size * 1e3:.4g} mm)")
        if status == "diverged":  # a diverged loop also saturates: the divergence is the finding
            reasons.sort(key=lambda r: "command was at its limit" in r)
        return {"status": status, "warnings": warnings, "reasons": reasons, "path_size_m": size,
                "start_offset_m": offset,
                "peak_contour_error_m": self.peak_contour_error_m,
                "peak_contour_error_fraction": contour_fraction,
                "peak_tracking_error_m": self.peak_tracking_error_m,
                "peak_tracking_error_fraction": self.peak_tracking_error_m / size,
                "error_growth_rate_1_s": rate if math.isfinite(rate) else None,
                "axes": axes}


def _median(values: np.ndarray) -> float:
    """``np.median`` of finite values by partition (``np.median`` imports ``numpy.ma``, a run's only use of it)."""
    if values.size == 0 or not np.isfinite(values).all():
        return float(np.median(values))
    lower, upper = (values.size - 1) // 2, values.size // 2
    part = np.partition(values, (lower, upper))
    return float((part[lower] + part[upper]) / 2)

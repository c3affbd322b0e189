"""Pictures of a failed case: the worst window of a metric, the run against its golden band."""

from __future__ import annotations

import dataclasses
import math
import textwrap
from pathlib import Path

import numpy as np

from cosim.studies.check.cases import SignalBand
from cosim.studies.check.golden import BandResult, band_limits
from cosim.studies.check.limits import LimitResult
from cosim.studies.check.units import is_length, metric_label, metric_unit
from cosim.studies.check.worst import WorstPoint

#: Half-width of the worst-window plot [s].
WORST_WINDOW_HALF_S = 0.1


#: Statistics whose limit can be drawn on the error-over-time panel (lengths, in µm).
_DRAWN_STATISTICS = ("max", "mean", "rms")


@dataclasses.dataclass(frozen=True)
class LimitLine:
    """A limit of a case drawn on the worst-window plot, with the run's value of the same statistic [µm].

    Attributes
    ----------
    statistic : str
        ``max``, ``mean`` or ``rms`` of the error signal over the motion.
    limit_um, measured_um : float
        The bound and the run's value [µm]; ``measured_um`` is NaN when it was not measured.
    is_minimum : bool
        The bound is a minimum (the value must not fall below it).
    failed : bool
    """

    statistic: str
    limit_um: float
    measured_um: float
    is_minimum: bool
    failed: bool

    @classmethod
    def of(cls, check: LimitResult) -> "LimitLine | None":
        """The line of a length limit on a max, mean or RMS error; None for other metrics."""
        scale, unit = metric_unit(check.metric)
        statistic = next((s for s in _DRAWN_STATISTICS if f"_{s}_" in check.metric + "_"), None)
        bound = check.limit.max if check.limit.max is not None else check.limit.min
        if unit != "µm" or statistic is None or bound is None:
            return None
        return cls(statistic, bound * scale, check.measured * scale, check.limit.max is None, not check.passed)

    def label(self) -> str:
        kind = "minimum" if self.is_minimum else "limit"
        measured = f"{self.measured_um:.3f} µm" if math.isfinite(self.measured_um) else "not measured"
        return (f"{self.statistic} {kind} {self.limit_um:.3f} µm: {'FAILED' if self.failed else 'passed'} "
                f"({self.statistic} over the motion {measured})")


def display_message(check: LimitResult) -> str:
    """The check's message with the metric named as its value is shown (:func:`metric_label`)."""
    return check.message.replace(check.metric, metric_label(check.metric), 1)


def _figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def plot_worst_window(columns: dict[str, np.ndarray], worst: WorstPoint, path: Path, title: str,
                      limits: list[LimitLine] = (), half_width_s: float = WORST_WINDOW_HALF_S) -> Path:
    """Save the path near the worst point and the error over ``worst.time_s ± half_width_s`` as PNG.

    Every limit of ``limits`` is drawn on the error panel, a failed one in red, with the run's value
    of its statistic (a mean or RMS limit is a bound on the whole motion, not on each sample).
    """
    t = columns["time"]
    near = (t >= worst.time_s - half_width_s) & (t <= worst.time_s + half_width_s)
    figure = _figure(10, 4.4)
    ax_path, ax_error = figure.subplots(1, 2)
    to_mm = 1e3
    ax_path.plot(columns["x_ref"] * to_mm, columns["y_ref"] * to_mm, color="0.75", lw=3, label="reference path")
    ax_path.plot(columns["x_ref"][near] * to_mm, columns["y_ref"][near] * to_mm, "k--", lw=1,
                 label="reference, same times")
    ax_path.plot(columns["x"][near] * to_mm, columns["y"][near] * to_mm, "C0", lw=1.2, label="actual")
    ax_path.plot([worst.x_m * to_mm], [worst.y_m * to_mm], "rx", ms=9, label=f"worst, t = {worst.time_s:.3f} s")
    shown_x = np.concatenate((columns["x_ref"][near], columns["x"][near])) * to_mm
    shown_y = np.concatenate((columns["y_ref"][near], columns["y"][near])) * to_mm
    pad = 0.1 * max(np.ptp(shown_x), np.ptp(shown_y), 1e-3)
    ax_path.set_xlim(shown_x.min() - pad, shown_x.max() + pad)
    ax_path.set_ylim(shown_y.min() - pad, shown_y.max() + pad)
    ax_path.set(xlabel="x [mm]", ylabel="y [mm]", title="path near the worst point")
    ax_path.set_aspect("equal", adjustable="box")
    ax_path.legend(fontsize=7)
    error_um = np.abs(columns[worst.signal][near]) * 1e6
    ax_error.plot(t[near], error_um, "C1", lw=1.2, label=f"|{worst.signal}| [µm]")
    styles = {"max": "-", "mean": "--", "rms": "-."}
    for line in limits:
        colour = "r" if line.failed else "g"
        ax_error.axhline(line.limit_um, color=colour, lw=1.2, ls=styles[line.statistic], label=line.label())
        if line.statistic != "max" and math.isfinite(line.measured_um):
            ax_error.axhline(line.measured_um, color=colour, lw=0.8, ls=":",
                             label=f"{line.statistic} of the run {line.measured_um:.3f} µm")
    ax_error.axvline(worst.time_s, color="r", lw=0.8)
    ax_error.set(xlabel="time [s]", ylabel=f"|{worst.signal}| [µm]",
                 title=f"{worst.signal} around t = {worst.time_s:.3f} s")
    ax_error.set_ylim(bottom=0.0)
    ax_error.legend(fontsize=7)
    ax_error.grid(alpha=0.3)
    figure.suptitle(textwrap.fill(title, 110), fontsize=9)
    figure.savefig(path, dpi=100)
    return path


def plot_golden_mismatch(t_s: np.ndarray, y: np.ndarray, t_ref_s: np.ndarray, y_ref: np.ndarray,
                         band: SignalBand, result: BandResult, path: Path, title: str,
                         half_width_s: float = WORST_WINDOW_HALF_S) -> Path:
    """Save the run's signal against the golden band around the worst time as PNG."""
    lower, upper = band_limits(t_ref_s, y_ref, band.time_tolerance_s, result.value_tolerance)
    scale, unit = (1e6, "µm") if is_length(band.signal) else (1.0, "")
    t0 = result.worst_time_s
    near_ref = (t_ref_s >= t0 - half_width_s) & (t_ref_s <= t0 + half_width_s)
    near = (t_s >= t0 - half_width_s) & (t_s <= t0 + half_width_s)
    figure = _figure(8, 4)
    ax = figure.subplots()
    ax.fill_between(t_ref_s[near_ref], lower[near_ref] * scale, upper[near_ref] * scale, color="0.85", label="band")
    ax.plot(t_ref_s[near_ref], y_ref[near_ref] * scale, "k.--", lw=0.8, ms=3, label="golden")
    ax.plot(t_s[near], y[near] * scale, "C0", lw=1.2, label="run")
    ax.axvline(t0, color="r", lw=0.8, label=f"worst, t = {t0:.3f} s")
    ax.set(xlabel="time [s]", ylabel=f"{band.signal} [{unit}]" if unit else band.signal, title=title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    figure.savefig(path, dpi=100)
    return path

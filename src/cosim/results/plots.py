"""Result plots (matplotlib, Agg): the path against the reference and the errors over time.

These are the paper's figure kinds (Figs. 4-9): the path of the table against the reference at
true scale beside the deviation from it at a scale where microns show (for a closed path a polar
plot of the signed contour error about the path's centre, as ballbar software draws it), the
tracking error over time, and the contour error over time, in mm or µm chosen by magnitude. Runs
whose errors are 20 times smaller than the others' get panels of their own. :func:`plot_run` draws one run, :func:`plot_comparison` several
runs in the same axes (e.g. ``ccc`` against ``ccc_dob``).

Inputs are a run's ``timeseries.csv`` (docs/reference.md: first column ``time``, then at least
``x_ref, y_ref, x, y, u_x, u_y, tracking_error, contour_error`` in m and V), the directory
holding it, or a mapping of arrays with those names. Only the needed columns are read, and long
runs are decimated for drawing (keeping every peak of the error curves).
"""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from cosim.errors import ConfigError  # noqa: E402

#: Columns the plots use; ``contour_error_estimate`` is drawn when present.
PLOT_COLUMNS = ("time", "x_ref", "y_ref", "x", "y", "tracking_error", "contour_error",
                "contour_error_estimate")
_REQUIRED = ("time", "x_ref", "y_ref", "x", "y")
#: At most this many points per drawn curve.
MAX_PLOT_POINTS = 20_000
#: Time bins a long run is thinned to before its figures are computed: about two per pixel column of the widest
#: panel (8 in at 120 dpi), each keeping the rows of its error extremes.
PLOT_BINS = 2048

RunSource = str | Path | Mapping[str, np.ndarray]


# -- reading ---------------------------------------------------------------------------------------
def read_timeseries(source: RunSource, columns: Sequence[str] = PLOT_COLUMNS
                    ) -> dict[str, np.ndarray]:
    """The named columns of a run (those present), as float arrays.

    Parameters
    ----------
    source : str, Path or mapping
        ``timeseries.csv``, the run directory holding it, or a mapping of arrays.
    columns : sequence of str
        Columns wanted; missing ones are left out (``time, x_ref, y_ref, x, y`` are required).

    Raises
    ------
    cosim.errors.ConfigError
        The file is missing or lacks a required column.
    """
    if isinstance(source, Mapping):
        data = {k: np.asarray(source[k], dtype=float) for k in columns if k in source}
    else:
        file = Path(source)
        if file.is_dir():
            file = file / "timeseries.csv"
        if not file.is_file():
            raise ConfigError(f"no time series at {str(file)!r}")
        with file.open() as f:
            header = [h.strip().strip("\"") for h in f.readline().split(",")]
        wanted = [c for c in columns if c in header]
        if not wanted:
            raise ConfigError(f"{file}: none of the columns {', '.join(columns)} in its header")
        index = [header.index(c) for c in wanted]
        table = np.loadtxt(file, delimiter=",", skiprows=1, usecols=index, ndmin=2)
        data = {c: table[:, i] for i, c in enumerate(wanted)}
    missing = [c for c in _REQUIRED if c not in data]
    if missing:
        raise ConfigError(f"run data lacks the column(s) {', '.join(missing)}")
    return data


# -- helpers ---------------------------------------------------------------------------------------
def error_unit(max_abs_m: float) -> tuple[float, str]:
    """Scale factor from m and the unit label for errors of this size: µm below 0.1 mm."""
    if math.isfinite(max_abs_m) and max_abs_m < 1e-4:
        return 1e6, "µm"
    return 1e3, "mm"


def envelope_decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_PLOT_POINTS
                      ) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_points`` points of ``y(t)`` keeping each bin's minimum and maximum."""
    n = t.size
    if n <= max_points:
        return t, y
    bins = max_points // 2
    edges = np.linspace(0, n, bins + 1).astype(int)
    starts = edges[:-1]
    lo = np.minimum.reduceat(y, starts)
    hi = np.maximum.reduceat(y, starts)
    # Place each bin's min and max at the bin's first and last times, in time order.
    t0, t1 = t[starts], t[np.maximum(edges[1:] - 1, starts)]
    first_is_min = np.argmin(np.column_stack((lo, hi)), axis=1) == 0
    tt = np.column_stack((t0, t1)).ravel()
    yy = np.where(first_is_min[:, None], np.column_stack((lo, hi)),
                  np.column_stack((hi, lo))).ravel()
    return tt, yy


def extreme_rows(curves: Sequence[np.ndarray], bins: int = PLOT_BINS) -> np.ndarray:
    """Row indices that keep, in each of ``bins`` equal runs of rows, the first row and the rows of every curve's
    minimum and maximum (NaNs are skipped); sorted, without repeats."""
    n = curves[0].size
    size = math.ceil(n / bins)
    starts = np.arange(0, n, size)
    keep = [starts, [n - 1]]
    pad = starts.size * size - n
    for curve in curves:
        values = np.concatenate((np.asarray(curve, float), np.full(pad, np.nan))).reshape(starts.size, size)
        finite = np.isfinite(values)
        high = np.where(finite, values, -np.inf).argmax(axis=1)
        low = np.where(finite, values, np.inf).argmin(axis=1)
        keep += [starts + high, starts + low]
    rows = np.unique(np.concatenate(keep))
    return rows[rows < n]


def thin_for_plotting(data: dict[str, np.ndarray], bins: int = PLOT_BINS) -> dict[str, np.ndarray]:
    """A long run's rows thinned to those that draw the same at pixel resolution (:func:`extreme_rows` of its
    error columns), so that its figures cost about what a short run's do; the whole reference and path are kept
    under ``reference_x``/``reference_y`` (for the nearest points of the path) and ``path_x``/``path_y`` (for the
    true-scale panel). A run of fewer than ``8 * bins`` rows is returned as it is."""
    n = data["time"].size
    if n <= 8 * bins:
        return data
    curves = [data[c] for c in ("tracking_error", "contour_error", "contour_error_estimate") if c in data]
    if "tracking_error" not in data:
        curves.append(np.hypot(data["x_ref"] - data["x"], data["y_ref"] - data["y"]))
    rows = extreme_rows(curves, bins)
    thinned = {name: values[rows] for name, values in data.items()}
    thinned["reference_x"], thinned["reference_y"] = data["x_ref"], data["y_ref"]
    thinned["path_x"], thinned["path_y"] = data["x"], data["y"]
    return thinned


def _stride(n: int, max_points: int = MAX_PLOT_POINTS) -> slice:
    return slice(None, None, max(1, math.ceil(n / max_points)))


def _contour_error(data: dict[str, np.ndarray]) -> np.ndarray:
    """The contour error column, or its estimate from the reference samples when missing."""
    if "contour_error" in data:
        return data["contour_error"]
    near_x, near_y = nearest_on_reference(data)
    return np.hypot(data["x"] - near_x, data["y"] - near_y)


def nearest_on_reference(data: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Approximate nearest points of the reference polyline to the actual points [m].

    The reference samples are taken as a polyline; each actual point is projected onto the two
    polyline pieces beside its nearest reference sample. For drawing only (the exact contour
    error comes from the trajectory).
    """
    rx, ry, x, y = (np.asarray(data[k], dtype=float) for k in ("x_ref", "y_ref", "x", "y"))
    if "reference_x" in data:  # a thinned run: its whole reference (:func:`thin_for_plotting`)
        rx, ry = np.asarray(data["reference_x"], float), np.asarray(data["reference_y"], float)
    keep = np.concatenate(([True], np.hypot(np.diff(rx), np.diff(ry)) > 0))
    rx, ry = rx[keep], ry[keep]
    if rx.size < 2:
        return np.full_like(x, rx[0]), np.full_like(y, ry[0])
    _, i = cKDTree(np.column_stack((rx, ry))).query(np.column_stack((x, y)), workers=-1)
    best_x, best_y = rx[i].copy(), ry[i].copy()
    best_d = np.hypot(x - best_x, y - best_y)
    for a, b in ((np.maximum(i - 1, 0), i), (i, np.minimum(i + 1, rx.size - 1))):
        dx, dy = rx[b] - rx[a], ry[b] - ry[a]
        length2 = dx * dx + dy * dy
        u = np.clip(((x - rx[a]) * dx + (y - ry[a]) * dy) / np.where(length2 > 0, length2, 1.0),
                    0.0, 1.0)
        px, py = rx[a] + u * dx, ry[a] + u * dy
        d = np.hypot(x - px, y - py)
        better = d < best_d
        best_x[better], best_y[better], best_d[better] = px[better], py[better], d[better]
    return best_x, best_y


def _window(ax, window_s: tuple[float, float] | None) -> None:
    if window_s is not None:
        ax.axvspan(window_s[0], window_s[1], color="0.93", zorder=0,
                   label="evaluation window")


def _save(fig, file: Path) -> Path:
    file.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(file, dpi=120)
    plt.close(fig)
    return file


# -- figures ---------------------------------------------------------------------------------------
#: Runs whose largest error is below this fraction of the largest run's get their own panel (their own scale).
_SEPARATE_SCALE_RATIO = 0.05


def _magnitude_groups(values: Mapping[str, float]) -> list[list[str]]:
    """Run names split into the large-error runs and, if any are 20 times smaller, the small ones."""
    largest = max((v for v in values.values() if math.isfinite(v)), default=0.0)
    small = [n for n, v in values.items() if largest > 0 and math.isfinite(v) and v < _SEPARATE_SCALE_RATIO * largest]
    large = [n for n in values if n not in small]
    return [g for g in (large, small) if g]


def signed_deviation(data: Mapping[str, np.ndarray], centre: tuple[float, float]) -> np.ndarray:
    """The contour error with a sign [m]: positive where the actual point lies farther from ``centre`` than
    its nearest reference point (outside a closed path), negative inside."""
    near_x, near_y = nearest_on_reference(data)
    distance = _contour_error(data) if "contour_error" in data else np.hypot(data["x"] - near_x, data["y"] - near_y)
    outward = (np.hypot(data["x"] - centre[0], data["y"] - centre[1])
               - np.hypot(near_x - centre[0], near_y - centre[1]))
    return np.where(outward < 0, -1.0, 1.0) * np.abs(distance)


def side_deviation(data: Mapping[str, np.ndarray]) -> np.ndarray:
    """The contour error with a sign for an open path [m]: positive where the actual point lies left of the
    reference's direction of travel, negative right of it."""
    near_x, near_y = nearest_on_reference(data)
    distance = _contour_error(data) if "contour_error" in data else np.hypot(data["x"] - near_x, data["y"] - near_y)
    if data["x_ref"].size < 2:
        return np.abs(distance)
    tx, ty = np.gradient(data["x_ref"]), np.gradient(data["y_ref"])
    left = tx * (data["y"] - near_y) - ty * (data["x"] - near_x)
    return np.where(left < 0, -1.0, 1.0) * np.abs(distance)


def radius_ticks(span: float) -> list[float]:
    """Three radial ticks of a deviation plot spanning ``-span .. span``: -r, 0, r with r a round number."""
    if not (math.isfinite(span) and span > 0):
        return [0.0]
    exponent = math.floor(math.log10(span))
    r = max(m * 10.0 ** exponent for m in (1, 2, 5, 10) if m * 10.0 ** exponent <= span * (1 + 1e-9))
    return [-r, 0.0, r]


def _returns_to_start(x: np.ndarray, y: np.ndarray) -> bool:
    """True if the reference comes back to its first point after going half its size away (a closed path)."""
    extent = max(float(np.ptp(x)), float(np.ptp(y)), 1e-12)
    distance = np.hypot(x - x[0], y - y[0])
    away = np.flatnonzero(distance > 0.5 * extent)
    return bool(away.size and np.any(distance[away[0]:] < 1e-3 * extent))


def _path_figure(runs: dict[str, dict[str, np.ndarray]], title: str,
                 window_s: tuple[float, float] | None = None) -> plt.Figure:
    """The path at true scale, and the deviation from it at a scale where µm show.

    For a closed path the deviation is drawn as ballbar software draws it: a polar plot of the signed
    contour error against the angle about the path's centre, zero error on the middle circle. For an
    open path it is drawn over the distance along the path. Runs whose errors are 20 times smaller than
    the others' get a panel of their own.
    """
    ref = next(iter(runs.values()))
    closed = _returns_to_start(ref["x_ref"], ref["y_ref"])
    centre = (float(np.mean([ref["x_ref"].min(), ref["x_ref"].max()])),
              float(np.mean([ref["y_ref"].min(), ref["y_ref"].max()])))
    moving = {}
    for name, d in runs.items():
        keep = np.ones(d["time"].size, bool) if window_s is None else (
            (d["time"] >= window_s[0]) & (d["time"] <= window_s[1]))
        moving[name] = keep if keep.any() else np.ones(d["time"].size, bool)
    deviation = {name: signed_deviation(d, centre) if closed else side_deviation(d) for name, d in runs.items()}
    largest = {name: float(np.nanmax(np.abs(deviation[name][moving[name]]))) for name in runs}
    groups = _magnitude_groups(largest)
    fig = plt.figure(figsize=(6.2 + 5.2 * len(groups), 6), layout="constrained")
    ax = fig.add_subplot(1, 1 + len(groups), 1)
    ref_x, ref_y = ref.get("reference_x", ref["x_ref"]), ref.get("reference_y", ref["y_ref"])
    s = _stride(ref_x.size)
    ax.plot(ref_x[s] * 1e3, ref_y[s] * 1e3, "k--", lw=1, label="reference")
    for name, d in runs.items():
        x, y = d.get("path_x", d["x"]), d.get("path_y", d["y"])
        s = _stride(x.size)
        ax.plot(x[s] * 1e3, y[s] * 1e3, lw=1.2, label=name)
    ax.set(xlabel="x [mm]", ylabel="y [mm]", title="path (true scale)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    colours = {name: f"C{k}" for k, name in enumerate(runs)}
    for k, group in enumerate(groups, start=2):
        worst = max(largest[n] for n in group)
        scale, unit = error_unit(worst)
        span = max(worst * scale * 1.1, 1e-9)
        if closed:
            polar = fig.add_subplot(1, 1 + len(groups), k, projection="polar")
            for name in group:
                d, keep = runs[name], moving[name]
                angle = np.arctan2(d["y"][keep] - centre[1], d["x"][keep] - centre[0])
                order = _stride(int(keep.sum()))
                style = dict(ls="none", marker=".", ms=1.5) if "path_x" in d else dict(lw=1)  # thinned: no chords
                polar.plot(angle[order], deviation[name][keep][order] * scale, color=colours[name], label=name,
                           **style)
            polar.plot(np.linspace(0, 2 * np.pi, 361), np.zeros(361), "k--", lw=0.8, label="reference (0)")
            polar.set_rorigin(-2.0 * span)
            polar.set_rlim(-span, span)
            polar.set_rticks(radius_ticks(span))  # three labels, clear of each other
            polar.set_rlabel_position(100.0)
            polar.set_title(f"contour error about the centre [{unit}]\n(+ outside, - inside the path)", fontsize=9)
            polar.tick_params(labelsize=7)
            polar.legend(loc="lower left", bbox_to_anchor=(-0.1, -0.12), fontsize=7)
        else:
            line = fig.add_subplot(1, 1 + len(groups), k)
            for name in group:
                d, keep = runs[name], moving[name]
                along = np.concatenate(([0.0], np.cumsum(np.hypot(np.diff(d["x_ref"]), np.diff(d["y_ref"])))))
                t, y = envelope_decimate(along[keep] * 1e3, deviation[name][keep] * scale)
                line.plot(t, y, lw=1, color=colours[name], label=name)
            line.axhline(0.0, color="k", ls="--", lw=0.8)
            line.set(xlabel="distance along the reference [mm]",
                     ylabel=f"contour error [{unit}] (+ left of the direction of travel)", title="deviation from the path")
            line.grid(True, alpha=0.3)
            line.legend(fontsize=7)
    fig.suptitle(wrap_title(title, 60 + 45 * len(groups)))
    return fig


def _error_figure(runs: dict[str, dict[str, np.ndarray]], column: str, label: str, title: str,
                  window_s: tuple[float, float] | None) -> plt.Figure:
    """An error over time, one panel per magnitude group (runs 20 times smaller get their own scale)."""
    values = {}
    for name, d in runs.items():
        if column == "tracking_error" and column not in d:
            values[name] = np.hypot(d["x_ref"] - d["x"], d["y_ref"] - d["y"])
        elif column == "contour_error":
            values[name] = _contour_error(d)
        else:
            values[name] = d[column]

    def largest_of(name: str) -> float:
        shown = [(runs[name]["time"], values[name])]
        if column == "contour_error" and "contour_error_estimate" in runs[name]:
            shown.append((runs[name]["time"], runs[name]["contour_error_estimate"]))
        if window_s is not None:
            shown = [(tt, v[(tt >= window_s[0]) & (tt <= window_s[1])]) for tt, v in shown]
        return max((float(np.nanmax(np.abs(v))) for _, v in shown if v.size), default=0.0)

    largest = {name: largest_of(name) for name in runs}
    groups = _magnitude_groups(largest)
    fig, axes = plt.subplots(len(groups), 1, figsize=(8, 4.2 + 2.8 * (len(groups) - 1)), sharex=True,
                             squeeze=False, layout="constrained")
    colours = {name: f"C{k}" for k, name in enumerate(runs)}
    for ax, group in zip(axes[:, 0], groups):
        worst = max(largest[n] for n in group)
        scale, unit = error_unit(worst)
        _window(ax, window_s)
        for name in group:
            t, y = envelope_decimate(runs[name]["time"], values[name] * scale)
            ax.plot(t, y, lw=1, color=colours[name], label=name)
            if column == "contour_error" and "contour_error_estimate" in runs[name]:
                t, y = envelope_decimate(runs[name]["time"], np.abs(runs[name]["contour_error_estimate"]) * scale)
                ax.plot(t, y, lw=0.8, ls="--", color=colours[name], label=f"{name}: |eq. 12 estimate|")
        if window_s is not None and worst > 0:
            top = 1.15 * worst * scale
            ax.set_ylim(0, top)
            cut = {name: peak for name in group if (peak := _peak(runs[name], values[name], column) * scale) > top}
            if cut:  # the scale is the evaluation window's: say what it leaves out
                ax.text(0.99, 0.97, "cut at the top: " + ", ".join(f"{name} reaches {peak:.3g} {unit}" for name, peak
                                                                   in cut.items()) + " outside the evaluation window",
                        transform=ax.transAxes, ha="right", va="top", fontsize=7, color="0.25",
                        bbox=dict(facecolor="white", edgecolor="0.7", alpha=0.9))
        ax.set_ylabel(f"{label} [{unit}]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    axes[0, 0].set_title(wrap_title(title, 80), fontsize=10)
    return fig


def _peak(data: Mapping[str, np.ndarray], values: np.ndarray, column: str) -> float:
    """The largest magnitude a run's curves of ``column`` reach over the whole run [m]."""
    peaks = [float(np.nanmax(np.abs(values)))] if values.size else [0.0]
    if column == "contour_error" and "contour_error_estimate" in data:
        peaks.append(float(np.nanmax(np.abs(data["contour_error_estimate"]))))
    return max(peaks)


def wrap_title(title: str, width: int) -> str:
    """``title`` on lines of at most ``width`` characters, broken only between its phrases (after ``;``, ``,``
    or around `` - ``), and inside a phrase only if the phrase alone is too long."""
    phrases = [p for p in re.split(r"(?<=[;,])\s+|\s+(?=- )", title) if p]
    lines: list[str] = []
    for phrase in phrases:
        if lines and len(lines[-1]) + 1 + len(phrase) <= width:
            lines[-1] += " " + phrase
        else:
            lines += textwrap.wrap(phrase, width) or [""]
    return "\n".join(lines)


def plot_comparison(runs: Mapping[str, RunSource], out_dir: str | Path, title: str = "",
                    prefix: str = "", window_s: tuple[float, float] | None = None) -> list[Path]:
    """Several runs in the same figures: path, tracking error and contour error.

    Parameters
    ----------
    runs : mapping
        Legend label -> run (``timeseries.csv``, its directory, or a mapping of arrays). The first
        run's reference is drawn as the reference.
    out_dir : str or Path
        Where the PNG files go (created if needed).
    title : str
        Figure title (e.g. the case, "DC disturbance, no modelling error").
    prefix : str
        Prepended to the file names ``path.png``, ``tracking_error.png``, ``contour_error.png``.
    window_s : tuple of float, optional
        Evaluation window [s], shaded in the error plots (whose scale it sets).

    Returns
    -------
    list of Path
        The files written: path, tracking error, contour error.
    """
    out = Path(out_dir)
    return [_save(figure, out / f"{prefix}{name}.png") for name, figure in run_figures(runs, title, window_s).items()]


def run_figures(runs: Mapping[str, RunSource], title: str = "",
                window_s: tuple[float, float] | None = None) -> dict[str, plt.Figure]:
    """The figures of :func:`plot_comparison`, not saved: ``path``, ``tracking_error``, ``contour_error``.

    Parameters
    ----------
    runs : mapping
        Legend label -> run (``timeseries.csv``, its directory, or a mapping of arrays).
    title : str
        Figure title.
    window_s : tuple of float, optional
        Evaluation window [s], shaded in the error plots.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
        Open figures (close them with ``matplotlib.pyplot.close`` when done).
    """
    if not runs:
        raise ConfigError("plot_comparison needs at least one run")
    data = {name: thin_for_plotting(read_timeseries(src)) for name, src in runs.items()}
    sep = " - " if title else ""
    return {
        "path": _path_figure(data, f"{title}{sep}path against reference", window_s),
        "tracking_error": _error_figure(data, "tracking_error", "tracking error (eq. 18)",
                                        f"{title}{sep}tracking error", window_s),
        "contour_error": _error_figure(data, "contour_error", "contour error (exact)",
                                       f"{title}{sep}contour error", window_s),
    }


def plot_run(timeseries: RunSource, out_dir: str | Path, title: str = "", prefix: str = "",
             window_s: tuple[float, float] | None = None, label: str = "actual") -> list[Path]:
    """The figures of one run: ``path.png``, ``tracking_error.png``, ``contour_error.png``.

    Parameters
    ----------
    timeseries : str, Path or mapping
        The run's ``timeseries.csv``, its directory, or a mapping of arrays (``time, x_ref,
        y_ref, x, y`` and optionally ``tracking_error, contour_error, contour_error_estimate``,
        SI units).
    out_dir : str or Path
        Where the PNG files go.
    title : str
        Figure title.
    prefix : str
        Prepended to the file names.
    window_s : tuple of float, optional
        Evaluation window [s] shaded in the error plots.
    label : str
        Legend label of the actual path.

    Returns
    -------
    list of Path
        The files written.
    """
    return plot_comparison({label: timeseries}, out_dir, title, prefix, window_s)

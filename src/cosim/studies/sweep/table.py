"""The results of a sweep: ``sweep.csv`` (and parquet) and the plot of a metric over the swept names."""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from cosim.errors import ConfigError

#: Units of the swept names, for the axis labels (a name not listed shows no unit).
SWEPT_UNITS = {"feed": "m/s", "J_scale": "× nominal J", "B_scale": "× nominal B", "scenario": ""}
_PARAMETER_UNITS = {"J": "kg m²", "B": "N m s/rad", "K": "N m/V", "d": "N m", "u": "V", "x0": "m", "y0": "m"}
_SUFFIX_UNITS = (("_rad_s", "rad/s"), ("_m_s2", "m/s²"), ("_m_s", "m/s"), ("_N_s_m", "N s/m"), ("_N_m", "N/m"),
                 ("_V_per_m", "V/m"), ("_mm_per_rev", "mm/rev"), ("_kg", "kg"), ("_N", "N"), ("_Hz", "Hz"),
                 ("_s", "s"), ("_m", "m"))
#: A cell whose metric exceeds this multiple of the median of the sweep is off the colour scale (marked).
OFF_SCALE_FACTOR = 100.0


def swept_label(name: str) -> str:
    """``feed [m/s]``, ``controller.tau_s [s]``, ``plant.J_x [kg m²]``: a swept name with its unit."""
    unit = SWEPT_UNITS.get(name)
    if unit is None:
        key = name.split(".", 1)[-1]
        unit = _PARAMETER_UNITS.get(key.split("_")[0] if key[:2] in ("J_", "B_", "K_", "d_", "u_") else key)
        if unit is None:
            unit = next((u for suffix, u in _SUFFIX_UNITS if key.endswith(suffix)), "")
    return f"{name} [{unit}]" if unit else name


class GrowingTable:
    """``sweep.csv`` written row by row as points finish (appended and flushed), so that a sweep that is
    killed keeps every row it had; :func:`write_table` rewrites it in point order at the end."""

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = list(columns)
        self._fh = self.path.open("w", newline="")
        self._writer = csv.DictWriter(self._fh, fieldnames=self.columns, extrasaction="ignore")
        self._writer.writeheader()
        self._fh.flush()

    def append(self, row: dict[str, Any]) -> None:
        self._writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in self.columns})
        self._fh.flush()

    def close(self) -> None:
        self._fh.close()


def write_table(rows: list[dict[str, Any]], out: Path, parquet: bool = False) -> list[Path]:
    """``sweep.csv``, and with ``parquet`` ``sweep.parquet`` too.

    Raises
    ------
    ConfigError
        ``parquet`` without pyarrow (``sweep.csv`` is written first).
    """
    out.mkdir(parents=True, exist_ok=True)
    columns: list[str] = []
    for row in rows:
        columns += [k for k in row if k not in columns]
    path = out / "sweep.csv"
    temporary = out / ".sweep.csv.tmp"
    with temporary.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: ("" if row.get(k) is None else row.get(k)) for k in columns})
    os.replace(temporary, path)  # the growing table stays whole until the sorted one replaces it
    written = [path]
    if not parquet:
        return written
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ConfigError(f"--parquet needs pyarrow (pip install pyarrow); {path} has the same table") from None
    table = pa.table({k: [r.get(k) for r in rows] for k in columns})
    pq.write_table(table, out / "sweep.parquet")
    return written + [out / "sweep.parquet"]


def plot_sweep(rows: list[dict[str, Any]], names: Sequence[str], out: Path,
               metric: str = "contour_error_mean_mm", context: str = "") -> list[Path]:
    """A line plot over one swept name, or a heat map over the first two of a grid (a scatter for Monte Carlo).

    Values are shown in µm. When they span more than a decade the scale is logarithmic; a point more
    than :data:`OFF_SCALE_FACTOR` times the sweep's median (a loop gone unstable) is clipped to the top
    of the scale and marked, and a failed point is marked too, so neither hides the others.
    ``context`` (controller, scenario, trajectory) goes into the title.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.figure import Figure

    names = [n for n in names if all(r.get(n) is not None for r in rows)]  # a name every point has
    numeric = [n for n in names if all(isinstance(r.get(n), (int, float)) and not isinstance(r.get(n), bool)
                                       for r in rows)]
    finished = [r for r in rows if r.get("status") == "completed" and _finite(r.get(metric))]
    failed = [r for r in rows if r not in finished]
    if not finished or not names:
        return []
    values_um = np.array([r[metric] * 1e3 for r in finished])
    median = float(np.median(values_um))
    top = median * OFF_SCALE_FACTOR if median > 0 else float(values_um.max())
    off_scale = values_um > top
    shown = np.minimum(values_um, top)
    low, high = float(shown.min()), float(shown.max())
    logarithmic = low > 0 and high / low > 10.0
    norm = LogNorm(low, high) if logarithmic else Normalize(low, high if high > low else low + 1e-12)
    quantity = metric.removesuffix("_mm").replace("_", " ")
    texts, spread_note = cell_texts(values_um, off_scale)
    label = f"{quantity} [µm]" + (" (log scale)" if logarithmic else "") + (f"\n{spread_note}" if spread_note else "")
    figure = Figure(figsize=(7.5, 5.5), layout="constrained")
    FigureCanvasAgg(figure)
    ax = figure.subplots()
    x_name = names[0]
    grid = len(names) >= 2 and _levels(rows, names[0]) and _levels(rows, names[1]) and (
        len(_levels(rows, names[0])) * len(_levels(rows, names[1])) <= len(rows) + 1)
    if grid or len(numeric) >= 2:
        y_name = names[1] if grid else numeric[1]
        if grid:  # a grid: heat map, one equal cell per point, values written in (text values as categories)
            x_name = names[0]
            xs, ys = _levels(rows, x_name), _levels(rows, y_name)
            z = np.full((len(ys), len(xs)), np.nan)
            for r, value in zip(finished, shown):
                z[ys.index(r[y_name]), xs.index(r[x_name])] = value
            mesh = ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5, np.ma.masked_invalid(z),
                                 shading="flat", cmap="viridis", norm=norm)
            figure.colorbar(mesh, ax=ax, label=label)
            ax.set_xticks(range(len(xs)), [_level_text(v) for v in xs])
            ax.set_yticks(range(len(ys)), [_level_text(v) for v in ys])
            if len(xs) * len(ys) <= 100:
                for r, value, text, off in zip(finished, values_um, texts, off_scale):
                    ax.text(xs.index(r[x_name]), ys.index(r[y_name]), text + (" ▲" if off else ""),
                            ha="center", va="center", fontsize=7,
                            color="w" if norm(min(value, top)) < 0.5 else "k")
            finished_xy = [(xs.index(r[x_name]), ys.index(r[y_name])) for r in finished]
            failed_xy = [(xs.index(r[x_name]), ys.index(r[y_name])) for r in failed
                         if r.get(x_name) in xs and r.get(y_name) in ys]
            ax.grid(False)
        else:  # Monte Carlo: scatter coloured by the metric
            x_name = numeric[0]
            sc = ax.scatter([r[x_name] for r in finished], [r[y_name] for r in finished], c=shown, cmap="viridis",
                            norm=norm)
            figure.colorbar(sc, ax=ax, label=label)
            finished_xy = [(r[x_name], r[y_name]) for r in finished]
            failed_xy = [(r[x_name], r[y_name]) for r in failed if _finite(r.get(x_name)) and _finite(r.get(y_name))]
        marks = [xy for xy, off in zip(finished_xy, off_scale) if off]
        if marks:
            ax.plot(*zip(*marks), "rs", ms=24, mfc="none", mew=2,
                    label=f"off scale (> {OFF_SCALE_FACTOR:g} × median, e.g. unstable): colour clipped")
        if failed_xy:
            ax.plot(*zip(*failed_xy), "rx", ms=14, mew=2, label="failed run (no value)")
        ax.set_ylabel(swept_label(y_name))
    elif x_name not in numeric:  # one text-valued name (e.g. scenario): a point per value
        levels = _levels(rows, x_name)
        ax.plot([levels.index(r[x_name]) for r in finished], shown, "o")
        ax.set_xticks(range(len(levels)), [_level_text(v) for v in levels])
        ax.set_ylabel(label)
    else:
        order = np.argsort([r[x_name] for r in finished])
        xs_line = np.array([finished[k][x_name] for k in order])
        ax.plot(xs_line, shown[order], "o-")
        if off_scale.any():
            ax.plot(xs_line[off_scale[order]], shown[order][off_scale[order]], "r^", ms=9, mfc="none", mew=1.5,
                    label=f"off scale (> {OFF_SCALE_FACTOR:g} × median, e.g. unstable)")
        if failed:
            ax.plot([r[x_name] for r in failed if isinstance(r.get(x_name), (int, float))],
                    [low] * sum(isinstance(r.get(x_name), (int, float)) for r in failed), "kx", ms=9, mew=2,
                    label="failed run")
        if logarithmic:
            ax.set_yscale("log")
        ax.set_ylabel(label)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncols=2, markerscale=0.5)
    ax.set_xlabel(swept_label(x_name))
    ax.set_title(f"sweep of {len(rows)} runs: {quantity} [µm]" + (f"\n{context}" if context else ""), fontsize=10)
    if len(numeric) < 2:
        ax.grid(True, alpha=0.3)
    path = out / f"sweep_{metric.removesuffix('_mm')}_um.png" if metric.endswith("_mm") else out / f"sweep_{metric}.png"
    figure.savefig(path, dpi=110)
    return [path]


def cell_texts(values_um: np.ndarray, off_scale: np.ndarray | None = None) -> tuple[list[str], str]:
    """The values as written in the cells: three significant digits, more where the spread of the values on the
    scale needs them to read differently (an off-scale value keeps three), and a note when that spread is
    negligible (numerical noise, below 1e-6 of the values)."""
    values = np.asarray(values_um, float)
    off = np.zeros(values.size, bool) if off_scale is None else np.asarray(off_scale, bool)
    on_scale = values[~off]
    spread = float(on_scale.max() - on_scale.min()) if on_scale.size else 0.0
    size = float(np.max(np.abs(on_scale))) if on_scale.size else 0.0
    note = ""
    needed = 0
    if on_scale.size > 1 and (size == 0 or spread <= 1e-6 * size):
        note = f"all {on_scale.size} values within {spread:.2g} µm: the spread is negligible"
    elif spread > 0:
        needed = max(0, 1 - math.floor(math.log10(float(f"{spread:.2g}"))))  # two digits of the spread
    texts = []
    for value, clipped in zip(values, off):
        if clipped or not math.isfinite(value) or value == 0:
            texts.append(f"{value:.3g}")
            continue
        significant = max(0, 2 - math.floor(math.log10(abs(value))))
        texts.append(f"{value:.{max(needed, significant)}f}")
    return texts, note


def _levels(rows: list[dict[str, Any]], name: str) -> list[Any]:
    """The distinct values of ``name``: numbers sorted, text in the order of the points."""
    values = [r.get(name) for r in rows if r.get(name) is not None]
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return sorted(set(values))
    return list(dict.fromkeys(values))


def _level_text(value: Any) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) else str(value)


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _edges(values: Sequence[float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    if len(v) == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5]) if v[0] == 0 else np.array([v[0] * 0.95, v[0] * 1.05])
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate(([v[0] - (mid[0] - v[0])], mid, [v[-1] + (v[-1] - mid[-1])]))

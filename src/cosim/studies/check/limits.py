"""Limits on summary metrics: comparison, and the margin rule that suggests and rewrites them."""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from cosim.studies.check.cases import Limit
from cosim.studies.check.units import format_metric, metric_label

if TYPE_CHECKING:
    from cosim.studies.check.runs import CaseResult


#: Band rule of the limits (docs/check.md): a figure must stay within ``BAND_FRACTION`` of its measured value, or
#: within ``SPREAD_FACTOR`` times the largest change a 1e-9 perturbation of the plant's gains made to it (the stand-in
#: for floating-point differences between platforms, measured by tools/check_bands.py), whichever is wider, and never
#: narrower than ``BAND_FLOOR_UM`` (length metrics [µm], IAE [µm s]). A 1 % change of a figure then fails wherever the
#: perturbation moves it by less than 0.5 %, and a 3 % change wherever it moves it by less than 1.5 %.
BAND_FRACTION = 0.005
SPREAD_FACTOR = 2.0
BAND_FLOOR_UM = 1e-4


@dataclasses.dataclass(frozen=True)
class LimitResult:
    """One metric compared with its limit; ``measured`` in the metric's unit (NaN: not measured)."""

    limit: Limit
    measured: float
    passed: bool
    message: str = ""

    @property
    def metric(self) -> str:
        return self.limit.metric


def check_limits(summary: dict[str, Any], limits: Sequence[Limit]) -> list[LimitResult]:
    """Compare the metrics of a run's summary with their limits."""
    results = []
    for limit in limits:
        value = summary.get(limit.metric)
        if limit.metric not in summary:
            close = difflib.get_close_matches(limit.metric, [k for k in summary if isinstance(summary[k], float)], n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            results.append(LimitResult(limit, math.nan, False, f"{limit.metric} is not in summary.json{hint}"))
            continue
        if isinstance(value, str):  # a figure the data could not resolve: the reason
            results.append(LimitResult(limit, math.nan, False, f"{limit.metric}: {value}"))
            continue
        if value is None or isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            results.append(LimitResult(limit, math.nan, False, f"{limit.metric} was not measured ({value!r})"))
            continue
        value = float(value)
        message = ""
        if limit.max is not None and value > limit.max:
            message = (f"{metric_label(limit.metric)} = {format_metric(limit.metric, value)} exceeds its limit "
                       f"{format_metric(limit.metric, limit.max)} by {format_metric(limit.metric, value - limit.max)}"
                       + (f" ({100 * (value - limit.max) / abs(limit.max):.1f} %)" if limit.max else ""))
        elif limit.min is not None and value < limit.min:
            message = (f"{metric_label(limit.metric)} = {format_metric(limit.metric, value)} is below its minimum "
                       f"{format_metric(limit.metric, limit.min)} by {format_metric(limit.metric, limit.min - value)}")
        results.append(LimitResult(limit, value, not message, message))
    return results


def _scale_to_um(metric: str) -> float | None:
    """µm (or µm s) per unit of ``metric``; None for a metric that is no length or IAE."""
    for suffix, scale in (("_mm_s", 1e3), ("_um_s", 1.0), ("_mm", 1e3), ("_um", 1.0)):
        if metric.endswith(suffix):
            return scale
    return None


def suggested_band(metric: str, measured: float, spread: float = 0.0) -> tuple[float, float]:
    """``(min, max)`` the band rule gives for a measured figure, in the metric's unit.

    The half-width is ``max(BAND_FRACTION |measured|, SPREAD_FACTOR spread)``, at least :data:`BAND_FLOOR_UM` for
    a length or IAE metric; the bounds are rounded outwards to 5 significant digits of the half-width's decade.
    ``spread`` is the largest change of the figure under the perturbation of tools/check_bands.py (0: unknown).
    """
    half = max(BAND_FRACTION * abs(measured), SPREAD_FACTOR * abs(spread))
    scale = _scale_to_um(metric)
    if scale is not None:
        half = max(half, BAND_FLOOR_UM / scale)
    if half == 0.0:
        return measured, measured
    grid = 10.0 ** (math.floor(math.log10(half)) - 2)  # a hundredth of the half-width's decade
    low = math.floor(round((measured - half) / grid, 6)) * grid
    high = math.ceil(round((measured + half) / grid, 6)) * grid
    return float(f"{low:.6g}"), float(f"{high:.6g}")


def suggested_limit(metric: str, measured: float, spread: float = 0.0) -> float:
    """The upper bound of :func:`suggested_band`."""
    return suggested_band(metric, measured, spread)[1]


def band_line(metric: str, measured: float, spread: float = 0.0) -> str:
    """``METRIC = { min = LO, max = HI }  # measured ...``: a ``[limits]`` line of the band rule."""
    low, high = suggested_band(metric, measured, spread)
    half = (high - low) / 2.0
    share = f", ±{100 * half / abs(measured):.2f} %" if measured else ""
    moved = f", perturbation moved it {spread:.3g}" if spread else ""
    return (f"{metric} = {{ min = {low:.7g}, max = {high:.7g} }}  # measured {measured:.7g}{share}{moved}")


def suggested_limits_toml(result: "CaseResult") -> str:
    """``[limits]`` lines for a case from its measured values and the band rule (without perturbation spreads)."""
    lines = [f"# {result.name}: limits from the measured values (band rule of docs/check.md; tools/check_bands.py "
             "adds the perturbation spreads)", "[limits]"]
    for check in result.limits:
        if math.isfinite(check.measured):
            lines.append(band_line(check.metric, check.measured))
    return "\n".join(lines)


def rewrite_limits(path: str | Path, limits: Sequence[LimitResult], spreads: dict[str, float] | None = None) -> int:
    """Set the limits of a case file to the band rule's values for ``limits``' measurements.

    Only lines ``METRIC = { max = VALUE }``, ``{ min = VALUE }`` or ``{ min = VALUE, max = VALUE }`` of the
    ``[limits]`` section change (to the band and a ``# measured ...`` comment); a line with ``# fixed`` in its
    comment (a bound from the plant's known numbers, not from a measurement) and every other line are kept as
    they are. ``spreads`` gives each metric's change under the perturbation of tools/check_bands.py. Returns the
    number of lines changed.
    """
    path = Path(path)
    measured = {c.metric: c.measured for c in limits if math.isfinite(c.measured)}
    spreads = spreads or {}
    lines = path.read_text().splitlines(keepends=True)
    section = None
    changed = 0
    for k, line in enumerate(lines):
        header = re.match(r"\s*\[([^\]]+)\]", line)
        if header:
            section = header.group(1).strip()
            continue
        match = re.match(r"(\s*)([A-Za-z0-9_]+)\s*=\s*\{\s*(min|max)\s*=[^}]*\}", line)
        if section != "limits" or not match or match.group(2) not in measured or "# fixed" in line:
            continue
        metric = match.group(2)
        new = match.group(1) + band_line(metric, measured[metric], spreads.get(metric, 0.0)) + "\n"
        if new != line:
            lines[k] = new
            changed += 1
    if changed:
        path.write_text("".join(lines))
    return changed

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


#: Margin rule of the limits (ci/README.md): a length metric's limit is the measured value plus
#: ``MARGIN_FRACTION`` of it, but at least ``MARGIN_MIN_UM`` and at most ``MARGIN_MAX_UM``, rounded
#: up to ``LIMIT_ROUNDING_UM``. The cap makes a worsening by 5 µm fail whatever the metric's size.
MARGIN_FRACTION = 0.2
MARGIN_MIN_UM = 1.0
MARGIN_MAX_UM = 4.0
LIMIT_ROUNDING_UM = 0.1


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


def suggested_limit(metric: str, measured: float) -> float:
    """The limit the margin rule gives for a measured metric, in the metric's unit.

    For a length metric (``_mm`` or ``_um``): ``measured + clip(MARGIN_FRACTION * measured,
    MARGIN_MIN_UM, MARGIN_MAX_UM)``, rounded up to ``LIMIT_ROUNDING_UM``. Other metrics get
    ``MARGIN_FRACTION`` of their value.
    """
    if metric.endswith("_mm") or metric.endswith("_um"):
        um = measured * (1e3 if metric.endswith("_mm") else 1.0)
        margin_um = min(max(MARGIN_FRACTION * abs(um), MARGIN_MIN_UM), MARGIN_MAX_UM)
        limit_um = math.ceil(round((um + margin_um) / LIMIT_ROUNDING_UM, 6)) * LIMIT_ROUNDING_UM
        return round(limit_um * (1e-3 if metric.endswith("_mm") else 1.0), 7)
    return measured + MARGIN_FRACTION * abs(measured)


def suggested_limits_toml(result: "CaseResult") -> str:
    """``[limits]`` lines for a case from its measured values and the margin rule."""
    lines = [f"# {result.name}: limits from the measured values (margin rule of ci/README.md)", "[limits]"]
    for check in result.limits:
        if math.isfinite(check.measured):
            lines.append(f"{check.metric} = {{ max = {suggested_limit(check.metric, check.measured):.7g} }}"
                         f"  # measured {format_metric(check.metric, check.measured)}")
    return "\n".join(lines)


def rewrite_limits(path: str | Path, limits: Sequence[LimitResult]) -> int:
    """Set the ``max`` limits of a case file to the margin rule's values for ``limits``' measurements.

    Only lines ``METRIC = { max = VALUE }`` of the ``[limits]`` section change (to the new value
    and a ``# measured ...`` comment); every other line is kept as it is. Returns the number of
    lines changed.
    """
    path = Path(path)
    measured = {c.metric: c.measured for c in limits if math.isfinite(c.measured)}
    lines = path.read_text().splitlines(keepends=True)
    section = None
    changed = 0
    for k, line in enumerate(lines):
        header = re.match(r"\s*\[([^\]]+)\]", line)
        if header:
            section = header.group(1).strip()
            continue
        match = re.match(r"(\s*)([A-Za-z0-9_]+)(\s*=\s*)\{\s*max\s*=\s*[^,}]+\}", line)
        if section != "limits" or not match or match.group(2) not in measured:
            continue
        metric = match.group(2)
        value = measured[metric]
        new = (f"{match.group(1)}{metric}{match.group(3)}{{ max = {suggested_limit(metric, value):.7g} }}"
               f"  # measured {format_metric(metric, value)}\n")
        if new != line:
            lines[k] = new
            changed += 1
    if changed:
        path.write_text("".join(lines))
    return changed

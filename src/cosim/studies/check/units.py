"""How check values are shown: positions in mm, errors and length metrics in µm."""

from __future__ import annotations

import math


def is_position(signal: str) -> bool:
    return signal in ("x", "y", "x_ref", "y_ref")


def is_length(signal: str) -> bool:
    return is_position(signal) or signal.endswith("error") or signal.startswith("error_")


def value_text(value: float, signal: str) -> str:
    """A value of ``signal`` for a message: positions in mm, errors in µm, other signals as they are."""
    if not math.isfinite(value):
        return str(value)
    if is_position(signal):
        return f"{value * 1e3:.4f} mm"
    return difference_text(value, signal)


def difference_text(value: float, signal: str) -> str:
    """A difference or tolerance of ``signal`` for a message: lengths in µm, other signals as they are."""
    if not math.isfinite(value):
        return str(value)
    return f"{value * 1e6:.3f} µm" if is_length(signal) else f"{value:.6g}"


def metric_unit(metric: str) -> tuple[float, str]:
    """Scale and unit to show a metric in: mm metrics in µm, the rest as they are."""
    if metric.endswith("_mm"):
        return 1e3, "µm"
    if metric.endswith("_um"):
        return 1.0, "µm"
    if metric.endswith("_um_per_m"):
        return 1.0, "µm/m"
    if metric.endswith("_ms"):
        return 1.0, "ms"
    if metric.endswith("_mm_s"):
        return 1e3, "µm s"
    if metric.endswith("_um_s"):
        return 1.0, "µm s"
    if metric.endswith("_s"):
        return 1.0, "s"
    return 1.0, ""


def format_metric(metric: str, value: float | None) -> str:
    """``value`` of ``metric`` in the unit of the report, e.g. ``12.345 µm`` for a ``_mm`` metric."""
    if value is None or not math.isfinite(value):
        return "-"
    scale, unit = metric_unit(metric)
    return f"{value * scale:.3f} {unit}".strip()


def metric_label(metric: str) -> str:
    """How ``metric`` is named beside a value shown by :func:`format_metric`: without a unit suffix that is not
    the unit shown (``contour_error_mean_mm``, shown in µm, is ``contour_error_mean``)."""
    for suffix in ("_mm_s", "_mm"):  # shown in µm s and µm
        if metric.endswith(suffix):
            return metric[: -len(suffix)]
    return metric

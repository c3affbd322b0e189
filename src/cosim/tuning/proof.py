"""A design proved on the plant itself: the trajectory and the ISO 230-4 circular test, against the preset's
defaults on the same identified model."""

from __future__ import annotations

import contextlib
import dataclasses
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cosim.master.runner import RunConfig, run

#: The figures of a run that the tuner compares [um].
RUN_FIGURES = ("contour_error_mean_um", "contour_error_max_um", "tracking_error_max_um")
#: The figures of a circular test that the tuner compares [um].
CIRCLE_FIGURES = ("bidirectional_circular_deviation_um", "radial_deviation_max_um", "radial_deviation_min_um")


def run_figures(base: RunConfig, preset: str, params: Mapping[str, Any]) -> dict[str, Any]:
    """One run of ``base`` (kept in memory) with ``preset`` and ``params``: its status, its health and its errors.

    Returns
    -------
    dict
        ``status``, ``healthy`` (completed, health ``healthy``, no health warning), ``health_warnings``,
        ``error`` and the :data:`RUN_FIGURES`.
    """
    config = dataclasses.replace(base, controller=preset, controller_params=dict(params), out=None, plot=False,
                                 progress=False)
    with quiet():
        summary = run(config).summary
    health = summary.get("health") or {}
    warnings = [str(w) for w in health.get("warnings") or []]
    completed = summary.get("status") == "completed"
    figures = {"status": summary.get("status"), "error": summary.get("error"),
               "healthy": completed and health.get("status") == "healthy" and not warnings,
               "health_warnings": warnings}
    figures.update({k: summary.get(k) for k in RUN_FIGURES})
    return figures


@contextlib.contextmanager
def quiet():
    """Silence cosim's log warnings (each run's design check and health) while candidates run: their figures are
    kept in ``tuned.json``."""
    logger = logging.getLogger("cosim")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def circular_test_figures(base: RunConfig, preset: str, params: Mapping[str, Any], out: Path | None
                          ) -> dict[str, Any]:
    """The circular test (both directions, the defaults of ``cosim circular-test``) with ``preset`` and ``params``;
    its polar plots go to ``out`` (``None``: nothing is written).

    Returns
    -------
    dict
        ``status``, ``exit_code``, the ISO 230-4 :data:`CIRCLE_FIGURES`, and ``contour_error_mean_um`` (the mean of
        the two runs' mean contour errors) and ``contour_error_max_um`` (the larger maximum) [um].
    """
    from cosim.studies.circular_test import CircularTest, run_circular_test

    config = dataclasses.replace(base, controller=preset, controller_params=dict(params), progress=False,
                                 plot=out is not None)
    with quiet():
        report = run_circular_test(CircularTest(run=config, out=out))
    result = report.result
    runs = [r for r in (result.get("runs") or {}).values() if r.get("contour_error_mean_um") is not None]
    return {"status": result.get("status"), "exit_code": report.exit_code,
            **{k: result.get(k) for k in CIRCLE_FIGURES},
            "contour_error_mean_um": sum(r["contour_error_mean_um"] for r in runs) / len(runs) if runs else None,
            "contour_error_max_um": max((r["contour_error_max_um"] for r in runs), default=None),
            "folder": None if out is None else str(out)}


def relative_to_default(run: Mapping[str, Any], circle: Mapping[str, Any], default_run: Mapping[str, Any],
                        default_circle: Mapping[str, Any]) -> float:
    """The worse of a design's two mean contour errors relative to the defaults' [-]: on the trajectory (where the
    defaults ran healthy) and on the circular test (below 1: better than the defaults in both; inf: a run not
    healthy or a test not completed)."""
    key = "contour_error_mean_um"
    if not run.get("healthy") or circle.get("status") != "completed" or circle.get(key) is None:
        return float("inf")
    ratios = [float(circle[key]) / max(float(default_circle.get(key) or 0.0), 1e-12)]
    if default_run.get("healthy"):
        ratios.append(float(run[key]) / float(default_run[key]))
    return max(ratios)


def worse_than_default(run: Mapping[str, Any], circle: Mapping[str, Any], default_run: Mapping[str, Any],
                       default_circle: Mapping[str, Any], resolution_um: float = 0.0) -> str | None:
    """Why a design is worse than the defaults in simulation, or ``None`` if it is not: its run not healthy, its
    circular test not completed, or a mean contour error larger than the defaults' by more than ``resolution_um``
    (the table encoder's noise: a smaller difference is not one the measurement resolves) on the trajectory (where
    the defaults ran healthy) or on the circular test."""
    key = "contour_error_mean_um"
    if not run.get("healthy"):
        return "its run of the trajectory is not healthy"
    if circle.get("status") != "completed" or circle.get(key) is None:
        return "its circular test did not complete"
    if default_run.get("healthy") and float(run[key]) > float(default_run[key]) + resolution_um:
        return (f"its mean contour error on the trajectory, {run[key]:.4g} um, is larger than the defaults' "
                f"{default_run[key]:.4g} um")
    if default_circle.get(key) is not None and float(circle[key]) > float(default_circle[key]) + resolution_um:
        return (f"its mean contour error in the circular test, {circle[key]:.4g} um, is larger than the defaults' "
                f"{default_circle[key]:.4g} um (by more than the encoder noise, {resolution_um:.3g} um)")
    return None

"""A sweep: :func:`sweep`, the whole study, and what its points share."""

from __future__ import annotations

import dataclasses
import math
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.errors import ConfigError
from cosim.studies.sweep.points import apply_point, plant_model
from cosim.studies.sweep.pool import METRICS, run_points
from cosim.studies.sweep.table import GrowingTable, plot_sweep, write_table

if TYPE_CHECKING:
    from cosim.master.runner import RunConfig


def sweep(base: "RunConfig", points: list[dict[str, Any]], out: Path, workers: int | None = None,
          scheduler: str | None = None, keep_timeseries: bool = False, progress: bool = True,
          timeout_s: float | None = None, plot: bool = True, parquet: bool = False) -> list[dict[str, Any]]:
    """Run ``points`` over ``base`` and write the table (``sweep.csv``; ``sweep.parquet`` with ``parquet``) and,
    with ``plot``, the plot into ``out``.

    ``out`` is locked for the sweep (:class:`cosim.results.folder.ResultFolder`, in place): ``sweep.csv``
    grows as points finish, and ``summary.json`` says ``running`` until the sweep ends. ``timeout_s``
    bounds each point [s] (its worker process is killed).
    """
    from cosim.results.files import write_json_atomic
    from cosim.results.folder import ResultFolder

    if not points:
        raise ConfigError("the sweep has no points: give --grid or --random with --samples")
    if timeout_s is not None and not (math.isfinite(timeout_s) and timeout_s > 0):
        raise ConfigError(f"--timeout must be a positive number of seconds, got {timeout_s!r}")
    if parquet:
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise ConfigError("--parquet needs pyarrow: pip install pyarrow (sweep.csv has the same table)") from None
    fmt = base.timeseries_format if keep_timeseries else "none"
    model = plant_model(base.plant) if base.plant is not None else None
    if scheduler is not None:  # a scheduler that is not there is found before the previous sweep is touched
        from cosim.studies.sweep.pool import connect_scheduler

        connect_scheduler(scheduler).close()
    with ResultFolder(out, command="sweep", in_place=True) as folder:
        jobs = [(k, values, dataclasses.replace(apply_point(base, values, out / "runs" / f"{k:05d}", model),
                                                timeseries_format=fmt))
                for k, values in enumerate(points)]
        names = list(points[0])
        columns = ["index", *names, "status", "error", "warnings", *METRICS, "run_wall_s"]
        state = {"status": "running", "points": len(points), "finished": 0, "failed": 0,
                 "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "pid": os.getpid(), "swept": names,
                 "timeout_s": timeout_s, "table": "sweep.csv"}
        write_json_atomic(out / "summary.json", state)
        table = GrowingTable(out / "sweep.csv", columns)

        def finished(row: dict[str, Any]) -> None:
            table.append(row)
            state["finished"] += 1
            state["failed"] += row.get("status") != "completed"

        rows: list[dict[str, Any]] = []
        try:
            rows = run_points(jobs, workers=workers, scheduler=scheduler, progress=progress, timeout_s=timeout_s,
                              on_row=finished)
        except BaseException as exc:
            state.update(status="interrupted" if isinstance(exc, KeyboardInterrupt) else "failed",
                         error=str(exc) or type(exc).__name__)
            raise
        else:
            state["status"] = "completed" if state["failed"] == 0 else "completed with failed points"
            write_table(rows, out, parquet=parquet)
            if plot:
                plot_sweep(rows, names, out, context=describe_base(base, names))
        finally:
            table.close()
            if state["finished"] or state["status"] not in ("interrupted", "failed"):
                write_json_atomic(out / "summary.json", state)
                folder.commit()  # what finished is kept, also after an error or Ctrl-C
            # else: nothing finished, and the folder (left uncommitted) gets the previous sweep back
    return rows


def describe_base(base: "RunConfig", swept: list[str]) -> str:
    """What every point shares, for the plot's title: plant, controller, scenario, trajectory, fixed values."""
    plant = Path(base.plant).name if base.plant is not None else Path(base.fmu).name
    parts = [f"plant {plant}"]
    if "controller" not in swept:
        parts.append(f"controller {base.controller}")
    if "scenario" not in swept:
        parts.append(f"scenario {base.scenario}")
    parts.append(f"trajectory {base.trajectory}")
    fixed = [f"{k}={v}" for k, v in {**base.params, **{f"controller.{k}": v for k, v in base.controller_params.items()}}
             .items()]
    return ", ".join(parts) + (f"; {', '.join(fixed)}" if fixed else "")

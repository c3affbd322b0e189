"""The ``cosim sweep`` command line, and :func:`sweep`, the whole study."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.errors import ConfigError
from cosim.studies.sweep.points import (
    apply_point,
    grid_points,
    monte_carlo_points,
    plant_model,
    parse_axis,
    parse_distribution,
)
from cosim.studies.sweep.pool import METRICS, run_points
from cosim.studies.sweep.table import GrowingTable, plot_sweep, write_table

if TYPE_CHECKING:
    from cosim.master.runner import RunConfig


def sweep(base: "RunConfig", points: list[dict[str, Any]], out: Path, workers: int | None = None,
          scheduler: str | None = None, keep_timeseries: bool = False, progress: bool = True,
          timeout_s: float | None = None) -> list[dict[str, Any]]:
    """Run ``points`` over ``base`` and write the table and plots into ``out``.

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
    fmt = base.timeseries_format if keep_timeseries else "none"
    model = plant_model(base.plant) if base.plant is not None else None
    with ResultFolder(out, in_place=True) as folder:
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
            write_table(rows, out)
            plot_sweep(rows, names, out, context=describe_base(base, names))
        finally:
            table.close()
            write_json_atomic(out / "summary.json", state)
            folder.commit()  # what finished is kept, also after an error or Ctrl-C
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


def _description() -> str:
    import cosim.studies.sweep

    return cosim.studies.sweep.__doc__ + ("\nResults go to OUT (default sweep-results/): sweep.csv (one row per\n"
                                          "point, with its status and error), sweep.parquet where pyarrow is\n"
                                          "installed, and the plot sweep_contour_error_mean_mm.png.\n")


def register_cli(subparsers) -> None:
    p = subparsers.add_parser("sweep", help="grid or Monte-Carlo study over parameters, in parallel",
                              description=_description(), formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", type=Path, help="TOML file of the base run (as for cosim run)")
    p.add_argument("--fmu", type=Path, help="plant FMU of every point (default: the bundled XY table)")
    p.add_argument("--plant", type=Path, metavar="PLANT.toml",
                   help="plant description file instead of --fmu (see `cosim plant --help`)")
    p.add_argument("--controller", help="preset or .py file of every point (default ccc_dob)")
    p.add_argument("--trajectory", help="trajectory spec of every point, as for cosim run (default circle)")
    p.add_argument("--scenario", help="nominal, dc_disturbance or model_error (default nominal; sweepable)")
    p.add_argument("--step", type=float, dest="step_s", help="communication step [s] (default 0.001)")
    p.add_argument("--stop-time", type=float, dest="stop_time_s",
                   help="end of each run [s] (default: one pass of the trajectory)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="fixed plant parameter")
    p.add_argument("--controller-param", action="append", metavar="NAME=VALUE", help="fixed controller parameter")
    p.add_argument("--nominal", action="append", metavar="NAME=VALUE",
                   help="fixed controller nominal model or [mechanics] value")
    p.add_argument("--grid", action="append", metavar="NAME=VALUES", default=[],
                   help="a grid axis: NAME=v1,v2,... or NAME=start:stop:count (repeatable)")
    p.add_argument("--random", action="append", metavar="NAME=DIST", default=[],
                   help="a Monte-Carlo parameter: NAME=uniform:a:b or NAME=normal:mean:std (repeatable)")
    p.add_argument("--samples", type=int, default=64, help="Monte-Carlo sample count (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="Monte-Carlo seed (default %(default)s)")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core)")
    p.add_argument("--scheduler", help="address of a Dask scheduler (tcp://host:port) instead of local workers")
    p.add_argument("--keep-timeseries", action="store_true",
                   help="write every run's time series (OUT/runs/NNNNN/timeseries.csv)")
    p.add_argument("--timeout", type=float, dest="timeout_s", metavar="SECONDS",
                   help="end a point that runs longer than SECONDS (its worker process is killed; recorded as "
                        "timed out)")
    p.add_argument("--max-points", type=int, metavar="N", help="allow a sweep of more than 100000 points (up to N)")
    p.add_argument("--out", type=Path, default=Path("sweep-results"), metavar="OUT",
                   help="result folder: sweep.csv, sweep.parquet, the plot, runs/ (default %(default)s)")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from cosim.cli import choose_plant, load_config, parse_assignments
    from cosim.master.runner import RunConfig

    fields: dict[str, Any] = load_config(args.config) if args.config else {}
    for name in ("fmu", "plant", "controller", "trajectory", "scenario", "step_s", "stop_time_s"):
        if getattr(args, name) is not None:
            fields[name] = getattr(args, name)
    choose_plant(fields, args.fmu, args.plant)
    fields["nominal"] = {**fields.get("nominal", {}), **parse_assignments(args.nominal, "--nominal")}
    fields["params"] = {**fields.get("params", {}), **parse_assignments(args.param, "--param")}
    fields["controller_params"] = {**fields.get("controller_params", {}),
                                   **parse_assignments(args.controller_param, "--controller-param")}
    base = RunConfig(**fields)
    if args.grid and args.random:
        raise ConfigError("give --grid or --random, not both")
    if args.max_points is not None and args.max_points < 1:
        raise ConfigError(f"--max-points must be at least 1, got {args.max_points}")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be at least 1, got {args.workers}")
    if args.grid:
        points = grid_points([parse_axis(a, args.max_points) for a in args.grid], args.max_points)
    else:
        points = monte_carlo_points([parse_distribution(d) for d in args.random], args.samples, args.seed,
                                    args.max_points)
    t0 = time.perf_counter()
    rows = sweep(base, points, args.out, workers=args.workers, scheduler=args.scheduler,
                 keep_timeseries=args.keep_timeseries, timeout_s=args.timeout_s)
    wall = time.perf_counter() - t0
    failed = [r for r in rows if r["status"] != "completed"]
    print(f"{len(rows)} runs in {wall:.1f} s ({len(rows) / wall:.2f} runs/s), {len(failed)} failed -> "
          f"{args.out / 'sweep.csv'}")
    for r in failed[:10]:
        print(f"  run {r['index']} failed: {r['error']}", file=sys.stderr)
    return 1 if failed else 0

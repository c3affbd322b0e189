"""``cosim sweep``: a grid or Monte-Carlo study over parameters (:mod:`cosim.studies.sweep`)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from cosim.errors import ConfigError


def _description() -> str:
    import cosim.studies.sweep

    return cosim.studies.sweep.__doc__ + ("\nResults go to OUT (default results/sweep/): sweep.csv (one row per\n"
                                          "point, with its status and error), the plot\n"
                                          "sweep_contour_error_mean_um.png (--no-plot: none), and sweep.parquet\n"
                                          "with --parquet.\n")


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
    p.add_argument("--tuned", type=Path, metavar="FILE",
                   help="tuned.toml of `cosim tune`: its preset, tuned parameters and identified model "
                        "(--controller-param and controller.NAME grid axes override its parameters)")
    p.add_argument("--grid", action="append", metavar="NAME=VALUES", default=[],
                   help="a grid axis: NAME=v1,v2,... or NAME=start:stop:count (repeatable)")
    p.add_argument("--random", action="append", metavar="NAME=DIST", default=[],
                   help="a Monte-Carlo parameter: NAME=uniform:a:b or NAME=normal:mean:std (repeatable)")
    p.add_argument("--samples", type=int, default=64, help="Monte-Carlo sample count (default %(default)s)")
    p.add_argument("--seed", type=int, default=0, help="Monte-Carlo seed (default %(default)s)")
    p.add_argument("--workers", type=int, help="local worker processes (default: one per core; 0: the points run in "
                                               "this process, where a crashing FMU ends the sweep)")
    p.add_argument("--scheduler", help="address of a Dask scheduler (tcp://host:port) instead of local workers")
    p.add_argument("--keep-timeseries", action="store_true",
                   help="write every run's time series (OUT/runs/NNNNN/timeseries.csv)")
    p.add_argument("--timeout", type=float, dest="timeout_s", metavar="SECONDS",
                   help="end a point that runs longer than SECONDS (its worker process is killed; recorded as "
                        "timed out)")
    p.add_argument("--max-steps", type=int, dest="max_steps", metavar="N",
                   help="allow runs of more than 10^8 communication steps each (up to N)")
    p.add_argument("--no-plot", action="store_false", dest="plot", help="do not draw the sweep's plot")
    p.add_argument("--parquet", action="store_true", help="also write sweep.parquet (needs pyarrow)")
    p.add_argument("--max-points", type=int, metavar="N", help="allow a sweep of more than 100000 points (up to N)")
    p.add_argument("--out", type=Path, default=Path("results/sweep"), metavar="OUT",
                   help="result folder: sweep.csv, the plot, runs/ (default %(default)s)")
    p.set_defaults(func=_cmd_sweep)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from cosim.api.studies import sweep
    from cosim.config import choose_plant, load_config, parse_assignments

    fields: dict[str, Any] = load_config(args.config) if args.config else {}
    for name in ("fmu", "plant", "controller", "trajectory", "scenario", "step_s", "stop_time_s", "tuned",
                 "max_steps"):
        if getattr(args, name) is not None:
            fields[name] = getattr(args, name)
    choose_plant(fields, args.fmu, args.plant)
    fields["nominal"] = {**fields.get("nominal", {}), **parse_assignments(args.nominal, "--nominal")}
    fields["params"] = {**fields.get("params", {}), **parse_assignments(args.param, "--param")}
    fields["controller_params"] = {**fields.get("controller_params", {}),
                                   **parse_assignments(args.controller_param, "--controller-param")}
    if args.grid and args.random:
        raise ConfigError("give --grid or --random, not both")
    if args.max_points is not None and args.max_points < 1:
        raise ConfigError(f"--max-points must be at least 1, got {args.max_points}")
    if args.workers is not None and args.workers < 0:
        raise ConfigError(f"--workers must be 0 (in this process) or more, got {args.workers}")
    t0 = time.perf_counter()
    table = sweep(grid=args.grid, random=args.random, samples=args.samples, seed=args.seed,
                  max_points=args.max_points, workers=args.workers, scheduler=args.scheduler,
                  keep_timeseries=args.keep_timeseries, timeout_s=args.timeout_s, out=args.out, progress=True,
                  run_options=fields, plot=args.plot, parquet=args.parquet)
    wall = time.perf_counter() - t0
    rows, failed = table.rows, table.failed
    print(f"{len(rows)} runs in {wall:.1f} s ({len(rows) / wall:.2f} runs/s), {len(failed)} failed -> "
          f"{args.out / 'sweep.csv'}")
    for r in failed[:10]:
        print(f"  run {r['index']} failed: {r['error']}", file=sys.stderr)
    return 1 if failed else 0

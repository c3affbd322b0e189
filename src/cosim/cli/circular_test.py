"""``cosim circular-test``: the ISO 230-4 circular test (:mod:`cosim.studies.circular_test`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from cosim.errors import ConfigError
from cosim.api.studies import circular_test
from cosim.studies.circular_test import DEFAULT_ACCEL_M_S2, DEFAULT_FEED_M_S, DEFAULT_RADIUS_M, DEFAULT_RUN_IN_DEG


def register_cli(subparsers) -> None:
    p = subparsers.add_parser("circular-test", help="ISO 230-4 circular test with ballbar diagnostics",
                              description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--fmu", type=Path, help="plant FMU (default fmus/xytable.fmu)")
    p.add_argument("--plant", type=Path, metavar="PLANT.toml", help="plant description file (instead of --fmu)")
    p.add_argument("--controller", default="ccc_dob", help="preset or .py file (default %(default)s)")
    p.add_argument("--scenario", default="nominal", help="nominal, dc_disturbance or model_error (default %(default)s)")
    p.add_argument("--radius-mm", type=float, default=DEFAULT_RADIUS_M * 1e3, help="radius [mm] (default %(default)g)")
    p.add_argument("--centre-mm", default="0,0", metavar="X,Y", help="centre [mm] (default %(default)s)")
    p.add_argument("--feed-mm-s", type=float, default=DEFAULT_FEED_M_S * 1e3,
                   help="programmed feed [mm/s] (default %(default)g)")
    p.add_argument("--accel", type=float, default=DEFAULT_ACCEL_M_S2,
                   help="path acceleration of the feed ramp [m/s²] (default %(default)g)")
    p.add_argument("--jerk", help="jerk limit of the feed ramp [m/s³], or none (default: that of cosim's "
                                  "trajectories)")
    p.add_argument("--start-angle-deg", type=float, default=0.0, help="start point's polar angle (default 0)")
    p.add_argument("--run-in-deg", type=float, default=DEFAULT_RUN_IN_DEG,
                   help="arc travelled before the evaluation [deg] (default %(default)g)")
    p.add_argument("--revolutions", type=int, default=1, help="revolutions evaluated per direction (default 1)")
    p.add_argument("--directions", default="cw,ccw", help="cw, ccw or cw,ccw (default %(default)s)")
    p.add_argument("--cyclic-period-mm", type=float,
                   help="period of the cyclic error looked for along each axis [mm] (default: the nominal lead)")
    p.add_argument("--polar-scale-um", type=float, help="µm per division of the polar plot (default: from the data)")
    p.add_argument("--step", type=float, default=1e-3, dest="step_s", help="communication step [s] (default 0.001)")
    p.add_argument("--controller-sample-time", type=float, dest="controller_sample_time_s",
                   help="controller sample time [s], a whole multiple of --step")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="plant parameter (repeatable)")
    p.add_argument("--controller-param", action="append", metavar="NAME=VALUE", help="controller parameter")
    p.add_argument("--nominal", action="append", metavar="NAME=VALUE", help="controller nominal model")
    p.add_argument("--tuned", type=Path, metavar="FILE",
                   help="tuned.toml of `cosim tune`: its preset, tuned parameters and identified model "
                        "(--controller-param overrides a parameter)")
    p.add_argument("--out", type=Path, default=Path("results/circular-test"), help="output folder (default %(default)s)")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG plots")
    p.add_argument("--isolate", action="store_true", help="run the FMU in a separate process")
    p.add_argument("--timeout", type=float, dest="timeout_s", metavar="SECONDS", help="with --isolate: wall-clock "
                                                                                      "limit of each run")
    p.add_argument("--max-steps", type=int, dest="max_steps", metavar="N",
                   help="allow a test of more than 10^7 communication steps, all directions together (up to N)")
    p.set_defaults(func=_cmd_circular_test)


def _cmd_circular_test(args: argparse.Namespace) -> int:
    from cosim.config import parse_assignments

    if args.fmu is not None and args.plant is not None:
        raise ConfigError("give either --fmu or --plant (the plant file names its FMUs), not both")
    try:
        centre = tuple(float(v) * 1e-3 for v in args.centre_mm.split(","))
    except ValueError:
        centre = ()
    if len(centre) != 2 or not all(math.isfinite(c) for c in centre):
        raise ConfigError(f"--centre-mm expects X,Y in mm, got {args.centre_mm!r}")
    result = circular_test(
        fmu=args.fmu, plant=args.plant, controller=args.controller, scenario=args.scenario, step_s=args.step_s,
        controller_sample_time_s=args.controller_sample_time_s, params=parse_assignments(args.param, "--param"),
        controller_params=parse_assignments(args.controller_param, "--controller-param"),
        nominal=parse_assignments(args.nominal, "--nominal"), tuned=args.tuned, plot=not args.no_plot,
        isolate=args.isolate,
        timeout_s=args.timeout_s, out=args.out, radius_m=args.radius_mm * 1e-3, centre_m=centre,
        feed_m_s=args.feed_mm_s * 1e-3, accel_m_s2=args.accel, jerk_m_s3=_jerk(args.jerk),
        start_angle_deg=args.start_angle_deg, run_in_deg=args.run_in_deg, revolutions=args.revolutions,
        directions=tuple(d.strip().lower() for d in args.directions.split(",") if d.strip()),
        cyclic_period_m=None if args.cyclic_period_mm is None else args.cyclic_period_mm * 1e-3,
        polar_scale_um=args.polar_scale_um, progress=True, max_steps=args.max_steps)
    print(result.table())
    if result.exit_code != 0:
        print(f"cosim: error: {result.error}; the runs so far are in {result.out}", file=sys.stderr)
    else:
        print(f"-> {result.out / 'circular_test.json'}")
    return result.exit_code


def _jerk(text: str | None) -> float | str | None:
    if text is None or text.strip().lower() in ("none", "off", "inf"):
        return None if text is None else "none"
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"--jerk expects a number of m/s³ or none, got {text!r}") from None

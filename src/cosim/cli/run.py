"""``cosim run``: one co-simulation into a result folder (:func:`cosim.master.runner.run`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from cosim.config import choose_plant, load_config, parse_assignments


def _add_run_parser(sub) -> None:
    p = sub.add_parser("run", help="run one co-simulation and write its result directory",
                       description="Step an FMI 2.0 or 3.0 Co-Simulation plant FMU with a controller at a fixed "
                                   "communication step and write timeseries.csv, summary.json and plots.")
    p.add_argument("--fmu", type=Path, help="plant FMU (default: the bundled XY table, fmus/xytable.fmu)")
    p.add_argument("--plant", type=Path, metavar="PLANT.toml",
                   help="plant description file: vendor FMU(s), signal map with units, nominal model "
                        "(instead of --fmu; see `cosim plant --help`)")
    p.add_argument("--controller", help="preset (p, ccc, ccc_dob, 2dof), a path to a .py file, or none "
                                        "for open loop (default ccc_dob)")
    p.add_argument("--trajectory", help="trajectory spec, e.g. circle, 'circle:radius=0.01', square, a .csv "
                                        "or G-code file (default circle)")
    p.add_argument("--scenario", help="nominal, dc_disturbance or model_error (default nominal)")
    p.add_argument("--step", type=float, dest="step_s", help="communication step [s] (default 0.001)")
    p.add_argument("--stop-time", type=float, dest="stop_time_s",
                   help="end of the run [s] (default: one pass of the trajectory)")
    p.add_argument("--controller-sample-time", type=float, dest="controller_sample_time_s",
                   help="controller sample time [s], a whole multiple of --step (default: --step)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="plant parameter or start value "
                                                                           "(repeatable), e.g. nonlinear=false")
    p.add_argument("--controller-param", action="append", metavar="NAME=VALUE",
                   help="controller gain or filter parameter (repeatable), e.g. tau_s=0.01")
    p.add_argument("--nominal", action="append", metavar="NAME=VALUE",
                   help="controller nominal model (J_x, B_x, K_x, ..., lead_mm_per_rev) and known mechanics "
                        "([mechanics] keys, e.g. coulomb_friction_x_N=40)")
    p.add_argument("--identified", type=Path, metavar="FILE",
                   help="identified.toml of `cosim identify`: the controller's nominal model and mechanics "
                        "(instead of the canonical model or the plant file's [nominal]; --nominal applies on top)")
    p.add_argument("--tuned", type=Path, metavar="FILE",
                   help="tuned.toml of `cosim tune`: its preset, tuned parameters and identified model "
                        "(--controller-param overrides a parameter; not with --identified)")
    p.add_argument("--input", type=Path, dest="input_csv", help="open-loop inputs, FMI Cross-Check CSV layout")
    p.add_argument("--out", type=Path, help="result directory (default results/run)")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG plots")
    p.add_argument("--timeseries", choices=("csv", "npy", "none"), dest="timeseries_format",
                   help="time-series file: csv (default), npy (binary, cheapest per step) or none")
    p.add_argument("--isolate", action="store_true",
                   help="run the FMU in a separate process, so that its crash or hang is reported as an error "
                        "with the results so far kept (use it for FMUs you do not trust; 35-150 us more per step)")
    p.add_argument("--timeout", type=float, dest="timeout_s", metavar="SECONDS",
                   help="with --isolate: stop the run after SECONDS of wall-clock time, a hung FMU or controller "
                        "included (exit code 10)")
    p.add_argument("--interface", choices=("cs", "me"),
                   help="me: run the FMU's Model Exchange interface (CVode inside each step) although it has "
                        "Co-Simulation too; default: Co-Simulation where there is one (ME-only FMUs run as ME)")
    p.add_argument("--tolerance", type=float, metavar="REL",
                   help="relative tolerance of the Model Exchange solver (default 1e-6)")
    p.add_argument("--max-steps", type=int, dest="max_steps", metavar="N",
                   help="allow a run of more than 10^8 communication steps (up to N)")
    p.add_argument("--config", type=Path, help="TOML file holding any of these options (flags override it)")
    p.set_defaults(func=_cmd_run)


def _cmd_run(args: argparse.Namespace) -> int:
    from cosim.api.simulate import simulate

    fields: dict[str, Any] = load_config(args.config) if args.config else {}
    for name in ("fmu", "plant", "controller", "trajectory", "scenario", "step_s", "stop_time_s",
                 "controller_sample_time_s", "input_csv", "out", "timeseries_format", "timeout_s", "max_steps",
                 "identified", "interface", "tolerance", "tuned"):
        value = getattr(args, name)
        if value is not None:
            fields[name] = value
    if args.isolate:
        fields["isolate"] = True
    for option, field in (("param", "params"), ("controller_param", "controller_params"), ("nominal", "nominal")):
        given = parse_assignments(getattr(args, option), f"--{option.replace('_', '-')}")
        fields[field] = {**fields.get(field, {}), **given}
    if args.no_plot:
        fields["plot"] = False
    choose_plant(fields, args.fmu, args.plant)
    fields.setdefault("out", Path("results/run"))
    if "timeseries_format" in fields:
        fields["timeseries"] = fields.pop("timeseries_format")
    result = simulate(**fields, progress=True)
    s = result.summary
    if result.ok or s.get("rows_written"):  # a run that recorded nothing has no result to point to
        print(f"{s['steps']} steps of {s['step_size_s']:g} s in {s['wall_time_s']:.2f} s -> {result.out}")
    if _finite(s.get("contour_error_mean_mm")):
        print(f"tracking error mean {s['tracking_error_mean_mm'] * 1e3:.3f} um, max "
              f"{s['tracking_error_max_mm'] * 1e3:.3f} um; contour error mean "
              f"{s['contour_error_mean_mm'] * 1e3:.3f} um, max {s['contour_error_max_mm'] * 1e3:.3f} um")
        if _finite(s.get("contour_error_true_mean_mm")):
            print(f"tool point (x_true, y_true): contour error mean {s['contour_error_true_mean_mm'] * 1e3:.3f} um, "
                  f"max {s['contour_error_true_max_mm'] * 1e3:.3f} um")
    elif s.get("controller") is not None and result.ok:
        print("no sample fell in the error window (the motion after the dwell): no error statistics")
    if s.get("plots_not_drawn") and result.ok:
        print(f"no plots: {s['plots_not_drawn']}")
    if not result.ok:
        print(f"cosim: error: {result.error}", file=sys.stderr)
        if result.kept_previous:
            kept = f"no step was recorded; {result.out} holds the previous result, untouched"
        elif s.get("rows_written"):
            kept = f"the results up to t = {s['last_time_s']:.9g} s are in {result.out}"
        else:
            kept = f"no step was recorded; {result.out / 'summary.json'} says why"
        print(f"cosim: {kept}", file=sys.stderr)
    return result.exit_code


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)

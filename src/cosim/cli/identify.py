"""``cosim identify``: run the experiments on a plant (FMU or plant file) and write what they measured."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from cosim.errors import ConfigError


def _handler(args: argparse.Namespace) -> int:
    from cosim.api.identify import identify
    from cosim.config import parse_assignments

    if args.fmu is not None and args.plant is not None:
        raise ConfigError("give either --fmu FMU or --plant PLANT.toml, not both")
    identified = identify(fmu=args.fmu, plant=args.plant, params=parse_assignments(args.param, "--param"),
                          nominal=parse_assignments(args.nominal, "--nominal"), axes=args.axes,
                          travel_m=args.travel, step_s=args.step, excitation_fraction=args.excitation,
                          jog_accel_m_s2=args.jog_accel,
                          loop_bandwidth_Hz=args.loop_bandwidth, out=args.out, plot=not args.no_plot,
                          max_steps=args.max_steps, isolate=args.isolate, timeout_s=args.timeout_s)
    print(identified.text, end="")
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``cosim identify`` to the command line."""
    p = subparsers.add_parser(
        "identify", help="measure J, B, friction, the first resonance and the encoder by experiments on the plant",
        description="Runs a rest, constant-velocity jogs in both directions and a multisine on each axis through "
                    "the master, using only the plant's commands and measurements, and writes identified.toml "
                    "([nominal] and [mechanics] in the plant-file format), identified.json (every number with its "
                    "uncertainty) and plots. K, the lead and u_max come from the prior nominal model (the plant "
                    "file's [nominal], or the canonical one with --nominal overrides).")
    p.add_argument("--fmu", type=Path,
                   help="plant FMU with cosim's signal names (u_x, x, theta_x, ...); default: the bundled xytable.fmu")
    p.add_argument("--plant", type=Path, metavar="PLANT.toml", help="plant description file (instead of --fmu)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="plant parameter (repeatable)")
    p.add_argument("--nominal", action="append", metavar="NAME=VALUE",
                   help="prior nominal model (K_x, lead_mm_per_rev, u_max are taken as true; J, B size the loop)")
    p.add_argument("--axes", default="x,y", help="axes to identify (default x,y)")
    p.add_argument("--travel", type=float, default=0.1, metavar="M",
                   help="travel the experiments may use, centred on the start position [m] (default 0.1)")
    p.add_argument("--step", type=float, default=1e-3, help="communication step and sample time [s] (default 0.001)")
    p.add_argument("--excitation", type=float, default=None, metavar="FRACTION",
                   help="RMS of the multisine as a fraction of u_max (default: what gives the prior model an RMS "
                        "acceleration of 0.05 m/s^2, within 0.0005-0.1)")
    p.add_argument("--jog-accel", type=float, default=None, metavar="M_S2",
                   help="acceleration of the jogs [m/s^2] (default: a fifth of what u_max gives the prior model, "
                        "at most 2)")
    p.add_argument("--loop-bandwidth", type=float, default=8.0, metavar="HZ",
                   help="bandwidth of the experiment's position loop [Hz] (default 8)")
    p.add_argument("--isolate", action="store_true",
                   help="run the FMU in a separate process, so that its crash or hang is reported as an error "
                        "(use it for FMUs you do not trust)")
    p.add_argument("--timeout", type=float, dest="timeout_s", metavar="SECONDS",
                   help="with --isolate: stop an axis's experiment after SECONDS of wall-clock time (exit code 10)")
    p.add_argument("--max-steps", type=int, dest="max_steps", metavar="N",
                   help="allow an axis's experiment of more than 10^6 communication steps (up to N)")
    p.add_argument("--out", type=Path, default=Path("results/identify"), help="output folder (default %(default)s)")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG plots")
    p.set_defaults(func=_handler)

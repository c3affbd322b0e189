"""``cosim tune``: design a preset for the plant to stated margins, prove it in simulation, write tuned.toml."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from cosim.errors import ConfigError, TuningError


def _handler(args: argparse.Namespace) -> int:
    from cosim.api.tune import summary_text, tune
    from cosim.config import parse_assignments

    if args.fmu is not None and args.plant is not None:
        raise ConfigError("give either --fmu FMU or --plant PLANT.toml, not both")
    try:
        tuned = tune(fmu=args.fmu, plant=args.plant, controller=args.controller,
                     params=parse_assignments(args.param, "--param"),
                     nominal=parse_assignments(args.nominal, "--nominal"), identified=args.identified,
                     trajectory=args.trajectory, step_s=args.step, out=args.out, progress=True)
    except TuningError:
        written = args.out / "tuned.json"
        if written.is_file():
            print(summary_text(json.loads(written.read_text())), end="")
        raise
    print(tuned.text, end="")
    print(f"-> {args.out / 'tuned.toml'}")
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``cosim tune`` to the command line."""
    p = subparsers.add_parser(
        "tune", help="design a preset for the plant to stated margins and prove it in simulation",
        description="Identifies the plant (unless --identified is given), designs the preset's bandwidth, observer "
                    "(Q-filter time constant and shape, the identified dead time in its nominal model), CCC gain and "
                    "feedforward advance per axis, with a local search in simulation, so that both "
                    "axes meet a gain margin of 6 dB, a phase margin of 40 deg and a modulus margin of 0.5 on the "
                    "identified model and on the measured frequency response, and proves the best design on the "
                    "plant itself (the trajectory and a circular test) against the preset's defaults. Writes "
                    "tuned.toml (for `cosim run --tuned`), tuned.json (margins, choices, figures before and after) "
                    "and plots. Exit code 16 with the reason when no design meets the margins and beats the defaults.")
    p.add_argument("--fmu", type=Path, help="plant FMU with cosim's signal names (default: the bundled XY table)")
    p.add_argument("--plant", type=Path, metavar="PLANT.toml", help="plant description file (instead of --fmu)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="plant parameter (repeatable)")
    p.add_argument("--nominal", action="append", metavar="NAME=VALUE",
                   help="prior nominal model for the identification (K_x, lead_mm_per_rev, u_max are taken as true)")
    p.add_argument("--identified", type=Path, metavar="FILE",
                   help="identified.toml of `cosim identify` to tune on (its frequency_response.npz beside it is the "
                        "measurement); default: identify first")
    p.add_argument("--controller", default="2dof", choices=("p", "ccc", "ccc_dob", "2dof"),
                   help="preset to tune (default 2dof)")
    p.add_argument("--trajectory", default="circle", metavar="SPEC",
                   help="trajectory the design is proved on (default circle, the canonical circle)")
    p.add_argument("--step", type=float, default=1e-3, help="communication step and sample time [s] (default 0.001)")
    p.add_argument("--out", type=Path, default=Path("results/tune"), help="output folder (default %(default)s)")
    p.set_defaults(func=_handler)

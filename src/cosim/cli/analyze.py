"""``cosim analyze``: the sampled loop of the implemented controller (:mod:`cosim.analysis`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from cosim.analysis.analysis import _parse_params, format_report, run_analysis
from cosim.errors import ConfigError


def _handler(args: argparse.Namespace) -> int:
    inertia = tuple(float(v) for v in args.inertia_range)
    if not (0 < inertia[0] <= 1.0 <= inertia[1]):
        raise ConfigError(f"--inertia-range must satisfy 0 < LOW <= 1 <= HIGH, got {inertia}")
    stiffness = tuple(float(v) for v in args.stiffness_range)
    nominal, resolution = None, args.encoder_resolution
    if args.identified is not None:
        from cosim.control.identified import load_identified
        from cosim.identification.report import identified_encoder_resolution

        nominal = load_identified(args.identified)
        if resolution is None:
            resolution = identified_encoder_resolution(args.identified)
    report = run_analysis(args.controller, args.step, 1e-6 if resolution is None else resolution,
                          _parse_params(args.param), Path(args.out) if args.out else None, args.noise_budget, inertia,
                          compliance=args.compliance, stiffness_range=stiffness, nominal=nominal)
    print(format_report(report), end="")
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``cosim analyze`` to the command line."""
    parser = subparsers.add_parser(
        "analyze", help="frequency responses, robustness and noise of the discrete controller; suggests tau",
        description="Plots |Q|, |1-Q|, |S|, |T|, G_up, G_dp of the implemented discrete controller for the "
                    "nominal plant and J,B scaled 0.8-1.5, reports the robust-stability range over J/Jn, the "
                    "encoder-noise gain to the command, and suggests the Q-filter time constant tau.")
    parser.add_argument("--controller", default="ccc_dob", help="preset name (default ccc_dob)")
    parser.add_argument("--step", type=float, default=1e-3, help="controller sample time [s] (default 0.001)")
    parser.add_argument("--encoder-resolution", type=float, default=None,
                        help="position measurement resolution [m] (default: identified.json's beside --identified, "
                             "else 1e-6)")
    parser.add_argument("--identified", type=Path, metavar="FILE",
                        help="identified.toml of `cosim identify`: nominal model, and the screws from its mechanics "
                             "(compliance evaluation off where they are unknown)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="controller parameter (e.g. tau_s=0.004) or nominal-model key (J_x, B_y, ...)")
    parser.add_argument("--noise-budget", type=float, default=0.01,
                        help="allowed RMS command noise from the encoder, as a fraction of the command limit "
                             "(default 0.01)")
    parser.add_argument("--inertia-range", type=float, nargs=2, default=(0.5, 2.0), metavar=("LOW", "HIGH"),
                        help="J/Jn range over which the suggested tau must keep the loop stable (default 0.5 2)")
    parser.add_argument("--compliance", action=argparse.BooleanOptionalAction, default=True,
                        help="also evaluate the loop on the two-mass plant of a compliant screw (default on; "
                             "screw from --param table_mass_x=20 screw_stiffness_x=7e6 screw_damping_x=1100, "
                             "y: 8, 3e6, 470: the bundled table's ~100 Hz axial mode)")
    parser.add_argument("--stiffness-range", type=float, nargs=2, default=(0.5, 2.0), metavar=("LOW", "HIGH"),
                        help="screw stiffness / identified over which the suggested tau must keep the loop stable "
                             "at half the identified damping (default 0.5 2: mode frequency -29 %% to +41 %%)")
    parser.add_argument("--out", default=None, metavar="DIR", help="write PNG plots, analysis.txt/.json here")
    parser.set_defaults(func=_handler)

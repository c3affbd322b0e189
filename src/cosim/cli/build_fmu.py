"""``cosim build-fmu``: compile a model folder into an FMU (:mod:`cosim.fmi.build`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.fmi.build import build_fmu, default_fmus_dir, default_out_path


def _handle_build_fmu(args: argparse.Namespace) -> int:
    model_dir = Path(args.model_dir) if args.model_dir else default_fmus_dir() / "xytable"
    suffix = "-fmi3" if str(args.fmi_version).startswith("3") else "-me" if args.model_exchange else ""
    out_path = Path(args.out) if args.out else default_out_path(model_dir, suffix)
    framework_dir = Path(args.framework) if args.framework else None
    path = build_fmu(model_dir, out_path, framework_dir=framework_dir, fmi_version=str(args.fmi_version),
                     model_exchange=args.model_exchange)
    print(f"built {path}")
    return 0


def register_cli(subparsers: argparse._SubParsersAction) -> None:
    """Add ``build-fmu [MODEL_DIR] [--out FMU] [--framework DIR]`` to the ``cosim`` command line."""
    parser = subparsers.add_parser(
        "build-fmu", help="compile a model folder in fmus/ into an FMI 2.0 or 3.0 Co-Simulation FMU",
        description="Compile a model folder (model.c, model.h, modelDescription.xml) with the shared FMI "
                    "framework using gcc and package it as an FMU with its sources inside.")
    parser.add_argument("--fmi-version", default="2", choices=["2", "3", "2.0", "3.0"],
                        help="FMI version of the FMU (default 2; 3 generates the FMI 3.0 description from the "
                             "folder's FMI 2.0 one and writes MODEL_DIR-fmi3.fmu)")
    parser.add_argument("--model-exchange", action="store_true",
                        help="export FMI 2.0 Model Exchange too (CS + ME in one FMU, MODEL_DIR-me.fmu); the model "
                             "defines fmu_model_derivatives and fmu_model_nominals")
    parser.add_argument("model_dir", nargs="?", metavar="MODEL_DIR",
                        help="model folder (default: the bundled plant's sources, fmus/xytable of the "
                             "checkout or of the installed package)")
    parser.add_argument("--out", metavar="FMU", help="FMU file to write (default: MODEL_DIR.fmu beside MODEL_DIR; "
                                                     "for the installed package's sources ./xytable.fmu)")
    parser.add_argument("--framework", metavar="DIR",
                        help="framework folder (default: MODEL_DIR/../framework or the repository's)")
    parser.set_defaults(func=_handle_build_fmu)

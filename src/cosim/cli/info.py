"""``cosim info``: an FMU's model description."""

from __future__ import annotations

import argparse
from pathlib import Path


def _add_info_parser(sub) -> None:
    p = sub.add_parser("info", help="print an FMU's variables, units and capabilities",
                       description="Print an FMU's model description: capabilities, default experiment, and every "
                                   "variable with causality, variability, type, start value, unit and description.")
    given = p.add_mutually_exclusive_group()
    given.add_argument("--fmu", type=Path, metavar="FMU", help="the .fmu file to describe (default: the bundled "
                       "xytable.fmu)")
    given.add_argument("--ssp", type=Path, metavar="SSP", help="an SSP system structure (.ssp archive or bare .ssd) "
                       "to describe: its systems, components, connectors with units, parameter sets")
    p.set_defaults(func=_cmd_info)


def _cmd_info(args: argparse.Namespace) -> int:
    from cosim.bundled_files import bundled_fmu
    from cosim.fmi import FmuArchive

    if args.ssp is not None:
        from cosim.plants.ssp.info import ssp_info_text

        print(ssp_info_text(args.ssp))
        return 0
    if args.fmu is None:
        args.fmu = bundled_fmu()
    with FmuArchive(args.fmu, runnable=False) as archive:  # described even if it cannot run here
        print(archive.info_text())
    return 0

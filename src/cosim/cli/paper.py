"""``cosim paper``: the paper's Table 1 and figures (:mod:`cosim.studies.paper`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from cosim.bundled_files import bundled_fmu
from cosim.studies.paper import __doc__ as PAPER_DOC, paper, update_readme


def register_cli(subparsers) -> None:
    p = subparsers.add_parser("paper", help="regenerate the paper's Table 1 and Figs. 4-9, with 2dof beside them",
                              description=PAPER_DOC)
    p.add_argument("--fmu", type=Path, help="plant FMU (default: the bundled xytable.fmu)")
    p.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder (default %(default)s)")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: all cores)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--readme", type=Path, help="also write the table and a figure into this README")
    p.set_defaults(func=_cmd_paper)


def _cmd_paper(args: argparse.Namespace) -> int:
    from cosim.fmi import FmuArchive

    if args.fmu is None:
        args.fmu = bundled_fmu()
    FmuArchive(args.fmu).close()  # report a bad FMU once, before starting the workers
    results = paper(args.fmu, args.out, args.jobs, figures=not args.no_figures)
    if args.readme is not None:
        update_readme(args.readme, args.out, results)
    failed = [s for s, r in results.items() if r.get("status") != "completed"]
    for spec in failed:
        print(f"cosim: error: {spec.folder} failed: {results[spec].get('error')}")
    print(f"wrote {args.out / 'table1.csv'}, {args.out / 'table1.md'} and the figures")
    return 1 if failed else 0

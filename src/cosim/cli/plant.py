"""``cosim plant``: write a starting plant file for an FMU (``--template``) or check one (``--check``)."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from cosim.errors import ConfigError
from cosim.plants.plantfile.loader import load_plant_file
from cosim.plants.plantfile.template import template_text



def register_cli(subparsers) -> None:
    """Add ``cosim plant`` (``--fmu FMU --template`` and ``--check PLANT.toml``)."""
    p = subparsers.add_parser("plant", help="write a plant description for a vendor FMU, or check one",
                              description="Plant description files map a vendor FMU's variables and units onto "
                                          "the controller's signals (cosim run --plant PLANT.toml).")
    p.add_argument("--fmu", type=Path, help="the FMU to describe (with --template)")
    p.add_argument("--ssp", type=Path, help="an SSP system (.ssp or .ssd) to describe instead of --fmu (with --template)")
    p.add_argument("--system", metavar="PATH", help="with --ssp: the sub-system to describe (default the root)")
    p.add_argument("--template", action="store_true", help="print a starting plant file for --fmu")
    p.add_argument("--out", type=Path, help="write the template to this file instead of printing it")
    p.add_argument("--force", action="store_true", help="with --out: replace an existing file")
    p.add_argument("--check", type=Path, metavar="PLANT.toml", help="validate a plant file and print its mapping")
    p.set_defaults(func=_cmd_plant)


def _cmd_plant(args: argparse.Namespace) -> int:
    if args.check is not None:
        with load_plant_file(args.check) as plant:
            print(plant.mapping_text())
        print("plant file OK")
        return 0
    if args.system is not None and args.ssp is None:
        raise ConfigError("--system selects a system of an SSP: give --ssp FILE.ssp")
    if args.template and args.ssp is not None:
        if args.fmu is not None:
            raise ConfigError("give --fmu or --ssp, not both")
        return _write_template(args, args.ssp, lambda entry: template_text(None, entry, ssp=args.ssp,
                                                                            system=args.system))
    if not args.template or args.fmu is None:
        raise ConfigError("use `cosim plant --fmu FMU --template [--out PLANT.toml]`, `cosim plant --ssp SYSTEM.ssp "
                          "--template`, or `cosim plant --check PLANT.toml`")
    _warn_if_not_runnable(args.fmu)
    return _write_template(args, args.fmu, lambda entry: template_text(args.fmu, entry))


def _write_template(args: argparse.Namespace, source: Path, text_for) -> int:
    if args.out is not None:
        entry = os.path.relpath(Path(source).resolve(), Path(args.out).resolve().parent)
        text = text_for(Path(entry).as_posix())
        _write_new(Path(args.out), text, args.force)
        print(f"wrote {args.out}")
    else:
        sys.stdout.write(text_for(Path(source).resolve().as_posix()))
    return 0


def _write_new(path: Path, text: str, force: bool) -> None:
    """Write ``text`` to ``path``; an existing file (a plant file being filled in) only with ``force``."""
    from cosim.errors import OutputError

    if path.is_dir():
        raise ConfigError(f"--out {path} is a folder: give the plant file to write, e.g. {path / 'plant.toml'}")
    try:
        with path.open("w" if force else "x", encoding="utf-8") as fh:
            fh.write(text)
    except FileExistsError:
        raise ConfigError(f"--out {path} exists: a template would replace it (and what was filled in); give "
                          "another file, or --force to replace it") from None
    except OSError as exc:
        raise OutputError.from_os_error(exc, path) from exc


def _warn_if_not_runnable(fmu: Path) -> None:
    from cosim.fmi import FmuArchive

    with FmuArchive(fmu, runnable=False) as archive:
        for problem in archive.run_problems:
            print(f"cosim: warning: {archive.path.name} cannot run here: {problem}", file=sys.stderr)

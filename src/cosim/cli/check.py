"""The ``cosim check`` command line."""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Sequence

from cosim.errors import ConfigError

from cosim.studies.check.cases import discover_cases
from cosim.studies.check.limits import rewrite_limits, suggested_limits_toml
from cosim.studies.check.reports import format_table, junit_xml, markdown_summary
from cosim.studies.check.runs import check_into

#: Exit code of ``cosim check`` when a case fails (bad case files raise ConfigError, exit code 2).
EXIT_FAILED = 1


#: Default result folder of ``cosim check``.
DEFAULT_OUT = Path("results") / "check"


def optional_file(text: str) -> Path | None:
    """An output file option; an empty value (e.g. an unset ``$GITHUB_STEP_SUMMARY``) means none."""
    return Path(text) if text.strip() else None


def check_writable(path: Path | None, option: str) -> None:
    """:class:`ConfigError` now, before any case runs, if ``path`` could not be written later."""
    if path is None:
        return
    if path.is_dir():
        raise ConfigError(f"{option} {path} is a folder; give a file name (an empty value writes none)")
    if path.exists():
        if not os.access(path, os.W_OK):
            raise ConfigError(f"{option} {path}: the file is not writable")
        return
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"{option} {path}: cannot create it under {parent} (not a writable folder)")


def _write_report(path: Path, option: str, text: str, append: bool) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a" if append else "w") as fh:
            fh.write(text)
    except OSError as exc:
        raise ConfigError(f"{option} {path}: cannot write the report ({exc.strerror or exc}); the results of the "
                          "cases are in the table above and in the result folder") from exc


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``cosim check``."""
    parser.add_argument("cases", nargs="*", type=Path, metavar="CASES",
                        help="case files or folders of case files (default ci)")
    parser.add_argument("--junit", type=optional_file, metavar="FILE",
                        help="write a JUnit XML report (one test case per case); an empty FILE writes none")
    parser.add_argument("--summary", type=optional_file, metavar="FILE",
                        help="append a Markdown report to FILE (e.g. \"$GITHUB_STEP_SUMMARY\"); an empty FILE "
                             "(the variable unset, outside GitHub) writes none")
    parser.add_argument("--update", action="store_true",
                        help="rewrite the golden files from these runs (limits are still checked)")
    parser.add_argument("--update-limits", action="store_true",
                        help="rewrite the limits in the case files as bands around these runs' measurements "
                             "(the band rule of docs/check.md; tools/check_bands.py adds the perturbation spreads)")
    parser.add_argument("--jobs", "-j", type=int, metavar="N", help="parallel runs (default: the number of cores)")
    parser.add_argument("--out", type=Path, metavar="DIR",
                        help=f"result folder; each case writes DIR/CASE (default {DEFAULT_OUT})")
    parser.add_argument("-k", dest="pattern", metavar="PATTERN",
                        help="only cases whose name contains PATTERN (or matches it, with * ? [)")


def register_cli(subparsers) -> None:
    """Add ``cosim check`` to the ``cosim`` command line."""
    parser = subparsers.add_parser(
        "check", help="run the reference cases and compare them with their limits and golden results",
        description="Run reference cases (TOML files, see ci/README.md) in parallel, compare summary metrics "
                    "with their limits and time series with golden files within a band, print a table, "
                    "and exit 1 if any case fails.")
    add_arguments(parser)
    parser.set_defaults(func=handler)


def handler(args: argparse.Namespace) -> int:
    """Run ``cosim check``; returns 0 when every case passes, :data:`EXIT_FAILED` otherwise."""
    cases = discover_cases(args.cases or [Path("ci")], args.pattern)
    check_writable(args.junit, "--junit")
    check_writable(args.summary, "--summary")
    out = args.out or DEFAULT_OUT
    started = time.perf_counter()
    results = check_into(cases, out, args.jobs, args.update)
    elapsed = time.perf_counter() - started
    print(format_table(results))
    print(f"{len(cases)} cases in {elapsed:.1f} s; results in {out}")
    if args.update_limits:
        for case, result in zip(cases, results):
            if result.error is None:
                changed = rewrite_limits(case.path, result.limits)
                print(f"{case.path}: {changed} limits rewritten")
    elif args.update:
        print("\nGolden files rewritten; limits are rewritten only with --update-limits. The band rule gives:")
        for result in results:
            if result.limits:
                print("\n" + suggested_limits_toml(result))
    if args.junit:
        _write_report(args.junit, "--junit", junit_xml(results), append=False)
    if args.summary:  # GitHub's job summary file is appended to
        _write_report(args.summary, "--summary", markdown_summary(results), append=True)
    return 0 if all(r.passed for r in results) else EXIT_FAILED


def main(argv: Sequence[str] | None = None) -> int:
    """``cosim check`` on its own (the same as ``cosim check ARGS``); returns the exit code."""
    import sys

    from cosim.errors import CosimError

    parser = argparse.ArgumentParser(prog="cosim check")
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return handler(args)
    except CosimError as exc:
        print(f"cosim check: error: {exc}", file=sys.stderr)
        return exc.exit_code

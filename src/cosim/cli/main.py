"""The ``cosim`` command line: the parser of every subcommand and the entry point.

Errors the user can cause are printed as one paragraph (no traceback) and mapped to the exit
codes of :data:`cosim.errors.EXIT_CODES`.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import Sequence

from cosim.version import __version__
from cosim.cli.info import _add_info_parser
from cosim.cli.run import _add_run_parser
from cosim.errors import EXIT_CODES, CosimError

log = logging.getLogger("cosim")

#: Modules that add their own subcommand through ``register_cli(subparsers)``.
SUBCOMMAND_MODULES = ("cosim.cli.build_fmu", "cosim.cli.analyze", "cosim.cli.paper", "cosim.cli.check", "cosim.cli.plant",
                      "cosim.cli.sweep", "cosim.cli.identify", "cosim.cli.circular_test", "cosim.cli.tune")


#: Subcommands whose runs import none of SUBCOMMAND_MODULES.
_OWN_COMMANDS = ("run", "info")


def _command_of(argv: Sequence[str]) -> str | None:
    """The subcommand named in ``argv`` (after the global options), if any."""
    items = list(argv)
    i = 0
    while i < len(items):
        item = items[i]
        if item == "--log-level":
            i += 2
            continue
        if item.startswith("-"):
            i += 1
            continue
        return item
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``cosim`` parser; for ``command`` ``run`` or ``info`` without the other subcommands' modules."""
    exit_codes = "\n".join(f"  {code:>3}  {meaning}" for code, meaning in EXIT_CODES.items())
    parser = argparse.ArgumentParser(prog="cosim", description="Co-simulation of multi-axis servo controllers "
                                                               "against FMI 2.0 and 3.0 Co-Simulation plant FMUs.",
                                     epilog=f"exit codes:\n{exit_codes}",
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"cosim {__version__}")
    parser.add_argument("--log-level", default="WARNING", type=str.upper,
                        choices=["DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL"],
                        help="level of cosim's and the FMU's log messages (default WARNING)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    _add_run_parser(sub)
    _add_info_parser(sub)
    if command not in _OWN_COMMANDS:  # a run imports only what it needs
        for module_name in SUBCOMMAND_MODULES:
            importlib.import_module(module_name).register_cli(sub)
    return parser


def _refuse_unknown(parser: argparse.ArgumentParser, command: str | None, unknown: list[str]) -> None:
    """Exit 2 with the usage of the subcommand given (not the top-level one) and the nearest option of each
    unknown one (``--stoptime`` -> ``--stop-time``)."""
    import difflib

    target = parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction) and command in action.choices:
            target = action.choices[command]
    known = [o for action in target._actions for o in action.option_strings if o.startswith("--")]
    hints = []
    for item in unknown:
        name = item.split("=", 1)[0]
        if name.startswith("-"):
            close = difflib.get_close_matches(name, known, n=1, cutoff=0.6)
            if close:
                hints.append(f"{name}: did you mean {close[0]}?")
    message = f"unrecognized arguments: {' '.join(unknown)}" + ("".join(f"; {h}" for h in hints))
    if target is not parser:
        message += f" (`{target.prog} --help` lists its options)"
    target.error(message)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cosim`` script; returns the exit code (see :data:`EXIT_CODES`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_of(argv))
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        _refuse_unknown(parser, getattr(args, "command", None), unknown)
    existing = list(logging.getLogger().handlers)
    logging.basicConfig(level=args.log_level, format="%(levelname)s %(name)s: %(message)s")
    for handler in logging.getLogger().handlers:  # an FMU message an error message quotes is printed once, there
        if handler not in existing:
            handler.addFilter(lambda record: not getattr(record, "cosim_quoted", False))
    logging.getLogger("cosim").setLevel(args.log_level)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args))
    except CosimError as exc:
        print(f"cosim: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        from cosim.master import termination

        print(f"cosim: interrupted ({termination.interruption()})", file=sys.stderr)
        return termination.interrupted_exit_code()
    except BrokenPipeError:  # `cosim info ... | head`: the reader left; say nothing more
        sys.stderr.close()
        return 0


def console_main() -> None:
    """The ``cosim`` command: :func:`main` in a process where native code that calls ``exit()`` during a run is
    reported as a failed run (exit code 9) instead of ending it with the status it chose."""
    from cosim.master import native_exit, termination

    native_exit.install()
    termination.install()
    try:
        code = main()
    except SystemExit as exc:  # argparse: --help, usage errors
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if exc.code is not None and not isinstance(exc.code, int):
            print(exc.code, file=sys.stderr)
    except KeyboardInterrupt:
        print(f"cosim: interrupted ({termination.interruption()})", file=sys.stderr)
        code = termination.interrupted_exit_code()
    except BaseException:  # a bug in cosim: the traceback, and never exit code 0
        import traceback

        traceback.print_exc()
        code = 1
    native_exit.exit_process(code)


if __name__ == "__main__":  # pragma: no cover
    console_main()

"""The ``cosim`` command line: the parser and entry point (:mod:`.main`) and one module per subcommand.

Each subcommand module parses its options, calls the library and prints; nothing below this package imports it.
"""

from cosim.cli.main import build_parser, console_main, main

__all__ = ["build_parser", "console_main", "main"]

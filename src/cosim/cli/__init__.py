"""The ``cosim`` command line: the parser and entry point (:mod:`.main`) and one module per subcommand."""

from cosim.cli.main import (CONFIG_KEYS, build_parser, choose_plant, config_fields, console_main, load_config, main,
                            parse_assignments, parse_value, read_toml)

__all__ = ["CONFIG_KEYS", "build_parser", "choose_plant", "config_fields", "console_main", "load_config", "main",
           "parse_assignments", "parse_value", "read_toml"]

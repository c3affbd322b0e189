"""The ``cosim`` command line.

Errors the user can cause are printed as one paragraph (no traceback) and mapped to the exit
codes of :data:`cosim.errors.EXIT_CODES`.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import logging
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from cosim import __version__
from cosim.errors import EXIT_CODES, ConfigError, CosimError

log = logging.getLogger("cosim")

#: Keys of a ``--config`` TOML file for ``cosim run`` and the RunConfig field each sets.
CONFIG_KEYS = {
    "fmu": "fmu", "plant": "plant", "controller": "controller", "trajectory": "trajectory", "scenario": "scenario",
    "step": "step_s", "stop_time": "stop_time_s", "out": "out", "plot": "plot", "input": "input_csv",
    "controller_sample_time": "controller_sample_time_s", "timeseries": "timeseries_format",
    "params": "params", "controller_params": "controller_params", "nominal": "nominal",
    "isolate": "isolate", "timeout": "timeout_s", "max_steps": "max_steps", "identified": "identified",
}

#: Modules that add their own subcommand through ``register_cli(subparsers)``.
SUBCOMMAND_MODULES = ("cosim.fmi.build", "cosim.control.analyze.command", "cosim.studies.paper", "cosim.studies.check.command", "cosim.plants.plantfile",
                      "cosim.studies.sweep.command", "cosim.identify.command", "cosim.studies.circular_test")


def parse_value(text: str) -> Any:
    """``true``/``false`` -> bool, numbers -> int or float, anything else stays a string."""
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def parse_assignments(items: Sequence[str] | None, option: str) -> dict[str, Any]:
    """``["J_x=5e-4", "nonlinear=false"]`` -> ``{"J_x": 5e-4, "nonlinear": False}``."""
    values: dict[str, Any] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"{option} expects NAME=VALUE, got {item!r}")
        values[name.strip()] = parse_value(value.strip())
    return values


#: The TOML type each RunConfig field of a config file must have.
_CONFIG_TYPES = {
    "fmu": str, "plant": str, "identified": str, "out": str, "input_csv": str, "controller": str, "trajectory": str,
    "scenario": str, "timeseries_format": str, "plot": bool, "isolate": bool,
    "step_s": float, "stop_time_s": float, "controller_sample_time_s": float, "timeout_s": float, "max_steps": int,
    "params": dict, "controller_params": dict, "nominal": dict,
}
_CONFIG_TYPE_WORDS = {str: "a string", bool: "true or false", float: "a number of seconds", int: "a whole number",
                      dict: "a table ([NAME] with KEY = VALUE lines)"}


def _is_config_type(value: Any, expected: type) -> bool:
    if expected is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if expected is int:
        return isinstance(value, int) and not isinstance(value, bool)
    return isinstance(value, expected)


def read_toml(path: str | Path, what: str = "configuration file") -> dict[str, Any]:
    """The TOML file ``path`` as a dict; :class:`ConfigError` if it is missing or not TOML."""
    from cosim.values import not_a_regular_file, parse_toml, read_text_file

    path = Path(path)
    if not path.is_file() and not not_a_regular_file(path):
        raise ConfigError(f"{what} {path} does not exist")
    return parse_toml(read_text_file(path, what), path, what)


def config_fields(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """RunConfig fields from the keys of a config file (all in :data:`CONFIG_KEYS`), type-checked.

    Paths are taken relative to the folder of ``path``.
    """
    fields: dict[str, Any] = {}
    for key, value in data.items():
        field = CONFIG_KEYS[key]
        expected = _CONFIG_TYPES.get(field)
        if expected is not None and not _is_config_type(value, expected):
            raise ConfigError(f"{path}: {key} must be {_CONFIG_TYPE_WORDS[expected]}, got {value!r}")
        if field in ("fmu", "plant", "out", "input_csv", "identified"):
            value = (path.parent / value) if not Path(value).is_absolute() else Path(value)
        fields[field] = value
    return fields


def choose_plant(fields: dict[str, Any], fmu: Any, plant: Any) -> None:
    """Let ``--fmu`` or ``--plant`` override the other one of a ``--config`` file, in place.

    Raises
    ------
    ConfigError
        Both an FMU and a plant file remain.
    """
    if plant is not None and fmu is None:
        fields.pop("fmu", None)
    if fmu is not None and plant is None:
        fields.pop("plant", None)
    if "plant" in fields and "fmu" in fields:
        raise ConfigError("give either --fmu or --plant (the plant file names its FMUs), not both")


def load_config(path: str | Path) -> dict[str, Any]:
    """Read a ``--config`` TOML file into RunConfig field names, with suggestions for unknown keys."""
    path = Path(path)
    data = read_toml(path)
    for key in data:
        if key not in CONFIG_KEYS:
            close = difflib.get_close_matches(key, CONFIG_KEYS, n=3)
            hint = (f" Did you mean {' or '.join(repr(c) for c in close)}?" if close
                    else f" Known keys: {', '.join(CONFIG_KEYS)}.")
            raise ConfigError(f"{path}: unknown key {key!r}.{hint}")
    return config_fields(data, path)


def _add_run_parser(sub) -> None:
    p = sub.add_parser("run", help="run one co-simulation and write its result directory",
                       description="Step an FMI 2.0 Co-Simulation plant FMU with a controller at a fixed "
                                   "communication step and write timeseries.csv, summary.json and plots.")
    p.add_argument("--fmu", type=Path, help="plant FMU (default: the bundled XY table, fmus/xytable.fmu)")
    p.add_argument("--plant", type=Path, metavar="PLANT.toml",
                   help="plant description file: vendor FMU(s), signal map with units, nominal model "
                        "(instead of --fmu; see `cosim plant --help`)")
    p.add_argument("--controller", help="preset (p, ccc, ccc_dob, 2dof), a path to a .py file, or none "
                                        "for open loop (default ccc_dob)")
    p.add_argument("--trajectory", help="trajectory spec, e.g. circle, 'circle:radius=0.01', square, a .csv "
                                        "or G-code file (default circle)")
    p.add_argument("--scenario", help="nominal, dc_disturbance or model_error (default nominal)")
    p.add_argument("--step", type=float, dest="step_s", help="communication step [s] (default 0.001)")
    p.add_argument("--stop-time", type=float, dest="stop_time_s",
                   help="end of the run [s] (default: one pass of the trajectory)")
    p.add_argument("--controller-sample-time", type=float, dest="controller_sample_time_s",
                   help="controller sample time [s], a whole multiple of --step (default: --step)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="plant parameter or start value "
                                                                           "(repeatable), e.g. nonlinear=false")
    p.add_argument("--controller-param", action="append", metavar="NAME=VALUE",
                   help="controller gain or filter parameter (repeatable), e.g. tau_s=0.01")
    p.add_argument("--nominal", action="append", metavar="NAME=VALUE",
                   help="controller nominal model (J_x, B_x, K_x, ..., lead_mm_per_rev) and known mechanics "
                        "([mechanics] keys, e.g. coulomb_friction_x_N=40)")
    p.add_argument("--identified", type=Path, metavar="FILE",
                   help="identified.toml of `cosim identify`: the controller's nominal model and mechanics "
                        "(instead of the canonical model or the plant file's [nominal]; --nominal applies on top)")
    p.add_argument("--input", type=Path, dest="input_csv", help="open-loop inputs, FMI Cross-Check CSV layout")
    p.add_argument("--out", type=Path, help="result directory (default results)")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG plots")
    p.add_argument("--timeseries", choices=("csv", "npy", "none"), dest="timeseries_format",
                   help="time-series file: csv (default), npy (binary, cheapest per step) or none")
    p.add_argument("--isolate", action="store_true",
                   help="run the FMU in a separate process, so that its crash or hang is reported as an error "
                        "with the results so far kept (use it for FMUs you do not trust; 35-150 us more per step)")
    p.add_argument("--timeout", type=float, dest="timeout_s", metavar="SECONDS",
                   help="with --isolate: stop the run after SECONDS of wall-clock time, a hung FMU or controller "
                        "included (exit code 10)")
    p.add_argument("--max-steps", type=int, dest="max_steps", metavar="N",
                   help="allow a run of more than 10^8 communication steps (up to N)")
    p.add_argument("--config", type=Path, help="TOML file holding any of these options (flags override it)")
    p.set_defaults(func=_cmd_run)


def _cmd_run(args: argparse.Namespace) -> int:
    from cosim.master.runner import RunConfig, run

    fields: dict[str, Any] = load_config(args.config) if args.config else {}
    for name in ("fmu", "plant", "controller", "trajectory", "scenario", "step_s", "stop_time_s",
                 "controller_sample_time_s", "input_csv", "out", "timeseries_format", "timeout_s", "max_steps",
                 "identified"):
        value = getattr(args, name)
        if value is not None:
            fields[name] = value
    if args.isolate:
        fields["isolate"] = True
    for option, field in (("param", "params"), ("controller_param", "controller_params"), ("nominal", "nominal")):
        given = parse_assignments(getattr(args, option), f"--{option.replace('_', '-')}")
        fields[field] = {**fields.get(field, {}), **given}
    if args.no_plot:
        fields["plot"] = False
    choose_plant(fields, args.fmu, args.plant)
    config = RunConfig(**fields)
    report = run(config)
    s, outcome = report.summary, report.outcome
    print(f"{outcome.steps} steps of {config.step_s:g} s in {outcome.wall_time_s:.2f} s -> {report.out}")
    if _finite(s.get("contour_error_mean_mm")):
        print(f"tracking error mean {s['tracking_error_mean_mm'] * 1e3:.3f} um, max "
              f"{s['tracking_error_max_mm'] * 1e3:.3f} um; contour error mean "
              f"{s['contour_error_mean_mm'] * 1e3:.3f} um, max {s['contour_error_max_mm'] * 1e3:.3f} um")
        if _finite(s.get("contour_error_true_mean_mm")):
            print(f"tool point (x_true, y_true): contour error mean {s['contour_error_true_mean_mm'] * 1e3:.3f} um, "
                  f"max {s['contour_error_true_max_mm'] * 1e3:.3f} um")
    elif config.closed_loop and outcome.error is None:
        print("no sample fell in the error window (the motion after the dwell): no error statistics")
    if outcome.error is not None:
        print(f"cosim: error: {outcome.error}", file=sys.stderr)
        if report.kept_previous:
            kept = f"no step was recorded; {report.out} holds the previous result, untouched"
        elif report.summary.get("rows_written"):
            kept = f"the results up to t = {outcome.last_time_s:.9g} s are in {report.out}"
        else:
            kept = f"no step was recorded; {report.out / 'summary.json'} says why"
        print(f"cosim: {kept}", file=sys.stderr)
    elif report.exit_code:  # ended, but diverged or saturated (docs/run-health.md)
        print(f"cosim: error: {s['error']}; all its files are in {report.out}", file=sys.stderr)
    return report.exit_code


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def _add_info_parser(sub) -> None:
    p = sub.add_parser("info", help="print an FMU's variables, units and capabilities",
                       description="Print an FMU's model description: capabilities, default experiment, and every "
                                   "variable with causality, variability, type, start value, unit and description.")
    p.add_argument("--fmu", type=Path, required=True, metavar="FMU", help="the .fmu file to describe")
    p.set_defaults(func=_cmd_info)


def _cmd_info(args: argparse.Namespace) -> int:
    from cosim.fmi import FmuArchive

    with FmuArchive(args.fmu, runnable=False) as archive:  # described even if it cannot run here
        print(archive.info_text())
    return 0


#: Subcommands defined in this module: their runs import none of SUBCOMMAND_MODULES.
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
                                                               "against FMI 2.0 Co-Simulation plant FMUs.",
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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cosim`` script; returns the exit code (see :data:`EXIT_CODES`)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(_command_of(argv))
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, format="%(levelname)s %(name)s: %(message)s")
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
        print("cosim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `cosim info ... | head`: the reader left; say nothing more
        sys.stderr.close()
        return 0


def console_main() -> None:
    """The ``cosim`` command: :func:`main` in a process where native code that calls ``exit()`` during a run is
    reported as a failed run (exit code 9) instead of ending it with the status it chose."""
    from cosim.master import native_exit

    native_exit.install()
    try:
        code = main()
    except SystemExit as exc:  # argparse: --help, usage errors
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if exc.code is not None and not isinstance(exc.code, int):
            print(exc.code, file=sys.stderr)
    except KeyboardInterrupt:
        print("cosim: interrupted", file=sys.stderr)
        code = 130
    except BaseException:  # a bug in cosim: the traceback, and never exit code 0
        import traceback

        traceback.print_exc()
        code = 1
    native_exit.exit_process(code)


if __name__ == "__main__":  # pragma: no cover
    console_main()

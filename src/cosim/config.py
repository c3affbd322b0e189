"""Run configurations from text: ``NAME=VALUE`` assignments, TOML files and the keys of ``cosim run --config``.

:func:`load_config` reads a configuration file into the fields of :class:`cosim.master.runner.RunConfig`.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any, Sequence

from cosim.errors import ConfigError

#: Keys of a ``--config`` TOML file for ``cosim run`` and the RunConfig field each sets.
CONFIG_KEYS = {
    "fmu": "fmu", "plant": "plant", "controller": "controller", "trajectory": "trajectory", "scenario": "scenario",
    "step": "step_s", "stop_time": "stop_time_s", "out": "out", "plot": "plot", "input": "input_csv",
    "controller_sample_time": "controller_sample_time_s", "timeseries": "timeseries_format",
    "params": "params", "controller_params": "controller_params", "nominal": "nominal",
    "isolate": "isolate", "timeout": "timeout_s", "max_steps": "max_steps", "identified": "identified",
    "tuned": "tuned",
}


def parse_value(text: str) -> Any:
    """``true``/``false`` -> bool, numbers -> int or float, anything else stays a string."""
    lowered = text.strip().lower()
    if lowered in ("true", "false"):
        return lowered == "true"
    from cosim.values import integer_problem

    for kind in (int, float):
        try:
            number = kind(text)
        except ValueError:
            continue
        problem = integer_problem(number) if kind is int else None
        if problem:
            raise ConfigError(problem)
        return number
    return text


def parse_assignments(items: Sequence[str] | None, option: str) -> dict[str, Any]:
    """``["J_x=5e-4", "nonlinear=false"]`` -> ``{"J_x": 5e-4, "nonlinear": False}``."""
    values: dict[str, Any] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"{option} expects NAME=VALUE, got {item!r}")
        try:
            values[name.strip()] = parse_value(value.strip())
        except ConfigError as exc:
            raise ConfigError(f"{option} {name.strip()}: {exc}") from None
    return values


#: The TOML type each RunConfig field of a config file must have.
_CONFIG_TYPES = {
    "fmu": str, "plant": str, "identified": str, "tuned": str, "out": str, "input_csv": str, "controller": str,
    "trajectory": str, "scenario": str, "timeseries_format": str, "plot": bool, "isolate": bool,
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
        if field in ("fmu", "plant", "out", "input_csv", "identified", "tuned"):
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

"""Parsing of option values that arrive as text (command line, TOML) or as Python values."""

from __future__ import annotations

import os
from typing import Any

_TRUE = ("true", "1", "yes", "on")
_FALSE = ("false", "0", "no", "off")


def as_bool(value: Any) -> bool:
    """``True``/``False``, ``1``/``0`` or the words true/false, yes/no, on/off; ValueError otherwise."""
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)) and value in (0, 1):
        return bool(value)
    if isinstance(value, str):
        text = value.strip().lower()
        if text in _TRUE:
            return True
        if text in _FALSE:
            return False
    raise ValueError(f"{value!r} is not a Boolean (use true or false)")


def not_a_regular_file(path: "str | os.PathLike[str]") -> str | None:
    """Why ``path`` cannot be read as an input file (a folder, a device, a pipe, a socket), or ``None``.

    ``None`` also when ``path`` does not exist (the caller words that case). Reading a device such as
    ``/dev/zero`` would never end, so such paths are refused before anything opens them.
    """
    import stat

    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):
        return None
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a folder, not a file"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device, not a file"
    if stat.S_ISFIFO(mode):
        return "is a pipe (FIFO), not a file"
    if stat.S_ISSOCK(mode):
        return "is a socket, not a file"
    return "is not a regular file"


INT32_MIN, INT32_MAX = -2**31, 2**31 - 1


def as_int32(value: Any, name: str) -> int:
    """``value`` as an FMI ``Integer`` (a C int, 32 bits): whole numbers in range only, never wrapped.

    Raises
    ------
    ValueError
        A Boolean, a fraction, a non-number or a value outside [-2**31, 2**31 - 1].
    """
    if isinstance(value, bool):
        raise ValueError(f"{name} is an Integer, got the Boolean {value!r}")
    if isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            raise ValueError(f"{name} is an Integer, got {value!r}") from None
    if isinstance(value, float):
        if not value.is_integer():
            raise ValueError(f"{name} is an Integer, got {value!r}, which is not a whole number")
        value = int(value)
    if not isinstance(value, int) and hasattr(value, "__index__"):
        value = int(value)
    if not isinstance(value, int):
        raise ValueError(f"{name} is an Integer, got {value!r}")
    if not INT32_MIN <= value <= INT32_MAX:
        raise ValueError(f"{name} = {value} is outside the range of an FMI Integer (32 bits: {INT32_MIN} to "
                         f"{INT32_MAX}); it would be wrapped to another number")
    return value


def read_text_file(path: "str | os.PathLike[str]", what: str) -> str:
    """The UTF-8 text of ``path``; :class:`cosim.errors.ConfigError` for a special file or text that is not UTF-8."""
    from cosim.errors import ConfigError

    problem = not_a_regular_file(path)
    if problem:
        raise ConfigError(f"{what} {path} {problem}")
    try:
        data = open(path, "rb").read()
    except OSError as exc:
        raise ConfigError(f"{what} {path} cannot be read: {exc.strerror or exc}") from exc
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[:exc.start].count(b"\n") + 1
        raise ConfigError(f"{what} {path} is not UTF-8 text: byte 0x{data[exc.start]:02x} on line {line} cannot "
                          "be decoded; save the file as UTF-8") from None


def parse_toml(text: str, path: "str | os.PathLike[str]", what: str) -> dict[str, Any]:
    """``text`` parsed as TOML; :class:`cosim.errors.ConfigError` naming ``path`` for bad or too deeply nested
    TOML."""
    from cosim.errors import ConfigError

    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {path} is not valid TOML: {exc}") from exc
    except RecursionError:
        raise ConfigError(f"{what} {path}: arrays or tables nested too deeply to read; a configuration needs "
                          "only a few levels") from None
    problem = _integer_out_of_range(data)
    if problem:
        raise ConfigError(f"{what} {path}: {problem}")
    return data


#: The integers TOML holds losslessly (64-bit signed); larger ones are refused, as the TOML specification asks.
INT64_RANGE = (-2 ** 63, 2 ** 63 - 1)


def integer_problem(value: int) -> str | None:
    """Why ``value`` is not a usable integer (beyond 64 bits), or None."""
    if INT64_RANGE[0] <= value <= INT64_RANGE[1]:
        return None
    digits = str(abs(value))
    shown = digits if len(digits) <= 24 else f"{digits[:12]}...{digits[-4:]}"
    return (f"{'-' if value < 0 else ''}{shown} ({len(digits)} digits) is an integer beyond 64 bits (about "
            "9.2e18); give the value in range, as a float if need be (e.g. 1.5e20)")


def _integer_out_of_range(data: Any, key: str = "") -> str | None:
    """The first integer of a parsed TOML document beyond 64 bits, as ``key: why``; None if there is none."""
    if isinstance(data, bool):
        return None
    if isinstance(data, int):
        problem = integer_problem(data)
        return f"{key or 'a value'}: {problem}" if problem else None
    items = data.items() if isinstance(data, dict) else enumerate(data) if isinstance(data, list) else ()
    for name, value in items:
        found = _integer_out_of_range(value, f"{key}.{name}" if key and isinstance(name, str) else
                                      f"{key}[{name}]" if key else str(name))
        if found:
            return found
    return None

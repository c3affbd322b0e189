"""Reference-case files: one TOML file per case (the run, ``[limits]``, an optional ``[golden]``)."""

from __future__ import annotations

import dataclasses
import difflib
import fnmatch
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from cosim.config import CONFIG_KEYS, config_fields, read_toml
from cosim.errors import ConfigError

#: Keys of a case file that describe the run, and the RunConfig field each sets (as ``cosim run --config``).
RUN_KEYS = {key: field for key, field in CONFIG_KEYS.items() if key not in ("out", "plot", "input", "timeseries")}


#: Keys of a case file that belong to the check itself.
CHECK_KEYS = ("description", "limits", "golden", "circular_test")


#: Keys of the ``[circular_test]`` section: the set-up of `cosim circular-test` (its options' names and units).
CIRCULAR_TEST_KEYS = {"radius_mm": float, "centre_mm": list, "feed_mm_s": float, "accel": float,
                      "start_angle_deg": float, "run_in_deg": float, "revolutions": int, "directions": str,
                      "cyclic_period_mm": float}


#: Keys of the ``[golden]`` section.
GOLDEN_KEYS = ("file", "signals", "interval_s", "time_tolerance_s", "abs_tolerance", "rel_tolerance", "tolerance")


#: Keys of a per-signal ``[golden.tolerance.SIGNAL]`` table.
TOLERANCE_KEYS = ("time_tolerance_s", "abs_tolerance", "rel_tolerance")


@dataclasses.dataclass(frozen=True)
class Limit:
    """A bound on one summary.json metric; ``max``/``min`` in the metric's own unit (None: no bound)."""

    metric: str
    max: float | None = None
    min: float | None = None


@dataclasses.dataclass(frozen=True)
class SignalBand:
    """The band one golden signal is compared within.

    Attributes
    ----------
    signal : str
        Column of ``timeseries.csv`` and of the golden file.
    time_tolerance_s : float
        Half-width of the band in time [s].
    abs_tolerance : float
        Half-width of the band in value, in the signal's SI unit (m for positions).
    rel_tolerance : float
        Additional half-width as a fraction of the golden signal's range (max - min) [-].
    """

    signal: str
    time_tolerance_s: float = 0.0
    abs_tolerance: float = 0.0
    rel_tolerance: float = 0.0


@dataclasses.dataclass(frozen=True)
class Golden:
    """The ``[golden]`` section: file, decimation interval and the band of each signal."""

    file: Path
    interval_s: float
    bands: tuple[SignalBand, ...]

    @property
    def signals(self) -> tuple[str, ...]:
        return tuple(b.signal for b in self.bands)


@dataclasses.dataclass(frozen=True)
class Case:
    """One reference case, read from ``path`` by :func:`load_case`.

    Attributes
    ----------
    name : str
        The file's stem; also the name of its output folder and JUnit test case.
    path : Path
        The case file.
    run : dict
        RunConfig fields of the run (without ``out``, ``plot``, ``progress``).
    limits : tuple of Limit
        Bounds on summary metrics.
    golden : Golden or None
        Golden time series and band.
    description : str
        One line saying what the case guards.
    circular_test : dict or None
        With a ``[circular_test]`` section the case is a circular test (:mod:`cosim.studies.circular_test`):
        the keyword arguments of its :class:`~cosim.studies.circular_test.CircularTest` (SI units), and the
        limits name keys of ``circular_test.json`` (``feedback_KEY`` for the feedback view).
    """

    name: str
    path: Path
    run: dict[str, Any]
    limits: tuple[Limit, ...]
    golden: Golden | None = None
    description: str = ""
    circular_test: dict[str, Any] | None = None


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(f"{where} must be a finite number, got {value!r}")
    return float(value)


def _non_negative(value: Any, where: str) -> float:
    number = _number(value, where)
    if number < 0:
        raise ConfigError(f"{where} must be zero or positive, got {value!r}")
    return number


def _unknown_key(path: Path, section: str, key: str, known: Iterable[str]) -> ConfigError:
    known = list(known)
    close = difflib.get_close_matches(key, known, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else f" Known keys: {', '.join(known)}."
    return ConfigError(f"{path}: unknown key {key!r} in {section}.{hint}")


def _resolve_trajectory(spec: Any, base: Path) -> Any:
    """A G-code or CSV trajectory file named relative to the case file -> a path usable from any cwd."""
    from cosim.trajectories.gcode import GCODE_SUFFIXES

    if not isinstance(spec, str):
        return spec
    head, sep, tail = spec.partition(":")
    if Path(head).suffix.lower() in GCODE_SUFFIXES + (".csv",) and not Path(head).is_absolute():
        return str(base / head) + sep + tail
    return spec


def _run_fields(path: Path, data: dict[str, Any]) -> dict[str, Any]:
    fields = config_fields(data, path)
    if "trajectory" in fields:
        fields["trajectory"] = _resolve_trajectory(fields["trajectory"], path.parent)
    return fields


def _limits(path: Path, data: Any) -> tuple[Limit, ...]:
    if not isinstance(data, dict) or not data:
        raise ConfigError(f"{path}: [limits] must hold at least one line METRIC = {{max = VALUE}}")
    limits = []
    for metric, bound in data.items():
        where = f"{path}: limits.{metric}"
        if isinstance(bound, dict):
            unknown = set(bound) - {"max", "min"}
            if unknown or not bound:
                raise ConfigError(f"{where} must be {{max = VALUE}}, {{min = VALUE}} or both, got {bound!r}")
            limits.append(Limit(metric, *(None if bound.get(k) is None else _number(bound[k], f"{where}.{k}")
                                          for k in ("max", "min"))))
        else:
            limits.append(Limit(metric, max=_number(bound, where)))
    return tuple(limits)


def _golden(path: Path, data: Any) -> Golden:
    where = f"{path}: [golden]"
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a table")
    for key in data:
        if key not in GOLDEN_KEYS:
            raise _unknown_key(path, "[golden]", key, GOLDEN_KEYS)
    if "file" not in data or "signals" not in data:
        raise ConfigError(f"{where} needs file = \"golden/NAME_ref.csv\" and signals = [\"x\", ...]")
    signals = data["signals"]
    if not isinstance(signals, list) or not signals or not all(isinstance(s, str) for s in signals):
        raise ConfigError(f"{where} signals must be a non-empty list of column names")
    if "time" in signals:
        raise ConfigError(f"{where} signals must not list 'time' (it is always the first column)")
    default = {k: _non_negative(data.get(k, 0.0), f"{where} {k}") for k in TOLERANCE_KEYS}
    overrides = data.get("tolerance", {})
    if not isinstance(overrides, dict):
        raise ConfigError(f"{where} tolerance must be a table of [golden.tolerance.SIGNAL] tables")
    bands = []
    for signal in signals:
        own = overrides.get(signal, {})
        for key in own:
            if key not in TOLERANCE_KEYS:
                raise _unknown_key(path, f"[golden.tolerance.{signal}]", key, TOLERANCE_KEYS)
        values = {k: _non_negative(own.get(k, default[k]), f"{where} tolerance.{signal}.{k}") for k in TOLERANCE_KEYS}
        bands.append(SignalBand(signal, **values))
    for signal in overrides:
        if signal not in signals:
            raise ConfigError(f"{where} tolerance.{signal}: {signal!r} is not in signals {signals}")
    interval = _number(data.get("interval_s", 0.01), f"{where} interval_s")
    if interval <= 0:
        raise ConfigError(f"{where} interval_s must be positive, got {interval!r}")
    file = Path(data["file"])
    return Golden(file if file.is_absolute() else path.parent / file, interval, tuple(bands))


def _circular_test(path: Path, data: Any, run: dict[str, Any]) -> dict[str, Any]:
    """The ``[circular_test]`` section as CircularTest keyword arguments (SI units)."""
    where = f"{path}: [circular_test]"
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a table of the options of cosim circular-test")
    if "trajectory" in run:
        raise ConfigError(f"{path}: a circular test sets its own circle; remove trajectory (the radius, feed, ... "
                          "go in [circular_test])")
    out: dict[str, Any] = {}
    for key, value in data.items():
        kind = CIRCULAR_TEST_KEYS.get(key)
        if kind is None:
            raise _unknown_key(path, "[circular_test]", key, CIRCULAR_TEST_KEYS)
        if kind is float:
            value = _number(value, f"{where} {key}")
        elif kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(f"{where} {key} must be a whole number, got {value!r}")
        elif kind is list:
            if not (isinstance(value, list) and len(value) == 2):
                raise ConfigError(f"{where} {key} must be [X, Y] in mm, got {value!r}")
            value = [_number(v, f"{where} {key}") for v in value]
        elif not isinstance(value, str):
            raise ConfigError(f"{where} {key} must be a string such as \"cw,ccw\", got {value!r}")
        out[key] = value
    kwargs: dict[str, Any] = {}
    for key, arg, scale in (("radius_mm", "radius_m", 1e-3), ("feed_mm_s", "feed_m_s", 1e-3),
                            ("accel", "accel_m_s2", 1.0), ("start_angle_deg", "start_angle_deg", 1.0),
                            ("run_in_deg", "run_in_deg", 1.0), ("cyclic_period_mm", "cyclic_period_m", 1e-3)):
        if key in out:
            kwargs[arg] = out[key] * scale
    if "revolutions" in out:
        kwargs["revolutions"] = out["revolutions"]
    if "centre_mm" in out:
        kwargs["centre_m"] = tuple(v * 1e-3 for v in out["centre_mm"])
    if "directions" in out:
        kwargs["directions"] = tuple(d.strip().lower() for d in out["directions"].split(",") if d.strip())
    return kwargs


def load_case(path: str | Path) -> Case:
    """Read one case file.

    Raises
    ------
    ConfigError
        The file is missing, not TOML, or has an unknown key or a bad value.
    """
    path = Path(path)
    data = read_toml(path, "case file")
    for key in data:
        if key not in RUN_KEYS and key not in CHECK_KEYS:
            raise _unknown_key(path, "the case file", key, [*RUN_KEYS, *CHECK_KEYS])
    if "limits" not in data:
        raise ConfigError(f"{path}: a case needs a [limits] section (METRIC = {{max = VALUE}} lines)")
    run_data = {k: v for k, v in data.items() if k in RUN_KEYS}
    circular = None
    if "circular_test" in data:
        circular = _circular_test(path, data["circular_test"], run_data)
        if "golden" in data:
            raise ConfigError(f"{path}: a circular-test case is checked by its [limits] on circular_test.json; "
                              "[golden] is for single runs")
    return Case(name=path.stem, path=path, run=_run_fields(path, run_data), limits=_limits(path, data["limits"]),
                golden=_golden(path, data["golden"]) if "golden" in data else None,
                description=str(data.get("description", "")), circular_test=circular)


def _matches(name: str, pattern: str | None) -> bool:
    if not pattern:
        return True
    if any(c in pattern for c in "*?["):
        return fnmatch.fnmatchcase(name, pattern)
    return pattern in name


def discover_cases(paths: Sequence[str | Path], pattern: str | None = None) -> list[Case]:
    """The cases of case files and folders (``*.toml`` directly inside), sorted by name.

    Parameters
    ----------
    paths : sequence of path
        Case files or folders of case files.
    pattern : str, optional
        Keep the cases whose name contains ``pattern`` (or matches it, if it holds ``*?[``).

    Raises
    ------
    ConfigError
        A path does not exist, a folder holds no case, two cases have one name, or no case matches.
    """
    files: list[Path] = []
    for entry in map(Path, paths):
        if entry.is_dir():
            found = sorted(entry.glob("*.toml"))
            if not found:
                raise ConfigError(f"{entry} holds no case files (*.toml)")
            files.extend(found)
        elif entry.is_file():
            files.append(entry)
        elif not entry.exists():
            raise ConfigError(f"{entry} does not exist: give a case file (*.toml) or a folder of them, e.g. ci/")
        else:
            raise ConfigError(f"{entry} is neither a case file nor a folder of case files")
    cases = [load_case(f) for f in files]
    names: dict[str, Path] = {}
    for case in cases:
        if case.name in names:
            raise ConfigError(f"two cases are named {case.name!r}: {names[case.name]} and {case.path}")
        names[case.name] = case.path
    selected = sorted((c for c in cases if _matches(c.name, pattern)), key=lambda c: c.name)
    if not selected:
        raise ConfigError(f"no case matches -k {pattern!r}; cases: {', '.join(sorted(names))}")
    return selected

"""Trajectory specifications as given on the command line (``cosim run --trajectory SPEC``).

Grammar::

    SPEC  := KIND [":" KEY "=" VALUE ("," KEY "=" VALUE)*]
    KIND  := circle | line | square | rectangle | star | eight | FILE
    FILE  := a path ending in .csv (points x, y in m) or .nc/.gcode/.ngc/.tap/.cnc (G-code)

Values are SI: lengths in metres, feeds in m/s, accelerations in m/s², jerks in m/s³, times in
seconds, angles in degrees (keys ending ``_deg``). Every key also accepts its unit as a suffix
(``radius_m``, ``feed_m_s``, ``accel_m_s2``, ``jerk_m_s3``, ``dwell_s``). Allowed ranges
(``cosim.trajectories.limits``): lengths 1e-6 to 100 m, coordinates within ±100 m, feeds 1e-6 to
10 m/s, accel 1e-3 to 1000 m/s², jerk 0.01 to 1e6 m/s³ (or none), dwell 0 to 3600 s, angles within
±3600 deg, star points an integer 2 to 1000. Examples::

    circle                                   # docs/reference.md's canonical circle (trapezoidal feed)
    circle:radius=0.01,feed=0.1,direction=cw
    line:angle_deg=30,length=0.05
    square:side=0.04,jerk=50
    part.nc:rapid=0.2

A dict spec has the same keys plus ``kind`` (or ``file``): ``{"kind": "circle", "radius": 0.01}``.
"""

from __future__ import annotations

import difflib
import re
from pathlib import Path
from typing import Any, Callable

from cosim.errors import ConfigError
from cosim.values import as_bool, not_a_regular_file
from cosim.trajectories import shapes
from cosim.trajectories.base import Trajectory
from cosim.trajectories.gcode import GCODE_SUFFIXES, from_gcode


def _float(text: Any) -> float:
    return float(text)


def _optional_float(text: Any) -> float | None:
    if text is None or str(text).strip().lower() in ("none", "off", "inf", ""):
        return None
    return float(text)


def _str(text: Any) -> str:
    return str(text)


# key: (unit or "" , converter, description)
_COMMON = {
    "feed": ("m/s", _float, "programmed feed"),
    "accel": ("m/s^2", _float, "path acceleration limit"),
    "jerk": ("m/s^3", _optional_float, "jerk limit (none: trapezoidal feed)"),
    "dwell": ("s", _float, "rest at the start point before the motion"),
}
_CENTRE = {"cx": ("m", _float, "centre x"), "cy": ("m", _float, "centre y")}
_DIRECTION = {"direction": ("", _str, "ccw or cw")}

KEYS: dict[str, dict[str, tuple[str, Callable, str]]] = {
    "circle": {"radius": ("m", _float, "radius"), **_CENTRE,
               "start_angle_deg": ("", _float, "polar angle of the start point [deg]"),
               **_DIRECTION, **_COMMON},
    "line": {"length": ("m", _float, "length"), "angle_deg": ("", _float, "direction [deg]"),
             "x0": ("m", _float, "start x"), "y0": ("m", _float, "start y"),
             "x1": ("m", _float, "end x (instead of length and angle)"),
             "y1": ("m", _float, "end y"), **_COMMON},
    "square": {"side": ("m", _float, "side"), **_CENTRE, **_DIRECTION, **_COMMON},
    "rectangle": {"width": ("m", _float, "width (x)"), "height": ("m", _float, "height (y)"),
                  **_CENTRE, **_DIRECTION, **_COMMON},
    "star": {"points": ("", _float, "number of tips (an integer)"),
             "outer_radius": ("m", _float, "tip radius"),
             "inner_radius": ("m", _float, "notch radius"), **_CENTRE,
             "rotation_deg": ("", _float, "polar angle of the first tip [deg]"), **_COMMON},
    "eight": {"radius": ("m", _float, "radius of each lobe"), **_CENTRE, **_COMMON},
    "csv": {"closed": ("", as_bool, "close the polyline (default: if it ends at its start)"),
            **_COMMON},
    "gcode": {"rapid": ("m/s", _float, "G00 feed"), "x0": ("m", _float, "start x"),
              "y0": ("m", _float, "start y"),
              "closed": ("", as_bool, "repeat the program as a closed contour"), **_COMMON},
}
_ALIASES = {"eight": ("figure_eight", "figure8", "8"), "rectangle": ("rect",)}


def _unit_suffix(unit: str) -> str:
    return {"m": "_m", "m/s": "_m_s", "m/s^2": "_m_s2", "m/s^3": "_m_s3", "s": "_s"}.get(unit, "")


def spec_help(with_keys: bool = True) -> str:
    """Plain text for error messages: the form of a spec, an example, and (``with_keys``) every kind's keys with
    units."""
    lines = ["Write a trajectory as KIND or KIND:KEY=VALUE,KEY=VALUE (SI units), e.g. circle:radius=0.01,feed=0.1, "
             "or give a .csv file (points x, y in m) or a G-code file" + (". The keys of each kind:" if with_keys
                                                                           else ".")]
    for kind, keys in KEYS.items() if with_keys else ():
        items = ", ".join(f"{k}" + (f" [{u}]" if u else "") for k, (u, _, _) in keys.items())
        lines.append(f"  {kind}: {items}")
    return "\n".join(lines)


#: The function that builds each kind (its signature holds the defaults of the keys).
def _builders() -> dict[str, tuple[Callable, ...]]:
    return {"circle": (shapes.circle,), "line": (shapes.line,), "square": (shapes.square, shapes.rectangle),
            "rectangle": (shapes.rectangle,), "star": (shapes.star,), "eight": (shapes.figure_eight,),
            "csv": (shapes.polyline,), "gcode": (from_gcode,)}


_KEY_ARGUMENTS = {"cx": ("centre_m", 0), "cy": ("centre_m", 1), "x0": ("start_m", 0), "y0": ("start_m", 1),
                  "x1": ("end_m", 0), "y1": ("end_m", 1)}
_DEFAULT_WORDS = {("line", "x1"): "from length and angle", ("line", "y1"): "from length and angle",
                  ("csv", "closed"): "if the last point is the first"}


def key_default(kind: str, key: str) -> str:
    """The default of ``key`` of trajectory ``kind`` as text, read from the signature of the function that builds it."""
    import inspect

    if (kind, key) in _DEFAULT_WORDS:
        return _DEFAULT_WORDS[(kind, key)]
    unit = KEYS[kind][key][0]
    argument, index = _KEY_ARGUMENTS.get(key, (key + _unit_suffix(unit), None))
    for function in _builders()[kind] + (shapes.PathTrajectory.__init__,):
        parameter = inspect.signature(function).parameters.get(argument)
        if parameter is not None and parameter.default is not inspect.Parameter.empty:
            value = parameter.default if index is None else parameter.default[index]
            return "none" if value is None else str(value).lower() if isinstance(value, bool) else f"{value:g}" \
                if isinstance(value, (int, float)) else str(value)
    raise KeyError(f"no default found for {kind}:{key}")


def keys_markdown() -> str:
    """Markdown tables of every trajectory kind's keys with units, defaults and meaning (for the README).

    The first table holds the keys of each kind; the second the keys every kind shares (feed, ...).
    """
    def unit_of(key: str, unit: str) -> str:
        return unit.replace("^2", "²").replace("^3", "³") or ("deg" if key.endswith("_deg") else "")

    def row(kind: str, label: str, key: str) -> str:
        unit, _, meaning = KEYS[kind][key]
        return (f"| {label} | `{key}` | {unit_of(key, unit)} | {key_default(kind, key)} | "
                f"{meaning.replace(' [deg]', '')} |")

    head = ["| kind | key | unit | default | meaning |", "|---|---|---|---|---|"]
    lines = list(head)
    for kind, keys in KEYS.items():
        label = {"csv": "`FILE.csv`", "gcode": "`FILE.nc` (G-code)"}.get(kind, f"`{kind}`")
        own = [k for k in keys if k not in _COMMON]
        lines += [row(kind, label if n == 0 else "", key) for n, key in enumerate(own)]
    lines += ["", "Every kind also takes:", ""] + head
    lines += [row("circle", "all", key) for key in _COMMON]
    return "\n".join(lines) + "\n"


def _suggest(word: str, choices) -> str:
    close = difflib.get_close_matches(word, list(choices), n=3, cutoff=0.5)
    return f" Did you mean {' or '.join(repr(c) for c in close)}?" if close else ""


def _kind_of(name: str) -> tuple[str, str | None]:
    """The kind and, for files, the file path."""
    lowered = name.strip().lower()
    suffix = Path(lowered).suffix
    if suffix == ".csv":
        return "csv", name.strip()
    if suffix in GCODE_SUFFIXES:
        return "gcode", name.strip()
    for kind, aliases in _ALIASES.items():
        if lowered in aliases:
            return kind, None
    if lowered in KEYS and lowered not in ("csv", "gcode"):
        return lowered, None
    names = [k for k in KEYS if k not in ("csv", "gcode")]
    raise ConfigError(f"unknown trajectory {name!r}.{_suggest(lowered, names)} Known: "
                      f"{', '.join(names)}, or a file *.csv or *{'/*'.join(GCODE_SUFFIXES)}.\n"
                      + spec_help(with_keys=False))


def _parse_string(spec: str) -> tuple[str, dict[str, str]]:
    text = spec.strip()
    if not text:
        raise ConfigError("empty trajectory spec.\n" + spec_help())
    problem = not_a_regular_file(text)
    if problem:
        raise ConfigError(f"trajectory {text} {problem}: give a trajectory name, a .csv or a G-code file")
    if Path(text).is_file():
        return text, {}
    name, _, rest = text.partition(":")
    params: dict[str, str] = {}
    for item in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise ConfigError(f"trajectory spec {spec!r}: {item!r} is not KEY=VALUE")
        params[key.strip().lower()] = value.strip()
    return name, params


def _in_user_keys(message: str, kind: str, params: dict[str, Any]) -> str:
    """A builder's message with its argument names (``feed_m_s``) replaced by the keys as the spec wrote them
    (``feed``)."""
    table = KEYS[kind]
    by_alias = {k + _unit_suffix(u): k for k, (u, _, _) in table.items()}
    for key in params:
        name = key if key in table else by_alias.get(key)
        if name is not None:
            argument = name + _unit_suffix(table[name][0])
            message = re.sub(rf"\b{re.escape(argument)}\b", key, message)
    return message.replace("trajectory: ", f"trajectory {kind}: ", 1)


def _convert(kind: str, params: dict[str, Any], spec: Any) -> dict[str, Any]:
    table = KEYS[kind]
    by_alias = {k + _unit_suffix(u): k for k, (u, _, _) in table.items()}
    out: dict[str, Any] = {}
    for key, raw in params.items():
        name = key if key in table else by_alias.get(key)
        if name is None:
            raise ConfigError(
                f"trajectory {kind!r} has no key {key!r}.{_suggest(key, table)} Valid keys: "
                + ", ".join(f"{k}" + (f" [{u}]" if u else "") for k, (u, _, _) in table.items()))
        unit, convert, _ = table[name]
        try:
            out[name] = convert(raw)
        except (TypeError, ValueError, OverflowError) as exc:
            raise ConfigError(f"trajectory spec {spec!r}: {key}={raw!r} is not valid "
                              f"({exc}); expected a number" + (f" in {unit}" if unit else "")) from exc
    return out


def _common(p: dict[str, Any]) -> dict[str, Any]:
    kwargs = {}
    for key, arg in (("feed", "feed_m_s"), ("accel", "accel_m_s2"), ("jerk", "jerk_m_s3"),
                     ("dwell", "dwell_s")):
        if key in p:
            kwargs[arg] = p[key]
    return kwargs


def _centre(p: dict[str, Any]) -> dict[str, Any]:
    if "cx" in p or "cy" in p:
        return {"centre_m": (p.get("cx", 0.0), p.get("cy", 0.0))}
    return {}


def _build(kind: str, file: str | None, p: dict[str, Any]) -> Trajectory:
    common = _common(p)
    if kind == "circle":
        if not p:
            return shapes.canonical_circle()
        extra = {k: p[k] for k in ("start_angle_deg", "direction") if k in p}
        if "radius" in p:
            extra["radius_m"] = p["radius"]
        return shapes.circle(**extra, **_centre(p), **common)
    if kind == "line":
        kwargs = {"start_m": (p.get("x0", 0.0), p.get("y0", 0.0))}
        if "x1" in p or "y1" in p:
            kwargs["end_m"] = (p.get("x1", kwargs["start_m"][0]), p.get("y1", kwargs["start_m"][1]))
        if "length" in p:
            kwargs["length_m"] = p["length"]
        if "angle_deg" in p:
            kwargs["angle_deg"] = p["angle_deg"]
        return shapes.line(**kwargs, **common)
    if kind == "square":
        extra = {"side_m": p["side"]} if "side" in p else {}
        if "direction" in p:
            extra["direction"] = p["direction"]
        return shapes.square(**extra, **_centre(p), **common)
    if kind == "rectangle":
        extra = {a: p[k] for k, a in (("width", "width_m"), ("height", "height_m"),
                                      ("direction", "direction")) if k in p}
        return shapes.rectangle(**extra, **_centre(p), **common)
    if kind == "star":
        extra = {a: p[k] for k, a in (("points", "points"), ("outer_radius", "outer_radius_m"),
                                      ("inner_radius", "inner_radius_m"),
                                      ("rotation_deg", "rotation_deg")) if k in p}
        return shapes.star(**extra, **_centre(p), **common)
    if kind == "eight":
        extra = {"radius_m": p["radius"]} if "radius" in p else {}
        return shapes.figure_eight(**extra, **_centre(p), **common)
    if kind == "csv":
        return shapes.from_csv(file, closed=p.get("closed"), **common)
    extra = {"start_m": (p.get("x0", 0.0), p.get("y0", 0.0)), "closed": p.get("closed", False)}
    if "rapid" in p:
        extra["rapid_m_s"] = p["rapid"]
    return from_gcode(Path(file), **extra, **common)


def from_spec(spec: str | dict) -> Trajectory:
    """The trajectory a spec string or dict describes (see the module docstring for the grammar).

    Raises
    ------
    cosim.errors.ConfigError
        An unknown kind or key (with the closest valid names), a value that is not a number, a
        missing file, or invalid geometry.
    """
    if isinstance(spec, Trajectory):
        return spec
    if isinstance(spec, dict):
        params = {str(k).lower(): v for k, v in spec.items()}
        name = params.pop("kind", None) or params.pop("file", None)
        if name is None:
            raise ConfigError(f"trajectory spec {spec!r} needs a 'kind' (or 'file') entry.\n"
                              + spec_help())
        name = str(name)
    elif isinstance(spec, str):
        name, params = _parse_string(spec)
    else:
        raise ConfigError(f"a trajectory spec is a string or a dict, not {type(spec).__name__}")
    kind, file = _kind_of(name)
    converted = _convert(kind, params, spec)
    try:
        traj = _build(kind, file, converted)
    except ConfigError as exc:
        raise ConfigError(_in_user_keys(str(exc), kind, params)) from None
    traj.spec = spec if isinstance(spec, str) else dict(spec)
    return traj

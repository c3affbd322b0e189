"""FMU variables as a plant file uses them: lookup, causality, declared units, scales and gains.

Every function takes ``here``, the ``FILE:LINE: [table] key`` prefix of its messages.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from cosim.errors import ConfigError, VariableError
from cosim.fmi import FmuArchive
from cosim.plants.plantfile.source import finite_number
from cosim.plants.units import DIMENSIONLESS, Affine, Unit, fmu_units, parse_unit, to_si


def find_variable(archive: FmuArchive, name: Any, here: str, purpose: str):
    """The variable ``name`` of ``archive``; :class:`VariableError` naming the candidates of ``purpose``
    (``input``, ``output``, ``parameter``) when it is missing or does not exist."""
    if not isinstance(name, str) or not name:
        kinds = {"input": ("input",), "output": ("output",), "parameter": ("parameter",)}.get(purpose, ())
        choices = [v.name for v in archive.variables.values() if not kinds or v.causality in kinds]
        raise VariableError(f"{here}: name the FMU variable (variable = \"...\"); {archive.path.name}'s "
                            f"{purpose}s are: {', '.join(choices) or 'none'}")
    try:
        return archive.variable(name, purpose)
    except VariableError as exc:
        raise VariableError(f"{here}: {exc}") from None


def check_causality(var, archive: FmuArchive, here: str, direction: str) -> None:
    """:class:`VariableError` unless ``var`` can serve as an ``input``, ``output`` or ``start`` value."""
    if direction == "input":
        if var.causality != "input" or var.type != "Real":
            raise VariableError(f"{here}: {var.name!r} of {archive.path.name} is a {var.type} {var.causality}, "
                                "not a Real input; the controller's commands and disturbances need Real inputs.")
    elif direction == "output":
        if var.type != "Real" or var.causality not in ("output", "local"):
            raise VariableError(f"{here}: {var.name!r} of {archive.path.name} is a {var.type} {var.causality}; "
                                "a measured signal must be a Real output.")
    else:
        check_settable(var, archive, here)
        if var.type != "Real":
            raise VariableError(f"{here}: {var.name!r} of {archive.path.name} is {var.type}, not Real")


def check_settable(var, archive: FmuArchive, here: str) -> None:
    """:class:`VariableError` unless ``var`` may be set before the run (parameter, input or start value)."""
    if var.variability == "constant" or not (var.causality in ("parameter", "input")
                                              or var.initial in ("exact", "approx")):
        raise VariableError(f"{here}: {var.name!r} of {archive.path.name} is a {var.variability} {var.causality} "
                            "and cannot be set; only parameters, inputs and variables with a start value can.")


def check_same_dimension(source: Unit, target: Unit, here: str, what: str) -> None:
    """:class:`ConfigError` (with how to state a conversion) if the two units differ in dimension."""
    if not source.same_dimension(target):
        raise ConfigError(f"{here}: unit mismatch: {what}: {source.dimension} is not {target.dimension}. Map a "
                          "variable of the right kind, or state the conversion with gain and gain_unit (e.g. "
                          "gain = 0.49, gain_unit = \"N.m/V\" for an amplifier command into a torque).")


def read_unit(text: Any, here: str) -> Unit:
    """A unit string of the plant file (``"N.m/V"``), with ``here`` in its error."""
    try:
        return parse_unit(text)
    except ConfigError as exc:
        raise ConfigError(f"{here}: {exc}") from None


def units_of(archive: FmuArchive) -> dict[str, Unit]:
    """The units an FMU defines, read once per archive."""
    if not hasattr(archive, "_cosim_units"):
        archive._cosim_units = fmu_units(archive)
    return archive._cosim_units


def unit_name(var) -> str | None:
    """The unit a variable declares, directly or through its declared type."""
    return var.unit or None


def declared_unit(archive: FmuArchive, var, here: str, override: Any, on_purpose: bool = False) -> Unit | None:
    """The unit of ``var``: the plant file's ``unit`` override, else the FMU's declared one, else ``None``.

    An override that contradicts a unit the FMU declares and defines (another dimension, factor or offset) is
    refused unless ``on_purpose`` (the plant file's ``unit_override = true``): a wrong one is a silent scale error.
    """
    if override is not None:
        stated = read_unit(override, here)
        name = unit_name(var)
        defined = units_of(archive).get(name) if name else None
        if defined is not None and not on_purpose and not _same_unit(stated, defined):
            raise ConfigError(f"{here}: unit = \"{stated.name}\" contradicts the unit {archive.path.name} declares "
                              f"for {var.name!r}: {defined.describe()} (1 {name} = {defined.factor:g} SI, "
                              f"1 {stated.name} = {stated.factor:g} SI). Remove unit (cosim converts the declared "
                              "unit itself), or, if the FMU's declaration is wrong, say so with unit_override = true")
        return stated
    name = unit_name(var)
    if not name:
        return None
    defined = units_of(archive).get(name)
    if defined is None:
        raise ConfigError(f"{here}: {archive.path.name} declares the unit {name!r} for {var.name!r} but does not "
                          "define it in its UnitDefinitions, so cosim cannot convert it. State what it means "
                          f"with unit = \"...\" (e.g. unit = \"{name}\" if it is written in SI symbols) or give "
                          "scale = (SI units per FMU unit).")
    return defined


def _same_unit(a: Unit, b: Unit) -> bool:
    """Whether two units convert to SI alike (same dimension, factor and offset)."""
    return (a.same_dimension(b) and math.isclose(a.factor, b.factor, rel_tol=1e-9)
            and math.isclose(a.offset, b.offset, rel_tol=1e-9, abs_tol=1e-12))


def is_relative(var) -> bool:
    """Whether ``var`` is a ``relativeQuantity`` (a difference: unit offsets do not apply)."""
    return var.relative_quantity


def raw_to_si(archive: FmuArchive, var, here: str, scale: Any, unit: Any,
              keys: tuple[str, str] = ("scale", "unit"), unit_override: bool = False) -> tuple[Affine, Unit | None]:
    """Raw FMU value -> SI value of ``var``, and its unit (``None``: undeclared, scaled by hand).

    ``scale`` and ``unit`` are what the plant file states for this variable, under the key names
    ``keys`` (for messages); ``unit_override`` lets ``unit`` contradict the FMU's declared unit.
    """
    scale_key, unit_key = keys
    declared = declared_unit(archive, var, here, unit, unit_override)
    if declared is None:
        if scale is None:
            raise ConfigError(f"{here}: {archive.path.name}'s variable {var.name!r} declares no unit, so cosim "
                              f"cannot convert it or check its dimension: state {scale_key} = (SI units per FMU "
                              f"unit, e.g. 0.001 for mm) or {unit_key} = \"...\".")
        return Affine(finite_number(scale, here, scale_key), 0.0), None
    if scale is not None and unit is None:
        raise ConfigError(f"{here}: {archive.path.name} declares the unit {unit_name(var)!r} for {var.name!r}, which "
                          f"cosim converts automatically: remove {scale_key} (or override the unit with "
                          f"{unit_key} = \"...\")")
    if scale is not None:
        raise ConfigError(f"{here}: give {unit_key} or {scale_key}, not both")
    return to_si(declared, is_relative(var)), declared


def read_gain(spec: Mapping[str, Any], here: str) -> tuple[float, Unit]:
    """``gain * sign`` in SI and the ``gain_unit`` of a route or connection (dimensionless by default)."""
    gain = finite_number(spec.get("gain", 1.0), here, "gain")
    sign = spec.get("sign", 1)
    if isinstance(sign, bool) or sign not in (1, -1):
        raise ConfigError(f"{here}: sign must be 1 or -1, got {sign!r}")
    gain_unit = read_unit(spec["gain_unit"], here) if "gain_unit" in spec else DIMENSIONLESS
    if gain_unit.offset:
        raise ConfigError(f"{here}: gain_unit cannot have an offset")
    return gain * sign * gain_unit.factor, gain_unit

"""``[signals]`` and ``[model_parameters]``: the controller's signals and the scenario parameters on FMU variables."""

from __future__ import annotations

from typing import Any, Mapping

from cosim.errors import ConfigError
from cosim.plants.plantfile.description import NOMINAL_KEYS, REQUIRED_SIGNALS, SIGNALS, FmuUnit, Route
from cosim.plants.plantfile.source import PlantSource, close_matches
from cosim.plants.plantfile.variables import (check_causality, check_same_dimension, find_variable, raw_to_si,
                                              read_gain)
from cosim.plants.units import DIMENSIONLESS, Affine, Unit, parse_unit

_ROUTE_KEYS = {"fmu", "variable", "gain", "gain_unit", "scale", "sign", "unit", "unit_override"}


class Feeds:
    """Which signals and connections feed each FMU input; several on one input are summed.

    The FMU receives ``raw = (sum of the terms in SI - offset) / factor`` for an input whose unit
    maps raw values to SI as ``factor * raw + offset``: each term converts its own signal (gain,
    gain_unit, sign) into the input's quantity, and the unit's offset is applied once.
    """

    def __init__(self) -> None:
        #: ``(fmu, variable)`` -> [(label, where, raw -> SI map of the input as this term states it)].
        self.terms: dict[tuple[str, str], list[tuple[str, str, Affine]]] = {}

    def feed(self, fmu: str, variable: str, label: str, here: str, to_si_map: Affine, affine: Affine) -> Affine:
        """Record ``label`` (a signal, or ``fmu.variable`` of a connection's source) as a term of
        ``fmu.variable`` and return its conversion into the sum.

        ``affine`` maps the term's value to the raw input value as if it were alone; for every
        term after the first the unit's offset is taken out of it, so that it counts once.

        Raises
        ------
        ConfigError
            ``label`` already feeds this input, or the terms state different units or scales for it.
        """
        terms = self.terms.setdefault((fmu, variable), [])
        for other, where, other_si in terms:
            if other == label:
                raise ConfigError(f"{here}: {fmu}.{variable} is already fed by {label} ({where})")
            if other_si != to_si_map:
                raise ConfigError(f"{here}: {fmu}.{variable} is also fed by {other} ({where}), which gives it another "
                                  f"unit or scale (SI = {other_si.gain:.9g} * raw + {other_si.offset:.9g} there, "
                                  f"{to_si_map.gain:.9g} * raw + {to_si_map.offset:.9g} here); one input has one "
                                  "unit: state the same unit or scale for every signal on it")
        terms.append((label, here, to_si_map))
        if len(terms) == 1:
            return affine
        return Affine(affine.gain, affine.offset - to_si_map.inverse().offset)

    def sums(self) -> dict[str, list[str]]:
        """``"fmu.variable"`` -> the labels of its terms, for every input fed by more than one."""
        return {f"{fmu}.{variable}": [label for label, _, _ in terms]
                for (fmu, variable), terms in self.terms.items() if len(terms) > 1}


def read_signals(source: PlantSource, units: Mapping[str, FmuUnit], feeds: Feeds, table: dict[str, Any],
                 kind: str = "rotary") -> tuple[dict[str, Route], dict[str, Route], dict[str, Route]]:
    """The routes of ``[signals]``: inputs, outputs and start values, by controller signal.

    ``kind`` is the nominal model's (``rotary`` or ``linear``): it sets the unit of the loads
    ``d_x``, ``d_y`` (:func:`signal_unit`).
    """
    where = source.where
    for name in REQUIRED_SIGNALS:
        if name not in table:
            raise ConfigError(f"{where('signals', name)}: missing; the controller needs {name} "
                              f"({SIGNALS[name][1]}). Add {name} = {{ fmu = \"...\", variable = \"...\" }} "
                              "to [signals].")
    groups: dict[str, dict[str, Route]] = {"input": {}, "output": {}, "start": {}}
    for name, spec in table.items():
        if name not in SIGNALS:
            raise ConfigError(f"{where('signals', name)}: unknown signal.{close_matches(name, SIGNALS)} The "
                              f"controller's signals are {', '.join(SIGNALS)}.")
        direction = SIGNALS[name][0]
        groups[direction][name] = read_route(source, units, feeds, ("signals", name), spec, name,
                                             parse_unit(signal_unit(name, kind)), direction)
    return groups["input"], groups["output"], groups["start"]


def signal_unit(name: str, kind: str) -> str:
    """The SI unit of controller signal ``name`` on a plant whose nominal model is ``kind``.

    The loads ``d_x``, ``d_y`` enter where the drive's effort does, in its unit: a torque at the
    motor shaft [N m] for a rotary model, a force at the carriage [N] for a linear one.
    """
    if name in ("d_x", "d_y") and kind == "linear":
        return "N"
    return SIGNALS[name][1]


def read_model_parameters(source: PlantSource, units: Mapping[str, FmuUnit], feeds: Feeds, table: dict[str, Any],
                          kind: str) -> dict[str, Route]:
    """``[model_parameters]``: scenario parameter (``J_x``, ``B_x``, ...) -> FMU parameter and conversion."""
    model = {}
    keys = NOMINAL_KEYS[kind]
    for name, spec in table.items():
        if name not in keys:
            raise ConfigError(f"{source.where('model_parameters', name)}: not a {kind} model parameter."
                              f"{close_matches(name, keys)} Allowed: {', '.join(keys)}.")
        unit, field, axis = keys[name]
        model[f"{field}_{axis}"] = read_route(source, units, feeds, ("model_parameters", name), spec, name,
                                              parse_unit(unit), "start")
    return model


def read_route(source: PlantSource, units: Mapping[str, FmuUnit], feeds: Feeds, path: tuple[str, ...], spec: Any,
               signal: str, signal_unit: Unit, direction: str) -> Route:
    """One signal on one FMU variable, with the conversion its units, scale, gain and sign imply."""
    here = source.where(*path)
    if isinstance(spec, str):
        spec = {"variable": spec}
    if not isinstance(spec, dict):
        raise ConfigError(f"{here}: write {{ fmu = \"...\", variable = \"...\" }} or the variable name, got {spec!r}")
    source.check_keys(spec, path, _ROUTE_KEYS)
    fmu = spec.get("fmu")
    if fmu is None:
        if len(units) > 1:
            raise ConfigError(f"{here}: the plant has several FMUs ({', '.join(units)}); say which with "
                              "fmu = \"...\"")
        fmu = next(iter(units))
    if fmu not in units:
        raise ConfigError(f"{here}: no [fmu.{fmu}] table.{close_matches(str(fmu), units)} FMUs: {', '.join(units)}")
    archive = units[fmu].archive
    purpose = {"input": "input", "output": "output", "start": "parameter"}[direction]
    var = find_variable(archive, spec.get("variable"), here, purpose)
    check_causality(var, archive, here, direction)
    on_purpose = spec.get("unit_override", False)
    if not isinstance(on_purpose, bool):
        raise ConfigError(f"{here}: unit_override must be true or false, got {on_purpose!r}")
    if on_purpose and spec.get("unit") is None:
        raise ConfigError(f"{here}: unit_override = true needs the unit it puts in place of the FMU's (unit = \"...\")")
    to_si_map, declared = raw_to_si(archive, var, here, spec.get("scale"), spec.get("unit"), unit_override=on_purpose)
    gain, gain_unit = read_gain(spec, here)
    if declared is not None:
        with_gain = f" times gain_unit {gain_unit.name}" if gain_unit is not DIMENSIONLESS else ""
        if direction == "output":
            check_same_dimension(declared.times(gain_unit), signal_unit, here,
                                 f"{signal} [{signal_unit.name}] from {var.name!r} [{declared.name}]{with_gain}")
        else:
            check_same_dimension(signal_unit.times(gain_unit), declared, here,
                                 f"{signal} [{signal_unit.name}]{with_gain} into {var.name!r} [{declared.name}]")
    if direction == "output":
        return Route(signal, fmu, var.name, to_si_map.then(Affine(gain, 0.0)))
    affine = Affine(gain, 0.0).then(to_si_map.inverse())
    if direction == "input":
        affine = feeds.feed(fmu, var.name, signal, here, to_si_map, affine)
    return Route(signal, fmu, var.name, affine)

"""The ``[fmu.NAME]`` tables of a plant file: which FMU files, their instances, stepping order and parameters."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

from cosim.errors import ConfigError, FmuFileError, VariableError
from cosim.fmi import FmuArchive
from cosim.plants.plantfile.description import FmuUnit
from cosim.plants.plantfile.source import PlantSource, finite_number
from cosim.plants.plantfile.variables import (check_same_dimension, check_settable, declared_unit, find_variable,
                                              read_unit)
from cosim.plants.units import to_si

_FMU_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


def read_fmus(source: PlantSource, table: dict[str, Any], order: Any, archives: dict,
              run_options: dict[str, Any] | None = None) -> list[FmuUnit]:
    """The FMU instances of ``[fmu.*]``: in ``[plant] order`` if given, else in the tables' order (which the
    loader then sorts along the connections, :func:`cosim.plants.order.stepping_order`).

    ``archives`` collects the opened FMU files by path and interface (one per file, shared by its instances);
    the caller closes them. ``run_options`` holds the run's ``interface`` and ``tolerance``, the defaults of
    the tables' own ``interface`` and ``tolerance`` keys.
    """
    run_options = run_options or {}
    where = source.where
    if not table:
        raise ConfigError(f"{source.path}: no FMU: add a table [fmu.NAME] with file = \"plant.fmu\"")
    units = []
    for name, spec in table.items():
        if not _FMU_NAME.match(name):
            raise ConfigError(f"{where('fmu', name)}: FMU names are letters, digits, '_' and '-', starting "
                              f"with a letter; got {name!r}")
        if not isinstance(spec, dict):
            raise ConfigError(f"{where('fmu', name)}: must be a table with file = \"...\"")
        source.check_keys(spec, ("fmu", name), {"file", "parameters", "ssp", "system", "interface", "tolerance"})
        options = _run_options(source, name, spec, run_options)
        if "ssp" in spec:
            archive = _system(source, name, spec, archives)
        elif "file" not in spec or not isinstance(spec["file"], str):
            raise ConfigError(f"{where('fmu', name)}: needs file = \"path/to/model.fmu\" (relative to the "
                              "plant file), or ssp = \"path/to/system.ssp\"")
        else:
            if "system" in spec:
                raise ConfigError(f"{where('fmu', name, 'system')}: system = ... selects a system of an SSP; "
                                  "it needs ssp = \"FILE.ssp\" in place of file")
            archive = _archive(source, spec["file"], ("fmu", name, "file"), archives, options)
        parameters = _parameters(source, name, archive, source.table(spec, "parameters", ("fmu", name)))
        units.append(FmuUnit(name, archive, parameters))
    _check_single_instances(source, units)
    if order is None:
        return units  # the loader orders them along their connections
    names = [u.name for u in units]
    if not (isinstance(order, list) and sorted(map(str, order)) == sorted(names)):
        raise ConfigError(f"{where('plant', 'order')}: must list every FMU once ({', '.join(names)}), "
                          f"got {order!r}")
    return [next(u for u in units if u.name == n) for n in order]


def fmu_file(source: PlantSource, file: str) -> Path:
    """The FMU path of a ``file = ...`` entry (relative to the plant file's folder)."""
    resolved = Path(file) if Path(file).is_absolute() else source.path.parent / file
    return Path(os.path.normpath(resolved))


def _run_options(source: PlantSource, name: str, spec: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
    """``interface`` ("cs" or "me") and ``tolerance`` of ``[fmu.NAME]``, else the run's."""
    interface = spec.get("interface", defaults.get("interface"))
    if interface not in (None, "cs", "me"):
        raise ConfigError(f"{source.where('fmu', name, 'interface')}: \"cs\" (Co-Simulation) or \"me\" (Model "
                          f"Exchange), got {interface!r}")
    tolerance = spec.get("tolerance", defaults.get("tolerance"))
    if tolerance is not None:
        tolerance = finite_number(tolerance, source.where("fmu", name, "tolerance"), "tolerance")
        if not 0.0 < tolerance < 1.0:
            raise ConfigError(f"{source.where('fmu', name, 'tolerance')}: the relative tolerance of the Model "
                              f"Exchange solver is between 0 and 1, got {tolerance!r}")
    return {"interface": interface, "tolerance": tolerance}


def _archive(source: PlantSource, file: str, path: tuple[str, ...], archives: dict,
             options: dict[str, Any] | None = None) -> FmuArchive:
    resolved = fmu_file(source, file)
    options = options or {}
    key = (resolved, options.get("interface"), options.get("tolerance"))
    if key not in archives:
        try:
            archives[key] = FmuArchive(resolved, **options)
        except FmuFileError as exc:
            raise FmuFileError(f"{source.where(*path)} = {file!r}: {exc}") from exc
    return archives[key]


def _system(source: PlantSource, name: str, spec: dict[str, Any], archives: dict):
    """The SSP system of ``[fmu.NAME] ssp = ...`` (one opened copy per instance: its components are its own)."""
    from cosim.plants.ssp.system import SspSystem

    if "file" in spec:
        raise ConfigError(f"{source.where('fmu', name)}: give file = ... (an FMU) or ssp = ... (an SSP system), "
                          "not both")
    for key in ("ssp", "system"):
        if key in spec and not isinstance(spec[key], str):
            raise ConfigError(f"{source.where('fmu', name, key)}: must be a string, got {spec[key]!r}")
    resolved = fmu_file(source, spec["ssp"])
    try:
        system = SspSystem(resolved, spec.get("system"))
    except (ConfigError, FmuFileError, VariableError) as exc:
        raise type(exc)(f"{source.where('fmu', name, 'ssp')} = {spec['ssp']!r}: {exc}") from exc
    archives[(resolved, name)] = system
    return system


def _check_single_instances(source: PlantSource, units: list[FmuUnit]) -> None:
    counts: dict[Path, list[str]] = {}
    for unit in units:
        counts.setdefault(unit.archive.path, []).append(unit.name)
    for file, names in counts.items():
        archive = next(u.archive for u in units if u.archive.path == file)
        if len(names) > 1 and archive.can_instantiate_once_only:
            raise FmuFileError(f"{source.where('fmu', names[1], 'file')}: {file.name} says "
                               f"canBeInstantiatedOnlyOncePerProcess=true, but [fmu.{names[0]}] and "
                               f"[fmu.{names[1]}] both instantiate it. Use a copy of the FMU file for the "
                               "second instance (if its vendor allows) or a two-axis FMU.")


def _parameters(source: PlantSource, fmu: str, archive: FmuArchive, table: dict[str, Any]) -> dict[str, Any]:
    """``[fmu.NAME.parameters]`` in the FMU's own units (``{ value, unit }`` entries converted)."""
    values = {}
    for name, value in table.items():
        here = source.where("fmu", fmu, "parameters", name)
        var = find_variable(archive, name, here, "parameter")
        check_settable(var, archive, here)
        if isinstance(value, dict):
            source.check_keys(value, ("fmu", fmu, "parameters", name), {"value", "unit"})
            if "value" not in value or "unit" not in value:
                raise ConfigError(f"{here}: write a number in the FMU's unit, or {{ value = ..., unit = \"...\" }}")
            given = read_unit(value["unit"], here)
            declared = declared_unit(archive, var, here, None)
            if declared is None:
                raise ConfigError(f"{here}: {name!r} declares no unit, so {value['unit']!r} cannot be converted; "
                                  "give the number in the FMU's own unit")
            check_same_dimension(given, declared, here, f"the parameter {name!r}")
            values[name] = to_si(given).then(to_si(declared).inverse())(finite_number(value["value"], here, "value"))
        elif isinstance(value, (bool, int, float, str)):
            values[name] = value
        else:
            raise ConfigError(f"{here}: a parameter value must be a number, Boolean or string, got {value!r}")
    return values

"""``cosim info --ssp``: what an SSP declares, read without opening its FMUs."""

from __future__ import annotations

from pathlib import Path

from cosim.plants.ssp.reader import Connector, System, read_ssp


def ssp_info_text(path: str | Path) -> str:
    """Systems (with their paths for ``system = ...``), components, connectors with units, connections and
    parameter sets of the SSP at ``path``."""
    structure = read_ssp(path)
    lines = [f"SSP            {structure.file}", f"version        {structure.version}",
             f"name           {structure.name or '-'}",
             "units          " + (", ".join(structure.units) or "none defined")]
    if structure.default_experiment:
        lines.append("default exp.   " + ", ".join(f"{k}={v:g}" for k, v in structure.default_experiment.items()))
    for system in structure.root.all_systems():
        lines += ["", *_system_lines(system)]
    return "\n".join(lines)


def _connector_text(c: Connector) -> str:
    return f"{c.name} ({c.kind}, {c.type or 'type of its variable'}{', ' + c.unit if c.unit else ''})"


def _system_lines(system: System) -> list[str]:
    lines = [f"system {system.path}   (plant file: system = \"{system.path}\")"]
    lines += [f"  connector  {_connector_text(c)}" for c in system.connectors]
    for component in system.components:
        lines.append(f"  component  {component.name}: {component.source}, implementation {component.implementation}")
        lines += [f"    connector  {_connector_text(c)}" for c in component.connectors]
        for parameter_set in component.parameter_sets:
            lines += _parameter_lines(parameter_set, "    ")
    lines += [f"  sub-system {s.name}" for s in system.systems]
    for c in system.connections:
        transform = f"  (x {c.factor:g} + {c.offset:g})" if (c.factor, c.offset) != (1.0, 0.0) else ""
        lines.append(f"  connection {c.start_element or '(system)'}.{c.start_connector} -> "
                     f"{c.end_element or '(system)'}.{c.end_connector}{transform}")
    for parameter_set in system.parameter_sets:
        lines += _parameter_lines(parameter_set, "  ")
    return lines


def _parameter_lines(parameter_set, indent: str) -> list[str]:
    lines = [f"{indent}parameter set {parameter_set.name or '-'} ({parameter_set.where.split(', ')[-1]})"]
    lines += [f"{indent}  {p.name} = {p.value!r}{' ' + p.unit if p.unit else ''}" for p in parameter_set.parameters]
    return lines

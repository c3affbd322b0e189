"""One SSP system as one instance of a plant file: :class:`SspSystem` (what it declares) and
:class:`SystemPlant` (its components stepped as a :class:`~cosim.plants.mapped.MappedPlant`).

The system's variables are its connectors (``U``) and its components' parameters and outputs
(``COMPONENT.VARIABLE``). A connection applies ``end = factor * unit_conversion(start) + offset``: as SSP 1.0
defines its ``LinearTransformation``, the start's value is converted into the end connector's unit first. A unit's
offset is left out for a ``relativeQuantity`` (a difference); a system connector is one when every component
variable it is connected to is. The components step in :func:`cosim.plants.order.stepping_order` from the
system's input connectors.
"""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
import types
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from cosim.errors import ConfigError, VariableError
from cosim.fmi import FmuArchive
from cosim.fmi.variables import Variable
from cosim.plant import Plant
from cosim.plants.order import Link, direct_outputs, late_links, stepping_order
from cosim.plants.ssp.reader import Connection as SspConnection
from cosim.plants.ssp.reader import System, SystemStructure, read_ssp
from cosim.plants.units import Affine, Unit, conversion, from_fmi, parse_unit, to_si

_CAUSALITY = {"input": "input", "output": "output", "parameter": "parameter", "calculatedParameter": "calculatedParameter"}


@dataclasses.dataclass(frozen=True)
class _Unit:
    name: str
    archive: FmuArchive
    parameters: dict[str, Any]


@dataclasses.dataclass(frozen=True)
class _Route:
    signal: str
    fmu: str
    variable: str
    affine: Affine


@dataclasses.dataclass(frozen=True)
class _Coupling:
    source_fmu: str
    source_variable: str
    target_fmu: str
    target_variable: str
    affine: Affine


class SspSystem:
    """An SSP system opened for a run; close it to remove the extracted component FMUs.

    Parameters
    ----------
    path : str or Path
        The ``.ssp`` archive or bare ``.ssd`` file.
    system : str or None
        The dotted path of a sub-system (``"SuT"``, ``"root.drive"``); ``None``: the root system.

    Attributes
    ----------
    variables : dict of str to Variable
        The connectors, then ``COMPONENT.VARIABLE`` for every component parameter and output.
    components : dict of str to FmuArchive
        By component name, in declared order.
    order : list of str
        The components' stepping order; :attr:`late` the internal connections it makes one step late.
    """

    def __init__(self, path: str | Path, system: str | None = None) -> None:
        self.path = Path(path)
        self.structure: SystemStructure = read_ssp(self.path)
        root = self.structure.root
        found = root if system is None else root.find(system)
        if found is None:
            paths = ", ".join(s.path for s in root.all_systems())
            raise ConfigError(f"{self.path}: no system {system!r}; it has {paths}")
        self.system: System = found
        if found.systems:
            raise ConfigError(f"{self.path}: system {found.path!r} contains the sub-system(s) "
                              f"{', '.join(s.name for s in found.systems)}, which cosim does not flatten; select "
                              "one with system = \"PATH\", or flatten the system in its tool")
        self._folder = Path(tempfile.mkdtemp(prefix="cosim-ssp-"))
        self.components: dict[str, FmuArchive] = {}
        self.run_problems: list[str] = []
        self.run_warnings: list[str] = []
        try:
            self._open_components()
            self.variables: dict[str, Variable] = self._variables()
            self.inputs, self.outputs, self.couplings, self.parameter_routes = self._connections()
            self.parameters = self._parameter_values()
            self.order, self.late = self._order()
        except BaseException:
            self.close()
            raise
        self.model_description = types.SimpleNamespace(
            modelName=found.name, generationTool=f"SSP {self.structure.version}", guid="",
            defaultExperiment=(types.SimpleNamespace(startTime=self.structure.default_experiment.get("startTime"),
                                                     stopTime=self.structure.default_experiment.get("stopTime"),
                                                     stepSize=None, tolerance=None)
                               if self.structure.default_experiment else None))

    # -- reading ---------------------------------------------------------------------------------------
    def _open_components(self) -> None:
        for c in self.system.components:
            target = self._folder / f"{len(self.components)}_{Path(c.source).name}"
            target.write_bytes(self.structure.resources.read(c.source, f"component {c.name!r}"))
            try:
                interface = {"ModelExchange": "me", "CoSimulation": "cs"}.get(c.implementation)  # any: CS if any
                self.components[c.name] = FmuArchive(target, interface=interface)
            except Exception as exc:
                raise type(exc)(f"{self.path}: component {c.name!r} ({c.source}): {exc}") from exc

    def _variables(self) -> dict[str, Variable]:
        result = {}
        relative = self._relative_connectors()
        for c in self.system.connectors:
            if c.kind not in _CAUSALITY:
                raise ConfigError(f"{self.path}: system connector {c.name!r} is of kind {c.kind!r}; cosim maps "
                                  "input, output and parameter connectors")
            result[c.name] = Variable(name=c.name, type=c.type or "Real", fmi_type=c.type or "Real",
                                      causality=_CAUSALITY[c.kind],
                                      variability="fixed" if "arameter" in c.kind else "continuous",
                                      initial=None, start=None, unit=c.unit, relative_quantity=relative.get(c.name, False),
                                      description=f"connector of system {self.system.path}", value_reference=-1)
        for name, archive in self.components.items():
            for v in archive.variables.values():
                if v.causality in ("parameter", "output", "calculatedParameter"):
                    result[f"{name}.{v.name}"] = dataclasses.replace(v, name=f"{name}.{v.name}")
        return result

    def _relative_connectors(self) -> dict[str, bool]:
        """Per system connector: whether every component variable connected to it is a relative quantity."""
        connected: dict[str, list[bool]] = {}
        for c in self.system.connections:
            if c.start_element is None and c.end_element in self.components:
                own, element, variable = c.start_connector, c.end_element, c.end_connector
            elif c.end_element is None and c.start_element in self.components:
                own, element, variable = c.end_connector, c.start_element, c.start_connector
            else:
                continue
            var = self.components[element].variables.get(variable)
            if var is not None:
                connected.setdefault(own, []).append(var.relative_quantity)
        return {name: all(flags) for name, flags in connected.items()}

    @property
    def unit_definitions(self) -> dict[str, dict[str, float]]:
        merged: dict[str, dict[str, float]] = dict(self.structure.units)
        for name, archive in self.components.items():
            for unit, base in archive.unit_definitions.items():
                if unit in merged and merged[unit] != base:
                    raise ConfigError(f"{self.path}: component {name!r} defines the unit {unit!r} differently from "
                                      "the system or another component")
                merged[unit] = base
        return merged

    def _unit(self, name: str | None, where: str) -> Unit | None:
        if not name:
            return None
        defined = self.unit_definitions.get(name)
        if defined is not None:
            return from_fmi(name, defined)
        try:
            return parse_unit(name)
        except ConfigError as exc:
            raise ConfigError(f"{self.path}: {where}: {exc}") from None

    def _end(self, element: str | None, connector: str, where: str) -> tuple[Variable, Unit | None]:
        if element is None:
            var = self.variables.get(connector)
            if var is None or "." in connector:
                raise ConfigError(f"{self.path}: {where}: system {self.system.path!r} has no connector {connector!r}")
            return var, self._unit(var.unit, where)
        archive = self.components.get(element)
        if archive is None:
            raise ConfigError(f"{self.path}: {where}: no component {element!r} in system {self.system.path!r}")
        var = archive.variable(connector, f"variable (connector of component {element!r})")
        declared = next((c for comp in self.system.components if comp.name == element
                         for c in comp.connectors if c.name == connector), None)
        unit = (declared.unit if declared is not None and declared.unit else None) or var.unit
        return var, self._unit(unit, where)

    def _affine(self, c: SspConnection, where: str) -> Affine:
        """``end = factor * conversion(start) + offset`` (SSP 1.0: the unit conversion comes first)."""
        (start_var, start_unit), (end_var, end_unit) = (self._end(c.start_element, c.start_connector, where),
                                                        self._end(c.end_element, c.end_connector, where))
        linear = Affine(c.factor, c.offset)
        if start_unit is None or end_unit is None:
            return linear
        if not start_unit.same_dimension(end_unit):
            raise ConfigError(f"{self.path}: {where}: unit mismatch: {start_unit.name} into {end_unit.name}")
        converted = to_si(start_unit, start_var.relative_quantity).then(
            to_si(end_unit, end_var.relative_quantity).inverse())
        return converted.then(linear)

    def _connections(self):
        inputs: dict[str, list[tuple[str, str, Affine]]] = {}
        outputs: dict[str, tuple[str, str, Affine]] = {}
        couplings: list[_Coupling] = []
        parameter_routes: dict[str, list[tuple[str, str, Affine]]] = {}
        for c in self.system.connections:
            where = (f"connection {c.start_element or '(system)'}.{c.start_connector} -> "
                     f"{c.end_element or '(system)'}.{c.end_connector}")
            affine = self._affine(c, where)
            if c.start_element is None and c.end_element is None:
                raise ConfigError(f"{self.path}: {where} joins two system connectors; cosim needs a component between")
            if c.start_element is None:
                kind = self.variables[c.start_connector].causality
                target = parameter_routes if kind == "parameter" else inputs
                target.setdefault(c.start_connector, []).append((c.end_element, c.end_connector, affine))
            elif c.end_element is None:
                if c.end_connector in outputs:
                    raise ConfigError(f"{self.path}: {where}: the system output {c.end_connector!r} is connected twice")
                outputs[c.end_connector] = (c.start_element, c.start_connector, affine)
            else:
                couplings.append(_Coupling(c.start_element, c.start_connector, c.end_element, c.end_connector, affine))
        return inputs, outputs, couplings, parameter_routes

    def _parameter_values(self) -> dict[str, dict[str, Any]]:
        """Per component: parameter -> value in its own unit, from the system's and the component's bindings."""
        values: dict[str, dict[str, Any]] = {name: {} for name in self.components}
        for parameter_set in self.system.parameter_sets:
            for p in parameter_set.parameters:
                head, dot, rest = p.name.partition(".")
                if dot and head in self.components:
                    self._bind(values, head, rest, p, parameter_set.where)
                elif p.name in self.parameter_routes:
                    for component, variable, affine in self.parameter_routes[p.name]:
                        given = self._unit(p.unit, parameter_set.where)
                        connector = self._unit(self.variables[p.name].unit, parameter_set.where)
                        value = p.value
                        if isinstance(value, float) and given is not None and connector is not None:
                            value = conversion(given, connector, self.variables[p.name].relative_quantity)(value)
                        values[component][variable] = affine(value) if isinstance(value, float) else value
                else:
                    raise ConfigError(f"{self.path}: {parameter_set.where}: parameter {p.name!r} names neither "
                                      "COMPONENT.VARIABLE nor a parameter connector of the system")
        for component in self.system.components:
            for parameter_set in component.parameter_sets:
                for p in parameter_set.parameters:
                    self._bind(values, component.name, p.name, p, parameter_set.where)
        return values

    def _bind(self, values, component: str, variable: str, p, where: str) -> None:
        archive = self.components[component]
        var = archive.variable(variable, f"parameter (bound by {where})")
        if var.causality not in ("parameter", "input") and var.initial != "exact":
            raise ConfigError(f"{self.path}: {where}: {component}.{variable} is a {var.causality}, not a parameter")
        value = p.value
        if isinstance(value, float) and p.unit and var.unit and p.unit != var.unit:
            value = conversion(self._unit(p.unit, where), self._unit(var.unit, where), var.relative_quantity)(value)
        values[component][variable] = value

    def links(self) -> list[Link]:
        direct = {name: direct_outputs(a) for name, a in self.components.items()}
        return [Link(c.source_fmu, c.target_fmu,
                     direct[c.source_fmu] is None or c.source_variable in direct[c.source_fmu],
                     f"{c.source_fmu}.{c.source_variable} -> {c.target_fmu}.{c.target_variable}")
                for c in self.couplings]

    def _order(self) -> tuple[list[str], list[str]]:
        entries = [component for targets in self.inputs.values() for component, _, _ in targets]
        links = self.links()
        order = stepping_order(list(self.components), links, entries)
        return order, [l.label for l in late_links(order, links)]

    # -- what a plant file reads of an FMU archive -------------------------------------------------------
    def variable(self, name: str, purpose: str = "variable") -> Variable:
        try:
            return self.variables[name]
        except KeyError:
            import difflib

            close = difflib.get_close_matches(name, self.variables, n=3, cutoff=0.5)
            hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise VariableError(f"{self.path.name} (system {self.system.path}) has no {purpose} named {name!r}.{hint}"
                                f" `cosim info --ssp {self.path}` lists its connectors and components.") from None

    @property
    def fmi_major(self) -> int:
        return 2

    @property
    def fmi_version(self) -> str:
        return f"SSP {self.structure.version}"

    @property
    def can_instantiate_once_only(self) -> bool:
        return any(a.can_instantiate_once_only for a in self.components.values())

    def describe(self) -> dict[str, Any]:
        return {"file": str(self.path), "ssp_version": self.structure.version, "system": self.system.path,
                "components": {n: a.describe() for n, a in self.components.items()},
                "order": list(self.order), "late_connections": list(self.late)}

    def close(self) -> None:
        for archive in self.components.values():
            archive.close()
        shutil.rmtree(self._folder, ignore_errors=True)

    def __enter__(self) -> "SspSystem":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class SystemPlant(Plant):
    """The components of an :class:`SspSystem` stepped as one plant instance.

    Parameters
    ----------
    system : SspSystem
    inputs, outputs : sequence of str
        The system's variables the caller feeds (input connectors) and reads (output connectors or
        ``COMPONENT.VARIABLE`` outputs), in block-column order.
    instance_name : str
    slave_factory : callable
        Makes each component's plant, as for :class:`~cosim.plants.mapped.MappedPlant`.
    """

    def __init__(self, system: SspSystem, inputs: Sequence[str], outputs: Sequence[str], instance_name: str,
                 slave_factory: Callable[..., Plant]) -> None:
        from cosim.plants.mapped import MappedPlant

        self.system = system
        self.input_names, self.output_names = tuple(inputs), tuple(outputs)
        self.instance_name = instance_name
        inner_inputs: dict[str, _Route] = {}
        self._fan_out: list[tuple[int, int]] = []  # (outer input column, inner input column)
        for column, name in enumerate(self.input_names):
            for component, variable, affine in system.inputs.get(name, []):
                key = f"{name}->{component}.{variable}"
                self._fan_out.append((column, len(inner_inputs)))
                inner_inputs[key] = _Route(key, component, variable, affine)
        inner_outputs: dict[str, _Route] = {}
        for name in self.output_names:
            if name in system.outputs:
                component, variable, affine = system.outputs[name]
            else:
                component, _, variable = name.partition(".")
                affine = Affine(1.0, 0.0)
                if component not in system.components:
                    raise VariableError(f"{system.path.name}: the system output {name!r} is connected to no component")
            inner_outputs[name] = _Route(name, component, variable, affine)
        units = [_Unit(n, system.components[n], dict(system.parameters[n])) for n in system.order]
        couplings = [_Coupling(c.source_fmu, c.source_variable, c.target_fmu, c.target_variable, c.affine)
                     for c in system.couplings]
        self._inner = MappedPlant(units, inner_inputs, inner_outputs, couplings, input_names=list(inner_inputs),
                                  output_names=list(inner_outputs), slave_factory=slave_factory)
        self._n_inner_in = len(inner_inputs)
        self._local = np.zeros((1, len(inner_inputs) + len(inner_outputs)))

    def start(self, start_time_s: float, stop_time_s: float | None, parameters: Mapping[str, Any]) -> None:
        inner: dict[str, Any] = {}
        for key, value in parameters.items():
            if key in self.system.parameter_routes:
                for component, variable, affine in self.system.parameter_routes[key]:
                    inner[f"{component}.{variable}"] = affine(float(value)) if isinstance(value, float) else value
            else:
                inner[key] = value
        self._inner.start(start_time_s, stop_time_s, inner)

    def bind(self, block: np.ndarray, input_column: int, output_column: int) -> None:
        self._block, self._in0, self._out0 = block, input_column, output_column
        self._inner.bind(self._local, 0, self._n_inner_in)  # after start: the components' instances exist

    def write_inputs(self, row: int) -> None:
        block, local, in0 = self._block, self._local, self._in0
        for column, inner in self._fan_out:
            local[0, inner] = block[row, in0 + column]
        self._inner.write_inputs(0)

    def do_step(self, t_s: float, step_s: float) -> None:
        self._inner.do_step(t_s, step_s)

    def read_outputs(self, row: int) -> None:
        self._inner.read_outputs(0)
        n = len(self.output_names)
        self._block[row, self._out0:self._out0 + n] = self._local[0, self._n_inner_in:self._n_inner_in + n]

    def set_value(self, name: str, value: Any) -> None:
        self._inner.set_value(name, value)

    def close(self) -> None:
        self._inner.close()

    def describe(self) -> dict[str, Any]:
        return {"instance": self.instance_name, **self.system.describe(), **self._inner.describe()}


def make_instance(factory: Callable[..., Plant], archive: Any, inputs: Sequence[str], outputs: Sequence[str],
                  instance_name: str) -> Plant:
    """``factory``'s plant for an FMU archive, a :class:`SystemPlant` (its components made by ``factory``) for
    an :class:`SspSystem`."""
    if isinstance(archive, SspSystem):
        return SystemPlant(archive, inputs, outputs, instance_name, factory)
    return factory(archive, inputs=inputs, outputs=outputs, instance_name=instance_name)

"""What a validated plant file says: the FMU instances, the signal routes and conversions, the nominal model."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping

from cosim.control.nominal import NominalPlant
from cosim.errors import ConfigError, VariableError
from cosim.fmi import FmuArchive
from cosim.plants.plantfile.source import close_matches
from cosim.plants.units import Affine

#: SI unit of each controller signal a plant file can map, and its direction.
SIGNALS: dict[str, tuple[str, str]] = {
    "u_x": ("input", "V"), "u_y": ("input", "V"),
    "d_x": ("input", "N.m"), "d_y": ("input", "N.m"),
    "x": ("output", "m"), "y": ("output", "m"),
    "theta_x": ("output", "rad"), "theta_y": ("output", "rad"),
    "v_x": ("output", "m/s"), "v_y": ("output", "m/s"),
    "x0": ("start", "m"), "y0": ("start", "m"),
}
REQUIRED_SIGNALS = ("u_x", "u_y", "x", "y")
#: Order of the controller-side plant inputs: the commands last (the master requires it).
INPUT_ORDER = ("d_x", "d_y", "u_x", "u_y")
OUTPUT_ORDER = ("x", "y", "theta_x", "theta_y", "v_x", "v_y")

#: Nominal-model keys per kind: key -> (SI unit, NominalAxis field, axis).
NOMINAL_KEYS = {
    "rotary": {f"{q}_{a}": (unit, q, a) for a in "xy" for q, unit in (("J", "kg.m2"), ("B", "N.m.s/rad"),
                                                                     ("K", "N.m/V"))},
    "linear": {f"{q}_{a}": (unit, field, a) for a in "xy" for q, unit, field in (
        ("mass", "kg", "J"), ("damping", "N.s/m", "B"), ("force_constant", "N/V", "K"))},
}


@dataclasses.dataclass(frozen=True)
class FmuUnit:
    """One FMU instance of the plant.

    Attributes
    ----------
    name : str
        The instance name (the ``[fmu.NAME]`` table).
    archive : FmuArchive
        The opened FMU file (shared by instances of the same file).
    parameters : dict
        Parameters and start values in the FMU's own units.
    """

    name: str
    archive: FmuArchive
    parameters: dict[str, Any]


@dataclasses.dataclass(frozen=True)
class Route:
    """A controller signal (or nominal parameter) on one FMU variable.

    ``affine`` maps the controller's SI value to the FMU's raw value for inputs and start values,
    and the FMU's raw value to the controller's SI value for outputs.
    """

    signal: str
    fmu: str
    variable: str
    affine: Affine


@dataclasses.dataclass(frozen=True)
class Connection:
    """An output of one FMU feeding an input of another: ``target = affine(source)`` (raw values)."""

    source_fmu: str
    source_variable: str
    target_fmu: str
    target_variable: str
    affine: Affine


@dataclasses.dataclass
class PlantDescription:
    """A validated plant file; close it (or use ``with``) to remove the FMUs' extraction folders.

    Attributes
    ----------
    path : Path
    name : str
    nominal_kind : str
        ``"rotary"`` or ``"linear"``.
    nominal : NominalPlant
        The controller's nominal model (a linear axis as J = m, B = c, K = Kf, lead = 1 m/rad).
    fmus : list of FmuUnit
        In stepping order.
    inputs, outputs, starts : dict
        Controller signal -> :class:`Route` (``u_x``..., ``x``..., ``x0``/``y0``).
    model_parameters : dict
        Scenario parameter name (``J_x``, ``B_x``, ``K_x``, ...) -> :class:`Route` (SI -> FMU value).
    connections : list of Connection
    input_sums : dict
        ``"fmu.variable"`` -> the signals and connection sources summed into it, for every FMU input
        fed by more than one (the first term carries the unit's offset; see
        :class:`cosim.plants.plantfile.routes.Feeds`).
    order_given : bool
        ``fmus`` is in ``[plant] order``; else in :func:`cosim.plants.order.stepping_order` along the connections.
    late_connections : list of str
        ``"a.y -> b.u"`` for every connection the order delivers one communication step late.
    mechanics_groups : list
        The ``[mechanics]`` groups and the parameter values they apply with
        (:func:`cosim.plants.plantfile.nominal.read_mechanics`); ``nominal.mechanics`` holds those
        that apply with the file's parameters, :meth:`nominal_for` those with a run's.
    """

    path: Path
    name: str
    nominal_kind: str
    nominal: NominalPlant
    fmus: list[FmuUnit]
    inputs: dict[str, Route]
    outputs: dict[str, Route]
    starts: dict[str, Route]
    model_parameters: dict[str, Route]
    connections: list[Connection]
    input_sums: dict[str, list[str]] = dataclasses.field(default_factory=dict)
    order_given: bool = False
    late_connections: list[str] = dataclasses.field(default_factory=list)
    mechanics_groups: list = dataclasses.field(default_factory=list)
    #: ``interface`` and ``tolerance`` the file was loaded with (:func:`cosim.plants.plantfile.load_plant_file`).
    run_options: dict[str, Any] = dataclasses.field(default_factory=dict)
    _archives: list[FmuArchive] = dataclasses.field(default_factory=list, repr=False)

    # -- what the runner needs -------------------------------------------------------------------------
    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(n for n in INPUT_ORDER if n in self.inputs)

    @property
    def output_names(self) -> tuple[str, ...]:
        return tuple(n for n in OUTPUT_ORDER if n in self.outputs)

    def parameter_values(self, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """The value of every FMU parameter for a run: ``--param`` ``overrides``, else the file's, else the
        start value; by ``fmu.variable`` and, where only one FMU has it, by bare name."""
        given = {self.qualify(k): v for k, v in (overrides or {}).items() if k not in self.inputs}
        values: dict[str, Any] = {}
        owners: dict[str, int] = {}
        for unit in self.fmus:
            for name, var in unit.archive.variables.items():
                if var.causality != "parameter":
                    continue
                key = f"{unit.name}.{name}"
                values[key] = given.get(key, unit.parameters.get(name, var.start))
                owners[name] = owners.get(name, 0) + 1
        for unit in self.fmus:
            for name in unit.archive.variables:
                if owners.get(name) == 1:
                    values[name] = values[f"{unit.name}.{name}"]
        return values

    def nominal_for(self, overrides: Mapping[str, Any] | None = None) -> NominalPlant:
        """The nominal model with the mechanics that apply with the run's parameters ``overrides``."""
        from cosim.plants.plantfile.nominal import mechanics_for

        if not self.mechanics_groups:
            return self.nominal
        mechanics = mechanics_for(self.mechanics_groups, self.parameter_values(overrides), str(self.path))
        return dataclasses.replace(self.nominal, mechanics=mechanics)

    def with_file_mechanics(self) -> "PlantDescription":
        """This description with ``nominal.mechanics`` as they apply with the file's own parameters."""
        self.nominal = self.nominal_for()
        return self

    def unit(self, name: str) -> FmuUnit:
        return next(u for u in self.fmus if u.name == name)

    def start_parameters(self, start_point_m: tuple[float, float] | None = None,
                         model_values: Mapping[str, float] | None = None,
                         overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Parameters for :meth:`cosim.plants.mapped.MappedPlant.start`, as ``"fmu.variable"`` -> raw value.

        Parameters
        ----------
        start_point_m : (float, float) or None
            Table position at the start [m], set through the ``x0``/``y0`` signals if mapped.
        model_values : dict
            Scenario values by nominal name (``J_x`` [kg m^2] or, for a linear axis, the mass [kg]
            ...), set through ``[model_parameters]``.
        overrides : dict
            ``--param`` values in the FMU's units: ``fmu.variable`` or, when only one FMU has it,
            ``variable``.
        """
        values: dict[str, Any] = {}
        if start_point_m is not None:
            for signal, value in zip(("x0", "y0"), start_point_m):
                route = self.starts.get(signal)
                if route is not None:
                    values[f"{route.fmu}.{route.variable}"] = route.affine(float(value))
        for name, value in (model_values or {}).items():
            route = self.model_parameters.get(name)
            if route is None:
                known = ", ".join(self.model_parameters) or "none"
                raise ConfigError(f"{self.path}: the scenario sets the plant's {self._nominal_label(name)}, but "
                                  f"[model_parameters] does not say which FMU parameter holds it (mapped: {known}). "
                                  f"Add e.g. {self._nominal_label(name)} = {{ fmu = \"...\", variable = \"...\" }}.")
            values[f"{route.fmu}.{route.variable}"] = route.affine(float(value))
        for key, value in (overrides or {}).items():
            if key not in self.inputs:  # a load signal is held by the run (held_inputs), not set as a parameter
                values[self.qualify(key)] = value
        return values

    def driven_inputs(self) -> dict[str, str]:
        """FMU input -> the ``[signals]`` signal that drives it every step, by ``fmu.variable`` and, where only
        one FMU has the variable, by bare name (the names ``--param`` accepts)."""
        driven: dict[str, str] = {}
        for signal, route in self.inputs.items():
            driven[f"{route.fmu}.{route.variable}"] = signal
            if sum(route.variable in u.archive.variables for u in self.fmus) == 1:
                driven[route.variable] = signal
        return driven

    def held_inputs(self, overrides: Mapping[str, Any] | None) -> dict[str, float]:
        """The ``--param`` values given to a load signal (``d_x = 0.5``: a constant load [N m or N], in place
        of the scenario's), by signal; :class:`ConfigError` for a ``--param`` on an FMU input that
        ``[signals]`` drives (the run would overwrite it every step) or on a command signal."""
        from cosim.plants.plantfile.routes import signal_unit

        held: dict[str, float] = {}
        driven = self.driven_inputs()
        for key, value in (overrides or {}).items():
            signal = key if key in self.inputs else driven.get(key)
            if signal is None:
                continue
            unit = signal_unit(signal, self.nominal_kind)
            if signal.startswith("u_"):
                raise ConfigError(f"--param {key}: the controller drives {signal} (the FMU input "
                                  f"{self.inputs[signal].fmu}.{self.inputs[signal].variable}) every step; to set "
                                  "the command yourself run open loop (--controller none) with --input")
            if key != signal:
                raise ConfigError(f"--param {key}: {key} is the FMU input that [signals] maps to {signal} in "
                                  f"{self.path.name}, so the run sets it from {signal} every step and the value "
                                  f"would be lost; load it with --param {signal}=VALUE (a constant load in {unit}, "
                                  "converted as [signals] says) or with a scenario (--scenario dc_disturbance)")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"--param {key}: the load {signal} must be a number of {unit}, got {value!r}")
            held[signal] = float(value)
        return held

    def qualify(self, key: str) -> str:
        """``fmu.variable`` for a ``--param`` name; :class:`VariableError` if no or several FMUs have it."""
        head, dot, rest = key.partition(".")
        if dot and head in {u.name for u in self.fmus}:
            self.unit(head).archive.variable(rest, f"parameter (of [fmu.{head}])")
            return key
        owners = [u.name for u in self.fmus if key in u.archive.variables]
        if len(owners) == 1:
            return f"{owners[0]}.{key}"
        if owners:
            raise VariableError(f"--param {key}: several FMUs of {self.path.name} have {key!r} ({', '.join(owners)});"
                                f" write {owners[0]}.{key}=VALUE")
        every = [f"{u.name}.{v}" for u in self.fmus for v in u.archive.variables]
        raise VariableError(f"--param {key}: no FMU of {self.path.name} has a variable {key!r}."
                            f"{close_matches(key, every)}")

    def _nominal_label(self, scenario_key: str) -> str:
        for key, (_unit, field, axis) in NOMINAL_KEYS[self.nominal_kind].items():
            if f"{field}_{axis}" == scenario_key:
                return key
        return scenario_key

    def build_plant(self, isolate: bool = False, timeout_s: float | None = None):
        """A fresh plant for one run: a :class:`cosim.plants.mapped.MappedPlant`, or for one FMU
        whose variables need no conversion a :class:`cosim.plants.mapped.RenamedSlave` (no per-step cost).

        Parameters
        ----------
        isolate : bool
            Run the plant, every FMU instance with the same conversions, in one child process
            (:class:`cosim.fmi.isolation.IsolatedPlant`); the compiled loop steps whole chunks there.
        timeout_s : float or None
            With ``isolate``: the wall-clock limit of the run [s].
        """
        from cosim.plants.mapped import MappedPlant, RenamedSlave

        import functools

        from cosim.fmi import FmuSlave
        from cosim.plants.ssp.system import SspSystem, make_instance

        options: dict[str, Any] = {"slave_factory": functools.partial(make_instance, FmuSlave)}
        routes = [*self.inputs.values(), *self.outputs.values()]
        if (not isolate and len(self.fmus) == 1 and not self.connections and not self.input_sums
                and RenamedSlave.is_identity(routes) and not isinstance(self.fmus[0].archive, SspSystem)):
            return RenamedSlave(self.fmus[0], self.inputs, self.outputs, self.input_names, self.output_names,
                                self.describe())
        plant = MappedPlant(self.fmus, self.inputs, self.outputs, self.connections, input_names=self.input_names,
                            output_names=self.output_names, description=self.describe(), **options)
        if not isolate:
            return plant
        from cosim.fmi.isolation import IsolatedPlant

        native = all(getattr(s, "reads_real_outputs_only", False) and u.archive.interface == "cs"
                     and not isinstance(u.archive, SspSystem) for s, u in zip(plant.slaves, self.fmus))
        versions = {u.archive.fmi_major for u in self.fmus if not isinstance(u.archive, SspSystem)}
        return IsolatedPlant.of_plant(
            functools.partial(plant_in_child, str(self.path), self.run_options), plant.input_names,
            plant.output_names, self.path, self.name, plant.describe(), timeout_s=timeout_s, native=native,
            step_function={2: "fmi2DoStep", 3: "fmi3DoStep"}.get(*versions) if len(versions) == 1 else "doStep")

    def start_value(self, signal: str) -> float:
        """The controller-side value of an input signal at the FMU's start value (0 without one).

        An input fed by several signals gives its start value to the first of them; the others start at 0.
        """
        route = self.inputs[signal]
        terms = self.input_sums.get(f"{route.fmu}.{route.variable}")
        if terms and terms[0] != signal:
            return 0.0
        start = self.unit(route.fmu).archive.variables[route.variable].start
        return route.affine.inverse()(float(start)) if start is not None else 0.0

    def describe(self) -> dict[str, Any]:
        def route(r: Route) -> dict[str, Any]:
            return {"fmu": r.fmu, "variable": r.variable, "gain": r.affine.gain, "offset": r.affine.offset}

        return {"plant_file": str(self.path), "name": self.name, "nominal_kind": self.nominal_kind,
                "order": [u.name for u in self.fmus], "order_given": self.order_given,
                "late_connections": list(self.late_connections),
                "fmus": [{"name": u.name, **u.archive.describe(), "parameters": dict(u.parameters)} for u in self.fmus],
                "signals": {k: route(r) for k, r in {**self.inputs, **self.outputs, **self.starts}.items()},
                "model_parameters": {k: route(r) for k, r in self.model_parameters.items()},
                "connections": [{"from": f"{c.source_fmu}.{c.source_variable}",
                                 "to": f"{c.target_fmu}.{c.target_variable}",
                                 "gain": c.affine.gain, "offset": c.affine.offset} for c in self.connections],
                "input_sums": {k: list(v) for k, v in self.input_sums.items()}}

    def nominal_values(self) -> dict[str, float]:
        """The nominal model under the plant file's own names (``mass_x``, ... for a linear axis)."""
        values = self.nominal.to_dict()
        if self.nominal_kind != "linear":
            return values
        named = {name: values[f"{field}_{axis}"] for name, (_, field, axis) in NOMINAL_KEYS["linear"].items()}
        return {**named, "u_max": values["u_max"]} if "u_max" in values else named

    def mapping_text(self) -> str:
        """A human-readable table of every conversion (``cosim plant --check``)."""
        lines = [f"plant file     {self.path}", f"nominal model  {self.nominal_kind}: " + ", ".join(
                 f"{k}={v:.6g}" for k, v in self.nominal_values().items()),
                 "FMUs (stepping order" + (", [plant] order" if self.order_given else ", along the connections")
                 + "): " + ", ".join(f"{u.name} = {u.archive.path.name}" for u in self.fmus),
                 *self._order_lines(), ""]
        lines.append(f"{'signal':<16} {'direction':<10} {'FMU variable':<30} conversion")
        for group, direction, arrow in ((self.inputs, "in", "fmu = {g:.9g} * {s} + {o:.9g}"),
                                        (self.starts, "start", "fmu = {g:.9g} * {s} + {o:.9g}"),
                                        (self.model_parameters, "parameter", "fmu = {g:.9g} * {s} + {o:.9g}"),
                                        (self.outputs, "out", "{s} = {g:.9g} * fmu + {o:.9g}")):
            for name, r in group.items():
                label = r.signal if group is self.model_parameters else name  # mass_x, not J_x, on a linear axis
                lines.append(f"{label:<16} {direction:<10} {r.fmu + '.' + r.variable:<30} "
                             + arrow.format(g=r.affine.gain, o=r.affine.offset, s=label))
        for c in self.connections:
            lines.append(f"{'(connection)':<16} {'':<10} {c.source_fmu}.{c.source_variable} -> "
                         f"{c.target_fmu}.{c.target_variable}: target = {c.affine.gain:.9g} * source + "
                         f"{c.affine.offset:.9g}")
        lines += self._sum_lines()
        lines.append("")
        for axis in "xy":
            known = getattr(self.nominal.mechanics, axis).known()
            lines.append(f"mechanics {axis}    " + (", ".join(f"{k}={v:.6g}" for k, v in known.items()) if known else
                         "none stated (the controllers leave every compensation that needs it off)"))
        return "\n".join(lines)

    def _order_lines(self) -> list[str]:
        """Which connections are one step late, here and inside each SSP system's stepping order."""
        lines = []
        if self.connections:
            lines.append("one step late:  " + (", ".join(self.late_connections) or "none (no feedback loop)"))
        for unit in self.fmus:
            order = getattr(unit.archive, "order", None)
            if order is not None:
                late = ", ".join(unit.archive.late) or "none"
                lines.append(f"system {unit.name} ({unit.archive.system.path}): components in stepping order "
                             f"{', '.join(order)}; one step late: {late}")
        return lines

    def _sum_lines(self) -> list[str]:
        """``fmu.variable = a * u_x + b * d_x + c`` for every input fed by several terms."""
        if not self.input_sums:
            return []
        lines = ["", "summed inputs (each term converted into the input's unit, then added):"]
        for target, labels in self.input_sums.items():
            fmu, _, variable = target.partition(".")
            terms, offset = [], 0.0
            for label in labels:
                if label in self.inputs:
                    affine = self.inputs[label].affine
                else:
                    affine = next(c.affine for c in self.connections if f"{c.source_fmu}.{c.source_variable}" == label
                                  and (c.target_fmu, c.target_variable) == (fmu, variable))
                terms.append(f"{affine.gain:.9g} * {label}")
                offset += affine.offset
            lines.append(f"  {target} = " + " + ".join(terms) + (f" + {offset:.9g}" if offset else ""))
        return lines

    def close(self) -> None:
        for archive in self._archives:
            archive.close()

    def __enter__(self) -> "PlantDescription":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def plant_in_child(path: str, run_options: dict[str, Any]):
    """The plant of the file ``path`` for the child process of an isolated run, and what closes it."""
    from cosim.plants.plantfile.loader import load_plant_file

    description = load_plant_file(path, **run_options)
    try:
        plant = description.build_plant()
    except BaseException:
        description.close()
        raise
    return plant, description.close

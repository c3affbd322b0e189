"""A plant made of one or more FMU instances, seen through a plant file's signal map.

The master sees the controller's signals (``d_x, d_y, u_x, u_y`` in, ``x, y`` and optionally
``v_x, v_y`` out, SI units); each FMU instance keeps a one-row block of its own, in its own
variables and units, and every step a few floats are copied between the two with an affine
conversion (``gain * value + offset``), without allocating.

Several FMUs are stepped one after the other at every communication step, in the plant file's
``order`` (Gauss-Seidel). An FMU input connected to another FMU's output receives, just before its
own FMU steps from t to t + h:

* the source's output at **t + h** if the source comes earlier in the order (it has already stepped),
* the source's output at **t** if it comes later: a delay of one communication step.

Inputs are held over the step (zero-order hold). A chain stepped upstream first thus sees no delay
on its forward connections; any loop between FMUs has a one-step delay on the connections that run
against the order. There is no iteration at initialisation: each FMU starts from its own start values.
"""

from __future__ import annotations

from typing import Any, Callable, Mapping, Sequence

import numpy as np

from cosim.errors import VariableError
from cosim.fmi import FmuSlave
from cosim.plant import Plant


class MappedPlant(Plant):
    """FMU instances behind the controller's signal names.

    Parameters
    ----------
    units : sequence of cosim.plants.plantfile.FmuUnit
        The FMU instances in stepping order (name, archive, default parameters in FMU units).
    inputs, outputs : mapping of str to cosim.plants.plantfile.Route
        Controller signal -> FMU variable and conversion (SI -> FMU for inputs, FMU -> SI for outputs).
    connections : sequence of cosim.plants.plantfile.Connection
        FMU outputs feeding other FMUs' inputs.
    input_names, output_names : sequence of str
        The controller-side names in block-column order (commands last).
    description : dict
        What ran, for ``summary.json``.
    slave_factory : callable
        Makes each instance's plant from ``(archive, inputs=, outputs=, instance_name=)``:
        :class:`~cosim.fmi.FmuSlave` (default), or e.g. an
        :class:`~cosim.fmi.isolation.IsolatedPlant` to run every FMU in a child process.

    Several signals (and connections) on one FMU input are summed; their routes' affines must
    already account for that (the unit offset in one term only), as a plant file's are.
    """

    def __init__(self, units: Sequence[Any], inputs: Mapping[str, Any], outputs: Mapping[str, Any],
                 connections: Sequence[Any] = (), input_names: Sequence[str] | None = None,
                 output_names: Sequence[str] | None = None, description: Mapping[str, Any] | None = None,
                 slave_factory: Callable[..., Plant] = FmuSlave) -> None:
        self.input_names = tuple(input_names if input_names is not None else inputs)
        self.output_names = tuple(output_names if output_names is not None else outputs)
        self._names = [u.name for u in units]
        self._index = {name: k for k, name in enumerate(self._names)}
        self._defaults = [dict(u.parameters) for u in units]
        self._description = dict(description or {})
        fed: list[list[str]] = [[] for _ in units]
        read: list[list[str]] = [[] for _ in units]
        for name in self.input_names:
            route = inputs[name]
            _append_once(fed[self._index[route.fmu]], route.variable)
        for c in connections:
            _append_once(fed[self._index[c.target_fmu]], c.target_variable)
        for name in self.output_names:
            route = outputs[name]
            _append_once(read[self._index[route.fmu]], route.variable)
        for c in connections:
            _append_once(read[self._index[c.source_fmu]], c.source_variable)
        self.slaves = [slave_factory(u.archive, inputs=fed[k], outputs=read[k], instance_name=u.name)
                       for k, u in enumerate(units)]
        self._archives = [u.archive for u in units]
        self._locals = [np.zeros((1, len(fed[k]) + len(read[k]))) for k in range(len(units))]
        self._views = [memoryview(block).cast("B").cast("d") for block in self._locals]
        #: The signals' part of inputs that connections also feed (added to the connections' terms).
        self._pending = [[0.0] * len(fed[k]) for k in range(len(units))]
        n_in = [len(f) for f in fed]

        def in_slot(fmu: str, variable: str) -> tuple[int, int]:
            k = self._index[fmu]
            return k, fed[k].index(variable)

        def out_slot(fmu: str, variable: str) -> tuple[int, int]:
            k = self._index[fmu]
            return k, n_in[k] + read[k].index(variable)

        # Signals: (column of the master's block, FMU index, slot in its local block, gain, offset). The first
        # signal on an input assigns it, the others add to it; on inputs that connections also feed, the
        # signals' sum waits in _pending until do_step adds the connections' terms.
        connected = {in_slot(c.target_fmu, c.target_variable) for c in connections}
        self._in_relative: dict[str, list[tuple[int, int, int, float, float]]] = {
            "assign": [], "add": [], "pending_assign": [], "pending_add": []}
        seen = set()
        for column, name in enumerate(self.input_names):
            route = inputs[name]
            slot = in_slot(route.fmu, route.variable)
            kind = ("pending_" if slot in connected else "") + ("add" if slot in seen else "assign")
            seen.add(slot)
            self._in_relative[kind].append((column, *slot, route.affine.gain, route.affine.offset))
        self._out_relative = [(column, *out_slot(outputs[name].fmu, outputs[name].variable),
                               outputs[name].affine.gain, outputs[name].affine.offset)
                              for column, name in enumerate(self.output_names)]
        # per target FMU: [(target slot, [(source FMU, source slot, gain, offset), ...]), ...]
        self._couplings: list[list[tuple[int, list[tuple[int, int, float, float]]]]] = [[] for _ in units]
        self._is_source = [False] * len(units)
        for c in connections:
            source, slot = out_slot(c.source_fmu, c.source_variable)
            target, target_slot = in_slot(c.target_fmu, c.target_variable)
            group = next((terms for s, terms in self._couplings[target] if s == target_slot), None)
            if group is None:
                group = []
                self._couplings[target].append((target_slot, group))
            group.append((source, slot, c.affine.gain, c.affine.offset))
            self._is_source[source] = True
        self._fresh = [False] * len(units)
        self._order = list(zip(self.slaves, self._couplings, self._is_source, self._pending, range(len(units))))

    # -- life cycle ------------------------------------------------------------------------------------
    def start(self, start_time_s: float, stop_time_s: float | None, parameters: Mapping[str, Any]) -> None:
        """Start every instance with its file parameters, overridden by ``parameters``.

        ``parameters`` keys are ``fmu.variable`` (FMU units), or a bare variable name that only
        one FMU has.
        """
        per_fmu = [dict(d) for d in self._defaults]
        for key, value in parameters.items():
            k, variable = self._split(key)
            per_fmu[k][variable] = value
        for slave, values in zip(self.slaves, per_fmu):
            slave.start(start_time_s, stop_time_s, values)
        for k in range(len(self.slaves)):
            self._fresh[k] = False

    def _split(self, key: str) -> tuple[int, str]:
        head, dot, rest = key.partition(".")
        if dot and head in self._index:
            return self._index[head], rest
        owners = [k for k, a in enumerate(self._archives) if key in a.variables]
        if len(owners) != 1:
            where = "none" if not owners else ", ".join(self._names[k] for k in owners)
            raise VariableError(f"parameter {key!r}: write FMU.{key} with FMU one of {', '.join(self._names)} "
                                f"(FMUs that have it: {where})")
        return owners[0], key

    def close(self) -> None:
        for slave in self.slaves:
            slave.close()

    def set_value(self, name: str, value: Any) -> None:
        k, variable = self._split(name)
        self.slaves[k].set_value(variable, value)

    # -- the hot path ------------------------------------------------------------------------------------
    def bind(self, block: np.ndarray, input_column: int, output_column: int) -> None:
        if block.dtype != np.float64 or not block.flags.c_contiguous:
            raise ValueError("the record block must be a C-contiguous float64 array")
        self._block = block
        self._flat = memoryview(block).cast("B").cast("d")
        self._row = block.shape[1]
        links = {kind: [(input_column + c, k, slot, g, o) for c, k, slot, g, o in relative]
                 for kind, relative in self._in_relative.items()}
        self._in_assign = links["assign"]
        self._in_rest = (links["add"], links["pending_assign"], links["pending_add"])
        self._has_rest = any(self._in_rest)
        self._out_links = [(output_column + c, k, slot, g, o) for c, k, slot, g, o in self._out_relative]
        for slave, local in zip(self.slaves, self._locals):
            slave.bind(local, 0, len(slave.input_names))

    def write_inputs(self, row: int) -> None:
        """Convert the controller's inputs of ``row`` into the FMUs' local blocks (sent in :meth:`do_step`)."""
        flat, views, base = self._flat, self._views, row * self._row
        for column, k, slot, gain, offset in self._in_assign:
            views[k][slot] = gain * flat[base + column] + offset
        if self._has_rest:
            self._write_sums(base)

    def _write_sums(self, base: int) -> None:
        """The further terms of summed inputs, and the signals' part of inputs that connections also feed."""
        flat, views, pending = self._flat, self._views, self._pending
        add, pending_assign, pending_add = self._in_rest
        for column, k, slot, gain, offset in add:
            views[k][slot] += gain * flat[base + column] + offset
        for column, k, slot, gain, offset in pending_assign:
            pending[k][slot] = gain * flat[base + column] + offset
        for column, k, slot, gain, offset in pending_add:
            pending[k][slot] += gain * flat[base + column] + offset

    def do_step(self, t_s: float, step_s: float) -> None:
        views, fresh = self._views, self._fresh
        for slave, couplings, is_source, pending, k in self._order:
            target = views[k]
            for target_slot, terms in couplings:
                value = pending[target_slot]
                for source, slot, gain, offset in terms:
                    value += gain * views[source][slot] + offset
                target[target_slot] = value
            slave.write_inputs(0)
            slave.do_step(t_s, step_s)
            if is_source:  # later FMUs in the order read its outputs at t + h
                slave.read_outputs(0)
                fresh[k] = True

    def read_outputs(self, row: int) -> None:
        flat, views, base, fresh = self._flat, self._views, row * self._row, self._fresh
        for k, slave in enumerate(self.slaves):
            if fresh[k]:
                fresh[k] = False
            else:
                slave.read_outputs(0)
        for column, k, slot, gain, offset in self._out_links:
            flat[base + column] = gain * views[k][slot] + offset

    def describe(self) -> dict[str, Any]:
        return {**self._description, "instances": [s.describe() for s in self.slaves]}

    # -- the compiled loop --------------------------------------------------------------------------------
    def compiled_loop(self, layout, controller_form, progress=None):
        """The compiled loop over every instance (``mapped_*`` in ``src/cosim/native/fast_loop.c``), or ``None``
        (the Python loop): unless every instance is an in-process Co-Simulation :class:`~cosim.fmi.FmuSlave`
        reading Real outputs only, and the per-step methods here are those fast_loop.c transcribes."""
        from cosim import native
        from cosim.fmi import fastloop

        if not all(type(s) is FmuSlave and s.steps_natively for s in self.slaves) or not fastloop.available():
            return None
        if not native.transcription_current("MappedPlant", TRANSCRIBED, TRANSCRIBED_FINGERPRINT):
            return None
        inputs = [(kind, *link) for kind, links in zip(("assign", "add", "pending_assign", "pending_add"),
                                                          (self._in_assign, *self._in_rest)) for link in links]
        plan = fastloop.UnitsPlan(slaves=list(self.slaves), locals=[local.reshape(-1) for local in self._locals],
                                  pending=[list(p) for p in self._pending], is_source=list(self._is_source),
                                  fresh=list(self._fresh), inputs=inputs, outputs=list(self._out_links),
                                  couplings=[[(slot, list(terms)) for slot, terms in c] for c in self._couplings])
        return fastloop.CompiledLoop(None, self._block, layout, controller_form, progress=progress, plan=plan)


#: The per-step methods that fast_loop.c transcribes (mapped_read_outputs, mapped_write_inputs, mapped_do_step),
#: and their fingerprint (:func:`cosim.native.code_fingerprint`): after a change here plant files run in Python
#: until fast_loop.c has the same change and the fingerprint is updated (tests/test_fast_loop_plant.py says which).
TRANSCRIBED = (MappedPlant.write_inputs, MappedPlant._write_sums, MappedPlant.do_step, MappedPlant.read_outputs)
TRANSCRIBED_FINGERPRINT = "242fb8db78f6bf60"


def _append_once(items: list[str], name: str) -> None:
    if name not in items:
        items.append(name)


class RenamedSlave(FmuSlave):
    """One FMU whose variables carry the controller's signals unconverted (every gain 1, offset 0).

    The FMU's own hot path under the controller's signal names: nothing is copied or converted,
    so a plant file costs nothing per step over ``--fmu``. Parameters of :meth:`start` may be
    qualified with the instance name (``plant.J_x``) like those of :class:`MappedPlant`.
    """

    def __init__(self, unit: Any, inputs: Mapping[str, Any], outputs: Mapping[str, Any], input_names: Sequence[str],
                 output_names: Sequence[str], description: Mapping[str, Any] | None = None) -> None:
        super().__init__(unit.archive, [inputs[n].variable for n in input_names],
                         [outputs[n].variable for n in output_names], instance_name=unit.name)
        self.input_names = tuple(input_names)
        self.output_names = tuple(output_names)
        self._prefix = f"{unit.name}."
        self._defaults = dict(unit.parameters)
        self._description = dict(description or {})

    @staticmethod
    def is_identity(routes: Sequence[Any]) -> bool:
        return all(r.affine.gain == 1.0 and r.affine.offset == 0.0 for r in routes)

    def _bare(self, name: str) -> str:
        return name[len(self._prefix):] if name.startswith(self._prefix) else name

    def start(self, start_time_s: float, stop_time_s: float | None, parameters: Mapping[str, Any]) -> None:
        values = dict(self._defaults)
        values.update({self._bare(k): v for k, v in parameters.items()})
        super().start(start_time_s, stop_time_s, values)

    def set_value(self, name: str, value: Any) -> None:
        super().set_value(self._bare(name), value)

    def describe(self) -> dict[str, Any]:
        return {**self._description, "instances": [super().describe()]}

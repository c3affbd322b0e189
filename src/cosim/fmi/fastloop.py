"""The compiled closed loop (``src/cosim/native/fast_loop.c``) driven from Python, one chunk per call.

:class:`CompiledLoop` owns the C structures of one run: the FMU's function pointers, the block
layout, the reference of the current chunk, the preset's gains, filters and states. A bad FMI
status stops the C loop at once; :meth:`CompiledLoop.run` hands it to
:meth:`cosim.fmi.slave.FmuSlave.native_status`, the slave's one status check, which raises (the
master then keeps the rows up to :attr:`CompiledLoop.row`) or logs a warning, after which the loop
goes on with the next call.
"""

from __future__ import annotations

import ctypes
import dataclasses
from typing import Any, Sequence

import numpy as np

from cosim import native

_c_long, _c_double, _ptr = ctypes.c_long, ctypes.c_double, ctypes.c_void_p

#: fast_loop.c's NATIVE_ABI: the structure layouts below.
NATIVE_ABI = 4
MAX_VALUES = 16
_KINDS = {"p": 1, "ccc": 2, "ccc_dob": 3, "2dof": 4}
_OBSERVER_KINDS = ("ccc_dob", "2dof")
_SENSORS = {"table": 0, "motor": 1, "auto": 2}
#: The phases of a row; the slave names the FMI call of each for its version.
PHASES = ("outputs", "controller", "inputs", "step")
_CONTROLLER_REFUSED = -1


class _Dob(ctypes.Structure):
    _fields_ = [("order", _c_long), ("f", _ptr), ("q", _ptr), ("a", _ptr), ("gain", _c_double), ("s", _ptr),
                ("origin", _c_double)]


class _Friction(ctypes.Structure):
    _fields_ = [("on", _c_long)] + [(name, _c_double) for name in ("coulomb", "excess", "inv_vs2", "sigma0",
                                                                    "viscous", "z", "previous")]


class _TwoDofAxis(ctypes.Structure):
    _fields_ = ([(name, _c_double) for name in ("ff_acc", "ff_vel", "fric_gain", "ax_prev", "blend")]
                + [("friction", _Friction), ("ahead", _Friction), ("compliance_on", _c_long)]
                + [(name, _c_double) for name in ("mass", "stiffness", "backlash", "backlash_force2", "defl_acc",
                                                  "defl_vel", "defl_previous", "defl_a_previous")])


class _Controller(ctypes.Structure):
    _fields_ = ([(name, _c_long) for name in ("kind", "circular", "dob_sensor", "uses_motor")]
                + [(name, _c_double) for name in ("kp_x", "kp_y", "gp_x", "gp_y", "u_max_x", "u_max_y", "lead_x",
                                                  "lead_y")]
                + [(name, _Dob) for name in ("table_x", "table_y", "motor_x", "motor_y")]
                + [("friction_on", _c_long), ("compliance_on", _c_long)]
                + [(name, _c_double) for name in ("ff_advance_steps", "advance_s", "blend_alpha", "T", "half_T2",
                                                  "inv_T2", "inv_2T")]
                + [("two_x", _TwoDofAxis), ("two_y", _TwoDofAxis)])


class _Loop(ctypes.Structure):
    _fields_ = [("component", _ptr), ("get_real", _ptr), ("set_real", _ptr), ("do_step", _ptr),
                ("vr_in", _ptr), ("vr_out", _ptr), ("n_in", _c_long), ("n_out", _c_long),
                ("block", _ptr), ("columns", _c_long), ("input_column", _c_long), ("output_column", _c_long),
                ("command_column", _c_long), ("jx", _c_long), ("jy", _c_long), ("jtx", _c_long), ("jty", _c_long),
                ("ref", _ptr * 8), ("t0", _c_double), ("h", _c_double), ("n0", _c_long), ("last_n", _c_long),
                ("period", _c_long), ("n_values", _c_long), ("held", _c_double * MAX_VALUES),
                ("controller", ctypes.POINTER(_Controller)), ("row", _c_long), ("phase", _c_long),
                ("progress", _ptr), ("mapped", _ptr), ("unit", _c_long), ("call", _c_long), ("resume", _c_long)]


class _Unit(ctypes.Structure):
    _fields_ = [("component", _ptr), ("get_real", _ptr), ("set_real", _ptr), ("do_step", _ptr),
                ("vr_in", _ptr), ("vr_out", _ptr), ("n_in", _c_long), ("n_out", _c_long),
                ("local", _ptr), ("pending", _ptr), ("is_source", _c_long), ("fresh", _c_long),
                ("first_group", _c_long), ("n_groups", _c_long)]


class _Route(ctypes.Structure):
    _fields_ = [("column", _c_long), ("unit", _c_long), ("slot", _c_long), ("kind", _c_long),
                ("gain", _c_double), ("offset", _c_double)]


class _Group(ctypes.Structure):
    _fields_ = [("slot", _c_long), ("first_term", _c_long), ("n_terms", _c_long)]


class _Term(ctypes.Structure):
    _fields_ = [("unit", _c_long), ("slot", _c_long), ("gain", _c_double), ("offset", _c_double)]


class _Mapped(ctypes.Structure):
    _fields_ = [("n_units", _c_long), ("units", _ptr), ("n_inputs", _c_long), ("n_outputs", _c_long),
                ("inputs", _ptr), ("outputs", _ptr), ("groups", _ptr), ("terms", _ptr)]


#: cosim_route kinds, by the name of MappedPlant's list of them.
ROUTE_KINDS = {"assign": 0, "add": 1, "pending_assign": 2, "pending_add": 3}
#: The phase of each call of mapped_do_step (call index modulo 3).
_MAPPED_STEP_PHASES = ("inputs", "step", "outputs")


@dataclasses.dataclass
class UnitsPlan:
    """A plant file's instances as the compiled loop steps them (what :class:`cosim.plants.mapped.MappedPlant`
    computes every step, as lists of numbers).

    Attributes
    ----------
    slaves : list of FmuSlave
        The started, bound instances in stepping order.
    locals : list of ndarray
        Each instance's one-row block (inputs, then outputs, in the FMU's units) it is bound to.
    pending : list of list of float
        Per instance, the signals' part of its connected inputs (initial values).
    is_source, fresh : list of bool
        Per instance: later ones read its outputs; its outputs were read after its last step.
    inputs : list of (str, int, int, int, float, float)
        ``(kind, block column, instance, slot, gain, offset)`` in the order they are applied.
    outputs : list of (int, int, int, float, float)
        ``(block column, instance, slot, gain, offset)``.
    couplings : list of list of (int, list of (int, int, float, float))
        Per instance: ``(slot, [(source instance, source slot, gain, offset), ...])``.
    """

    slaves: list
    locals: list
    pending: list
    is_source: list
    fresh: list
    inputs: list
    outputs: list
    couplings: list


def _array(kind, rows):
    return (kind * max(len(rows), 1))(*[kind(*row) for row in rows])


class ControllerRefused(Exception):
    """The compiled preset refused its first sample; the Python preset's own error says why."""


def available() -> bool:
    """True when the native library is there (compiled now if needed) and matches these structures."""
    lib = native.library()
    return lib is not None and lib.cosim_native_abi() == NATIVE_ABI


class CompiledLoop:
    """Steps whole chunks of an in-process FMU with a preset controller (or open loop) in native code.

    Parameters
    ----------
    slave : FmuSlave
        The started, bound FMU instance.
    block : ndarray
        The record block the slave is bound to.
    layout : LoopLayout
    controller_form : CompiledForm or None
        The preset as numbers (:func:`cosim.controllers.compiled.compiled_form`); ``None``: open loop.
    progress : ndarray of int64 or None
        Two integers the loop sets to (row, phase) before every FMU call, for a process that watches
        this one (:mod:`cosim.fmi.isolation`).
    """

    #: Whether Ctrl-C may interrupt :meth:`run` at once (it cannot interrupt native code in process).
    interruptible = False

    def __init__(self, slave, block: np.ndarray, layout, controller_form, progress: np.ndarray | None = None,
                 plan: UnitsPlan | None = None) -> None:
        self._lib = native.library()
        self._form = controller_form
        self._keep: list[Any] = [block]
        L = self._loop = _Loop()
        if plan is None:
            self._slaves = [slave]
            handles = slave.native_handles()
            L.component, L.get_real, L.set_real, L.do_step = (handles["component"], handles["get_real"],
                                                              handles["set_real"], handles["do_step"])
            L.vr_in, L.vr_out = ctypes.addressof(handles["vr_in"]), ctypes.addressof(handles["vr_out"])
            self._keep += [handles["vr_in"], handles["vr_out"]]
            L.n_in, L.n_out = handles["n_in"], handles["n_out"]
        else:
            self._slaves = list(plan.slaves)
            self._mapped = self._build_mapped(plan)
            L.mapped = ctypes.addressof(self._mapped)
        L.block, L.columns = block.ctypes.data, block.shape[1]
        L.input_column, L.output_column, L.command_column = (layout.input_column, layout.output_column,
                                                             layout.command_column)
        L.jx, L.jy, L.jtx, L.jty = layout.x_column, layout.y_column, layout.theta_x_column, layout.theta_y_column
        L.t0, L.h, L.last_n, L.period = layout.start_time_s, layout.step_s, layout.last_step, \
            layout.controller_period_steps
        if controller_form is not None:
            if controller_form.n_values > MAX_VALUES:
                raise ValueError("too many controller values for the compiled loop")
            L.n_values = controller_form.n_values
            self._controller = self._build_controller(controller_form)
            L.controller = ctypes.pointer(self._controller)
        if progress is not None:
            if progress.dtype != np.int64 or progress.size < 2 or ctypes.sizeof(ctypes.c_long) != 8:
                raise ValueError("progress must be two int64 values")
            self._keep.append(progress)
            L.progress = progress.ctypes.data
        self._pointer = ctypes.addressof(L)
        self.row = -1

    def _build_mapped(self, plan: UnitsPlan) -> _Mapped:
        units = (_Unit * len(plan.slaves))()
        groups, terms = [], []
        for k, (slave, local) in enumerate(zip(plan.slaves, plan.locals)):
            handles = slave.native_handles()
            u = units[k]
            u.component, u.get_real, u.set_real, u.do_step = (handles["component"], handles["get_real"],
                                                              handles["set_real"], handles["do_step"])
            u.vr_in, u.vr_out = ctypes.addressof(handles["vr_in"]), ctypes.addressof(handles["vr_out"])
            u.n_in, u.n_out = handles["n_in"], handles["n_out"]
            if local.dtype != np.float64 or not local.flags.c_contiguous or local.size != u.n_in + u.n_out:
                raise ValueError("each instance's row must be C-contiguous float64, its inputs then its outputs")
            pending = np.array(plan.pending[k] or [0.0], dtype=np.float64)
            self._keep += [handles["vr_in"], handles["vr_out"], local, pending]
            u.local, u.pending = local.ctypes.data, pending.ctypes.data
            u.is_source, u.fresh = int(plan.is_source[k]), int(plan.fresh[k])
            u.first_group, u.n_groups = len(groups), len(plan.couplings[k])
            for slot, group in plan.couplings[k]:
                groups.append((slot, len(terms), len(group)))
                terms += group
        inputs = [(column, unit, slot, ROUTE_KINDS[kind], gain, offset)
                  for kind, column, unit, slot, gain, offset in plan.inputs]
        outputs = [(column, unit, slot, 0, gain, offset) for column, unit, slot, gain, offset in plan.outputs]
        arrays = [units, _array(_Route, inputs), _array(_Route, outputs), _array(_Group, groups), _array(_Term, terms)]
        self._keep += arrays
        m = _Mapped()
        m.n_units, m.n_inputs, m.n_outputs = len(plan.slaves), len(inputs), len(outputs)
        m.units, m.inputs, m.outputs, m.groups, m.terms = (ctypes.addressof(a) for a in arrays)
        return m

    def _build_controller(self, form) -> _Controller:
        c = _Controller()
        c.kind = _KINDS[form.kind]
        c.circular = int(bool(form.circular))
        c.dob_sensor = _SENSORS[form.dob_sensor]
        c.uses_motor = -1
        c.kp_x, c.kp_y, c.gp_x, c.gp_y = form.kp_x, form.kp_y, form.gp_x, form.gp_y
        c.u_max_x, c.u_max_y, c.lead_x, c.lead_y = form.u_max_x, form.u_max_y, form.lead_x, form.lead_y
        for name, pair in (("table", form.table), ("motor", form.motor)):
            if pair is None:
                continue
            for axis, flt in zip("xy", pair):
                dob = getattr(c, f"{name}_{axis}")
                arrays = [np.array(flt.f, float), np.array(flt.q, float), np.array(flt.a, float),
                          np.zeros(len(flt.a))]
                self._keep += arrays
                dob.order = len(flt.a) - 1
                dob.f, dob.q, dob.a, dob.s = (arr.ctypes.data for arr in arrays)
                dob.gain = flt.gain
                dob.origin = float("nan")
        two = form.two_dof
        if two is not None:
            nan = float("nan")
            c.friction_on, c.compliance_on = int(two.friction_on), int(two.compliance_on)
            c.ff_advance_steps, c.advance_s, c.blend_alpha = two.ff_advance_steps, two.advance_s, two.blend_alpha
            c.T, c.half_T2, c.inv_T2, c.inv_2T = two.T, two.half_T2, two.inv_T2, two.inv_2T
            for axis, numbers in zip((c.two_x, c.two_y), two.axes):
                axis.ff_acc, axis.ff_vel, axis.fric_gain = numbers.ff_acc, numbers.ff_vel, numbers.fric_gain
                axis.ax_prev = axis.blend = axis.defl_previous = axis.defl_a_previous = nan
                for friction in (axis.friction, axis.ahead):
                    model = numbers.friction
                    friction.on = int(model is not None)
                    if model is not None:
                        (friction.coulomb, friction.excess, friction.inv_vs2, friction.sigma0,
                         friction.viscous) = model
                    friction.z, friction.previous = 0.0, nan
                axis.compliance_on = int(numbers.compliance_on)
                axis.mass, axis.stiffness, axis.backlash, axis.backlash_force2 = (
                    numbers.mass, numbers.stiffness, numbers.backlash, numbers.backlash_force2)
                axis.defl_acc, axis.defl_vel = numbers.defl_acc, numbers.defl_vel
        return c

    @property
    def uses_motor_encoder(self) -> bool | None:
        """Which sensor the compiled observer chose at its first sample (``None``: not yet, or no observer)."""
        if self._form is None or self._form.kind not in _OBSERVER_KINDS or self._controller.uses_motor < 0:
            return None
        return bool(self._controller.uses_motor)

    def run(self, n0: int, rows: int, reference: Sequence[np.ndarray] | None) -> None:
        """Step rows ``0 .. rows-1`` of the block (steps ``n0 ..``).

        ``reference`` holds the chunk's ``x, y, vx, vy, ax, ay, tx, ty`` (closed loop). Raises what
        the slave's status check raises, or the preset's own error; :attr:`row` is then the row
        that failed.
        """
        L = self._loop
        L.n0 = n0
        if reference is not None:
            arrays = [np.ascontiguousarray(a, dtype=np.float64) for a in reference]
            self._reference = arrays  # alive while the C code reads them
            for k, arr in enumerate(arrays):
                L.ref[k] = arr.ctypes.data
        try:
            self._run(n0, rows)
        finally:
            if self._form is not None:
                self._form.synchronise(self.uses_motor_encoder)

    def _run(self, n0: int, rows: int) -> None:
        L = self._loop
        row, phase = 0, 0
        loop_rows, pointer = self._lib.cosim_loop_rows, self._pointer
        while True:
            status = loop_rows(pointer, row, rows, phase)
            self.row = L.row
            if status == 0:
                break
            row, phase = L.row, L.phase
            t_s = L.t0 + (n0 + row) * L.h
            if status == _CONTROLLER_REFUSED:
                if self._form.controller is None:  # a copy without the Python preset (another process)
                    raise ControllerRefused()
                raise self._form.refusal()
            slave, call = self._slaves[L.unit], PHASES[phase]
            if L.mapped and phase == 3:
                call = _MAPPED_STEP_PHASES[L.call % 3]
            slave.native_status(status, call, t_s, L.h)  # raises, or logs a warning: go on with the next call
            L.resume = L.call + 1
        t_s = min(n0 + rows, L.last_n) * L.h + L.t0
        for slave in self._slaves:
            slave.native_stepped(t_s)

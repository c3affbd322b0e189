"""Model Exchange FMUs (FMI 2.0 and 3.0) stepped like Co-Simulation ones: CVode integrates inside each step.

:class:`Fmi2ModelExchange` and :class:`Fmi3ModelExchange` add the Model Exchange C functions to the
version's instance class (their statuses go through the same ``status`` method: one place turns a bad
status into an exception). :class:`Integrator` does the communication step from t to t + h with the
inputs held: CVode (BDF, from the SUNDIALS that fmpy ships) from t to the next time event or t + h,
stopping at state events (roots of the event indicators); after every integrator step the FMU may ask
for an event (step event). At each event the FMU's discrete states are updated until it needs no more,
and CVode restarts from the new state. CVode also restarts at every communication point, because the
held inputs may have jumped there.

A failure of the FMU inside CVode's right-hand side or root function (a bad status, a non-finite
derivative, Ctrl-C) would be lost in the C callback: the solver keeps it, tells CVode that the call
failed (unrecoverably: CVode stops at once), and :meth:`Integrator.do_step` raises it.

The relative tolerance is :data:`DEFAULT_TOLERANCE` unless given (``--tolerance``, ``[fmu.NAME]
tolerance``); the absolute one is the relative one times each state's nominal value.
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
from typing import Any, Callable

from cosim.errors import FmuFailure, FmuTerminated
from cosim.fmi.fmi2 import INT, Fmi2Instance
from cosim.fmi.fmi3 import BOOL, Fmi3Instance
from cosim.fmi.instance import DOUBLE, P, SIZE
from cosim.fmi.logger import fmi2_logger, fmi3_logger

#: Relative tolerance of CVode when none is given.
DEFAULT_TOLERANCE = 1e-6
#: Most internal CVode steps in one call (one communication step, or up to an event).
MAX_SOLVER_STEPS = 100_000
#: Times closer than this share of themselves (at least this many seconds) are one instant: CVode cannot step
#: across so short an interval, so a time event that close to a communication point is handled there.
INSTANT = 1e-13


def _one_instant(a_s: float, b_s: float) -> bool:
    """Whether two times are one instant (:data:`INSTANT`)."""
    return abs(b_s - a_s) <= INSTANT * max(1.0, abs(a_s), abs(b_s))


class _HeldInputs:
    """What fmpy's solver calls before each root evaluation: the inputs are held over the step, nothing to do."""

    def apply(self, t_s: float) -> None:
        pass


@functools.cache
def _solver_class():
    """fmpy's CVode solver whose callbacks keep the FMU's failures (see the module's docstring)."""
    from fmpy.sundials import CVodeSolver

    class _Solver(CVodeSolver):
        #: The failure of the FMU in the last callback, raised by :meth:`Integrator.do_step` if CVode fails.
        failure: BaseException | None = None

        def f(self, t, y, ydot, user_data):
            return self._kept(super().f, t, y, ydot, user_data)

        def g(self, t, y, gout, user_data):
            return self._kept(super().g, t, y, gout, user_data)

        def _kept(self, callback, *args) -> int:
            try:
                return callback(*args)
            except BaseException as exc:  # a bad status, a non-finite derivative, Ctrl-C: C would lose it
                self.failure = exc
                return -1  # unrecoverable: CVode returns at once

    return _Solver


class Integrator:
    """Integrates a Model Exchange instance in continuous-time mode across communication steps.

    Parameters
    ----------
    instance : Fmi2ModelExchange or Fmi3ModelExchange
        Initialised and in continuous-time mode.
    start_time_s : float
    tolerance : float
        Relative tolerance of CVode.
    """

    def __init__(self, instance: Any, start_time_s: float, tolerance: float) -> None:
        self.instance = instance
        self.n_states, self.n_indicators = instance.n_states, instance.n_indicators
        self.next_event_s = instance.next_event_s
        self.solver = _solver_class()(
            nx=self.n_states, nz=self.n_indicators, get_x=instance.get_states, set_x=instance.set_states,
            get_dx=instance.get_derivatives, get_z=instance.get_event_indicators, get_nominals=instance.get_nominals,
            set_time=instance.set_time, input=_HeldInputs(), startTime=float(start_time_s),
            relativeTolerance=float(tolerance), maxNumSteps=MAX_SOLVER_STEPS)
        #: Events handled since the start: (time events, state events, step events).
        self.events = [0, 0, 0]

    def do_step(self, t_s: float, step_s: float) -> None:
        instance, solver = self.instance, self.solver
        end_s = t_s + step_s
        if instance.inputs_changed:  # the held inputs jumped at t: restart from the state there
            solver.reset(t_s)
            instance.inputs_changed = False
        time_s = t_s
        while True:
            target_s = end_s
            if self.next_event_s is not None and self.next_event_s < end_s:
                target_s = max(self.next_event_s, time_s)
            integrated = not _one_instant(time_s, target_s)
            if integrated:
                state_event, time_s = self._integrate(t_s, time_s, target_s, end_s)
            else:  # a time event at this instant: no interval to integrate
                state_event, time_s = False, target_s
            instance.set_time(time_s)  # the solver has set the state at time_s
            time_event = self.next_event_s is not None and time_s >= self.next_event_s
            step_event = integrated and instance.completed_integrator_step(time_s)
            if state_event or time_event or step_event:
                self.events[0 if time_event else 1 if state_event else 2] += 1
                instance.enter_event_mode()
                restart = instance.event_iteration(time_s)
                self.next_event_s = instance.next_event_s
                instance.enter_continuous_time_mode()
                if restart or state_event or time_event:
                    solver.reset(time_s)
            if time_s >= end_s or _one_instant(time_s, end_s):
                break
        instance.t_s = end_s

    def _integrate(self, t_s: float, time_s: float, target_s: float, end_s: float) -> tuple[bool, float]:
        """CVode from ``time_s`` to ``target_s`` or the first root before it: (state event, time reached)."""
        solver, instance = self.solver, self.instance
        solver.failure = None
        try:
            state_event, _, reached_s = solver.step(time_s, target_s)
        except RuntimeError as exc:
            if solver.failure is not None:  # the FMU's own failure, which made CVode fail
                raise solver.failure from None
            instance.note_failure(3)
            raise FmuFailure(f"{instance.where}: CVode failed between t = {t_s:.9g} s and {end_s:.9g} s: {exc}. "
                             "A looser --tolerance or a smaller --step may help.", t_s) from None
        return state_event, reached_s


class _ModelExchange:
    """What the FMI 2.0 and 3.0 Model Exchange instances share (mixed into the version's instance class)."""

    supports_compiled_loop = False
    n_states = 0
    n_indicators = 0
    next_event_s: float | None = None

    def _sizes(self) -> None:
        md = self.archive.model_description
        self.n_states = len(md.derivatives)
        self.n_indicators = int(md.numberOfEventIndicators or 0)

    def event_iteration(self, time_s: float) -> bool:
        """Update the discrete states until the FMU needs no more; whether the continuous states must restart."""
        restart = False
        for _ in range(10_000):
            needs_more, terminate, nominals, values, next_defined, next_s = self.update_discrete_states()
            if terminate:
                self.note_failure(2)
                raise FmuTerminated(f"{self.where} asked to end the simulation at an event at t = {time_s:.9g} s "
                                    "(terminateSimulation = true); the results so far are kept."
                                    + self.messages.text(), self.t_s)
            restart = restart or nominals or values
            self.next_event_s = next_s if next_defined else None
            if not needs_more:
                return restart
        raise FmuFailure(f"{self.where}: the event iteration at t = {time_s:.9g} s did not settle in 10000 "
                         "updates of the discrete states", self.t_s)

    inputs_changed = True

    def io(self, vr_in, vr_out, in_rows: list, out_rows: list, extras: list, block):
        """The version's hot path, with the inputs compared to the last ones written (a change restarts CVode)."""
        write, read = super().io(vr_in, vr_out, in_rows, out_rows, extras, block)
        n_in = len(vr_in)
        views = [(ctypes.c_double * n_in).from_address(row.value) for row in in_rows] if n_in else []
        last: list[float] = []

        def write_inputs(row: int) -> None:
            nonlocal last
            if n_in:
                values = views[row][:]
                if values != last:
                    self.inputs_changed = True
                    last = values
            write(row)

        return write_inputs, read

    def set(self, var, value) -> None:
        super().set(var, value)
        self.inputs_changed = True

    def start_integration(self, start_time_s: float) -> None:
        """After Initialization Mode: the initial event iteration, continuous-time mode, the solver."""
        self._sizes()
        self.inputs_changed = True
        self.event_iteration(start_time_s)
        self.enter_continuous_time_mode()
        self.integrator = Integrator(self, start_time_s, self.archive.tolerance or DEFAULT_TOLERANCE)

    def stepper(self) -> Callable[[float, float], None]:
        return self.integrator.do_step

    def native_functions(self) -> dict[str, int]:
        raise FmuFailure(f"{self.where}: the compiled loop steps Co-Simulation FMUs only")

    # -- the calls of the integrator (FMI names from _CALLS) --------------------------------------------------
    #: The FMI function of each integrator call, and the true of the version for
    #: ``noSetFMUStatePriorToCurrentPoint`` (the integrator never goes back before a completed step).
    _CALLS: dict[str, str] = {}
    _NO_SET_STATE_PRIOR: Any = True

    def _call(self, name: str, *args) -> None:
        function = self._CALLS[name]
        code = self.f[function](self.component, *args)
        if code:
            self.status(code, function, self.t_s)

    _time_s = 0.0

    def set_time(self, t_s: float) -> None:
        self._time_s = t_s  # the time of the state CVode evaluates (for messages)
        self._call("set_time", t_s)

    def set_states(self, x, n: int) -> None:
        self._call("set_states", x, n)

    def get_states(self, x, n: int) -> None:
        self._call("get_states", x, n)

    def get_derivatives(self, dx, n: int) -> None:
        self._call("get_derivatives", dx, n)
        for k in range(n):
            if not math.isfinite(dx[k]):
                name = self.archive.model_description.derivatives[k].variable.name
                self.note_failure(3)
                raise FmuFailure(f"{self.where}: the derivative {name!r} is {dx[k]} at t = {self._time_s:.9g} s; "
                                 "check the model's parameters and inputs before that time", self.t_s)

    def get_event_indicators(self, z, n: int) -> None:
        self._call("get_event_indicators", z, n)

    def get_nominals(self, x, n: int) -> None:
        self._call("get_nominals", x, n)

    def completed_integrator_step(self, time_s: float) -> bool:
        enter, terminate = self._completed
        self._call("completed_integrator_step", self._NO_SET_STATE_PRIOR, ctypes.byref(enter),
                   ctypes.byref(terminate))
        if terminate.value:
            self.note_failure(2)
            raise FmuTerminated(f"{self.where} asked to end the simulation at t = {time_s:.9g} s "
                                f"({self._CALLS['completed_integrator_step']}: terminateSimulation); the results so "
                                "far are kept." + self.messages.text(), self.t_s)
        return bool(enter.value)

    def enter_event_mode(self) -> None:
        self._call("enter_event_mode")

    def enter_continuous_time_mode(self) -> None:
        self._call("enter_continuous_time_mode")


class Fmi2ModelExchange(_ModelExchange, Fmi2Instance):
    """One FMI 2.0 Model Exchange instance, stepped by :class:`Integrator`."""

    signatures = {name: sig for name, sig in Fmi2Instance.signatures.items() if name != "fmi2DoStep"}
    _CALLS = {"set_time": "fmi2SetTime", "set_states": "fmi2SetContinuousStates",
              "get_states": "fmi2GetContinuousStates", "get_derivatives": "fmi2GetDerivatives",
              "get_event_indicators": "fmi2GetEventIndicators", "get_nominals": "fmi2GetNominalsOfContinuousStates",
              "completed_integrator_step": "fmi2CompletedIntegratorStep", "enter_event_mode": "fmi2EnterEventMode",
              "enter_continuous_time_mode": "fmi2EnterContinuousTimeMode",
              "update_discrete_states": "fmi2NewDiscreteStates"}
    _NO_SET_STATE_PRIOR = 1  # fmi2True
    signatures.update({
        "fmi2EnterEventMode": (INT, [P]),
        "fmi2NewDiscreteStates": (INT, [P, P]),
        "fmi2EnterContinuousTimeMode": (INT, [P]),
        "fmi2CompletedIntegratorStep": (INT, [P, INT, P, P]),
        "fmi2SetTime": (INT, [P, DOUBLE]),
        "fmi2SetContinuousStates": (INT, [P, P, SIZE]),
        "fmi2GetDerivatives": (INT, [P, P, SIZE]),
        "fmi2GetEventIndicators": (INT, [P, P, SIZE]),
        "fmi2GetContinuousStates": (INT, [P, P, SIZE]),
        "fmi2GetNominalsOfContinuousStates": (INT, [P, P, SIZE]),
    })

    def load(self) -> None:
        from fmpy.fmi2 import FMU2Model

        self._load(FMU2Model)

    def instantiate(self) -> None:
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2EventInfo, fmi2ModelExchange)

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2_logger()
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        callbacks.componentEnvironment = ctypes.c_void_p(self.messages.open())
        self._callbacks = callbacks
        resources = (self.archive.unzip_dir() / "resources").as_uri()
        component = self._library.fmi2Instantiate(self.instance_name.encode(), fmi2ModelExchange,
                                                  self.archive.guid.encode(), resources.encode(),
                                                  ctypes.byref(callbacks), 0, int(self.messages.debug))
        if not component:
            raise FmuFailure(f"{self.archive.path.name} refused to instantiate for Model Exchange (fmi2Instantiate "
                             "returned NULL)." + self.messages.text() + self.archive.instantiation_hint())
        self.component = component
        self._event_info = fmi2EventInfo()
        self._completed = (ctypes.c_int(), ctypes.c_int())

    def setup(self, start_time_s: float, stop_time_s: float | None) -> None:
        tolerance = self.archive.tolerance or DEFAULT_TOLERANCE
        self.status(self.f["fmi2SetupExperiment"](self.component, 1, float(tolerance), float(start_time_s),
                                                  int(stop_time_s is not None),
                                                  float(stop_time_s) if stop_time_s is not None else 0.0),
                    "fmi2SetupExperiment")

    def initialise(self, start_time_s: float) -> None:
        super().initialise(start_time_s)
        self.start_integration(start_time_s)

    def update_discrete_states(self) -> tuple[bool, bool, bool, bool, bool, float]:
        info = self._event_info
        self._call("update_discrete_states", ctypes.byref(info))
        return (bool(info.newDiscreteStatesNeeded), bool(info.terminateSimulation),
                bool(info.nominalsOfContinuousStatesChanged), bool(info.valuesOfContinuousStatesChanged),
                bool(info.nextEventTimeDefined), float(info.nextEventTime))


class Fmi3ModelExchange(_ModelExchange, Fmi3Instance):
    """One FMI 3.0 Model Exchange instance, stepped by :class:`Integrator`."""

    signatures = {name: sig for name, sig in Fmi3Instance.signatures.items()
                  if name not in ("fmi3DoStep", "fmi3InstantiateCoSimulation")}
    _CALLS = {"set_time": "fmi3SetTime", "set_states": "fmi3SetContinuousStates",
              "get_states": "fmi3GetContinuousStates", "get_derivatives": "fmi3GetContinuousStateDerivatives",
              "get_event_indicators": "fmi3GetEventIndicators", "get_nominals": "fmi3GetNominalsOfContinuousStates",
              "completed_integrator_step": "fmi3CompletedIntegratorStep", "enter_event_mode": "fmi3EnterEventMode",
              "enter_continuous_time_mode": "fmi3EnterContinuousTimeMode",
              "update_discrete_states": "fmi3UpdateDiscreteStates"}
    signatures.update({
        "fmi3InstantiateModelExchange": (P, [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, BOOL, BOOL, P, P]),
        "fmi3EnterEventMode": (INT, [P]),
        "fmi3UpdateDiscreteStates": (INT, [P, P, P, P, P, P, P]),
        "fmi3EnterContinuousTimeMode": (INT, [P]),
        "fmi3CompletedIntegratorStep": (INT, [P, BOOL, P, P]),
        "fmi3SetTime": (INT, [P, DOUBLE]),
        "fmi3SetContinuousStates": (INT, [P, P, SIZE]),
        "fmi3GetContinuousStateDerivatives": (INT, [P, P, SIZE]),
        "fmi3GetEventIndicators": (INT, [P, P, SIZE]),
        "fmi3GetContinuousStates": (INT, [P, P, SIZE]),
        "fmi3GetNominalsOfContinuousStates": (INT, [P, P, SIZE]),
    })

    def load(self) -> None:
        from fmpy.fmi3 import FMU3Model

        self._load(FMU3Model)

    def instantiate(self) -> None:
        resources = str(self.archive.unzip_dir() / "resources") + os.sep
        key = self.messages.open()
        component = self.f["fmi3InstantiateModelExchange"](
            self.instance_name.encode(), self.archive.guid.encode(), resources.encode(), False, self.messages.debug,
            ctypes.c_void_p(key), ctypes.cast(fmi3_logger(), ctypes.c_void_p))
        if not component:
            raise FmuFailure(f"{self.archive.path.name} refused to instantiate for Model Exchange "
                             "(fmi3InstantiateModelExchange returned NULL)." + self.messages.text()
                             + self.archive.instantiation_hint())
        self.component = component
        self._update = tuple(ctypes.c_bool() for _ in range(5)) + (ctypes.c_double(),)
        self._completed = (ctypes.c_bool(), ctypes.c_bool())

    def initialise(self, start_time_s: float) -> None:
        start, stop = self._times
        tolerance = self.archive.tolerance or DEFAULT_TOLERANCE
        self.status(self.f["fmi3EnterInitializationMode"](self.component, True, float(tolerance), start,
                                                          stop is not None, float(stop) if stop is not None else 0.0),
                    "fmi3EnterInitializationMode")
        self.status(self.f["fmi3ExitInitializationMode"](self.component), "fmi3ExitInitializationMode")
        self.initialised = True
        self.t_s = float(start_time_s)
        self.start_integration(start_time_s)

    def update_discrete_states(self) -> tuple[bool, bool, bool, bool, bool, float]:
        flags = self._update
        self._call("update_discrete_states", *(ctypes.byref(x) for x in flags))
        return tuple(bool(x.value) for x in flags[:5]) + (float(flags[5].value),)

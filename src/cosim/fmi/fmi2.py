"""The C functions of FMI 2.0 Co-Simulation, for one instance.

Every status other than fmi2OK becomes a log record or an exception in :meth:`Fmi2Instance.status`.
"""

from __future__ import annotations

import ctypes
import logging
import math
from typing import Any, Callable

import numpy as np

from cosim.errors import FmuDiscard, FmuFailure, FmuFatal, VariableError
from cosim.fmi.instance import DOUBLE, P, SIZE, FmiInstance
from cosim.fmi.logger import fmi2_logger
from cosim.fmi.variables import Variable
from cosim.values import as_bool, as_int32

log = logging.getLogger("cosim.fmu")
INT = ctypes.c_int


class Fmi2Instance(FmiInstance):
    """One FMI 2.0 Co-Simulation instance of an :class:`~cosim.fmi.FmuArchive`."""

    prefix = "fmi2"
    status_names = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")
    signatures = {
        "fmi2SetupExperiment": (INT, [P, INT, DOUBLE, DOUBLE, INT, DOUBLE]),
        "fmi2EnterInitializationMode": (INT, [P]),
        "fmi2ExitInitializationMode": (INT, [P]),
        "fmi2Terminate": (INT, [P]),
        "fmi2Reset": (INT, [P]),
        "fmi2FreeInstance": (None, [P]),
        "fmi2SetReal": (INT, [P, P, SIZE, P]),
        "fmi2GetReal": (INT, [P, P, SIZE, P]),
        "fmi2SetInteger": (INT, [P, P, SIZE, P]),
        "fmi2SetBoolean": (INT, [P, P, SIZE, P]),
        "fmi2SetString": (INT, [P, P, SIZE, P]),
        "fmi2DoStep": (INT, [P, DOUBLE, DOUBLE, INT]),
        "fmi2GetRealStatus": (INT, [P, INT, P]),
    }
    extra_getters = {"Real": ("float64", "fmi2GetReal"), "Integer": ("int32", "fmi2GetInteger"), "Enumeration": ("int32", "fmi2GetInteger"),
                     "Boolean": ("int32", "fmi2GetBoolean")}

    # -- life cycle ------------------------------------------------------------------------------
    def load(self) -> None:
        from fmpy.fmi2 import FMU2Slave

        self._load(FMU2Slave)

    def instantiate(self) -> None:
        from fmpy.fmi1 import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CoSimulation)

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2_logger()
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        callbacks.componentEnvironment = ctypes.c_void_p(self.messages.open())
        self._callbacks = callbacks  # alive as long as the instance
        resources = (self.archive.unzip_dir() / "resources").as_uri()
        component = self._library.fmi2Instantiate(self.instance_name.encode(), fmi2CoSimulation,
                                                  self.archive.guid.encode(), resources.encode(),
                                                  ctypes.byref(callbacks), 0, int(self.messages.debug))
        if not component:
            raise FmuFailure(f"{self.archive.path.name} refused to instantiate (fmi2Instantiate returned NULL)."
                             + self.messages.text() + self.archive.instantiation_hint())
        self.component = component

    def reset(self) -> None:
        self.status(self.f["fmi2Reset"](self.component), "fmi2Reset")
        self.initialised = self.terminated = False
        self.worst_status = 0
        self.failed = False
        self.messages.recent.clear()

    def setup(self, start_time_s: float, stop_time_s: float | None) -> None:
        """Before the start values: the experiment's start and stop time."""
        self.status(self.f["fmi2SetupExperiment"](self.component, 0, 0.0, float(start_time_s),
                                                  int(stop_time_s is not None),
                                                  float(stop_time_s) if stop_time_s is not None else 0.0),
                    "fmi2SetupExperiment")

    def initialise(self, start_time_s: float) -> None:
        """After the start values: Initialization Mode in and out."""
        self.status(self.f["fmi2EnterInitializationMode"](self.component), "fmi2EnterInitializationMode")
        self.status(self.f["fmi2ExitInitializationMode"](self.component), "fmi2ExitInitializationMode")
        self.initialised = True
        self.t_s = float(start_time_s)

    # -- values ----------------------------------------------------------------------------------
    def set(self, var: Variable, value: Any) -> None:
        vr = (ctypes.c_uint * 1)(var.value_reference)
        try:
            if var.type == "Real":
                fn, arr = "fmi2SetReal", (ctypes.c_double * 1)(float(value))
            elif var.type in ("Integer", "Enumeration"):
                fn, arr = "fmi2SetInteger", (ctypes.c_int * 1)(as_int32(value, var.name))  # never wrapped
            elif var.type == "Boolean":
                fn, arr = "fmi2SetBoolean", (ctypes.c_int * 1)(int(as_bool(value)))
            elif var.type == "String":
                fn, arr = "fmi2SetString", (ctypes.c_char_p * 1)(str(value).encode())
            else:
                raise ValueError(f"variables of type {var.type} cannot be set")
        except (TypeError, ValueError) as exc:
            raise VariableError(f"cannot set {var.name!r} ({var.type}) of {self.archive.path.name} to {value!r}: "
                                f"{exc}") from exc
        self.status(self.f[fn](self.component, ctypes.addressof(vr), 1, ctypes.addressof(arr)),
                    f"{fn}({var.name}={value!r})")

    def io(self, vr_in, vr_out, in_rows: list, out_rows: list, extras: list, block: np.ndarray
           ) -> tuple[Callable[[int], None], Callable[[int], None]]:
        """The hot path: ``write_inputs(row)`` and ``read_outputs(row)`` on prebuilt pointers into ``block``."""
        status = self.status
        # Every argument prebuilt as a ctypes object and no argtypes to check: a third cheaper per call
        # than converting Python ints, which matters at two calls per step.
        set_real, get_real = self.raw("fmi2SetReal"), self.raw("fmi2GetReal")
        comp = ctypes.c_void_p(self.component)
        n_in, n_out = ctypes.c_size_t(len(vr_in)), ctypes.c_size_t(len(vr_out))
        reals = len(vr_out) > 0
        groups = [(fn, vrs, ctypes.c_size_t(n), ctypes.c_void_p(values.ctypes.data), values, columns, name)
                  for fn, vrs, n, values, columns, name in extras]

        def write_inputs(row: int) -> None:
            code = set_real(comp, vr_in, n_in, in_rows[row])
            if code:
                status(code, "fmi2SetReal(inputs)")

        def read_outputs(row: int) -> None:
            code = get_real(comp, vr_out, n_out, out_rows[row])
            if code:
                status(code, "fmi2GetReal(outputs)")

        def read_all_outputs(row: int) -> None:
            if reals:
                read_outputs(row)
            for fn, vrs, n, pointer, values, columns, name in groups:
                code = fn(comp, vrs, n, pointer)
                if code:
                    status(code, f"{name}(outputs)")
                block[row, columns] = values

        return write_inputs, (read_all_outputs if groups else read_outputs)

    def stepper(self) -> Callable[[float, float], None]:
        """``do_step(t_s, h_s)``: fmi2DoStep, its status checked."""
        raw, component = self.f["fmi2DoStep"], self.component

        def do_step(t_s: float, step_s: float) -> None:
            code = raw(component, t_s, step_s, 1)
            if code:
                self.status(code, f"fmi2DoStep(t={t_s:.9g} s, h={step_s:.9g} s)", t_s)
            self.t_s = t_s + step_s  # used in messages of later failures

        return do_step

    # -- the compiled loop ------------------------------------------------------------------------
    def native_functions(self) -> dict[str, int]:
        """The component and the addresses of fmi2GetReal, fmi2SetReal and fmi2DoStep."""
        address = lambda name: ctypes.cast(self.f[name], ctypes.c_void_p).value  # noqa: E731
        return {"component": self.component, "get_real": address("fmi2GetReal"), "set_real": address("fmi2SetReal"),
                "do_step": address("fmi2DoStep")}

    def native_status(self, code: int, phase: str, t_s: float, step_s: float) -> None:
        """A status of the compiled loop: as :meth:`status` for the call of ``phase``."""
        self.t_s = t_s
        if phase == "step":
            self.status(code, f"fmi2DoStep(t={t_s:.9g} s, h={step_s:.9g} s)", t_s)
            self.t_s = t_s + step_s
        else:
            self.status(code, {"outputs": "fmi2GetReal(outputs)", "inputs": "fmi2SetReal(inputs)"}.get(phase, phase))

    # -- status: the one place an FMI 2.0 status becomes an exception ------------------------------
    def status(self, code: int, call: str, t_s: float | None = None) -> None:
        if code == 0:
            return
        name = self.status_names[code] if 0 <= code < len(self.status_names) else f"status {code}"
        if code == 1:
            log.warning("%s: %s returned fmi2Warning", self.where, call)
            return
        last = self.last_time(t_s)
        self.note_failure(code)
        if code == 2:
            last = self._last_successful_time(t_s)
            raise FmuDiscard(f"{self.where} refused the step: {call} returned fmi2Discard. The run stopped at "
                             f"t = {last:.9g} s, the last time the FMU reached; the results so far are kept. A "
                             "smaller --step or different inputs may avoid it." + self.messages.text(), last)
        if code == 5:
            raise FmuFailure(f"{self.where}: {call} returned fmi2Pending (asynchronous stepping), which cosim does "
                             "not use." + self.messages.text(), last)
        error = FmuFatal if code == 4 else FmuFailure
        raise error(f"{self.where}: {call} returned {name}." + self.messages.text(), last)

    def _last_successful_time(self, t_s: float | None) -> float:
        value = ctypes.c_double(math.nan)
        try:
            ok = self.f["fmi2GetRealStatus"](self.component, 2, ctypes.addressof(value)) == 0
        except Exception:  # pragma: no cover - optional function
            ok = False
        if ok and math.isfinite(value.value):
            return value.value
        return t_s if t_s is not None else self.t_s

"""The C functions of FMI 3.0 Co-Simulation, for one instance.

cosim instantiates with ``eventModeUsed = false`` and ``earlyReturnAllowed = false``: the FMU handles
its events inside ``fmi3DoStep`` and must complete every step. Every status other than fmi3OK, and a
step that asks to terminate or returns early, becomes a log record or an exception in
:meth:`Fmi3Instance.status` alone.
"""

from __future__ import annotations

import ctypes
import logging
import os
from typing import Any, Callable

import numpy as np

from cosim.errors import FmuDiscard, FmuFailure, FmuFatal, FmuTerminated, VariableError
from cosim.fmi.instance import DOUBLE, P, SIZE, FmiInstance
from cosim.fmi.logger import fmi3_logger
from cosim.fmi.variables import Variable
from cosim.values import as_bool, as_int32

log = logging.getLogger("cosim.fmu")
INT, BOOL = ctypes.c_int, ctypes.c_bool

#: FMI 3.0 type -> (setter, ctypes type, numpy dtype); an Enumeration is an Int64.
_TYPES = {
    "Float64": ("fmi3SetFloat64", ctypes.c_double, "float64"), "Float32": ("fmi3SetFloat32", ctypes.c_float, "float32"),
    "Int8": ("fmi3SetInt8", ctypes.c_int8, "int8"), "UInt8": ("fmi3SetUInt8", ctypes.c_uint8, "uint8"),
    "Int16": ("fmi3SetInt16", ctypes.c_int16, "int16"), "UInt16": ("fmi3SetUInt16", ctypes.c_uint16, "uint16"),
    "Int32": ("fmi3SetInt32", ctypes.c_int32, "int32"), "UInt32": ("fmi3SetUInt32", ctypes.c_uint32, "uint32"),
    "Int64": ("fmi3SetInt64", ctypes.c_int64, "int64"), "UInt64": ("fmi3SetUInt64", ctypes.c_uint64, "uint64"),
    "Enumeration": ("fmi3SetInt64", ctypes.c_int64, "int64"), "Boolean": ("fmi3SetBoolean", ctypes.c_bool, "bool"),
}


#: The range of each FMI 3.0 integer type (an Enumeration is an Int64).
_RANGES = {"Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1), "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1),
           "UInt32": (0, 2**32 - 1), "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1),
           "Enumeration": (-2**63, 2**63 - 1)}


def _whole(value: Any, var: Variable) -> int:
    """``value`` as a whole number in the range of ``var``'s integer type, never wrapped."""
    if var.fmi_type == "Int32":
        return as_int32(value, var.name)
    if isinstance(value, bool):
        raise ValueError(f"{var.name} is an {var.fmi_type}, got the Boolean {value!r}")
    if isinstance(value, str):
        try:
            value = int(value.strip())
        except ValueError:
            raise ValueError(f"{var.name} is an {var.fmi_type}, got {value!r}") from None
    if isinstance(value, float):
        if not value.is_integer():
            raise ValueError(f"{value} is not a whole number")
        value = int(value)
    if not isinstance(value, int):
        raise ValueError(f"{var.name} is an {var.fmi_type}, got {value!r}")
    low, high = _RANGES[var.fmi_type]
    if not low <= value <= high:
        raise ValueError(f"{value} is outside the range of {var.fmi_type} ({low} to {high})")
    return value


#: What the native adapter (src/cosim/native/fmi3_adapter.c) returns for a step with terminateSimulation or
#: earlyReturn set.
_ADAPTER_FLAGS = 64


class _Adapter(ctypes.Structure):
    """Mirror of ``cosim_fmi3_adapter``: the instance, its three hot-path functions and the last step's flags."""

    _fields_ = [("instance", P), ("get_float64", P), ("set_float64", P), ("do_step", P),
                ("event_handling_needed", BOOL), ("terminate_simulation", BOOL), ("early_return", BOOL),
                ("last_successful_time", DOUBLE)]


class Fmi3Instance(FmiInstance):
    """One FMI 3.0 Co-Simulation instance of an :class:`~cosim.fmi.FmuArchive`."""

    prefix = "fmi3"
    status_names = ("fmi3OK", "fmi3Warning", "fmi3Discard", "fmi3Error", "fmi3Fatal")
    signatures = {
        "fmi3InstantiateCoSimulation": (P, [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p, BOOL, BOOL, BOOL,
                                            BOOL, P, SIZE, P, P, P]),
        "fmi3EnterInitializationMode": (INT, [P, BOOL, DOUBLE, DOUBLE, BOOL, DOUBLE]),
        "fmi3ExitInitializationMode": (INT, [P]),
        "fmi3Terminate": (INT, [P]),
        "fmi3Reset": (INT, [P]),
        "fmi3FreeInstance": (None, [P]),
        "fmi3SetFloat64": (INT, [P, P, SIZE, P, SIZE]),
        "fmi3GetFloat64": (INT, [P, P, SIZE, P, SIZE]),
        "fmi3SetString": (INT, [P, P, SIZE, P, SIZE]),
        "fmi3DoStep": (INT, [P, DOUBLE, DOUBLE, BOOL, P, P, P, P]),
    }
    extra_getters = {name: (dtype, setter.replace("Set", "Get")) for name, (setter, _, dtype) in _TYPES.items()}

    # -- life cycle ------------------------------------------------------------------------------
    def load(self) -> None:
        from fmpy.fmi3 import FMU3Slave

        self._load(FMU3Slave)

    def instantiate(self) -> None:
        resources = str(self.archive.unzip_dir() / "resources") + os.sep
        key = self.messages.open()
        component = self.f["fmi3InstantiateCoSimulation"](
            self.instance_name.encode(), self.archive.guid.encode(), resources.encode(),
            False, self.messages.debug,  # visible, loggingOn
            False, False,                # eventModeUsed, earlyReturnAllowed
            None, 0,                     # no intermediate variables
            ctypes.c_void_p(key), ctypes.cast(fmi3_logger(), ctypes.c_void_p), None)
        if not component:
            raise FmuFailure(f"{self.archive.path.name} refused to instantiate (fmi3InstantiateCoSimulation "
                             "returned NULL)." + self.messages.text() + self.archive.instantiation_hint())
        self.component = component

    def reset(self) -> None:
        self.status(self.f["fmi3Reset"](self.component), "fmi3Reset")
        self.initialised = self.terminated = False
        self.worst_status = 0
        self.failed = False
        self.messages.recent.clear()

    def setup(self, start_time_s: float, stop_time_s: float | None) -> None:
        """Before the start values: FMI 3.0 takes the times when entering Initialization Mode."""
        self._times = (float(start_time_s), stop_time_s)

    def initialise(self, start_time_s: float) -> None:
        """After the start values: Initialization Mode in and out (then Step Mode)."""
        start, stop = self._times
        self.status(self.f["fmi3EnterInitializationMode"](self.component, False, 0.0, start, stop is not None,
                                                          float(stop) if stop is not None else 0.0),
                    "fmi3EnterInitializationMode")
        self.status(self.f["fmi3ExitInitializationMode"](self.component), "fmi3ExitInitializationMode")
        self.initialised = True
        self.t_s = float(start_time_s)

    # -- values ----------------------------------------------------------------------------------
    def set(self, var: Variable, value: Any) -> None:
        vr = (ctypes.c_uint * 1)(var.value_reference)
        try:
            if var.fmi_type == "String":
                fn, arr = "fmi3SetString", (ctypes.c_char_p * 1)(str(value).encode())
            elif var.fmi_type in _TYPES:
                fn, ctype, _ = _TYPES[var.fmi_type]
                if var.type == "Real":
                    number = float(value)
                elif var.type == "Boolean":
                    number = as_bool(value)
                else:
                    number = _whole(value, var)
                arr = (ctype * 1)(number)
            else:
                raise ValueError(f"variables of type {var.fmi_type} cannot be set")
        except (TypeError, ValueError) as exc:
            raise VariableError(f"cannot set {var.name!r} ({var.fmi_type}) of {self.archive.path.name} to "
                                f"{value!r}: {exc}") from exc
        if fn not in self.f:
            setter = self._library.dll[fn]
            setter.restype, setter.argtypes = INT, [P, P, SIZE, P, SIZE]
            self.f[fn] = setter
        self.status(self.f[fn](self.component, ctypes.addressof(vr), 1, ctypes.addressof(arr), 1),
                    f"{fn}({var.name}={value!r})")

    def io(self, vr_in, vr_out, in_rows: list, out_rows: list, extras: list, block: np.ndarray
           ) -> tuple[Callable[[int], None], Callable[[int], None]]:
        """The hot path: ``write_inputs(row)`` and ``read_outputs(row)`` on prebuilt pointers into ``block``."""
        status = self.status
        set_float, get_float = self.raw("fmi3SetFloat64"), self.raw("fmi3GetFloat64")
        comp = ctypes.c_void_p(self.component)
        n_in, n_out = ctypes.c_size_t(len(vr_in)), ctypes.c_size_t(len(vr_out))
        reals = len(vr_out) > 0
        groups = [(fn, vrs, ctypes.c_size_t(n), ctypes.c_void_p(values.ctypes.data), values, columns, name)
                  for fn, vrs, n, values, columns, name in extras]

        def write_inputs(row: int) -> None:
            code = set_float(comp, vr_in, n_in, in_rows[row], n_in)
            if code:
                status(code, "fmi3SetFloat64(inputs)")

        def read_outputs(row: int) -> None:
            code = get_float(comp, vr_out, n_out, out_rows[row], n_out)
            if code:
                status(code, "fmi3GetFloat64(outputs)")

        def read_all_outputs(row: int) -> None:
            if reals:
                read_outputs(row)
            for fn, vrs, n, pointer, values, columns, name in groups:
                code = fn(comp, vrs, n, pointer, n)
                if code:
                    status(code, f"{name}(outputs)")
                block[row, columns] = values

        return write_inputs, (read_all_outputs if groups else read_outputs)

    def stepper(self) -> Callable[[float, float], None]:
        """``do_step(t_s, h_s)``: fmi3DoStep, its status and its terminate and early-return flags checked."""
        raw, component = self.f["fmi3DoStep"], ctypes.c_void_p(self.component)
        event, terminate, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
        self._step_flags = (event, terminate, early, last)  # alive as long as the FMU may write them
        # prebuilt pointer objects: cheaper for ctypes to pass than Python ints
        p_event, p_terminate, p_early, p_last = (ctypes.c_void_p(ctypes.addressof(x))
                                                 for x in (event, terminate, early, last))
        no_set = ctypes.c_bool(True)
        status = self.status
        flags = self._flags

        def do_step(t_s: float, step_s: float) -> None:
            code = raw(component, t_s, step_s, no_set, p_event, p_terminate, p_early, p_last)
            if code or terminate.value or early.value:
                call = f"fmi3DoStep(t={t_s:.9g} s, h={step_s:.9g} s)"
                status(code, call, t_s)
                flags(call, t_s, step_s, terminate.value, early.value, last.value)
            self.t_s = t_s + step_s  # used in messages of later failures

        return do_step

    # -- the compiled loop ------------------------------------------------------------------------
    def native_functions(self) -> dict[str, int]:
        """FMI 2.0-shaped functions for the compiled loop: the native FMI 3.0 adapter over this instance."""
        from cosim import native

        lib = native.library()
        adapter = self._adapter = _Adapter()
        adapter.instance = self.component
        for field, name in (("get_float64", "fmi3GetFloat64"), ("set_float64", "fmi3SetFloat64"),
                            ("do_step", "fmi3DoStep")):
            setattr(adapter, field, ctypes.cast(self.f[name], ctypes.c_void_p).value)
        address = lambda name: ctypes.cast(getattr(lib, name), ctypes.c_void_p).value  # noqa: E731
        return {"component": ctypes.addressof(adapter), "get_real": address("cosim_fmi3_get_real"),
                "set_real": address("cosim_fmi3_set_real"), "do_step": address("cosim_fmi3_do_step")}

    def native_status(self, code: int, phase: str, t_s: float, step_s: float) -> None:
        """A status of the compiled loop: as :meth:`status` (and the step's flags) for the call of ``phase``."""
        self.t_s = t_s
        if phase == "step":
            call = f"fmi3DoStep(t={t_s:.9g} s, h={step_s:.9g} s)"
            if code == _ADAPTER_FLAGS:
                a = self._adapter
                self._flags(call, t_s, step_s, a.terminate_simulation, a.early_return, a.last_successful_time)
            self.status(code, call, t_s)
            self.t_s = t_s + step_s
        else:
            self.status(code, {"outputs": "fmi3GetFloat64(outputs)", "inputs": "fmi3SetFloat64(inputs)"}.get(phase,
                                                                                                            phase))

    # -- status: the one place an FMI 3.0 status becomes an exception ------------------------------
    def status(self, code: int, call: str, t_s: float | None = None) -> None:
        if code == 0:
            return
        name = self.status_names[code] if 0 <= code < len(self.status_names) else f"status {code}"
        if code == 1:
            log.warning("%s: %s returned fmi3Warning", self.where, call)
            return
        last = self.last_time(t_s)
        self.note_failure(code)
        if code == 2:
            raise FmuDiscard(f"{self.where} refused the step: {call} returned fmi3Discard. The run stopped at "
                             f"t = {last:.9g} s, the last time the FMU reached; the results so far are kept. A "
                             "smaller --step or different inputs may avoid it." + self.messages.text(), last)
        error = FmuFatal if code == 4 else FmuFailure
        raise error(f"{self.where}: {call} returned {name}." + self.messages.text(), last)

    def _flags(self, call: str, t_s: float, step_s: float, terminate: bool, early: bool, last_s: float) -> None:
        """A step that returned OK but asks to end the simulation, or did not complete."""
        if terminate:
            self.note_failure(2)
            reached = last_s if early else t_s + step_s
            raise FmuTerminated(f"{self.where} asked to end the simulation: {call} returned "
                                f"terminateSimulation = true at t = {reached:.9g} s. The run stopped at t = "
                                f"{t_s:.9g} s, the last step cosim recorded; the results so far are kept. The model "
                                "reached the end of its valid range (a stop condition, a limit or an error it "
                                "handles itself); its log says which." + self.messages.text(), t_s)
        if early:
            self.note_failure(2)
            raise FmuDiscard(f"{self.where} returned early from {call}: earlyReturn = true with "
                             f"lastSuccessfulTime = {last_s:.9g} s, though cosim does not allow early returns "
                             "(earlyReturnAllowed = false), so the step is incomplete. The run stopped at "
                             f"t = {t_s:.9g} s; the results so far are kept." + self.messages.text(), t_s)

""":class:`FmuSlave`: one Co-Simulation instance of an FMU (FMI 2.0 or 3.0) as a plant of the master.

The slave resolves the variables it exchanges, applies start values and binds the record block; the
C functions of the FMU's FMI version are called by :class:`~cosim.fmi.fmi2.Fmi2Instance` or
:class:`~cosim.fmi.fmi3.Fmi3Instance`, each of which turns a bad status into an exception in one place.
"""

from __future__ import annotations

import ctypes
import logging
from typing import Any, Iterable, Mapping

import numpy as np

from cosim.errors import FmuFileError, VariableError
from cosim.fmi.archive import FmuArchive
from cosim.fmi.fmi2 import Fmi2Instance
from cosim.fmi.fmi3 import Fmi3Instance
from cosim.fmi.instance import FmiInstance
from cosim.fmi.variables import Variable
from cosim.plant import Plant

log = logging.getLogger("cosim.fmu")

_SETTABLE_CAUSALITIES = ("parameter", "input")
#: FMI types that carry a command or a disturbance every step.
_INPUT_TYPES = ("Real", "Float64")


def recordable_outputs(archive: FmuArchive) -> list[str]:
    """The outputs cosim records by default: every scalar number, Real ones first, then Integer,
    Enumeration and Boolean ones (recorded as float64)."""
    chosen, left = [], []
    for v in archive.variables.values():
        if v.causality == "output":
            (chosen if v.is_numeric else left).append(v)
    chosen.sort(key=lambda v: v.type != "Real")  # the Real ones first: one call reads them all
    for v in left:
        log.warning("%s: output %r (%s) is not recorded: %s", archive.path.name, v.name, v.fmi_type,
                    v.unsupported() or f"{v.type} values are not numbers")
    return [v.name for v in chosen]


def _instance_class(archive: FmuArchive) -> type:
    """The instance class of the archive's FMI version and interface."""
    if archive.interface == "me":
        from cosim.fmi.model_exchange import Fmi2ModelExchange, Fmi3ModelExchange

        return Fmi3ModelExchange if archive.fmi_major == 3 else Fmi2ModelExchange
    return Fmi3Instance if archive.fmi_major == 3 else Fmi2Instance


class FmuSlave(Plant):
    """One Co-Simulation instance of an :class:`FmuArchive` (FMI 2.0 or 3.0), as a plant of the master.

    Parameters
    ----------
    archive : FmuArchive
        The opened FMU.
    inputs : iterable of str
        Real (FMI 3.0: Float64) input variables written every step (block columns in this order).
    outputs : iterable of str or None
        Variables read every step; ``None`` reads every scalar numeric output (Real, Integer,
        Enumeration and Boolean ones, recorded as float64).
    instance_name : str
        Name of the instance in log messages.
    reusable : bool
        Keep the instance after :meth:`close` (terminated, not freed) and bring it back with
        ``fmi2Reset``/``fmi3Reset`` at the next :meth:`start`: what a sweep does to avoid re-loading
        per run. :meth:`release` frees it.

    Raises
    ------
    VariableError
        An input or output the FMU does not have, of the wrong causality or type, an array or a
        clocked variable.
    """

    def __init__(self, archive: FmuArchive, inputs: Iterable[str], outputs: Iterable[str] | None = None,
                 instance_name: str | None = None, reusable: bool = False) -> None:
        self.archive = archive
        self.reusable = reusable
        self.instance_name = instance_name or archive.model_identifier
        self.input_names = tuple(inputs)
        self.output_names = tuple(recordable_outputs(archive) if outputs is None else outputs)
        self._inputs = [self._input(name) for name in self.input_names]
        self._outputs = [self._output(name) for name in self.output_names]
        self._vr_in = (ctypes.c_uint * len(self._inputs))(*[v.value_reference for v in self._inputs])
        real = [k for k, v in enumerate(self._outputs) if v.fmi_type in _INPUT_TYPES]
        self._real_columns = real
        self._vr_out = (ctypes.c_uint * len(real))(*[self._outputs[k].value_reference for k in real])
        self._instance: FmiInstance | None = None
        self._extras: list = []

    def _input(self, name: str) -> Variable:
        var = self.archive.variable(name, "input")
        if var.causality != "input":
            raise VariableError(f"{name!r} of {self.archive.path.name} is a {var.causality} variable, not an "
                                "input: cosim can only drive inputs every step. Map the signal to an input variable.")
        self._check_supported(var)
        if var.fmi_type not in _INPUT_TYPES:
            raise VariableError(f"input {name!r} of {self.archive.path.name} is {var.fmi_type}; only "
                                f"{'Float64' if self.archive.fmi_major == 3 else 'Real'} inputs can carry commands "
                                "and disturbances.")
        return var

    def _output(self, name: str) -> Variable:
        var = self.archive.variable(name, "output")
        self._check_supported(var)
        if not var.is_numeric:
            raise VariableError(f"{name!r} of {self.archive.path.name} is {var.fmi_type}; only numbers (Real, "
                                "Integer, Enumeration, Boolean) can be recorded as plant outputs.")
        return var

    def _check_supported(self, var: Variable) -> None:
        reason = var.unsupported()
        if reason is not None:
            raise VariableError(f"{self.archive.path.name}: {reason}.")

    @property
    def reads_real_outputs_only(self) -> bool:
        """Every output is a Real (FMI 3.0: Float64) one: the compiled loop, which reads one Real block, can step it."""
        return len(self._real_columns) == len(self._outputs)

    # -- state of the instance -------------------------------------------------------------------
    @property
    def failed(self) -> bool:
        """True once the FMU returned an error or a fatal status: the instance must not be reused."""
        return self._instance is not None and self._instance.failed

    def recent_messages(self) -> list[str]:
        return list(self._instance.messages.recent) if self._instance is not None else []

    # -- life cycle ------------------------------------------------------------------------------
    def start(self, start_time_s: float, stop_time_s: float | None, parameters: Mapping[str, Any]) -> None:
        archive = self.archive
        for name in parameters:
            self._check_settable(name)
        instance = self._instance
        if instance is not None and instance.component is not None:  # reusable: back to its state after instantiation
            instance.reset()
        else:
            if archive._instances >= 1 and archive.can_instantiate_once_only:
                raise FmuFileError(f"{archive.path.name} says canBeInstantiatedOnlyOncePerProcess=true, but this "
                                   "run needs a second instance of it. Run the axes from two copies of the FMU file "
                                   "or in separate processes.")
            instance = _instance_class(archive)(archive, self.instance_name)
            instance.load()
            archive._instances += 1
            self._instance = instance
            instance.instantiate()
        instance.setup(start_time_s, stop_time_s)
        for name, value in parameters.items():
            instance.set(self._check_settable(name), value)
        instance.initialise(start_time_s)
        self.do_step = instance.stepper()

    def _check_settable(self, name: str) -> Variable:
        var = self.archive.variable(name, "parameter")
        if var.variability == "constant" or not (var.causality in _SETTABLE_CAUSALITIES
                                                  or var.initial in ("exact", "approx")):
            raise VariableError(f"{name!r} of {self.archive.path.name} is a {var.variability} {var.causality} "
                                "variable and cannot be set; only parameters, inputs and variables with an exact "
                                "or approximate start value can.")
        self._check_supported(var)
        return var

    def set_value(self, name: str, value: Any) -> None:
        var = self._check_settable(name)
        if self._instance.initialised and var.causality != "input" and var.variability != "tunable":
            raise VariableError(f"{name!r} of {self.archive.path.name} is a {var.variability} parameter and cannot "
                                "change during a run; only tunable parameters and inputs can.")
        self._instance.set(var, value)

    # -- the hot path ----------------------------------------------------------------------------
    def bind(self, block: np.ndarray, input_column: int, output_column: int) -> None:
        if block.dtype != np.float64 or not block.flags.c_contiguous:
            raise ValueError("the record block must be a C-contiguous float64 array")
        self._block = block  # keep it alive while its address is in use
        self._binding = (input_column, output_column)
        instance = self._instance
        real = self._real_columns
        if real != list(range(len(real))):  # Real outputs after others: every output read by type
            real = []
        real_set = set(real)
        others = [k for k in range(len(self._outputs)) if k not in real_set]
        extras = instance.extra_outputs([self._outputs[k] for k in others], [output_column + k for k in others])
        self._extras = extras
        if not real:
            self._vr_out = (ctypes.c_uint * 0)()
        # The Python hot path's calls are made at the first call from Python: a run on the compiled loop needs none
        # of their per-row pointers (4096 ctypes objects each).
        self.__dict__.pop("write_inputs", None)
        self.__dict__.pop("read_outputs", None)
        self.__dict__.pop("_io", None)

    def _python_io(self) -> tuple[Any, Any]:
        """``write_inputs`` and ``read_outputs`` on prebuilt pointers to every row of the bound block (built once
        per bind, also for a caller that kept the class's bound methods)."""
        if "_io" in self.__dict__:
            return self._io
        block, (input_column, output_column) = self._block, self._binding
        row_bytes = block.strides[0]
        in_base = block.ctypes.data + input_column * 8
        out_base = block.ctypes.data + output_column * 8
        rows = range(block.shape[0])
        in_rows = [ctypes.c_void_p(in_base + row * row_bytes) for row in rows]
        out_rows = [ctypes.c_void_p(out_base + row * row_bytes) for row in rows]
        self._io = self._instance.io(self._vr_in, self._vr_out, in_rows, out_rows, self._extras, block)
        self.write_inputs, self.read_outputs = self._io
        return self._io

    def write_inputs(self, row: int) -> None:
        if "_binding" not in self.__dict__:
            raise RuntimeError("FmuSlave.bind() must be called before write_inputs()")
        self._python_io()[0](row)

    def read_outputs(self, row: int) -> None:
        if "_binding" not in self.__dict__:
            raise RuntimeError("FmuSlave.bind() must be called before read_outputs()")
        self._python_io()[1](row)

    def do_step(self, t_s: float, step_s: float) -> None:
        raise RuntimeError("FmuSlave.start() must be called before do_step()")

    # -- the compiled loop ------------------------------------------------------------------------
    def compiled_loop(self, layout, controller_form, progress=None):
        """A :class:`cosim.fmi.fastloop.CompiledLoop` over this instance, or ``None`` (the Python loop): without
        the native library, or when outputs other than Real ones are read (the loop reads one Real block)."""
        from cosim.fmi import fastloop

        if not self.steps_natively or not fastloop.available():
            return None
        return fastloop.CompiledLoop(self, self._block, layout, controller_form, progress=progress)

    @property
    def steps_natively(self) -> bool:
        """Whether native code can step this started instance: Co-Simulation, every output a Real one."""
        instance = self._instance
        return (instance is not None and instance.component is not None and self.reads_real_outputs_only
                and instance.supports_compiled_loop)

    def native_handles(self) -> dict[str, Any]:
        """The instance and the addresses of its hot-path functions (FMI 2.0-shaped), for native code."""
        return {"vr_in": self._vr_in, "vr_out": self._vr_out, "n_in": len(self._vr_in), "n_out": len(self._vr_out),
                **self._instance.native_functions()}

    def native_status(self, status: int, phase: str, t_s: float, step_s: float) -> None:
        """The status a native loop got in ``phase`` (``outputs``, ``inputs``, ``step``) at ``t_s`` [s]: raises or
        logs like the Python calls."""
        self._instance.native_status(status, phase, t_s, step_s)

    def native_stepped(self, t_s: float) -> None:
        """A native loop has stepped the instance to ``t_s`` [s]."""
        self._instance.t_s = t_s

    # -- the end ---------------------------------------------------------------------------------
    def close(self) -> None:
        """Terminate; free the instance too unless it is :attr:`reusable` (and still usable)."""
        instance = self._instance
        if self.reusable and instance is not None and instance.reusable():
            instance.terminate()
            return
        self.release()

    def release(self) -> None:
        """Terminate and free the instance and unload the library; safe to call more than once."""
        instance, self._instance = self._instance, None
        if instance is None:
            return
        instance.free()
        self.archive._instances -= 1

    def describe(self) -> dict[str, Any]:
        return {**self.archive.describe(), "instance": self.instance_name,
                "inputs": list(self.input_names), "outputs": list(self.output_names)}

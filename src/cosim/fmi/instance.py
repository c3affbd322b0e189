"""What the FMI 2.0 and FMI 3.0 instances share: the loaded library, its C functions, the failure state.

:class:`FmiInstance` is the base of :class:`cosim.fmi.fmi2.Fmi2Instance` and
:class:`cosim.fmi.fmi3.Fmi3Instance`, which wrap the C functions of one FMI version. Each of them turns
a bad status into an exception in its ``status`` method, and nowhere else.
"""

from __future__ import annotations

import ctypes
import logging
from typing import Any, Callable, Sequence

import numpy as np

from cosim.errors import FmuFileError
from cosim.fmi.logger import MessageLog
from cosim.fmi.variables import Variable

log = logging.getLogger("cosim.fmu")

P, SIZE, DOUBLE = ctypes.c_void_p, ctypes.c_size_t, ctypes.c_double


class FmiInstance:
    """One instance of an FMU's library: load, instantiate, initialise, exchange values, step, free.

    Parameters
    ----------
    archive : cosim.fmi.FmuArchive
        The opened FMU.
    instance_name : str
        Name of the instance (in the FMU's and cosim's log messages).
    """

    #: Prefix of the version's C function names ("fmi2", "fmi3").
    prefix = ""
    #: The version's status names, indexed by status code.
    status_names: tuple[str, ...] = ()
    #: C function name -> (restype, argtypes), bound when the library is loaded.
    signatures: dict[str, tuple[Any, list]] = {}
    #: Numpy dtype of each FMI type read as an extra (non-Real) output, and the getter.
    extra_getters: dict[str, tuple[str, Any]] = {}
    #: The compiled loop can step it (Co-Simulation instances).
    supports_compiled_loop = True

    def __init__(self, archive: Any, instance_name: str) -> None:
        self.archive = archive
        self.instance_name = instance_name
        self.messages = MessageLog(instance_name, self.status_names)
        #: True once the FMU returned an error or a fatal status: the instance must not be reused.
        self.failed = False
        self.worst_status = 0  # the last bad status: the standard allows less after it
        self.initialised = False
        self.terminated = False
        self.t_s = 0.0  # the last communication point reached, for messages
        self._library = None
        self.component = None
        self.f: dict[str, Any] = {}

    @property
    def where(self) -> str:
        return f"{self.archive.path.name} ({self.instance_name})"

    # -- the library -----------------------------------------------------------------------------
    def _load(self, loader: Callable[..., Any]) -> None:
        archive = self.archive
        try:
            self._library = loader(guid=archive.guid, unzipDirectory=str(archive.unzip_dir()),
                                   modelIdentifier=archive.model_identifier, instanceName=self.instance_name)
        except Exception as exc:
            raise FmuFileError(f"cannot load the binary of {archive.path.name}: {exc}. The library may be built "
                               "for another platform or need libraries this machine lacks.") from exc
        dll = self._library.dll
        for name, (restype, argtypes) in self.signatures.items():
            try:
                fn = dll[name]
            except AttributeError as exc:
                self.unload()
                kind = "Model Exchange" if archive.interface == "me" else "Co-Simulation"
                raise FmuFileError(f"the binary of {archive.path.name} does not export {name}, which every FMI "
                                   f"{archive.fmi_version} {kind} FMU must.") from exc
            fn.restype, fn.argtypes = restype, argtypes
            self.f[name] = fn

    def raw(self, name: str):
        """A fresh function object for ``name`` returning the status as int, without argtypes (the hot path)."""
        fn = self._library.dll[name]
        fn.restype = ctypes.c_int
        return fn

    def unload(self) -> None:
        self.messages.close()
        library, self._library = self._library, None
        if library is not None:
            try:
                library.freeLibrary()
            except Exception:  # pragma: no cover
                pass

    def terminate(self) -> None:
        """Leave the simulation (where the standard allows it after the last status)."""
        if self.may_terminate():
            try:
                self.f[f"{self.prefix}Terminate"](self.component)
            except Exception as exc:  # pragma: no cover - a broken FMU may fail here too
                log.warning("terminating %s failed: %s", self.instance_name, exc)
            self.terminated = True

    def free(self) -> None:
        """Terminate where allowed, free the instance and unload the library."""
        if self.component:
            try:
                self.terminate()
                self.f[f"{self.prefix}FreeInstance"](self.component)
            except Exception as exc:  # pragma: no cover - a broken FMU may fail here too
                log.warning("freeing %s failed: %s", self.instance_name, exc)
        self.component = None
        self.unload()

    # -- failure state ---------------------------------------------------------------------------
    def note_failure(self, status: int) -> None:
        self.failed = status > 2
        self.worst_status = status if status > 1 else 0

    def may_terminate(self) -> bool:
        # after an error only reset or free, after a fatal status only free
        return self.initialised and not self.terminated and self.worst_status < 3

    def reusable(self) -> bool:
        return self.component is not None and self.worst_status < 4

    def last_time(self, t_s: float | None) -> float | None:
        return t_s if t_s is not None else (self.t_s if self.initialised else None)

    # -- exchanging values -----------------------------------------------------------------------
    def extra_outputs(self, variables: Sequence[Variable], columns: Sequence[int]) -> list[tuple]:
        """Groups ``(getter, value references, count, values, block columns)`` for outputs read apart
        from the Real ones (Integer, Boolean, ...), one group per FMI type."""
        groups = []
        for fmi_type in sorted({v.fmi_type for v in variables}):
            dtype, getter = self.extra_getters[fmi_type]
            chosen = [(v, c) for v, c in zip(variables, columns) if v.fmi_type == fmi_type]
            vrs = (ctypes.c_uint * len(chosen))(*[v.value_reference for v, _ in chosen])
            values = np.zeros(len(chosen), dtype=dtype)
            groups.append((self.raw(getter), vrs, len(chosen), values, np.array([c for _, c in chosen]), getter))
        return groups

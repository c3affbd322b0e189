"""The FMUs' log messages: one logger callback per FMI version and process, dispatched to the instances.

An instance registers a :class:`MessageLog` and passes the key it gets as its environment pointer
(FMI 2.0 ``componentEnvironment``, FMI 3.0 ``instanceEnvironment``); the process-wide callback finds
the log by that key. The callbacks are never freed: an FMU may keep their address.
"""

from __future__ import annotations

import collections
import ctypes
import itertools
import logging
from typing import Any, Callable

_LEVELS = (logging.INFO, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL, logging.INFO)


class MessageLog:
    """The recent messages of one instance, also passed on to :mod:`logging` (``cosim.fmu.<instance>``).

    Parameters
    ----------
    instance_name : str
    status_names : sequence of str
        The version's status names, indexed by status code (``fmi2OK`` ... or ``fmi3OK`` ...).
    """

    def __init__(self, instance_name: str, status_names: tuple[str, ...], keep: int = 20) -> None:
        self.logger = logging.getLogger(f"cosim.fmu.{instance_name}")
        self.status_names = status_names
        self.recent: collections.deque[str] = collections.deque(maxlen=keep)
        #: Error and fatal messages not yet logged: those an error message quotes (:meth:`text`) are logged then,
        #: marked ``cosim_quoted`` (the command line does not print them a second time); the rest when the
        #: instance closes.
        self.pending: list[tuple[int, str, str]] = []
        self.key = next(_KEYS)

    def __call__(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        cat = (category or b"").decode("utf-8", "replace")
        status = status if 0 <= status < len(self.status_names) else 3
        self.recent.append(f"[{self.status_names[status]}] {cat}: {text}")
        if _LEVELS[status] >= logging.ERROR and not self.debug:
            self.pending.append((_LEVELS[status], cat, text))
        else:
            self.logger.log(_LEVELS[status], "%s: %s", cat, text)

    @property
    def debug(self) -> bool:
        return self.logger.isEnabledFor(logging.DEBUG)

    def open(self) -> int:
        """Start receiving messages; returns the key to pass to the FMU as its environment."""
        _SINKS[self.key] = self
        return self.key

    def close(self) -> None:
        _SINKS.pop(self.key, None)
        self.flush()

    def flush(self, quoted: bool = False) -> None:
        """Log the error messages held back; ``quoted``: an error message shows them."""
        pending, self.pending = self.pending, []
        for level, cat, text in pending:
            self.logger.log(level, "%s: %s", cat, text, extra={"cosim_quoted": quoted})

    def text(self) -> str:
        """The recent messages, as a sentence to append to an error message."""
        self.flush(quoted=True)
        if not self.recent:
            return " The FMU logged nothing (raise --log-level to DEBUG to ask it for more)."
        return " The FMU's last log messages:\n  " + "\n  ".join(self.recent)


_SINKS: dict[int, MessageLog] = {}
_KEYS = itertools.count(1)
_CALLBACKS: dict[str, Any] = {}


def _dispatch(environment: int | None, status: int, category: bytes | None, message: bytes | None) -> None:
    sink = _SINKS.get(environment or 0)
    if sink is not None:
        sink(status, category, message)


def fmi2_logger() -> Any:
    """The process's ``fmi2CallbackLogger``, behind fmpy's formatting proxy when fmpy has it.

    fmpy's proxy keeps a single process-wide pointer to the logger it wraps, so a logger per
    instance would dangle once its instance is gone and would receive every other FMU's messages.
    """
    if "fmi2" not in _CALLBACKS:
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

        def logger(environment, instance, status, category, message):
            _dispatch(environment, status, category, message)

        holder = fmi2CallbackFunctions()
        holder.logger = fmi2CallbackLoggerTYPE(logger)
        try:  # fmpy's C proxy formats the variadic arguments of log messages
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(holder))
        except Exception:  # pragma: no cover - the proxy library is optional in fmpy
            pass
        _CALLBACKS["fmi2"] = (holder, logger)
    return _CALLBACKS["fmi2"][0].logger


def fmi3_logger() -> Callable:
    """The process's ``fmi3LogMessageCallback`` (FMI 3.0 messages are not variadic: no proxy needed)."""
    if "fmi3" not in _CALLBACKS:
        from fmpy.fmi3 import fmi3LogMessageCallback

        def logger(environment, status, category, message):
            _dispatch(environment, status, category, message)

        _CALLBACKS["fmi3"] = fmi3LogMessageCallback(logger)
    return _CALLBACKS["fmi3"]

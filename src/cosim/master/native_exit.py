"""Native code that ends the process with ``exit()`` in the middle of a run is reported, not taken for success.

An FMU (or a C extension a controller uses) that calls the C library's ``exit()`` ends the process at once:
Python's exception handling never sees it, and the exit status is whatever the native code chose, 0 included.
The ``cosim`` command registers a C-level exit handler (:func:`install`); while a run is *armed*
(:func:`armed`), that handler calls the run's salvage function, which writes the ``summary.json`` of a failed
run and puts the folder in place, and then ends the process with that function's exit code. The command itself
ends through :func:`exit_process`, which skips the C-level handlers, so they only ever run for an ``exit()``
called by native code.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
import sys
from typing import Callable, Iterator

#: ``handler(status) -> exit code`` of the armed run, or ``None``.
_handler: Callable[[int], int] | None = None
_callback = None  # the ctypes thunk, kept alive for the life of the process
_real_exit = os._exit  # what ends the process, also while a run has os._exit routed through its salvage


def _on_native_exit(status: int, _arg) -> None:
    handler = _handler
    if handler is None:
        return
    try:
        code = handler(status)
    except BaseException:  # noqa: BLE001 - the process is ending: never let it end with status 0
        code = 9
    _real_exit(code)


def install() -> bool:
    """Register the C-level exit handler; ``False`` where the C library does not offer ``on_exit``.

    Only for a process that ends through :func:`exit_process`: the handler calls into Python, which must still
    be running when it is called.
    """
    global _callback
    if _callback is not None:
        return True
    try:
        libc = ctypes.CDLL(None)
        on_exit = libc.on_exit
    except (OSError, AttributeError):
        return False
    callback = ctypes.CFUNCTYPE(None, ctypes.c_int, ctypes.c_void_p)(_on_native_exit)
    on_exit.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    if on_exit(ctypes.cast(callback, ctypes.c_void_p), None) != 0:
        return False
    _callback = callback
    return True


@contextlib.contextmanager
def armed(handler: Callable[[int], int]) -> Iterator[None]:
    """While in the block, an ``exit(status)`` from native code calls ``handler(status)`` and ends the process
    with the exit code it returns. In the ``cosim`` command (after :func:`install`) so does ``os._exit(status)``
    from Python code (a controller) in this process."""
    global _handler
    previous, _handler = _handler, handler
    routed = _callback is not None and os._exit is _real_exit
    if routed:
        os._exit = _guarded_exit(_real_exit, os.getpid())
    try:
        yield
    finally:
        _handler = previous
        if routed:
            os._exit = _real_exit


def _guarded_exit(real_exit: Callable[[int], None], pid: int) -> Callable[[int], None]:
    def exit_during_run(status: int) -> None:
        handler = _handler
        if handler is None or os.getpid() != pid:  # not armed any more, or a forked child ending: as asked
            real_exit(status)
        try:
            code = handler(status)
        except BaseException:  # noqa: BLE001 - the process is ending: never let it end with status 0
            code = 9
        real_exit(code)

    return exit_during_run


def exit_process(code: int) -> None:
    """End the process with ``code`` after Python's own exit handlers, without the C-level ones."""
    try:
        atexit._run_exitfuncs()
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        _real_exit(code)

"""SIGTERM taken as Ctrl-C: a terminated command keeps what it computed and tidies up as an interrupted one does.

``kill PID``, a CI job's timeout and a container's stop send SIGTERM. Python's default lets it end the process
at once, losing the rows of a run, leaving temporary folders and a sweep's workers behind. :func:`install`
(called by the ``cosim`` command, not by the library) routes SIGTERM to whatever handles SIGINT at that moment,
so every path that handles Ctrl-C handles it; the exit code is then 143 (128 + SIGTERM) instead of 130.
"""

from __future__ import annotations

import signal
import threading

_received: int | None = None


def _on_sigterm(signum, frame) -> None:
    global _received
    _received = signum
    handler = signal.getsignal(signal.SIGINT)
    if callable(handler):
        handler(signal.SIGINT, frame)
    else:  # SIGINT ignored or default: be interrupted all the same
        raise KeyboardInterrupt


def install() -> bool:
    """Route SIGTERM to the SIGINT handler of the moment; ``False`` outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return False
    signal.signal(signal.SIGTERM, _on_sigterm)
    return True


def interrupted_exit_code() -> int:
    """The exit code of an interrupted command: 143 after SIGTERM, 130 after Ctrl-C."""
    return 128 + signal.SIGTERM if _received == signal.SIGTERM else 130


def interruption() -> str:
    """What interrupted the command, for messages: ``SIGTERM`` or ``Ctrl-C``."""
    return "SIGTERM" if _received == signal.SIGTERM else "Ctrl-C"

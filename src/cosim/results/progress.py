"""The one progress display of every long cosim command: a tqdm bar on standard error.

The bar is drawn only when the stream is a terminal (a redirected log gets nothing) and only once
the task has run longer than ``delay_s``, so short commands stay silent. Every command that can
run for more than a few seconds uses it the same way::

    from cosim.results.progress import Progress

    with Progress(total=len(cases), desc="identify", unit="run") as bar:
        for case in cases:
            ...
            bar.advance(failed=n_failed)       # one unit done; keyword arguments are shown after the bar

``COSIM_PROGRESS=0`` switches it off, ``COSIM_PROGRESS=1`` forces it on (for a terminal that does
not say it is one).
"""

from __future__ import annotations

import os
import sys
from typing import Any, TextIO

#: Environment variable that forces the display off (``0``) or on (``1``).
ENVIRONMENT_SWITCH = "COSIM_PROGRESS"


def display_enabled(stream: TextIO | None = None) -> bool:
    """Whether a progress bar would be drawn on ``stream`` (default standard error)."""
    switch = os.environ.get(ENVIRONMENT_SWITCH, "").strip()
    if switch in ("0", "1"):
        return switch == "1"
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except (OSError, ValueError):  # a closed stream
        return False


#: Width of the bar on a terminal that reports no width (a serial console, some CI runners, a fresh pty).
FALLBACK_COLUMNS = 80


def terminal_columns(stream: TextIO) -> int | None:
    """``None`` where the bar can follow the terminal's width, else the width to draw with: a terminal that
    reports a width under 20 columns (0 included) is drawn :data:`FALLBACK_COLUMNS` wide."""
    try:
        columns = os.get_terminal_size(stream.fileno()).columns
    except (AttributeError, OSError, ValueError):
        return None
    return None if columns >= 20 else FALLBACK_COLUMNS


class Progress:
    """A bar for ``total`` units of work (steps, runs, cases, evaluations).

    Parameters
    ----------
    total : int or None
        Units of the whole task; None if unknown (the bar then counts without a percentage).
    desc : str
        The command or task shown before the bar, e.g. ``"run"``, ``"paper"``.
    unit : str
        What one unit is, e.g. ``"step"``, ``"run"``.
    enabled : bool
        False: draw nothing whatever the stream (e.g. a sweep point inside a sweep).
    stream : file, optional
        Default standard error.
    delay_s : float
        Draw only once the task has taken longer than this [s].
    """

    def __init__(self, total: int | None, desc: str, unit: str = "it", *, enabled: bool = True,
                 stream: TextIO | None = None, delay_s: float = 1.0) -> None:
        self.done = 0
        self._bar = None
        stream = sys.stderr if stream is None else stream
        if enabled and display_enabled(stream):
            from tqdm import tqdm  # imported only when a bar is drawn: short commands stay fast

            width = terminal_columns(stream)
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=stream, delay=delay_s, leave=False,
                             dynamic_ncols=width is None, ncols=None if width is None else width, mininterval=0.2)

    @property
    def shown(self) -> bool:
        """True if a bar is being drawn (the stream is a terminal and the display is on)."""
        return self._bar is not None

    def advance(self, n: int = 1, **status: Any) -> None:
        """``n`` more units done; ``status`` (e.g. ``failed=2``, ``t_s=1.25``) is shown after the bar."""
        self.done += n
        if self._bar is not None:
            if status:
                self._bar.set_postfix(status, refresh=False)
            self._bar.update(n)

    def add_total(self, n: int) -> None:
        """The task turned out ``n`` units longer (e.g. a refinement after a grid)."""
        if self._bar is not None and self._bar.total is not None:
            self._bar.total += n
            self._bar.refresh()

    def print(self, text: str) -> None:
        """Print ``text`` on standard output without tearing the bar."""
        if self._bar is not None:
            self._bar.write(text, file=sys.stdout)
        else:
            print(text)

    def close(self) -> None:
        """Remove the bar (idempotent)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

"""What an observer of a run sees: the column names, every block of recorded rows, and how the run ended.

The master (:class:`cosim.master.algorithm.Master`) calls these; the recorders and statistics of this package
implement them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from cosim.errors import CosimError


@dataclasses.dataclass
class RunOutcome:
    """What a run reached.

    Attributes
    ----------
    steps : int
        Communication steps completed.
    last_time_s : float
        Time of the last recorded row [s].
    error : CosimError or None
        Why the run stopped early (``None`` when it completed).
    wall_time_s : float
        Wall-clock time of the stepping loop [s].
    """

    steps: int
    last_time_s: float
    error: CosimError | None
    wall_time_s: float

    @property
    def completed(self) -> bool:
        return self.error is None


class Observer:
    """Base class of observers: they see the column names, then every filled chunk, then the end."""

    def start(self, columns: Sequence[str], total_steps: int) -> None:
        """Called once before the first step."""

    def chunk(self, rows: np.ndarray) -> None:
        """A block of recorded rows (a view: copy what you keep)."""

    def finish(self, outcome: RunOutcome) -> None:
        """Called once at the end, also after a failure."""

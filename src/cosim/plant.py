"""The plant role of the master: one or more simulated units stepped at the communication step.

The master records every step into one preallocated block (rows = steps, columns = signals).
A plant reads its inputs from, and writes its outputs into, columns of that block, so the hot
loop moves no Python objects between plant and recorder.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from typing import Any, Mapping

import numpy as np


@dataclasses.dataclass(frozen=True)
class LoopLayout:
    """Where a compiled loop finds everything in the record block, and the run's timing.

    Attributes
    ----------
    input_column, output_column, command_column : int
        First block column of the plant's inputs, its outputs, and the controller's values
        (commands, then signals).
    x_column, y_column, theta_x_column, theta_y_column : int
        Block columns of the measured position and the motor angles (-1: no motor angles).
    start_time_s, step_s : float
        ``t = start_time_s + n * step_s`` at step ``n``.
    last_step : int
        The run's last step (its row is read but not stepped).
    controller_period_steps : int
        Steps per controller sample.
    n_values : int
        Values the controller returns per sample (two commands and its signals).
    """

    input_column: int
    output_column: int
    command_column: int
    x_column: int
    y_column: int
    theta_x_column: int
    theta_y_column: int
    start_time_s: float
    step_s: float
    last_step: int
    controller_period_steps: int
    n_values: int


class Plant(ABC):
    """A simulated unit with real inputs and outputs.

    Attributes
    ----------
    input_names : tuple of str
        Real inputs, in the order of the block columns given to :meth:`bind`.
    output_names : tuple of str
        Real outputs, in the order of the block columns given to :meth:`bind`.
    """

    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()

    @abstractmethod
    def start(self, start_time_s: float, stop_time_s: float | None, parameters: Mapping[str, Any]) -> None:
        """Instantiate, apply parameters and start values, and initialise at ``start_time_s``."""

    @abstractmethod
    def bind(self, block: np.ndarray, input_column: int, output_column: int) -> None:
        """Use ``block`` (C-contiguous float64, rows = steps) for I/O.

        Inputs are read from ``block[row, input_column:input_column + len(input_names)]`` and
        outputs written to ``block[row, output_column:output_column + len(output_names)]``.
        """

    @abstractmethod
    def write_inputs(self, row: int) -> None:
        """Send the inputs of block row ``row`` to the plant."""

    @abstractmethod
    def read_outputs(self, row: int) -> None:
        """Write the plant's current outputs into block row ``row``."""

    @abstractmethod
    def do_step(self, t_s: float, step_s: float) -> None:
        """Advance from ``t_s`` to ``t_s + step_s``; raise a :class:`cosim.errors.SimulationError` on failure."""

    @abstractmethod
    def set_value(self, name: str, value: Any) -> None:
        """Change a variable (a tunable parameter or an input) during the run."""

    @abstractmethod
    def close(self) -> None:
        """Terminate and free; safe to call more than once and after a failure."""

    def describe(self) -> dict[str, Any]:
        """What ran, for ``summary.json``."""
        return {}

    def compiled_loop(self, layout: LoopLayout, controller_form: Any | None, progress: np.ndarray | None = None):
        """A native stepper of whole chunks (:class:`cosim.fmi.fastloop.CompiledLoop`), or ``None``.

        Called after :meth:`bind`. ``controller_form`` is the compiled form of the controller
        (:func:`cosim.controllers.compiled.compiled_form`), ``None`` for an open loop; ``progress``
        two int64 values the loop sets to (row, phase) before every FMU call (an isolated child's).
        Plants that cannot step natively return ``None`` and the master steps them from Python.
        """
        return None

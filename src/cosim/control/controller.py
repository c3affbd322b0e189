"""The controller interface: what the master hands a controller each sample, and what it gets back.

A controller is a small object with an explicit sample time, ``reset()`` and no hidden clock
(the master passes the time). Every sample the master fills one :class:`Reference` and one
:class:`Measurement` in place and calls :meth:`Controller.update`, which returns the commands
followed by the values of the controller's named internal signals (recorded in the results).
"""

from __future__ import annotations

import dataclasses
import math
from abc import ABC, abstractmethod
from typing import Any

from cosim.errors import ConfigError
from cosim.control.nominal import NominalPlant


@dataclasses.dataclass(slots=True)
class Reference:
    """The reference of one sample, both axes, in table coordinates.

    Attributes
    ----------
    x, y : float
        Reference position [m].
    vx, vy : float
        Reference velocity [m/s].
    ax, ay : float
        Reference acceleration [m/s^2].
    tx, ty : float
        Unit tangent of the path at the reference point [-]; held from the last motion at standstill.
    """

    x: float = 0.0
    y: float = 0.0
    vx: float = 0.0
    vy: float = 0.0
    ax: float = 0.0
    ay: float = 0.0
    tx: float = 1.0
    ty: float = 0.0


@dataclasses.dataclass(slots=True)
class Measurement:
    """The measurements of one sample.

    Attributes
    ----------
    x, y : float
        Measured table position [m] (quantised by the encoder).
    vx, vy : float
        Measured table velocity [m/s], ``nan`` where the plant does not provide it.
    theta_x, theta_y : float
        Motor angle [rad] from the motor encoder (dual feedback), ``nan`` where the plant has none.
    """

    x: float = 0.0
    y: float = 0.0
    vx: float = math.nan
    vy: float = math.nan
    theta_x: float = math.nan
    theta_y: float = math.nan


class Controller(ABC):
    """Base class of every controller.

    Subclasses set :attr:`signal_names` and implement :meth:`update` and :meth:`reset`.

    Parameters
    ----------
    sample_time_s : float
        Sample time [s]; an integer multiple of the communication step. The command is held
        between samples (zero-order hold).
    nominal : NominalPlant
        The controller's nominal model of the plant (independent of the plant simulated).
    """

    #: Names of the internal signals returned after the two commands by :meth:`update`.
    signal_names: tuple[str, ...] = ()

    def __init__(self, sample_time_s: float, nominal: NominalPlant) -> None:
        if not (sample_time_s > 0.0 and math.isfinite(sample_time_s)):
            raise ConfigError(f"controller sample time must be a positive number of seconds, got {sample_time_s!r}")
        self.sample_time_s = float(sample_time_s)
        self.nominal = nominal

    @abstractmethod
    def update(self, t_s: float, ref: Reference, meas: Measurement) -> tuple[float, ...]:
        """Compute one sample.

        Parameters
        ----------
        t_s : float
            Time of the sample [s].
        ref : Reference
            Reference at ``t_s``.
        meas : Measurement
            Measurements at ``t_s``.

        Returns
        -------
        tuple of float
            ``(u_x, u_y, *signals)``: amplifier commands [V] followed by one value per name in
            :attr:`signal_names`.
        """

    @abstractmethod
    def reset(self) -> None:
        """Return to the initial state exactly (as after construction)."""

    def parameters(self) -> dict[str, Any]:
        """Every gain and filter parameter, for ``summary.json``."""
        return {}

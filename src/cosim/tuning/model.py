"""The identified model of each axis, with its dead time, as the z-domain plant a design is checked on.

(The measured response it is also checked on is :class:`cosim.identification.responses.MeasuredResponse`.)
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cosim.analysis.loops import zoh_plant
from cosim.analysis.two_mass import TwoMassAxis, zoh_two_mass_plant
from cosim.control.mechanics import AxisMechanics
from cosim.control.nominal import NominalAxis


@dataclasses.dataclass(frozen=True)
class AxisModel:
    """The identified model of one axis as ZOH polynomials in z (descending powers), command [V] to position [m].

    Attributes
    ----------
    p_num, p_den : ndarray
        Command to table position, with the dead time's whole samples in ``p_den``.
    pm_num : ndarray or None
        Command to motor angle times lead over ``p_den`` (``None``: the table's).
    delay_steps : int
        The dead time in whole samples (identified dead time / sample time, rounded).
    structure : str
        ``"rigid"``, ``"rigid + spring to ground"`` or ``"two-mass"``, with ``" + dead time"``.
    """

    p_num: np.ndarray
    p_den: np.ndarray
    pm_num: np.ndarray | None
    delay_steps: int
    structure: str


def axis_model(axis: NominalAxis, mechanics: AxisMechanics, sample_time_s: float) -> AxisModel:
    """The ZOH model of one axis from its identified nominal values and mechanics.

    A two-mass axis where moving mass, screw stiffness and damping are known; else rigid, with the spring to
    ground where it is known. The dead time delays the command by ``round(dead_time / sample_time_s)`` samples.
    """
    delay = 0
    if mechanics.dead_time:
        delay = int(round(mechanics.dead_time / sample_time_s))
    screw = (None if None in (mechanics.moving_mass, mechanics.screw_stiffness, mechanics.screw_damping)
             else TwoMassAxis(mechanics.moving_mass, mechanics.screw_stiffness, mechanics.screw_damping))
    if screw is not None:
        p_num, pm_num, p_den = zoh_two_mass_plant(axis, screw, sample_time_s)
        structure = "two-mass"
    elif mechanics.ground_stiffness:
        p_num, p_den = _zoh_grounded(axis, mechanics.ground_stiffness, sample_time_s)
        pm_num, structure = None, "rigid + spring to ground"
    else:
        p_num, p_den = zoh_plant(axis, sample_time_s)
        pm_num, structure = None, "rigid"
    if delay:
        p_den = np.concatenate([np.asarray(p_den, float), np.zeros(delay)])
        structure += " + dead time"
    return AxisModel(np.asarray(p_num, float), np.asarray(p_den, float),
                     None if pm_num is None else np.asarray(pm_num, float), delay, structure)


def _zoh_grounded(axis: NominalAxis, stiffness_N_m: float, sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH model of ``J θ'' + B θ' + k lead² θ = K u``, output ``lead θ`` [m/V]."""
    from scipy import signal

    lead = axis.lead_m_per_rad
    a = np.array([[0.0, 1.0], [-stiffness_N_m * lead * lead / axis.J, -axis.B / axis.J]])
    b = np.array([[0.0], [axis.K / axis.J]])
    c = np.array([[lead, 0.0]])
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, np.zeros((1, 1))), sample_time_s, method="zoh")
    num, den = signal.ss2tf(ad, bd, cd, dd)
    return num[0], den


def model_response(model: AxisModel, omega_rad_s: np.ndarray, sample_time_s: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(table, motor x lead) responses [m/V] of ``model`` at ``omega_rad_s``."""
    z = np.exp(1j * np.asarray(omega_rad_s) * sample_time_s)
    den = np.polyval(model.p_den, z)
    table = np.polyval(model.p_num, z) / den
    motor = table if model.pm_num is None else np.polyval(model.pm_num, z) / den
    return table, motor

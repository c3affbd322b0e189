"""The two-mass (compliant screw) plant the loop is also closed around, and where its numbers come from."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from cosim.control.nominal import NominalAxis, NominalPlant
from cosim.errors import ConfigError

#: J and B scale factors of the plotted plant family.
PLANT_SCALES = (0.8, 1.0, 1.2, 1.5)
_NOMINAL_KEYS = {"J_x", "J_y", "B_x", "B_y", "K_x", "K_y", "lead_m_per_rad", "lead_mm_per_rev", "u_max"}



@dataclasses.dataclass(frozen=True)
class TwoMassAxis:
    """The compliant screw of one axis (the two-mass model of the plant FMU's ``compliance`` effect).

    ``J_m dω/dt = K u - B ω - lead F``, ``m dv/dt = F``, ``F = k (lead θ - s) + c (lead ω - v)``,
    ``J_m = J - m lead^2`` (so that a rigid screw is the nominal axis).

    Attributes
    ----------
    table_mass_kg : float
        Mass the screw drives [kg].
    stiffness_N_m : float
        Axial stiffness [N/m].
    damping_N_s_m : float
        Axial damping [N s/m].
    """

    table_mass_kg: float
    stiffness_N_m: float
    damping_N_s_m: float

    def scaled(self, stiffness_scale: float = 1.0, damping_scale: float = 1.0) -> "TwoMassAxis":
        return dataclasses.replace(self, stiffness_N_m=self.stiffness_N_m * stiffness_scale,
                                   damping_N_s_m=self.damping_N_s_m * damping_scale)

    def mode_frequency_Hz(self, axis: NominalAxis) -> float:
        """First axial mode ``sqrt(k (lead^2 / J_m + 1 / m)) / 2 pi`` [Hz]."""
        lead = axis.lead_m_per_rad
        j_m = axis.J - self.table_mass_kg * lead * lead
        return math.sqrt(self.stiffness_N_m * (lead * lead / j_m + 1.0 / self.table_mass_kg)) / (2.0 * math.pi)


#: The screw of the bundled table (identification: ~100 Hz first axial mode, 5 % modal damping).
TWO_MASS_DEFAULTS = {"x": TwoMassAxis(20.0, 7e6, 1100.0), "y": TwoMassAxis(8.0, 3e6, 470.0)}

TWO_MASS_KEYS = {f"{q}_{a}": (a, f) for a in "xy" for q, f in (
    ("table_mass", "table_mass_kg"), ("screw_stiffness", "stiffness_N_m"), ("screw_damping", "damping_N_s_m"))}


def zoh_two_mass_plant(axis: NominalAxis, screw: TwoMassAxis, sample_time_s: float
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ZOH model of the two-mass axis: (table numerator, motor-times-lead numerator, denominator) [m/V].

    Descending powers of z, both outputs over the same denominator.
    """
    from scipy import signal

    lead = axis.lead_m_per_rad
    m, k, c = screw.table_mass_kg, screw.stiffness_N_m, screw.damping_N_s_m
    j_m = axis.J - m * lead * lead
    if not j_m > 0.0:
        raise ConfigError(f"table mass {m} kg reflects {m * lead * lead:.3g} kg m^2 to the motor, more than the "
                          f"axis inertia J = {axis.J:g}: lower table_mass_*")
    a = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-k * lead * lead / j_m, -(axis.B + c * lead * lead) / j_m, k * lead / j_m, c * lead / j_m],
                  [0.0, 0.0, 0.0, 1.0],
                  [k * lead / m, c * lead / m, -k / m, -c / m]])
    b = np.array([[0.0], [axis.K / j_m], [0.0], [0.0]])
    out = np.array([[0.0, 0.0, 1.0, 0.0], [lead, 0.0, 0.0, 0.0]])
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, out, np.zeros((2, 1))), sample_time_s, method="zoh")
    num, den = signal.ss2tf(ad, bd, cd, dd)
    return num[0], num[1], den


def screws_from_params(params: dict[str, Any]) -> dict[str, TwoMassAxis]:
    """The two-mass screws: :data:`TWO_MASS_DEFAULTS` with ``table_mass_x``, ``screw_stiffness_y``, ... overridden."""
    values = {name: dataclasses.asdict(screw) for name, screw in TWO_MASS_DEFAULTS.items()}
    for key, (axis, field) in TWO_MASS_KEYS.items():
        if key in params:
            try:
                number = float(params[key])
            except (TypeError, ValueError):
                raise ConfigError(f"--param {key} must be a number, got {params[key]!r}") from None
            if not (math.isfinite(number) and number > 0.0):
                raise ConfigError(f"--param {key} must be a positive number, got {params[key]!r}")
            values[axis][field] = number
    return {name: TwoMassAxis(**v) for name, v in values.items()}


def screws_from_mechanics(nominal: NominalPlant, params: dict[str, Any]) -> dict[str, TwoMassAxis] | None:
    """The two-mass screws of ``nominal.mechanics`` (``table_mass_x``, ... in ``params`` override them);
    ``None`` unless moving mass, stiffness and damping are known on both axes."""
    values = {}
    for name in ("x", "y"):
        m = getattr(nominal.mechanics, name)
        values[name] = {"table_mass_kg": m.moving_mass, "stiffness_N_m": m.screw_stiffness,
                        "damping_N_s_m": m.screw_damping}
    for key, (axis, field) in TWO_MASS_KEYS.items():
        if key in params:
            values[axis][field] = float(params[key])
    if any(v is None for axis in values.values() for v in axis.values()):
        return None
    return {name: TwoMassAxis(**v) for name, v in values.items()}

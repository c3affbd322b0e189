"""The implemented discrete loop of one axis: plant, controller and observer as transfer functions in z."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np

from cosim.control.nominal import NominalAxis
from cosim.errors import ConfigError

#: J and B scale factors of the plotted plant family.
PLANT_SCALES = (0.8, 1.0, 1.2, 1.5)
_NOMINAL_KEYS = {"J_x", "J_y", "B_x", "B_y", "K_x", "K_y", "lead_m_per_rad", "lead_mm_per_rev", "u_max"}
from cosim.analysis.two_mass import TwoMassAxis, zoh_two_mass_plant


@dataclasses.dataclass(frozen=True)
class DiscreteLoop:
    """Polynomials (descending powers of z) of one axis's loop at one sample time.

    The observer's position input is the blend ``W_t y_table + (1 - W_t) y_motor`` with
    ``W_t = h_num / h_den``: 1 for the table scale, 0 for the motor encoder, a low-pass filter
    for the complementary blend of the ``2dof`` preset. For a rigid plant both measurements agree.

    Attributes
    ----------
    gain_V_per_m : float
        Proportional gain C [V/m].
    f_num, q_num, den : ndarray
        Observer filters ``F = f_num/den`` and ``Q = q_num/den``; ``[0], [0], [1]`` without one.
    p_num, p_den : ndarray
        ZOH plant from command [V] to table position [m].
    K : float
        Plant torque gain [N m/V] (for the torque-disturbance response).
    sample_time_s : float
    pm_num : ndarray or None
        ZOH plant from command to motor angle times lead [m] over ``p_den``; None: ``p_num``.
    h_num, h_den : ndarray or None
        Weight ``W_t`` of the table scale in the observer's input; None: 1 (the scale).
    """

    gain_V_per_m: float
    f_num: np.ndarray
    q_num: np.ndarray
    den: np.ndarray
    p_num: np.ndarray
    p_den: np.ndarray
    K: float
    sample_time_s: float
    pm_num: np.ndarray | None = None
    h_num: np.ndarray | None = None
    h_den: np.ndarray | None = None

    def _weights(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(h_num, h_den, numerator of the observer's plant over h_den · p_den)."""
        hn = np.ones(1) if self.h_num is None else np.asarray(self.h_num, float)
        hd = np.ones(1) if self.h_den is None else np.asarray(self.h_den, float)
        pm = self.p_num if self.pm_num is None else self.pm_num
        obs = np.polyadd(np.polymul(hn, self.p_num), np.polymul(np.polysub(hd, hn), pm))
        return hn, hd, obs

    def characteristic_polynomial(self) -> np.ndarray:
        """``Hd (Pd (D - Qn) + C D Pn) + Fn Obs``: its roots are the closed-loop poles."""
        _, hd, obs = self._weights()
        d_minus_q = np.polysub(self.den, self.q_num)
        loop = np.polyadd(np.polymul(self.p_den, d_minus_q), self.gain_V_per_m * np.polymul(self.den, self.p_num))
        return np.polyadd(np.polymul(hd, loop), np.polymul(self.f_num, obs))

    def spectral_radius(self) -> float:
        """Largest closed-loop pole magnitude (< 1: stable)."""
        return float(np.max(np.abs(np.roots(np.trim_zeros(self.characteristic_polynomial(), "f")))))

    def responses(self, omega_rad_s: np.ndarray) -> dict[str, np.ndarray]:
        """Complex frequency responses Q, 1-Q, S, T, G_up, G_dp, G_xi_u at ``omega_rad_s``."""
        z = np.exp(1j * np.asarray(omega_rad_s) * self.sample_time_s)
        hn, hd, obs = self._weights()
        q = np.polyval(self.q_num, z) / np.polyval(self.den, z)
        f = np.polyval(self.f_num, z) / np.polyval(self.den, z)
        p = np.polyval(self.p_num, z) / np.polyval(self.p_den, z)
        p_obs = np.polyval(obs, z) / (np.polyval(hd, z) * np.polyval(self.p_den, z))
        w_t = np.polyval(hn, z) / np.polyval(hd, z)
        c = self.gain_V_per_m
        delta = 1.0 - q + c * p + f * p_obs
        s = (1.0 - q) / delta
        return {"Q": q, "1-Q": 1.0 - q, "S": s, "T": 1.0 - s, "G_up": c * p / delta,
                "G_dp": (p / self.K) * (1.0 - q) / delta, "G_xi_u": -(c + f * w_t) / delta, "P": p}

    def noise_to_command(self) -> tuple[float, float]:
        """Table-scale noise to command: (step per metre [V/m], H2 norm [V/m]); inf if unstable.

        The motor encoder is taken as ideal (the bundled FMU's ``theta`` is not quantised).
        """
        if self.spectral_radius() >= 1.0:
            return math.inf, math.inf
        hn, hd, _ = self._weights()
        char = self.characteristic_polynomial()
        num = -np.polymul(np.polyadd(self.gain_V_per_m * np.polymul(self.den, hd), np.polymul(self.f_num, hn)),
                          self.p_den)
        num = np.concatenate([np.zeros(len(char) - len(num)), num])
        impulse = np.zeros(20000)
        impulse[0] = 1.0
        from scipy import signal  # imported here: `cosim --help` and `cosim info` stay fast

        h = signal.lfilter(num, char, impulse)
        return float(abs(h[0])), float(math.sqrt(np.sum(h * h)))


def zoh_plant(axis: NominalAxis, sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold model of ``K lead / (s (J s + B))`` [m/V], descending powers of z."""
    return _zoh_plant(axis.J, axis.B, axis.K * axis.lead_m_per_rad, sample_time_s)


@functools.lru_cache(maxsize=4096)
def _zoh_plant(J: float, B: float, gain: float, sample_time_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The exact ZOH transform of ``gain / (s (J s + B))``, in closed form (no scipy: a run checks its loop).

    With ``x = B T / J`` and ``p = exp(-x)``: ``num = gain J / B^2 [f1(x), f2(x)]``, ``den = [1, -(1 + p), p]``,
    ``f1 = x - 1 + p`` and ``f2 = 1 - (1 + x) p``; both are summed as series for small ``x`` (and B = 0).
    """
    x = B * sample_time_s / J
    p = math.exp(-x)
    if x < 0.05:  # f1 / x^2 = sum (-x)^(n-2) / n!, f2 / x^2 = sum (n - 1) (-x)^(n-2) / n!, n >= 2
        f1 = f2 = 0.0
        for n in range(2, 20):
            term = x ** (n - 2) / math.factorial(n) * (-1.0) ** n
            f1 += term
            f2 += (n - 1) * term
        scale = gain * sample_time_s ** 2 / J  # gain J / B^2 * x^2
    else:
        f1, f2 = x - 1.0 + p, 1.0 - (1.0 + x) * p
        scale = gain * J / (B * B)
    return np.array([scale * f1, scale * f2]), np.array([1.0, -(1.0 + p), p])


def discrete_loop(controller: Any, axis_name: str, plant_axis: NominalAxis, *, across_path: bool = False,
                  screw: TwoMassAxis | None = None) -> DiscreteLoop:
    """The loop of ``axis_name`` of ``controller`` (a preset, with ``axis_loop``) around ``plant_axis``.

    With ``screw`` the plant is the two-mass axis (table measured at the table, motor encoder at the
    motor); without, rigid.
    """
    if not hasattr(controller, "axis_loop"):
        raise ConfigError(f"cosim analyze needs a preset controller (p, ccc, ccc_dob, 2dof); "
                          f"{type(controller).__name__} does not describe its linear loop (axis_loop)")
    loop = controller.axis_loop(axis_name)
    gain = loop.kp_V_per_m + (loop.gp_V_per_m if across_path else 0.0)
    if screw is None:
        p_num, p_den = zoh_plant(plant_axis, controller.sample_time_s)
        pm_num = None
    else:
        p_num, pm_num, p_den = zoh_two_mass_plant(plant_axis, screw, controller.sample_time_s)
    h_num = h_den = None
    if loop.den is None:
        f_num, q_num, den = np.zeros(1), np.zeros(1), np.ones(1)
    else:
        f_num, q_num, den = (np.asarray(a, float) for a in (loop.y_num, loop.u_num, loop.den))
        if loop.observer_sensor == "motor":
            alpha = float(getattr(loop, "blend_alpha", 0.0))
            # backward-Euler low-pass b(+) = b + alpha (y_table - y_motor - b), applied after the update
            h_num, h_den = ((np.array([alpha, 0.0]), np.array([1.0, alpha - 1.0])) if alpha > 0.0 else
                            (np.zeros(1), np.ones(1)))
    return DiscreteLoop(gain, f_num, q_num, den, p_num, p_den, plant_axis.K, controller.sample_time_s,
                        pm_num, h_num, h_den)

"""The Umeno-Hori Q-filter of the disturbance observer (paper eq. 10-11) and its discretisation.

Eq. 10 of the paper::

    Q(s) = (1 + sum_{k=1}^{N-r} a_k (tau s)^k) / (1 + sum_{k=1}^{N} a_k (tau s)^k)

with ``r`` at least the relative degree of the nominal plant (2 for the XY table). The default
coefficients are binomial, ``a_k = C(N, k)``, which puts all N poles at ``-1/tau``; with
``N = 4, r = 2`` this is eq. 11 (binomial, not Butterworth as the paper says; docs/reference.md). The observer's two
filters ``Q·Pn^-1`` and ``Q`` share Q's denominator and are discretised with the bilinear (Tustin) map
by :func:`discretise_tustin` (why: ``docs/controllers.md``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Sequence

import numpy as np

from cosim.errors import ConfigError
from cosim.control.nominal import NominalAxis


def binomial_coefficients(order: int) -> tuple[float, ...]:
    """Coefficients ``a_1 .. a_N`` of the binomial Q (all poles at ``-1/tau``): ``a_k = C(N, k)``."""
    return tuple(float(math.comb(order, k)) for k in range(1, order + 1))


@dataclasses.dataclass(frozen=True)
class UmenoHoriQ:
    """The Q-filter of eq. 10.

    Attributes
    ----------
    order : int
        N, the order of the denominator.
    relative_degree : int
        r, the relative degree of Q (N - degree of the numerator); at least 2 for the XY table.
    tau_s : float
        Time constant [s]; with binomial coefficients every pole is at ``-1/tau_s``.
    coefficients : tuple of float
        ``a_1 .. a_N``; binomial when not given.
    """

    order: int = 4
    relative_degree: int = 2
    tau_s: float = 0.004
    coefficients: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if isinstance(self.order, bool) or not isinstance(self.order, (int, np.integer)) or self.order < 1:
            raise ConfigError(f"Q-filter order N must be a positive integer, got {self.order!r}")
        r = self.relative_degree
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or not 1 <= r <= self.order:
            raise ConfigError(f"Q-filter relative degree r must be an integer from 1 to N={self.order}, got {r!r}")
        if not (isinstance(self.tau_s, (int, float)) and math.isfinite(self.tau_s) and self.tau_s > 0.0):
            raise ConfigError(f"Q-filter time constant tau must be a positive number of seconds, got {self.tau_s!r}")
        if self.coefficients is None:
            object.__setattr__(self, "coefficients", binomial_coefficients(self.order))
        else:
            coeffs = tuple(float(a) for a in self.coefficients)
            if len(coeffs) != self.order:
                raise ConfigError(f"Q-filter needs N={self.order} coefficients a_1..a_N, got {len(coeffs)}")
            if not all(math.isfinite(a) for a in coeffs) or coeffs[-1] <= 0.0:
                raise ConfigError(f"Q-filter coefficients must be finite with a_N > 0, got {coeffs}")
            object.__setattr__(self, "coefficients", coeffs)
            if np.any(np.real(np.roots(self.transfer_function()[1])) >= 0.0):
                raise ConfigError(f"Q-filter coefficients {coeffs} give an unstable denominator; "
                                  "use coefficients of a Hurwitz polynomial (e.g. the binomial default)")

    def transfer_function(self) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) of Q(s), highest power of s first."""
        a = (1.0,) + tuple(self.coefficients)
        tau = float(self.tau_s)
        n_num = self.order - self.relative_degree
        den = np.array([a[k] * tau ** k for k in range(self.order, -1, -1)])
        num = np.array([a[k] * tau ** k for k in range(n_num, -1, -1)])
        return num, den

    def frequency_response(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """Q(j omega) of the continuous filter."""
        num, den = self.transfer_function()
        s = 1j * np.asarray(omega_rad_s, dtype=float)
        return np.polyval(num, s) / np.polyval(den, s)

    def times_inverse_plant(self, axis: NominalAxis) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) of Q(s)·Pn(s)^-1 from table position [m] to command [V].

        ``Pn^-1 = s (J s + B) / (K lead)``; proper because r >= 2.
        """
        if self.relative_degree < 2:
            raise ConfigError("Q·Pn^-1 needs r >= 2 (the relative degree of the XY-table model); "
                              f"got r={self.relative_degree}")
        num, den = self.transfer_function()
        inv_plant = np.array([axis.J, axis.B, 0.0]) / (axis.K * axis.lead_m_per_rad)
        return np.polymul(num, inv_plant), den

    def bandwidth_rad_s(self) -> float:
        """Frequency where |Q| falls to 1/sqrt(2) (-3 dB) [rad/s]."""
        w = np.logspace(-3, 3, 4001) / self.tau_s
        mag = np.abs(self.frequency_response(w))
        below = np.nonzero(mag < 1.0 / math.sqrt(2.0))[0]
        return float(w[below[0]]) if below.size else float(w[-1])


def discretise_tustin(num: Sequence[float], den: Sequence[float], sample_time_s: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear (Tustin) discretisation of a proper continuous transfer function (memoised).

    Computed in closed form, ``s = (2/T) (z - 1)/(z + 1)`` substituted into numerator and
    denominator, in the normalised variable ``s / w0`` with ``w0`` the geometric mean of the pole
    magnitudes (``1/tau`` for Q), which keeps the coefficients of similar size for any order and tau.

    Returns
    -------
    (num_z, den_z) : ndarray
        Coefficients in powers of ``z^-1`` (``den_z[0] == 1``), both of length ``len(den)``.
    """
    num_z, den_z = _discretise_tustin(tuple(map(float, num)), tuple(map(float, den)), float(sample_time_s))
    return num_z.copy(), den_z.copy()


@functools.lru_cache(maxsize=1024)
def _discretise_tustin(num: tuple[float, ...], den: tuple[float, ...], sample_time_s: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    # The bilinear map in closed form (no scipy on the start-up path of a run): with
    # s/w0 = c (z - 1)/(z + 1), c = 2 / (w0 T), a polynomial sum_k p_k (s/w0)^k of degree <= N becomes,
    # times ((z + 1)/z)^N, sum_k p_k c^k (1 - z^-1)^k (1 + z^-1)^(N - k) in powers of z^-1.
    num = np.trim_zeros(np.asarray(num, float), "f")
    den = np.trim_zeros(np.asarray(den, float), "f")
    if len(num) > len(den):
        raise ValueError("transfer function must be proper")
    order = len(den) - 1
    w0 = abs(den[-1] / den[0]) ** (1.0 / order) if order and den[-1] != 0.0 else 1.0
    # ascending powers of s/w0: the coefficient of s^k times w0^k
    den_n = den[::-1] * w0 ** np.arange(order + 1)
    num_n = num[::-1] * w0 ** np.arange(len(num))
    c = 2.0 / (w0 * sample_time_s)
    with np.errstate(all="ignore"):
        num_z = _bilinear_terms(num_n, order, c)
        den_z = _bilinear_terms(den_n, order, c)
        num_z, den_z = num_z / den_z[0], den_z / den_z[0]
    if not (np.all(np.isfinite(num_z)) and np.all(np.isfinite(den_z))):
        raise ValueError(f"the discrete filter's coefficients overflow at a sample time of {sample_time_s:g} s "
                         f"(corner frequency {w0:.3g} rad/s): the model's numbers or the sample time are out of any "
                         "physical range")
    return num_z, den_z


def _bilinear_terms(ascending: np.ndarray, order: int, c: float) -> np.ndarray:
    """Coefficients in powers of ``z^-1`` of ``sum_k p_k c^k (1 - z^-1)^k (1 + z^-1)^(order - k)``."""
    poly = np.polynomial.polynomial
    out = np.zeros(order + 1)
    for k, p in enumerate(ascending):
        if p != 0.0:
            term = poly.polymul(poly.polypow([1.0, -1.0], k), poly.polypow([1.0, 1.0], order - k))
            out[:len(term)] += p * c ** k * term
    return out


def discrete_frequency_response(num_z: Sequence[float], den_z: Sequence[float], omega_rad_s: np.ndarray,
                                sample_time_s: float) -> np.ndarray:
    """H(e^{j omega T}) of a filter given in powers of ``z^-1``."""
    z_inv = np.exp(-1j * np.asarray(omega_rad_s, float) * sample_time_s)
    poly = np.polynomial.polynomial
    return poly.polyval(z_inv, np.asarray(num_z, float)) / poly.polyval(z_inv, np.asarray(den_z, float))

"""Building blocks of the preset controllers: parameter checks and the per-axis observer filter.

Everything that runs per sample is plain float arithmetic on Python scalars; numpy and scipy are
used only when a controller is built.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence

import numpy as np

from cosim import values
from cosim.errors import ConfigError
from cosim.control.mechanics import AxisMechanics, table_key
from cosim.control.nominal import NominalAxis
from cosim.control.qfilter import UmenoHoriQ, discretise_tustin


def as_float(name: str, value: Any, *, minimum: float | None = None, positive: bool = False) -> float:
    """A finite float parameter (strings from ``--param`` accepted), checked against its range."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"controller parameter {name} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ConfigError(f"controller parameter {name} must be finite, got {value!r}")
    if positive and not number > 0.0:
        raise ConfigError(f"controller parameter {name} must be > 0, got {value!r}")
    if minimum is not None and number < minimum:
        raise ConfigError(f"controller parameter {name} must be >= {minimum}, got {value!r}")
    return number


def as_int(name: str, value: Any, *, minimum: int) -> int:
    """An integer parameter >= ``minimum`` (``"4"`` and ``4.0`` accepted)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"controller parameter {name} must be an integer, got {value!r}") from None
    if not (math.isfinite(number) and number == int(number) and int(number) >= minimum):
        raise ConfigError(f"controller parameter {name} must be an integer >= {minimum}, got {value!r}")
    return int(number)


def as_choice(name: str, value: Any, choices: Sequence[str]) -> str:
    """One of a fixed set of strings."""
    if value not in choices:
        raise ConfigError(f"controller parameter {name} must be one of {', '.join(choices)}, got {value!r}")
    return str(value)


def as_bool(name: str, value: Any) -> bool:
    """A Boolean (``true/false/1/0/yes/no`` strings accepted)."""
    try:
        return values.as_bool(value)
    except ValueError:
        raise ConfigError(f"controller parameter {name} must be true or false, got {value!r}") from None


def as_switch(name: str, value: Any) -> bool | str:
    """A switch that is true, false or ``"auto"`` (on where the numbers it needs are known)."""
    if value is None or (isinstance(value, str) and value.strip().lower() == "auto"):
        return "auto"
    try:
        return values.as_bool(value)
    except ValueError:
        raise ConfigError(f"controller parameter {name} must be true, false or auto, got {value!r}") from None


def as_coefficients(name: str, value: Any) -> tuple[float, ...] | None:
    """Q-filter coefficients ``a_1..a_N`` as a sequence or a comma-separated string; None = binomial."""
    if value is None or (isinstance(value, str) and value.strip().lower() in ("", "binomial", "none")):
        return None
    items = value.split(",") if isinstance(value, str) else list(value)
    return tuple(as_float(f"{name}[{i}]", item) for i, item in enumerate(items))


def position_gain_V_per_m(axis: NominalAxis, bandwidth_rad_s: float) -> float:
    """Proportional position gain [V/m] that puts the nominal loop's natural frequency at ``bandwidth_rad_s``.

    The loop ``Kp · Pn(s)``, ``Pn = K lead / (s (J s + B))``, closes to
    ``s^2 + (B/J) s + Kp K lead / J``, so ``Kp = omega_n^2 J / (K lead)``; its damping
    ``zeta = (B/J) / (2 omega_n)`` and velocity constant ``Kv = Kp K lead / B`` follow from the axis.
    """
    return bandwidth_rad_s ** 2 / axis.gain_m_per_Vs2


class DobAxis:
    """Position-loop disturbance observer of one axis, ``d_hat = Q·Pn^-1·y - Q·u``.

    Both filters are Tustin discretisations (see :mod:`cosim.control.qfilter`) with the same denominator,
    so they run as one two-input filter in transposed direct form II (N states)::

        d_hat   = f0 y - q0 u + s1
        s_i(+)  = f_i y - q_i u - a_i d_hat + s_{i+1}     (i = 1..N, s_{N+1} = 0)

    ``y`` enters relative to the first measurement: ``Q·Pn^-1`` has a zero at z = 1, so this is
    exactly the filter having rested at that position, and it keeps the numbers small.

    With ``delay_steps = d`` the command input is delayed by d samples, ``d_hat = Q·Pn^-1·y - Q·z^-d·u``: the
    nominal model is then ``Pn z^-d``, a plant whose command acts d samples late (a dead time of the drive),
    and the observer no longer reads that lag as a disturbance (a Smith-predictor-like structure).

    ``u`` is the command actually applied, after the limit, so the estimate never winds up.
    Tustin gives ``Q`` a direct feedthrough ``q0`` (< 1), so ``d_hat`` and ``u = sat(u_c - d_hat)``
    depend on each other within the sample; :attr:`step` solves that small equation exactly,
    saturated or not.

    Attributes
    ----------
    step : callable
        ``step(y_m, u_c_V, u_max_V, u_known_V=0) -> (d_hat_V, u_V)``: one sample from the measured
        position [m] and the command before the observer [V]; returns the estimate [V] and the
        command applied, ``sat(u_c - d_hat + u_known)`` [V]. ``u_known`` compensates a modelled
        disturbance (the friction feedforward): it is applied but left out of the observer's
        command input, so ``d_hat`` estimates only what the model leaves (``Q·Pn^-1·y -
        Q·(u - u_known)``) and the two do not count the same disturbance twice. A closure over
        float locals (the fastest form in Python); :meth:`reset` replaces it.
    y_num, u_num, den : ndarray
        The discrete filters ``Q·Pn^-1`` and ``Q·z^-d`` in powers of ``z^-1``, padded to one length.
    delay_steps : int
        The command input's delay d [samples].
    """

    def __init__(self, q_filter: UmenoHoriQ, axis: NominalAxis, sample_time_s: float, delay_steps: int = 0) -> None:
        y_num, den_y = discretise_tustin(*q_filter.times_inverse_plant(axis), sample_time_s)
        u_num, den_u = discretise_tustin(*q_filter.transfer_function(), sample_time_s)
        if not np.allclose(den_y, den_u, rtol=1e-12, atol=1e-15):
            raise AssertionError("Q and Q·Pn^-1 must share the denominator")
        self.delay_steps = int(delay_steps)
        if self.delay_steps:
            pad = np.zeros(self.delay_steps)
            y_num, u_num, den_u = (np.concatenate([y_num, pad]), np.concatenate([pad, u_num]),
                                   np.concatenate([den_u, pad]))
        self.y_num, self.u_num, self.den = y_num, u_num, den_u
        self.order = len(den_u) - 1
        self.reset()

    def reset(self) -> None:
        """Back to rest, as after construction."""
        f = tuple(float(c) for c in self.y_num)
        q = tuple(float(c) for c in self.u_num)
        a = tuple(float(c) for c in self.den)
        self.step = _dob_step_order4(f, q, a) if self.order == 4 else _dob_step_any_order(f, q, a)


def _dob_step_order4(f: tuple[float, ...], q: tuple[float, ...], a: tuple[float, ...]):
    """The observer step for N = 4 (eq. 11), unrolled."""
    f0, f1, f2, f3, f4 = f
    q0, q1, q2, q3, q4 = q
    a1, a2, a3, a4 = a[1:]
    gain = 1.0 / (1.0 - q0)
    s1 = s2 = s3 = s4 = 0.0
    origin = math.nan

    def step(y_m: float, u_c: float, u_max: float, u_known: float = 0.0) -> tuple[float, float]:
        nonlocal s1, s2, s3, s4, origin
        if origin != origin:  # first sample
            origin = y_m
        y = y_m - origin
        base = f0 * y + s1
        d_hat = (base - q0 * u_c) * gain
        v = u_c - d_hat  # the command the nominal model accounts for
        u = v + u_known
        if u > u_max or u < -u_max:
            u = u_max if u > 0.0 else -u_max
            v = u - u_known
            d_hat = base - q0 * v
        s1 = f1 * y - q1 * v - a1 * d_hat + s2
        s2 = f2 * y - q2 * v - a2 * d_hat + s3
        s3 = f3 * y - q3 * v - a3 * d_hat + s4
        s4 = f4 * y - q4 * v - a4 * d_hat
        return d_hat, u

    return step


def _dob_step_any_order(f: tuple[float, ...], q: tuple[float, ...], a: tuple[float, ...]):
    """The observer step for any N (a loop over the states)."""
    order = len(a) - 1
    gain = 1.0 / (1.0 - q[0])
    s = [0.0] * (order + 1)  # s_1..s_N and a constant 0 for s_{N+1}
    origin = math.nan

    def step(y_m: float, u_c: float, u_max: float, u_known: float = 0.0) -> tuple[float, float]:
        nonlocal origin
        if origin != origin:
            origin = y_m
        y = y_m - origin
        base = f[0] * y + s[0]
        d_hat = (base - q[0] * u_c) * gain
        v = u_c - d_hat
        u = v + u_known
        if u > u_max or u < -u_max:
            u = u_max if u > 0.0 else -u_max
            v = u - u_known
            d_hat = base - q[0] * v
        for i in range(order):
            s[i] = f[i + 1] * y - q[i + 1] * v - a[i + 1] * d_hat + s[i + 1]
        return d_hat, u

    return step


def friction_feedforward(coulomb_N: float, static_N: float, stribeck_m_s: float | None, presliding_m: float,
                         viscous_N_s_m: float = 0.0):
    """Nominal friction force of one table along its reference, a LuGre model without its damping.

    The bristle state follows the steady-state LuGre law in terms of travel,
    ``dz/ds = 1 - sign(v) z / z_ss(v)`` with ``z_ss = g(v) / sigma0``,
    ``g(v) = F_c + (F_s - F_c) / (1 + (v / v_s)^2)`` and ``sigma0 = F_c / presliding``, so the force
    ``F = sigma0 z`` builds up over a pre-sliding travel of about ``g / sigma0`` after each
    reversal instead of jumping (Canudas de Wit et al., IEEE TAC 40(3), 1995). For a travel
    ``ds`` in one direction at a constant ``g`` the law integrates exactly::

        z(+) = z_ss + (z - z_ss) exp(-abs(ds) / (g / sigma0)),   z_ss = sign(ds) g / sigma0

    which is what each sample applies (no step-size limit). A viscous term ``c v`` is added.

    Parameters
    ----------
    coulomb_N, static_N : float
        Coulomb and static (breakaway) friction force [N].
    stribeck_m_s : float or None
        Stribeck velocity [m/s]; None when ``static_N == coulomb_N`` (no Stribeck peak).
    presliding_m : float
        Pre-sliding travel ``F_c / sigma0`` [m]; 0: the force reverses at once with the travel.
    viscous_N_s_m : float
        Viscous friction [N s/m] beyond the nominal model's B.

    Returns
    -------
    callable
        ``step(s_ref_m, v_ref_m_s) -> force_N``: the friction force [N] opposing the reference
        motion, positive while the reference moves in +s. The first call sets the origin.
    """
    excess = static_N - coulomb_N if stribeck_m_s else 0.0
    inv_vs2 = 1.0 / (stribeck_m_s * stribeck_m_s) if stribeck_m_s else 0.0
    sigma0 = coulomb_N / presliding_m if presliding_m > 0.0 and coulomb_N > 0.0 else math.inf
    z = 0.0  # the bristle force sigma0 z [N] (kept as a force so that sigma0 may be infinite)
    previous = math.nan

    def step(s_ref_m: float, v_ref_m_s: float) -> float:
        nonlocal z, previous
        if previous != previous:  # first sample: at rest, bristles unloaded
            previous = s_ref_m
        ds = s_ref_m - previous
        previous = s_ref_m
        if ds != 0.0:
            g = coulomb_N + excess / (1.0 + v_ref_m_s * v_ref_m_s * inv_vs2)
            target = g if ds > 0.0 else -g
            if g > 0.0 and sigma0 != math.inf:
                z = target + (z - target) * math.exp(-(ds if ds > 0.0 else -ds) * sigma0 / g)
            else:
                z = target
        return z + viscous_N_s_m * v_ref_m_s

    return step


@dataclasses.dataclass(frozen=True)
class AxisCompensation:
    """The friction and compliance compensation of one axis, as planned from what is known of its mechanics.

    Attributes
    ----------
    axis : str
        "x" or "y".
    friction_on, compliance_on : bool
        Whether each term runs.
    coulomb_N, static_N : float
        Friction forces the feedforward uses [N].
    stribeck_m_s : float or None
        Stribeck velocity [m/s] (None: no Stribeck peak modelled).
    presliding_m, viscous_N_s_m : float
        Pre-sliding travel [m] (0: a sharp reversal) and viscous friction [N s/m].
    mass_kg, stiffness_N_m, backlash_m, backlash_force_N : float
        Moving mass, screw stiffness, backlash and the backlash turn-over force of the deflection model.
    notes : tuple of str
        Why a term is off or what it leaves out.
    """

    axis: str
    friction_on: bool = False
    compliance_on: bool = False
    coulomb_N: float = 0.0
    static_N: float = 0.0
    stribeck_m_s: float | None = None
    presliding_m: float = 0.0
    viscous_N_s_m: float = 0.0
    mass_kg: float = 0.0
    stiffness_N_m: float = math.inf
    backlash_m: float = 0.0
    backlash_force_N: float = 1.0
    notes: tuple[str, ...] = ()

    def friction_model(self) -> Callable[[float, float], float]:
        """A fresh :func:`friction_feedforward` for this axis (zero force when the term is off)."""
        if not self.friction_on:
            return lambda s_m, v_m_s: 0.0
        return friction_feedforward(self.coulomb_N, self.static_N, self.stribeck_m_s, self.presliding_m,
                                    self.viscous_N_s_m)

    def deflection_m(self, accel_m_s2: float, friction_N: float) -> float:
        """Screw deflection plus backlash [m] that moves the table at ``accel_m_s2`` against ``friction_N``."""
        if not self.compliance_on:
            return 0.0
        force = self.mass_kg * accel_m_s2 + friction_N
        return (force / self.stiffness_N_m
                + 0.5 * self.backlash_m * force / math.sqrt(force * force + self.backlash_force_N ** 2))

    def describe(self) -> dict[str, Any]:
        """What ``summary.json`` records: each term on or off, with its numbers."""
        friction: dict[str, Any] = {"on": self.friction_on}
        if self.friction_on:
            friction.update(coulomb_friction_N=self.coulomb_N, static_friction_N=self.static_N,
                            stribeck_velocity_m_s=self.stribeck_m_s, presliding_travel_m=self.presliding_m,
                            viscous_friction_N_s_m=self.viscous_N_s_m)
        compliance: dict[str, Any] = {"on": self.compliance_on}
        if self.compliance_on:
            compliance.update(moving_mass_kg=self.mass_kg, screw_stiffness_N_m=self.stiffness_N_m,
                              backlash_m=self.backlash_m, backlash_force_N=self.backlash_force_N)
        return {"friction_ff": friction, "compliance_ff": compliance, "notes": list(self.notes)}


def plan_compensation(axis: str, known: AxisMechanics, friction_ff: bool | str, compliance_ff: bool | str,
                      backlash_force_N: float) -> AxisCompensation:
    """Which compensation terms of one axis can run with what is known, and with which numbers.

    Parameters
    ----------
    axis : str
        "x" or "y" (for the messages).
    known : AxisMechanics
        What the plant knowledge states (``None`` = unknown).
    friction_ff, compliance_ff : bool or "auto"
        The switches: "auto" runs a term where its numbers are known, true requires them, false is off.
    backlash_force_N : float
        Turn-over force of the backlash model [N].

    Raises
    ------
    ConfigError
        A switch is true but the numbers its term needs are unknown.
    """
    notes: list[str] = []
    kwargs: dict[str, Any] = {}
    c, s, v = known.coulomb_friction, known.static_friction, known.viscous_friction
    stated = c is not None or s is not None or v is not None
    if friction_ff is True and not stated:
        raise ConfigError(f"friction_ff=true needs the {axis} axis's friction: state {table_key('coulomb_friction', axis)} "
                          f"(or {table_key('static_friction', axis)}, {table_key('viscous_friction', axis)}) in the "
                          "plant file's [mechanics], with --nominal, or as a controller parameter")
    coulomb = c if c is not None else (s or 0.0)
    static = s if s is not None else coulomb
    viscous = v or 0.0
    if friction_ff is False:
        notes.append("friction_ff off (switched off)")
    elif not stated:
        notes.append(f"friction_ff off: {table_key('coulomb_friction', axis)} unknown")
    elif coulomb == 0.0 and static == 0.0 and viscous == 0.0:
        notes.append("friction_ff off: the plant knowledge states no friction")
    else:
        stribeck = known.stribeck_velocity
        if static > coulomb and stribeck is None:
            notes.append(f"static friction left out: {table_key('stribeck_velocity', axis)} unknown")
            static = coulomb
        if known.presliding_travel is None and coulomb > 0.0:
            notes.append(f"{table_key('presliding_travel', axis)} unknown: the friction feedforward reverses at once")
        kwargs.update(friction_on=True, coulomb_N=coulomb, static_N=static,
                      stribeck_m_s=stribeck if static > coulomb else None,
                      presliding_m=known.presliding_travel or 0.0, viscous_N_s_m=viscous)
    m, k = known.moving_mass, known.screw_stiffness
    if compliance_ff is True and (m is None or k is None):
        raise ConfigError(f"compliance_ff=true needs the {axis} axis's {table_key('moving_mass', axis)} and "
                          f"{table_key('screw_stiffness', axis)}: state them in the plant file's [mechanics], with "
                          "--nominal, or as controller parameters")
    if compliance_ff is False:
        notes.append("compliance_ff off (switched off)")
    elif m is None or k is None:
        missing = [table_key(f, axis) for f, value in (("moving_mass", m), ("screw_stiffness", k)) if value is None]
        notes.append(f"compliance_ff off: {' and '.join(missing)} unknown")
    else:
        kwargs.update(compliance_on=True, mass_kg=m, stiffness_N_m=k, backlash_m=known.backlash or 0.0)
    return AxisCompensation(axis=axis, backlash_force_N=backlash_force_N, notes=tuple(notes), **kwargs)


def deflection_feedforward(term: AxisCompensation, sample_time_s: float, accel_gain: float, velocity_gain: float):
    """The modelled screw deflection of one axis and the command that moves the motor through it.

    The motor must lead the table by the deflection ``delta`` that transmits ``m a + F``, so its reference
    is the table's plus ``delta``; the command for that extra motion is ``Pn^-1`` of ``delta``,
    ``accel_gain · delta'' + velocity_gain · delta'``, from central differences over the previous, the
    present and the next sample (the next from the reference extrapolated one sample with its velocity,
    acceleration and last change of acceleration, and a second friction model run one sample ahead).

    Parameters
    ----------
    term : AxisCompensation
        The axis's planned compensation (nothing is fed forward when its compliance term is off).
    sample_time_s : float
        Sample time [s].
    accel_gain, velocity_gain : float
        ``Pn^-1`` gains [V s^2/m] and [V s/m].

    Returns
    -------
    callable
        ``step(s_ref_m, v_ref_m_s, a_ref_m_s2, friction_N) -> (delta_m, u_V)``: the deflection now and the
        command [V] for its motion; ``friction_N`` is the friction model's force now.
    """
    if not term.compliance_on:
        return lambda s, v, a, f: (0.0, 0.0)
    ahead = term.friction_model()
    T = sample_time_s
    half_T2 = 0.5 * T * T
    inv_T2 = 1.0 / (T * T)
    inv_2T = 0.5 / T
    deflection = term.deflection_m
    previous = a_previous = math.nan

    def step(s_ref_m: float, v_ref_m_s: float, a_ref_m_s2: float, friction_N: float) -> tuple[float, float]:
        nonlocal previous, a_previous
        now = deflection(a_ref_m_s2, friction_N)
        if previous != previous:  # first sample: at rest, no history
            previous, a_previous = now, a_ref_m_s2
            ahead(s_ref_m, v_ref_m_s)
        a_next = 2.0 * a_ref_m_s2 - a_previous  # the acceleration extrapolated with its last change
        following = deflection(a_next, ahead(s_ref_m + v_ref_m_s * T + a_ref_m_s2 * half_T2,
                                             v_ref_m_s + a_ref_m_s2 * T))
        u = accel_gain * (following - 2.0 * now + previous) * inv_T2 + velocity_gain * (following - previous) * inv_2T
        previous, a_previous = now, a_ref_m_s2
        return now, u

    return step

"""From the records of :mod:`cosim.identification.experiments` to numbers with uncertainties.

* Friction: the mean command of each settled jog window, less the inertia of the measured mass and any spring to
  ground, is the force that keeps the axis sliding at that velocity;
  ``F(v) = F_0 + sign(v) (F_c + (F_s - F_c) / (1 + (v/v_s)^2)) + b v`` is fitted to the points (weighted least
  squares). ``b`` is the viscous friction, which the nominal model carries as ``B = b lead^2``.
* Frequency response: the multisine periods give, at every excited line, the response of the table position
  and of the motor angle (times the lead) to the command, averaged over the periods; their scatter is the
  uncertainty of each line. Candidate structures (rigid, rigid with a spring to ground, two-mass; each with and
  without a dead time), zero-order-hold discretised, are fitted to the lines in log-magnitude and phase, and the
  Bayesian information criterion chooses among those whose extra terms are resolved.
* Backlash: the motor's lead over the table in the jogs of both directions, less the screw's deflection.
* Uncertainties are one standard deviation: the fits' covariance (the Jacobian's, scaled by the residuals),
  propagated to derived numbers linearly. :mod:`cosim.identification.gates` decides which estimates are written.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import numpy as np

from cosim.identification.experiments import AxisRecord


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A measured number and its uncertainty (one standard deviation), in ``unit``."""

    value: float
    std: float
    unit: str

    def to_dict(self) -> dict[str, Any]:
        return {"value": self.value, "std": self.std, "unit": self.unit}

    @property
    def relative_std(self) -> float:
        return abs(self.std / self.value) if self.value else math.inf


def _covariance(jacobian: np.ndarray, residuals: np.ndarray) -> np.ndarray:
    """Parameter covariance of a least-squares fit, scaled by the residual variance (at least 1)."""
    n, p = jacobian.shape
    dof = max(n - p, 1)
    scale = max(float(residuals @ residuals) / dof, 1e-30)
    jtj = jacobian.T @ jacobian
    return np.linalg.pinv(jtj) * scale


def _propagate(function: Callable[[np.ndarray], np.ndarray], params: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Standard deviations of ``function(params)`` (a vector) by linearisation."""
    base = np.atleast_1d(function(params))
    grad = np.zeros((len(base), len(params)))
    for i in range(len(params)):
        step = 1e-6 * max(abs(params[i]), 1e-12)
        shifted = params.copy()
        shifted[i] += step
        grad[:, i] = (np.atleast_1d(function(shifted)) - base) / step
    return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", grad, cov, grad), 0.0))


# -- friction ---------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class FrictionPoints:
    """The settled jog windows: velocity [m/s], force [N] (command times force constant) and its uncertainty."""

    velocity_m_s: np.ndarray
    force_N: np.ndarray
    force_std_N: np.ndarray


def friction_points(record: AxisRecord, force_per_volt_N: float, mass_kg: float = 0.0,
                    ground_stiffness_N_m: float = 0.0) -> FrictionPoints:
    """Mean force and velocity of every jog window of ``record``.

    A quadratic fit of the position over the window gives the velocity at its centre and the mean
    acceleration; ``mass_kg`` times that acceleration (a loop still settling) and ``ground_stiffness_N_m``
    times the travel from the start position (a spring to the frame) are taken off the force, so that what
    remains is friction.
    """
    u = record.column("u")
    position = record.column("position")
    t = record.data["time"]
    x_start = float(position[0])
    velocities, forces, stds = [], [], []
    for window in record.profile.windows:
        if window.kind != "jog":
            continue
        sl = record.indices(window)
        ui, xi, ti = u[sl], position[sl], t[sl]
        if len(ui) < 10:
            continue
        centre = 0.5 * (ti[0] + ti[-1])
        accel2, slope, _ = np.polyfit(ti - centre, xi, 2)
        # the command of step n acts from t_n to t_n+1: the spring sees the position half a step on
        spring = ground_stiffness_N_m * (xi + 0.5 * slope * record.step_s - x_start)
        force = force_per_volt_N * ui - spring - mass_kg * 2.0 * accel2
        blocks = np.array_split(force, 5)
        means = np.array([b.mean() for b in blocks])
        velocities.append(slope)
        forces.append(float(force.mean()))
        stds.append(means.std(ddof=1) / math.sqrt(len(blocks)))
    return FrictionPoints(np.array(velocities), np.array(forces), np.array(stds))


@dataclasses.dataclass
class FrictionFit:
    """The fitted friction curve; ``static`` and ``stribeck_velocity`` are ``None`` where the jogs do not resolve
    them."""

    coulomb: Estimate
    viscous: Estimate
    offset: Estimate
    static: Estimate | None
    stribeck_velocity: Estimate | None
    points: FrictionPoints
    rms_residual_N: float

    def force_N(self, velocity_m_s: np.ndarray) -> np.ndarray:
        v = np.asarray(velocity_m_s, dtype=float)
        shape = self.coulomb.value
        if self.static is not None and self.stribeck_velocity is not None:
            shape = shape + (self.static.value - self.coulomb.value) / (1 + (v / self.stribeck_velocity.value) ** 2)
        return self.offset.value + np.sign(v) * shape + self.viscous.value * v


def fit_friction(points: FrictionPoints) -> FrictionFit:
    """Fit Coulomb, viscous, a constant offset and, where the low speeds show it, a Stribeck rise.

    The Stribeck terms are kept when the rise above Coulomb friction is at least three times its uncertainty
    and the Stribeck velocity lies within the measured speeds; otherwise the curve without them is fitted.
    """
    from scipy.optimize import least_squares

    v, f = points.velocity_m_s, points.force_N
    if len(v) < 3:
        raise ValueError("fewer than three settled jogs: no friction estimate; give a longer --travel")
    floor = 1e-3 * max(float(np.max(np.abs(f))), 1e-9)
    sigma = np.maximum(points.force_std_N, floor)
    speed = np.abs(v)
    scale_v = float(np.median(speed))

    def simple(q):
        return (q[0] + np.sign(v) * q[1] + q[2] * v - f) / sigma

    a = np.column_stack([np.ones_like(v), np.sign(v), v])
    q0 = np.linalg.lstsq(a / sigma[:, None], f / sigma, rcond=None)[0]
    simple_fit = least_squares(simple, q0)

    def full(q):
        fc, ds, log_vs = q[1], q[3], q[4]
        return (q[0] + np.sign(v) * (fc + ds / (1 + (speed / math.exp(min(max(log_vs, -150.0), 150.0))) ** 2))
                + q[2] * v - f) / sigma

    best = None
    for vs0 in np.geomspace(max(speed.min(), 1e-9), speed.max(), 6):
        low = speed < vs0
        rise = float(np.mean(np.abs(f[low]) - np.abs(q0[1]))) if low.any() else 0.1 * abs(q0[1])
        start = np.array([q0[0], q0[1], q0[2], rise, math.log(vs0)])
        trial = least_squares(full, start, x_scale=np.array([abs(q0[1]) + floor, abs(q0[1]) + floor,
                                                             abs(q0[2]) + floor / scale_v, abs(q0[1]) + floor, 1.0]))
        if best is None or trial.cost < best.cost:
            best = trial
    cov_full = _covariance(best.jac, best.fun)
    ds, log_vs = best.x[3], best.x[4]
    ds_std = math.sqrt(cov_full[3, 3])
    vs = math.exp(min(max(log_vs, -150.0), 150.0))
    vs_rel = math.sqrt(cov_full[4, 4])
    resolved = (ds > 3 * ds_std and vs_rel < 0.5 and 0.3 * speed.min() <= vs <= speed.max()
                and best.cost < 0.5 * simple_fit.cost)
    if resolved:
        q, cov, res = best.x, cov_full, best.fun
        std = np.sqrt(np.diag(cov))
        static_std = _propagate(lambda p: np.array([p[1] + p[3]]), q, cov)[0]
        static = Estimate(float(q[1] + q[3]), float(static_std), "N")
        stribeck = Estimate(vs, vs * vs_rel, "m/s")
    else:
        q, res = simple_fit.x, simple_fit.fun
        cov = _covariance(simple_fit.jac, res)
        std = np.sqrt(np.diag(cov))
        static = stribeck = None
    fitted = FrictionFit(coulomb=Estimate(float(q[1]), float(std[1]), "N"),
                         viscous=Estimate(float(q[2]), float(std[2]), "N s/m"),
                         offset=Estimate(float(q[0]), float(std[0]), "N"), static=static,
                         stribeck_velocity=stribeck, points=points, rms_residual_N=0.0)
    fitted.rms_residual_N = float(np.sqrt(np.mean((fitted.force_N(v) - f) ** 2)))
    return fitted


def fit_presliding(record: AxisRecord, friction: FrictionFit, force_per_volt_N: float, J: float,
                   lead_m_per_rad: float) -> tuple[Estimate | None, list[tuple[np.ndarray, np.ndarray]]]:
    """Pre-sliding travel ``F_c / sigma0`` [m] from the slowest jogs' start after motion the other way.

    The friction force there, ``K u / lead - (J / lead^2) a - b v`` (command, inertia and viscous part removed),
    is fitted against the table's travel ``s`` since the reversal with ``F_end - (F_end - F_start) exp(-s / s_0)``,
    the steady-state bristle law of a LuGre model at that speed: ``s_0 = g(v) / sigma0``, so the pre-sliding travel
    is ``F_c s_0 / g(v)``. Returns the estimate (``None`` if the build-up is not resolved) and the (travel, force)
    curves used.
    """
    from scipy.optimize import least_squares

    slow = [w for w in record.profile.windows if w.kind == "reversal"]
    if not slow:
        return None, []
    slowest = min(abs(w.speed_m_s) for w in slow)
    position = record.column("position")
    motor = record.column("motor_angle")
    sensor = lead_m_per_rad * motor if motor is not None else position
    u = record.column("u")
    h = record.step_s
    mass = J / lead_m_per_rad ** 2
    ratios, curves = [], []
    for w in slow:
        if abs(w.speed_m_s) > 4.01 * slowest:
            continue
        sl = record.indices(w)
        start = max(sl.start - 2, 0)
        s_meas = sensor[start:sl.stop]
        kernel = np.ones(5) / 5
        smooth = np.convolve(s_meas, kernel, mode="same")
        accel = np.gradient(np.gradient(smooth, h), h)
        force = force_per_volt_N * u[start:sl.stop] - mass * accel - friction.viscous.value * w.speed_m_s
        travel = (position[start:sl.stop] - position[start]) * math.copysign(1.0, w.speed_m_s)
        keep = slice(6, len(force) - 6)
        travel, force = travel[keep], force[keep] * math.copysign(1.0, w.speed_m_s)
        if len(force) < 20:
            continue
        end = float(np.median(force[-max(5, len(force) // 5):]))
        span = float(travel.max())

        def residual(q):
            return q[1] - (q[1] - q[0]) * np.exp(-np.maximum(travel, 0.0) / math.exp(q[2])) - force

        fit = least_squares(residual, np.array([-end, end, math.log(max(span / 10, 1e-9))]))
        s0 = math.exp(fit.x[2])
        if not (0 < s0 < 0.5 * span) or not fit.x[0] < 0 < fit.x[1]:
            continue
        g = float(friction.force_N(np.array([abs(w.speed_m_s)]))[0] - friction.offset.value
                  - friction.viscous.value * abs(w.speed_m_s))
        ratios.append(s0 * friction.coulomb.value / g)
        curves.append((travel, force))
    if not ratios:
        return None, curves
    values = np.array(ratios)
    std = float(values.std(ddof=1) / math.sqrt(len(values))) if len(values) > 1 else float(values[0])
    return Estimate(float(np.median(values)), std, "m"), curves


# -- frequency response -----------------------------------------------------------------------------------------
@dataclasses.dataclass
class FrequencyResponse:
    """Measured response at the multisine's lines, from the command [V] to a position [m].

    Attributes
    ----------
    frequency_Hz : ndarray
    table : ndarray of complex
        Table position / command [m/V].
    table_std : ndarray
        Relative uncertainty of each line of ``table`` [-].
    motor : ndarray of complex or None
        Motor angle times the lead / command [m/V] (``None`` without a motor encoder).
    motor_std : ndarray or None
    """

    frequency_Hz: np.ndarray
    table: np.ndarray
    table_std: np.ndarray
    motor: np.ndarray | None
    motor_std: np.ndarray | None


def frequency_response(record: AxisRecord, lead_m_per_rad: float, table_noise_m: float = 0.0,
                       motor_noise_m: float = 0.0) -> FrequencyResponse:
    """The response at every excited line, averaged over the multisine periods of both passes.

    ``table_noise_m`` and ``motor_noise_m`` are the standard deviations of the two position readings (noise and
    quantisation) [m]; with the scatter over the periods they set each line's uncertainty.
    """
    ms = record.multisine
    n = round(ms.period_s / record.step_s)
    ref = record.data[f"{record.axis}_ref"]
    u = record.column("u")
    x = record.column("position")
    theta = record.column("motor_angle")
    spectra: dict[str, list[np.ndarray]] = {"u": [], "x": [], "m": []}
    for window in record.profile.windows:
        if window.kind != "frf":
            continue
        sl = record.indices(window)
        periods = (sl.stop - sl.start) // n
        for k in range(periods):
            part = slice(sl.start + k * n, sl.start + (k + 1) * n)
            spectra["u"].append(np.fft.rfft(u[part])[ms.harmonics])
            spectra["x"].append(np.fft.rfft(x[part] - ref[part])[ms.harmonics])
            if theta is not None:
                spectra["m"].append(np.fft.rfft(lead_m_per_rad * theta[part] - ref[part])[ms.harmonics])
    if len(spectra["u"]) < 2:
        raise ValueError("fewer than two multisine periods: no frequency response; give a longer --travel")
    uu = np.array(spectra["u"])

    def ratio(key: str, noise: float) -> tuple[np.ndarray, np.ndarray]:
        yy = np.array(spectra[key])
        mean_y = yy.mean(axis=0)
        mean = mean_y / uu.mean(axis=0)
        each = yy / uu
        scatter = np.abs(each / mean - 1.0).std(axis=0, ddof=1) / math.sqrt(len(each))
        floor = noise * math.sqrt(n) / np.maximum(np.abs(mean_y), 1e-300) / math.sqrt(len(each))
        return mean, np.hypot(scatter, floor)

    table, table_std = ratio("x", table_noise_m)
    motor, motor_std = ratio("m", motor_noise_m) if spectra["m"] else (None, None)
    return FrequencyResponse(ms.frequencies_Hz, table, table_std, motor, motor_std)


def _two_mass_matrices(J: float, B: float, K: float, lead: float, share: float, omega_a: float, zeta_s: float,
                       c_table: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous state space (θ, ω, s, v) of the two-mass axis, input the command [V]."""
    m = share * J / lead ** 2
    j_m = J - m * lead ** 2
    k = m * omega_a ** 2
    c = 2.0 * zeta_s * math.sqrt(k * m)
    a = np.array([[0.0, 1.0, 0.0, 0.0],
                  [-k * lead ** 2 / j_m, -(B + c * lead ** 2) / j_m, k * lead / j_m, c * lead / j_m],
                  [0.0, 0.0, 0.0, 1.0],
                  [k * lead / m, c * lead / m, -k / m, -(c + c_table) / m]])
    b = np.array([0.0, K / j_m, 0.0, 0.0])
    return a, b


def _rigid_matrices(J: float, B: float, K: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([[0.0, 1.0], [0.0, -B / J]]), np.array([0.0, K / J])


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential of a small matrix: Taylor series after scaling, then squaring."""
    norm = float(np.abs(m).sum(axis=0).max())
    squarings = max(0, math.ceil(math.log2(norm / 0.25))) if norm > 0.25 else 0
    a = m / 2.0 ** squarings
    term = np.eye(len(m))
    result = term.copy()
    for k in range(1, 13):
        term = term @ a / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def _zoh_response(a: np.ndarray, b: np.ndarray, outputs: np.ndarray, frequency_Hz: np.ndarray,
                  step_s: float) -> np.ndarray:
    """Responses (one row per output) at ``frequency_Hz`` of the zero-order-hold discretisation."""
    n = len(b)
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = a * step_s
    aug[:n, n] = b * step_s
    e = _expm(aug)
    ad, bd = e[:n, :n], e[:n, n]
    z = np.exp(2j * math.pi * frequency_Hz * step_s)
    m = z[:, None, None] * np.eye(n)[None] - ad[None]
    x = np.linalg.solve(m, np.broadcast_to(bd.astype(complex), (len(z), n))[..., None])[..., 0]
    return outputs @ x.T


@dataclasses.dataclass
class StructureFit:
    """One candidate model structure fitted to the frequency response.

    Attributes
    ----------
    name : str
        ``"rigid"``, ``"rigid + spring to ground"`` or ``"two-mass"``, with ``" + dead time"`` where it has one.
    parameters : int
        Number of fitted parameters.
    residuals : ndarray
        Weighted log residuals at the optimum (magnitude and phase of every line of every channel).
    bic : float
        Bayesian information criterion ``n ln(RSS/n) + p ln(n)`` (lower is better).
    rejected : str or None
        Why the structure cannot be used although it was fitted (an extra term the data do not resolve, a
        resonance outside the excited band); ``None`` if it can.
    """

    name: str
    parameters: int
    residuals: np.ndarray
    bic: float
    rejected: str | None
    dynamics: "AxisDynamics"

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "parameters": self.parameters, "bic": self.bic,
                "rms_weighted_log_residual": float(np.sqrt(np.mean(self.residuals ** 2))), "rejected": self.rejected}


@dataclasses.dataclass
class AxisDynamics:
    """The fitted model of one axis: the rigid body, a spring to ground, the first resonance, the dead time."""

    J: Estimate
    B_dynamic: Estimate
    resonance_frequency: Estimate | None
    resonance_damping: Estimate | None
    moving_mass: Estimate | None
    screw_stiffness: Estimate | None
    screw_damping: Estimate | None
    model: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray | None]]
    fitted_band_Hz: tuple[float, float]
    rms_log_residual: float
    ground_stiffness: Estimate | None = None
    dead_time: Estimate | None = None
    structure: str = "rigid"
    structure_reason: str = ""
    candidates: list[dict[str, Any]] = dataclasses.field(default_factory=list)


#: Decrease of the Bayesian information criterion that a structure with more terms must bring to be chosen
#: ("very strong" evidence on the usual scale of Kass and Raftery).
BIC_EVIDENCE = 10.0
#: Largest relative uncertainty of a frequency-response line that the fits use.
MAX_LINE_STD = 0.1


def _log_residuals(model: np.ndarray, measured: np.ndarray, rel_std: np.ndarray) -> np.ndarray:
    w = 1.0 / np.maximum(rel_std, 2e-3)
    r = np.log(model / measured)
    r = np.concatenate([r.real * w, ((r.imag + math.pi) % (2 * math.pi) - math.pi) * w])
    return r


def _bic(residuals: np.ndarray, parameters: int) -> float:
    n = len(residuals)
    return float(n * math.log(max(float(residuals @ residuals), 1e-300) / n) + parameters * math.log(n))


def _resolved(value: float, std: float) -> bool:
    return math.isfinite(std) and value > 3.0 * std


def fit_dynamics(frf: FrequencyResponse, K: float, lead: float, B_static: float, step_s: float,
                 peak_ratio: float = 2.0, units: dict[str, str] | None = None) -> AxisDynamics:
    """Fit the candidate structures to the frequency response and keep the one the data choose.

    The candidates are a rigid axis ``K/(s(Js + B))``, a rigid axis with a spring to ground
    ``K/(Js^2 + Bs + k)``, and, where the table's response rises at least ``peak_ratio`` above the rigid fit, a
    two-mass axis; each with and without a dead time (a pure delay ``exp(-s T)``, the phase slope of the
    response). Each is the zero-order-hold discretisation at ``step_s``, fitted in log-magnitude and phase.
    The one with the lowest Bayesian information criterion among those whose extra terms are resolved (more
    than three standard deviations from zero, a resonance inside the excited band) is chosen.

    ``K`` [N m/V] and ``lead`` [m/rad] are given (the force constant and 1 m/rad for a linear axis);
    ``B_static`` [N m s/rad] is the viscous friction from the jogs, held in the two-mass fit (the friction of the
    sliding table is a separate damper there). ``units`` names the units of ``J``, ``B`` and the spring to ground
    (rotary by default).
    """
    from scipy.optimize import least_squares

    units = units or {"J": "kg m^2", "B": "N m s/rad"}
    f = frf.frequency_Hz
    w = 2 * math.pi * f
    gain = K * lead
    best_channel = frf.motor if frf.motor is not None else frf.table
    j0 = float(np.median(gain / (np.abs(best_channel) * w ** 2)))
    # a line known to worse than MAX_LINE_STD is left out of its channel: the log of a ratio that noise dominates
    # is biased (in closed loop towards the controller's inverse), not just uncertain
    channels = [(frf.table, frf.table_std, np.array([0.0, 0.0, 1.0, 0.0]), frf.table_std <= MAX_LINE_STD)]
    if frf.motor is not None:
        channels.append((frf.motor, frf.motor_std, np.array([lead, 0.0, 0.0, 0.0]), frf.motor_std <= MAX_LINE_STD))
    usable_lines = np.logical_or.reduce([c[3] for c in channels])
    if usable_lines.sum() < 8:
        raise ValueError(f"only {int(usable_lines.sum())} lines of the frequency response are measured to better "
                         f"than {100 * MAX_LINE_STD:.0f} %: raise --excitation, or the sensors are too noisy")
    band = (float(f[usable_lines][0]), float(f[usable_lines][-1]))
    has_motor = frf.motor is not None
    delay_bound = 20.0  # steps

    def delayed(g: np.ndarray, freq: np.ndarray, steps: float) -> np.ndarray:
        return g * np.exp(-2j * math.pi * freq * steps * step_s)

    # -- rigid, rigid + spring to ground (parameters: log J, log B, [log k], [delay in steps]) --------------
    k0 = max(gain / float(np.abs(frf.table[0])), 1e-9 * j0)

    def rigid_response(q: np.ndarray, freq: np.ndarray, spring: bool, delay: bool) -> np.ndarray:
        J, B = math.exp(q[0]) * j0, math.exp(q[1]) * j0
        k = math.exp(q[2]) * k0 if spring else 0.0
        a = np.array([[0.0, 1.0], [-k / J, -B / J]])
        g = _zoh_response(a, np.array([0.0, K / J]), np.array([[lead, 0.0]]), freq, step_s)[0]
        return delayed(g, freq, q[-1]) if delay else g

    def rigid_residuals(q: np.ndarray, sel: np.ndarray, spring: bool, delay: bool) -> np.ndarray:
        model = rigid_response(q, f[sel], spring, delay)
        return np.concatenate([_log_residuals(model[ok[sel]], y[sel & ok], s[sel & ok]) for y, s, _, ok in channels])

    def rigid_fit(sel: np.ndarray, spring: bool = False, delay: bool = False):
        q0 = [0.0, math.log(max(B_static, 1e-6 * j0) / j0)] + ([math.log(0.5)] if spring else [])
        low = [-np.inf] * len(q0) + ([0.0] if delay else [])
        high = [np.inf] * len(q0) + ([delay_bound] if delay else [])
        q0 = q0 + ([0.5] if delay else [])
        return least_squares(rigid_residuals, np.array(q0), args=(sel, spring, delay), bounds=(low, high))

    low_band = f <= f[0] * 8 if len(f) > 8 else np.ones_like(f, dtype=bool)
    if (low_band & usable_lines).sum() < 3:
        low_band = np.ones_like(f, dtype=bool)
    first = rigid_fit(low_band)
    normalised = np.abs(frf.table / rigid_response(first.x, f, False, False))
    above = f > 2 * f[low_band].max() if low_band.sum() < len(f) else np.zeros_like(f, dtype=bool)
    above &= normalised - 1.0 > 3.0 * frf.table_std  # a rise the line's own uncertainty cannot explain
    peak = int(np.argmax(np.where(above, normalised, 0.0))) if above.any() else -1
    everywhere = np.ones_like(f, dtype=bool)
    candidates: list[StructureFit] = []

    for spring in (False, True):
        for delay in (False, True):
            fit = rigid_fit(everywhere, spring, delay)
            cov = _covariance(fit.jac, fit.fun)
            std = np.sqrt(np.diag(cov))
            J, Bd = math.exp(fit.x[0]) * j0, math.exp(fit.x[1]) * j0
            name = "rigid + spring to ground" if spring else "rigid"
            rejected = None
            ground = dead = None
            if spring:
                k = math.exp(fit.x[2]) * k0
                ground = Estimate(k / lead ** 2, k / lead ** 2 * std[2], "N/m")
                if not std[2] < 1.0 / 3.0:
                    rejected = "the spring to ground is not resolved (below three standard deviations)"
            if delay:
                name += " + dead time"
                dead = Estimate(float(fit.x[-1]) * step_s, float(std[-1]) * step_s, "s")
                if not _resolved(dead.value, dead.std):
                    rejected = rejected or "the dead time is not resolved (below three standard deviations)"

            def model(freq, q=fit.x, spring=spring, delay=delay):
                g = rigid_response(q, freq, spring, delay)
                return g, (g if has_motor else None)

            dyn = AxisDynamics(J=Estimate(J, J * std[0], units["J"]), B_dynamic=Estimate(Bd, Bd * std[1], units["B"]),
                               resonance_frequency=None, resonance_damping=None, moving_mass=None,
                               screw_stiffness=None, screw_damping=None, model=model, fitted_band_Hz=band,
                               rms_log_residual=float(np.sqrt(np.mean(fit.fun ** 2))), ground_stiffness=ground,
                               dead_time=dead, structure=name)
            candidates.append(StructureFit(name, len(fit.x), fit.fun, _bic(fit.fun, len(fit.x)), rejected, dyn))

    if peak >= 0 and normalised[peak] >= peak_ratio:
        try:
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                candidates += _two_mass_candidates(frf, K, lead, B_static, step_s, channels, f, peak, normalised,
                                                   math.exp(first.x[0]) * j0, units, band, delay_bound)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            pass  # the two-mass fit diverged: the rigid structures stand
    usable = sorted((c for c in candidates if c.rejected is None), key=lambda c: c.parameters)
    simplest = candidates[0]
    chosen = usable[0] if usable else simplest
    for candidate in usable[1:]:  # more terms only on strong evidence
        if candidate.bic < chosen.bic - BIC_EVIDENCE:
            chosen = candidate
    if chosen is simplest:
        reason = (f"no other structure with resolved terms lowers the Bayesian information criterion by "
                  f"{BIC_EVIDENCE:g}")
    else:
        reason = (f"Bayesian information criterion {chosen.bic:.1f} against {simplest.bic:.1f} for a rigid axis, "
                  f"lower by more than {BIC_EVIDENCE:g} than any simpler structure's, with every extra term resolved")
    result = chosen.dynamics
    result.structure = chosen.name
    result.structure_reason = reason
    result.candidates = [c.to_dict() for c in candidates]
    return result


def _two_mass_candidates(frf, K, lead, B_static, step_s, channels, f, peak, normalised, J_first, units, band,
                         delay_bound) -> list[StructureFit]:
    """The two-mass axis (motor ``J_m``, table ``m``, screw ``k``, ``c``, a damper on the table), with and without a
    dead time."""
    from scipy.optimize import least_squares

    f_peak = f[peak]
    has_motor = frf.motor is not None
    if has_motor:
        rigid = K * lead / (-(2 * math.pi * f) ** 2 * J_first)
        motor_norm = np.abs(frf.motor / rigid)
        below = (f < f_peak) & (f > 0.5 * f_peak)
        f_anti = f[below][np.argmin(motor_norm[below])] if below.any() else 0.95 * f_peak
        share0 = float(np.clip(1.0 - (f_anti / f_peak) ** 2, 0.02, 0.8))
    else:
        share0 = 0.1
        f_anti = f_peak * math.sqrt(1.0 - share0)
    zeta0 = float(np.clip(0.5 / normalised[peak], 0.005, 0.5))

    def unpack(q: np.ndarray) -> tuple[float, float, float, float, float]:
        share = min(max(1.0 / (1.0 + math.exp(-max(q[1], -700.0))), 1e-9), 1.0 - 1e-9)
        return (math.exp(q[0]) * J_first, share, math.exp(q[2]) * 2 * math.pi * f_anti,
                math.exp(q[3]) * zeta0, math.exp(q[4]) * J_first / lead ** 2)

    outputs = np.array([c[2] for c in channels])

    def response(q: np.ndarray, freq: np.ndarray) -> np.ndarray:
        J, share, omega_a, zeta_s, c_table = unpack(q)
        a, b = _two_mass_matrices(J, B_static, K, lead, share, omega_a, zeta_s, c_table)
        g = _zoh_response(a, b, outputs, freq, step_s)
        return g * np.exp(-2j * math.pi * freq * q[5] * step_s) if len(q) > 5 else g

    def residuals(q: np.ndarray) -> np.ndarray:
        model = response(q, f)
        return np.concatenate([_log_residuals(model[i][ok], y[ok], s[ok]) for i, (y, s, _, ok) in enumerate(channels)])

    best = None
    for c_start in (1e-3, 1e-1, 10.0):
        q0 = np.array([0.0, math.log(share0 / (1 - share0)), 0.0, 0.0, math.log(c_start)])
        trial = least_squares(residuals, q0, x_scale=np.ones(5), max_nfev=400)
        if best is None or trial.cost < best.cost:
            best = trial
    with_delay = least_squares(residuals, np.append(best.x, 0.5), bounds=([-np.inf] * 5 + [0.0],
                                                                          [np.inf] * 5 + [delay_bound]),
                               max_nfev=400)
    out = []
    for fit in (best, with_delay):
        q = fit.x
        cov = _covariance(fit.jac, fit.fun)

        def derived(p: np.ndarray) -> np.ndarray:
            J, share, omega_a, zeta_s, c_table = unpack(p)
            a, _ = _two_mass_matrices(J, B_static, K, lead, share, omega_a, zeta_s, c_table)
            eig = np.linalg.eigvals(a)
            mode = eig[np.argmax(np.abs(eig.imag))]
            m = share * J / lead ** 2
            k = m * omega_a ** 2
            return np.array([J, abs(mode) / (2 * math.pi), -mode.real / abs(mode), m, k,
                             2 * zeta_s * math.sqrt(k * m)])

        values = derived(q)
        stds = _propagate(derived, q, cov)
        J, fr, zr, m, k, c = values
        name = "two-mass"
        rejected = None
        if not band[0] <= fr <= band[1]:
            rejected = (f"its resonance ({fr:.4g} Hz) lies outside the excited band ({band[0]:g}-{band[1]:g} Hz)")
        dead = None
        if len(q) > 5:
            name += " + dead time"
            dead = Estimate(float(q[5]) * step_s, float(math.sqrt(max(cov[5, 5], 0.0))) * step_s, "s")
            if not _resolved(dead.value, dead.std):
                rejected = rejected or "the dead time is not resolved (below three standard deviations)"

        def model(freq, q=q):
            g = response(q, freq)
            return g[0], (g[1] if has_motor else None)

        bd = B_static + p_table_damping(unpack(q)[4], lead)
        dyn = AxisDynamics(J=Estimate(J, stds[0], units["J"]), B_dynamic=Estimate(bd, 0.0, units["B"]),
                           resonance_frequency=Estimate(fr, stds[1], "Hz"),
                           resonance_damping=Estimate(zr, stds[2], ""),
                           moving_mass=Estimate(m, stds[3], "kg") if has_motor else None,
                           screw_stiffness=Estimate(k, stds[4], "N/m") if has_motor else None,
                           screw_damping=Estimate(c, stds[5], "N s/m") if has_motor else None,
                           model=model, fitted_band_Hz=band,
                           rms_log_residual=float(np.sqrt(np.mean(fit.fun ** 2))), dead_time=dead, structure=name)
        out.append(StructureFit(name, len(q), fit.fun, _bic(fit.fun, len(q)), rejected, dyn))
    return out


def unresolved_dynamics(reason: str, frf: FrequencyResponse, units: dict[str, str]) -> AxisDynamics:
    """The dynamics of an axis whose frequency response cannot be fitted: every number unknown, with ``reason``."""
    nan = Estimate(math.nan, math.nan, units["J"])

    def model(freq):
        return np.full(len(freq), np.nan + 0j), None

    return AxisDynamics(J=nan, B_dynamic=Estimate(math.nan, math.nan, units["B"]), resonance_frequency=None,
                        resonance_damping=None, moving_mass=None, screw_stiffness=None, screw_damping=None,
                        model=model, fitted_band_Hz=(float(frf.frequency_Hz[0]), float(frf.frequency_Hz[-1])),
                        rms_log_residual=math.nan, structure="none", structure_reason=reason)


def p_table_damping(c_table_N_s_m: float, lead: float) -> float:
    """A damper on the table [N s/m] seen at the motor [N m s/rad]."""
    return c_table_N_s_m * lead ** 2


# -- encoder and noise ------------------------------------------------------------------------------------------
@dataclasses.dataclass
class SensorEstimate:
    """Resolution, noise and drift of one position measurement; ``resolution`` is ``None`` when the readings
    show no grid, ``drift_at_rest`` is ``None`` when the rest shows no trend beyond three standard deviations."""

    resolution: Estimate | None
    noise_at_rest: Estimate
    finest_step: float
    drift_at_rest: Estimate | None = None

    def reading_std(self) -> float:
        """Standard deviation of one reading: quantisation (``resolution / sqrt(12)``) and noise at rest."""
        q = self.resolution.value / math.sqrt(12.0) if self.resolution is not None else 0.0
        noise = self.noise_at_rest.value if math.isfinite(self.noise_at_rest.value) else 0.0
        return math.hypot(q, noise)


def sensor_estimate(values: np.ndarray, rest: np.ndarray | None, unit: str, step_s: float = 1e-3) -> SensorEstimate:
    """The grid of ``values`` (readings while the axis creeps slowly) and the scatter and trend of ``rest``.

    The rest's readings (one per ``step_s``) are fitted with a straight line: a slope beyond three standard
    deviations is the drift at rest [``unit``/s], and the noise at rest is the scatter about that line (a drift
    is not noise).
    """
    values = np.asarray(values, dtype=float)
    levels = np.unique(values)
    steps = np.diff(levels)
    steps = steps[steps > 0]
    finest = float(steps.min()) if len(steps) else math.nan
    resolution = None
    if len(steps) >= 5 and finest > 0:
        q = float(np.median(steps[steps < 1.5 * finest]))
        counts = (levels - levels[0]) / q
        if np.max(np.abs(counts - np.round(counts))) < 0.02 and np.median(steps) < 3.5 * q:
            spread = steps[steps < 1.5 * finest]
            resolution = Estimate(q, float(spread.std() / math.sqrt(len(spread))), unit)
    drift = None
    if rest is not None and len(rest) > 3:
        rest = np.asarray(rest, dtype=float)
        t = (np.arange(len(rest)) - 0.5 * (len(rest) - 1)) * step_s
        slope, intercept = np.polyfit(t, rest, 1)
        scatter = rest - (slope * t + intercept)
        slope_std = float(np.std(scatter, ddof=2) / math.sqrt(float(t @ t)))
        if abs(slope) > 3.0 * slope_std and np.ptp(rest) > 0:
            drift = Estimate(float(slope), slope_std, f"{unit}/s")
            noise = float(np.std(scatter, ddof=2))
        else:
            noise = float(np.std(rest))
        noise_std = noise / math.sqrt(2 * (len(rest) - 1))
    else:
        noise, noise_std = math.nan, math.nan
    return SensorEstimate(resolution=resolution, noise_at_rest=Estimate(noise, noise_std, unit), finest_step=finest,
                          drift_at_rest=drift)


# -- backlash ---------------------------------------------------------------------------------------------------
def fit_backlash(record: AxisRecord, friction: FrictionFit, screw_stiffness_N_m: Estimate | None,
                 lead_m_per_rad: float) -> tuple[Estimate | None, float]:
    """Lost motion at a reversal [m]: the jump of the motor's lead (motor angle times the lead minus the table's
    position) between the jogs in the two directions, less the screw's deflection under the friction it carries.

    In each jog window the screw pushes the table against the friction at the table's speed, ``F`` (the
    window's measured force less the viscous part of the friction fit, which acts at the motor), so the motor
    leads by ``d_0 + sign(v) b / 2 + F / k``; ``b`` is fitted to the windows by least squares. Needs a motor
    encoder and the screw stiffness ``k`` (``None`` otherwise); the stiffness's uncertainty is propagated.
    Returns the estimate and the RMS misfit of that model over the windows [m].
    """
    motor = record.column("motor_angle")
    if motor is None or screw_stiffness_N_m is None or screw_stiffness_N_m.value <= 0:
        return None, math.nan
    table = record.column("position")
    lead_minus_table = lead_m_per_rad * motor - table
    signs, offsets = [], []
    for window in record.profile.windows:  # the windows friction_points read, in the same order
        sl = record.indices(window)
        if window.kind != "jog" or sl.stop - sl.start < 10:
            continue
        signs.append(math.copysign(1.0, window.speed_m_s))
        offsets.append(float(np.mean(lead_minus_table[sl])))
    points = friction.points
    forces = list(points.force_N - friction.viscous.value * points.velocity_m_s)
    if len(signs) < 4 or len(set(signs)) < 2 or len(signs) != len(forces):
        return None, math.nan
    signs_a, offsets_a, forces_a = np.array(signs), np.array(offsets), np.array(forces)

    def solve(k: float) -> tuple[float, float, float]:
        a = np.column_stack([np.ones_like(signs_a), 0.5 * signs_a])
        y = offsets_a - forces_a / k
        coef, *_ = np.linalg.lstsq(a, y, rcond=None)
        residual = y - a @ coef
        cov = np.linalg.pinv(a.T @ a) * max(float(residual @ residual) / max(len(y) - 2, 1), 1e-30)
        return float(coef[1]), float(math.sqrt(cov[1, 1])), float(np.sqrt(np.mean(residual ** 2)))

    k = screw_stiffness_N_m.value
    b, b_std, misfit = solve(k)
    dk = max(screw_stiffness_N_m.std, 1e-9 * k)
    sensitivity = (solve(k + dk)[0] - b) / dk
    std = math.hypot(b_std, sensitivity * screw_stiffness_N_m.std)
    return Estimate(b, std, "m"), misfit


# -- one axis --------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class AxisIdentification:
    """Everything identified on one axis (``kind``: ``"rotary"`` or ``"linear"``, for the units)."""

    axis: str
    K: float
    lead_m_per_rad: float
    friction: FrictionFit
    presliding: Estimate | None
    B: Estimate
    dynamics: AxisDynamics
    frf: FrequencyResponse
    table_sensor: SensorEstimate
    motor_sensor: SensorEstimate | None
    kind: str = "rotary"
    backlash: Estimate | None = None
    backlash_misfit_m: float = math.nan


#: Units of J and B per kind of axis.
NOMINAL_UNITS = {"rotary": {"J": "kg m^2", "B": "N m s/rad"}, "linear": {"J": "kg", "B": "N s/m"}}


def identify_axis(record: AxisRecord, K: float, lead_m_per_rad: float, kind: str = "rotary",
                  prior_J: float | None = None) -> AxisIdentification:
    """Friction, ``J`` and ``B``, the model structure (spring to ground, first resonance, dead time), backlash and
    the sensors of one axis from its record. ``prior_J`` (the prior model's) corrects the jogs for inertia where
    the frequency response does not resolve ``J``."""
    units = NOMINAL_UNITS[kind]
    force_per_volt = K / lead_m_per_rad
    lead2 = lead_m_per_rad ** 2
    slow = [w for w in record.profile.windows if w.kind == "jog"]
    slowest = min(abs(w.speed_m_s) for w in slow)
    creep = np.concatenate([record.column("position")[record.indices(w)] for w in slow
                            if abs(w.speed_m_s) <= 2 * slowest])
    rest_windows = [w for w in record.profile.windows if w.kind == "rest"]
    rest = record.column("position")[record.indices(rest_windows[0])] if rest_windows else None
    table = sensor_estimate(creep, rest, "m", record.step_s)
    motor_sensor = None
    theta = record.column("motor_angle")
    if theta is not None:
        creep_m = np.concatenate([theta[record.indices(w)] for w in slow if abs(w.speed_m_s) <= 2 * slowest])
        rest_m = theta[record.indices(rest_windows[0])] if rest_windows else None
        motor_sensor = sensor_estimate(creep_m, rest_m, "rad", record.step_s)
    frf = frequency_response(record, lead_m_per_rad, table.reading_std(),
                             lead_m_per_rad * motor_sensor.reading_std() if motor_sensor else 0.0)
    first = fit_friction(friction_points(record, force_per_volt))
    try:
        dynamics = fit_dynamics(frf, K, lead_m_per_rad, max(first.viscous.value * lead2, 0.0), record.step_s,
                                units=units)
    except ValueError as exc:  # the friction and the sensors stand without it
        dynamics = unresolved_dynamics(str(exc), frf, units)
    ground = dynamics.ground_stiffness
    resolved = math.isfinite(dynamics.J.value)
    mass = (dynamics.J.value if resolved else (prior_J or 0.0)) / lead2
    friction = fit_friction(friction_points(record, force_per_volt, mass, ground.value if ground else 0.0))
    if ground is not None:  # the spring's force is taken off the jogs: its uncertainty is the friction's too
        shifted = fit_friction(friction_points(record, force_per_volt, mass, ground.value + ground.std))
        for name in ("coulomb", "viscous", "offset"):
            e, moved = getattr(friction, name), getattr(shifted, name)
            setattr(friction, name, Estimate(e.value, math.hypot(e.std, moved.value - e.value), e.unit))
    B = Estimate(max(friction.viscous.value * lead2, 0.0), friction.viscous.std * lead2, units["B"])
    presliding = (fit_presliding(record, friction, force_per_volt, dynamics.J.value, lead_m_per_rad)[0]
                  if resolved else None)
    backlash, backlash_misfit = fit_backlash(record, friction, dynamics.screw_stiffness, lead_m_per_rad)
    return AxisIdentification(record.axis, K, lead_m_per_rad, friction, presliding, B, dynamics, frf, table,
                              motor_sensor, kind=kind, backlash=backlash, backlash_misfit_m=backlash_misfit)

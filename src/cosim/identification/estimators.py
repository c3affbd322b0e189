"""From the records of :mod:`cosim.identification.experiments` to numbers with uncertainties.

* Friction: the mean command of each settled jog window is the force that keeps the axis sliding at that
  velocity; ``F(v) = F_0 + sign(v) (F_c + (F_s - F_c) / (1 + (v/v_s)^2)) + b v`` is fitted to the points
  (weighted least squares). ``b`` is the viscous friction, which the nominal model carries as ``B = b lead^2``.
* Frequency response: the multisine periods give, at every excited line, the response of the table position
  and of the motor angle (times the lead) to the command, averaged over the periods; their scatter is the
  uncertainty of each line. The zero-order-hold discretisation of a rigid axis (``J``, ``B``) or of a two-mass
  axis (``J``, the share of ``J`` that is the table's mass, the screw's stiffness and damping, the table's
  damping) is fitted to the lines in log-magnitude and phase.
* Uncertainties are one standard deviation: the fits' covariance (the Jacobian's, scaled by the residuals),
  propagated to derived numbers linearly.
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


def friction_points(record: AxisRecord, force_per_volt_N: float) -> FrictionPoints:
    """Mean force and measured velocity of every jog window of ``record``."""
    u = record.column("u")
    position = record.column("position")
    t = record.data["time"]
    velocities, forces, stds = [], [], []
    for window in record.profile.windows:
        if window.kind != "jog":
            continue
        sl = record.indices(window)
        ui, xi, ti = u[sl], position[sl], t[sl]
        if len(ui) < 10:
            continue
        slope = np.polyfit(ti - ti[0], xi, 1)[0]
        blocks = np.array_split(ui, 5)
        means = np.array([b.mean() for b in blocks])
        velocities.append(slope)
        forces.append(force_per_volt_N * ui.mean())
        stds.append(force_per_volt_N * means.std(ddof=1) / math.sqrt(len(blocks)))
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
        raise ValueError("fewer than three settled jogs: no friction estimate")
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
        return (q[0] + np.sign(v) * (fc + ds / (1 + (speed / math.exp(log_vs)) ** 2)) + q[2] * v - f) / sigma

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
    vs = math.exp(log_vs)
    vs_rel = math.sqrt(cov_full[4, 4])
    resolved = (abs(ds) > 3 * ds_std and vs_rel < 0.5 and 0.3 * speed.min() <= vs <= speed.max()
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
        raise ValueError("fewer than two multisine periods: no frequency response")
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
class AxisDynamics:
    """The fitted model of one axis: the rigid body, and the first resonance where there is one."""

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


def _log_residuals(model: np.ndarray, measured: np.ndarray, rel_std: np.ndarray) -> np.ndarray:
    w = 1.0 / np.maximum(rel_std, 2e-3)
    r = np.log(model / measured)
    r = np.concatenate([r.real * w, ((r.imag + math.pi) % (2 * math.pi) - math.pi) * w])
    return r


def fit_dynamics(frf: FrequencyResponse, K: float, lead: float, B_static: float, step_s: float,
                 peak_ratio: float = 2.0) -> AxisDynamics:
    """Fit the rigid axis, look for a resonance in the table's response, and fit the two-mass axis if there is one.

    ``K`` [N m/V] and ``lead`` [m/rad] are given (the force constant and 1 m/rad for a linear axis);
    ``B_static`` [N m s/rad] is the viscous friction from the jogs, held in the two-mass fit (the friction of the
    sliding table is a separate damper there). A resonance is a peak of the table's response at least
    ``peak_ratio`` above the rigid fit.
    """
    from scipy.optimize import least_squares

    f = frf.frequency_Hz
    w = 2 * math.pi * f
    gain = K * lead
    # rigid: |G| ~ K lead / (J w^2) well above B/J; start there, fit over the lower part of the band first
    j0 = float(np.median(gain / (np.abs(frf.table) * w ** 2)))
    channels = [(frf.table, frf.table_std, np.array([0.0, 0.0, 1.0, 0.0]))]
    if frf.motor is not None:
        channels.append((frf.motor, frf.motor_std, np.array([lead, 0.0, 0.0, 0.0])))

    def rigid_response(q: np.ndarray, freq: np.ndarray) -> np.ndarray:
        a, b = _rigid_matrices(math.exp(q[0]) * j0, math.exp(q[1]) * j0, K)
        return _zoh_response(a, b, np.array([[lead, 0.0]]), freq, step_s)[0]

    def rigid_residuals(q: np.ndarray, band: np.ndarray) -> np.ndarray:
        model = rigid_response(q, f[band])
        return np.concatenate([_log_residuals(model, y[band], s[band]) for y, s, _ in channels])

    def rigid_fit(band: np.ndarray):
        return least_squares(rigid_residuals, np.array([0.0, math.log(max(B_static, 1e-6 * j0) / j0)]),
                             args=(band,))

    low_band = f <= f[0] * 8 if len(f) > 8 else np.ones_like(f, dtype=bool)
    first = rigid_fit(low_band)
    normalised = np.abs(frf.table / rigid_response(first.x, f))
    above = f > 2 * f[low_band].max() if low_band.sum() < len(f) else np.zeros_like(f, dtype=bool)
    peak = int(np.argmax(np.where(above, normalised, 0.0))) if above.any() else -1
    if peak < 0 or normalised[peak] < peak_ratio:
        band = np.ones_like(f, dtype=bool)
        fit = rigid_fit(band)
        cov = _covariance(fit.jac, fit.fun)
        J = math.exp(fit.x[0]) * j0
        Bd = math.exp(fit.x[1]) * j0
        std = np.sqrt(np.diag(cov))

        def model(freq):
            g = rigid_response(fit.x, freq)
            return g, (g if frf.motor is not None else None)

        return AxisDynamics(J=Estimate(J, J * std[0], "kg m^2"), B_dynamic=Estimate(Bd, Bd * std[1], "N m s/rad"),
                            resonance_frequency=None, resonance_damping=None, moving_mass=None,
                            screw_stiffness=None, screw_damping=None, model=model,
                            fitted_band_Hz=(float(f[0]), float(f[-1])),
                            rms_log_residual=float(np.sqrt(np.mean(fit.fun ** 2))))

    # two-mass: J, the table's share of J, anti-resonance, screw damping ratio, table damping
    f_peak = f[peak]
    if frf.motor is not None:
        motor_norm = np.abs(frf.motor / rigid_response(first.x, f))
        below = (f < f_peak) & (f > 0.5 * f_peak)
        f_anti = f[below][np.argmin(motor_norm[below])] if below.any() else 0.95 * f_peak
        share0 = float(np.clip(1.0 - (f_anti / f_peak) ** 2, 0.02, 0.8))
    else:
        share0 = 0.1
        f_anti = f_peak * math.sqrt(1.0 - share0)
    zeta0 = float(np.clip(0.5 / normalised[peak], 0.005, 0.5))
    J_first = math.exp(first.x[0]) * j0

    def unpack(q: np.ndarray) -> tuple[float, float, float, float, float]:
        return (math.exp(q[0]) * J_first, 1.0 / (1.0 + math.exp(-q[1])), math.exp(q[2]) * 2 * math.pi * f_anti,
                math.exp(q[3]) * zeta0, math.exp(q[4]) * J_first / lead ** 2)

    outputs = np.array([c[2] for c in channels])

    def response(q: np.ndarray, freq: np.ndarray) -> np.ndarray:
        J, share, omega_a, zeta_s, c_table = unpack(q)
        a, b = _two_mass_matrices(J, B_static, K, lead, share, omega_a, zeta_s, c_table)
        return _zoh_response(a, b, outputs, freq, step_s)

    def residuals(q: np.ndarray) -> np.ndarray:
        model = response(q, f)
        return np.concatenate([_log_residuals(model[i], y, s) for i, (y, s, _) in enumerate(channels)])

    best = None
    for c_start in (1e-3, 1e-1, 10.0):
        q0 = np.array([0.0, math.log(share0 / (1 - share0)), 0.0, 0.0, math.log(c_start)])
        trial = least_squares(residuals, q0, x_scale=np.ones(5), max_nfev=400)
        if best is None or trial.cost < best.cost:
            best = trial
    q = best.x
    cov = _covariance(best.jac, best.fun)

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
    has_motor = frf.motor is not None

    def model(freq):
        g = response(q, freq)
        return g[0], (g[1] if has_motor else None)

    bd = B_static + p_table_damping(unpack(q)[4], lead)
    return AxisDynamics(J=Estimate(J, stds[0], "kg m^2"), B_dynamic=Estimate(bd, 0.0, "N m s/rad"),
                        resonance_frequency=Estimate(fr, stds[1], "Hz"), resonance_damping=Estimate(zr, stds[2], ""),
                        moving_mass=Estimate(m, stds[3], "kg") if has_motor else None,
                        screw_stiffness=Estimate(k, stds[4], "N/m") if has_motor else None,
                        screw_damping=Estimate(c, stds[5], "N s/m") if has_motor else None,
                        model=model, fitted_band_Hz=(float(f[0]), float(f[-1])),
                        rms_log_residual=float(np.sqrt(np.mean(best.fun ** 2))))


def p_table_damping(c_table_N_s_m: float, lead: float) -> float:
    """A damper on the table [N s/m] seen at the motor [N m s/rad]."""
    return c_table_N_s_m * lead ** 2


# -- encoder and noise ------------------------------------------------------------------------------------------
@dataclasses.dataclass
class SensorEstimate:
    """Resolution and noise of one position measurement; ``resolution`` is ``None`` when the readings show no grid."""

    resolution: Estimate | None
    noise_at_rest: Estimate
    finest_step: float

    def reading_std(self) -> float:
        """Standard deviation of one reading: quantisation (``resolution / sqrt(12)``) and noise at rest."""
        q = self.resolution.value / math.sqrt(12.0) if self.resolution is not None else 0.0
        noise = self.noise_at_rest.value if math.isfinite(self.noise_at_rest.value) else 0.0
        return math.hypot(q, noise)


def sensor_estimate(values: np.ndarray, rest: np.ndarray | None, unit: str) -> SensorEstimate:
    """The grid of ``values`` (readings while the axis creeps slowly) and the scatter of ``rest`` (at rest)."""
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
    if rest is not None and len(rest) > 1:
        noise = float(np.std(rest))
        noise_std = noise / math.sqrt(2 * (len(rest) - 1))
    else:
        noise, noise_std = math.nan, math.nan
    return SensorEstimate(resolution=resolution, noise_at_rest=Estimate(noise, noise_std, unit), finest_step=finest)


# -- one axis --------------------------------------------------------------------------------------------------
@dataclasses.dataclass
class AxisIdentification:
    """Everything identified on one axis."""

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


def identify_axis(record: AxisRecord, K: float, lead_m_per_rad: float) -> AxisIdentification:
    """Friction, ``J`` and ``B``, the first resonance and the sensors of one axis from its record."""
    force_per_volt = K / lead_m_per_rad
    friction = fit_friction(friction_points(record, force_per_volt))
    lead2 = lead_m_per_rad ** 2
    B = Estimate(max(friction.viscous.value * lead2, 0.0), friction.viscous.std * lead2, "N m s/rad")
    slow = [w for w in record.profile.windows if w.kind == "jog"]
    slowest = min(abs(w.speed_m_s) for w in slow)
    creep = np.concatenate([record.column("position")[record.indices(w)] for w in slow
                            if abs(w.speed_m_s) <= 2 * slowest])
    rest_windows = [w for w in record.profile.windows if w.kind == "rest"]
    rest = record.column("position")[record.indices(rest_windows[0])] if rest_windows else None
    table = sensor_estimate(creep, rest, "m")
    motor_sensor = None
    theta = record.column("motor_angle")
    if theta is not None:
        creep_m = np.concatenate([theta[record.indices(w)] for w in slow if abs(w.speed_m_s) <= 2 * slowest])
        rest_m = theta[record.indices(rest_windows[0])] if rest_windows else None
        motor_sensor = sensor_estimate(creep_m, rest_m, "rad")
    frf = frequency_response(record, lead_m_per_rad, table.reading_std(),
                             lead_m_per_rad * motor_sensor.reading_std() if motor_sensor else 0.0)
    dynamics = fit_dynamics(frf, K, lead_m_per_rad, B.value, record.step_s)
    presliding, _ = fit_presliding(record, friction, force_per_volt, dynamics.J.value, lead_m_per_rad)
    return AxisIdentification(record.axis, K, lead_m_per_rad, friction, presliding, B, dynamics, frf, table,
                              motor_sensor)

"""Circular-test metrics (ISO 230-4) and ballbar diagnostics of traced circles.

Pure functions on arrays: positions in metres, times in seconds, angles in radians, returned figures
in the units their names carry. A :class:`CircleTrace` is the evaluated part of one direction of a
circular test (whole revolutions at steady feed). ``docs/circular-test.md`` states the definitions and the
models the diagnostics are fitted with.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

#: Angular resolution of the common grid on which CW and CCW radii are compared [rad].
HYSTERESIS_GRID_RAD = math.radians(0.1)
#: Reversal points of the axes on a circle about its centre: X at 0 and 180 deg, Y at 90 and 270 deg.
REVERSALS_DEG = ((0.0, "x"), (90.0, "y"), (180.0, "x"), (270.0, "y"))
#: Window searched for a reversal spike: this much before the reversal and after it, along the travel [deg].
SPIKE_WINDOW_BEFORE_DEG = 5.0
SPIKE_WINDOW_AFTER_DEG = 45.0
#: Arc before and after each reversal, along the travel, that the smooth model is not fitted to [deg].
REVERSAL_ZONE_DEG = (3.0, 30.0)
#: A spike lower than this has no length [µm].
SPIKE_FLOOR_UM = 0.01


@dataclasses.dataclass(frozen=True)
class Circle:
    """A circle: centre [m] and radius [m]."""

    centre_x_m: float
    centre_y_m: float
    radius_m: float


@dataclasses.dataclass(frozen=True)
class CircleTrace:
    """The evaluated samples of one direction of a circular test.

    Attributes
    ----------
    t_s, x_m, y_m : ndarray
        Time [s] and position [m] of each sample (whole revolutions at steady feed).
    direction : int
        +1 counter-clockwise (CCW), -1 clockwise (CW).
    feed_m_s : float
        Programmed feed [m/s].
    """

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    direction: int
    feed_m_s: float

    @property
    def name(self) -> str:
        return "ccw" if self.direction > 0 else "cw"


# -- geometry --------------------------------------------------------------------------------------
def least_squares_circle(x_m: np.ndarray, y_m: np.ndarray, iterations: int = 5) -> Circle:
    """The least-squares circle (LSC) of points: the centre and radius minimising the sum of squared radial
    deviations.

    Parameters
    ----------
    x_m, y_m : array_like
        Points [m], at least 3, not all on a line.
    iterations : int
        Gauss-Newton iterations after the algebraic (Kasa) start.

    Raises
    ------
    ValueError
        Fewer than 3 points, or points on a line.
    """
    x, y = np.asarray(x_m, dtype=float).ravel(), np.asarray(y_m, dtype=float).ravel()
    if x.size < 3 or x.size != y.size:
        raise ValueError("a least-squares circle needs at least 3 points (x and y of equal length)")
    x0, y0 = float(np.mean(x)), float(np.mean(y))
    u, v = x - x0, y - y0  # centred for conditioning
    design = np.column_stack([u, v, np.ones_like(u)])
    (a, b, c), _, rank, _ = np.linalg.lstsq(design, u * u + v * v, rcond=None)
    if rank < 3:
        raise ValueError("the points lie on a line (or on one point): no circle fits them")
    cx, cy = a / 2.0, b / 2.0
    radius_sq = c + cx * cx + cy * cy
    spread = float(np.max(np.hypot(u, v)))
    if not (np.isfinite(radius_sq) and radius_sq > 0 and math.sqrt(radius_sq) < 1e6 * spread):
        raise ValueError("the points lie on a line (or on one point): no circle fits them")
    radius = math.sqrt(radius_sq)
    for _ in range(iterations):
        du, dv = u - cx, v - cy
        r = np.hypot(du, dv)
        r = np.where(r > 0, r, 1e-300)
        jac = np.column_stack([-du / r, -dv / r, -np.ones_like(r)])
        step, *_ = np.linalg.lstsq(jac, -(r - radius), rcond=None)
        cx, cy, radius = cx + step[0], cy + step[1], radius + step[2]
        if np.max(np.abs(step)) < 1e-15 * max(radius, 1e-300):
            break
    return Circle(x0 + float(cx), y0 + float(cy), float(radius))


def polar(x_m: np.ndarray, y_m: np.ndarray, centre_m: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Polar angle [rad, in [0, 2 pi)] and radius [m] of points about ``centre_m``."""
    dx, dy = np.asarray(x_m, dtype=float) - centre_m[0], np.asarray(y_m, dtype=float) - centre_m[1]
    return np.mod(np.arctan2(dy, dx), 2 * math.pi), np.hypot(dx, dy)


# -- ISO 230-4 -------------------------------------------------------------------------------------
def circular_deviation_m(x_m: np.ndarray, y_m: np.ndarray) -> float:
    """Circular deviation G [m]: the radial distance between the two circles, concentric with the path's
    least-squares circle, that enclose the path."""
    lsc = least_squares_circle(x_m, y_m)
    _, r = polar(x_m, y_m, (lsc.centre_x_m, lsc.centre_y_m))
    return float(np.max(r) - np.min(r))


def bidirectional_circular_deviation_m(traces: Sequence[CircleTrace]) -> float:
    """Bi-directional circular deviation G(b) [m]: as :func:`circular_deviation_m` for the CW and CCW paths
    together, about the least-squares circle of both."""
    x = np.concatenate([t.x_m for t in traces])
    y = np.concatenate([t.y_m for t in traces])
    return circular_deviation_m(x, y)


def radial_deviation_m(x_m: np.ndarray, y_m: np.ndarray, nominal: Circle) -> tuple[float, float]:
    """Radial deviation F about the nominal centre: ``(F_max, F_min)`` [m], the largest deviation outside the
    nominal circle (positive) and inside it (negative), i.e. the extremes of ``r - R``."""
    _, r = polar(x_m, y_m, (nominal.centre_x_m, nominal.centre_y_m))
    deviation = r - nominal.radius_m
    return float(np.max(deviation)), float(np.min(deviation))


def radius_on_grid_m(trace: CircleTrace, centre_m: tuple[float, float],
                     grid_rad: np.ndarray) -> np.ndarray:
    """The trace's radius about ``centre_m`` at the polar angles ``grid_rad`` [m], interpolated along each
    revolution and averaged over the revolutions."""
    angle, r = polar(trace.x_m, trace.y_m, centre_m)
    unwrapped = np.unwrap(angle) * trace.direction  # increasing along the travel
    turns = np.floor((unwrapped - unwrapped[0]) / (2 * math.pi) + 1e-9).astype(int)
    profiles = []
    for turn in np.unique(turns):
        inside = turns == turn
        if inside.sum() < 8:
            continue
        a = angle[inside]
        order = np.argsort(a)
        profiles.append(np.interp(grid_rad, a[order], r[inside][order], period=2 * math.pi))
    if not profiles:
        raise ValueError("the trace holds no revolution to evaluate")
    return np.mean(profiles, axis=0)


def circular_hysteresis_m(cw: CircleTrace, ccw: CircleTrace) -> float:
    """Circular hysteresis H [m]: the largest radial difference between the CW and the CCW path at the same
    polar angle, about the least-squares centre of both paths."""
    lsc = least_squares_circle(np.concatenate([cw.x_m, ccw.x_m]), np.concatenate([cw.y_m, ccw.y_m]))
    grid = np.arange(0.0, 2 * math.pi, HYSTERESIS_GRID_RAD)
    centre = (lsc.centre_x_m, lsc.centre_y_m)
    return float(np.max(np.abs(radius_on_grid_m(cw, centre, grid) - radius_on_grid_m(ccw, centre, grid))))


# -- diagnostics -----------------------------------------------------------------------------------
@dataclasses.dataclass
class ReversalSpike:
    """The transient left at one axis reversal after the smooth model is removed.

    Attributes: ``axis`` reversing ('x' or 'y'), ``angle_deg`` of the reversal, ``height_um`` (signed:
    positive outward), ``length_deg`` and ``length_ms`` (where the residual exceeds half the height).
    """

    axis: str
    angle_deg: float
    height_um: float
    length_deg: float
    length_ms: float

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class Diagnostics:
    """Ballbar diagnostics of a circular test (see :func:`diagnose`).

    Attributes
    ----------
    squareness_um_per_m : float
        Out-of-squareness of the traced axes: positive when the Y axis leans towards +X (the angle between
        +X and +Y under 90 deg).
    servo_mismatch_ms : float
        How much later the Y axis follows than the X axis (negative: Y leads).
    backlash_x_um, backlash_y_um : float
        Lost motion at each axis' reversal (positive: the path falls behind the travel).
    scaling_mismatch_um_per_m : float
        X minus Y scale (positive: the path is longer along X than along Y).
    lsc_centre_offset_x_um, lsc_centre_offset_y_um : float
        Least-squares centre of both directions minus the nominal centre.
    centre_offset_um : dict
        The same per direction: ``{"cw": [x, y], "ccw": [x, y]}``.
    mean_radius_deviation_um : dict
        Mean radius minus the nominal radius per direction.
    cyclic_error_x_um, cyclic_error_y_um : float or None
        Amplitude of the error periodic in each axis' position with ``cyclic_period_mm`` (None: no period).
    spikes : dict
        Per direction, the four :class:`ReversalSpike` s.
    residual_rms_um : float
        What the fitted model leaves, RMS over the samples outside the reversal zones.
    uncertainty_um : dict
        Standard uncertainty of each diagnostic, in its own unit (the key names it).
    not_resolved : dict
        The diagnostics the data cannot support, with the reason; their value is NaN.
    """

    squareness_um_per_m: float
    servo_mismatch_ms: float
    backlash_x_um: float
    backlash_y_um: float
    scaling_mismatch_um_per_m: float
    lsc_centre_offset_x_um: float
    lsc_centre_offset_y_um: float
    centre_offset_um: dict
    mean_radius_deviation_um: dict
    cyclic_period_mm: float | None
    cyclic_error_x_um: float | None
    cyclic_error_y_um: float | None
    spikes: dict
    residual_rms_um: float
    uncertainty_um: dict = dataclasses.field(default_factory=dict)
    not_resolved: dict = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["spikes"] = {name: [s.to_dict() for s in spikes] for name, spikes in self.spikes.items()}
        return out


#: A diagnostic whose 3-sigma uncertainty exceeds this fraction of its value (and the floor of its unit below)
#: is not resolved.
RESOLVED_RELATIVE = 0.5
RESOLVED_FLOOR = {"squareness_um_per_m": 2.0, "servo_mismatch_ms": 0.1, "scaling_mismatch_um_per_m": 10.0,
                  "backlash_x_um": 1.0, "backlash_y_um": 1.0}
#: Harmonics of the traversal frequency fitted beside the fundamental, so that the shape of the reversals leaves
#: the fundamental alone.
FUNDAMENTAL_HARMONICS = 5


@dataclasses.dataclass(frozen=True)
class _Reversals:
    """Where each axis of one trace travels which way, from the phase of its fundamental: ``travel_x``,
    ``travel_y`` (+1 or -1 per sample) and ``use`` (outside every reversal zone)."""

    travel_x: np.ndarray
    travel_y: np.ndarray
    use: np.ndarray


def _reversals(trace: CircleTrace, omega_rad_s: float, zone_deg: tuple[float, float]) -> _Reversals:
    """Each axis reverses where its fundamental ``Re(v e^{j w t})`` does, which a lag moves away from the polar
    angles 0, 90, 180 and 270 deg; the zones span ``zone_deg`` before and after each reversal, along the
    travel."""
    v_x, v_y = _fundamentals(trace, omega_rad_s)
    before, after = zone_deg
    out, use = [], np.ones(trace.t_s.size, dtype=bool)
    for v in (v_x, v_y):
        phase = omega_rad_s * trace.t_s + math.atan2(v.imag, v.real)
        out.append(-np.sign(np.sin(phase)))
        past = np.degrees(np.mod(phase + math.pi / 2, math.pi) - math.pi / 2)
        use &= ~((past >= -before) & (past <= after))
    return _Reversals(out[0], out[1], use)


def _algebraic_ellipse(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Centre and shape matrix ``(cx, cy, q11, q12, q22)`` of the conic through the points (the start of the
    geometric fit)."""
    mx, my = float(np.mean(x)), float(np.mean(y))
    u, v = x - mx, y - my
    design = np.column_stack([u * u, u * v, v * v, u, v])
    scale = np.sqrt(np.mean(design ** 2, axis=0))
    coef, *_ = np.linalg.lstsq(design / scale, np.ones_like(u), rcond=None)
    a, b, c, d, e = coef / scale
    m = np.array([[a, b / 2], [b / 2, c]])
    centre = -0.5 * np.linalg.solve(m, [d, e])
    shape = np.linalg.inv(m / (1 + centre @ m @ centre))
    return np.array([mx + centre[0], my + centre[1], shape[0, 0], shape[0, 1], shape[1, 1]])


def _ellipse_radius(dx: np.ndarray, dy: np.ndarray, q11: float, q12: float, q22: float) -> np.ndarray:
    """Radius of the ellipse {p : p^T Q^-1 p = 1} along the directions of ``(dx, dy)``."""
    det = q11 * q22 - q12 * q12
    r = np.hypot(dx, dy)
    r = np.where(r > 0, r, 1e-300)
    ux, uy = dx / r, dy / r
    quad = (q22 * ux * ux - 2 * q12 * ux * uy + q11 * uy * uy) / det
    return 1.0 / np.sqrt(np.maximum(quad, 1e-300))


@dataclasses.dataclass
class _EllipseFit:
    """The geometric fit: per direction an ellipse, shared lost motion and cyclic error, with covariance."""

    params: np.ndarray
    cov: np.ndarray


def _corrected(params: np.ndarray, k: int, n_dir: int, trace: CircleTrace, reversals: _Reversals,
               cyclic_period_m: float | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trace's points with the lost motion and cyclic error taken out, about its ellipse's centre, and the
    radial distance of each from that ellipse."""
    cx, cy, q11, q12, q22 = params[5 * k:5 * k + 5]
    b_x, b_y = params[5 * n_dir:5 * n_dir + 2]
    x = trace.x_m + 0.5 * b_x * reversals.travel_x
    y = trace.y_m + 0.5 * b_y * reversals.travel_y
    if cyclic_period_m:
        a, b, c, d = params[5 * n_dir + 2:5 * n_dir + 6]
        wx, wy = 2 * math.pi * trace.x_m / cyclic_period_m, 2 * math.pi * trace.y_m / cyclic_period_m
        x = x - a * np.cos(wx) - b * np.sin(wx)
        y = y - c * np.cos(wy) - d * np.sin(wy)
    dx, dy = x - cx, y - cy
    return dx, dy, np.hypot(dx, dy) - _ellipse_radius(dx, dy, q11, q12, q22)


def _fit_ellipses(traces: Sequence[CircleTrace], reversals: Sequence[_Reversals],
                  cyclic_period_m: float | None) -> _EllipseFit:
    """Least squares of the radial distances of the points (outside the reversal zones) from their ellipses."""
    from scipy.optimize import least_squares

    n_dir = len(traces)
    start = np.concatenate([_algebraic_ellipse(tr.x_m[r.use], tr.y_m[r.use]) for tr, r in zip(traces, reversals)]
                           + [np.zeros(2 + (4 if cyclic_period_m else 0))])

    def residuals(params: np.ndarray) -> np.ndarray:
        return np.concatenate([_corrected(params, k, n_dir, tr, r, cyclic_period_m)[2][r.use]
                               for k, (tr, r) in enumerate(zip(traces, reversals))])

    radius = float(abs(start[2] * start[4] - start[3] ** 2) ** 0.25)
    scale = np.concatenate([[radius * 1e-3, radius * 1e-3, radius ** 2 * 1e-3, radius ** 2 * 1e-3,
                             radius ** 2 * 1e-3]] * n_dir + [np.full(start.size - 5 * n_dir, 1e-6)])
    solution = least_squares(residuals, start, x_scale=scale, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14,
                             max_nfev=200 * start.size)
    residual, jac = solution.fun, solution.jac
    dof = max(residual.size - start.size, 1)
    variance = float(residual @ residual) / dof
    inflation = _correlation_length(residual)
    cov = np.linalg.pinv(jac.T @ jac) * variance * inflation
    return _EllipseFit(solution.x, cov)


def _correlation_length(residual: np.ndarray) -> float:
    """How many consecutive residuals count as one independent sample: the lag at which their autocorrelation
    first falls below 1/e (at least 1)."""
    r = residual - residual.mean()
    power = float(r @ r)
    if r.size < 4 or power <= 0:
        return 1.0
    spectrum = np.fft.rfft(r, 2 * r.size)
    autocorrelation = np.fft.irfft(spectrum * spectrum.conj())[:r.size] / power
    below = np.flatnonzero(autocorrelation < 1 / math.e)
    return float(below[0]) if below.size else float(r.size)


def _propagate(function, values: np.ndarray, cov: np.ndarray) -> float:
    """Standard deviation of ``function(values)`` from the covariance of ``values`` (first order)."""
    values = np.asarray(values, dtype=float)
    base = function(values)
    gradient = np.zeros(values.size)
    for i in range(values.size):
        h = 1e-6 * max(abs(values[i]), 1e-12)
        shifted = values.copy()
        shifted[i] += h
        gradient[i] = (function(shifted) - base) / h
    return float(math.sqrt(max(gradient @ cov @ gradient, 0.0)))


def _shape(params: np.ndarray, k: int) -> np.ndarray:
    q11, q12, q22 = params[5 * k + 2:5 * k + 5]
    return np.array([[q11, q12], [q12, q22]])


def _fundamentals(trace: CircleTrace, omega_rad_s: float) -> tuple[complex, complex]:
    """The complex amplitudes ``v`` of ``Re(v e^{j w t})`` of the trace's x and y at the traversal frequency w,
    fitted over its whole revolutions beside the mean and :data:`FUNDAMENTAL_HARMONICS` more harmonics."""
    t = trace.t_s
    columns = [np.ones_like(t)]
    for k in range(1, FUNDAMENTAL_HARMONICS + 2):
        columns += [np.cos(k * omega_rad_s * t), np.sin(k * omega_rad_s * t)]
    coef, *_ = np.linalg.lstsq(np.column_stack(columns), np.column_stack([trace.x_m, trace.y_m]), rcond=None)
    return complex(coef[1, 0], -coef[2, 0]), complex(coef[1, 1], -coef[2, 1])


def _shear_of(phasors: Sequence[tuple[complex, complex]]) -> float:
    """Squareness [rad] from the tool point's fundamentals ``(v_x, v_y)`` of both directions.

    The fundamentals trace an ellipse of shape matrix ``Re(v v^H)``. A lag or a gain of either loop (of any
    order), and any effect the same for both axes under the mirror y -> -y, turns that ellipse one way in CCW and
    the mirror way in CW, so the mean of both directions' matrices is ``S D S^T``: D diagonal, S the shear of the
    Y axis leaning by gamma. Hence ``tan gamma = M12 / M22`` of the mean."""
    mean = np.zeros((2, 2))
    for v_x, v_y in phasors:
        v = np.array([v_x, v_y])
        mean += np.real(np.outer(v, v.conj()))
    return float(math.atan2(mean[0, 1], mean[1, 1]))


def _squareness(traces: Sequence[CircleTrace], nominal: Circle, omega_rad_s: float) -> tuple[float, float]:
    """Squareness [rad] and its standard uncertainty.

    The estimate comes from the fundamentals (:func:`_shear_of`). Its uncertainty comes from what a machine that
    is symmetric under the mirror y -> -y could not produce: the CW path mirrored is then the CCW path, except for
    the squareness (``gamma R sin 2 phi`` between them) and the centre. The residual of that difference, with
    its correlation along the path, sets the uncertainty."""
    estimate = _shear_of([_fundamentals(tr, omega_rad_s) for tr in traces])
    by_direction = {tr.direction: tr for tr in traces}
    ccw, cw = by_direction[1], by_direction[-1]
    cy = nominal.centre_y_m
    mirrored = CircleTrace(cw.t_s, cw.x_m, 2 * cy - cw.y_m, 1, cw.feed_m_s)
    grid = np.arange(0.0, 2 * math.pi, HYSTERESIS_GRID_RAD)
    centre = (nominal.centre_x_m, cy)
    difference = radius_on_grid_m(ccw, centre, grid) - radius_on_grid_m(mirrored, centre, grid)
    design = np.column_stack([np.ones_like(grid), np.cos(grid), np.sin(grid), nominal.radius_m * np.sin(2 * grid)])
    coef, *_ = np.linalg.lstsq(design, difference, rcond=None)
    residual = difference - design @ coef
    variance = float(residual @ residual) / max(grid.size - design.shape[1], 1) * _correlation_length(residual)
    sigma = math.sqrt(variance * float(np.linalg.pinv(design.T @ design)[3, 3]))
    return estimate, sigma


def _squareness_rad(params: np.ndarray, n_dir: int) -> float:
    """The shear that the mean of the fitted ellipses' shape matrices holds (see :func:`_shear_of`); it sets the
    axes' own frame for the servo and scaling mismatch."""
    mean = sum(_shape(params, k) for k in range(n_dir)) / n_dir
    return float(math.atan2(mean[0, 1], mean[1, 1]))


def _unsheared(params: np.ndarray, n_dir: int) -> list[np.ndarray]:
    """Each direction's shape matrix in the axes' own frame (the shear of the squareness taken out)."""
    gamma = _squareness_rad(params, n_dir)
    shear_inv = np.linalg.inv(np.array([[1.0, math.sin(gamma)], [0.0, math.cos(gamma)]]))
    return [shear_inv @ _shape(params, k) @ shear_inv.T for k in range(n_dir)]


def _servo_mismatch_s(params: np.ndarray, traces: Sequence[CircleTrace], omega_rad_s: float) -> float:
    """How much later Y follows than X [s]: the axes' phase difference Delta of the path
    ``(A_x cos a, A_y sin(a - d Delta))``, whose shape matrix has ``P12 = -d A_x A_y sin Delta``."""
    lags = []
    for k, (shape, tr) in enumerate(zip(_unsheared(params, len(traces)), traces)):
        sin_delta = -tr.direction * shape[0, 1] / math.sqrt(shape[0, 0] * shape[1, 1])
        lags.append(math.asin(float(np.clip(sin_delta, -1.0, 1.0))) / omega_rad_s)
    return float(np.mean(lags))


def _scaling_mismatch(params: np.ndarray, n_dir: int, radius_m: float) -> float:
    """eps_x - eps_y [-]: the difference of the axes' amplitudes over the radius, mean of the directions."""
    return float(np.mean([(math.sqrt(s[0, 0]) - math.sqrt(s[1, 1])) / radius_m
                          for s in _unsheared(params, n_dir)]))


def _resolution(value: float, sigma: float, key: str) -> str | None:
    """Why a diagnostic is not resolved, or None when it is."""
    if not math.isfinite(value):
        return None
    floor = RESOLVED_FLOOR.get(key, 0.0)
    if key.startswith("backlash") and value + 3 * sigma < -floor:
        return (f"negative lost motion ({value:.3g} ± {3 * sigma:.2g} µm, 3 sigma) is not physical: it is what the "
                "loop's lag or a shape the ballbar model does not hold leaves at the reversals")
    if 3 * sigma > max(RESOLVED_RELATIVE * abs(value), floor):
        return (f"the ballbar model does not fit well enough: {value:.4g} ± {3 * sigma:.2g} (3 sigma) "
                f"from what the model leaves")
    return None


def _spikes(trace: CircleTrace, phi: np.ndarray, residual: np.ndarray) -> list[ReversalSpike]:
    """The four reversal spikes of one trace."""
    spikes = []
    period_s = 2 * math.pi * _radius_of(trace) / trace.feed_m_s
    step_deg = 360.0 * float(np.median(np.diff(trace.t_s))) / period_s if trace.t_s.size > 1 else 0.0
    for angle_deg, axis in REVERSALS_DEG:
        past = _past_reversal_deg(phi, trace.direction, angle_deg)
        window = (past >= -SPIKE_WINDOW_BEFORE_DEG) & (past <= SPIKE_WINDOW_AFTER_DEG)
        if not window.any():
            spikes.append(ReversalSpike(axis, angle_deg, math.nan, math.nan, math.nan))
            continue
        index = np.flatnonzero(window)
        peak = index[np.argmax(np.abs(residual[index]))]
        height = residual[peak]
        above = window & (np.abs(residual) >= 0.5 * abs(height)) & (np.sign(residual) == np.sign(height))
        span = past[above] if height != 0 else np.array([past[peak]])
        # the contiguous run of samples around the peak (in angle past the reversal)
        order = np.sort(span)
        gaps = np.flatnonzero(np.diff(order) > max(1.0, 1.5 * step_deg))  # breaks of more than 1 deg
        starts = np.concatenate(([0], gaps + 1))
        ends = np.concatenate((gaps, [order.size - 1]))
        at = past[peak]
        run = next((i for i in range(starts.size) if order[starts[i]] <= at <= order[ends[i]]), 0)
        lo, hi = order[starts[run]], order[ends[run]]
        length_deg = float(hi - lo + step_deg)
        if abs(height) * 1e6 < SPIKE_FLOOR_UM:
            length_deg = 0.0
        spikes.append(ReversalSpike(axis, angle_deg, float(height * 1e6), length_deg,
                                    length_deg / 360.0 * period_s * 1e3))
    return spikes


def _past_reversal_deg(phi: np.ndarray, direction, angle_deg: float) -> np.ndarray:
    """The angle travelled past the reversal at ``angle_deg``, in (-180, 180] deg."""
    return np.degrees(np.mod(direction * (phi - math.radians(angle_deg)) + math.pi, 2 * math.pi) - math.pi)


def _radius_of(trace: CircleTrace) -> float:
    return least_squares_circle(trace.x_m, trace.y_m).radius_m


def diagnose(traces: Sequence[CircleTrace], nominal: Circle, cyclic_period_m: float | None = None,
             reversal_zone_deg: tuple[float, float] = REVERSAL_ZONE_DEG) -> Diagnostics:
    """Fit the ballbar error model to the traces (one per direction, CW and/or CCW).

    The model, fitted to the points outside the reversal zones by least squares of their radial distances: the
    path of each direction is an ellipse (any centre and shape, which holds the lag and amplitude of both loops
    exactly), after each axis' lost motion (half its backlash against the travel, shared by the directions) and,
    optionally, a cyclic error of each axis' position are taken out. Squareness is the part of the ellipses'
    shape that is the same in both directions, servo and scaling mismatch the part that turns over with the
    direction and the difference of the axes' amplitudes. The reversal spikes are what the fitted model leaves
    near each reversal. Each diagnostic has a standard uncertainty from the fit (for correlated residuals); one
    the data cannot support is listed in ``not_resolved`` with the reason and reported as NaN.

    Parameters
    ----------
    traces : sequence of CircleTrace
        One or two (CW and CCW); squareness and servo mismatch are told apart only with both directions.
    nominal : Circle
        The programmed circle [m].
    cyclic_period_m : float, optional
        Period of the cyclic error along each axis [m] (e.g. the screw lead); ``None`` skips it.
    reversal_zone_deg : tuple of float
        The arc before and after each axis reversal, along the travel, left out of the fit [deg].

    Raises
    ------
    ValueError
        No samples, or a trace with fewer than 16 samples.
    """
    if not traces or any(t.x_m.size < 16 for t in traces):
        raise ValueError("diagnostics need at least 16 samples per direction")
    omega = traces[0].feed_m_s / nominal.radius_m
    both_directions = len({t.direction for t in traces}) == 2
    n_dir = len(traces)
    centre = (nominal.centre_x_m, nominal.centre_y_m)
    phis = [polar(tr.x_m, tr.y_m, centre)[0] for tr in traces]
    reversals = [_reversals(tr, omega, reversal_zone_deg) for tr in traces]
    n_params = 5 * n_dir + 2 + (4 if cyclic_period_m else 0)
    if sum(int(r.use.sum()) for r in reversals) < 4 * n_params or any(int(r.use.sum()) < 8 for r in reversals):
        before, after = reversal_zone_deg
        raise ValueError(f"the reversal zones (-{before:g} to +{after:g} deg) leave too few samples to fit")
    fit = _fit_ellipses(traces, reversals, cyclic_period_m)
    p, cov = fit.params, fit.cov
    b = 5 * n_dir
    figures = {"squareness_um_per_m": math.nan, "servo_mismatch_ms": math.nan,
               "backlash_x_um": p[b] * 1e6, "backlash_y_um": p[b + 1] * 1e6,
               "scaling_mismatch_um_per_m": _scaling_mismatch(p, n_dir, nominal.radius_m) * 1e6}
    uncertainty = {"backlash_x_um": math.sqrt(cov[b, b]) * 1e6, "backlash_y_um": math.sqrt(cov[b + 1, b + 1]) * 1e6,
                   "scaling_mismatch_um_per_m": _propagate(
                       lambda v: _scaling_mismatch(v, n_dir, nominal.radius_m), p, cov) * 1e6}
    if both_directions:
        gamma, sigma = _squareness(traces, nominal, omega)
        figures["squareness_um_per_m"], uncertainty["squareness_um_per_m"] = gamma * 1e6, sigma * 1e6
        figures["servo_mismatch_ms"] = _servo_mismatch_s(p, traces, omega) * 1e3
        uncertainty["servo_mismatch_ms"] = _propagate(lambda v: _servo_mismatch_s(v, traces, omega), p, cov) * 1e3

    residual_parts, spikes = [], {}
    for k, tr in enumerate(traces):
        residual = _corrected(p, k, n_dir, tr, reversals[k], cyclic_period_m)[2]
        spikes[tr.name] = _spikes(tr, phis[k], residual)
        residual_parts.append(residual[reversals[k].use])
    residual_rms = float(np.sqrt(np.mean(np.concatenate(residual_parts) ** 2)))

    cyclic_x = cyclic_y = None
    if cyclic_period_m:
        cyclic_x = float(math.hypot(p[b + 2], p[b + 3]) * 1e6)
        cyclic_y = float(math.hypot(p[b + 4], p[b + 5]) * 1e6)
    lsc = least_squares_circle(np.concatenate([t.x_m for t in traces]), np.concatenate([t.y_m for t in traces]))
    offsets, radii = {}, {}
    for tr in traces:
        own = least_squares_circle(tr.x_m, tr.y_m)
        offsets[tr.name] = [(own.centre_x_m - nominal.centre_x_m) * 1e6, (own.centre_y_m - nominal.centre_y_m) * 1e6]
        radii[tr.name] = (own.radius_m - nominal.radius_m) * 1e6
    not_resolved = {}
    for key, value in figures.items():
        reason = _resolution(value, uncertainty.get(key, 0.0), key)
        if reason is not None:
            not_resolved[key] = reason
            figures[key] = math.nan
    return Diagnostics(
        **{k: float(v) for k, v in figures.items()},
        lsc_centre_offset_x_um=(lsc.centre_x_m - nominal.centre_x_m) * 1e6,
        lsc_centre_offset_y_um=(lsc.centre_y_m - nominal.centre_y_m) * 1e6,
        centre_offset_um=offsets, mean_radius_deviation_um=radii,
        cyclic_period_mm=cyclic_period_m * 1e3 if cyclic_period_m else None,
        cyclic_error_x_um=cyclic_x, cyclic_error_y_um=cyclic_y,
        spikes=spikes, residual_rms_um=residual_rms * 1e6,
        uncertainty_um={k: float(v) for k, v in uncertainty.items()}, not_resolved=not_resolved)


def iso_230_4(traces: Sequence[CircleTrace], nominal: Circle) -> dict:
    """The ISO 230-4 figures of a circular test [µm]: ``circular_deviation_cw_um``/``_ccw_um`` (G),
    ``bidirectional_circular_deviation_um`` (G(b)), ``radial_deviation_max_um``/``_min_um`` (F about the
    nominal centre) and ``radial_deviation_um`` (the larger in magnitude, signed), ``circular_hysteresis_um``
    (H). Figures that need a direction that was not run are None."""
    by_name = {t.name: t for t in traces}
    out: dict = {}
    for name in ("cw", "ccw"):
        tr = by_name.get(name)
        out[f"circular_deviation_{name}_um"] = None if tr is None else circular_deviation_m(tr.x_m, tr.y_m) * 1e6
    both = "cw" in by_name and "ccw" in by_name
    out["bidirectional_circular_deviation_um"] = bidirectional_circular_deviation_m(traces) * 1e6 if both else None
    f_max, f_min = radial_deviation_m(np.concatenate([t.x_m for t in traces]),
                                      np.concatenate([t.y_m for t in traces]), nominal)
    out["radial_deviation_max_um"] = f_max * 1e6
    out["radial_deviation_min_um"] = f_min * 1e6
    out["radial_deviation_um"] = (f_max if abs(f_max) >= abs(f_min) else f_min) * 1e6
    out["circular_hysteresis_um"] = circular_hysteresis_m(by_name["cw"], by_name["ccw"]) * 1e6 if both else None
    return out

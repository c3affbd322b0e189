"""Error metrics of a contouring run: tracking error, exact contour error, the paper's estimate.

Definitions (docs/reference.md), with the axis errors ``e_x = x_ref - x`` and ``e_y = y_ref - y``:

* tracking error (eq. 18): ``e_t = sqrt(e_x² + e_y²)``, the distance to the same-time reference
  point;
* exact contour error: the distance from the actual point to the nearest point of the reference
  path (unsigned), e.g. ``abs(|p - c| - R)`` on a circle (eq. 19 as printed is wrong);
* contour error estimate (eq. 12): ``ε = e_y cos θ - e_x sin θ`` with ``θ`` the direction of the
  reference path tangent (signed; its statistics use ``abs(ε)``).

The master streams results in chunks, so :class:`ErrorStatistics` accumulates the statistics
chunk by chunk; the result equals the same statistics over the whole arrays.
"""

from __future__ import annotations

import math

import numpy as np

#: The error signals :class:`ErrorStatistics` summarises, in the order of ``summary()``.
SIGNALS = ("tracking_error", "contour_error", "contour_error_estimate", "e_x", "e_y")


def tracking_error_m(x_ref, y_ref, x, y) -> np.ndarray:
    """Tracking error of eq. 18 [m]: distance from the actual to the same-time reference point.

    Parameters
    ----------
    x_ref, y_ref : array_like
        Reference position [m].
    x, y : array_like
        Actual position [m].
    """
    return np.hypot(np.subtract(x_ref, x), np.subtract(y_ref, y))


def contour_error_estimate_m(x_ref, y_ref, x, y, tx, ty) -> np.ndarray:
    """The paper's contour error estimate, eq. 12 [m] (signed).

    ``ε = e_y cos θ - e_x sin θ`` with ``e = reference - actual`` and ``(cos θ, sin θ) = (tx, ty)``
    the unit tangent of the reference path (eq. 13's direction of the reference velocity, held at
    standstill). Positive when the actual point lies to the right of the direction of travel.

    Parameters
    ----------
    x_ref, y_ref, x, y : array_like
        Reference and actual positions [m].
    tx, ty : array_like
        Unit tangent of the reference path [-].
    """
    e_x = np.subtract(x_ref, x)
    e_y = np.subtract(y_ref, y)
    return e_y * np.asarray(tx) - e_x * np.asarray(ty)


def circle_contour_error_m(x, y, radius_m: float, centre_m: tuple[float, float] = (0.0, 0.0)
                           ) -> np.ndarray:
    """Exact contour error on a circle [m]: ``abs(|p - c| - R)``.

    Parameters
    ----------
    x, y : array_like
        Actual position [m].
    radius_m : float
        Circle radius [m].
    centre_m : tuple of float
        Circle centre [m].
    """
    return np.abs(np.hypot(np.subtract(x, centre_m[0]), np.subtract(y, centre_m[1])) - radius_m)


class _Accumulator:
    """Count, sums, max and trapezoidal time integral of ``abs(e)`` over streamed samples."""

    def __init__(self) -> None:
        self.count = 0
        self.sum_abs = 0.0
        self.sum_signed = 0.0
        self.sum_sq = 0.0
        self.max_abs = -math.inf
        self.argmax = -1  # global sample index of the maximum
        self.integral = 0.0
        self._last: tuple[float, float] | None = None  # (t, |e|) of the last sample

    def add(self, t: np.ndarray, e: np.ndarray, first_index: int) -> None:
        if e.size == 0:
            return
        a = np.abs(e)
        self.count += e.size
        self.sum_abs += float(a.sum())
        self.sum_signed += float(e.sum())
        self.sum_sq += float(np.dot(e, e))
        k = int(np.argmax(a))
        if a[k] > self.max_abs:
            self.max_abs = float(a[k])
            self.argmax = first_index + k
        if self._last is not None:
            t = np.concatenate(([self._last[0]], t))
            a = np.concatenate(([self._last[1]], a))
        if t.size > 1:
            self.integral += float(np.sum(0.5 * (a[1:] + a[:-1]) * np.diff(t)))
        self._last = (float(t[-1]), float(a[-1]))

    def stats(self) -> dict[str, float]:
        if self.count == 0:
            nan = math.nan
            return {"mean": nan, "rms": nan, "max": nan, "iae": nan, "signed_mean": nan}
        return {"mean": self.sum_abs / self.count, "rms": math.sqrt(self.sum_sq / self.count),
                "max": self.max_abs, "iae": self.integral,
                "signed_mean": self.sum_signed / self.count}


class ErrorStatistics:
    """Streaming statistics of the error signals over the evaluation window.

    Parameters
    ----------
    window_s : tuple of float
        ``(start, end)`` [s]: only samples with ``start <= t <= end`` count (docs/reference.md: from the
        end of the dwell to the end of the pass; use the trajectory's ``motion_start_s`` and
        ``motion_end_s``, see :meth:`for_trajectory`).

    Notes
    -----
    Chunks must be added in time order. The integral of absolute error is the trapezoidal rule
    over consecutive counted samples (across chunk boundaries too).
    """

    def __init__(self, window_s: tuple[float, float]) -> None:
        start, end = map(float, window_s)
        if not end >= start:
            raise ValueError(f"the window must have end >= start, got {window_s}")
        self.window_s = (start, end)
        self._acc = {name: _Accumulator() for name in SIGNALS}
        self._samples_seen = 0
        self._worst: tuple[float, float, float] | None = None  # (t, x, y) of max contour error

    @classmethod
    def for_trajectory(cls, trajectory) -> "ErrorStatistics":
        """Statistics over ``[motion_start_s, motion_end_s]`` of a trajectory."""
        return cls((trajectory.motion_start_s, trajectory.motion_end_s))

    def add(self, t_s, x_ref, y_ref, x, y, contour_error_m, contour_estimate_m) -> None:
        """Add one chunk of samples (1-D arrays of equal length, SI units).

        Parameters
        ----------
        t_s : array_like
            Time [s].
        x_ref, y_ref : array_like
            Reference position [m].
        x, y : array_like
            Actual position [m].
        contour_error_m : array_like
            Exact contour error [m] (e.g. ``trajectory.contour_error_m(x, y)``).
        contour_estimate_m : array_like
            Eq. 12 estimate [m] (signed or not; its absolute value is used).
        """
        t = np.asarray(t_s, dtype=float).ravel()
        arrays = [np.asarray(a, dtype=float).ravel() for a in
                  (x_ref, y_ref, x, y, contour_error_m, contour_estimate_m)]
        if any(a.shape != t.shape for a in arrays):
            raise ValueError("all arrays of a chunk must have the length of t_s")
        inside = (t >= self.window_s[0]) & (t <= self.window_s[1])
        first_index = self._samples_seen
        self._samples_seen += int(inside.sum())
        if not inside.any():
            return
        t = t[inside]
        xr, yr, xa, ya, ce, est = (a[inside] for a in arrays)
        e_x, e_y = xr - xa, yr - ya
        values = {"tracking_error": np.hypot(e_x, e_y), "contour_error": ce,
                  "contour_error_estimate": est, "e_x": e_x, "e_y": e_y}
        before = self._acc["contour_error"].argmax
        for name in SIGNALS:
            self._acc[name].add(t, values[name], first_index)
        after = self._acc["contour_error"].argmax
        if after != before:
            k = after - first_index
            self._worst = (float(t[k]), float(xa[k]), float(ya[k]))

    def summary(self) -> dict:
        """The statistics, keyed for ``summary.json``.

        For each signal ``S`` in ``tracking_error, contour_error, contour_error_estimate, e_x,
        e_y``: ``S_mean_mm``, ``S_rms_mm``, ``S_max_mm`` (of the absolute value), ``S_iae_mm_s``
        (time integral of the absolute value [mm s]) and the same in µm (``S_mean_um``, ...,
        ``S_iae_um_s``). The signed signals (``contour_error_estimate, e_x, e_y``) also get
        ``S_signed_mean_mm``/``_um`` (a bias). Then ``contour_error_max_time_s``,
        ``contour_error_max_x_m``, ``contour_error_max_y_m`` (where the worst exact contour error
        was), ``error_window_start_s``, ``error_window_end_s``, ``error_samples``. Values are
        ``NaN`` when no sample fell into the window (``null`` in JSON).
        """
        out: dict = {}
        for name in SIGNALS:
            stats = self._acc[name].stats()
            for stat in ("mean", "rms", "max"):
                out[f"{name}_{stat}_mm"] = stats[stat] * 1e3
                out[f"{name}_{stat}_um"] = stats[stat] * 1e6
            out[f"{name}_iae_mm_s"] = stats["iae"] * 1e3
            out[f"{name}_iae_um_s"] = stats["iae"] * 1e6
            if name in ("contour_error_estimate", "e_x", "e_y"):
                out[f"{name}_signed_mean_mm"] = stats["signed_mean"] * 1e3
                out[f"{name}_signed_mean_um"] = stats["signed_mean"] * 1e6
        worst = self._worst or (math.nan, math.nan, math.nan)
        out["contour_error_max_time_s"] = worst[0]
        out["contour_error_max_x_m"] = worst[1]
        out["contour_error_max_y_m"] = worst[2]
        out["error_window_start_s"] = self.window_s[0]
        out["error_window_end_s"] = self.window_s[1]
        out["error_samples"] = self._samples_seen
        return out


def error_statistics(t_s, x_ref, y_ref, x, y, contour_error_m, contour_estimate_m,
                     window_s: tuple[float, float]) -> dict:
    """:meth:`ErrorStatistics.summary` of whole arrays in one call."""
    stats = ErrorStatistics(window_s)
    stats.add(t_s, x_ref, y_ref, x, y, contour_error_m, contour_estimate_m)
    return stats.summary()

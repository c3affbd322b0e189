"""The identification experiments: a rest, constant-velocity jogs and a multisine, one axis at a time.

Each axis is moved through one run of the ordinary master (:class:`cosim.master.algorithm.Master`) by
:class:`ExperimentController`, a PID position loop designed from the prior nominal model (the plant
file's or the canonical one; only ``K`` and the lead must be right, ``J`` may be off by a factor of
two or three), following an :class:`ExperimentProfile` and adding a multisine to the command while
the axis slides at constant velocity. The other axis holds its start position. Only the plant's
inputs (the commands) and outputs (table position, motor angle where there is one) are used.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence

import numpy as np

from cosim.control.controller import Controller, Measurement, Reference
from cosim.control.nominal import NominalAxis, NominalPlant
from cosim.errors import ConfigError
from cosim.master.algorithm import Master, Observer, RunOutcome
from cosim.plant import Plant
from cosim.trajectories.base import ReferenceSamples, Trajectory


#: The command-line option of each setting, for the messages.
#: The most communication steps one axis's experiment takes without ``--max-steps`` (the default experiment
#: takes about 10 000; 10^6 is about 20 minutes of simulated time at 1 ms, held in memory until it is written).
MAX_STEPS_PER_AXIS = 1_000_000

OPTIONS = {"travel_m": "--travel", "step_s": "--step", "jog_accel_m_s2": "--jog-accel",
           "excitation_fraction": "--excitation", "loop_bandwidth_Hz": "--loop-bandwidth"}


@dataclasses.dataclass(frozen=True)
class ExperimentSettings:
    """What the experiments may do to the machine, and how long they take.

    Attributes
    ----------
    travel_m : float
        Travel the axis may use [m]: it moves within ``start - travel/2 .. start + travel/2``.
    step_s : float
        Communication step and controller sample time [s].
    rest_s : float
        Rest at the start, command 0, for the noise at rest [s].
    jog_speeds_m_s : tuple of float or None
        Jog speeds [m/s], each run in both directions; ``None``: 0.5 mm/s doubling up to what the drive
        and the travel allow (at most 128 mm/s).
    jog_accel_m_s2 : float or None
        Acceleration of the jogs [m/s^2]; ``None``: a fifth of what the command limit gives the prior model
        (``K lead u_max / J``), at most 2 m/s^2.
    jog_settle_m : float
        Travel given to the friction to settle after reaching a jog speed, before the window [m]
        (at least ``min_window_s``).
    jog_window_m : float
        Travel of the averaging window of one jog [m] (at least ``min_window_s``).
    min_window_s : float
        Shortest settling time and averaging window of a jog [s].
    frf_speed_m_s : float or None
        Constant velocity during the multisine [m/s] (the friction then slides and does not pin the table);
        ``None``: 40 % of the fastest jog, at most 50 mm/s.
    frf_period_s : float
        Period of the multisine [s]: its frequency resolution is ``1/frf_period_s``.
    frf_f_min_Hz, frf_f_max_Hz : float or None
        Lowest and highest excited frequency [Hz]; ``None`` for the highest: 80 % of the Nyquist frequency.
    excitation_fraction : float or None
        RMS of the multisine as a fraction of the command limit; ``None``: the fraction that gives the prior model
        an RMS acceleration of ``excitation_accel_m_s2``, within 0.0005-0.1.
    excitation_accel_m_s2 : float
        RMS acceleration of the multisine on the prior model when ``excitation_fraction`` is ``None`` [m/s^2].
    loop_bandwidth_Hz : float
        Bandwidth of the experiment's position loop, designed from the prior nominal model [Hz].
    max_steps : int or None
        Allow an axis's experiment of more than :data:`MAX_STEPS_PER_AXIS` communication steps (up to this many).
    """

    travel_m: float = 0.1
    step_s: float = 1e-3
    rest_s: float = 0.3
    jog_speeds_m_s: tuple[float, ...] | None = None
    jog_accel_m_s2: float | None = None
    jog_settle_m: float = 1e-4
    jog_window_m: float = 1e-4
    min_window_s: float = 0.1
    frf_speed_m_s: float | None = None
    frf_period_s: float = 0.5
    frf_f_min_Hz: float = 2.0
    frf_f_max_Hz: float | None = None
    excitation_fraction: float | None = None
    excitation_accel_m_s2: float = 0.05
    loop_bandwidth_Hz: float = 8.0
    max_steps: int | None = None

    def __post_init__(self) -> None:
        for name in ("travel_m", "step_s", "jog_accel_m_s2", "jog_settle_m", "jog_window_m", "min_window_s",
                     "frf_period_s", "frf_f_min_Hz", "excitation_fraction", "excitation_accel_m_s2",
                     "loop_bandwidth_Hz"):
            value = getattr(self, name)
            if value is None and name in ("jog_accel_m_s2", "excitation_fraction"):
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                where = OPTIONS.get(name, f"identification setting {name}")
                raise ConfigError(f"{where} must be a positive number, got {value!r}")
        if self.rest_s < 0:
            raise ConfigError(f"identification setting rest_s must be >= 0, got {self.rest_s!r}")
        if self.frf_band_Hz()[1] <= self.frf_f_min_Hz:
            raise ConfigError(f"--step {self.step_s:g} s is too long for the multisine, which excites "
                              f"{self.frf_f_min_Hz:g} Hz and up: its Nyquist frequency {self.nyquist_Hz:.3g} Hz must "
                              f"lie above that; give a step below {0.4 / self.frf_f_min_Hz:.3g} s (default 0.001)")
        if self.excitation_fraction is not None and self.excitation_fraction > 0.5:
            raise ConfigError(f"--excitation {self.excitation_fraction:g}: the excitation must stay within half the "
                              "command limit (at most 0.5)")
        if self.jog_speeds_m_s is not None and (not self.jog_speeds_m_s or
                                                any(not (v > 0 and math.isfinite(v)) for v in self.jog_speeds_m_s)):
            raise ConfigError(f"jog speeds must be positive numbers of m/s, got {self.jog_speeds_m_s!r}")

    @property
    def nyquist_Hz(self) -> float:
        return 0.5 / self.step_s

    def for_axis(self, axis: NominalAxis) -> "ExperimentSettings":
        """These settings with the jog acceleration and the excitation sized for ``axis`` where they are ``None``
        (from the prior's ``J``, ``K``, lead and ``u_max``)."""
        drive_accel = axis.K * axis.lead_m_per_rad * axis.u_max / axis.J  # [m/s^2] at the full command
        accel = self.jog_accel_m_s2 if self.jog_accel_m_s2 is not None else min(2.0, 0.2 * drive_accel)
        fraction = self.excitation_fraction
        if fraction is None:
            fraction = min(max(self.excitation_accel_m_s2 / drive_accel, 5e-4), 0.1)
        return dataclasses.replace(self, jog_accel_m_s2=accel, excitation_fraction=fraction)

    def frf_band_Hz(self) -> tuple[float, float]:
        high = self.frf_f_max_Hz if self.frf_f_max_Hz is not None else 0.8 * self.nyquist_Hz
        return self.frf_f_min_Hz, min(high, 0.95 * self.nyquist_Hz)


@dataclasses.dataclass(frozen=True)
class Window:
    """A stretch of an experiment that an estimator reads.

    Attributes
    ----------
    kind : str
        ``"rest"``, ``"jog"`` (constant velocity, settled), ``"reversal"`` (from rest after motion the other way
        up to the jog window: the friction's build-up) or ``"frf"`` (whole multisine periods).
    start_s, end_s : float
        The stretch [s), a whole number of steps.
    speed_m_s : float
        Reference velocity in the window [m/s] (signed; 0 at rest).
    """

    kind: str
    start_s: float
    end_s: float
    speed_m_s: float = 0.0


@dataclasses.dataclass(frozen=True)
class Multisine:
    """A periodic sum of sines, ``r(t) = sum_k a sin(2 pi f_k t + phi_k)`` (Schroeder phases, low crest factor).

    Attributes
    ----------
    period_s : float
    harmonics : ndarray of int
        Excited harmonics ``k`` of ``1/period_s``.
    amplitude_V : float
        Amplitude of each line [V].
    """

    period_s: float
    harmonics: np.ndarray
    amplitude_V: float

    @classmethod
    def design(cls, period_s: float, band_Hz: tuple[float, float], rms_V: float) -> "Multisine":
        k_min = max(1, math.ceil(band_Hz[0] * period_s - 1e-9))
        k_max = max(k_min, math.floor(band_Hz[1] * period_s + 1e-9))
        harmonics = np.arange(k_min, k_max + 1)
        return cls(period_s=period_s, harmonics=harmonics, amplitude_V=rms_V * math.sqrt(2.0 / len(harmonics)))

    @property
    def frequencies_Hz(self) -> np.ndarray:
        return self.harmonics / self.period_s

    @property
    def phases_rad(self) -> np.ndarray:
        n = len(self.harmonics)
        k = np.arange(1, n + 1)
        return -math.pi * k * (k - 1) / n

    def value(self, t_s: float) -> float:
        """r at ``t_s`` seconds after the excitation started [V]."""
        return float(self.amplitude_V * np.sum(np.sin(2.0 * math.pi * self.frequencies_Hz * t_s + self.phases_rad)))

    def samples(self, n: int, step_s: float) -> np.ndarray:
        """One value per step from the start of the excitation [V] (a table the controller reads)."""
        t = np.arange(n) * step_s
        return self.amplitude_V * np.sin(2.0 * math.pi * np.outer(t, self.frequencies_Hz) + self.phases_rad).sum(axis=1)


class ExperimentProfile(Trajectory):
    """Piecewise constant-acceleration motion of one axis (the other at rest), with its windows.

    Build it with :meth:`accelerate_to`, :meth:`cruise` and :meth:`dwell`; ``sample`` gives the reference.
    """

    name = "identification"

    def __init__(self, axis: str, start_point_m: tuple[float, float], accel_m_s2: float, step_s: float,
                 max_steps: int | None = None, travel_m: float | None = None) -> None:
        if axis not in ("x", "y"):
            raise ConfigError(f"axis must be 'x' or 'y', got {axis!r}")
        self.axis = axis
        self._start = (float(start_point_m[0]), float(start_point_m[1]))
        self.accel_m_s2 = float(accel_m_s2)
        self.step_s = float(step_s)
        self.max_steps = max_steps
        self.travel_m = travel_m
        self._t = [0.0]          # segment start times
        self._p = [self._start[0 if axis == "x" else 1]]
        self._v = [0.0]
        self._a: list[float] = []
        self.windows: list[Window] = []
        #: (start_s, end_s) of the multisine: it starts at start_s and stops at end_s.
        self.excitations: list[tuple[float, float]] = []

    # -- building ------------------------------------------------------------------------------------------
    @property
    def end_s(self) -> float:
        return self._t[-1]

    @property
    def position_m(self) -> float:
        return self._p[-1]

    def _whole(self, duration_s: float) -> float:
        return max(1, math.ceil(duration_s / self.step_s - 1e-9)) * self.step_s

    def _segment(self, duration_s: float, accel: float) -> None:
        t0, p0, v0 = self._t[-1], self._p[-1], self._v[-1]
        self._check_budget((t0 + duration_s) / self.step_s)
        self._a.append(accel)
        self._t.append(t0 + duration_s)
        self._p.append(p0 + v0 * duration_s + 0.5 * accel * duration_s ** 2)
        self._v.append(v0 + accel * duration_s)

    def _check_budget(self, steps: float) -> None:
        """The run's step budget (:func:`cosim.master.runner.check_step_budget`), checked as the profile grows, so
        that a profile too long to run is refused before it is built whole."""
        from cosim.master.runner import check_step_budget

        travel = "" if self.travel_m is None else f"--travel {self.travel_m:g} m is in metres (the default 0.1 is " \
                                                   "100 mm):"
        check_step_budget(steps, self.max_steps, MAX_STEPS_PER_AXIS, f"the experiment of axis {self.axis}",
                          f"{travel} give a shorter --travel or a longer --step", at_least=True)

    def accelerate_to(self, speed_m_s: float) -> None:
        """Change the velocity to ``speed_m_s`` at (at most) the profile's acceleration, in whole steps."""
        dv = speed_m_s - self._v[-1]
        if dv == 0:
            return
        duration = self._whole(abs(dv) / self.accel_m_s2)
        self._segment(duration, dv / duration)

    def cruise(self, duration_s: float) -> None:
        self._segment(self._whole(duration_s), 0.0)

    def dwell(self, duration_s: float) -> None:
        if self._v[-1] != 0:
            raise ConfigError("dwell at non-zero speed")
        self._segment(self._whole(duration_s), 0.0)

    def move_to(self, position_m: float, speed_m_s: float) -> None:
        """A trapezoidal move from rest to rest at ``position_m`` (triangular if it is short), in whole steps,
        at most ``speed_m_s`` and the profile's acceleration."""
        distance = position_m - self._p[-1]
        if abs(distance) < 1e-12:
            return
        if self._v[-1] != 0:
            raise ConfigError("a move starts at rest")
        d = abs(distance)
        if d >= speed_m_s * speed_m_s / self.accel_m_s2:
            ramp = self._whole(speed_m_s / self.accel_m_s2)
            cruise = math.floor((d / speed_m_s - ramp) / self.step_s + 1e-9) * self.step_s
        else:
            ramp, cruise = self._whole(math.sqrt(d / self.accel_m_s2)), 0.0
        v = math.copysign(d / (ramp + cruise), distance)
        self._segment(ramp, v / ramp)
        if cruise > 0:
            self._segment(cruise, 0.0)
        self._segment(ramp, -v / ramp)
        self._p[-1], self._v[-1] = position_m, 0.0

    def mark(self, kind: str, start_s: float, end_s: float, speed_m_s: float = 0.0) -> None:
        self.windows.append(Window(kind, start_s, end_s, speed_m_s))

    # -- the Trajectory interface -------------------------------------------------------------------------
    @property
    def start_point_m(self) -> tuple[float, float]:
        return self._start

    @property
    def motion_start_s(self) -> float:
        return 0.0

    @property
    def motion_end_s(self) -> float:
        return self._t[-1]

    def axis_reference(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position [m], velocity [m/s] and acceleration [m/s^2] of the moving axis at ``t_s``."""
        t = np.asarray(t_s, dtype=float)
        times = np.asarray(self._t)
        k = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(self._a) - 1) if self._a else None
        if k is None:
            return np.full_like(t, self._p[0]), np.zeros_like(t), np.zeros_like(t)
        a = np.asarray(self._a)[k]
        tau = np.clip(t - times[k], 0.0, None)
        after = t >= times[-1]
        tau = np.where(after, times[k + 1] - times[k], tau)
        p = np.asarray(self._p)[k] + np.asarray(self._v)[k] * tau + 0.5 * a * tau ** 2
        v = np.asarray(self._v)[k] + a * tau
        a = np.where(after, 0.0, a)
        v = np.where(after, 0.0, v)
        return p, v, a

    def sample(self, t_s: np.ndarray) -> ReferenceSamples:
        p, v, a = self.axis_reference(t_s)
        hold = np.zeros_like(p)
        one = np.ones_like(p)
        if self.axis == "x":
            return ReferenceSamples(p, hold + self._start[1], v, hold, a, hold, one, hold)
        return ReferenceSamples(hold + self._start[0], p, hold, v, hold, a, hold, one)

    def contour_error_m(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        # distance to the segment the axis travels: across the motion, the other axis's offset
        other = np.asarray(y_m if self.axis == "x" else x_m) - self._start[1 if self.axis == "x" else 0]
        return np.abs(other)

    def describe(self) -> dict:
        return {"name": self.name, "axis": self.axis, "windows": len(self.windows), "end_s": self.end_s}


def default_jog_speeds(settings: ExperimentSettings, axis: NominalAxis) -> tuple[float, ...]:
    """0.5 mm/s doubling up to 128 mm/s, below what the prior model says half the command limit reaches
    against viscous friction, and short enough for the travel."""
    if settings.jog_speeds_m_s is not None:
        return tuple(float(v) for v in settings.jog_speeds_m_s)
    drive_limit = 0.5 * axis.u_max * axis.K * axis.lead_m_per_rad / max(axis.B, 1e-12)
    speeds = []
    v = 5e-4
    while v <= 0.128 + 1e-12 and v <= drive_limit:
        if _jog_travel_m(settings, v) <= 0.9 * settings.travel_m:
            speeds.append(v)
        v *= 2.0
    if not speeds:
        raise ConfigError(f"the travel of {settings.travel_m} m leaves no room for a jog; give a longer --travel")
    return tuple(speeds)


def _jog_times_s(settings: ExperimentSettings, speed: float) -> tuple[float, float]:
    settle = max(settings.min_window_s, settings.jog_settle_m / speed)
    window = max(settings.min_window_s, settings.jog_window_m / speed)
    return settle, window


def _jog_travel_m(settings: ExperimentSettings, speed: float) -> float:
    settle, window = _jog_times_s(settings, speed)
    return speed * speed / settings.jog_accel_m_s2 + speed * (settle + window)


def build_profile(axis_name: str, axis: NominalAxis, start_point_m: tuple[float, float],
                  settings: ExperimentSettings) -> tuple[ExperimentProfile, Multisine, float]:
    """The experiment of one axis: rest, jogs at every speed in both directions, then multisine passes.

    Returns
    -------
    (ExperimentProfile, Multisine, float)
        The profile (with its windows), the multisine, and the velocity of the multisine passes [m/s].
    """
    h = settings.step_s
    profile = ExperimentProfile(axis_name, start_point_m, settings.jog_accel_m_s2, h, settings.max_steps,
                                settings.travel_m)
    centre = profile.position_m
    low, high = centre - 0.5 * settings.travel_m, centre + 0.5 * settings.travel_m
    speeds = default_jog_speeds(settings, axis)
    if settings.rest_s > 0:
        profile.dwell(settings.rest_s)
        profile.mark("rest", 0.0, profile.end_s)
    margin = 0.05 * settings.travel_m
    profile.move_to(low + margin, max(speeds))
    profile.dwell(0.05)
    for speed in speeds:
        settle, window = _jog_times_s(settings, speed)
        for direction in (1.0, -1.0):
            reversal = profile.end_s
            profile.accelerate_to(direction * speed)
            profile.cruise(settle)
            profile.mark("reversal", reversal, profile.end_s, direction * speed)
            start = profile.end_s
            profile.cruise(window)
            profile.mark("jog", start, profile.end_s, direction * speed)
            profile.accelerate_to(0.0)
            profile.dwell(0.05)
        profile.move_to(low + margin, max(speeds))  # whole steps leave a creep; start each pair at the same place
    frf_speed = settings.frf_speed_m_s or min(0.05, 0.4 * max(speeds))
    multisine = Multisine.design(settings.frf_period_s, settings.frf_band_Hz(),
                                 settings.excitation_fraction * axis.u_max)
    usable = (high - low) - 2 * margin
    for direction in (1.0, -1.0):
        ramp = frf_speed * frf_speed / settings.jog_accel_m_s2
        cruise = (usable - ramp) / frf_speed
        periods = math.floor((cruise - settings.frf_period_s) / settings.frf_period_s)  # one period to settle
        if periods < 1:
            raise ConfigError(f"the travel of {settings.travel_m} m is too short for a multisine period of "
                              f"{settings.frf_period_s} s at {frf_speed} m/s; give a longer --travel")
        profile.accelerate_to(direction * frf_speed)
        start = profile.end_s
        profile.cruise((periods + 1) * settings.frf_period_s)
        profile.excitations.append((start, profile.end_s))
        profile.mark("frf", start + settings.frf_period_s, profile.end_s, direction * frf_speed)
        profile.accelerate_to(0.0)
        profile.dwell(0.05)
    profile.move_to(centre, max(speeds))
    profile.dwell(0.05)
    return profile, multisine, frf_speed


class ExperimentController(Controller):
    """PID position loop per axis from the prior nominal model, plus the multisine on the moving axis.

    Each axis is a triple real pole at ``bandwidth_rad_s`` for ``(K lead / J) / s^2`` with feedforward
    ``(J a + B v) / (K lead)``; the position fed back is the motor angle times the lead where the plant has a
    motor encoder (collocated: the screw's mode cannot destabilise the loop), else the table position.
    The command is limited to ``u_max`` with the integrator held while it is.

    Parameters
    ----------
    sample_time_s : float
    nominal : NominalPlant
        The prior model (``K`` and the lead are taken as true).
    profile : ExperimentProfile
        Which axis moves, and when the multisine runs.
    multisine : Multisine
    bandwidth_rad_s : float
    """

    signal_names = ("excitation",)

    def __init__(self, sample_time_s: float, nominal: NominalPlant, profile: ExperimentProfile,
                 multisine: Multisine, bandwidth_rad_s: float) -> None:
        super().__init__(sample_time_s, nominal)
        self.profile = profile
        self.multisine = multisine
        self.bandwidth_rad_s = float(bandwidth_rad_s)
        n = max(1, round(multisine.period_s / sample_time_s))
        self._table = multisine.samples(n, sample_time_s).tolist()
        self._axes = (self._gains(nominal.x), self._gains(nominal.y))
        self.reset()

    def _gains(self, axis: NominalAxis) -> tuple[float, ...]:
        g = axis.K * axis.lead_m_per_rad / axis.J
        w = self.bandwidth_rad_s
        velocity_filter = math.exp(-min(10.0 * w, 0.5 * math.pi / self.sample_time_s) * self.sample_time_s)
        return (3 * w * w / g, 3 * w / g, w ** 3 / g, axis.J / (axis.K * axis.lead_m_per_rad),
                axis.B / (axis.K * axis.lead_m_per_rad), axis.u_max, axis.lead_m_per_rad, velocity_filter)

    def reset(self) -> None:
        self._state = [[None, 0.0, 0.0, 0.0, 0.0], [None, 0.0, 0.0, 0.0, 0.0]]  # offset, last, v, integral, ...

    def parameters(self) -> dict[str, Any]:
        return {"bandwidth_rad_s": self.bandwidth_rad_s, "moving_axis": self.profile.axis,
                "excitation_line_V": self.multisine.amplitude_V, "excitation_lines": len(self.multisine.harmonics)}

    def _excitation(self, t_s: float) -> float:
        for start, end in self.profile.excitations:
            if start <= t_s < end - 1e-12:
                k = round((t_s - start) / self.sample_time_s) % len(self._table)
                return self._table[k]
        return 0.0

    def _axis(self, index: int, t_s: float, ref_p: float, ref_v: float, ref_a: float, table: float,
              motor: float, extra: float) -> float:
        kp, kd, ki, ff_a, ff_v, u_max, lead, alpha = self._axes[index]
        s = self._state[index]
        if s[0] is None:  # the motor angle's zero need not be the table's
            s[0] = table - lead * motor if math.isfinite(motor) else 0.0
            s[1] = table
        position = s[0] + lead * motor if math.isfinite(motor) else table
        raw_v = (position - s[1]) / self.sample_time_s
        s[1] = position
        s[2] = alpha * s[2] + (1.0 - alpha) * raw_v
        error = ref_p - position
        u = ff_a * ref_a + ff_v * ref_v + kp * error + kd * (ref_v - s[2]) + ki * (s[3] + error * self.sample_time_s)
        u += extra
        if -u_max < u < u_max:
            s[3] += error * self.sample_time_s
        return max(-u_max, min(u_max, u))

    def update(self, t_s: float, ref: Reference, meas: Measurement) -> tuple[float, ...]:
        r = self._excitation(t_s)
        moving_x = self.profile.axis == "x"
        u_x = self._axis(0, t_s, ref.x, ref.vx, ref.ax, meas.x, meas.theta_x, r if moving_x else 0.0)
        u_y = self._axis(1, t_s, ref.y, ref.vy, ref.ay, meas.y, meas.theta_y, 0.0 if moving_x else r)
        return u_x, u_y, r


class MemoryRecorder(Observer):
    """Keeps every recorded row in memory (identification runs are a few thousand steps)."""

    def start(self, columns: Sequence[str], total_steps: int) -> None:
        self.columns = list(columns)
        self._chunks: list[np.ndarray] = []

    def chunk(self, rows: np.ndarray) -> None:
        self._chunks.append(rows.copy())

    def finish(self, outcome: RunOutcome) -> None:
        self.outcome = outcome

    def table(self) -> dict[str, np.ndarray]:
        data = np.concatenate(self._chunks) if self._chunks else np.zeros((0, len(self.columns)))
        return {name: data[:, k] for k, name in enumerate(self.columns)}


@dataclasses.dataclass
class AxisRecord:
    """What one axis's experiment measured.

    Attributes
    ----------
    axis : str
    data : dict of ndarray
        Recorded columns (``time``, ``u_x``, ``x``, ``theta_x`` where the plant has it, ``excitation``, ...).
    profile : ExperimentProfile
    multisine : Multisine
    frf_speed_m_s : float
    step_s : float
    wall_time_s : float
    """

    axis: str
    data: dict[str, np.ndarray]
    profile: ExperimentProfile
    multisine: Multisine
    frf_speed_m_s: float
    step_s: float
    wall_time_s: float

    @property
    def simulated_s(self) -> float:
        return float(self.data["time"][-1] - self.data["time"][0]) if len(self.data["time"]) else 0.0

    def column(self, signal: str) -> np.ndarray | None:
        """``signal`` of the moving axis (``u``, ``position``, ``motor_angle``), or ``None`` if not measured."""
        a = self.axis
        name = {"u": f"u_{a}", "position": a, "motor_angle": f"theta_{a}"}[signal]
        return self.data.get(name)

    def indices(self, window: Window) -> slice:
        start = round(window.start_s / self.step_s)
        end = round(window.end_s / self.step_s)
        return slice(start, end)


def run_axis_experiment(axis_name: str, make_plant: Callable[[], Plant], parameters: dict[str, Any],
                        initial_inputs: dict[str, float], nominal: NominalPlant, start_point_m: tuple[float, float],
                        settings: ExperimentSettings) -> AxisRecord:
    """Run the experiment of one axis through the master and return what it measured.

    Raises
    ------
    SimulationError
        The plant failed during the experiment (the message says when).
    """
    axis = getattr(nominal, axis_name)
    settings = settings.for_axis(axis)
    profile, multisine, frf_speed = build_profile(axis_name, axis, start_point_m, settings)
    controller = ExperimentController(settings.step_s, nominal, profile, multisine,
                                      2.0 * math.pi * settings.loop_bandwidth_Hz)
    recorder = MemoryRecorder()
    stop = math.ceil(profile.end_s / settings.step_s - 1e-9) * settings.step_s
    master = Master(make_plant(), settings.step_s, stop, controller=controller, trajectory=profile,
                    observers=[recorder], initial_inputs=initial_inputs)
    outcome = master.run(parameters)
    if outcome.error is not None:
        error = outcome.error
        text = str(error).replace(" and the results up to it are kept", "").rstrip(". ")
        error.args = (f"axis {axis_name}: {text}. Identify wrote nothing (a previous result stays)",)
        raise error
    record = AxisRecord(axis_name, recorder.table(), profile, multisine, frf_speed, settings.step_s,
                        outcome.wall_time_s)
    _check_loop(record, axis, settings)
    return record


def _check_loop(record: AxisRecord, axis: NominalAxis, settings: ExperimentSettings) -> None:
    """Refuse an experiment whose loop did not follow its reference (an oscillating or saturated loop measures
    the loop, not the plant)."""
    u = record.column("u")
    error = record.data[f"{record.axis}_ref"] - record.column("position")
    saturated = float(np.mean(np.abs(u) >= 0.999 * axis.u_max))
    worst = float(np.max(np.abs(error)))
    if saturated > 0.005 or worst > 0.05 * settings.travel_m:
        raise ConfigError(
            f"axis {record.axis}: the experiment's position loop did not follow its reference (command at its "
            f"limit {100 * saturated:.1f} % of the time, largest position error {worst * 1e3:.3g} mm) with jogs at "
            f"{settings.jog_accel_m_s2:g} m/s^2 and a multisine of {settings.excitation_fraction:g} x u_max; it is "
            f"designed from the prior J = {axis.J:g}, B = {axis.B:g}, K = {axis.K:g}, lead = "
            f"{axis.lead_m_per_rad:g} m/rad: lower --jog-accel or --excitation if the drive is too weak for them, "
            "else give the catalogue values with --nominal (or in the plant file's [nominal]) or lower "
            "--loop-bandwidth")

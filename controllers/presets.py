"""The preset controllers ``p``, ``ccc``, ``ccc_dob`` and ``2dof``.

Each preset is designed from the nominal model it is given (and, for ``2dof``, the mechanics in
``nominal.mechanics``), never from the plant that is simulated. The design rules and the figures they
were chosen by are in ``docs/controllers.md``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any

import numpy as np

from cosim.control.controller import Controller, Measurement, Reference
from cosim.errors import ConfigError
from cosim.control.nominal import NominalAxis, NominalPlant
from cosim.control.qfilter import UmenoHoriQ

from cosim.control.mechanics import is_table_key

from ._blocks import (DobAxis, as_bool, as_choice, as_coefficients, as_float, as_int, as_switch,
                      deflection_feedforward, plan_compensation, position_gain_V_per_m)

#: Contour-error estimates the CCC presets offer.
CONTOUR_ESTIMATES = ("linear", "circular")
#: Position measurements the observer can use.
DOB_SENSORS = ("table", "motor", "auto")

log = logging.getLogger("cosim.controllers")



@dataclasses.dataclass(frozen=True)
class AxisLoop:
    """The linear, unsaturated discrete loop of one axis, as implemented (for ``cosim analyze``).

    Attributes
    ----------
    kp_V_per_m : float
        Position gain along the path [V/m].
    gp_V_per_m : float
        CCC gain added across the path [V/m] (0 without CCC).
    y_num, u_num, den : ndarray or None
        Observer filters ``Q·Pn^-1`` (from position) and ``Q`` (from command) in powers of ``z^-1``;
        None without an observer.
    observer_sensor : {"table", "motor"}
        What the observer's position input measures: the table (linear scale) or the motor
        (encoder angle times the lead).
    blend_alpha : float
        With the motor encoder: gain of the first-order low-pass through which the observer's input
        takes the table scale's reading at low frequency (0: motor encoder only).
    """

    kp_V_per_m: float
    gp_V_per_m: float
    y_num: np.ndarray | None
    u_num: np.ndarray | None
    den: np.ndarray | None
    observer_sensor: str = "table"
    blend_alpha: float = 0.0


def circular_contour_error(ex_m: float, ey_m: float, tx: float, ty: float, vx: float, vy: float,
                           ax: float, ay: float) -> tuple[float, float, float]:
    """Contour error estimated from the osculating circle of the reference (exact on a circle).

    The reference's tangent ``t`` and signed curvature ``kappa = (vx ay - vy ax) / |v|^3``
    define the circle through the reference point ``r`` with its centre at ``r + n / kappa``,
    ``n = (-t_y, t_x)`` the left normal. With ``e = r - p`` the tracking error and
    ``eps_lin = n·e`` the estimate of eq. 12, the signed distance of ``p`` from that circle is::

        w   = sqrt(1 + 2 kappa eps_lin + kappa^2 |e|^2)     (= |kappa| · distance from the centre)
        eps = (2 eps_lin + kappa |e|^2) / (1 + w)

    which needs no threshold on the curvature (``kappa = 0`` gives eq. 12; so does standstill,
    where kappa is undefined) and does not cancel large numbers. The correction direction is the
    circle's normal at ``p``, ``(n + kappa e) / w``.

    Parameters
    ----------
    ex_m, ey_m : float
        Tracking error ``r - p`` [m].
    tx, ty : float
        Unit tangent of the reference [-].
    vx, vy, ax, ay : float
        Reference velocity [m/s] and acceleration [m/s^2].

    Returns
    -------
    (eps_m, nx, ny) : float
        Estimate [m], positive to the right of the direction of motion like eq. 12, and the unit
        direction [-] along which ``Gp · eps`` pushes the axes.
    """
    nx = -ty
    ny = tx
    eps_lin = nx * ex_m + ny * ey_m
    speed2 = vx * vx + vy * vy
    if speed2 <= 0.0:
        return eps_lin, nx, ny
    kappa = (vx * ay - vy * ax) / (speed2 * math.sqrt(speed2))
    e2 = ex_m * ex_m + ey_m * ey_m
    w = math.sqrt(1.0 + 2.0 * kappa * eps_lin + kappa * kappa * e2)
    if w < 1e-12:  # the actual point sits at the centre of curvature: no direction
        return eps_lin, nx, ny
    return (2.0 * eps_lin + kappa * e2) / (1.0 + w), (nx + kappa * ex_m) / w, (ny + kappa * ey_m) / w


class PositionLoop(Controller):
    """``p``: independent proportional position loop per axis, ``u = Kp e``, limited to ±u_max.

    Parameters
    ----------
    sample_time_s : float
        Sample time [s].
    nominal : NominalPlant
        Nominal model the gains are designed from.
    bandwidth_rad_s : float
        Natural frequency [rad/s] of each axis's nominal closed loop the gains are designed for;
        default 20.
    kp_x, kp_y : float, optional
        Position gains [V/m]; override the design from ``bandwidth_rad_s``.
    """

    signal_names: tuple[str, ...] = ()
    preset = "p"

    def __init__(self, sample_time_s: float, nominal: NominalPlant, *, bandwidth_rad_s: float = 20.0,
                 kp_x: float | None = None, kp_y: float | None = None) -> None:
        super().__init__(sample_time_s, nominal)
        self.bandwidth_rad_s = as_float("bandwidth_rad_s", bandwidth_rad_s, positive=True)
        self.kp_x = (as_float("kp_x", kp_x, positive=True) if kp_x is not None
                     else position_gain_V_per_m(nominal.x, self.bandwidth_rad_s))
        self.kp_y = (as_float("kp_y", kp_y, positive=True) if kp_y is not None
                     else position_gain_V_per_m(nominal.y, self.bandwidth_rad_s))
        self.u_max_x = float(nominal.x.u_max)
        self.u_max_y = float(nominal.y.u_max)

    def update(self, t_s: float, ref: Reference, meas: Measurement) -> tuple[float, ...]:
        ux = self.kp_x * (ref.x - meas.x)
        uy = self.kp_y * (ref.y - meas.y)
        lim = self.u_max_x
        ux = lim if ux > lim else (-lim if ux < -lim else ux)
        lim = self.u_max_y
        uy = lim if uy > lim else (-lim if uy < -lim else uy)
        return ux, uy

    def reset(self) -> None:
        """Stateless: nothing to reset."""

    def parameters(self) -> dict[str, Any]:
        return {"preset": self.preset, "sample_time_s": self.sample_time_s, "bandwidth_rad_s": self.bandwidth_rad_s,
                "kp_x": self.kp_x, "kp_y": self.kp_y}

    def axis_loop(self, axis: str) -> AxisLoop:
        """The linear loop of ``axis`` ("x" or "y") for analysis."""
        return AxisLoop(self.kp_x if axis == "x" else self.kp_y, 0.0, None, None, None)


class CrossCoupled(PositionLoop):
    """``ccc``: the position loop plus the cross-coupled controller of eq. 12-17 (eq. 17 corrected).

    ``u = Kp e + Gp ∘ (eps n)``; with the eq. 12 estimate ``eps = n·e``, so the correction is
    ``Gp ∘ (n nᵀ e)``: zero for an error along the path, ``Gp`` times the error across it.

    Parameters
    ----------
    ccc_gain_ratio : float
        ``Gp = ratio · Kp`` per axis unless ``gp_x``/``gp_y`` are given; default 1.
    gp_x, gp_y : float, optional
        CCC gains [V/m].
    contour_estimate : {"linear", "circular"}
        Eq. 12 (default for ``ccc``/``ccc_dob``) or the osculating circle.
    **kwargs
        Position-loop parameters (:class:`PositionLoop`).
    """

    signal_names = ("ccc_x", "ccc_y", "contour_estimate")
    preset = "ccc"
    default_contour_estimate = "linear"

    def __init__(self, sample_time_s: float, nominal: NominalPlant, *, ccc_gain_ratio: float = 1.0,
                 gp_x: float | None = None, gp_y: float | None = None,
                 contour_estimate: str | None = None, **kwargs: Any) -> None:
        super().__init__(sample_time_s, nominal, **kwargs)
        self.ccc_gain_ratio = as_float("ccc_gain_ratio", ccc_gain_ratio, minimum=0.0)
        self.gp_x = as_float("gp_x", gp_x, minimum=0.0) if gp_x is not None else self.ccc_gain_ratio * self.kp_x
        self.gp_y = as_float("gp_y", gp_y, minimum=0.0) if gp_y is not None else self.ccc_gain_ratio * self.kp_y
        self.contour_estimate = as_choice("contour_estimate", contour_estimate or self.default_contour_estimate,
                                          CONTOUR_ESTIMATES)
        self._circular = self.contour_estimate == "circular"

    def _feedback(self, ref: Reference, meas: Measurement) -> tuple[float, float, float, float, float]:
        """(position command x, y [V], CCC correction x, y [V], contour estimate [m])."""
        ex = ref.x - meas.x
        ey = ref.y - meas.y
        if self._circular:
            eps, nx, ny = circular_contour_error(ex, ey, ref.tx, ref.ty, ref.vx, ref.vy, ref.ax, ref.ay)
        else:
            nx = -ref.ty
            ny = ref.tx
            eps = nx * ex + ny * ey
        cx = self.gp_x * eps * nx
        cy = self.gp_y * eps * ny
        return self.kp_x * ex + cx, self.kp_y * ey + cy, cx, cy, eps

    def update(self, t_s: float, ref: Reference, meas: Measurement) -> tuple[float, ...]:
        ux, uy, cx, cy, eps = self._feedback(ref, meas)
        lim = self.u_max_x
        ux = lim if ux > lim else (-lim if ux < -lim else ux)
        lim = self.u_max_y
        uy = lim if uy > lim else (-lim if uy < -lim else uy)
        return ux, uy, cx, cy, eps

    def parameters(self) -> dict[str, Any]:
        return {**super().parameters(), "ccc_gain_ratio": self.ccc_gain_ratio, "gp_x": self.gp_x,
                "gp_y": self.gp_y, "contour_estimate": self.contour_estimate}

    def axis_loop(self, axis: str) -> AxisLoop:
        base = super().axis_loop(axis)
        return dataclasses.replace(base, gp_V_per_m=self.gp_x if axis == "x" else self.gp_y)


class CrossCoupledDob(CrossCoupled):
    """``ccc_dob``: ``ccc`` plus the position-loop disturbance observer (the paper's proposal).

    ``d_hat = Q·Pn^-1·y - Q·u`` in command units [V] (the input-equivalent disturbance, ``d/K``
    for a load torque d), ``u = sat(u_c - d_hat)`` with ``d_hat`` consistent with the applied ``u``.
    ``y`` is the table position from the linear scale (the paper's structure, ``dob_sensor =
    "table"``) or the motor encoder's angle times the lead (``"motor"``; ``"auto"`` takes the
    motor encoder when the measurement has one, else the scale).

    Parameters
    ----------
    tau_s : float
        Q-filter time constant [s] of the observer on the table scale; default 15 ms, robust to
        the screw's axial mode (docs/controllers.md).
    tau_motor_s : float
        Q-filter time constant [s] of the observer on the motor encoder; default 4 ms.
    dob_sensor : {"table", "motor", "auto"}
        The observer's position measurement; default "table".
    q_order, q_rel_degree : int
        N and r of eq. 10; default 4 and 2 (eq. 11). r >= 2.
    q_coefficients : sequence of float or str, optional
        ``a_1..a_N`` (comma-separated in ``--param``); binomial by default.
    dob_delay_steps : int
        Dead time of the plant's command [samples] that the observer's nominal model includes, ``Pn z^-d``:
        its command input is delayed by as much (default 0).
    dob_delay_steps_x, dob_delay_steps_y : int, optional
        The same for one axis (default ``dob_delay_steps``; ``cosim tune`` sets them from the identified dead
        times).
    **kwargs
        :class:`CrossCoupled` parameters.
    """

    signal_names = ("d_hat_x", "d_hat_y", "ccc_x", "ccc_y", "contour_estimate")
    preset = "ccc_dob"
    default_dob_sensor = "table"

    def __init__(self, sample_time_s: float, nominal: NominalPlant, *, tau_s: float = 0.015,
                 tau_motor_s: float = 0.004, dob_sensor: str | None = None, q_order: int = 4,
                 q_rel_degree: int = 2, q_coefficients: Any = None, dob_delay_steps: int = 0,
                 dob_delay_steps_x: int | None = None, dob_delay_steps_y: int | None = None, **kwargs: Any) -> None:
        super().__init__(sample_time_s, nominal, **kwargs)
        self.dob_delay_steps = as_int("dob_delay_steps", dob_delay_steps, minimum=0)
        self.dob_delay_steps_x = (self.dob_delay_steps if dob_delay_steps_x is None
                                  else as_int("dob_delay_steps_x", dob_delay_steps_x, minimum=0))
        self.dob_delay_steps_y = (self.dob_delay_steps if dob_delay_steps_y is None
                                  else as_int("dob_delay_steps_y", dob_delay_steps_y, minimum=0))
        self.dob_sensor = as_choice("dob_sensor", dob_sensor or self.default_dob_sensor, DOB_SENSORS)
        shape = dict(order=as_int("q_order", q_order, minimum=2),
                     relative_degree=as_int("q_rel_degree", q_rel_degree, minimum=2),
                     coefficients=as_coefficients("q_coefficients", q_coefficients))
        self.q_filter = UmenoHoriQ(tau_s=as_float("tau_s", tau_s, positive=True), **shape)
        self.q_filter_motor = UmenoHoriQ(tau_s=as_float("tau_motor_s", tau_motor_s, positive=True), **shape)
        table = self.dob_sensor in ("table", "auto")
        motor = self.dob_sensor in ("motor", "auto")
        dx, dy = self.dob_delay_steps_x, self.dob_delay_steps_y
        self.dob_x = DobAxis(self.q_filter, nominal.x, self.sample_time_s, dx) if table else None
        self.dob_y = DobAxis(self.q_filter, nominal.y, self.sample_time_s, dy) if table else None
        self.dob_motor_x = DobAxis(self.q_filter_motor, nominal.x, self.sample_time_s, dx) if motor else None
        self.dob_motor_y = DobAxis(self.q_filter_motor, nominal.y, self.sample_time_s, dy) if motor else None
        self._lead_x = nominal.x.lead_m_per_rad
        self._lead_y = nominal.y.lead_m_per_rad
        self._reset_observers()

    def _reset_observers(self) -> None:
        for dob in (self.dob_x, self.dob_y, self.dob_motor_x, self.dob_motor_y):
            if dob is not None:
                dob.reset()
        self.uses_motor_encoder: bool | None = None  # decided at the first sample
        self._step_x = self._step_y = None

    def _choose_sensor(self, meas: Measurement) -> None:
        """Pick the observers' measurement at the first sample (``auto``: motor encoder if present)."""
        has_motor = math.isfinite(meas.theta_x) and math.isfinite(meas.theta_y)
        if self.dob_sensor == "motor" and not has_motor:
            raise ConfigError("dob_sensor=motor needs a plant with motor angles (outputs theta_x, theta_y); "
                              "this one has none: use dob_sensor=table or auto")
        self.uses_motor_encoder = self.dob_sensor == "motor" or (self.dob_sensor == "auto" and has_motor)
        if self.dob_sensor == "auto" and not has_motor:
            log.warning("%s: the plant has no motor angle outputs (theta_x, theta_y), so the disturbance observer "
                        "runs on the table scale with tau_s = %g s instead of the motor encoder: expect larger "
                        "contour errors (map theta_x/theta_y in the plant file to use the motor encoder)",
                        self.preset, self.q_filter.tau_s)
        pair = (self.dob_motor_x, self.dob_motor_y) if self.uses_motor_encoder else (self.dob_x, self.dob_y)
        self._step_x, self._step_y = pair[0].step, pair[1].step

    def update(self, t_s: float, ref: Reference, meas: Measurement) -> tuple[float, ...]:
        if self.uses_motor_encoder is None:
            self._choose_sensor(meas)
        ucx, ucy, cx, cy, eps = self._feedback(ref, meas)
        if self.uses_motor_encoder:
            dx, ux = self._step_x(self._lead_x * meas.theta_x, ucx, self.u_max_x)
            dy, uy = self._step_y(self._lead_y * meas.theta_y, ucy, self.u_max_y)
        else:
            dx, ux = self._step_x(meas.x, ucx, self.u_max_x)
            dy, uy = self._step_y(meas.y, ucy, self.u_max_y)
        return ux, uy, dx, dy, cx, cy, eps

    def reset(self) -> None:
        self._reset_observers()

    def parameters(self) -> dict[str, Any]:
        q = self.q_filter
        return {**super().parameters(), "tau_s": q.tau_s, "tau_motor_s": self.q_filter_motor.tau_s,
                "dob_sensor": self.dob_sensor, "dob_sensor_used": self.dob_sensor_used, "q_order": q.order,
                "q_rel_degree": q.relative_degree, "q_coefficients": list(q.coefficients),
                "dob_delay_steps": self.dob_delay_steps, "dob_delay_steps_x": self.dob_delay_steps_x,
                "dob_delay_steps_y": self.dob_delay_steps_y}

    @property
    def dob_sensor_used(self) -> str | None:
        """The observer's measurement actually used: "motor" or "table" (None before the first sample)."""
        if self.uses_motor_encoder is None:
            return None
        return "motor" if self.uses_motor_encoder else "table"

    def axis_loop(self, axis: str) -> AxisLoop:
        """The loop as it runs on a plant with a motor encoder (``auto`` uses it)."""
        motor = self.dob_sensor in ("motor", "auto")
        dob = (self.dob_motor_x if axis == "x" else self.dob_motor_y) if motor else \
            (self.dob_x if axis == "x" else self.dob_y)
        return dataclasses.replace(super().axis_loop(axis), y_num=dob.y_num, u_num=dob.u_num, den=dob.den,
                                   observer_sensor="motor" if motor else "table")


class TwoDof(CrossCoupledDob):
    """``2dof``: model-based feedforward + dual-feedback DOB + CCC with the circular contour estimate.

    ``u = sat(u_ff + u_fric + Kp e + Gp ∘ (eps n) - d_hat)`` per axis, with

    * ``u_ff = (Jn a + Bn v) / (Kn lead)`` from the reference velocity and acceleration, optionally
      advanced by ``ff_advance_steps`` samples;
    * ``u_fric = lead F_hat / Kn``: the friction the plant knowledge states (``nominal.mechanics``:
      Coulomb, static and Stribeck, pre-sliding travel, viscous friction beyond Bn) along the reference
      (:func:`friction_feedforward`), applied outside the observer's command input;
    * dual feedback: the position loop and CCC on the table scale, the observer on the motor encoder
      (``dob_sensor = "auto"``; without motor angles it falls back to the scale, with a warning),
      whose input takes the scale's reading below ``1 / blend_time_s``;
    * with ``compliance_ff``, the observer's motor-encoder input is the table position predicted from
      the motor, ``lead θ - delta_hat``, ``delta_hat = F / k + (b / 2) F / sqrt(F^2 + F_b^2)``, with
      ``F = m a_ref + F_hat`` the force the screw transmits (moving mass m, screw stiffness k and
      backlash b from the plant knowledge).

    Every mechanical number comes from ``nominal.mechanics`` (the plant file's ``[mechanics]``, or
    ``--nominal``), or from a controller parameter of the same name, which overrides it. A term whose
    numbers are unknown is off; :meth:`parameters` records each term, on or off, with its numbers.

    Parameters
    ----------
    ff_advance_steps : float
        How far ahead [samples] the feedforward evaluates the reference; default 0.
    ff_advance_steps_x, ff_advance_steps_y : float, optional
        The same for one axis (default ``ff_advance_steps``): an axis with more dead time needs more advance for
        both axes to lag the reference equally (``cosim tune`` sets them from the identified dead times).
    feedforward : bool
        The model feedforward ``u_ff``; default on.
    friction_ff : bool or "auto"
        Friction feedforward: "auto" (default) on for each axis whose Coulomb (or static) friction is
        known and non-zero; true requires it; false off.
    spring_ff : bool or "auto"
        Feedforward of a spring to ground, ``lead k (r - r_0) / Kn`` with ``k`` the ground stiffness and ``r_0``
        the reference's first position (where the plant rests at the start): "auto" (default) on for each axis
        whose ground stiffness is known and non-zero; true requires it; false off. Applied outside the observer's
        command input, like the friction feedforward.
    compliance_ff : bool or "auto"
        Compensate the screw deflection and backlash in the motor-encoder observer: "auto" (default)
        on for each axis whose moving mass and screw stiffness are known; true requires them; false off.
    coulomb_friction_x_N, static_friction_x_N, stribeck_velocity_x_m_s, viscous_friction_x_N_s_m, moving_mass_x_kg, screw_stiffness_x_N_m, backlash_x_m, presliding_travel_x_m : float
        (and ``_y``) Override the plant knowledge's number (:mod:`cosim.control.mechanics`).
    backlash_force_N : float
        Force ``F_b`` over which the backlash compensation turns over [N]; default 2.
    blend_time_s : float
        Time constant [s] of the complementary blend of the scale into the motor-encoder observer;
        default 0.02; 0 = motor encoder only.
    contour_estimate : {"linear", "circular"}
        Default "circular".
    **kwargs
        :class:`CrossCoupledDob` parameters (``dob_sensor`` default "auto").

    Raises
    ------
    ConfigError
        A parameter out of range, or ``friction_ff``/``compliance_ff`` = true without the numbers they need.
    """

    signal_names = ("u_ff_x", "u_ff_y", "d_hat_x", "d_hat_y", "ccc_x", "ccc_y", "contour_estimate")
    preset = "2dof"
    default_contour_estimate = "circular"
    default_dob_sensor = "auto"

    def __init__(self, sample_time_s: float, nominal: NominalPlant, *, ff_advance_steps: float = 0.0,
                 ff_advance_steps_x: float | None = None, ff_advance_steps_y: float | None = None,
                 feedforward: bool = True, friction_ff: Any = "auto", compliance_ff: Any = "auto",
                 spring_ff: Any = "auto",
                 backlash_force_N: float = 2.0, blend_time_s: float = 0.02, deflection_ff: Any = True,
                 **kwargs: Any) -> None:
        overrides = {k: kwargs.pop(k) for k in list(kwargs) if is_table_key(k)}
        super().__init__(sample_time_s, nominal, **kwargs)
        self.ff_advance_steps = as_float("ff_advance_steps", ff_advance_steps, minimum=0.0)
        self.ff_advance_steps_x = (self.ff_advance_steps if ff_advance_steps_x is None
                                   else as_float("ff_advance_steps_x", ff_advance_steps_x, minimum=0.0))
        self.ff_advance_steps_y = (self.ff_advance_steps if ff_advance_steps_y is None
                                   else as_float("ff_advance_steps_y", ff_advance_steps_y, minimum=0.0))
        self.feedforward = as_bool("feedforward", feedforward)
        self.friction_ff = as_switch("friction_ff", friction_ff)
        self.compliance_ff = as_switch("compliance_ff", compliance_ff)
        self.backlash_force_N = as_float("backlash_force_N", backlash_force_N, positive=True)
        self.deflection_ff = as_bool("deflection_ff", deflection_ff)
        self.mechanics_overrides = {k: as_float(k, v, minimum=0.0) for k, v in overrides.items()}
        try:
            self.mechanics = nominal.mechanics.updated(self.mechanics_overrides, "controller parameter")
        except ConfigError as exc:
            raise ConfigError(str(exc)) from None
        self.terms = {axis: plan_compensation(axis, getattr(self.mechanics, axis), self.friction_ff,
                                              self.compliance_ff, self.backlash_force_N)
                      for axis in ("x", "y")}
        on = 1.0 if self.feedforward else 0.0
        self._ff_acc_x, self._ff_vel_x = (on * c for c in _inverse_plant_gains(nominal.x))
        self._ff_acc_y, self._ff_vel_y = (on * c for c in _inverse_plant_gains(nominal.y))
        self._fric_gain_x = nominal.x.lead_m_per_rad / nominal.x.K
        self._fric_gain_y = nominal.y.lead_m_per_rad / nominal.y.K
        tx, ty = self.terms["x"], self.terms["y"]
        self._friction_on = tx.friction_on or ty.friction_on
        self.spring_ff = as_switch("spring_ff", spring_ff)
        self._spring_gain_x, self._spring_gain_y = (self._spring_gain(a, self.spring_ff) for a in ("x", "y"))
        self._spring_on = bool(self._spring_gain_x or self._spring_gain_y)
        self._compliance_on = tx.compliance_on or ty.compliance_on
        self._advance_s = self.ff_advance_steps * self.sample_time_s
        self._advance_x_s = self.ff_advance_steps_x * self.sample_time_s
        self._advance_y_s = self.ff_advance_steps_y * self.sample_time_s
        self._advancing = bool(self.ff_advance_steps_x or self.ff_advance_steps_y)
        self.blend_time_s = as_float("blend_time_s", blend_time_s, minimum=0.0)
        self._blend_alpha = (self.sample_time_s / (self.blend_time_s + self.sample_time_s)
                             if self.blend_time_s > 0.0 else 0.0)
        self.reset()

    def _spring_gain(self, axis: str, switch: Any) -> float:
        """Command per metre of reference travel [V/m] of the spring feedforward of ``axis`` (0: off)."""
        k = getattr(self.mechanics, axis).ground_stiffness
        if switch is True and not k:
            raise ConfigError(f"spring_ff=true needs the {axis} axis's ground stiffness: state ground_stiffness_{axis}"
                              "_N_m in the plant file's [mechanics], with --nominal, or as a controller parameter")
        if switch is False or not k:
            return 0.0
        return getattr(self, f"_fric_gain_{axis}") * float(k)

    def reset(self) -> None:
        super().reset()
        self._x_rest = self._y_rest = math.nan
        self._ax_prev = math.nan
        self._ay_prev = math.nan
        self._blend_x = self._blend_y = math.nan
        self._friction_x = self.terms["x"].friction_model()
        self._friction_y = self.terms["y"].friction_model()
        motion = 1.0 if self.deflection_ff else 0.0
        self._deflection_x = deflection_feedforward(self.terms["x"], self.sample_time_s,
                                                    motion * self._ff_acc_x, motion * self._ff_vel_x)
        self._deflection_y = deflection_feedforward(self.terms["y"], self.sample_time_s,
                                                    motion * self._ff_acc_y, motion * self._ff_vel_y)

    def update(self, t_s: float, ref: Reference, meas: Measurement) -> tuple[float, ...]:
        if self.uses_motor_encoder is None:
            self._choose_sensor(meas)
        ax, ay = ref.ax, ref.ay
        vx, vy = ref.vx, ref.vy
        if self._friction_on:
            fx = self._friction_x(ref.x, vx)
            fy = self._friction_y(ref.y, vy)
        else:
            fx = fy = 0.0
        if self._advancing:  # evaluate the reference ff_advance_steps_x/_y samples ahead
            if self._ax_prev != self._ax_prev:  # first sample: no acceleration history yet
                self._ax_prev, self._ay_prev = ax, ay
            vx += ax * self._advance_x_s
            vy += ay * self._advance_y_s
            ax, ay, self._ax_prev, self._ay_prev = (ax + (ax - self._ax_prev) * self.ff_advance_steps_x,
                                                    ay + (ay - self._ay_prev) * self.ff_advance_steps_y, ax, ay)
        ffx = self._ff_acc_x * ax + self._ff_vel_x * vx
        ffy = self._ff_acc_y * ay + self._ff_vel_y * vy
        ufx = self._fric_gain_x * fx
        ufy = self._fric_gain_y * fy
        if self._spring_on:
            if self._x_rest != self._x_rest:  # first sample: the plant rests where the reference starts
                self._x_rest, self._y_rest = ref.x, ref.y
            ufx += self._spring_gain_x * (ref.x - self._x_rest)
            ufy += self._spring_gain_y * (ref.y - self._y_rest)
        ucx, ucy, cx, cy, eps = self._feedback(ref, meas)
        if self._compliance_on:
            deflection_x, u = self._deflection_x(ref.x, ref.vx, ref.ax, fx)
            ufx += u
            deflection_y, u = self._deflection_y(ref.y, ref.vy, ref.ay, fy)
            ufy += u
        if self.uses_motor_encoder:
            yx = self._lead_x * meas.theta_x
            yy = self._lead_y * meas.theta_y
            if self._compliance_on:
                yx -= deflection_x
                yy -= deflection_y
            alpha = self._blend_alpha
            if alpha:
                bx, by = self._blend_x, self._blend_y
                if bx != bx:
                    bx, by = meas.x - yx, meas.y - yy
                bx += alpha * (meas.x - yx - bx)
                by += alpha * (meas.y - yy - by)
                self._blend_x, self._blend_y = bx, by
                yx += bx
                yy += by
        else:
            yx, yy = meas.x, meas.y
        dx, ux = self._step_x(yx, ucx + ffx, self.u_max_x, ufx)
        dy, uy = self._step_y(yy, ucy + ffy, self.u_max_y, ufy)
        return ux, uy, ffx + ufx, ffy + ufy, dx, dy, cx, cy, eps

    def parameters(self) -> dict[str, Any]:
        return {**super().parameters(), "ff_advance_steps": self.ff_advance_steps,
                "ff_advance_steps_x": self.ff_advance_steps_x, "ff_advance_steps_y": self.ff_advance_steps_y,
                "feedforward": self.feedforward,
                "friction_ff": self.friction_ff, "compliance_ff": self.compliance_ff, "spring_ff": self.spring_ff,
                "spring_ff_V_per_m": {"x": self._spring_gain_x, "y": self._spring_gain_y},
                "backlash_force_N": self.backlash_force_N, "deflection_ff": self.deflection_ff,
                "blend_time_s": self.blend_time_s,
                "mechanics_used": self.mechanics.to_table(), "mechanics_overridden": sorted(self.mechanics_overrides),
                "compensation": {axis: term.describe() for axis, term in self.terms.items()}}

    def axis_loop(self, axis: str) -> AxisLoop:
        loop = super().axis_loop(axis)
        if loop.observer_sensor != "motor":
            return loop
        return dataclasses.replace(loop, blend_alpha=self._blend_alpha)


def _inverse_plant_gains(axis: NominalAxis) -> tuple[float, float]:
    """Feedforward gains of ``Pn^-1``: command per table acceleration [V s^2/m] and per velocity [V s/m]."""
    scale = 1.0 / (axis.K * axis.lead_m_per_rad)
    return axis.J * scale, axis.B * scale

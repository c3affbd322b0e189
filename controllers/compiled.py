"""The presets in the form the compiled loop runs them (``src/cosim/native/fast_loop.c``).

:func:`compiled_form` returns the numbers of a preset controller (gains, limits, observer filters)
for the exact preset classes and option combinations that the C code implements operation for
operation, and ``None`` for everything else (user controllers, subclasses), which then
runs in Python. ``tests/test_fast_loop.py`` runs both on every combination accepted here and
requires identical results.
"""

from __future__ import annotations

import dataclasses
import functools
import math

from cosim.control.controller import Controller, Measurement

from . import _blocks, presets
from .presets import CrossCoupled, CrossCoupledDob, PositionLoop, TwoDof


#: The Python code that each compiled preset transcribes (what runs per sample).
TRANSCRIBED = {
    "p": (presets.PositionLoop.update,),
    "ccc": (presets.CrossCoupled.update, presets.CrossCoupled._feedback, presets.circular_contour_error),
    "ccc_dob": (presets.CrossCoupledDob.update, presets.CrossCoupledDob._choose_sensor,
                presets.CrossCoupled._feedback, presets.circular_contour_error, _blocks.DobAxis.reset,
                _blocks._dob_step_order4, _blocks._dob_step_any_order),
    "2dof": (presets.TwoDof.update, presets.TwoDof.reset, presets.CrossCoupledDob._choose_sensor,
             presets.CrossCoupled._feedback, presets.circular_contour_error, _blocks.DobAxis.reset,
             _blocks._dob_step_order4, _blocks._dob_step_any_order, _blocks.friction_feedforward,
             _blocks.AxisCompensation.friction_model, _blocks.AxisCompensation.deflection_m,
             _blocks.deflection_feedforward),
}
#: Fingerprints of that code as fast_loop.c transcribes it (:func:`fingerprint`). A change to the Python
#: code changes its fingerprint, and the preset then runs in Python until fast_loop.c has the same change
#: and the fingerprint here is updated (tests/test_fast_loop.py says which).
TRANSCRIBED_FINGERPRINTS = {
    "p": "ab3b10b0e6863ef9",
    "ccc": "944da4590ecaf117",
    "ccc_dob": "1d3762e520f90bcb",
    "2dof": "e88e6652a106ca0c",  # per-axis advance and spring feedforward: _two_dof_form declines them
}


@dataclasses.dataclass(frozen=True)
class ObserverFilter:
    """One axis of :class:`controllers._blocks.DobAxis`: ``Q·Pn^-1`` numerator ``f``, ``Q`` numerator
    ``q``, denominator ``a`` (powers of ``z^-1``) and ``gain = 1 / (1 - q[0])``."""

    f: tuple[float, ...]
    q: tuple[float, ...]
    a: tuple[float, ...]
    gain: float


@dataclasses.dataclass(frozen=True)
class TwoDofAxisForm:
    """One axis of :class:`controllers.presets.TwoDof`'s feedforward and compensation as numbers.

    ``friction`` holds :func:`controllers._blocks.friction_feedforward`'s constants (Coulomb force,
    Stribeck excess, ``1/v_s^2``, ``sigma0``, viscous coefficient), ``None`` when the term is off.
    """

    ff_acc: float
    ff_vel: float
    fric_gain: float
    friction: tuple[float, float, float, float, float] | None
    compliance_on: bool
    mass: float
    stiffness: float
    backlash: float
    backlash_force2: float
    defl_acc: float
    defl_vel: float


@dataclasses.dataclass(frozen=True)
class TwoDofForm:
    """The 2dof preset's terms beyond ``ccc_dob`` (fields as in ``cosim_controller``, fast_loop.c)."""

    friction_on: bool
    compliance_on: bool
    ff_advance_steps: float
    advance_s: float
    blend_alpha: float
    T: float
    half_T2: float
    inv_T2: float
    inv_2T: float
    axes: tuple[TwoDofAxisForm, TwoDofAxisForm]


@dataclasses.dataclass(frozen=True)
class CompiledForm:
    """A preset as numbers for the compiled loop (fields as in ``cosim_controller``, fast_loop.c)."""

    kind: str  # "p", "ccc", "ccc_dob" or "2dof"
    n_values: int
    kp_x: float
    kp_y: float
    u_max_x: float
    u_max_y: float
    gp_x: float = 0.0
    gp_y: float = 0.0
    circular: bool = False
    dob_sensor: str = "table"
    lead_x: float = 0.0
    lead_y: float = 0.0
    table: tuple[ObserverFilter, ObserverFilter] | None = None
    motor: tuple[ObserverFilter, ObserverFilter] | None = None
    two_dof: TwoDofForm | None = None
    controller: Controller | None = dataclasses.field(default=None, compare=False, repr=False)

    def synchronise(self, uses_motor_encoder: bool | None) -> None:
        """Tell the Python preset what the compiled one decided at its first sample (which sensor the
        observer uses), so that its warnings and ``parameters()`` are those of a Python run."""
        if (self.kind not in ("ccc_dob", "2dof") or uses_motor_encoder is None or self.controller is None
                or self.controller.uses_motor_encoder is not None):
            return
        theta = 0.0 if uses_motor_encoder else math.nan
        self.controller._choose_sensor(Measurement(theta_x=theta, theta_y=theta))

    def refusal(self) -> Exception:
        """The error the Python preset raises at its first sample when the plant lacks what it needs."""
        try:
            self.controller._choose_sensor(Measurement(theta_x=math.nan, theta_y=math.nan))
        except Exception as exc:  # the preset's own ConfigError
            return exc
        return RuntimeError("the compiled controller refused a sample the Python preset accepts")


def _filter(dob) -> ObserverFilter:
    f = tuple(float(c) for c in dob.y_num)
    q = tuple(float(c) for c in dob.u_num)
    a = tuple(float(c) for c in dob.den)
    return ObserverFilter(f, q, a, 1.0 / (1.0 - q[0]))


@functools.lru_cache(maxsize=None)
def fingerprint(preset: str) -> str:
    """A hash of the syntax of the Python code the compiled ``preset`` transcribes (comments and docstrings
    left out)."""
    from cosim import native

    return native.code_fingerprint(TRANSCRIBED[preset])


@functools.lru_cache(maxsize=None)
def transcription_current(preset: str) -> bool:
    """Whether fast_loop.c transcribes the present Python code of ``preset``
    (:func:`cosim.native.transcription_current`: a positive answer is remembered in the native cache folder)."""
    from cosim import native

    return native.transcription_current(f"preset {preset}", tuple(TRANSCRIBED[preset]),
                                        TRANSCRIBED_FINGERPRINTS[preset])


def compiled_form(controller: Controller | None) -> CompiledForm | None:
    """The compiled form of ``controller``, or ``None`` if the compiled loop does not implement it exactly."""
    form = _form(controller)
    if form is None or not transcription_current(form.kind):
        return None
    return form


def _form(controller: Controller | None) -> CompiledForm | None:
    kind = type(controller)
    if kind is PositionLoop:
        return CompiledForm("p", 2, controller.kp_x, controller.kp_y, controller.u_max_x, controller.u_max_y,
                            controller=controller)
    if kind is CrossCoupled:
        return CompiledForm("ccc", 5, controller.kp_x, controller.kp_y, controller.u_max_x, controller.u_max_y,
                            controller.gp_x, controller.gp_y, controller._circular, controller=controller)
    if kind is TwoDof:
        return _two_dof_form(controller)
    if kind is CrossCoupledDob:
        c = controller
        table = (_filter(c.dob_x), _filter(c.dob_y)) if c.dob_x is not None else None
        motor = (_filter(c.dob_motor_x), _filter(c.dob_motor_y)) if c.dob_motor_x is not None else None
        return CompiledForm("ccc_dob", 7, c.kp_x, c.kp_y, c.u_max_x, c.u_max_y, c.gp_x, c.gp_y, c._circular,
                            c.dob_sensor, c._lead_x, c._lead_y, table, motor, controller=c)
    return None


def _friction_constants(term) -> tuple[float, float, float, float, float] | None:
    """What :func:`controllers._blocks.friction_feedforward` derives from the axis's numbers (None: off)."""
    if not term.friction_on:
        return None
    coulomb_N, static_N, stribeck_m_s = term.coulomb_N, term.static_N, term.stribeck_m_s
    presliding_m = term.presliding_m
    excess = static_N - coulomb_N if stribeck_m_s else 0.0
    inv_vs2 = 1.0 / (stribeck_m_s * stribeck_m_s) if stribeck_m_s else 0.0
    sigma0 = coulomb_N / presliding_m if presliding_m > 0.0 and coulomb_N > 0.0 else math.inf
    return (float(coulomb_N), float(excess), float(inv_vs2), float(sigma0), float(term.viscous_N_s_m))


def _two_dof_form(c: TwoDof) -> CompiledForm | None:
    if c.dob_x is None and c.dob_motor_x is None:
        return None
    if c.ff_advance_steps_x != c.ff_advance_steps or c.ff_advance_steps_y != c.ff_advance_steps:
        return None  # the compiled loop has one advance for both axes
    if c._spring_on:
        return None  # and no spring feedforward
    motion = 1.0 if c.deflection_ff else 0.0
    axes = []
    for axis in ("x", "y"):
        term = c.terms[axis]
        compliance = term.compliance_on
        ff_acc, ff_vel = getattr(c, f"_ff_acc_{axis}"), getattr(c, f"_ff_vel_{axis}")
        axes.append(TwoDofAxisForm(
            ff_acc=ff_acc, ff_vel=ff_vel, fric_gain=getattr(c, f"_fric_gain_{axis}"),
            friction=_friction_constants(term), compliance_on=compliance,
            mass=float(term.mass_kg) if compliance else 0.0,
            stiffness=float(term.stiffness_N_m) if compliance else math.inf,
            backlash=float(term.backlash_m) if compliance else 0.0,
            backlash_force2=float(term.backlash_force_N ** 2),
            defl_acc=motion * ff_acc, defl_vel=motion * ff_vel))
    T = c.sample_time_s
    two = TwoDofForm(friction_on=bool(c._friction_on), compliance_on=bool(c._compliance_on),
                     ff_advance_steps=float(c.ff_advance_steps), advance_s=float(c._advance_s),
                     blend_alpha=float(c._blend_alpha), T=T, half_T2=0.5 * T * T, inv_T2=1.0 / (T * T),
                     inv_2T=0.5 / T, axes=(axes[0], axes[1]))
    table = (_filter(c.dob_x), _filter(c.dob_y)) if c.dob_x is not None else None
    motor = (_filter(c.dob_motor_x), _filter(c.dob_motor_y)) if c.dob_motor_x is not None else None
    return CompiledForm("2dof", 9, c.kp_x, c.kp_y, c.u_max_x, c.u_max_y, c.gp_x, c.gp_y, c._circular,
                        c.dob_sensor, c._lead_x, c._lead_y, table, motor, two, controller=c)

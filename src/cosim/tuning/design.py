"""The candidate designs of a preset on the identified plant, those that meet the margins, and the search among
them in simulation.

What is designed, and why (docs/tune.md):

* one position-loop bandwidth for both axes (the presets set each axis's gain from its own identified mass or
  inertia, so equal bandwidths give X and Y the same nominal servo lag and the circle stays a circle);
* the observer's Q filter (time constant on the sensor it uses, order and relative degree): the observer's
  bandwidth, limited by the resonance and the dead time through the margins;
* the CCC gain (it raises the loop gain across the path, so the across-path loop must meet the margins too);
* the feedforward advance of each axis (``2dof``): its dead time in samples, so that the feedforward arrives when
  the reference does and an axis with a dead time does not lag the other.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from cosim.control.nominal import NominalPlant
from cosim.identification.responses import MeasuredResponse
from cosim.tuning.margins import axis_margins
from cosim.tuning.model import AxisModel

#: Position-loop bandwidths tried [rad/s] (the span of the issue's sweep, 10-80 rad/s).
BANDWIDTHS_RAD_S = tuple(float(v) for v in np.round(np.geomspace(10.0, 80.0, 10), 1))
#: Observer time constants tried [s] (2-20 ms).
TAUS_S = (0.002, 0.0025, 0.003, 0.004, 0.005, 0.006, 0.008, 0.010, 0.012, 0.015, 0.020)
#: Q-filter shapes tried, (order N, relative degree r) of eq. 10: the preset's (4, 2) and three with less phase lag.
Q_SHAPES = ((4, 2), (3, 2), (3, 3), (2, 2))
#: CCC gain ratios tried (``Gp = ratio Kp``; 1 is the presets' default).
CCC_RATIOS = (0.5, 1.0, 2.0, 4.0)
#: Presets the tuner designs, and whether they have an observer and a feedforward.
PRESETS = {"p": (False, False), "ccc": (False, False), "ccc_dob": (True, False), "2dof": (True, True)}


@dataclasses.dataclass
class Candidate:
    """One design: the preset's parameters, its margins per axis, and its simulated figures once run."""

    params: dict[str, Any]
    margins: dict[str, dict[str, Any]] = dataclasses.field(default_factory=dict)
    simulated: dict[str, Any] | None = None

    @property
    def meets_margins(self) -> bool:
        return bool(self.margins) and all(m["meets"] for m in self.margins.values())

    @property
    def score(self) -> float:
        """Mean contour error of its simulated run [um]; inf when not run, failed or unhealthy."""
        s = self.simulated
        if not s or not s.get("healthy"):
            return float("inf")
        return float(s["contour_error_mean_um"])


@dataclasses.dataclass(frozen=True)
class PlantKnowledge:
    """What the design uses of the identification, per axis: the model, the measurement, the dead time [s]."""

    nominal: NominalPlant
    models: Mapping[str, AxisModel]
    measured: Mapping[str, MeasuredResponse | None]
    motor_encoder: bool
    sample_time_s: float

    @property
    def delay_steps(self) -> int:
        """The larger dead time of the two axes, in whole samples."""
        return max(m.delay_steps for m in self.models.values())


def observer_parameters(preset: str, knowledge: PlantKnowledge, tau_s: float, shape: tuple[int, int]
                        ) -> dict[str, Any]:
    """The observer's parameters: the time constant on the sensor it runs on (the motor encoder where there is one)."""
    sensor = "motor" if knowledge.motor_encoder else "table"
    key = "tau_motor_s" if sensor == "motor" else "tau_s"
    return {key: tau_s, "dob_sensor": sensor, "q_order": shape[0], "q_rel_degree": shape[1]}


def candidate_grid(preset: str, knowledge: PlantKnowledge) -> list[dict[str, Any]]:
    """Every first-stage design: bandwidth x CCC gain ratio x (observer time constant x Q shape), feedforward
    advance each axis's dead time in samples."""
    observer, feedforward = PRESETS[preset]
    fixed: dict[str, Any] = {}
    if observer:
        fixed.update(observer_delay_parameters(knowledge))
    if feedforward:
        fixed.update(advance_parameters(knowledge, 0.0))
    designs = []
    observers = ([observer_parameters(preset, knowledge, tau, shape) for shape in Q_SHAPES for tau in TAUS_S]
                 if observer else [{}])
    ratios = [{}] if preset == "p" else [{"ccc_gain_ratio": r} for r in CCC_RATIOS]
    for bandwidth, ratio, extra in itertools.product(BANDWIDTHS_RAD_S, ratios, observers):
        designs.append({"bandwidth_rad_s": bandwidth, **ratio, **extra, **fixed})
    return designs


def observer_delay_parameters(knowledge: PlantKnowledge) -> dict[str, int]:
    """The observer's nominal dead time of each axis, its identified dead time in samples (the observer then
    compares the position with the command as delayed as the plant's)."""
    return {f"dob_delay_steps_{a}": int(knowledge.models[a].delay_steps) for a in ("x", "y")}


def advance_parameters(knowledge: PlantKnowledge, extra_steps: float) -> dict[str, float]:
    """The feedforward advance of each axis: its dead time in samples plus ``extra_steps``."""
    return {f"ff_advance_steps_{a}": float(knowledge.models[a].delay_steps) + extra_steps for a in ("x", "y")}


def check_margins(preset: str, params: Mapping[str, Any], knowledge: PlantKnowledge) -> dict[str, dict[str, Any]]:
    """The margins of each axis of ``preset`` with ``params`` on the identified model and the measurement."""
    from cosim.controllers.loading import make_controller

    controller = make_controller(preset, knowledge.sample_time_s, knowledge.nominal, dict(params))
    return {axis: axis_margins(controller, axis, knowledge.models[axis], knowledge.measured.get(axis))
            for axis in ("x", "y")}


def _observer_key(params: Mapping[str, Any]) -> tuple:
    return tuple(sorted((k, v) for k, v in params.items() if k not in ("bandwidth_rad_s", "ccc_gain_ratio")))


def fastest(candidates: list[Candidate], by: Callable[[Mapping[str, Any]], Any]) -> list[Candidate]:
    """Of the designs that meet the margins, for each value of ``by(params)`` the one of the highest bandwidth."""
    best: dict[Any, Candidate] = {}
    for c in candidates:
        key = by(c.params)
        if c.meets_margins and (key not in best or
                                c.params["bandwidth_rad_s"] > best[key].params["bandwidth_rad_s"]):
            best[key] = c
    return list(best.values())


def sharpen_bandwidth(preset: str, candidate: Candidate, knowledge: PlantKnowledge, steps: int = 4) -> Candidate:
    """``candidate`` (which meets the margins) with the highest bandwidth below the next grid bandwidth that still
    meets them, by bisection in log bandwidth."""
    low = candidate
    grid = [b for b in BANDWIDTHS_RAD_S if b > candidate.params["bandwidth_rad_s"]]
    if not grid:
        return candidate
    high = grid[0]
    for _ in range(steps):
        middle = round(float(np.sqrt(low.params["bandwidth_rad_s"] * high)), 2)
        trial = Candidate({**low.params, "bandwidth_rad_s": middle})
        trial.margins = check_margins(preset, trial.params, knowledge)
        if trial.meets_margins:
            low = trial
        else:
            high = middle
    return low


def advance_refinements(preset: str, best: Candidate, knowledge: PlantKnowledge) -> list[dict[str, Any]]:
    """Designs ``best`` with half a sample and a sample more feedforward advance (the zero-order hold's half-sample
    lag, the sampling of the measurement)."""
    _, feedforward = PRESETS[preset]
    out = []
    if feedforward:
        out += [{**best.params, **advance_parameters(knowledge, extra)} for extra in (0.5, 1.0)]
    return out


Simulator = Callable[[Mapping[str, Any]], dict[str, Any]]

#: Steps of the local search: parameter -> factor by which a step moves it up or down.
LOCAL_STEPS = {"bandwidth_rad_s": 1.15, "tau_s": 1.3, "tau_motor_s": 1.3, "ccc_gain_ratio": 1.5,
               "blend_time_s": 2.0}
#: Bounds of the local search per parameter (the grid's span and a little beyond).
LOCAL_BOUNDS = {"bandwidth_rad_s": (5.0, 120.0), "tau_s": (0.001, 0.03), "tau_motor_s": (0.001, 0.03),
                "ccc_gain_ratio": (0.1, 8.0), "blend_time_s": (0.005, 0.2)}
#: The 2dof preset's blend time of the table scale into the motor-encoder observer [s] (its default).
DEFAULT_BLEND_TIME_S = 0.02
#: Most simulations the local search may spend (shared by its starts).
LOCAL_BUDGET = 45
#: How many designs the local search starts from.
LOCAL_STARTS = 3


def local_search(preset: str, start: Candidate, knowledge: PlantKnowledge, simulate: Simulator,
                 budget: int = LOCAL_BUDGET, objective: Callable[[Candidate], float] = lambda c: c.score
                 ) -> tuple[Candidate, list[Candidate]]:
    """A compass search in simulation from ``start``: each parameter of :data:`LOCAL_STEPS` that the design has
    (and, for ``2dof`` on the motor encoder, the blend time of the scale into the observer, which shapes the
    loop between the motor and the table) is moved up and down by its factor; a move is kept when its design
    meets the margins and its ``objective`` (default: the simulated mean contour error) is smaller. The steps
    halve (in log) when no move helps, until ``budget`` runs are spent.

    Returns
    -------
    (best, tried)
        The best design found (``start`` if none beat it) and every candidate tried.
    """
    best = start
    if preset == "2dof" and start.params.get("dob_sensor") == "motor" and "blend_time_s" not in start.params:
        best = dataclasses.replace(start, params={**start.params, "blend_time_s": DEFAULT_BLEND_TIME_S})
    tried: list[Candidate] = []
    steps = {k: v for k, v in LOCAL_STEPS.items() if k in best.params}
    runs = 0
    for _ in range(3):  # step sizes: the factors, their square roots, their fourth roots
        improved = True
        while improved and runs < budget:
            improved = False
            for key, factor in steps.items():
                for direction in (1.0, -1.0):
                    low, high = LOCAL_BOUNDS[key]
                    value = float(np.clip(best.params[key] * factor ** direction, low, high))
                    if value == best.params[key] or runs >= budget:
                        continue
                    trial = Candidate({**best.params, key: round(value, 6)})
                    trial.margins = check_margins(preset, trial.params, knowledge)
                    tried.append(trial)
                    if not trial.meets_margins:
                        continue
                    trial.simulated = simulate(trial.params)
                    runs += 1
                    if objective(trial) < objective(best):
                        best, improved = trial, True
                        break
        steps = {k: math.sqrt(v) for k, v in steps.items()}
    return best, tried


def checked_grid(preset: str, knowledge: PlantKnowledge) -> list[Candidate]:
    """The candidates of :func:`candidate_grid` with their margins, each design family (all but the bandwidth)
    checked from the lowest bandwidth up to the first that misses the margins (higher ones are left out)."""
    families: dict[tuple, list[Candidate]] = {}
    for params in candidate_grid(preset, knowledge):
        key = tuple(sorted((k, v) for k, v in params.items() if k != "bandwidth_rad_s"))
        families.setdefault(key, []).append(Candidate(params))
    checked = []
    for family in families.values():
        for c in sorted(family, key=lambda c: c.params["bandwidth_rad_s"]):
            c.margins = check_margins(preset, c.params, knowledge)
            checked.append(c)
            if not c.meets_margins:
                break
    return checked


def search(preset: str, knowledge: PlantKnowledge, simulate: Simulator,
           progress: Callable[[str], None] = lambda text: None) -> tuple[Candidate | None, list[Candidate]]:
    """Design ``preset`` for the plant: every candidate checked against the margins; simulated, the fastest design
    of each observer with the default CCC gain ratio, then for the three best observers the fastest design of each
    CCC gain ratio, then more feedforward advance on the best.

    ``simulate(params)`` runs the plant with those parameters and returns its figures (``healthy``,
    ``contour_error_mean_um``, ...).

    Returns
    -------
    (best, candidates)
        The best design that meets the margins and simulated healthy (``None``: none did), and every candidate
        tried, with its margins and, where run, its figures.
    """
    grid = checked_grid(preset, knowledge)
    default_ratio = [c for c in grid if c.params.get("ccc_gain_ratio", 1.0) == 1.0]
    first = [sharpen_bandwidth(preset, c, knowledge) for c in fastest(default_ratio, _observer_key)]
    progress(f"{sum(c.meets_margins for c in grid)} of {len(grid)} designs meet the margins; simulating the "
             f"fastest of each of {len(first)} observers")
    for c in first:
        c.simulated = simulate(c.params)
    ranked = sorted((c for c in first if np.isfinite(c.score)), key=lambda c: c.score)
    if not ranked:
        return None, grid
    chosen = {_observer_key(c.params) for c in ranked[:3]}
    second = [sharpen_bandwidth(preset, c, knowledge)
              for c in fastest([c for c in grid if _observer_key(c.params) in chosen],
                               lambda p: (_observer_key(p), p.get("ccc_gain_ratio")))
              if c.params.get("ccc_gain_ratio", 1.0) != 1.0]
    for c in second:
        c.simulated = simulate(c.params)
    best = min([*ranked, *second], key=lambda c: c.score)
    extra = [Candidate(p) for p in advance_refinements(preset, best, knowledge)]
    for c in extra:
        c.margins = check_margins(preset, c.params, knowledge)
        if c.meets_margins:
            c.simulated = simulate(c.params)
    progress(f"simulated {len(second)} CCC gains and {sum(c.simulated is not None for c in extra)} feedforward "
             "advances")
    best = min([best, *extra], key=lambda c: c.score)
    starts = local_starts([best, *ranked, *second, *extra])
    local: list[Candidate] = []
    for start in starts:
        found, tried = local_search(preset, start, knowledge, simulate, LOCAL_BUDGET // len(starts))
        local += tried
        best = min([best, found], key=lambda c: c.score)
    progress(f"local search from {len(starts)} designs: {sum(c.simulated is not None for c in local)} simulated, "
             f"best {best.score:.4g} um")
    return best, grid + first + second + extra + local


def local_starts(simulated: list[Candidate], count: int = LOCAL_STARTS) -> list[Candidate]:
    """Where the local search starts: the best simulated design of each Q-filter shape (the shape is not searched
    locally), the ``count`` best of them."""
    best: dict[Any, Candidate] = {}
    for c in simulated:
        key = (c.params.get("q_order"), c.params.get("q_rel_degree"))
        if math.isfinite(c.score) and (key not in best or c.score < best[key].score):
            best[key] = c
    return sorted(best.values(), key=lambda c: c.score)[:count]

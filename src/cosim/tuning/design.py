"""The candidate designs of a preset on the identified plant, those that meet the margins, and the search among
them in simulation.

What is designed, and why (docs/tune.md):

* one position-loop bandwidth for both axes (the presets set each axis's gain from its own identified mass or
  inertia, so equal bandwidths give X and Y the same nominal servo lag and the circle stays a circle);
* the observer's Q filter (time constant on the sensor it uses, order and relative degree): the observer's
  bandwidth, limited by the resonance and the dead time through the margins;
* the CCC gain (it raises the loop gain across the path, so the across-path loop must meet the margins too);
* the feedforward advance (``2dof``): the dead time in samples, so that the feedforward arrives when the reference
  does.
"""

from __future__ import annotations

import dataclasses
import itertools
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
#: Q-filter shapes tried, (order N, relative degree r) of eq. 10: the preset's (4, 2) and two with more phase.
Q_SHAPES = ((4, 2), (3, 2), (3, 3))
#: CCC gain ratios tried around the best design.
CCC_RATIOS = (0.0, 0.5, 1.0, 2.0, 4.0)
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
    """Every first-stage design: bandwidth x (observer time constant x Q shape), CCC gain ratio 1, feedforward
    advance the dead time in samples."""
    observer, feedforward = PRESETS[preset]
    fixed: dict[str, Any] = {}
    if feedforward:
        fixed["ff_advance_steps"] = float(knowledge.delay_steps)
    designs = []
    observers = ([observer_parameters(preset, knowledge, tau, shape) for shape in Q_SHAPES for tau in TAUS_S]
                 if observer else [{}])
    for bandwidth, extra in itertools.product(BANDWIDTHS_RAD_S, observers):
        designs.append({"bandwidth_rad_s": bandwidth, **extra, **fixed})
    return designs


def check_margins(preset: str, params: Mapping[str, Any], knowledge: PlantKnowledge) -> dict[str, dict[str, Any]]:
    """The margins of each axis of ``preset`` with ``params`` on the identified model and the measurement."""
    from cosim.controllers.loading import make_controller

    controller = make_controller(preset, knowledge.sample_time_s, knowledge.nominal, dict(params))
    return {axis: axis_margins(controller, axis, knowledge.models[axis], knowledge.measured.get(axis))
            for axis in ("x", "y")}


def frontier(candidates: list[Candidate]) -> list[Candidate]:
    """Of the designs that meet the margins, for each observer (time constant and shape) the one of the highest
    bandwidth: the fastest loop each observer allows."""
    best: dict[tuple, Candidate] = {}
    for c in candidates:
        if not c.meets_margins:
            continue
        key = tuple(sorted((k, v) for k, v in c.params.items() if k != "bandwidth_rad_s"))
        if key not in best or c.params["bandwidth_rad_s"] > best[key].params["bandwidth_rad_s"]:
            best[key] = c
    return list(best.values())


def refinements(preset: str, best: Candidate, knowledge: PlantKnowledge) -> list[dict[str, Any]]:
    """Second-stage designs around ``best``: other CCC gain ratios and feedforward advances."""
    observer, feedforward = PRESETS[preset]
    out = []
    if preset != "p":
        out += [{**best.params, "ccc_gain_ratio": r} for r in CCC_RATIOS if r != best.params.get("ccc_gain_ratio", 1.0)]
    if feedforward:
        d = float(knowledge.delay_steps)
        out += [{**best.params, "ff_advance_steps": a} for a in (d + 0.5, d + 1.0, max(d - 1.0, 0.0))
                if a != best.params.get("ff_advance_steps")]
    return out


Simulator = Callable[[Mapping[str, Any]], dict[str, Any]]


def search(preset: str, knowledge: PlantKnowledge, simulate: Simulator,
           progress: Callable[[str], None] = lambda text: None) -> tuple[Candidate | None, list[Candidate]]:
    """Design ``preset`` for the plant: every candidate checked against the margins, the fastest of each observer
    simulated, then the CCC gain and the feedforward advance refined around the best.

    ``simulate(params)`` runs the plant with those parameters and returns its figures (``healthy``,
    ``contour_error_mean_um``, ...).

    Returns
    -------
    (best, candidates)
        The best design that meets the margins and simulated healthy (``None``: none did), and every candidate
        tried, with its margins and, where run, its figures.
    """
    grid = [Candidate(p) for p in candidate_grid(preset, knowledge)]
    for c in grid:
        c.margins = check_margins(preset, c.params, knowledge)
    feasible = frontier(grid)
    progress(f"{sum(c.meets_margins for c in grid)} of {len(grid)} designs meet the margins; simulating "
             f"{len(feasible)}")
    for c in feasible:
        c.simulated = simulate(c.params)
    ranked = sorted((c for c in feasible if np.isfinite(c.score)), key=lambda c: c.score)
    if not ranked:
        return None, grid
    best = ranked[0]
    extra = [Candidate(p) for p in refinements(preset, best, knowledge)]
    for c in extra:
        c.margins = check_margins(preset, c.params, knowledge)
        if c.meets_margins:
            c.simulated = simulate(c.params)
    progress(f"refined the CCC gain and the feedforward advance: {sum(c.simulated is not None for c in extra)} runs")
    best = min([best, *extra], key=lambda c: c.score)
    return best, grid + extra

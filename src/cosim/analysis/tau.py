"""Choosing the Q filter's tau: stability, robustness and encoder-noise gain of each candidate."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

import numpy as np

from cosim.control.nominal import NominalPlant

#: J and B scale factors of the plotted plant family.
PLANT_SCALES = (0.8, 1.0, 1.2, 1.5)
_NOMINAL_KEYS = {"J_x", "J_y", "B_x", "B_y", "K_x", "K_y", "lead_m_per_rad", "lead_mm_per_rev", "u_max"}
from cosim.analysis.loops import discrete_loop
from cosim.analysis.robustness import compliance_stability, contiguous_range, inertia_stability_range
from cosim.analysis.two_mass import TwoMassAxis


@dataclasses.dataclass
class TauCandidate:
    """Figures of one tau (per axis, the worse axis reported)."""

    tau_s: float
    q_bandwidth_Hz: float
    command_step_per_count_V: float
    command_noise_rms_V: float
    position_noise_rms_m: float
    stable_inertia_range: tuple[float, float] | None
    acceptable: bool
    stable_stiffness_range: tuple[float, float] | None = None


def evaluate_tau(controller: Any, nominal: NominalPlant, encoder_resolution_m: float, noise_budget_V: float,
                 inertia_range: tuple[float, float], screws: dict[str, TwoMassAxis] | None = None,
                 stiffness_range: tuple[float, float] = (0.5, 2.0)) -> TauCandidate:
    """Noise on the command from the encoder, and robust stability over J/Jn, of one controller.

    With ``screws``, the loop must also be stable on the two-mass plant for every screw stiffness
    from ``stiffness_range[0]`` to ``stiffness_range[1]`` times the identified one (the mode's
    frequency over sqrt of that range) at half the identified damping.
    """
    ratios = np.unique(np.concatenate([np.geomspace(0.1, 10.0, 41), inertia_range]))
    needed = (ratios >= inertia_range[0]) & (ratios <= inertia_range[1])
    q_rms = encoder_resolution_m / math.sqrt(12.0)
    step_v = noise_v = pos_noise = 0.0
    stable_all = True
    lo_hi: tuple[float, float] | None = (0.0, math.inf)
    for name, axis in (("x", nominal.x), ("y", nominal.y)):
        for across in (False, True):
            loop = discrete_loop(controller, name, axis, across_path=across)
            step, h2 = loop.noise_to_command()
            step_v = max(step_v, step * encoder_resolution_m)
            noise_v = max(noise_v, h2 * q_rms)
            t_resp = loop.responses(np.linspace(1e-3, math.pi / loop.sample_time_s, 2000))["T"]
            pos_noise = max(pos_noise, q_rms * math.sqrt(np.mean(np.abs(t_resp) ** 2)))
            rs = inertia_stability_range(controller, name, axis, ratios, across_path=across, small_gain=False)
            stable_all &= bool(np.all(rs["stable"][needed]))
            rng = contiguous_range(ratios, rs["stable"])
            lo_hi = None if (rng is None or lo_hi is None) else (max(lo_hi[0], rng[0]), min(lo_hi[1], rng[1]))
    stiffness_ok: tuple[float, float] | None = None
    if screws is not None:
        scales = np.unique(np.concatenate([np.geomspace(0.1, 10.0, 21), stiffness_range]))
        cs = compliance_stability(controller, nominal, screws, scales, damping_scale=0.5)
        ok = np.logical_and.reduce([cs[n]["spectral_radius"] < 1.0 for n in ("x", "y")])
        stiffness_ok = contiguous_range(scales, ok)
        inside = (scales >= stiffness_range[0]) & (scales <= stiffness_range[1])
        stable_all &= bool(np.all(ok[inside]))
    q_filter = observer_q_filter(controller)
    q_bw = q_filter.bandwidth_rad_s() / (2 * math.pi)
    return TauCandidate(float(q_filter.tau_s), q_bw, step_v, noise_v, pos_noise, lo_hi,
                        stable_all and noise_v <= noise_budget_V, stiffness_ok)


def observer_q_filter(controller: Any) -> Any:
    """The Q filter of the observer the controller runs with a motor encoder present (see ``axis_loop``)."""
    motor = controller.axis_loop("x").observer_sensor == "motor"
    return controller.q_filter_motor if motor else controller.q_filter


def tau_study(make: Callable[[float], Any], nominal: NominalPlant, encoder_resolution_m: float,
              taus_s: np.ndarray, noise_budget_V: float, inertia_range: tuple[float, float],
              screws: dict[str, TwoMassAxis] | None = None, stiffness_range: tuple[float, float] = (0.5, 2.0),
              progress: Any = None) -> tuple[list[TauCandidate], TauCandidate | None]:
    """Evaluate a grid of tau and find the smallest acceptable one.

    The suggestion is refined by bisection between the last unacceptable and the first acceptable
    grid point, to 1 % in tau. ``progress`` (a :class:`cosim.results.progress.Progress`) advances
    by one per evaluated tau.

    Returns
    -------
    (grid, suggestion) : list of TauCandidate, TauCandidate or None
    """
    def evaluate(tau: float) -> TauCandidate:
        candidate = evaluate_tau(make(tau), nominal, encoder_resolution_m, noise_budget_V, inertia_range, screws,
                                 stiffness_range)
        if progress is not None:
            progress.advance(tau_ms=f"{tau * 1e3:.3g}")
        return candidate

    grid = [evaluate(float(tau)) for tau in taus_s]
    first = next((i for i, c in enumerate(grid) if c.acceptable), None)
    if first is None:
        return grid, None
    best = grid[first]
    if first > 0:
        lo, hi = grid[first - 1].tau_s, best.tau_s
        if progress is not None:
            progress.add_total(math.ceil(math.log2(math.log(hi / lo) / math.log(1.01))))
        while hi / lo > 1.01:
            mid = math.sqrt(lo * hi)
            candidate = evaluate(mid)
            if candidate.acceptable:
                hi, best = mid, candidate
            else:
                lo = mid
    return grid, best

"""Robust stability: the ranges of screw stiffness and of J/Jn over which the discrete loop stays stable."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from cosim.control.nominal import NominalAxis, NominalPlant

#: J and B scale factors of the plotted plant family.
PLANT_SCALES = (0.8, 1.0, 1.2, 1.5)
_NOMINAL_KEYS = {"J_x", "J_y", "B_x", "B_y", "K_x", "K_y", "lead_m_per_rad", "lead_mm_per_rev", "u_max"}
from cosim.analysis.loops import discrete_loop
from cosim.analysis.two_mass import TwoMassAxis

#: J and B scale factors of the plotted plant family.
PLANT_SCALES = (0.8, 1.0, 1.2, 1.5)


def compliance_stability(controller: Any, nominal: NominalPlant, screws: dict[str, TwoMassAxis],
                         stiffness_scales: np.ndarray, damping_scale: float = 1.0) -> dict[str, Any]:
    """Spectral radius of the loop on the two-mass plant, over scaled screw stiffness (worse of along/across).

    Returns
    -------
    dict
        Per axis name: ``spectral_radius`` array over ``stiffness_scales`` and ``mode_Hz`` (the
        first axial mode at each scale).
    """
    result: dict[str, Any] = {}
    for name in ("x", "y"):
        axis = getattr(nominal, name)
        radius, modes = [], []
        for scale in stiffness_scales:
            screw = screws[name].scaled(float(scale), damping_scale)
            radius.append(max(discrete_loop(controller, name, axis, across_path=across, screw=screw).spectral_radius()
                              for across in (False, True)))
            modes.append(screw.mode_frequency_Hz(axis))
        result[name] = {"spectral_radius": np.array(radius), "mode_Hz": np.array(modes)}
    return result


def inertia_stability_range(controller: Any, axis_name: str, nominal_axis: NominalAxis,
                            ratios: np.ndarray, *, across_path: bool = False, small_gain: bool = True
                            ) -> dict[str, Any]:
    """Closed-loop stability over J/Jn (B kept): exact (poles) and guaranteed (small gain).

    Returns
    -------
    dict
        ``stable``: bool array per ratio (all poles inside the unit circle);
        ``small_gain``: bool array, ``max_w |Delta_m T_nominal| < 1`` (only if ``small_gain``);
        ``spectral_radius``: array.
    """
    nominal_loop = discrete_loop(controller, axis_name, nominal_axis, across_path=across_path)
    omega = np.linspace(1e-3, math.pi / controller.sample_time_s, 4000)
    nominal_resp = nominal_loop.responses(omega) if small_gain else None
    radius, passes = [], []
    for ratio in ratios:
        plant = dataclasses.replace(nominal_axis, J=nominal_axis.J * float(ratio))
        loop = discrete_loop(controller, axis_name, plant, across_path=across_path)
        radius.append(loop.spectral_radius())
        if small_gain:
            delta_m = loop.responses(omega)["P"] / nominal_resp["P"] - 1.0
            passes.append(bool(np.max(np.abs(delta_m * nominal_resp["T"])) < 1.0))
    radius = np.array(radius)
    result = {"stable": radius < 1.0, "spectral_radius": radius}
    if small_gain:
        result["small_gain"] = np.array(passes)
    return result


def contiguous_range(ratios: np.ndarray, ok: np.ndarray) -> tuple[float, float] | None:
    """The interval of ``ratios`` around 1 over which ``ok`` holds (grid resolution)."""
    centre = int(np.argmin(np.abs(np.log(ratios))))
    if not ok[centre]:
        return None
    lo = hi = centre
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(ratios) - 1 and ok[hi + 1]:
        hi += 1
    return float(ratios[lo]), float(ratios[hi])

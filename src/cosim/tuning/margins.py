"""Gain, phase and modulus margins of a preset's loop on the identified model and on the measured response.

The open loop is broken at the command, ``L = (C P + F P_obs) / (1 - Q)`` (the loop of
:class:`cosim.analysis.loops.DiscreteLoop`, whose ``S = 1 / (1 + L)``), with ``P`` the command-to-table response
and ``P_obs`` what the observer measures (the table scale, the motor encoder, or their blend). On the model ``P``
is the identified ZOH polynomial with its dead time and the closed-loop poles are known; on the measurement ``P``
is the response at the multisine lines, so the margins there are those of the lines the multisine excited.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from cosim.analysis.loops import DiscreteLoop, discrete_loop
from cosim.analysis.margins import margins_of_open_loop, open_loop_margins
from cosim.identification.responses import MeasuredResponse
from cosim.tuning.model import AxisModel

#: Smallest gain margin a design may have [dB].
MIN_GAIN_MARGIN_DB = 6.0
#: Smallest phase margin a design may have [deg].
MIN_PHASE_MARGIN_DEG = 40.0
#: Smallest modulus margin ``1 / max |S|`` a design may have [-].
MIN_MODULUS_MARGIN = 0.5

CRITERIA = {"min_gain_margin_dB": MIN_GAIN_MARGIN_DB, "min_phase_margin_deg": MIN_PHASE_MARGIN_DEG,
            "min_modulus_margin": MIN_MODULUS_MARGIN}


def model_loop(controller: Any, axis: str, model: AxisModel, *, across_path: bool = False) -> DiscreteLoop:
    """The discrete loop of ``controller``'s ``axis`` closed around the identified ``model``."""
    loop = discrete_loop(controller, axis, getattr(controller.nominal, axis), across_path=across_path)
    return dataclasses.replace(loop, p_num=model.p_num, p_den=model.p_den, pm_num=model.pm_num)


def open_loop_on(loop: DiscreteLoop, omega_rad_s: np.ndarray, table: np.ndarray,
                 motor: np.ndarray | None = None) -> np.ndarray:
    """``L`` of ``loop``'s controller around a plant given by its responses [m/V] at ``omega_rad_s``: ``table``
    (command to table position) and ``motor`` (command to motor angle x lead; ``None``: the table's)."""
    z = np.exp(1j * np.asarray(omega_rad_s) * loop.sample_time_s)
    q = np.polyval(loop.q_num, z) / np.polyval(loop.den, z)
    f = np.polyval(loop.f_num, z) / np.polyval(loop.den, z)
    hn = np.ones(1) if loop.h_num is None else loop.h_num
    hd = np.ones(1) if loop.h_den is None else loop.h_den
    w_table = np.polyval(hn, z) / np.polyval(hd, z)
    motor = table if motor is None else motor
    observed = w_table * table + (1.0 - w_table) * motor
    with np.errstate(divide="ignore", invalid="ignore"):
        return (loop.gain_V_per_m * table + f * observed) / (1.0 - q)


def with_modulus(margins: dict[str, Any]) -> dict[str, Any]:
    """``margins`` with ``modulus_margin = 1 / peak_S`` [-]."""
    peak = margins.get("peak_S")
    return {**margins, "modulus_margin": None if not peak else 1.0 / peak}


def shortfalls(margins: dict[str, Any]) -> list[str]:
    """What of :data:`CRITERIA` ``margins`` misses, one phrase each (empty: it meets them all)."""
    missed = []
    if margins.get("stable") is False:
        missed.append(f"unstable (closed-loop pole radius {margins['spectral_radius']:.4f})")
    gm, pm, mm = margins.get("gain_margin_dB"), margins.get("phase_margin_deg"), margins.get("modulus_margin")
    if gm is not None and gm < MIN_GAIN_MARGIN_DB:
        missed.append(f"gain margin {gm:.3g} dB < {MIN_GAIN_MARGIN_DB:g}")
    if pm is not None and pm < MIN_PHASE_MARGIN_DEG:
        missed.append(f"phase margin {pm:.3g} deg < {MIN_PHASE_MARGIN_DEG:g}")
    if mm is None or mm < MIN_MODULUS_MARGIN:
        missed.append(f"modulus margin {'unknown' if mm is None else f'{mm:.3g}'} < {MIN_MODULUS_MARGIN:g}")
    return missed


def slack(margins: dict[str, Any]) -> float:
    """The smallest margin relative to its threshold (< 1: missed; -inf: unstable), to find the worse loop."""
    if margins.get("stable") is False:
        return -math.inf
    ratios = [margins[k] / v for k, v in (("gain_margin_dB", MIN_GAIN_MARGIN_DB),
                                           ("phase_margin_deg", MIN_PHASE_MARGIN_DEG),
                                           ("modulus_margin", MIN_MODULUS_MARGIN)) if margins.get(k) is not None]
    return min(ratios, default=math.inf)


def axis_margins(controller: Any, axis: str, model: AxisModel, measured: MeasuredResponse | None
                 ) -> dict[str, Any]:
    """The margins of one axis, the worse of along and across the path (the CCC gain adds across it).

    Returns
    -------
    dict
        ``model`` (with ``stable``, ``spectral_radius``) and ``measured`` (``None`` without a measurement): the
        figures of :func:`cosim.analysis.margins.open_loop_margins` plus ``modulus_margin``; ``meets`` (both meet
        :data:`CRITERIA`) and ``shortfalls`` (what each misses).
    """
    on_model, on_measured = [], []
    for across in (False, True):
        loop = model_loop(controller, axis, model, across_path=across)
        on_model.append(with_modulus(open_loop_margins(loop)))
        if measured is not None:
            omega = 2.0 * math.pi * np.asarray(measured.frequency_Hz, float)
            uses_motor = loop.h_num is not None
            open_loop = open_loop_on(loop, omega, measured.table, measured.motor if uses_motor else None)
            on_measured.append(with_modulus(margins_of_open_loop(omega, open_loop)))
    worst_model = min(on_model, key=slack)
    worst_measured = min(on_measured, key=slack) if on_measured else None
    missed = [f"model: {m}" for m in shortfalls(worst_model)]
    if worst_measured is not None:
        missed += [f"measured: {m}" for m in shortfalls(worst_measured)]
    return {"model": worst_model, "measured": worst_measured, "meets": not missed, "shortfalls": missed}

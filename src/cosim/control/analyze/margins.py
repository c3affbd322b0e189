"""The design check before a run: stability, gain and phase margin of each axis's discrete loop.

The loop is the one ``cosim analyze`` assembles (:func:`cosim.control.analyze.loops.discrete_loop`), closed
around the controller's own nominal model (rigid), and around the two-mass axis where the mechanics state
the screw (moving mass, stiffness and damping). The open loop, broken at the command, is ``L = 1/S - 1``.
The thresholds are explained in docs/run-health.md.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from cosim.control.analyze.loops import DiscreteLoop, discrete_loop
from cosim.control.nominal import NominalPlant

#: A loop with less phase margin than this [deg] is poorly damped.
MIN_PHASE_MARGIN_DEG = 30.0
#: A loop with less gain margin than this [dB] is poorly damped.
MIN_GAIN_MARGIN_DB = 6.0
#: Frequency grid of the margins: this many lines from LOWEST_FREQUENCY_RAD_S to the Nyquist frequency.
FREQUENCY_LINES = 4000
LOWEST_FREQUENCY_RAD_S = 0.01


def open_loop_margins(loop: DiscreteLoop) -> dict[str, Any]:
    """Stability and margins of one discrete loop.

    Returns
    -------
    dict
        ``stable`` (all closed-loop poles inside the unit circle), ``spectral_radius``,
        ``gain_margin_dB`` (how much the gain may rise; ``None``: no phase crossover below 0 dB),
        ``gain_reduction_margin_dB`` (how much it may fall, for a conditionally stable loop; ``None``: none),
        ``phase_margin_deg`` (smallest over the gain crossovers; ``None``: no crossover), ``peak_S``,
        and the frequencies of those margins (``phase_crossover_Hz``, ``reduction_crossover_Hz``,
        ``gain_crossover_Hz``).
    """
    omega = np.geomspace(LOWEST_FREQUENCY_RAD_S, math.pi / loop.sample_time_s, FREQUENCY_LINES)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = loop.responses(omega)["S"]
        open_loop = 1.0 / s - 1.0
    radius = loop.spectral_radius()
    gain_margin, phase_crossover, reduction_margin, reduction_crossover = _gain_margin(omega, open_loop)
    phase_margin, gain_crossover = _phase_margin(omega, open_loop)
    finite = np.isfinite(s)
    return {"stable": bool(radius < 1.0), "spectral_radius": radius,
            "gain_margin_dB": gain_margin, "phase_crossover_Hz": phase_crossover,
            "gain_reduction_margin_dB": reduction_margin, "reduction_crossover_Hz": reduction_crossover,
            "phase_margin_deg": phase_margin, "gain_crossover_Hz": gain_crossover,
            "peak_S": float(np.max(np.abs(s[finite]))) if finite.any() else None}


def _crossings(values: np.ndarray) -> np.ndarray:
    """Indices ``k`` where ``values`` changes sign between ``k`` and ``k + 1``."""
    finite = np.isfinite(values[:-1]) & np.isfinite(values[1:])
    return np.nonzero(finite & (np.sign(values[:-1]) != np.sign(values[1:])))[0]


def _between(omega: np.ndarray, values: np.ndarray, k: int) -> float:
    """Linear interpolation (in log frequency) of the zero of ``values`` between lines ``k`` and ``k + 1``."""
    a, b = values[k], values[k + 1]
    w = a / (a - b) if a != b else 0.5
    return float(math.exp(math.log(omega[k]) + w * (math.log(omega[k + 1]) - math.log(omega[k]))))


def _gain_margin(omega: np.ndarray, open_loop: np.ndarray) -> tuple[float | None, float | None,
                                                                  float | None, float | None]:
    """(gain margin [dB], its frequency [Hz], gain-reduction margin [dB], its frequency [Hz]).

    At each phase crossover (``L`` real and negative) ``|L| < 1`` leaves a gain margin ``-20 log10 |L|``
    (the gain may rise that much); ``|L| > 1``, as a loop with an observer has at low frequency, leaves a
    gain-reduction margin ``20 log10 |L|`` (the gain may fall that much). The smallest of each kind count.
    """
    rise, fall = [], []
    for k in _crossings(open_loop.imag):
        w = _between(omega, open_loop.imag, k)
        value = float(np.interp(math.log(w), np.log(omega[k:k + 2]), open_loop.real[k:k + 2]))
        if value < 0.0:
            db = -20.0 * math.log10(-value)
            (rise if db >= 0.0 else fall).append((abs(db), w / (2.0 * math.pi)))
    gain, gain_at = min(rise) if rise else (None, None)
    reduction, reduction_at = min(fall) if fall else (None, None)
    return gain, gain_at, reduction, reduction_at


def _phase_margin(omega: np.ndarray, open_loop: np.ndarray) -> tuple[float | None, float | None]:
    magnitude_db = 20.0 * np.log10(np.abs(open_loop))
    margins = []
    for k in _crossings(magnitude_db):
        w = _between(omega, magnitude_db, k)
        pair = open_loop[k:k + 2]
        phase = float(np.interp(math.log(w), np.log(omega[k:k + 2]), np.unwrap(np.angle(pair))))
        margins.append((180.0 - abs(math.degrees(math.remainder(phase, 2.0 * math.pi))), w))  # angle from -1
    if not margins:
        return None, None
    margin, w = min(margins)
    return margin, w / (2.0 * math.pi)


def design_check(controller: Any, nominal: NominalPlant) -> dict[str, Any] | None:
    """The margins of ``controller``'s loops on ``nominal``, per axis the worse of along and across the path.

    Returns ``None`` for a controller that does not describe its linear loop (a user's ``.py`` file).
    Otherwise a dict: ``verdict`` (``stable``, ``poorly damped`` or ``unstable``), ``warnings`` (one
    sentence each), ``criteria`` and per axis ``rigid`` (and ``two_mass`` where the mechanics state the
    screw) with the figures of :func:`open_loop_margins`.
    """
    if not hasattr(controller, "axis_loop"):
        return None
    from cosim.control.analyze.two_mass import screws_from_mechanics

    screws = screws_from_mechanics(nominal, {})
    axes: dict[str, Any] = {}
    warnings: list[str] = []
    verdict = "stable"
    for name in ("x", "y"):
        plant = getattr(nominal, name)
        models = {"rigid": None, **({"two_mass": screws[name]} if screws else {})}
        axes[name] = {}
        for model, screw in models.items():
            worst = _worse(open_loop_margins(discrete_loop(controller, name, plant, across_path=across, screw=screw))
                           for across in (False, True))
            axes[name][model] = worst
            where = "nominal model" if model == "rigid" else "two-mass model of the stated screw"
            if not worst["stable"]:
                verdict = "unstable"
                warnings.append(f"the {name} loop as designed is unstable on the {where} (closed-loop pole radius "
                                f"{worst['spectral_radius']:.4f}): expect the run to diverge or saturate")
            elif _poorly_damped(worst):
                verdict = "poorly damped" if verdict == "stable" else verdict
                warnings.append(f"the {name} loop as designed is poorly damped on the {where}: "
                                f"{_margins_text(worst)} (wanted: at least {MIN_GAIN_MARGIN_DB:g} dB and "
                                f"{MIN_PHASE_MARGIN_DEG:g} deg)")
    return {"verdict": verdict, "warnings": warnings, "axes": axes,
            "criteria": {"min_gain_margin_dB": MIN_GAIN_MARGIN_DB, "min_phase_margin_deg": MIN_PHASE_MARGIN_DEG}}


def _margins(m: dict[str, Any]) -> dict[str, float]:
    """The margins of ``m`` that are known, by key."""
    return {k: m[k] for k in ("gain_margin_dB", "gain_reduction_margin_dB", "phase_margin_deg") if m[k] is not None}


def _poorly_damped(m: dict[str, Any]) -> bool:
    known = _margins(m)
    return (any(v < MIN_GAIN_MARGIN_DB for k, v in known.items() if k != "phase_margin_deg")
            or known.get("phase_margin_deg", math.inf) < MIN_PHASE_MARGIN_DEG)


def _margins_text(m: dict[str, Any]) -> str:
    words = {"gain_margin_dB": "gain margin {:.3g} dB", "gain_reduction_margin_dB": "gain-reduction margin {:.3g} dB",
             "phase_margin_deg": "phase margin {:.3g} deg"}
    return ", ".join(words[k].format(v) for k, v in _margins(m).items()) or "no crossover"


def _worse(results) -> dict[str, Any]:
    """The less stable of several loops' margins: an unstable one (the largest pole radius) before a stable
    one, then the smaller margins (relative to their thresholds)."""
    def badness(m):
        scaled = [v / (MIN_PHASE_MARGIN_DEG if k == "phase_margin_deg" else MIN_GAIN_MARGIN_DB)
                  for k, v in _margins(m).items()]
        return (m["stable"], min(scaled, default=math.inf) if m["stable"] else -m["spectral_radius"])

    return min(results, key=badness)

"""The design check before a run: stability, gain and phase margin of each axis's discrete loop.

The loop is the one ``cosim analyze`` assembles (:func:`cosim.analysis.loops.discrete_loop`), closed
around the controller's own nominal model (rigid), and around the two-mass axis where the mechanics state
the screw (moving mass, stiffness and damping). The open loop, broken at the command, is ``L = 1/S - 1``.
The thresholds are explained in docs/run-health.md.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections import OrderedDict
from typing import Any

import numpy as np

from cosim.analysis.loops import DiscreteLoop, discrete_loop
from cosim.control.nominal import NominalPlant

#: A loop with less phase margin than this [deg] is poorly damped.
MIN_PHASE_MARGIN_DEG = 30.0
#: A loop with less gain margin than this [dB] is poorly damped.
MIN_GAIN_MARGIN_DB = 6.0
#: Frequency grid of the margins: this many lines from LOWEST_FREQUENCY_RAD_S to the Nyquist frequency.
FREQUENCY_LINES = 2000
LOWEST_FREQUENCY_RAD_S = 0.01


#: Margins already computed in this process, by the loop's numbers (a sweep's points share their controller).
_KNOWN_MARGINS: OrderedDict[tuple, dict[str, Any]] = OrderedDict()
_KNOWN_MARGINS_KEPT = 256
_KNOWN_MARGINS_LOCK = threading.Lock()


def _loop_key(loop: DiscreteLoop) -> tuple:
    """Every number of ``loop``, exactly (arrays by their bytes)."""
    key = []
    for field in dataclasses.fields(loop):
        value = getattr(loop, field.name)
        if value is not None and not isinstance(value, (int, float)):
            array = np.asarray(value, dtype=float)
            value = (array.shape, array.tobytes())
        key.append(value)
    return tuple(key)


def open_loop_margins(loop: DiscreteLoop) -> dict[str, Any]:
    """Stability and margins of one discrete loop (remembered for a loop of the same numbers).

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
    key = _loop_key(loop)
    with _KNOWN_MARGINS_LOCK:
        known = _KNOWN_MARGINS.get(key)
    if known is None:
        known = _margins_of_loop(loop)
        with _KNOWN_MARGINS_LOCK:
            _KNOWN_MARGINS[key] = known
            while len(_KNOWN_MARGINS) > _KNOWN_MARGINS_KEPT:
                _KNOWN_MARGINS.popitem(last=False)
    return dict(known)


def _margins_of_loop(loop: DiscreteLoop) -> dict[str, Any]:
    omega = np.geomspace(LOWEST_FREQUENCY_RAD_S, math.pi / loop.sample_time_s, FREQUENCY_LINES)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = loop.responses(omega)["S"]
        open_loop = 1.0 / s - 1.0
    radius = loop.spectral_radius()
    return {"stable": bool(radius < 1.0), "spectral_radius": radius, **margins_of_open_loop(omega, open_loop)}


def margins_of_open_loop(omega_rad_s: np.ndarray, open_loop: np.ndarray) -> dict[str, Any]:
    """Gain, gain-reduction and phase margins and the peak of ``S = 1 / (1 + L)`` of an open loop ``L`` given at
    the frequencies ``omega_rad_s`` (ascending; a model's dense grid or a measurement's lines), with the
    frequencies of those margins (keys as :func:`open_loop_margins`, without the pole radius)."""
    gain_margin, phase_crossover, reduction_margin, reduction_crossover = _gain_margin(omega_rad_s, open_loop)
    phase_margin, gain_crossover = _phase_margin(omega_rad_s, open_loop)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = 1.0 / (1.0 + open_loop)
    finite = np.isfinite(s)
    return {"gain_margin_dB": gain_margin, "phase_crossover_Hz": phase_crossover,
            "gain_reduction_margin_dB": reduction_margin, "reduction_crossover_Hz": reduction_crossover,
            "phase_margin_deg": phase_margin, "gain_crossover_Hz": gain_crossover,
            "peak_S": float(np.max(np.abs(s[finite]))) if finite.any() else None}


def _zeros(omega: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where ``values`` changes sign between two lines: the lines ``k`` before, the interpolated frequencies
    (linear in log frequency) and the interpolation weights ``w`` (0 at line ``k``, 1 at ``k + 1``)."""
    a, b = values[:-1], values[1:]
    k = np.nonzero(np.isfinite(a) & np.isfinite(b) & (np.sign(a) != np.sign(b)))[0]
    w = np.where(a[k] != b[k], a[k] / np.where(a[k] != b[k], a[k] - b[k], 1.0), 0.5)
    log_w = np.log(omega[k]) + w * (np.log(omega[k + 1]) - np.log(omega[k]))
    return k, np.exp(log_w), w


def _gain_margin(omega: np.ndarray, open_loop: np.ndarray) -> tuple[float | None, float | None,
                                                                  float | None, float | None]:
    """(gain margin [dB], its frequency [Hz], gain-reduction margin [dB], its frequency [Hz]).

    At each phase crossover (``L`` real and negative) ``|L| < 1`` leaves a gain margin ``-20 log10 |L|``
    (the gain may rise that much); ``|L| > 1``, as a loop with an observer has at low frequency, leaves a
    gain-reduction margin ``20 log10 |L|`` (the gain may fall that much). The smallest of each kind count.
    """
    k, at, w = _zeros(omega, open_loop.imag)
    real = open_loop.real[k] + w * (open_loop.real[k + 1] - open_loop.real[k])
    negative = real < 0.0
    db, hz = -20.0 * np.log10(-real[negative]), at[negative] / (2.0 * math.pi)
    return (*_smallest(db[db >= 0.0], hz[db >= 0.0]), *_smallest(-db[db < 0.0], hz[db < 0.0]))


def _phase_margin(omega: np.ndarray, open_loop: np.ndarray) -> tuple[float | None, float | None]:
    """(phase margin [deg], its frequency [Hz]): at each gain crossover (``|L| = 1``) the angle between ``L``
    and -1; the smallest counts."""
    with np.errstate(divide="ignore"):
        magnitude_db = 20.0 * np.log10(np.abs(open_loop))
    k, at, w = _zeros(omega, magnitude_db)
    step = np.angle(open_loop[k + 1] / open_loop[k])  # the phase change between the two lines (unwrapped)
    phase = np.angle(open_loop[k]) + w * step
    margin = 180.0 - np.abs(np.degrees(np.angle(np.exp(1j * phase))))
    return _smallest(margin, at / (2.0 * math.pi))


def _smallest(values: np.ndarray, at_Hz: np.ndarray) -> tuple[float | None, float | None]:
    if values.size == 0:
        return None, None
    i = int(np.argmin(values))
    return float(values[i]), float(at_Hz[i])


def design_check(controller: Any, nominal: NominalPlant) -> dict[str, Any] | None:
    """The margins of ``controller``'s loops on ``nominal``, per axis the worse of along and across the path.

    Returns ``None`` for a controller that does not describe its linear loop (a user's ``.py`` file).
    Otherwise a dict: ``verdict`` (``stable``, ``poorly damped`` or ``unstable``), ``warnings`` (one
    sentence per model, naming the axes), ``criteria`` and per axis ``rigid`` (and ``two_mass`` where the mechanics state the
    screw) with the figures of :func:`open_loop_margins`.
    """
    if not hasattr(controller, "axis_loop"):
        return None
    from cosim.analysis.two_mass import screws_from_mechanics

    screws = screws_from_mechanics(nominal, {})
    models = {"rigid": None, **({"two_mass": screws} if screws else {})}
    axes: dict[str, Any] = {name: {} for name in ("x", "y")}
    warnings: list[str] = []
    verdict = "stable"
    for model, model_screws in models.items():
        unstable, poor = [], []
        for name in ("x", "y"):
            screw = None if model_screws is None else model_screws[name]
            worst = _worse(open_loop_margins(discrete_loop(controller, name, getattr(nominal, name),
                                                           across_path=across, screw=screw))
                           for across in (False, True))
            axes[name][model] = worst
            if not worst["stable"]:
                unstable.append(f"{name} closed-loop pole radius {worst['spectral_radius']:.4f}")
            elif _poorly_damped(worst):
                poor.append(f"{name} {_margins_text(worst)}")
        where = "nominal model" if model == "rigid" else "two-mass model of the stated screw"
        if unstable:  # one line per model, both axes in it
            verdict = "unstable"
            warnings.append(f"the loop as designed is unstable on the {where} ({'; '.join(unstable)}"
                            + (f"; poorly damped: {'; '.join(poor)}" if poor else "")
                            + "): expect the run to diverge or saturate")
        elif poor:
            verdict = "poorly damped" if verdict == "stable" else verdict
            warnings.append(f"the loop as designed is poorly damped on the {where}: {'; '.join(poor)} (wanted: at "
                            f"least {MIN_GAIN_MARGIN_DB:g} dB and {MIN_PHASE_MARGIN_DEG:g} deg)")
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

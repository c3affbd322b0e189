"""``cosim analyze``: the sampled loop of the implemented controller, in the frequency domain.

For each axis the linear, unsaturated loop is assembled from the controller's own discrete filters
(the ``axis_loop`` of the presets: position gain, CCC gain, ``Q·Pn^-1`` and ``Q``) and the
zero-order-hold model of the plant::

    u = C (r - y_m) + Q u - F y_m        C = Kp (along the path) or Kp + Gp (across it)
    y = P (u + d / K),  y_m = y + xi     F = Q·Pn^-1 (discrete), P = ZOH plant

    Delta = 1 - Q + (C + F) P
    S = (1 - Q) / Delta,  T = 1 - S,  G_up = C P / Delta,  G_dp = (P / K) (1 - Q) / Delta,
    G_xi_u = -(C + F) / Delta          (encoder noise -> command)

which is eq. 4-9 of the paper evaluated for the discrete controller (for the nominal plant
``F P = Q`` at low frequency, so ``S = (1 - Q)(1 - G_uv)`` as eq. 5). It reports:

* |Q|, |1 - Q|, |S|, |T|, G_up and G_dp for the nominal plant and J, B scaled by 0.8 .. 1.5;
* robust stability over J/Jn: the exact range from the closed-loop poles, and the range the
  small-gain test ``max |Delta_m T| < 1`` guarantees (``Delta_m = P_J / P_n - 1``);
* the encoder-quantisation noise on the command: the command step per encoder count and the RMS
  command for uniform quantisation noise (variance q^2/12, white);
* a suggested tau: the smallest (widest observer bandwidth) whose RMS command noise stays below
  ``--noise-budget`` of the command limit and whose loop stays stable over ``--inertia-range``.
"""

import importlib

#: Each public name and the submodule it lives in, imported on first use (a run's design check needs only
#: ``margins`` and ``loops``, not the report and its figures).
_HOMES = {
    "format_report": "analysis", "run_analysis": "analysis",
    "analysis_figures": "figures", "magnitude_figure": "figures",
    "DiscreteLoop": "loops", "discrete_loop": "loops", "zoh_plant": "loops",
    "PLANT_SCALES": "robustness", "compliance_stability": "robustness", "inertia_stability_range": "robustness",
    "TauCandidate": "tau", "evaluate_tau": "tau", "observer_q_filter": "tau", "tau_study": "tau",
    "TWO_MASS_DEFAULTS": "two_mass", "TwoMassAxis": "two_mass", "screws_from_mechanics": "two_mass",
    "screws_from_params": "two_mass", "zoh_two_mass_plant": "two_mass",
}

__all__ = list(_HOMES)


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module 'cosim.analysis' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"cosim.analysis.{_HOMES[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)

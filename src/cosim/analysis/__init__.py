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

from cosim.analysis.analysis import format_report, run_analysis
from cosim.analysis.figures import analysis_figures, magnitude_figure
from cosim.analysis.loops import DiscreteLoop, discrete_loop, zoh_plant
from cosim.analysis.robustness import PLANT_SCALES, compliance_stability, inertia_stability_range
from cosim.analysis.tau import TauCandidate, evaluate_tau, observer_q_filter, tau_study
from cosim.analysis.two_mass import (
                                            TWO_MASS_DEFAULTS,
                                            TwoMassAxis,
                                            screws_from_mechanics,
                                            screws_from_params,
                                            zoh_two_mass_plant,
)

__all__ = ["format_report", "run_analysis", "analysis_figures", "magnitude_figure", "DiscreteLoop",
           "discrete_loop", "zoh_plant", "PLANT_SCALES", "compliance_stability", "inertia_stability_range",
           "TauCandidate", "evaluate_tau", "observer_q_filter", "tau_study", "TWO_MASS_DEFAULTS", "TwoMassAxis",
           "screws_from_mechanics", "screws_from_params", "zoh_two_mass_plant"]

"""The gates at their thresholds, on estimates and axes built by hand: three standard deviations from zero, a
relative uncertainty of a third, a fit residual of 5, the excited band's edges, a detection floor above three
standard deviations, an estimate that needs another one measured; the verdict of every estimate of an axis, and
the warnings the user reads."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.identification import estimators as est
from cosim.identification import gates
from cosim.identification.estimators import Estimate


def E(value, std, unit="N"):
    return Estimate(value, std, unit)


# -- judge ------------------------------------------------------------------------------------------------------
def test_a_positive_estimate_is_measured_up_to_a_relative_uncertainty_of_one_third():
    assert gates.MAX_RELATIVE_STD == pytest.approx(1 / 3)
    assert gates.judge(E(3.0, 1.0)).measured  # exactly a third
    assert gates.judge(E(-3.0 + 6.0, 1.0)).to_dict() == {"status": "measured", "reason": "", "detection_limit": None}
    wide = gates.judge(E(3.0, 1.0 + 1e-9, "kg"))
    assert wide.status == "not resolved" and not wide.measured
    assert wide.reason == "uncertainty too large (3 +- 1 kg, more than 33 % of the value)"
    assert wide.detection_limit is None


def test_a_value_not_positive_is_not_physical():
    zero = gates.judge(E(0.0, 0.0, "kg"))
    assert zero.status == "not resolved" and zero.reason == "not positive (0 kg), not physical"
    assert gates.judge(E(-1.0, 0.01, "kg")).reason == "not positive (-1 kg), not physical"
    assert gates.judge(E(1e-12, 0.0, "kg")).measured


def test_a_value_or_uncertainty_that_is_not_finite_is_not_resolved():
    for value, std in ((math.nan, 1.0), (1.0, math.nan), (math.inf, 1.0), (1.0, math.inf)):
        verdict = gates.judge(E(value, std), detectable_zero=True)
        assert verdict.status == "not resolved" and verdict.reason == "the fit gave no finite value or uncertainty"


def test_a_quantity_that_may_be_zero_is_below_detection_within_three_standard_deviations():
    below = gates.judge(E(2.9, 1.0), detectable_zero=True)
    assert below.status == "below detection" and below.detection_limit == pytest.approx(3.0)
    assert below.reason == "2.9 +- 1 N is below the detection limit 3 N"
    assert gates.judge(E(3.0, 1.0), detectable_zero=True).measured  # at the limit: measured
    assert gates.judge(E(-3.0, 1.0), detectable_zero=True).status == "below detection"  # at minus the limit
    negative = gates.judge(E(-3.01, 1.0), detectable_zero=True)
    assert negative.status == "not resolved" and negative.reason == "negative (-3.01 +- 1 N), not physical"
    assert negative.detection_limit is None
    # a quantity that may not be zero is judged on its sign and relative uncertainty instead
    assert "uncertainty too large" in gates.judge(E(2.9, 1.0)).reason
    assert gates.judge(E(0.0, 0.1), detectable_zero=True).status == "below detection"


def test_the_detection_floor_raises_the_limit_above_three_standard_deviations():
    floored = gates.judge(E(4.0, 1.0), detectable_zero=True, detection_floor=5.0)
    assert floored.status == "below detection" and floored.detection_limit == 5.0
    assert gates.judge(E(5.0, 1.0), detectable_zero=True, detection_floor=5.0).measured
    assert gates.judge(E(-5.5, 1.0), detectable_zero=True, detection_floor=5.0).status == "not resolved"
    assert gates.judge(E(-4.5, 1.0), detectable_zero=True, detection_floor=5.0).status == "below detection"
    # a floor below three standard deviations changes nothing
    assert gates.judge(E(2.5, 1.0), detectable_zero=True, detection_floor=1.0).detection_limit == 3.0


def test_the_fit_residual_is_allowed_up_to_five():
    assert gates.MAX_FIT_RESIDUAL == 5.0
    assert gates.judge(E(1.0, 0.01), fit_residual=5.0).measured
    bad = gates.judge(E(1.0, 0.01), fit_residual=5.001)
    assert bad.status == "not resolved"
    assert bad.reason == "the frequency-response fit does not explain the data (weighted residual 5, at most 5)"
    assert gates.judge(E(1.0, 0.01), fit_residual=math.nan).status == "not resolved"
    # the fit is judged before the detection limit
    assert gates.judge(E(0.1, 1.0), detectable_zero=True, fit_residual=6.0).status == "not resolved"


def test_a_frequency_is_measured_within_the_excited_band_edges_included():
    band = (2.0, 400.0)
    assert gates.judge(E(2.0, 0.1, "Hz"), band_Hz=band).measured
    assert gates.judge(E(400.0, 0.1, "Hz"), band_Hz=band).measured
    low = gates.judge(E(1.99, 0.1, "Hz"), band_Hz=band)
    assert low.status == "not resolved" and low.reason == "1.99 Hz lies outside the excited band (2-400 Hz)"
    assert gates.judge(E(400.01, 0.1, "Hz"), band_Hz=band).status == "not resolved"
    # the band is checked before the relative uncertainty
    assert "outside the excited band" in gates.judge(E(500.0, 400.0, "Hz"), band_Hz=band).reason


def test_an_estimate_derived_from_another_needs_that_one_measured():
    measured = gates.Verdict(gates.MEASURED)
    below = gates.Verdict(gates.BELOW_DETECTION, "x", 1.0)
    assert gates.judge(E(5.0, 0.1), needs=measured, needs_name="the Coulomb friction").measured
    verdict = gates.judge(E(5.0, 0.1), needs=below, needs_name="the Coulomb friction")
    assert verdict.status == "not resolved" and verdict.reason == "the Coulomb friction is below detection"
    # without a verdict to lean on it stands alone
    assert gates.judge(E(5.0, 0.1), needs=None, needs_name="the Coulomb friction").measured


# -- an axis built by hand ----------------------------------------------------------------------------------
def axis(kind="rotary", structure="two-mass", residual=1.0, band=(2.0, 400.0), drift=None, **estimates):
    """An identification of axis x whose estimates are all measured unless ``estimates`` says otherwise."""
    values = {"J": E(4e-4, 1e-6, "kg m^2"), "B": E(1e-2, 1e-4, "N m s/rad"), "coulomb": E(40.0, 0.5),
              "viscous": E(100.0, 2.0, "N s/m"), "offset": E(0.1, 0.1), "static": E(60.0, 1.0),
              "stribeck_velocity": E(1e-3, 1e-4, "m/s"), "presliding": E(1e-5, 1e-6, "m"),
              "resonance_frequency": E(120.0, 1.0, "Hz"), "resonance_damping": E(0.05, 0.005, ""),
              "moving_mass": E(20.0, 0.5, "kg"), "screw_stiffness": E(7e6, 1e5, "N/m"),
              "screw_damping": E(300.0, 20.0, "N s/m"), "ground_stiffness": None, "dead_time": None,
              "backlash": E(2e-6, 2e-7, "m"), "rms_residual_N": 0.2, "backlash_misfit_m": 1e-8}
    values.update(estimates)
    points = est.FrictionPoints(np.zeros(0), np.zeros(0), np.zeros(0))
    friction = est.FrictionFit(coulomb=values["coulomb"], viscous=values["viscous"], offset=values["offset"],
                               static=values["static"], stribeck_velocity=values["stribeck_velocity"], points=points,
                               rms_residual_N=values["rms_residual_N"])
    dyn = est.AxisDynamics(J=values["J"], B_dynamic=values["B"], resonance_frequency=values["resonance_frequency"],
                           resonance_damping=values["resonance_damping"], moving_mass=values["moving_mass"],
                           screw_stiffness=values["screw_stiffness"], screw_damping=values["screw_damping"],
                           model=lambda f: (f, None), fitted_band_Hz=band, rms_log_residual=residual,
                           ground_stiffness=values["ground_stiffness"], dead_time=values["dead_time"],
                           structure=structure, structure_reason="the reason given")
    sensor = est.SensorEstimate(E(1e-6, 0.0, "m"), E(0.0, 0.0, "m"), 1e-6, drift_at_rest=drift)
    return est.AxisIdentification("x", 0.49, 1e-3, friction, values["presliding"], values["B"], dyn, None, sensor,
                                  None, kind=kind, backlash=values["backlash"],
                                  backlash_misfit_m=values["backlash_misfit_m"])


ALL = ["J", "B", "coulomb_friction", "static_friction", "stribeck_velocity", "presliding_travel",
       "resonance_frequency", "resonance_damping", "moving_mass", "screw_stiffness", "screw_damping", "backlash"]


def test_every_estimate_of_a_good_axis_is_measured():
    verdicts = gates.axis_verdicts(axis())
    assert list(verdicts) == ALL
    assert all(v.measured for v in verdicts.values())
    assert gates.axis_warnings("x", axis(), verdicts) == []


def test_the_estimates_of_an_axis_by_name():
    result = axis(ground_stiffness=E(2e4, 100.0, "N/m"), dead_time=E(1e-3, 1e-5, "s"))
    named = gates.estimates(result)
    assert list(named) == ["J", "B", "coulomb_friction", "static_friction", "stribeck_velocity", "presliding_travel",
                           "resonance_frequency", "resonance_damping", "moving_mass", "screw_stiffness",
                           "screw_damping", "ground_stiffness", "dead_time", "backlash"]
    assert named["J"] is result.dynamics.J and named["B"] is result.B
    assert named["coulomb_friction"] is result.friction.coulomb and named["static_friction"] is result.friction.static
    assert named["stribeck_velocity"] is result.friction.stribeck_velocity
    assert named["presliding_travel"] is result.presliding and named["backlash"] is result.backlash
    for name in ("resonance_frequency", "resonance_damping", "moving_mass", "screw_stiffness", "screw_damping",
                 "ground_stiffness", "dead_time"):
        assert named[name] is getattr(result.dynamics, name)
    verdicts = gates.axis_verdicts(result)
    assert verdicts["ground_stiffness"].measured and verdicts["dead_time"].measured


def test_a_bad_fit_fails_every_estimate_from_the_frequency_response_but_not_the_jogs():
    result = axis(residual=7.0, ground_stiffness=E(2e4, 100.0, "N/m"), dead_time=E(1e-3, 1e-5, "s"))
    verdicts = gates.axis_verdicts(result)
    from_fit = ["J", "resonance_frequency", "resonance_damping", "moving_mass", "screw_stiffness", "screw_damping",
                "ground_stiffness", "dead_time"]
    for name in from_fit:
        assert verdicts[name].status == "not resolved", name
    assert "does not explain" in verdicts["J"].reason
    for name in ("B", "coulomb_friction", "static_friction", "stribeck_velocity", "presliding_travel"):
        assert verdicts[name].measured, name
    # the backlash needs the screw stiffness
    assert verdicts["backlash"].reason == "the screw stiffness is not resolved"


def test_an_axis_without_a_fitted_structure_has_its_mass_not_resolved_with_the_reason():
    verdicts = gates.axis_verdicts(axis(structure="none", resonance_frequency=None))
    assert verdicts["J"].status == "not resolved" and verdicts["J"].reason == "the reason given"
    assert "resonance_damping" not in verdicts and "resonance_frequency" not in verdicts


def test_a_resonance_outside_the_band_takes_the_screw_with_it():
    verdicts = gates.axis_verdicts(axis(band=(2.0, 100.0)))
    assert "outside the excited band" in verdicts["resonance_frequency"].reason
    for name in ("resonance_damping", "moving_mass", "screw_stiffness", "screw_damping"):
        assert verdicts[name].reason == "the first resonance is not resolved", name
    assert verdicts["backlash"].reason == "the screw stiffness is not resolved"


def test_a_negative_resonance_damping_is_not_measured():
    """The damping ratio of a stable pole pair is positive: a sign flipped is not physical."""
    verdicts = gates.axis_verdicts(axis(resonance_damping=E(-0.05, 0.005, "")))
    assert verdicts["resonance_damping"].status == "not resolved"
    assert "not positive" in verdicts["resonance_damping"].reason


def test_a_coulomb_friction_within_the_curves_misfit_is_below_detection_and_takes_static_and_presliding():
    """The detection limit of the Coulomb friction is three times the friction curve's RMS misfit when that is
    larger than three standard deviations."""
    result = axis(coulomb=E(0.5, 0.01), rms_residual_N=0.2)
    verdicts = gates.axis_verdicts(result)
    assert verdicts["coulomb_friction"].status == "below detection"
    assert verdicts["coulomb_friction"].detection_limit == pytest.approx(0.6)
    assert verdicts["static_friction"].reason == "the Coulomb friction is below detection"
    assert verdicts["stribeck_velocity"].reason == "the static friction is not resolved"
    assert verdicts["presliding_travel"].reason == "the Coulomb friction is below detection"
    assert gates.axis_verdicts(axis(coulomb=E(0.61, 0.01), rms_residual_N=0.2))["coulomb_friction"].measured


def test_a_stribeck_velocity_without_static_friction_stands_alone():
    verdicts = gates.axis_verdicts(axis(static=None))
    assert "static_friction" not in verdicts and verdicts["stribeck_velocity"].measured


def test_the_damping_may_be_zero_and_is_then_below_detection():
    verdicts = gates.axis_verdicts(axis(B=E(1e-5, 1e-4, "N m s/rad")))
    assert verdicts["B"].status == "below detection"
    assert verdicts["B"].detection_limit == pytest.approx(3e-4)


def test_the_backlash_within_three_times_its_misfit_is_below_detection():
    result = axis(backlash=E(2e-6, 1e-8, "m"), backlash_misfit_m=1e-6)
    verdict = gates.axis_verdicts(result)["backlash"]
    assert verdict.status == "below detection" and verdict.detection_limit == pytest.approx(3e-6)
    # an unknown misfit is no floor
    nan_misfit = gates.axis_verdicts(axis(backlash=E(2e-6, 1e-8, "m"), backlash_misfit_m=math.nan))
    assert nan_misfit["backlash"].measured
    # without a screw stiffness the backlash stands on its own
    alone = gates.axis_verdicts(axis(screw_stiffness=None))["backlash"]
    assert alone.measured


def test_absent_estimates_get_no_verdict():
    result = axis(static=None, stribeck_velocity=None, presliding=None, resonance_frequency=None, backlash=None)
    assert list(gates.axis_verdicts(result)) == ["J", "B", "coulomb_friction"]


# -- warnings --------------------------------------------------------------------------------------------------
def test_a_warning_for_each_estimate_not_resolved_and_for_a_drift():
    result = axis(J=E(4e-4, 3e-4, "kg m^2"), band=(2.0, 100.0))
    warnings = gates.axis_warnings("x", result, gates.axis_verdicts(result))
    assert warnings[0] == ("axis x: J not resolved (uncertainty too large (0.0004 +- 0.0003 kg m^2, more than 33 % "
                           "of the value)); the prior is kept.")
    assert warnings[1].startswith("axis x: resonance frequency not resolved (") and \
        warnings[1].endswith("; left out of [mechanics].")
    assert len(warnings) == 1 + 5 + 1  # J, the resonance and the four derived from it, the backlash
    # below detection is no warning
    low_b = axis(B=E(1e-5, 1e-4, "N m s/rad"))
    assert gates.axis_warnings("x", low_b, gates.axis_verdicts(low_b)) == []


def test_a_linear_axis_names_its_mass_and_damping_and_a_drift_is_reported_in_um_per_s():
    result = axis(kind="linear", J=E(20.0, 30.0, "kg"), B=E(-5.0, 0.1, "N s/m"), drift=E(1.5e-5, 2e-7, "m/s"))
    warnings = gates.axis_warnings("y", result, gates.axis_verdicts(result))
    assert warnings[0].startswith("axis y: mass not resolved (") and warnings[0].endswith("the prior is kept.")
    assert warnings[1].startswith("axis y: damping not resolved (negative") and \
        warnings[1].endswith("the prior is kept.")
    assert warnings[-1] == ("axis y: the position drifted at rest (15 +- 0.2 um/s); the noise at rest is the scatter "
                            "about that drift.")


def test_the_drift_is_written_in_um_per_s_to_three_and_two_digits():
    """Values at a rounding edge: 12.3499995 um/s is 12.3, 0.2449999 um/s is 0.24 (a factor off by a millionth
    would round them up)."""
    result = axis(drift=E(12.3499995e-6, 0.2449999e-6, "m/s"))
    warning = gates.axis_warnings("x", result, gates.axis_verdicts(result))[-1]
    assert "(12.3 +- 0.24 um/s)" in warning


def test_an_infinite_backlash_misfit_is_no_detection_floor():
    """A misfit that is not finite (no fit) is taken as 0, not as an infinite detection limit."""
    verdict = gates.axis_verdicts(axis(backlash=E(2e-6, 1e-8, "m"), backlash_misfit_m=math.inf))["backlash"]
    assert verdict.measured

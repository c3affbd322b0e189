"""control/analyze/margins.py: stability and margins of the preset's discrete loop, against an independent
computation (scipy's ZOH plant and a brute-force frequency sweep of the open loop)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cosim.analysis.loops import _zoh_plant
from cosim.analysis.margins import design_check, open_loop_margins
from cosim.analysis.loops import discrete_loop
from cosim.controllers.loading import make_controller
from cosim.control.nominal import NominalPlant

NOMINAL = NominalPlant.canonical()


@pytest.mark.parametrize("J, B, gain, T", [(4.36e-4, 9.4e-3, 7.8e-4, 1e-3), (1.0, 0.0, 2.0, 1e-3),
                                           (172.0, 3710.0, 307.9, 1e-3), (1.0, 50.0, 1.0, 0.1)])
def test_the_closed_form_zoh_plant_equals_scipys(J, B, gain, T):
    signal = pytest.importorskip("scipy.signal")
    num, den = _zoh_plant(J, B, gain, T)
    num_z, den_z, _ = signal.cont2discrete(([gain], [J, B, 0.0]), T, method="zoh")
    np.testing.assert_allclose(num, np.trim_zeros(np.squeeze(num_z), "f"), rtol=1e-8)
    np.testing.assert_allclose(den, np.squeeze(den_z), rtol=0, atol=1e-14)


def brute_force_margins(controller, axis: str) -> tuple[float, float]:
    """Phase and gain margin of ``Kp P(z)`` for the ``p`` preset, from scipy's ZOH plant and a dense sweep."""
    signal = pytest.importorskip("scipy.signal")
    a = getattr(NOMINAL, axis)
    T = controller.sample_time_s
    num, den, _ = signal.cont2discrete(([a.K * a.lead_m_per_rad], [a.J, a.B, 0.0]), T, method="zoh")
    w = np.linspace(1e-3, math.pi / T, 2_000_000)
    _, h = signal.freqz(np.squeeze(num), np.squeeze(den), worN=w * T)
    L = controller.axis_loop(axis).kp_V_per_m * h
    k = np.argmin(np.abs(np.abs(L) - 1.0))
    phase_margin = 180.0 + math.degrees(np.angle(L[k]))
    k = np.argmin(np.abs(np.angle(L) + math.pi) + (L.real > 0) * 10)
    gain_margin = -20.0 * math.log10(abs(L[k]))
    return phase_margin, gain_margin


@pytest.mark.parametrize("axis", ["x", "y"])
def test_the_margins_of_the_p_preset_match_an_independent_sweep(axis):
    controller = make_controller("p", 1e-3, NOMINAL, {})
    m = open_loop_margins(discrete_loop(controller, axis, getattr(NOMINAL, axis)))
    phase, gain = brute_force_margins(controller, axis)
    assert m["stable"]
    assert m["phase_margin_deg"] == pytest.approx(phase, abs=0.05)
    assert m["gain_margin_dB"] == pytest.approx(gain, abs=0.05)
    assert m["gain_reduction_margin_dB"] is None  # no observer: not conditionally stable


@pytest.mark.parametrize("preset", ["p", "ccc", "ccc_dob", "2dof"])
def test_every_preset_as_shipped_is_stable_with_its_margins_recorded(preset):
    check = design_check(make_controller(preset, 1e-3, NOMINAL, {}), NOMINAL)
    assert check["verdict"] == "stable" and check["warnings"] == []
    for axis in "xy":
        rigid = check["axes"][axis]["rigid"]
        assert rigid["phase_margin_deg"] >= 30.0 and rigid["gain_margin_dB"] >= 6.0


def test_the_old_help_example_tau_2ms_is_poorly_damped_and_the_new_one_is_not():
    bad = design_check(make_controller("ccc_dob", 1e-3, NOMINAL, {"tau_s": 0.002}), NOMINAL)
    assert bad["verdict"] == "poorly damped"
    assert "phase margin 23 deg" in bad["warnings"][0]
    good = design_check(make_controller("ccc_dob", 1e-3, NOMINAL, {"tau_s": 0.01}), NOMINAL)
    assert good["verdict"] == "stable"


def test_an_unstable_design_is_found_from_the_closed_loop_poles():
    controller = make_controller("ccc_dob", 1e-3, NOMINAL, {"bandwidth_rad_s": 200.0})
    check = design_check(controller, NOMINAL)
    assert check["verdict"] == "unstable"
    radius = discrete_loop(controller, "x", NOMINAL.x, across_path=True).spectral_radius()
    assert radius > 1.0
    assert f"closed-loop pole radius {radius:.4f}" in check["warnings"][0]


def test_a_controller_without_a_described_loop_has_no_design_check():
    class Plain:
        sample_time_s = 1e-3

    assert design_check(Plain(), NOMINAL) is None


def test_a_stated_screw_adds_the_two_mass_loop_and_a_soft_one_is_found_unstable():
    """With moving mass, stiffness and damping of both axes known (a plant file's [mechanics] or an identified
    file), the loop is also closed around the two-mass axis; the bundled screw (first mode near 100 Hz) keeps
    ``2dof`` stable, a screw 20 times softer puts its mode inside the observer's band."""
    from cosim.analysis.two_mass import TwoMassAxis
    from cosim.analysis.robustness import compliance_stability

    screw = {"moving_mass_x_kg": 20.0, "screw_stiffness_x_N_m": 7e6, "screw_damping_x_N_s_m": 1100.0,
             "moving_mass_y_kg": 8.0, "screw_stiffness_y_N_m": 3e6, "screw_damping_y_N_s_m": 470.0}
    stated = NominalPlant.from_mapping(screw)
    controller = make_controller("2dof", 1e-3, stated, {})
    check = design_check(controller, stated)
    assert set(check["axes"]["x"]) == {"rigid", "two_mass"}
    assert check["axes"]["x"]["two_mass"]["stable"]
    soft = NominalPlant.from_mapping({**screw, "screw_stiffness_x_N_m": 7e6 / 20})
    check = design_check(make_controller("2dof", 1e-3, soft, {}), soft)
    independent = compliance_stability(make_controller("2dof", 1e-3, soft, {}), soft,
                                       {"x": TwoMassAxis(20.0, 7e6 / 20, 1100.0), "y": TwoMassAxis(8.0, 3e6, 470.0)},
                                       np.array([1.0]))
    assert check["verdict"] == "unstable" and not check["axes"]["x"]["two_mass"]["stable"]
    assert independent["x"]["spectral_radius"][0] > 1.0
    assert "unstable on the two-mass model of the stated screw" in check["warnings"][0]
    assert check["axes"]["x"]["two_mass"]["spectral_radius"] == pytest.approx(independent["x"]["spectral_radius"][0])


def test_margins_are_remembered_only_for_a_loop_of_exactly_the_same_numbers():
    from cosim.analysis import margins

    controller = make_controller("ccc_dob", 1e-3, NOMINAL, {})
    loop = discrete_loop(controller, "x", NOMINAL.x)
    first = open_loop_margins(loop)
    assert first == margins._margins_of_loop(loop)  # the remembered answer is the computed one
    first["phase_margin_deg"] = -1.0  # a caller's change does not reach the memory
    assert open_loop_margins(loop) == margins._margins_of_loop(loop)
    nudged = dataclasses.replace(loop, gain_V_per_m=loop.gain_V_per_m * (1 + 1e-12))
    other = dataclasses.replace(loop, den=np.asarray(loop.den) * 1.0 + np.r_[0.0, 0.01, [0.0] * (len(loop.den) - 2)])
    for changed in (nudged, other):
        assert margins._loop_key(changed) != margins._loop_key(loop)
        assert open_loop_margins(changed) == margins._margins_of_loop(changed)
    assert open_loop_margins(other) != open_loop_margins(loop)

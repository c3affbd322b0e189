"""cosim identify on plants whose true values the tests know: the gates, the model structure, the uncertainties.

Each plant is LabAxis.fmu (tests/vendor_models/lab_axis.py, pythonfmu) behind a plant file
(tests/lab_plants.py): a spring to ground, no friction, a heavy axis on a weak drive, a two-mass axis with a
motor encoder, one step of dead time. Only the X axis is identified. The stated uncertainty (one standard
deviation) must cover the true error: the true value lies within three of them.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cosim.cli import main
from cosim.identification import gates
from cosim.identification.estimators import Estimate, sensor_estimate
from cosim.control.identified import load_identified
from lab_plants import lab_plant_file

pytest.importorskip("pythonfmu")
NOISE_M = 1e-7  # table encoder noise of every plant here [m]


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    from vendor_models.build import build_model

    folder = tmp_path_factory.mktemp("lab")
    build_model("lab_axis.py", folder)
    return folder


def identify_lab(folder, name, x_params, *args, **plant):
    params = {"noise_std": NOISE_M, "seed": 7, **x_params}
    path = lab_plant_file(folder, name, params, **plant)
    out = folder / f"id_{name}"
    code = main(["identify", "--plant", str(path), "--axes", "x", "--out", str(out), "--no-plot", *args])
    assert code == 0
    data = json.loads((out / "identified.json").read_text())
    return data["axes"]["x"], load_identified(out / "identified.toml"), (out / "identified.toml").read_text(), data


def within_3_sigma(estimate: dict, true_value: float) -> bool:
    return abs(estimate["value"] - true_value) <= 3.0 * estimate["std"]


def test_a_spring_to_ground_is_found_and_written_with_the_right_mass(lab):
    m, c, k = 20.0, 100.0, 2e4
    axis, plant, text, _ = identify_lab(lab, "spring", {"m1": m, "c1": c, "k_ground": k})
    assert axis["model_structure"]["chosen"] == "rigid + spring to ground"
    assert axis["ground_stiffness"]["status"] == "measured"
    assert within_3_sigma(axis["ground_stiffness"], k), axis["ground_stiffness"]
    assert within_3_sigma(axis["J"], m), axis["J"]  # before: 14.5 kg, the spring taken for mass
    assert plant.x.J == pytest.approx(axis["J"]["value"], rel=1e-5)
    assert plant.mechanics.x.ground_stiffness == pytest.approx(axis["ground_stiffness"]["value"], rel=1e-5)
    assert "ground_stiffness_x_N_m" in text
    assert within_3_sigma(axis["B"], c), axis["B"]  # the jogs' force less the spring's


def test_a_frictionless_axis_gets_zero_friction_below_detection_and_no_feedforward(lab):
    from controllers._blocks import plan_compensation

    axis, plant, text, _ = identify_lab(lab, "frictionless", {"m1": 20.0, "c1": 100.0})
    coulomb = axis["coulomb_friction"]
    assert coulomb["status"] == "below detection"
    assert coulomb["detection_limit"] >= 3 * coulomb["std"] and abs(coulomb["value"]) < coulomb["detection_limit"]
    assert plant.mechanics.x.coulomb_friction == 0.0
    assert plant.mechanics.x.static_friction is None and plant.mechanics.x.stribeck_velocity is None
    assert plant.mechanics.x.presliding_travel is None
    assert "below detection" in text
    terms = plan_compensation("x", plant.mechanics.x, "auto", "auto", 2.0)
    assert not terms.friction_on
    # before: a Stribeck velocity of 33 mm/s and a "first resonance" of 535 Hz above the excited band
    assert axis["resonance_frequency"] is None and plant.mechanics.x.resonance_frequency is None


def test_friction_above_detection_is_measured_within_its_uncertainty(lab):
    axis, plant, _, _ = identify_lab(lab, "friction", {"m1": 20.0, "c1": 100.0, "F_c": 15.0})
    assert axis["coulomb_friction"]["status"] == "measured"
    # tanh(v/v_eps) is 0.995 of F_c at the slowest jog (0.5 mm/s, v_eps 0.1 mm/s): the fit sees almost F_c
    assert axis["coulomb_friction"]["value"] == pytest.approx(15.0, rel=0.01)
    assert plant.mechanics.x.coulomb_friction == pytest.approx(axis["coulomb_friction"]["value"], rel=1e-5)


def test_a_heavy_axis_on_a_weak_drive_is_identified_with_scaled_jogs(lab):
    m, c = 400.0, 500.0
    axis, plant, _, data = identify_lab(lab, "heavy", {"m1": m, "c1": c}, force_constant_N_V=50.0,
                                        prior_mass_kg=m, prior_damping_N_s_m=c)
    drive_accel = 50.0 * 10.0 / m
    assert axis["experiment"]["jog_accel_m_s2"] == pytest.approx(0.2 * drive_accel)
    assert axis["experiment"]["multisine"]["rms_V"] == pytest.approx(0.05 / drive_accel * 10.0, rel=1e-9)
    assert within_3_sigma(axis["J"], m)
    assert axis["J"]["unit"] == "kg" and axis["B"]["unit"] == "N s/m"  # a linear axis in linear units
    assert plant.x.B == pytest.approx(c, rel=0.01)


def test_a_drive_too_weak_for_the_jogs_asked_for_names_the_jog_acceleration(lab, capsys):
    path = lab_plant_file(lab, "weak", {"m1": 400.0, "c1": 500.0}, force_constant_N_V=50.0, prior_mass_kg=400.0,
                          prior_damping_N_s_m=500.0)
    code = main(["identify", "--plant", str(path), "--axes", "x", "--out", str(lab / "id_weak"), "--no-plot",
                 "--jog-accel", "2"])
    assert code == 2
    assert "lower --jog-accel" in capsys.readouterr().err


def test_the_jog_acceleration_and_excitation_are_options(lab):
    axis, _, _, _ = identify_lab(lab, "options", {"m1": 20.0, "c1": 100.0}, "--jog-accel", "0.5",
                                 "--excitation", "0.002")
    assert axis["experiment"]["jog_accel_m_s2"] == 0.5
    assert axis["experiment"]["multisine"]["rms_V"] == pytest.approx(0.002 * 10.0, rel=1e-9)


def test_a_two_mass_axis_gets_its_resonance_mass_and_screw_within_three_sigma(lab):
    m1, m2, k, c = 8.0, 12.0, 2e6, 200.0
    axis, plant, _, _ = identify_lab(lab, "twomass", {"m1": m1, "m2": m2, "k12": k, "c12": c, "c1": 100.0},
                                     motor_encoder=True)
    assert axis["model_structure"]["chosen"] == "two-mass"
    c1 = 100.0
    a = np.array([[0, 1, 0, 0], [-k / m1, -(c + c1) / m1, k / m1, c / m1], [0, 0, 0, 1], [k / m2, c / m2, -k / m2, -c / m2]])
    mode = max(np.linalg.eigvals(a), key=lambda e: e.imag)  # the oscillating pole pair of the true plant
    for name, true in (("J", m1 + m2), ("moving_mass", m2), ("screw_stiffness", k), ("screw_damping", c)):
        assert axis[name]["status"] == "measured"
        assert within_3_sigma(axis[name], true), (name, axis[name], true)
    # the fitted pole pair's modulus (its undamped frequency) and damping ratio, against the two masses'
    assert within_3_sigma(axis["resonance_frequency"], abs(mode) / (2 * math.pi)), axis["resonance_frequency"]
    assert within_3_sigma(axis["resonance_damping"], -mode.real / abs(mode)), axis["resonance_damping"]
    assert plant.mechanics.x.screw_stiffness == pytest.approx(axis["screw_stiffness"]["value"], rel=1e-5)


def test_one_step_of_dead_time_is_measured_and_does_not_bias_the_mass(lab):
    m = 20.0
    axis, plant, _, _ = identify_lab(lab, "deadtime", {"m1": m, "c1": 100.0, "delay_steps": 1})
    assert axis["model_structure"]["chosen"] == "rigid + dead time"
    assert within_3_sigma(axis["dead_time"], 1e-3), axis["dead_time"]
    assert within_3_sigma(axis["J"], m), axis["J"]
    assert axis["resonance_frequency"] is None  # no resonance invented to explain the phase lag
    assert plant.mechanics.x.dead_time == pytest.approx(axis["dead_time"]["value"], rel=1e-5)


def test_a_two_mass_axis_with_one_step_of_dead_time_gets_both(lab):
    """The delay costs the collocated experiment loop its phase at the resonance: a slower loop is needed (the
    refusal at the default 8 Hz names --loop-bandwidth)."""
    m1, m2, k, c, c1 = 8.0, 12.0, 2e6, 200.0, 100.0
    axis, plant, _, _ = identify_lab(lab, "twomass_delay", {"m1": m1, "m2": m2, "k12": k, "c12": c, "c1": c1,
                                                            "delay_steps": 1},
                                     "--loop-bandwidth", "4", motor_encoder=True)
    assert axis["model_structure"]["chosen"] == "two-mass + dead time"
    a = np.array([[0, 1, 0, 0], [-k / m1, -(c + c1) / m1, k / m1, c / m1], [0, 0, 0, 1], [k / m2, c / m2, -k / m2, -c / m2]])
    mode = max(np.linalg.eigvals(a), key=lambda e: e.imag)
    for name, true in (("J", m1 + m2), ("moving_mass", m2), ("screw_stiffness", k), ("dead_time", 1e-3),
                       ("resonance_frequency", abs(mode) / (2 * math.pi))):
        assert axis[name]["status"] == "measured"
        assert within_3_sigma(axis[name], true), (name, axis[name], true)


def test_the_stated_uncertainty_covers_the_spread_over_noise_seeds(lab):
    m, c = 20.0, 100.0
    values, stds = [], []
    for seed in (1, 2, 3, 4):
        axis, _, _, _ = identify_lab(lab, f"seed{seed}", {"m1": m, "c1": c, "noise_std": 3e-7, "seed": seed})
        assert within_3_sigma(axis["J"], m), (seed, axis["J"])
        values.append(axis["J"]["value"])
        stds.append(axis["J"]["std"])
    assert np.std(values, ddof=1) <= 3.0 * np.mean(stds), (values, stds)


def test_a_noise_dominated_response_leaves_the_mass_unresolved_and_a_larger_excitation_resolves_it(lab):
    m, c = 20.0, 100.0
    noisy = {"m1": m, "c1": c, "noise_std": 2e-6, "seed": 1}  # before: 18.5 +- 0.57 kg and a 371 Hz "resonance"
    axis, plant, text, data = identify_lab(lab, "noisy", noisy)
    assert axis["J"]["status"] == "not resolved" and "raise --excitation" in axis["J"]["reason"]
    assert plant.x.J == 20.0  # the prior stands, and says so
    assert "not resolved, prior kept" in text
    assert data["status"] == "incomplete" and any("mass not resolved" in w for w in data["warnings"])
    assert axis["resonance_frequency"] is None and plant.mechanics.x.resonance_frequency is None
    assert within_3_sigma(axis["B"], c)  # what the jogs measured is still written
    axis, _, _, data = identify_lab(lab, "noisy_excited", noisy, "--excitation", "0.05")
    assert data["status"] == "complete"
    assert axis["J"]["status"] == "measured" and within_3_sigma(axis["J"], m), axis["J"]


# -- the gates themselves --------------------------------------------------------------------------------------
def test_a_bad_frequency_response_fit_fails_the_gate():
    good = gates.judge(Estimate(4.4e-4, 1e-7, "kg m^2"), fit_residual=0.008)
    bad = gates.judge(Estimate(4.4e-4, 1e-7, "kg m^2"), fit_residual=57.0)
    assert good.measured
    assert bad.status == "not resolved" and "does not explain" in bad.reason


def test_a_resonance_above_the_highest_excited_line_is_not_resolved():
    verdict = gates.judge(Estimate(412.0, 1.0, "Hz"), fit_residual=1.0, band_Hz=(2.0, 400.0))
    assert verdict.status == "not resolved" and "outside the excited band" in verdict.reason
    assert gates.judge(Estimate(399.0, 1.0, "Hz"), fit_residual=1.0, band_Hz=(2.0, 400.0)).measured


def test_an_estimate_the_data_cannot_support_or_a_wrong_sign_is_not_resolved():
    assert gates.judge(Estimate(0.122, 530.0, "kg")).status == "not resolved"  # the mass
    assert gates.judge(Estimate(-3.0, 0.1, "kg")).status == "not resolved"
    negative = gates.judge(Estimate(-2.0, 0.1, "N"), detectable_zero=True)
    assert negative.status == "not resolved" and "negative" in negative.reason
    small = gates.judge(Estimate(6e-5, 1.1e-3, "N"), detectable_zero=True)  # the friction
    assert small.status == "below detection" and small.detection_limit == pytest.approx(3.3e-3)


def test_drift_at_rest_is_reported_as_drift_not_noise():
    rng = np.random.default_rng(3)
    step = 1e-3
    t = np.arange(300) * step
    rest = 15e-6 * t + rng.normal(0.0, 0.2e-6, len(t))  # 15 um/s and 0.2 um of noise
    creep = np.arange(0, 200) * 1e-6
    sensor = sensor_estimate(creep, rest, "m", step)
    assert sensor.drift_at_rest is not None
    assert abs(sensor.drift_at_rest.value - 15e-6) <= 3 * sensor.drift_at_rest.std
    assert sensor.noise_at_rest.value == pytest.approx(0.2e-6, rel=0.15)
    still = sensor_estimate(creep, rng.normal(0.0, 0.2e-6, len(t)), "m", step)
    assert still.drift_at_rest is None


def test_bad_jog_acceleration_or_excitation_is_refused_naming_the_option():
    from cosim.errors import ConfigError
    from cosim.identification.experiments import ExperimentSettings

    with pytest.raises(ConfigError, match="--jog-accel must be a positive number"):
        ExperimentSettings(jog_accel_m_s2=-1.0)
    with pytest.raises(ConfigError, match="--jog-accel must be a positive number"):
        ExperimentSettings(jog_accel_m_s2=math.nan)
    with pytest.raises(ConfigError, match="--excitation 0.9"):
        ExperimentSettings(excitation_fraction=0.9)

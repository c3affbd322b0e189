"""cosim identify: estimates against the values set in the FMU, through plant files, and the loop to 2dof.

The plant's true parameters are drawn here (fixed seed) and passed with --param; they are read back only to
compare with what identification measured.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import ConfigError
from cosim.control.identified import load_identified
from cosim.master.runner import RunConfig, run

ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "fmus" / "xytable.fmu"
pytestmark = pytest.mark.skipif(not FMU.is_file(), reason="fmus/xytable.fmu not built")
LEAD = 0.01 / (2 * math.pi)
#: Defaults of xytable.fmu's parameters that the test changes (fmus/xytable/modelDescription.xml).
DEFAULTS = {"J_x": 4.36e-4, "J_y": 3.0e-4, "B_x": 9.4e-3, "B_y": 9.1e-3, "F_c_x": 40.0, "F_c_y": 25.0,
            "F_s_x": 60.0, "F_s_y": 37.5, "k_screw_x": 7e6, "k_screw_y": 3e6, "m_x": 20.0, "m_y": 8.0}
SIGMA0 = {"x": 4e6, "y": 2.5e6}
STRIBECK_M_S = 1e-3
BACKLASH_M = 2e-6


def random_plant(seed: int) -> dict[str, float]:
    """Every changed parameter within +-40 % of its default; static friction at least the Coulomb friction (the
    FMU refuses less)."""
    rng = np.random.default_rng(seed)
    values = {name: value * rng.uniform(0.6, 1.4) for name, value in DEFAULTS.items()}
    for a in "xy":
        while values[f"F_s_{a}"] < values[f"F_c_{a}"]:
            values[f"F_s_{a}"] = DEFAULTS[f"F_s_{a}"] * rng.uniform(0.6, 1.4)
    return values


def resonance_Hz(truth: dict[str, float], a: str) -> float:
    J, m, k = truth[f"J_{a}"], truth[f"m_{a}"], truth[f"k_screw_{a}"]
    j_m = J - m * LEAD ** 2
    return math.sqrt(k * (LEAD ** 2 / j_m + 1.0 / m)) / (2 * math.pi)


@pytest.fixture(scope="module")
def changed_plant(tmp_path_factory):
    truth = random_plant(seed=16)
    out = tmp_path_factory.mktemp("identify")
    args = ["identify", "--fmu", str(FMU), "--out", str(out / "id")]
    for name, value in truth.items():
        args += ["--param", f"{name}={value!r}"]
    assert main(args) == 0
    return truth, out / "id"


def test_estimates_land_near_the_values_set_in_the_fmu(changed_plant):
    truth, out = changed_plant
    data = json.loads((out / "identified.json").read_text())
    assert data["status"] == "complete" and data["warnings"] == []
    for a in "xy":
        axis = data["axes"][a]
        # the data choose the FMU's structure: a compliant screw, no spring to ground, no delay in the loop
        assert axis["model_structure"]["chosen"] == "two-mass"
        assert axis["ground_stiffness"] is None and axis["dead_time"] is None
        assert axis["J"]["value"] == pytest.approx(truth[f"J_{a}"], rel=0.05)
        assert axis["B"]["value"] == pytest.approx(truth[f"B_{a}"], rel=0.15)
        assert axis["coulomb_friction"]["value"] == pytest.approx(truth[f"F_c_{a}"], rel=0.10)
        assert axis["resonance_frequency"]["value"] == pytest.approx(resonance_Hz(truth, a), rel=0.03)
        # what the contract does not grade but the experiments resolve on this plant
        assert axis["static_friction"]["value"] == pytest.approx(truth[f"F_s_{a}"], rel=0.10)
        assert axis["moving_mass"]["value"] == pytest.approx(truth[f"m_{a}"], rel=0.10)
        assert axis["screw_stiffness"]["value"] == pytest.approx(truth[f"k_screw_{a}"], rel=0.10)
        assert axis["table_encoder"]["resolution"]["value"] == pytest.approx(1e-6, rel=1e-6)
        assert axis["table_encoder"]["noise_at_rest"]["value"] == 0.0
        for key in ("J", "B", "coulomb_friction", "resonance_frequency"):
            assert 0 < axis[key]["std"] < 0.05 * abs(axis[key]["value"])
        assert axis["experiment"]["simulated_s"] < 15.0
        half = 0.05  # the default travel is 0.1 m, centred on the start at 0
        assert -half <= axis["experiment"]["position_range_m"][0] and axis["experiment"]["position_range_m"][1] <= half
        assert axis["experiment"]["command_peak_V"] < 10.0


def test_identified_toml_is_a_plant_files_nominal_and_mechanics(changed_plant):
    truth, out = changed_plant
    plant = load_identified(out / "identified.toml")
    data = json.loads((out / "identified.json").read_text())
    assert plant.x.J == pytest.approx(data["axes"]["x"]["J"]["value"], rel=1e-5)
    assert plant.x.K == 0.49 and plant.x.lead_m_per_rad == pytest.approx(LEAD)
    assert plant.mechanics.x.coulomb_friction == pytest.approx(data["axes"]["x"]["coulomb_friction"]["value"],
                                                               rel=1e-5)
    assert plant.mechanics.y.screw_stiffness == pytest.approx(data["axes"]["y"]["screw_stiffness"]["value"],
                                                              rel=1e-5)
    assert plant.mechanics.x.viscous_friction == 0.0  # all of it is in B
    for a in "xy":  # the motor encoder measures the backlash, in the key 2dof's compensation reads
        backlash = data["axes"][a]["backlash"]
        assert backlash["status"] == "measured", backlash
        assert abs(backlash["value"] - BACKLASH_M) <= 3 * backlash["std"], backlash
        assert getattr(plant.mechanics, a).backlash == pytest.approx(backlash["value"], rel=1e-5)
    for name in ("bode.png", "friction.png", "timeseries.png", "experiments.npz"):
        assert (out / name).stat().st_size > 0


def _contour_mean_um(tmp_path: Path, name: str, truth: dict[str, float], **fields) -> float:
    report = run(RunConfig(fmu=FMU, controller="2dof", params=dict(truth), out=tmp_path / name, plot=False,
                           progress=False, timeseries_format="none", **fields))
    assert report.outcome.error is None
    return report.summary["contour_error_mean_mm"] * 1e3


def test_2dof_from_identified_toml_is_within_25_percent_of_2dof_given_the_truth(changed_plant, tmp_path):
    truth, out = changed_plant
    true_numbers = {}
    for a in "xy":
        true_numbers.update({f"J_{a}": truth[f"J_{a}"], f"B_{a}": truth[f"B_{a}"],
                             f"coulomb_friction_{a}_N": truth[f"F_c_{a}"], f"static_friction_{a}_N": truth[f"F_s_{a}"],
                             f"stribeck_velocity_{a}_m_s": STRIBECK_M_S, f"moving_mass_{a}_kg": truth[f"m_{a}"],
                             f"screw_stiffness_{a}_N_m": truth[f"k_screw_{a}"], f"backlash_{a}_m": BACKLASH_M,
                             f"presliding_travel_{a}_m": truth[f"F_c_{a}"] / SIGMA0[a]})
    given = _contour_mean_um(tmp_path, "true", truth, nominal=true_numbers)
    identified = _contour_mean_um(tmp_path, "identified", truth, identified=out / "identified.toml")
    assert identified <= 1.25 * given, (identified, given)


def test_run_and_analyze_read_the_identified_file(changed_plant, tmp_path, capsys):
    truth, out = changed_plant
    report = run(RunConfig(fmu=FMU, controller="2dof", params=dict(truth), identified=out / "identified.toml",
                           nominal={"J_x": 5e-4}, out=tmp_path / "run", plot=False, progress=False,
                           timeseries_format="none", stop_time_s=0.3))
    summary = report.summary
    assert summary["nominal_model"]["J_x"] == 5e-4  # --nominal applies on top
    assert summary["nominal_model"]["J_y"] == pytest.approx(load_identified(out / "identified.toml").y.J)
    assert summary["mechanics"]["coulomb_friction_x_N"] == pytest.approx(
        json.loads((out / "identified.json").read_text())["axes"]["x"]["coulomb_friction"]["value"], rel=1e-5)
    assert summary["identified"] == str(out / "identified.toml")
    assert main(["analyze", "--controller", "p", "--identified", str(out / "identified.toml"),
                 "--out", str(tmp_path / "analyze")]) == 0
    analysis = json.loads((tmp_path / "analyze" / "analysis.json").read_text())
    plant = load_identified(out / "identified.toml")
    assert analysis["axes"]["x"]["mode_Hz"] == pytest.approx(plant.mechanics.x.resonance_frequency, rel=0.01)
    assert analysis["encoder_resolution_m"] == pytest.approx(1e-6, rel=1e-6)
    assert "suggested tau: none" in capsys.readouterr().out  # p has no observer


def test_a_bad_identified_file_is_refused_with_what_to_fix(tmp_path):
    bad = tmp_path / "identified.toml"
    bad.write_text("[nominal]\nkind = \"rotary\"\nJ_x = -1\n")
    with pytest.raises(ConfigError, match="J must be a positive"):
        load_identified(bad)
    bad.write_text("[nominal]\n[signals]\nx = 1\n")
    with pytest.raises(ConfigError, match="unknown tables"):
        load_identified(bad)
    bad.write_text("[nominal]\n[mechanics]\ncoulomb_friction_z_N = 3\n")
    with pytest.raises(ConfigError, match="unknown key"):
        load_identified(bad)
    with pytest.raises(ConfigError, match="does not exist"):
        load_identified(tmp_path / "missing.toml")
    linear = tmp_path / "linear.toml"
    linear.write_text("[nominal]\nkind = \"linear\"\nmass_x = 20\nmass_y = 8\ndamping_x = 300\ndamping_y = 200\n"
                      "force_constant_x = 300\nforce_constant_y = 300\n[mechanics]\ncoulomb_friction_x_N = 4\n")
    plant = load_identified(linear)
    assert (plant.x.J, plant.x.B, plant.x.K, plant.x.lead_m_per_rad) == (20, 300, 300, 1.0)
    assert plant.mechanics.x.coulomb_friction == 4


# -- through a plant file: a vendor FMU with torque inputs, mm and degrees ------------------------------------
def test_identification_through_a_plant_files_unit_conversions(vendor, tmp_path):
    """TorqueTableXY: torque [N.m] in, mm and deg out, J in kg.m2 and B in N.m.s/rad as FMU parameters."""
    J_x, B_x, J_y, B_y = 5.7e-4, 6.1e-3, 2.2e-4, 1.21e-2
    out = tmp_path / "id"
    assert main(["identify", "--plant", str(vendor / "torque_table.toml"), "--out", str(out), "--no-plot",
                 "--param", f"inertia_x={J_x}", "--param", f"friction_x={B_x}",
                 "--param", f"inertia_y={J_y}", "--param", f"friction_y={B_y}"]) == 0
    data = json.loads((out / "identified.json").read_text())
    for a, J, B in (("x", J_x, B_x), ("y", J_y, B_y)):
        axis = data["axes"][a]
        assert axis["J"]["value"] == pytest.approx(J, rel=0.01)
        assert axis["B"]["value"] == pytest.approx(B, rel=0.02)
        # a frictionless, rigid plant: no friction force, no Stribeck rise, no resonance
        assert abs(axis["coulomb_friction"]["value"]) < 0.5
        assert axis["static_friction"] is None
        assert axis["resonance_frequency"] is None and axis["moving_mass"] is None
    plant = load_identified(out / "identified.toml")
    assert plant.mechanics.x.resonance_frequency is None and plant.mechanics.x.screw_stiffness is None


def test_identification_of_linear_axes_without_a_motor_encoder(vendor, tmp_path):
    """LinearAxis x2: force in through the force constant, position only; the nominal model is m, c."""
    out = tmp_path / "id"
    assert main(["identify", "--plant", str(vendor / "linear_axes.toml"), "--out", str(out), "--no-plot",
                 "--axes", "x", "--param", "x_axis.mass=230", "--param", "x_axis.damping=2900"]) == 0
    data = json.loads((out / "identified.json").read_text())
    assert data["kind"] == "linear"
    axis = data["axes"]["x"]
    assert axis["motor_encoder"] is None
    assert axis["J"]["value"] == pytest.approx(230.0, rel=0.02)
    assert axis["B"]["value"] == pytest.approx(2900.0, rel=0.02)
    text = (out / "identified.toml").read_text()
    assert 'kind = "linear"' in text and "mass_x = " in text and "force_constant_x" in text
    assert load_identified(out / "identified.toml").x.J == pytest.approx(230.0, rel=0.02)


def test_a_prior_far_off_is_refused_instead_of_measuring_the_oscillating_loop(tmp_path, capsys):
    out = tmp_path / "id"
    out.mkdir()
    (out / "identified.toml").write_text("[nominal]\n")  # an earlier result: a failed one leaves it alone
    assert main(["identify", "--fmu", str(FMU), "--axes", "x", "--nominal", "J_x=4.36e-3", "--out", str(out),
                 "--no-plot"]) == 2
    assert "did not follow its reference" in capsys.readouterr().err
    assert (out / "identified.toml").read_text() == "[nominal]\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["id"]  # no staging folder or lock left beside it

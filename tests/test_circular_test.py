"""`cosim circular-test` on the bundled plant: the diagnostics recover what the plant injects."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.errors import ConfigError
from cosim.master.runner import RunConfig
from cosim.studies.circular_test import VIEW_KEYS, CircularTest, flat_figures, run_circular_test

ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "fmus" / "xytable.fmu"
SEMI_CLOSED_LOOP = str(ROOT / "examples" / "semi_closed_loop.py")
#: The plant's linear numbers (its modelDescription start values).
J = {"x": 4.36e-4, "y": 3.0e-4}
B = {"x": 0.0094, "y": 0.0091}
K, P = 0.49, 0.01 / (2 * math.pi)


def circular(tmp_path: Path, controller: str, params: dict, controller_params: dict | None = None,
             **test) -> dict:
    config = RunConfig(fmu=FMU, controller=controller, params=params, controller_params=controller_params or {},
                       plot=False, progress=False)
    report = run_circular_test(CircularTest(run=config, out=tmp_path / "ct", **test))
    assert report.exit_code == 0, report.result.get("error")
    return report.result


def test_a_perfect_tracker_reads_zero(tmp_path: Path) -> None:
    """2dof on the linear plant with exact scales tracks the circle to the nm: every figure is ~0."""
    r = circular(tmp_path, "2dof", {"nonlinear": False, "encoder_resolution": 0.0}, {"friction_ff": False})
    for view in (r, r["feedback"]):
        for key in VIEW_KEYS:
            assert abs(view[key]) < 0.01, key
        assert abs(view["scaling_mismatch_um_per_m"]) < 0.1
        assert abs(view["lsc_centre_offset_x_um"]) < 0.01 and abs(view["lsc_centre_offset_y_um"]) < 0.01
        assert all(abs(s["height_um"]) < 0.01 for spikes in view["spikes"].values() for s in spikes)


def test_the_nonlinear_plant_with_squareness_backlash_and_friction_off_reads_no_diagnostic(tmp_path) -> None:
    r = circular(tmp_path, "2dof", {"squareness": False, "backlash": False, "friction": False})
    assert abs(r["squareness_um_per_m"]) < 1.0
    assert abs(r["servo_mismatch_ms"]) < 0.05
    assert abs(r["backlash_x_um"]) < 1.0 and abs(r["backlash_y_um"]) < 1.0


def test_squareness_and_the_servo_mismatch_of_the_gains_are_recovered(tmp_path: Path) -> None:
    """`p` on the rigid plant, squareness 200 urad: the tool point reads 200 um/m, the scales (Annex E) none; the
    Y loop is slower (Kv = kp K p / B smaller), and the mismatch reads as the closed loops' lag difference."""
    r = circular(tmp_path, "p", {"friction": False, "backlash": False, "compliance": False,
                                 "squareness_angle": 2e-4})
    assert r["squareness_um_per_m"] == pytest.approx(200.0, rel=0.1)
    assert abs(r["feedback"]["squareness_um_per_m"]) < 2.0
    gains = r["controller"]["parameters"]
    omega = 0.05 / 0.02

    def lag_s(axis: str) -> float:  # phase lag of J s^2 + B s + kp K p at the circle's frequency, as a time
        kp = gains[f"kp_{axis}"]
        return math.atan2(B[axis] * omega, kp * K * P - J[axis] * omega ** 2) / omega

    expected_ms = (lag_s("y") - lag_s("x")) * 1e3
    velocity_gain_ms = (B["y"] / (gains["kp_y"] * K * P) - B["x"] / (gains["kp_x"] * K * P)) * 1e3
    assert expected_ms > 20 and velocity_gain_ms == pytest.approx(expected_ms, rel=0.02)
    for view in (r, r["feedback"]):
        assert view["servo_mismatch_ms"] == pytest.approx(expected_ms, rel=0.1)
        assert abs(view["backlash_x_um"]) < 2.0 and abs(view["backlash_y_um"]) < 2.0


def test_backlash_per_axis_is_recovered_by_a_semi_closed_loop(tmp_path: Path) -> None:
    """Loop on the motor encoders: the table lags its motor by half the backlash against the travel. Friction
    makes the contact change side at the velocity reversal; a stiff screw keeps its deflection 2 F_c/k below
    0.2 um, so what the test reads is the backlash."""
    params = {"squareness": False, "backlash_x": 10e-6, "backlash_y": 20e-6, "k_screw_x": 1e8, "k_screw_y": 1e8,
              "internal_step": 5e-5, "F_c_x": 8.0, "F_s_x": 8.0, "F_c_y": 5.0, "F_s_y": 5.0}
    r = circular(tmp_path, SEMI_CLOSED_LOOP, params, {"coulomb_friction_x_N": 8.0, "coulomb_friction_y_N": 5.0})
    assert r["backlash_x_um"] == pytest.approx(10.0, rel=0.1)
    assert r["backlash_y_um"] == pytest.approx(20.0, rel=0.1)
    assert abs(r["squareness_um_per_m"]) < 1.0 and abs(r["servo_mismatch_ms"]) < 0.05


def test_the_folder_holds_one_test_and_the_cli_prints_the_table(tmp_path: Path, capsys) -> None:
    out = tmp_path / "ct"
    code = main(["circular-test", "--fmu", str(FMU), "--controller", "2dof", "--param", "nonlinear=false",
                 "--run-in-deg", "180", "--feed-mm-s", "200", "--accel", "5", "--jerk", "200", "--out", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "circular deviation G, CW" in text and "servo mismatch" in text
    result = json.loads((out / "circular_test.json").read_text())
    assert result["status"] == "completed"
    assert result["test"]["plane"].startswith("XY") and result["test"]["feed_mm_s"] == pytest.approx(200.0)
    assert result["test"]["jerk_m_s3"] == 200.0
    for key in VIEW_KEYS:
        assert isinstance(result[key], float) and isinstance(result["feedback"][key], float)
    assert {p["file"] for p in result["plots"]} == {"polar.png", "polar_feedback.png"}
    for name in ("polar.png", "polar_feedback.png", "cw/timeseries.csv", "ccw/timeseries.csv", "cw/circular.csv",
                 "ccw/summary.json"):
        assert (out / name).is_file(), name
    assert json.loads((out / "ccw" / "summary.json").read_text())["trajectory"]["direction"] == "ccw"
    # a second test into the same folder replaces it whole
    assert main(["circular-test", "--fmu", str(FMU), "--controller", "p", "--param", "nonlinear=false",
                 "--directions", "ccw", "--no-plot", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [".cosim-result.json", "ccw", "circular_test.json"]
    assert not list(tmp_path.glob(".ct.*"))


def test_a_bad_set_up_is_refused_before_anything_runs(tmp_path: Path) -> None:
    base = RunConfig(fmu=FMU, controller="p", plot=False, progress=False)
    with pytest.raises(ConfigError, match="centripetal"):
        run_circular_test(CircularTest(run=base, out=tmp_path / "a", feed_m_s=0.2, accel_m_s2=1.0))
    with pytest.raises(ConfigError, match="run-in"):
        run_circular_test(CircularTest(run=base, out=tmp_path / "a", run_in_deg=0.0))
    assert main(["circular-test", "--fmu", str(FMU), "--jerk", "fast", "--out", str(tmp_path / "a")]) == 2
    with pytest.raises(ConfigError, match="directions"):
        run_circular_test(CircularTest(run=base, out=tmp_path / "a", directions=("up",)))
    assert not (tmp_path / "a").exists()


def test_a_failed_run_keeps_what_ran_and_says_so(tmp_path: Path) -> None:
    """A controller that raises in the CW run: the folder holds that run's rows and a failed circular_test.json."""
    bad = tmp_path / "bad.py"
    bad.write_text("from cosim.controller import Controller\n"
                   "class Bad(Controller):\n"
                   "    def reset(self):\n        pass\n"
                   "    def update(self, t_s, ref, meas):\n"
                   "        if t_s > 0.5:\n            raise RuntimeError('boom')\n"
                   "        return 0.0, 0.0\n")
    config = RunConfig(fmu=FMU, controller=str(bad), plot=False, progress=False)
    report = run_circular_test(CircularTest(run=config, out=tmp_path / "ct"))
    assert report.exit_code != 0
    result = json.loads((tmp_path / "ct" / "circular_test.json").read_text())
    assert result["status"] == "failed" and "CW run failed" in result["error"]
    assert (tmp_path / "ct" / "cw" / "timeseries.csv").is_file()


def test_a_plant_file_without_a_tool_point_is_evaluated_from_its_feedback(tmp_path: Path) -> None:
    """Through a plant file that maps only the scales, both views are the feedback, and the JSON says so."""
    assert main(["plant", "--fmu", str(FMU), "--template", "--out", str(tmp_path / "plant.toml")]) == 0
    assert main(["circular-test", "--plant", str(tmp_path / "plant.toml"), "--controller", "p", "--no-plot",
                 "--param", "nonlinear=false", "--out", str(tmp_path / "ct")]) == 0
    result = json.loads((tmp_path / "ct" / "circular_test.json").read_text())
    assert result["tool_point_source"].startswith("x, y: the plant outputs no x_true")
    assert result["circular_deviation_cw_um"] == result["feedback"]["circular_deviation_cw_um"]


@pytest.mark.parametrize("controller", ["p", "ccc", "ccc_dob", "2dof"])
def test_every_preset_reads_the_squareness_within_2_percent_at_speed(tmp_path: Path, controller: str) -> None:
    """R 12 mm at 150 mm/s, where the P-type loops lag the circle by up to 0.7 rad and a first-order ballbar model
    read 20 % off: the plant's 48.5 urad reads within 2 %, inside its stated uncertainty. The inertial coupling
    is off here: through the tilted Y axis it really moves the tool by a few % more at this speed (see
    docs/circular-test.md)."""
    r = circular(tmp_path, controller, {"inertial_coupling": False}, radius_m=0.012, feed_m_s=0.15,
                 accel_m_s2=5.0)
    assert r["squareness_um_per_m"] == pytest.approx(48.5, rel=0.02)
    assert abs(r["squareness_um_per_m"] - 48.5) <= 3 * r["uncertainty_um"]["squareness_um_per_m"] + 0.05
    assert abs(r["feedback"]["squareness_um_per_m"]) < 1.0


def test_a_lagging_loop_on_a_plant_without_backlash_reads_none(tmp_path: Path) -> None:
    """ccc on the linear plant: its time-varying contour gains bend the path in ways no ballbar error has, which a
    first-order model read as -2.6 / -14 um of backlash. Now no backlash is reported: each is either near 0
    within its uncertainty or not resolved, with the reason."""
    r = circular(tmp_path, "ccc", {"nonlinear": False})
    for axis in ("x", "y"):
        key = f"backlash_{axis}_um"
        value = r[key]
        if key in r["not_resolved"]:
            assert value is None or math.isnan(value)
            assert r["not_resolved"][key]
        else:
            assert abs(value) <= 3 * r["uncertainty_um"][key]
    flat = flat_figures(r)
    assert all(isinstance(flat[k], str) and flat[k].startswith("not resolved") for k in r["not_resolved"])

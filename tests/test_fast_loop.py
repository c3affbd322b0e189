"""The compiled loop gives the Python presets' results bit for bit, and is taken exactly when it applies.

Every preset and option combination below runs twice on the bundled FMU, once with the native
helpers and once with ``COSIM_NATIVE=0``; whenever :func:`cosim.controllers.compiled.compiled_form`
accepts a combination, the two time series must be identical (every value, NaN included), and
whenever it does not, the run must have stepped in Python. A later change to a preset's Python
mathematics without the same change in ``fast_loop.c`` fails here.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cosim import native
from cosim.controllers.compiled import compiled_form
from cosim.controllers.loading import make_controller
from cosim.control.nominal import NominalPlant
from cosim.master.runner import RunConfig, run

REPO = Path(__file__).resolve().parents[1]
FMU = REPO / "fmus" / "xytable.fmu"

needs_native = pytest.mark.skipif(native.library() is None, reason="no C compiler for the native helpers")

#: The bundled plant's mechanics as its plant file states them (fmus/xytable.toml), as controller parameters.
MECHANICS = {"coulomb_friction_x_N": 40.0, "coulomb_friction_y_N": 25.0, "static_friction_x_N": 60.0,
             "static_friction_y_N": 37.5, "stribeck_velocity_x_m_s": 0.001, "stribeck_velocity_y_m_s": 0.001,
             "presliding_travel_x_m": 1e-5, "presliding_travel_y_m": 1e-5, "moving_mass_x_kg": 20.0,
             "moving_mass_y_kg": 8.0, "screw_stiffness_x_N_m": 7e6, "screw_stiffness_y_N_m": 3e6,
             "backlash_x_m": 2e-6, "backlash_y_m": 2e-6}

COMBINATIONS = [
    ("p", {}, {}),
    ("p", {"kp_x": 400.0, "bandwidth_rad_s": 30}, {"scenario": "dc_disturbance"}),
    ("ccc", {}, {"scenario": "model_error"}),
    ("ccc", {"contour_estimate": "circular", "ccc_gain_ratio": 0.5}, {"scenario": "dc_disturbance"}),
    ("ccc", {"ccc_gain_ratio": 0}, {"params": {"nonlinear": False}}),
    ("ccc_dob", {}, {"scenario": "dc_disturbance"}),
    ("ccc_dob", {}, {"scenario": "model_error", "params": {"nonlinear": False}}),
    ("ccc_dob", {"contour_estimate": "circular"}, {"trajectory": "square"}),
    ("ccc_dob", {"dob_sensor": "motor"}, {"scenario": "dc_disturbance"}),
    ("ccc_dob", {"dob_sensor": "auto", "tau_motor_s": 0.003}, {}),
    ("ccc_dob", {"q_order": 3}, {"scenario": "dc_disturbance"}),
    ("ccc_dob", {"q_order": 6, "q_rel_degree": 3}, {}),
    ("ccc_dob", {"q_order": 3, "q_coefficients": "2.5,2.5,1"}, {}),
    ("ccc_dob", {"tau_s": 0.002}, {"scenario": "dc_disturbance"}),  # unstable: saturates, the clamp branch
    ("ccc_dob", {}, {"controller_sample_time_s": 0.002, "scenario": "dc_disturbance"}),
    ("2dof", {}, {"scenario": "dc_disturbance"}),
    ("2dof", {"feedforward": False, "friction_ff": False}, {}),
    ("2dof", {}, {"params": {"nonlinear": False}}),
    ("2dof", MECHANICS, {"scenario": "dc_disturbance"}),
    ("2dof", MECHANICS, {"params": {"nonlinear": False}}),
    ("2dof", {**MECHANICS, "dob_sensor": "table"}, {"scenario": "dc_disturbance"}),
    ("2dof", {**MECHANICS, "dob_sensor": "motor", "blend_time_s": 0}, {"trajectory": "square"}),
    ("2dof", {**MECHANICS, "dob_sensor": "motor"}, {"params": {"x0": 0.012, "y0": -0.004}, "stop_time_s": 0.3}),
    ("ccc_dob", {}, {"stop_time_s": 4.5}),  # two chunks of the record block (4096 rows)
    ("2dof", {**MECHANICS, "ff_advance_steps": 1.5, "deflection_ff": False}, {"scenario": "model_error"}),
    ("2dof", {**MECHANICS, "presliding_travel_x_m": 0, "stribeck_velocity_y_m_s": 0.01,
              "viscous_friction_x_N_s_m": 30.0, "backlash_force_N": 5.0}, {}),
    ("2dof", {**MECHANICS, "friction_ff": False, "q_order": 3}, {"controller_sample_time_s": 0.002}),
    ("2dof", {"coulomb_friction_x_N": 40.0, "compliance_ff": True, "moving_mass_y_kg": 8.0,
              "screw_stiffness_y_N_m": 3e6, "moving_mass_x_kg": 20.0, "screw_stiffness_x_N_m": 7e6,
              "contour_estimate": "linear"}, {"scenario": "dc_disturbance"}),
    ("2dof", {**MECHANICS, "tau_motor_s": 0.0005}, {"scenario": "dc_disturbance"}),  # saturates
    ("ccc_dob", {"dob_delay_steps_x": 1, "dob_delay_steps_y": 2}, {"scenario": "dc_disturbance"}),
    ("2dof", {**MECHANICS, "dob_delay_steps": 1, "q_order": 3}, {}),
]


def _run(tmp_path: Path, name: str, controller: str, params: dict, options: dict) -> tuple[np.ndarray, dict]:
    out = tmp_path / name
    config = RunConfig(fmu=FMU, controller=controller, controller_params=dict(params), out=out, plot=False,
                       progress=False, timeseries_format="npy", stop_time_s=options.get("stop_time_s", 1.0),
                       **{k: v for k, v in options.items() if k != "stop_time_s"})
    report = run(config)
    assert report.exit_code in (0, 15), report.summary["error"]  # 15: the combinations that saturate on purpose
    return np.load(out / "timeseries.npy"), json.loads((out / "summary.json").read_text())


@needs_native
@pytest.mark.parametrize("controller, params, options", COMBINATIONS,
                         ids=[f"{c}-{i}" for i, (c, _, _) in enumerate(COMBINATIONS)])
def test_compiled_and_python_presets_agree_bit_for_bit(tmp_path, monkeypatch, controller, params, options):
    sample = options.get("controller_sample_time_s", 1e-3)
    accepted = compiled_form(make_controller(controller, sample, NominalPlant.from_mapping({}), params)) is not None
    fast, fast_summary = _run(tmp_path, "fast", controller, params, options)
    monkeypatch.setenv("COSIM_NATIVE", "0")
    slow, slow_summary = _run(tmp_path, "python", controller, params, options)
    assert slow_summary["loop"] == "python"
    assert fast_summary["loop"] == ("compiled" if accepted else "python")
    assert fast.shape == slow.shape
    np.testing.assert_array_equal(fast, slow)  # NaN where NaN, every other value identical
    assert fast_summary["columns"] == slow_summary["columns"]
    assert fast_summary["controller"] == slow_summary["controller"]  # e.g. the observer's sensor actually used
    assert fast_summary["status"] == slow_summary["status"] and fast_summary["health"] == slow_summary["health"]


@needs_native
def test_every_preset_takes_the_compiled_loop():
    nominal = NominalPlant.from_mapping({})
    for name in ("p", "ccc", "ccc_dob", "2dof"):
        assert compiled_form(make_controller(name, 1e-3, nominal, {})) is not None
    assert compiled_form(make_controller("2dof", 1e-3, nominal, MECHANICS)).two_dof.compliance_on


def test_every_2dof_combination_in_the_equivalence_test_is_compiled():
    """So that the bit-for-bit comparison above really compares the two loops for 2dof."""
    nominal = NominalPlant.from_mapping({})
    for controller, params, options in COMBINATIONS:
        if controller == "2dof":
            sample = options.get("controller_sample_time_s", 1e-3)
            assert compiled_form(make_controller(controller, sample, nominal, params)) is not None, params


def test_user_controllers_and_preset_subclasses_run_in_python(tmp_path):
    _, summary = _run(tmp_path, "user", str(REPO / "examples" / "feedforward_p_controller.py"), {}, {})
    assert summary["loop"] == "python"
    subclass = tmp_path / "tweaked.py"
    subclass.write_text("from cosim.controllers import CrossCoupled\n\n"
                        "class Tweaked(CrossCoupled):\n"
                        "    def update(self, t_s, ref, meas):\n"
                        "        ux, uy, *rest = super().update(t_s, ref, meas)\n"
                        "        return (0.5 * ux, 0.5 * uy, *rest)\n")
    _, summary = _run(tmp_path, "subclass", str(subclass), {}, {})
    assert summary["loop"] == "python"


@needs_native
def test_open_loop_runs_compiled_with_the_python_results(tmp_path, monkeypatch):
    fast, summary = _run(tmp_path, "fast", "none", {}, {"scenario": "dc_disturbance"})
    assert summary["loop"] == "compiled"
    monkeypatch.setenv("COSIM_NATIVE", "0")
    slow, _ = _run(tmp_path, "slow", "none", {}, {"scenario": "dc_disturbance"})
    np.testing.assert_array_equal(fast, slow)


@needs_native
def test_a_motor_observer_without_motor_angles_fails_as_in_python(tmp_path, monkeypatch):
    """dob_sensor=motor on a plant without theta outputs: the preset's own message, exit 2, in both loops."""
    from cosim.master.algorithm import Master
    from cosim.fmi import FmuArchive, FmuSlave
    from cosim.trajectories import from_spec

    def one(native_on: bool):
        monkeypatch.setenv("COSIM_NATIVE", "1" if native_on else "0")
        with FmuArchive(FMU) as archive:
            slave = FmuSlave(archive, inputs=["d_x", "d_y", "u_x", "u_y"], outputs=["x", "y"])
            controller = make_controller("ccc_dob", 1e-3, NominalPlant.from_mapping({}), {"dob_sensor": "motor"})
            master = Master(slave, 1e-3, 0.01, controller=controller, trajectory=from_spec("circle"))
            outcome = master.run({})
            return master.loop, outcome

    loop_fast, fast = one(True)
    loop_slow, slow = one(False)
    assert (loop_fast, loop_slow) == ("compiled", "python")
    assert str(fast.error) == str(slow.error) and "dob_sensor=motor" in str(fast.error)
    assert fast.error.exit_code == 2 and fast.steps == slow.steps


@needs_native
@pytest.mark.parametrize("controller, params", [("p", {}), ("ccc_dob", {"dob_sensor": "auto"}), ("2dof", MECHANICS),
                                                ("none", {})])
def test_an_isolated_run_steps_compiled_chunks_in_the_child_with_the_same_results(tmp_path, controller, params):
    fast, summary = _run(tmp_path, "in-process", controller, params, {"scenario": "dc_disturbance"})
    isolated, isolated_summary = _run(tmp_path, "isolated", controller, params,
                                      {"scenario": "dc_disturbance", "isolate": True})
    assert summary["loop"] == isolated_summary["loop"] == "compiled"
    np.testing.assert_array_equal(isolated, fast)
    assert isolated_summary["controller"] == summary["controller"]


def test_an_isolated_user_controller_steps_in_python(tmp_path):
    _, summary = _run(tmp_path, "user", str(REPO / "examples" / "feedforward_p_controller.py"), {}, {"isolate": True,
                                                                                        "stop_time_s": 0.2})
    assert summary["loop"] == "python"


def test_the_compiled_transcriptions_are_of_the_present_python_code():
    """Fails when a preset's per-sample Python code changed: make the same change in src/cosim/native/fast_loop.c,
    run this file, then put the new fingerprint into TRANSCRIBED_FINGERPRINTS (until then the preset runs in
    Python, correct but slower). Whether the change is right is for tests/test_transcribed_numbers.py to say: it
    checks the numbers of this code against the control laws written out from their equations."""
    from cosim.controllers.compiled import TRANSCRIBED_FINGERPRINTS, fingerprint

    assert {name: fingerprint(name) for name in TRANSCRIBED_FINGERPRINTS} == TRANSCRIBED_FINGERPRINTS


@needs_native
def test_a_2dof_the_compiled_loop_does_not_implement_runs_in_python(tmp_path, monkeypatch):
    """A subclass of TwoDof, and a TwoDof whose Python code no longer matches its transcription."""
    subclass = tmp_path / "tweaked2dof.py"
    subclass.write_text("from cosim.controllers import TwoDof\n\n"
                        "class Tweaked(TwoDof):\n"
                        "    def update(self, t_s, ref, meas):\n"
                        "        ux, uy, *rest = super().update(t_s, ref, meas)\n"
                        "        return (0.5 * ux, 0.5 * uy, *rest)\n")
    _, summary = _run(tmp_path, "subclass", str(subclass), {}, {"stop_time_s": 0.2})
    assert summary["loop"] == "python"

    from cosim.controllers import compiled

    monkeypatch.setitem(compiled.TRANSCRIBED_FINGERPRINTS, "2dof", "0" * 16)
    compiled.transcription_current.cache_clear()
    try:
        nominal = NominalPlant.from_mapping({})
        assert compiled.compiled_form(make_controller("2dof", 1e-3, nominal, MECHANICS)) is None
        assert compiled.compiled_form(make_controller("ccc_dob", 1e-3, nominal, {})) is not None
        _, summary = _run(tmp_path, "changed", "2dof", {}, {"stop_time_s": 0.2})
        assert summary["loop"] == "python"
    finally:
        compiled.transcription_current.cache_clear()


def test_a_changed_preset_falls_back_to_python(monkeypatch):
    from cosim.controllers import compiled

    monkeypatch.setitem(compiled.TRANSCRIBED_FINGERPRINTS, "ccc", "0" * 16)
    compiled.transcription_current.cache_clear()
    try:
        controller = make_controller("ccc", 1e-3, NominalPlant.from_mapping({}), {})
        assert compiled.compiled_form(controller) is None
        assert compiled.compiled_form(make_controller("p", 1e-3, NominalPlant.from_mapping({}), {})) is not None
    finally:
        compiled.transcription_current.cache_clear()

"""cosim analyze: the loop it analyses is the loop the controller runs."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
from scipy.linalg import expm

from cosim.cli import analyze as analyze_cli
from cosim import analysis as analyze
from cosim.control.controller import Measurement, Reference
from cosim.controllers.loading import make_controller
from cosim.control.nominal import NominalPlant

from linear_plant import LinearAxis

NOMINAL = NominalPlant.canonical()
T = 1e-3


def test_p_loop_poles_match_an_independent_state_space_model():
    c = make_controller("p", T, NOMINAL)
    loop = analyze.discrete_loop(c, "x", NOMINAL.x)
    ax = NOMINAL.x
    # plant [theta, omega] with a held command, u = -Kp lead theta
    a = np.array([[0.0, 1.0, 0.0], [0.0, -ax.B / ax.J, ax.K / ax.J], [0.0, 0.0, 0.0]])
    phi = expm(a * T)
    closed = phi[:2, :2] - np.outer(phi[:2, 2], [c.kp_x * ax.lead_m_per_rad, 0.0])
    expected = np.sort_complex(np.linalg.eigvals(closed))
    got = np.sort_complex(np.roots(loop.characteristic_polynomial()))
    np.testing.assert_allclose(got, expected, atol=1e-9)


def _sine_response(controller, freq_hz: float, plant_scale: float = 1.0, cycles: int = 12):
    """Drive the X axis with a small sine reference through the real controller; amplitude and phase."""
    plant = LinearAxis(NOMINAL.x.scaled(plant_scale, plant_scale), T)
    plant_y = LinearAxis(NOMINAL.y, T)
    ref, meas = Reference(tx=1.0, ty=0.0), Measurement()  # path along x: CCC does not act on x
    n = int(round(max(cycles / freq_hz, 1.5) / T))
    t = np.arange(n) * T
    r = 1e-4 * np.sin(2 * np.pi * freq_hz * t)
    y = np.empty(n)
    for k in range(n):
        ref.x = r[k]
        meas.x, meas.y = plant.position_m, plant_y.position_m
        meas.theta_x, meas.theta_y = meas.x / plant.lead, meas.y / plant_y.lead  # rigid: motor = table
        y[k] = meas.x
        out = controller.update(t[k], ref, meas)
        plant.step(out[0])
        plant_y.step(out[1])
    last = t >= t[-1] - 4 / freq_hz  # steady state: least-squares fit of y = a sin + b cos
    basis = np.vstack([np.sin(2 * np.pi * freq_hz * t[last]), np.cos(2 * np.pi * freq_hz * t[last])]).T
    a, b = np.linalg.lstsq(basis, y[last], rcond=None)[0]
    return complex(a, b) / 1e-4


@pytest.mark.parametrize("name,freq_hz,scale,params", [
    ("ccc_dob", 2.0, 1.0, {}), ("ccc_dob", 15.0, 1.0, {}), ("ccc_dob", 15.0, 1.5, {}), ("p", 5.0, 1.2, {}),
    ("ccc_dob", 15.0, 1.2, {"dob_sensor": "motor"}), ("2dof", 40.0, 0.8, {"blend_time_s": 0.0}),
    ("2dof", 3.0, 0.8, {})])
def test_command_response_matches_a_simulation_of_the_controller(name, freq_hz, scale, params):
    if name == "2dof":  # the linear part: no reference feedforward, no friction model
        params = {**params, "feedforward": False, "friction_ff": False}
    c = make_controller(name, T, NOMINAL, params)
    simulated = _sine_response(c, freq_hz, scale)
    loop = analyze.discrete_loop(c, "x", NOMINAL.x.scaled(scale, scale))
    predicted = loop.responses(np.array([2 * np.pi * freq_hz]))["G_up"][0]
    assert simulated == pytest.approx(predicted, rel=1e-6)


def test_observer_removes_the_dc_disturbance_response():
    loop = analyze.discrete_loop(make_controller("ccc_dob", T, NOMINAL), "x", NOMINAL.x)
    p_loop = analyze.discrete_loop(make_controller("p", T, NOMINAL), "x", NOMINAL.x)
    low = np.array([1e-3])
    assert abs(p_loop.responses(low)["G_dp"][0]) == pytest.approx(1 / (NOMINAL.x.K * p_loop.gain_V_per_m), rel=1e-4)
    assert abs(loop.responses(low)["G_dp"][0]) < 1e-9
    r = loop.responses(np.geomspace(0.1, 3000, 200))
    np.testing.assert_allclose(r["S"] + r["T"], 1.0)


def test_command_step_per_encoder_count_matches_the_controller():
    c = make_controller("ccc_dob", T, NOMINAL)
    step_per_m, h2 = analyze.discrete_loop(c, "x", NOMINAL.x).noise_to_command()
    ref = Reference(tx=1.0, ty=0.0)  # error along the path: no CCC
    c.update(0.0, ref, Measurement(x=0.0, y=0.0))
    u_before = c.update(T, ref, Measurement(x=0.0, y=0.0))[0]
    u_after = c.update(2 * T, ref, Measurement(x=1e-6, y=0.0))[0]
    assert abs(u_after - u_before) == pytest.approx(step_per_m * 1e-6, rel=1e-9)
    assert h2 > step_per_m  # the noise keeps acting after the first sample


def test_tau_criteria():
    def evaluate(tau):
        c = make_controller("ccc_dob", T, NOMINAL, {"tau_s": tau})
        return analyze.evaluate_tau(c, NOMINAL, 1e-6, 0.1, (0.5, 2.0))

    fast, chosen, slow = evaluate(0.001), evaluate(0.004), evaluate(0.05)
    assert not fast.acceptable and chosen.acceptable and not slow.acceptable
    assert fast.command_noise_rms_V > 0.1 > chosen.command_noise_rms_V > slow.command_noise_rms_V
    assert slow.stable_inertia_range[1] < 2.0 < chosen.stable_inertia_range[1]
    assert chosen.stable_inertia_range[0] < 0.5


def test_cli_writes_plots_and_table(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    analyze_cli.register_cli(parser.add_subparsers())
    args = parser.parse_args(["analyze", "--controller", "ccc", "--out", str(tmp_path), "--param", "bandwidth_rad_s=25",
                              "--param", "J_x=5e-4"])
    assert args.func(args) == 0
    text = capsys.readouterr().out
    assert "suggested tau: none" in text and "stable J/Jn" in text
    for name in ("sensitivity.png", "command_response.png", "disturbance_response.png", "analysis.txt",
                 "analysis.json"):
        assert (tmp_path / name).stat().st_size > 0
    assert not (tmp_path / "q_filter.png").exists()  # no observer in ccc


def test_cli_rejects_bad_options():
    from cosim.errors import ConfigError
    parser = argparse.ArgumentParser()
    analyze_cli.register_cli(parser.add_subparsers())
    for argv in (["analyze", "--step", "0"], ["analyze", "--param", "tau_s"], ["analyze", "--param", "tau_s=-1"],
                 ["analyze", "--inertia-range", "2", "3"]):
        args = parser.parse_args(argv)
        with pytest.raises(ConfigError):
            args.func(args)

"""The XY-table FMU (fmus/xytable/model.c on fmus/framework) against closed form, in a few seconds: steady speeds
and spring deflections under a held command (both signs, saturated), the exact linear step below and above its
series branch, the inertial coupling's first motion, the encoder's rounding, the seeded noise against a second
implementation of its generator, and the communication point's tolerance at its edge."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from test_fmu_support import TWO_PI, Plant, start_values

QUIET = {"encoder_resolution": 0.0, "noise_std": 0.0}


def _settle(plant: Plant, seconds: float, h: float = 1e-3, **inputs: float) -> None:
    for _ in range(round(seconds / h)):
        plant.step(h, **inputs)


def _rigid(**params):
    """Every effect off except the ones named: a rigid axis of eq. 3 through the nonlinear integrator."""
    off = {"friction": False, "compliance": False, "backlash": False, "inertial_coupling": False,
           "squareness": False, "saturation": False}
    return Plant({**QUIET, **off, **params})


@pytest.mark.parametrize("u_x, u_y", [(15.0, -15.0), (-3.0, 4.0)])
def test_the_steady_speed_under_a_held_command_is_k_u_over_b(u_x, u_y):
    """J dw/dt + B w = K u': w settles at K u' / B with u' the command clamped to +-u_max (46 ms time constant,
    1 s held)."""
    prm = start_values()
    plant = _rigid(saturation=True)
    _settle(plant, 1.0, u_x=u_x, u_y=u_y, d_x=0.0, d_y=0.0)
    omega, theta = plant.get("omega_x", "omega_y"), plant.get("theta_x", "theta_y")
    for k, (a, u) in enumerate((("x", u_x), ("y", u_y))):
        applied = max(-prm["u_max"], min(prm["u_max"], u))
        assert omega[k] == pytest.approx(prm[f"K_{a}"] * applied / prm[f"B_{a}"], rel=1e-6)
    _settle(plant, 0.1, u_x=u_x, u_y=u_y, d_x=0.0, d_y=0.0)  # at the steady speed the angle grows as w t
    np.testing.assert_allclose(plant.get("theta_x", "theta_y") - theta, 0.1 * omega, rtol=1e-6)


def test_a_load_torque_shifts_the_steady_speed_by_d_over_b():
    """Also with a drive wired the other way (K_x < 0 is in its range) and another torque constant on Y."""
    prm = start_values() | {"K_x": -0.49, "K_y": 0.6}
    plant = _rigid(K_x=-0.49, K_y=0.6)
    _settle(plant, 1.0, u_x=2.0, u_y=0.0, d_x=-0.3, d_y=0.2)
    omega_x, omega_y = plant.get("omega_x", "omega_y")
    assert omega_x == pytest.approx((prm["K_x"] * 2.0 - 0.3) / prm["B_x"], rel=1e-6)
    assert omega_y == pytest.approx(0.2 / prm["B_y"], rel=1e-6)


def test_friction_at_a_steady_slide_takes_its_sliding_force_off_the_drive():
    """Rigid axes with LuGre friction sliding steadily at v = p w: z = g(v) / sigma0, so the friction force is
    g(v) = F_c + (F_s - F_c) / (1 + (v / v_s)^2) and K u = B w + p g(p w).

    At 0.32 m/s the bristles relax at sigma0 |v| / g = 32 000 /s, 3.2 per substep of the default 0.1 ms, where the
    integrator reads the sliding force 6 % high; a 10 us substep holds it to 1e-6."""
    prm = start_values()
    p = prm["lead"] / TWO_PI
    plant = _rigid(friction=True, internal_step=1e-5)
    _settle(plant, 1.0, u_x=-4.0, u_y=3.0, d_x=0.0, d_y=0.0)
    omega, theta = plant.get("omega_x", "omega_y"), plant.get("theta_x", "theta_y")
    _settle(plant, 0.1, u_x=-4.0, u_y=3.0, d_x=0.0, d_y=0.0)
    np.testing.assert_allclose(plant.get("theta_x", "theta_y") - theta, 0.1 * omega, rtol=1e-6)
    for k, (a, u) in enumerate((("x", -4.0), ("y", 3.0))):
        def g(v):
            return prm[f"F_c_{a}"] + (prm[f"F_s_{a}"] - prm[f"F_c_{a}"]) / (1 + (v / prm[f"v_s_{a}"]) ** 2)

        def balance(w):
            return prm[f"K_{a}"] * u - prm[f"B_{a}"] * w - p * math.copysign(g(p * w), w)

        expected = brentq(balance, -2e3, 2e3, xtol=1e-12)
        assert omega[k] == pytest.approx(expected, rel=1e-6)


def test_the_screw_deflects_by_the_friction_over_its_stiffness_plus_half_the_backlash():
    """Compliant screw with backlash and friction, sliding steadily: the screw carries the friction force, so the
    motor leads the table by F_f / k_screw + backlash / 2 along the travel."""
    prm = start_values()
    p = prm["lead"] / TWO_PI
    plant = Plant({**QUIET, "inertial_coupling": False, "squareness": False, "internal_step": 1e-5})
    _settle(plant, 1.0, u_x=1.0, u_y=-0.8, d_x=0.0, d_y=0.0)
    theta, omega, s = plant.get("theta_x", "theta_y"), plant.get("omega_x", "omega_y"), plant.get("x", "y")
    for k, a in enumerate("xy"):
        v = p * omega[k]
        g = prm[f"F_c_{a}"] + (prm[f"F_s_{a}"] - prm[f"F_c_{a}"]) / (1 + (v / prm[f"v_s_{a}"]) ** 2)
        lead_m = p * theta[k] - s[k]
        assert lead_m == pytest.approx(math.copysign(g / prm[f"k_screw_{a}"] + prm[f"backlash_{a}"] / 2, v),
                                       rel=1e-5)


def _phi(ah: float, h: float) -> tuple[float, float]:
    """phi1 = int_0^h e^(-a s) ds and phi2 = int_0^h phi1, by their Taylor series to 14 terms (a second statement
    of the FMU's four-term series; the terms left out are below 1e-40 of the sum for ah < 1e-3)."""
    phi1 = h * sum((-ah) ** k / math.factorial(k + 1) for k in range(14))
    phi2 = h * h * sum((-ah) ** k / math.factorial(k + 2) for k in range(14))
    return phi1, phi2


def test_the_linear_step_at_the_edge_of_its_series_is_exact_to_its_last_term():
    """B h / J = 0.99e-3, just inside the series branch: from rest theta = T/J phi2 and omega = T/J phi1, to a few
    units of the last place (the series' fourth term is 1.6e-14 of phi1 there)."""
    prm = start_values()
    a = prm["B_x"] / prm["J_x"]
    h = 0.99e-3 / a
    plant = Plant({**QUIET, "nonlinear": False})
    plant.step(h, u_x=2.5, u_y=0.0, d_x=0.0, d_y=0.0)
    torque = prm["K_x"] * 2.5
    phi1, phi2 = _phi(a * h, h)
    theta, omega = plant.get("theta_x", "omega_x")
    assert theta == pytest.approx(torque / prm["J_x"] * phi2, rel=4e-15, abs=0.0)
    assert omega == pytest.approx(torque / prm["J_x"] * phi1, rel=4e-15, abs=0.0)


def test_an_axis_without_static_friction_has_none_while_the_other_has_its_own():
    """F_s_y = F_c_y = 0 turns friction off on Y alone: Y settles at K u / B exactly, X is held back by its
    friction."""
    prm = start_values()
    plant = _rigid(friction=True, F_s_y=0.0, F_c_y=0.0, internal_step=1e-5)
    _settle(plant, 1.0, u_x=3.0, u_y=3.0, d_x=0.0, d_y=0.0)
    omega_x, omega_y = plant.get("omega_x", "omega_y")
    assert omega_y == pytest.approx(prm["K_y"] * 3.0 / prm["B_y"], rel=1e-6, abs=0.0)
    assert omega_x < 0.97 * prm["K_x"] * 3.0 / prm["B_x"]  # 40 N of friction on X take 4.3 % off


@pytest.mark.parametrize("h", [1e-5, 2e-3])
def test_the_linear_step_is_the_exact_solution_below_and_above_its_series_branch(h):
    """nonlinear = false: theta and omega after one held step from rest at speed w0, in closed form, for
    B h / J below 1e-3 (the series) and above it (expm1)."""
    prm = start_values()
    plant = Plant({**QUIET, "nonlinear": False})
    w0 = 0.0
    theta0 = 0.0
    for step in range(3):  # three steps: from rest, then from the speed reached
        u, d = (2.5, -0.1) if step % 2 == 0 else (-1.0, 0.05)
        plant.step(h, u_x=u, u_y=0.0, d_x=d, d_y=0.0)
        a = prm["B_x"] / prm["J_x"]
        torque = prm["K_x"] * u + d
        w_inf = torque / prm["B_x"]
        w1 = w_inf + (w0 - w_inf) * math.exp(-a * h)
        # theta0 + w_inf h + (w0 - w_inf)(1 - e^-ah) / a, written without its cancellation
        theta1 = theta0 + w0 * -math.expm1(-a * h) / a + w_inf * (math.expm1(-a * h) + a * h) / a
        theta_x, omega_x = plant.get("theta_x", "omega_x")
        assert omega_x == pytest.approx(w1, rel=1e-12, abs=1e-15)
        assert theta_x == pytest.approx(theta1, rel=1e-11, abs=1e-18)
        theta0, w0 = theta1, w1


def test_the_inertial_coupling_moves_x_by_the_off_diagonal_of_the_inverse_inertia():
    """Rigid axes from rest, a torque on Y only: over a short step the motor angles go as the column of M^-1,
    so theta_x / theta_y = -m_y sin(gamma) p^2 / J_x."""
    prm = start_values()
    p = prm["lead"] / TWO_PI
    gamma = 0.05
    plant = _rigid(inertial_coupling=True, squareness_angle=gamma, internal_step=1e-6)
    plant.step(1e-6, u_x=0.0, u_y=5.0, d_x=0.0, d_y=0.0)
    theta_x, theta_y = plant.get("theta_x", "theta_y")
    assert theta_x / theta_y == pytest.approx(-prm["m_y"] * math.sin(gamma) * p * p / prm["J_x"], rel=1e-4)


@pytest.mark.parametrize("x0_counts, reads", [(2.5, 3.0), (-2.5, -2.0), (2.4999, 2.0), (-2.5001, -3.0)])
def test_the_scales_round_to_the_nearest_count_ties_upward(x0_counts, reads):
    count = 1e-6
    plant = Plant({"encoder_resolution": count, "noise_std": 0.0, "x0": x0_counts * count, "y0": -x0_counts * count})
    x, y = plant.get("x", "y")
    assert x == pytest.approx(reads * count, abs=1e-15)
    assert y == pytest.approx(math.floor(-x0_counts + 0.5) * count, abs=1e-15)


_MASK = (1 << 64) - 1


def _splitmix64(z: int) -> int:
    z = (z + 0x9E3779B97F4A7C15) & _MASK
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & _MASK
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & _MASK
    return z ^ (z >> 31)


def _normal(seed: int, counter: int, stream: int) -> float:
    """The framework's counter-based normal number (fmus/framework/README.md): two splitmix64 words of the key
    ``(seed << 32) | stream`` and the counter, Box-Muller on them."""
    key = _splitmix64(((seed & 0xFFFFFFFF) << 32) | stream)
    a = _splitmix64(key ^ _splitmix64(2 * counter))
    b = _splitmix64(key ^ _splitmix64((2 * counter + 1) & _MASK))
    u1 = ((a >> 11) + 0.5) * 2.0 ** -53
    u2 = (b >> 11) * 2.0 ** -53
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2 * math.pi * u2)


@pytest.mark.parametrize("seed", [0, 7, -3])
def test_the_seeded_noise_is_the_documented_generator(seed):
    """x = s_x + noise_std * N(seed, steps taken, stream 0), y with stream 1 (the plant at rest: s = x0, y0)."""
    std = 2e-7
    plant = Plant({"encoder_resolution": 0.0, "noise_std": std, "seed": seed, "x0": 0.01, "y0": -0.02,
                   "nonlinear": False})
    for n in range(1, 6):
        plant.step(1e-3, u_x=0.0, u_y=0.0, d_x=0.0, d_y=0.0)
        x, y = plant.get("x", "y")
        assert x == pytest.approx(0.01 + std * _normal(seed, n, 0), rel=0, abs=1e-18)
        assert y == pytest.approx(-0.02 + std * _normal(seed, n, 1), rel=0, abs=1e-18)


def test_the_communication_point_is_checked_within_its_tolerance():
    """The tolerance is 1e-9 max(1, |t|) + 1e-6 h: a point 0.95 of it away is taken, 1.05 of it refused."""
    h = 1e-3
    for t_far, expected_ok in ((0.95, True), (1.05, False)):
        plant = Plant(dict(QUIET))
        _settle(plant, 0.01, h=h, u_x=0.0, u_y=0.0, d_x=0.0, d_y=0.0)
        t = plant.time
        tolerance = 1e-9 * max(1.0, abs(t)) + 1e-6 * h
        status_ok = True
        try:
            plant.fmu.doStep(t + t_far * tolerance, h)
        except Exception:  # fmpy raises on fmi2Error
            status_ok = False
        assert status_ok is expected_ok
        if not expected_ok:
            assert any("currentCommunicationPoint" in m for m in plant.errors())


@pytest.mark.parametrize("effects", [{"compliance": True, "inertial_coupling": False},
                                     {"compliance": False, "inertial_coupling": True}])
def test_a_table_heavier_than_the_axis_inertia_is_refused_with_either_effect(effects):
    """m_x (lead / 2 pi)^2 must stay below J_x when the table's mass enters the model (either effect)."""
    prm = start_values()
    p = prm["lead"] / TWO_PI
    plant = Plant({**QUIET, **effects, "m_x": 1.01 * prm["J_x"] / (p * p), "m_y": 1.0}, initialize=False)
    plant.fmu.enterInitializationMode()
    with pytest.raises(Exception):
        plant.fmu.exitInitializationMode()
    assert any("must be less than J_x" in m for m in plant.errors())


@pytest.mark.parametrize("omega_h, warned", [(0.45, False), (0.55, True)])
def test_a_coarse_internal_step_is_warned_of_at_half_a_radian_of_the_screw_mode(omega_h, warned):
    """Without friction the fastest mode is the screw's, w^2 = k (p^2 / (J - m p^2) + 1 / m); the FMU warns when
    w h > 0.5."""
    prm = start_values()
    p = prm["lead"] / TWO_PI
    rates = [math.sqrt(prm[f"k_screw_{a}"] * (p * p / (prm[f"J_{a}"] - prm[f"m_{a}"] * p * p) + 1 / prm[f"m_{a}"]))
             for a in "xy"]
    messages: list = []
    h = omega_h / max(rates)
    Plant({**QUIET, "friction": False, "internal_step": h}, messages=messages)
    coarse = [m for _, _, m in messages if "is coarse for the fastest" in m]
    assert bool(coarse) is warned
    for axis, rate in zip("xy", rates):  # each axis whose own w h passes 0.5, with its w
        assert any(f"fastest {axis} mode ({rate:.6g} rad/s)" in m for m in coarse) is (rate * h > 0.5)


def test_a_warning_of_the_model_check_does_not_stop_the_initialisation():
    """Backlash on with compliance off is a warning (backlash acts in the screw): the FMU initialises and runs."""
    messages: list = []
    plant = Plant({**QUIET, "compliance": False, "backlash": True}, messages=messages)
    assert any("with compliance = false it is ignored" in m for _, _, m in messages)
    plant.step(1e-3, u_x=1.0, u_y=0.0, d_x=0.0, d_y=0.0)
    assert plant.get("omega_x")[0] > 0.0


def test_the_value_reference_one_past_the_last_is_unknown():
    plant = Plant(dict(QUIET))
    last = max(v.valueReference for v in plant.variables.values())
    assert plant.fmu.getReal([last]) is not None
    with pytest.raises(Exception):
        plant.fmu.getReal([last + 1])
    assert any(f"value reference {last + 1}" in m for m in plant.errors())


def test_a_step_may_end_at_the_stop_time_but_not_after_it():
    plant = Plant(dict(QUIET), initialize=False)
    plant.fmu.setupExperiment(startTime=0.0, stopTime=0.01)
    plant.initialize()
    _settle(plant, 0.01, u_x=0.0, u_y=0.0, d_x=0.0, d_y=0.0)  # ten steps of 1 ms end at t = 0.01 s
    with pytest.raises(Exception):
        plant.fmu.doStep(plant.time, 1e-3)
    assert any("ends after stopTime" in m for m in plant.errors())


def test_static_friction_alone_holds_an_axis_below_breakaway():
    """F_c_y = 0, F_s_y = 10 N: friction is on (F_s > 0) and holds a drive torque below p F_s; without it the
    axis would turn at K u / B."""
    prm = start_values()
    p = prm["lead"] / TWO_PI
    u_y = 0.5 * p * 10.0 / prm["K_y"]  # half the breakaway torque
    plant = _rigid(friction=True, F_c_y=0.0, F_s_y=10.0)
    _settle(plant, 0.5, u_x=0.0, u_y=u_y, d_x=0.0, d_y=0.0)
    omega_y = plant.get("omega_y")[0]
    assert abs(omega_y) < 1e-3 * prm["K_y"] * u_y / prm["B_y"]

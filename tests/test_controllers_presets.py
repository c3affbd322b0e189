"""Preset controllers: interface, parameters, CCC geometry, observer against theory, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from cosim.control.controller import Measurement, Reference
from cosim.controllers.loading import make_controller
from cosim.controllers import PRESETS, circular_contour_error
from cosim.controllers._blocks import _dob_step_any_order, _dob_step_order4
from cosim.errors import ConfigError
from cosim.control.nominal import NominalPlant

from linear_plant import LinearAxis, run_circle

NOMINAL = NominalPlant.canonical()
T = 1e-3


def test_presets_are_the_reference_names():
    assert set(PRESETS) == {"p", "ccc", "ccc_dob", "2dof"}


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_update_returns_commands_and_named_signals(name):
    c = make_controller(name, T, NOMINAL)
    out = c.update(0.0, Reference(x=0.01, y=0.0), Measurement(x=0.0, y=0.0))
    assert len(out) == 2 + len(c.signal_names)
    assert all(isinstance(v, float) for v in out)
    params = c.parameters()
    assert params["preset"] == name and params["sample_time_s"] == T


def test_position_gain_design_rule():
    c = make_controller("p", T, NOMINAL, {"bandwidth_rad_s": 20.0})
    for kp, axis in ((c.kp_x, NOMINAL.x), (c.kp_y, NOMINAL.y)):
        # nominal closed loop s^2 + (B/J) s + Kp K lead / J has omega_n = 20 rad/s
        assert math.sqrt(kp * axis.K * axis.lead_m_per_rad / axis.J) == pytest.approx(20.0)
    assert c.kp_x == pytest.approx(223.6, rel=1e-3) and c.kp_y == pytest.approx(153.9, rel=1e-3)


def test_parameters_from_strings_and_recorded():
    c = make_controller("2dof", T, NOMINAL, {"tau_s": "0.005", "q_order": "5", "q_rel_degree": "3",
                                              "kp_x": "300", "gp_y": "10", "feedforward": "false",
                                              "q_coefficients": "5,10,10,5,1"})
    p = c.parameters()
    assert p["tau_s"] == 0.005 and p["q_order"] == 5 and p["q_rel_degree"] == 3
    assert p["kp_x"] == 300.0 and p["gp_y"] == 10.0 and p["feedforward"] is False
    assert p["q_coefficients"] == [5.0, 10.0, 10.0, 5.0, 1.0]


@pytest.mark.parametrize("name,params", [
    ("p", {"bandwidth_rad_s": 0}), ("p", {"kp_x": -1}), ("p", {"kp_y": "abc"}), ("p", {"unknown": 1}),
    ("ccc", {"gp_x": -1}), ("ccc", {"contour_estimate": "exact"}), ("ccc_dob", {"tau_s": 0}),
    ("ccc_dob", {"tau_s": -0.001}), ("ccc_dob", {"q_rel_degree": 1}), ("ccc_dob", {"q_order": 2.5}),
    ("ccc_dob", {"q_coefficients": "1,2"}), ("2dof", {"ff_advance_steps": -1}), ("2dof", {"feedforward": "maybe"}),
])
def test_invalid_parameters_raise_config_error(name, params):
    with pytest.raises(ConfigError):
        make_controller(name, T, NOMINAL, params)


def test_command_is_limited():
    for name in PRESETS:
        c = make_controller(name, T, NOMINAL)
        out = c.update(0.0, Reference(x=1.0, y=-1.0), Measurement(x=0.0, y=0.0))
        assert out[0] == 10.0 and out[1] == -10.0


def _ccc_signals(ref: Reference, meas: Measurement):
    c = make_controller("ccc", T, NOMINAL, {"gp_x": 150.0, "gp_y": 90.0})
    out = dict(zip(("u_x", "u_y") + c.signal_names, c.update(0.0, ref, meas)))
    return c, out


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 90.0, 135.0, 250.0])
def test_ccc_correction_vanishes_along_the_path_and_is_gp_n_nT_e_across(angle_deg):
    a = math.radians(angle_deg)
    t = np.array([math.cos(a), math.sin(a)])
    n = np.array([-t[1], t[0]])
    ref = Reference(x=0.01, y=0.02, vx=0.05 * t[0], vy=0.05 * t[1], tx=t[0], ty=t[1])
    along = np.array([ref.x, ref.y]) - 3e-4 * t
    _, out = _ccc_signals(ref, Measurement(x=along[0], y=along[1]))
    assert abs(out["ccc_x"]) < 1e-12 and abs(out["ccc_y"]) < 1e-12 and abs(out["contour_estimate"]) < 1e-15
    e = np.array([2e-4, -5e-4])  # any error; the correction is Gp n nT e
    c, out = _ccc_signals(ref, Measurement(x=ref.x - e[0], y=ref.y - e[1]))
    expected = np.array([c.gp_x, c.gp_y]) * (n * (n @ e))
    np.testing.assert_allclose([out["ccc_x"], out["ccc_y"]], expected, rtol=1e-12)
    # eq. 16-17 as printed on the right-hand side (eq. 17 with the corrected sign)
    mx, my = t
    assert out["ccc_x"] == pytest.approx(c.gp_x * (my**2 * e[0] - mx * my * e[1]), rel=1e-12)
    assert out["ccc_y"] == pytest.approx(c.gp_y * (mx**2 * e[1] - mx * my * e[0]), rel=1e-12)
    assert out["contour_estimate"] == pytest.approx(e[1] * mx - e[0] * my, rel=1e-12)  # eq. 12


@pytest.mark.parametrize("phi_deg", [0.0, 45.0, 200.0])
@pytest.mark.parametrize("radial_m", [-2e-3, 1e-6, 3e-3])
@pytest.mark.parametrize("lag_rad", [0.0, 0.1])
@pytest.mark.parametrize("ccw", [True, False])
def test_circular_estimate_is_exact_on_a_circle(phi_deg, radial_m, lag_rad, ccw):
    radius, speed = 0.02, 0.05
    phi = math.radians(phi_deg)
    sign = 1.0 if ccw else -1.0
    t = sign * np.array([-math.sin(phi), math.cos(phi)])
    centripetal = -speed**2 / radius * np.array([math.cos(phi), math.sin(phi)])
    r = radius * np.array([math.cos(phi), math.sin(phi)])
    # actual point anywhere near the circle: at another angle, off the radius by radial_m
    psi = phi - sign * lag_rad
    p = (radius + radial_m) * np.array([math.cos(psi), math.sin(psi)])
    e = r - p
    eps, nx, ny = circular_contour_error(e[0], e[1], t[0], t[1], speed * t[0], speed * t[1], *centripetal)
    # positive to the right of the motion: outside for CCW, inside for CW
    assert eps == pytest.approx(sign * radial_m, rel=1e-9, abs=1e-15)
    np.testing.assert_allclose([nx, ny], -sign * p / np.linalg.norm(p), atol=1e-12)


def test_circular_estimate_falls_back_to_eq_12_at_standstill_and_on_lines():
    assert circular_contour_error(1e-4, 2e-4, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0) == (2e-4, -0.0, 1.0)
    eps, nx, ny = circular_contour_error(1e-4, 2e-4, 0.6, 0.8, 0.03, 0.04, 0.6, 0.8)  # straight: a || v
    assert eps == pytest.approx(-0.8 * 1e-4 + 0.6 * 2e-4) and (nx, ny) == pytest.approx((-0.8, 0.6))


def _hold_at_rest(controller, disturbance_Nm: float, steps: int, encoder_m: float = 0.0):
    """Run the X axis at rest at 0 with a constant load torque; returns the last error and outputs."""
    plant = LinearAxis(NOMINAL.x, T, 0.0, disturbance_Nm)
    plant_y = LinearAxis(NOMINAL.y, T)
    ref, meas = Reference(), Measurement()
    out = None
    ys, us, dh = [], [], []
    for k in range(steps):
        meas.x = round(plant.position_m / encoder_m) * encoder_m if encoder_m else plant.position_m
        meas.y = plant_y.position_m
        out = controller.update(k * T, ref, meas)
        plant.step(out[0])
        plant_y.step(out[1])
        ys.append(meas.x)
        us.append(out[0])
        dh.append(out[2] if len(out) > 2 else math.nan)
    return plant.position_m, out, np.array(ys), np.array(us), np.array(dh)


def test_without_observer_a_load_leaves_the_offset_d_over_K_Kp():
    d = 0.5
    c = make_controller("p", T, NOMINAL)
    x, out, *_ = _hold_at_rest(c, d, 3000)
    assert x == pytest.approx(d / (NOMINAL.x.K * c.kp_x), rel=1e-6)  # the load pushes +x
    assert out[0] == pytest.approx(-d / NOMINAL.x.K, rel=1e-6)


@pytest.mark.parametrize("name", ["ccc_dob", "2dof"])
def test_with_observer_a_load_leaves_no_offset_and_d_hat_converges_to_d_over_K(name):
    d = 0.5
    c = make_controller(name, T, NOMINAL)
    x, out, _, _, _ = _hold_at_rest(c, d, 3000)
    names = ("u_x", "u_y") + c.signal_names
    signals = dict(zip(names, out))
    assert abs(x) < 1e-9  # offset would be 4.6 mm without the observer
    assert signals["d_hat_x"] == pytest.approx(d / NOMINAL.x.K, rel=1e-6)
    assert signals["u_x"] == pytest.approx(-d / NOMINAL.x.K, rel=1e-6)


def test_observer_is_q_pn_inverse_y_minus_q_u_with_the_applied_command():
    """The observer output equals an independent lfilter of the recorded y and applied u, saturated or not."""
    c = make_controller("ccc_dob", T, NOMINAL)
    _, _, y, u, d_hat = _hold_at_rest(c, 6.0, 400, encoder_m=1e-6)  # 6 N m needs 12 V: saturates
    assert np.max(np.abs(u)) == 10.0 and np.sum(np.abs(u) == 10.0) > 50
    dob = c.dob_x
    expected = signal.lfilter(dob.y_num, dob.den, y - y[0]) - signal.lfilter(dob.u_num, dob.den, u)
    np.testing.assert_allclose(d_hat, expected, atol=1e-9)


def test_unrolled_and_general_observer_steps_agree():
    rng = np.random.default_rng(1)
    f, q, a = tuple(rng.normal(size=5)), tuple(rng.normal(size=5) * 0.1), (1.0, -0.5, 0.1, -0.01, 0.001)
    fast, general = _dob_step_order4(f, q, a), _dob_step_any_order(f, q, a)
    for k in range(50):
        y, uc = float(rng.normal()), float(rng.normal() * 5)
        assert fast(y, uc, 3.0) == pytest.approx(general(y, uc, 3.0), rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_deterministic_and_reset_restores_the_initial_state(name):
    c = make_controller(name, T, NOMINAL)
    first = run_circle(c, "dc_disturbance")
    c.reset()
    again = run_circle(c, "dc_disturbance")
    fresh = run_circle(make_controller(name, T, NOMINAL), "dc_disturbance")
    for other in (again, fresh):
        np.testing.assert_array_equal(first.u_x, other.u_x)
        np.testing.assert_array_equal(first.u_y, other.u_y)
        for key in first.signals:
            np.testing.assert_array_equal(first.signals[key], other.signals[key])


USER_CONTROLLER = '''
from cosim.control.controller import Controller


class MyPD(Controller):
    """A user's PD position loop with a backward-difference velocity."""

    signal_names = ("velocity_x",)

    def __init__(self, sample_time_s, nominal, kp=300.0, kd=5.0):
        super().__init__(sample_time_s, nominal)
        self.kp, self.kd = float(kp), float(kd)
        self.reset()

    def reset(self):
        self.prev = None

    def update(self, t_s, ref, meas):
        if self.prev is None:
            self.prev = (meas.x, meas.y)
        vx = (meas.x - self.prev[0]) / self.sample_time_s
        vy = (meas.y - self.prev[1]) / self.sample_time_s
        self.prev = (meas.x, meas.y)
        ux = self.kp * (ref.x - meas.x) - self.kd * vx
        uy = self.kp * (ref.y - meas.y) - self.kd * vy
        return max(-10.0, min(10.0, ux)), max(-10.0, min(10.0, uy)), vx

    def parameters(self):
        return {"kp": self.kp, "kd": self.kd}
'''


def test_user_controller_file_loads_and_runs(tmp_path):
    path = tmp_path / "my_pd.py"
    path.write_text(USER_CONTROLLER)
    c = make_controller(str(path), T, NOMINAL, {"kp": 400})
    assert c.parameters() == {"kp": 400.0, "kd": 5.0}
    result = run_circle(c, "nominal")
    figures = result.figures_um()
    assert figures["tracking_mean_um"] < 5000  # it follows the circle
    speed = np.hypot(*np.gradient(np.vstack([result.x_true, result.y_true]), T, axis=1))
    assert np.median(result.over_motion(speed)) == pytest.approx(0.05, rel=0.02)
    with pytest.raises(ConfigError):
        make_controller(str(path), T, NOMINAL, {"bogus": 1})

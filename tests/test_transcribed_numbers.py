"""The numbers of the code fast_loop.c transcribes, against an independent computation in this file.

``controllers/compiled.py`` (``TRANSCRIBED_FINGERPRINTS``) and ``plants/mapped.py`` (``TRANSCRIBED_FINGERPRINT``)
keep fingerprints of the Python code that the compiled loop transcribes; the tests of those fingerprints
(tests/test_fast_loop.py, tests/test_fast_loop_plant.py) only see that the code changed, right or wrong. These
tests check what the code computes: each preset is fed a sequence of references and measurements (a circle, an
error pattern that saturates the command both ways, a motor encoder off the scale) and its outputs are compared
with the control law written out here from its equations, sample by sample, with the observer as scipy's
``lfilter`` of the recorded sequences. Since the compiled loop equals the Python loop bit for bit
(tests/test_fast_loop.py), a wrong change on either side fails by its numbers. MappedPlant's per-step methods have
theirs in tests/test_mapped_closed_form.py.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from cosim.control.controller import Measurement, Reference
from cosim.control.mechanics import PlantMechanics
from cosim.control.nominal import NominalPlant
from cosim.controllers.loading import make_controller

T = 1e-3
N = 400
RADIUS, W = 0.02, 2.5
NOMINAL = NominalPlant.canonical()
LEAD = NOMINAL.x.lead_m_per_rad


def circle(direction=1.0, start_rad=0.0):
    """Reference samples of a circle about the origin, CCW (+1) or CW (-1), from the angle ``start_rad``."""
    t = np.arange(N) * T
    phase = start_rad + direction * W * t
    c, s = np.cos(phase), np.sin(phase)
    return dict(t=t, x=RADIUS * c, y=RADIUS * s, vx=-direction * RADIUS * W * s, vy=direction * RADIUS * W * c,
                ax=-RADIUS * W * W * c, ay=-RADIUS * W * W * s, tx=-direction * s, ty=direction * c)


def measurements(ref):
    """The table a few µm off the reference, with bursts that saturate the command both ways, and a motor encoder
    reading 3 µm plus a slow wave off the scale."""
    k = np.arange(N)
    ex = 4e-6 * np.sin(0.07 * k) + np.where((k > 100) & (k < 110), 0.09, 0.0) - np.where((k > 300) & (k < 310), 0.09, 0)
    ey = -3e-6 * np.cos(0.05 * k) + np.where((k > 250) & (k < 262), -0.08, 0.0) + np.where((k > 40) & (k < 50), 0.08, 0)
    x, y = ref["x"] - ex, ref["y"] - ey
    theta_x = (x - 3e-6 - 2e-6 * np.sin(0.01 * k)) / LEAD
    theta_y = (y + 3e-6 + 1.5e-6 * np.cos(0.013 * k)) / LEAD
    return x, y, theta_x, theta_y


def run(controller, ref, meas):
    x, y, theta_x, theta_y = meas
    rows = []
    for k in range(N):
        r = Reference(x=ref["x"][k], y=ref["y"][k], vx=ref["vx"][k], vy=ref["vy"][k], ax=ref["ax"][k],
                      ay=ref["ay"][k], tx=ref["tx"][k], ty=ref["ty"][k])
        m = Measurement(x=x[k], y=y[k], theta_x=theta_x[k], theta_y=theta_y[k])
        rows.append(controller.update(ref["t"][k], r, m))
    names = ("u_x", "u_y") + tuple(controller.signal_names)
    return {name: np.array([row[j] for row in rows]) for j, name in enumerate(names)}


def osculating(ref, x, y):
    """eps (positive right of the motion) and the unit correction direction, from the circle's geometry: the
    centre of curvature ``r + n R`` and the distance of the table from it."""
    n = np.stack([-ref["ty"], ref["tx"]])
    speed = np.hypot(ref["vx"], ref["vy"])
    kappa = (ref["vx"] * ref["ay"] - ref["vy"] * ref["ax"]) / speed ** 3
    centre = np.stack([ref["x"], ref["y"]]) + n / kappa
    offset = np.stack([x, y]) - centre
    distance = np.hypot(*offset)
    eps = np.sign(kappa) * (distance - 1.0 / np.abs(kappa))
    direction = -np.sign(kappa) * offset / distance
    return eps, direction


def clip(u, limit):
    return np.clip(u, -limit, limit)


def check_observer(dob, y_observed, out, axis, u_known=0.0):
    """d_hat = Q Pn^-1 (y - y_0) - Q (u - u_known) over the recorded sequences (u the applied command)."""
    u = out[f"u_{axis}"]
    expected = (signal.lfilter(dob.y_num, dob.den, y_observed - y_observed[0])
                - signal.lfilter(dob.u_num, dob.den, u - u_known))
    np.testing.assert_allclose(out[f"d_hat_{axis}"], expected, rtol=1e-8, atol=1e-8)  # V; lfilter sums in another order


def test_p_is_the_clipped_proportional_law():
    ref = circle()
    x, y, *_ = meas = measurements(ref)
    c = make_controller("p", T, NOMINAL, {"kp_x": 300.0, "kp_y": 180.0})
    out = run(c, ref, meas)
    np.testing.assert_array_equal(out["u_x"], clip(300.0 * (ref["x"] - x), 10.0))
    np.testing.assert_array_equal(out["u_y"], clip(180.0 * (ref["y"] - y), 10.0))
    for u in (out["u_x"], out["u_y"]):  # both limits on both axes
        assert u.max() == 10.0 and u.min() == -10.0


@pytest.mark.parametrize("estimate", ["linear", "circular"])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_ccc_is_kp_e_plus_gp_eps_n(estimate, direction):
    ref = circle(direction)
    x, y, *_ = meas = measurements(ref)
    c = make_controller("ccc", T, NOMINAL, {"gp_x": 150.0, "gp_y": 90.0, "contour_estimate": estimate})
    out = run(c, ref, meas)
    ex, ey = ref["x"] - x, ref["y"] - y
    if estimate == "linear":
        nx, ny = -ref["ty"], ref["tx"]
        eps = nx * ex + ny * ey
    else:
        eps, (nx, ny) = osculating(ref, x, y)
    np.testing.assert_allclose(out["contour_estimate"], eps, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(out["ccc_x"], 150.0 * eps * nx, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(out["ccc_y"], 90.0 * eps * ny, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(out["u_x"], clip(c.kp_x * ex + 150.0 * eps * nx, 10.0), rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(out["u_y"], clip(c.kp_y * ey + 90.0 * eps * ny, 10.0), rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("sensor, q_order, delay, u_max", [("table", 4, 0, 10.0), ("motor", 4, 2, 10.0),
                                                           ("table", 3, 1, 10.0), ("motor", 5, 0, 10.0),
                                                           ("table", 4, 0, 0.8), ("motor", 5, 1, 0.6)])
def test_ccc_dob_is_the_ccc_law_minus_the_observer_on_the_applied_command(sensor, q_order, delay, u_max):
    ref = circle()
    x, y, theta_x, theta_y = meas = measurements(ref)
    params = {"dob_sensor": sensor, "q_order": q_order, "dob_delay_steps_y": delay}
    if q_order == 3:
        params["q_rel_degree"] = 3
    nominal = dataclasses.replace(NOMINAL, x=dataclasses.replace(NOMINAL.x, u_max=u_max),
                                  y=dataclasses.replace(NOMINAL.y, u_max=u_max))
    c = make_controller("ccc_dob", T, nominal, params)
    out = run(c, ref, meas)
    ex, ey = ref["x"] - x, ref["y"] - y
    nx, ny = -ref["ty"], ref["tx"]
    eps = nx * ex + ny * ey
    ucx, ucy = c.kp_x * ex + c.gp_x * eps * nx, c.kp_y * ey + c.gp_y * eps * ny
    np.testing.assert_allclose(out["u_x"], clip(ucx - out["d_hat_x"], u_max), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out["u_y"], clip(ucy - out["d_hat_y"], u_max), rtol=1e-12, atol=1e-12)
    motor = sensor == "motor"
    dob_x, dob_y = (c.dob_motor_x, c.dob_motor_y) if motor else (c.dob_x, c.dob_y)
    check_observer(dob_x, LEAD * theta_x if motor else x, out, "x")
    check_observer(dob_y, LEAD * theta_y if motor else y, out, "y")
    assert np.sum(np.abs(out["u_x"]) == u_max) > 5 and np.sum(np.abs(out["u_y"]) == u_max) > 5


def friction_by_hand(s, v, coulomb, static, stribeck, presliding, viscous):
    """The bristle force along a travel, the exact solution of dz/ds per sample (docs of friction_feedforward)."""
    sigma0 = coulomb / presliding
    z, force = 0.0, []
    for k in range(len(s)):
        ds = s[k] - s[k - 1] if k else 0.0
        if ds:
            g = coulomb + (static - coulomb) / (1.0 + (v[k] / stribeck) ** 2)
            target = math.copysign(g, ds)
            z = target + (z - target) * math.exp(-abs(ds) * sigma0 / g)
        force.append(z + viscous * v[k])
    return np.array(force)


MECHANICS = PlantMechanics.from_table({
    "coulomb_friction_x_N": 40.0, "static_friction_x_N": 60.0, "stribeck_velocity_x_m_s": 1e-3,
    "presliding_travel_x_m": 1e-5, "viscous_friction_x_N_s_m": 3.0,
    "coulomb_friction_y_N": 25.0, "static_friction_y_N": 37.5, "stribeck_velocity_y_m_s": 1e-3,
    "presliding_travel_y_m": 1e-5})


@pytest.mark.parametrize("blend_time_s, q_order", [(0.0, 4), (0.02, 4), (0.02, 5)])
def test_2dof_is_feedforward_plus_friction_plus_ccc_minus_the_observer(blend_time_s, q_order):
    """2dof with the friction feedforward (compliance off): every term from its equation (docs/controllers.md)."""
    nominal = dataclasses.replace(NOMINAL, mechanics=MECHANICS)
    ref = circle(-1.0)
    x, y, theta_x, theta_y = meas = measurements(ref)
    c = make_controller("2dof", T, nominal, {"compliance_ff": False, "blend_time_s": blend_time_s,
                                             "q_order": q_order})
    out = run(c, ref, meas)
    axes = {}
    for axis, (pos, theta, coulomb, static, viscous) in {"x": (x, theta_x, 40.0, 60.0, 3.0),
                                                          "y": (y, theta_y, 25.0, 37.5, 0.0)}.items():
        a = getattr(NOMINAL, axis)
        ff = (a.J * ref[f"a{axis}"] + a.B * ref[f"v{axis}"]) / (a.K * a.lead_m_per_rad)
        fric = a.lead_m_per_rad / a.K * friction_by_hand(ref[axis], ref[f"v{axis}"], coulomb, static, 1e-3, 1e-5,
                                                         viscous)
        np.testing.assert_allclose(out[f"u_ff_{axis}"], ff + fric, rtol=1e-9, atol=1e-12)
        observed = a.lead_m_per_rad * theta
        if blend_time_s:  # the scale's reading through a first-order low-pass, from the first sample's offset
            alpha = T / (blend_time_s + T)
            difference = pos - observed
            blended = signal.lfilter([alpha], [1.0, alpha - 1.0], difference, zi=[(1 - alpha) * difference[0]])[0]
            observed = observed + blended
        axes[axis] = (ff, fric, observed)
    eps, (nx, ny) = osculating(ref, x, y)
    np.testing.assert_allclose(out["contour_estimate"], eps, rtol=1e-9, atol=1e-15)
    for axis, pos, n, gp, kp, dob in (("x", x, nx, c.gp_x, c.kp_x, c.dob_motor_x), ("y", y, ny, c.gp_y, c.kp_y,
                                                                                      c.dob_motor_y)):
        ff, fric, observed = axes[axis]
        uc = kp * (ref[axis] - pos) + gp * eps * n
        np.testing.assert_allclose(out[f"u_{axis}"], clip(uc + ff + fric - out[f"d_hat_{axis}"], 10.0),
                                   rtol=1e-12, atol=1e-11)
        check_observer(dob, observed, out, axis, u_known=fric)
    assert np.sum(out["u_x"] == 10.0) > 3 and np.sum(out["u_y"] == -10.0) > 3


def test_2dof_feedforward_advanced_by_its_steps_per_axis():
    """ff_advance_steps_x = 2, _y = 0.5: velocity advanced by a·τ, acceleration extrapolated with its last change."""
    ref = circle()
    meas = measurements(ref)
    c = make_controller("2dof", T, NOMINAL, {"ff_advance_steps_x": 2.0, "ff_advance_steps_y": 0.5,
                                             "dob_sensor": "table"})
    out = run(c, ref, meas)
    for axis, steps in (("x", 2.0), ("y", 0.5)):
        a = getattr(NOMINAL, axis)
        acc = ref[f"a{axis}"]
        previous = np.concatenate([[acc[0]], acc[:-1]])
        ahead_acc = acc + (acc - previous) * steps
        ahead_vel = ref[f"v{axis}"] + acc * steps * T
        expected = (a.J * ahead_acc + a.B * ahead_vel) / (a.K * a.lead_m_per_rad)
        np.testing.assert_allclose(out[f"u_ff_{axis}"], expected, rtol=1e-9, atol=1e-12)


def test_2dof_spring_feedforward_is_lead_k_travel_over_kn():
    """A spring to ground of k N/m: lead k (r - r_0) / Kn on top of the model feedforward, r_0 the first reference."""
    springs = {"ground_stiffness_x_N_m": 2e4, "ground_stiffness_y_N_m": 5e3, "coulomb_friction_x_N": 40.0,
               "presliding_travel_x_m": 1e-5, "coulomb_friction_y_N": 25.0, "presliding_travel_y_m": 2e-5}
    nominal = dataclasses.replace(NOMINAL, mechanics=PlantMechanics.from_table(springs))
    ref = circle(start_rad=0.7)  # both axes start off zero
    meas = measurements(ref)
    out = run(make_controller("2dof", T, nominal, {"dob_sensor": "table"}), ref, meas)
    off = run(make_controller("2dof", T, nominal, {"dob_sensor": "table", "spring_ff": False}), ref, meas)
    for axis, k, friction in (("x", 2e4, (40.0, 40.0, 1e-3, 1e-5, 0.0)), ("y", 5e3, (25.0, 25.0, 1e-3, 2e-5, 0.0))):
        a = getattr(NOMINAL, axis)
        ff = (a.J * ref[f"a{axis}"] + a.B * ref[f"v{axis}"]) / (a.K * a.lead_m_per_rad)
        fric = (a.lead_m_per_rad / a.K * friction_by_hand(ref[axis], ref[f"v{axis}"], *friction) if friction
                else 0.0)
        spring = a.lead_m_per_rad * k / a.K * (ref[axis] - ref[axis][0])
        np.testing.assert_allclose(out[f"u_ff_{axis}"], ff + fric + spring, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(off[f"u_ff_{axis}"], ff + fric, rtol=1e-9, atol=1e-12)
    c = make_controller("2dof", T, nominal)
    assert c.parameters()["spring_ff_V_per_m"] == pytest.approx({"x": NOMINAL.x.lead_m_per_rad * 2e4 / NOMINAL.x.K,
                                                                 "y": NOMINAL.y.lead_m_per_rad * 5e3 / NOMINAL.y.K})
    from cosim.errors import ConfigError

    with pytest.raises(ConfigError, match="spring_ff=true needs the y axis's ground stiffness"):
        make_controller("2dof", T, dataclasses.replace(NOMINAL, mechanics=PlantMechanics.from_table(
            {"ground_stiffness_x_N_m": 2e4})), {"spring_ff": True})


def test_the_circular_estimate_at_the_centre_of_curvature_falls_back_to_eq_12():
    from cosim.controllers import circular_contour_error

    # a CCW circle of radius R about the origin, the reference at (R, 0), the table at the centre: e = (R, 0)
    speed = 0.05
    eps, nx, ny = circular_contour_error(RADIUS, 0.0, 0.0, 1.0, 0.0, speed, -speed ** 2 / RADIUS, 0.0)
    assert (eps, nx, ny) == (-RADIUS, -1.0, 0.0)  # eq. 12, n . e with n = (-1, 0): no direction at the centre


def test_parameters_that_are_no_finite_numbers_are_refused():
    from cosim.controllers._blocks import as_float, as_int
    from cosim.errors import ConfigError

    for bad in (math.inf, "nan", "-inf"):
        with pytest.raises(ConfigError, match="must be finite"):
            as_float("kp_x", bad)
    for bad in ("four", None, [4]):
        with pytest.raises(ConfigError, match="must be an integer, got"):
            as_int("q_order", bad, minimum=2)
    assert as_float("gp_x", "0", minimum=0.0) == 0.0 and as_int("q_order", "4.0", minimum=2) == 4
    with pytest.raises(ConfigError, match="must be >= 0.0"):
        as_float("gp_x", -1e-12, minimum=0.0)
    with pytest.raises(ConfigError, match="must be > 0"):
        as_float("tau_s", 0.0, positive=True)
    with pytest.raises(ConfigError, match="integer >= 2"):
        as_int("q_order", 1, minimum=2)


def test_what_the_friction_plan_leaves_out_and_says_so():
    from cosim.controllers._blocks import plan_compensation
    from cosim.control.mechanics import PlantMechanics

    known = PlantMechanics.from_table({"coulomb_friction_x_N": 40.0, "static_friction_x_N": 60.0,
                                       "moving_mass_x_kg": 20.0, "screw_stiffness_x_N_m": 7e6}).x
    term = plan_compensation("x", known, "auto", "auto", 2.0)
    assert term.friction_on and term.static_N == 40.0 and term.stribeck_m_s is None and term.presliding_m == 0.0
    assert any("static friction left out" in n for n in term.notes)
    assert any("presliding_travel_x_m unknown" in n for n in term.notes)
    force = 20.0 * 3.0 + 40.0
    assert term.deflection_m(3.0, 40.0) == pytest.approx(force / 7e6, rel=1e-15)  # no backlash stated
    off = plan_compensation("x", known, False, False, 2.0)
    assert not off.friction_on and not off.compliance_on and off.deflection_m(3.0, 40.0) == 0.0
    assert off.friction_model()(0.01, 0.1) == 0.0
    assert off.notes == ("friction_ff off (switched off)", "compliance_ff off (switched off)")


def test_the_2dof_loop_for_analysis_has_the_blend_only_on_the_motor_encoder():
    motor = make_controller("2dof", T, NOMINAL, {"blend_time_s": 0.02})
    table = make_controller("2dof", T, NOMINAL, {"dob_sensor": "table"})
    assert motor.axis_loop("x").blend_alpha == pytest.approx(T / (0.02 + T), rel=1e-15)
    assert motor.axis_loop("y").observer_sensor == "motor"
    assert table.axis_loop("x").blend_alpha == 0.0 and table.axis_loop("x").observer_sensor == "table"


@pytest.mark.parametrize("y_compliance, deflection_ff", [(True, True), (False, True), (True, False)])
def test_2dof_compliance_shifts_the_observer_by_the_deflection_and_moves_the_motor_through_it(y_compliance,
                                                                                               deflection_ff):
    """Screw stiffness, backlash (turn-over force 3 N) and friction: delta = F/k + (b/2) F / sqrt(F^2 + Fb^2) with
    F = m a + F_fric; the observer sees lead theta - delta; the motor's extra command is Pn^-1 of delta by central
    differences, the next delta from the reference extrapolated one sample (a second friction model ahead)."""
    table = {"coulomb_friction_x_N": 40.0, "static_friction_x_N": 60.0, "stribeck_velocity_x_m_s": 1e-3,
             "presliding_travel_x_m": 1e-5, "moving_mass_x_kg": 20.0, "screw_stiffness_x_N_m": 7e6,
             "backlash_x_m": 2e-6, "coulomb_friction_y_N": 25.0, "presliding_travel_y_m": 2e-5}
    if y_compliance:
        table.update(moving_mass_y_kg=8.0, screw_stiffness_y_N_m=3e6)
    nominal = dataclasses.replace(NOMINAL, mechanics=PlantMechanics.from_table(table))
    ref = circle()
    x, y, theta_x, theta_y = meas = measurements(ref)
    c = make_controller("2dof", T, nominal, {"blend_time_s": 0.0, "backlash_force_N": 3.0,
                                             "deflection_ff": deflection_ff})
    out = run(c, ref, meas)
    y_terms = (8.0, 3e6, 0.0) if y_compliance else (0.0, math.inf, 0.0)  # no compliance: no deflection
    for axis, pos, theta, mass, k, b, friction in (
            ("x", x, theta_x, 20.0, 7e6, 2e-6, (40.0, 60.0, 1e-3, 1e-5, 0.0)),
            ("y", y, theta_y, *y_terms, (25.0, 25.0, 1e-3, 2e-5, 0.0))):
        a = getattr(NOMINAL, axis)
        s, v, acc = ref[axis], ref[f"v{axis}"], ref[f"a{axis}"]
        fric = friction_by_hand(s, v, *friction) if friction else np.zeros(N)
        # the model one sample ahead: started at the first reference, then fed the extrapolated ones
        s_ahead = np.concatenate([[s[0]], s + v * T + acc * T * T / 2])
        v_ahead = np.concatenate([[v[0]], v + acc * T])
        fric_ahead = (friction_by_hand(s_ahead, v_ahead, *friction) if friction else np.zeros(N + 1))[1:]

        def delta(force):
            return force / k + 0.5 * b * force / np.sqrt(force ** 2 + 3.0 ** 2)

        now = delta(mass * acc + fric)
        a_previous = np.concatenate([[acc[0]], acc[:-1]])
        following = delta(mass * (2.0 * acc - a_previous) + fric_ahead)
        previous = np.concatenate([[now[0]], now[:-1]])
        gain_acc, gain_vel = a.J / (a.K * a.lead_m_per_rad), a.B / (a.K * a.lead_m_per_rad)
        u_delta = gain_acc * (following - 2.0 * now + previous) / T ** 2 + gain_vel * (following - previous) / (2 * T)
        if not deflection_ff:  # the deflection still shifts the observer's input, the motor is not moved through it
            u_delta = 0.0 * u_delta
        ff = gain_acc * acc + gain_vel * v
        u_known = a.lead_m_per_rad / a.K * fric + u_delta
        np.testing.assert_allclose(out[f"u_ff_{axis}"], ff + u_known, rtol=1e-8, atol=1e-10)
        check_observer(getattr(c, f"dob_motor_{axis}"), a.lead_m_per_rad * theta - now, out, axis, u_known=u_known)


def test_friction_feedforward_edges():
    """No Stribeck velocity: Coulomb only; a Coulomb force of zero or below 1 N; standing still holds the force."""
    from cosim.controllers._blocks import friction_feedforward

    no_peak = friction_feedforward(40.0, 60.0, None, 0.0)
    no_peak(0.0, 0.0)
    assert no_peak(1e-3, 1e-4) == 40.0  # the static excess needs a Stribeck velocity
    stribeck_only = friction_feedforward(0.0, 10.0, 1e-3, 1e-5)  # no Coulomb force: no bristle stiffness
    stribeck_only(0.0, 0.0)
    assert stribeck_only(1e-6, 0.0) == 10.0
    small = friction_feedforward(0.5, 0.5, None, 1e-5)  # sigma0 = 5e4 N/m
    small(0.0, 0.1)
    assert small(2e-6, 0.1) == pytest.approx(0.5 * (1.0 - math.exp(-2e-6 * 5e4 / 0.5)), rel=1e-12)
    sharp = friction_feedforward(40.0, 40.0, None, 0.0)
    sharp(0.0, 0.0)
    assert sharp(1e-6, 0.01) == 40.0 and sharp(1e-6, 0.0) == 40.0  # standing still: held
    assert sharp(0.0, -0.01) == -40.0


@pytest.mark.parametrize("axis, table, expected, notes", [
    ("x", {}, {"friction_on": False, "compliance_on": False},
     ("friction_ff off: coulomb_friction_x_N unknown",
      "compliance_ff off: moving_mass_x_kg and screw_stiffness_x_N_m unknown")),
    ("y", {"moving_mass_y_kg": 8.0}, {"compliance_on": False},
     ("friction_ff off: coulomb_friction_y_N unknown", "compliance_ff off: screw_stiffness_y_N_m unknown")),
    ("y", {"static_friction_y_N": 30.0, "presliding_travel_y_m": 1e-5, "screw_stiffness_y_N_m": 3e6},
     {"friction_on": True, "coulomb_N": 30.0, "static_N": 30.0, "stribeck_m_s": None, "presliding_m": 1e-5},
     ("compliance_ff off: moving_mass_y_kg unknown",)),
    ("x", {"viscous_friction_x_N_s_m": 3.0}, {"friction_on": True, "coulomb_N": 0.0, "static_N": 0.0,
                                             "viscous_N_s_m": 3.0, "presliding_m": 0.0},
     ("compliance_ff off: moving_mass_x_kg and screw_stiffness_x_N_m unknown",)),
    ("x", {"coulomb_friction_x_N": 40.0, "static_friction_x_N": 60.0, "stribeck_velocity_x_m_s": 1e-3,
           "moving_mass_x_kg": 20.0, "screw_stiffness_x_N_m": 7e6, "backlash_x_m": 2e-6},
     {"friction_on": True, "coulomb_N": 40.0, "static_N": 60.0, "stribeck_m_s": 1e-3, "presliding_m": 0.0,
      "viscous_N_s_m": 0.0, "compliance_on": True, "mass_kg": 20.0, "stiffness_N_m": 7e6, "backlash_m": 2e-6},
     ("presliding_travel_x_m unknown: the friction feedforward reverses at once",)),
    ("x", {"coulomb_friction_x_N": 40.0, "static_friction_x_N": 40.0, "stribeck_velocity_x_m_s": 1e-3,
           "presliding_travel_x_m": 1e-5, "moving_mass_x_kg": 20.0, "screw_stiffness_x_N_m": 7e6},
     {"friction_on": True, "static_N": 40.0, "stribeck_m_s": None, "backlash_m": 0.0}, ()),
    ("x", {"coulomb_friction_x_N": 0.0, "static_friction_x_N": 0.0, "viscous_friction_x_N_s_m": 0.0},
     {"friction_on": False}, ("friction_ff off: the plant knowledge states no friction",
                              "compliance_ff off: moving_mass_x_kg and screw_stiffness_x_N_m unknown")),
    ("x", {"coulomb_friction_x_N": 40.0, "static_friction_x_N": 60.0}, {"static_N": 40.0, "stribeck_m_s": None},
     ("static friction left out: stribeck_velocity_x_m_s unknown",
      "presliding_travel_x_m unknown: the friction feedforward reverses at once",
      "compliance_ff off: moving_mass_x_kg and screw_stiffness_x_N_m unknown")),
    ("y", {"coulomb_friction_y_N": 0.5}, {"coulomb_N": 0.5, "static_N": 0.5},
     ("presliding_travel_y_m unknown: the friction feedforward reverses at once",
      "compliance_ff off: moving_mass_y_kg and screw_stiffness_y_N_m unknown")),
    ("x", {"coulomb_friction_x_N": 0.0, "static_friction_x_N": 10.0, "stribeck_velocity_x_m_s": 1e-3},
     {"friction_on": True, "coulomb_N": 0.0, "static_N": 10.0, "stribeck_m_s": 1e-3},
     ("compliance_ff off: moving_mass_x_kg and screw_stiffness_x_N_m unknown",)),
])
def test_the_compensation_plan_of_what_is_known(axis, table, expected, notes):
    from cosim.controllers._blocks import plan_compensation

    term = plan_compensation(axis, getattr(PlantMechanics.from_table(table), axis), "auto", "auto", 2.5)
    assert term.axis == axis and term.backlash_force_N == 2.5 and term.notes == notes
    assert {k: getattr(term, k) for k in expected} == expected


def test_a_term_required_without_its_numbers_names_the_keys_to_state():
    from cosim.controllers._blocks import plan_compensation
    from cosim.errors import ConfigError

    nothing = PlantMechanics.from_table({}).y
    with pytest.raises(ConfigError, match=r"friction_ff=true needs the y axis's friction: state coulomb_friction_y_N "
                                          r"\(or static_friction_y_N, viscous_friction_y_N_s_m\)"):
        plan_compensation("y", nothing, True, "auto", 2.0)
    with pytest.raises(ConfigError, match="compliance_ff=true needs the y axis's moving_mass_y_kg and "
                                          "screw_stiffness_y_N_m"):
        plan_compensation("y", nothing, "auto", True, 2.0)
    known = PlantMechanics.from_table({"coulomb_friction_y_N": 5.0, "moving_mass_y_kg": 1.0,
                                       "screw_stiffness_y_N_m": 1e6}).y
    on = plan_compensation("y", known, True, True, 2.0)
    assert on.friction_on and on.compliance_on and on.coulomb_N == 5.0


@pytest.mark.parametrize("check, message", [
    (lambda b: b.as_bool("feedforward", "maybe"), "controller parameter feedforward must be true or false, got 'maybe'"),
    (lambda b: b.as_switch("friction_ff", "perhaps"),
     "controller parameter friction_ff must be true, false or auto, got 'perhaps'"),
    (lambda b: b.as_choice("dob_sensor", "laser", ("table", "motor")),
     "controller parameter dob_sensor must be one of table, motor, got 'laser'"),
    (lambda b: b.as_float("kp_x", "fast"), "controller parameter kp_x must be a number, got 'fast'"),
    (lambda b: b.as_float("kp_x", "inf"), "controller parameter kp_x must be finite, got 'inf'"),
    (lambda b: b.as_float("tau_s", -1.0, positive=True), "controller parameter tau_s must be > 0, got -1.0"),
    (lambda b: b.as_float("gp_x", -1.0, minimum=0.0), "controller parameter gp_x must be >= 0.0, got -1.0"),
    (lambda b: b.as_int("q_order", "four", minimum=2), "controller parameter q_order must be an integer, got 'four'"),
    (lambda b: b.as_int("q_order", 2.5, minimum=2), "controller parameter q_order must be an integer >= 2, got 2.5"),
    (lambda b: b.as_coefficients("q_coefficients", "1,x"),
     "controller parameter q_coefficients[1] must be a number, got 'x'"),
])
def test_a_bad_controller_parameter_is_named_with_its_value(check, message):
    from cosim.controllers import _blocks
    from cosim.errors import ConfigError

    with pytest.raises(ConfigError) as raised:
        check(_blocks)
    assert str(raised.value) == message


def test_q_coefficients_as_a_sequence_or_a_string():
    from cosim.controllers._blocks import as_coefficients, as_switch

    assert as_coefficients("q", (4.0, 6, "4")) == (4.0, 6.0, 4.0) and as_coefficients("q", " 1, 2 ") == (1.0, 2.0)
    assert as_coefficients("q", None) is None and as_coefficients("q", " Binomial ") is None
    assert as_coefficients("q", "") is None and as_coefficients("q", "none") is None
    assert as_switch("x", None) == "auto" and as_switch("x", " AUTO ") == "auto" and as_switch("x", "no") is False


def test_what_each_preset_records_of_its_parameters():
    """parameters() (summary.json's controller) states every number the preset runs with, in closed form."""
    nominal = dataclasses.replace(NOMINAL, mechanics=PlantMechanics.from_table({"coulomb_friction_x_N": 40.0}))
    kp_x = 20.0 ** 2 * NOMINAL.x.J / (NOMINAL.x.K * LEAD)  # omega_n^2 J / (K lead)
    kp_y = 20.0 ** 2 * NOMINAL.y.J / (NOMINAL.y.K * LEAD)
    p = make_controller("p", T, NOMINAL, {"kp_y": 99.0})
    assert p.parameters() == {"preset": "p", "sample_time_s": T, "bandwidth_rad_s": 20.0,
                              "kp_x": pytest.approx(kp_x, rel=1e-12), "kp_y": 99.0}
    ccc = make_controller("ccc", T, NOMINAL, {"ccc_gain_ratio": 0.5, "gp_y": 7.0, "bandwidth_rad_s": 30.0})
    assert ccc.parameters() == {"preset": "ccc", "sample_time_s": T, "bandwidth_rad_s": 30.0,
                                "kp_x": pytest.approx(kp_x * 2.25, rel=1e-12), "kp_y": pytest.approx(kp_y * 2.25),
                                "ccc_gain_ratio": 0.5, "gp_x": pytest.approx(0.5 * kp_x * 2.25, rel=1e-12),
                                "gp_y": 7.0, "contour_estimate": "linear"}
    dof = make_controller("2dof", T, nominal, {"tau_s": 0.01, "tau_motor_s": 0.005, "dob_delay_steps": 1,
                                               "dob_delay_steps_x": 2, "ff_advance_steps": 0.5,
                                               "ff_advance_steps_y": 1.5, "blend_time_s": 0.01, "q_order": 5,
                                               "backlash_force_N": 3.0, "deflection_ff": False,
                                               "feedforward": False, "static_friction_x_N": 50.0})
    recorded = dof.parameters()
    assert {k: recorded[k] for k in ("tau_s", "tau_motor_s", "dob_sensor", "dob_sensor_used", "q_order",
                                     "q_rel_degree", "q_coefficients", "dob_delay_steps", "dob_delay_steps_x",
                                     "dob_delay_steps_y", "ff_advance_steps", "ff_advance_steps_x",
                                     "ff_advance_steps_y", "feedforward", "friction_ff", "compliance_ff",
                                     "spring_ff", "backlash_force_N", "deflection_ff", "blend_time_s",
                                     "mechanics_overridden", "contour_estimate")} == {
        "tau_s": 0.01, "tau_motor_s": 0.005, "dob_sensor": "auto", "dob_sensor_used": None, "q_order": 5,
        "q_rel_degree": 2, "q_coefficients": [5.0, 10.0, 10.0, 5.0, 1.0], "dob_delay_steps": 1,
        "dob_delay_steps_x": 2, "dob_delay_steps_y": 1, "ff_advance_steps": 0.5, "ff_advance_steps_x": 0.5,
        "ff_advance_steps_y": 1.5, "feedforward": False, "friction_ff": "auto", "compliance_ff": "auto",
        "spring_ff": "auto", "backlash_force_N": 3.0, "deflection_ff": False, "blend_time_s": 0.01,
        "mechanics_overridden": ["static_friction_x_N"], "contour_estimate": "circular"}
    assert recorded["mechanics_used"] == {"coulomb_friction_x_N": 40.0, "static_friction_x_N": 50.0}
    assert recorded["compensation"]["x"]["friction_ff"]["coulomb_friction_N"] == 40.0
    # the observers' delays as built: the command input delayed by 2 (x) and 1 (y) samples
    assert dof.dob_x.delay_steps == 2 and dof.dob_motor_y.delay_steps == 1
    dof.update(0.0, Reference(vx=0.01, tx=1.0), Measurement(theta_x=0.0, theta_y=0.0))
    assert dof.parameters()["dob_sensor_used"] == "motor"
    # feedforward off: no model feedforward, whatever the reference's motion (no travel yet: no friction either)
    assert dof.update(T, Reference(vx=0.3, ax=2.0, tx=1.0), Measurement(theta_x=0.0, theta_y=0.0))[2] == 0.0

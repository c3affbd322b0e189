"""What the presets build from their parameters: observers, filters, gains, the loops for analysis, refusals.

Each parameter is checked by what it changes (the filter's order, the observer's delay, a gain) and each refusal by
its exact message, so that a parameter read under the wrong name, with the wrong default or range, fails here.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import pytest

from cosim.control.controller import Measurement, Reference
from cosim.control.mechanics import PlantMechanics
from cosim.control.nominal import NominalPlant
from cosim.controllers.loading import make_controller
from cosim.errors import ConfigError

T = 1e-3
NOMINAL = NominalPlant.canonical()
LEAD = NOMINAL.x.lead_m_per_rad


def kp(axis, bandwidth_rad_s=20.0):
    a = getattr(NOMINAL, axis)
    return bandwidth_rad_s ** 2 * a.J / (a.K * a.lead_m_per_rad)


@pytest.mark.parametrize("name, params, message", [
    ("p", {"bandwidth_rad_s": 0.0}, "controller parameter bandwidth_rad_s must be > 0, got 0.0"),
    ("p", {"kp_x": -1.0}, "controller parameter kp_x must be > 0, got -1.0"),
    ("p", {"kp_y": 0.0}, "controller parameter kp_y must be > 0, got 0.0"),
    ("ccc", {"ccc_gain_ratio": -0.5}, "controller parameter ccc_gain_ratio must be >= 0.0, got -0.5"),
    ("ccc", {"gp_x": -1.0}, "controller parameter gp_x must be >= 0.0, got -1.0"),
    ("ccc", {"gp_y": -1.0}, "controller parameter gp_y must be >= 0.0, got -1.0"),
    ("ccc", {"contour_estimate": "parabolic"},
     "controller parameter contour_estimate must be one of linear, circular, got 'parabolic'"),
    ("ccc_dob", {"dob_delay_steps_x": -1}, "controller parameter dob_delay_steps_x must be an integer >= 0, got -1"),
    ("ccc_dob", {"dob_delay_steps_y": 1.5}, "controller parameter dob_delay_steps_y must be an integer >= 0, got 1.5"),
    ("ccc_dob", {"dob_sensor": "laser"}, "controller parameter dob_sensor must be one of table, motor, auto, got 'laser'"),
    ("ccc_dob", {"q_order": 1}, "controller parameter q_order must be an integer >= 2, got 1"),
    ("ccc_dob", {"q_rel_degree": 1}, "controller parameter q_rel_degree must be an integer >= 2, got 1"),
    ("ccc_dob", {"q_coefficients": "4,x,4,1"}, "controller parameter q_coefficients[1] must be a number, got 'x'"),
    ("ccc_dob", {"tau_s": 0.0}, "controller parameter tau_s must be > 0, got 0.0"),
    ("ccc_dob", {"tau_motor_s": 0.0}, "controller parameter tau_motor_s must be > 0, got 0.0"),
    ("2dof", {"ff_advance_steps": -1.0}, "controller parameter ff_advance_steps must be >= 0.0, got -1.0"),
    ("2dof", {"ff_advance_steps_x": -1.0}, "controller parameter ff_advance_steps_x must be >= 0.0, got -1.0"),
    ("2dof", {"ff_advance_steps_y": -1.0}, "controller parameter ff_advance_steps_y must be >= 0.0, got -1.0"),
    ("2dof", {"feedforward": "maybe"}, "controller parameter feedforward must be true or false, got 'maybe'"),
    ("2dof", {"friction_ff": "maybe"}, "controller parameter friction_ff must be true, false or auto, got 'maybe'"),
    ("2dof", {"compliance_ff": "maybe"}, "controller parameter compliance_ff must be true, false or auto, got 'maybe'"),
    ("2dof", {"spring_ff": "maybe"}, "controller parameter spring_ff must be true, false or auto, got 'maybe'"),
    ("2dof", {"deflection_ff": "maybe"}, "controller parameter deflection_ff must be true or false, got 'maybe'"),
    ("2dof", {"backlash_force_N": 0.0}, "controller parameter backlash_force_N must be > 0, got 0.0"),
    ("2dof", {"blend_time_s": -0.01}, "controller parameter blend_time_s must be >= 0.0, got -0.01"),
    ("2dof", {"coulomb_friction_x_N": -1.0}, "controller parameter coulomb_friction_x_N must be >= 0.0, got -1.0"),
    ("2dof", {"moving_mass_x_kg": 0.0}, "controller parameter: mechanics moving_mass must be positive, got 0"),
])
def test_a_parameter_out_of_range_is_named_with_its_value(name, params, message):
    with pytest.raises(ConfigError) as raised:
        make_controller(name, T, NOMINAL, params)
    assert str(raised.value) == message


def test_the_range_limits_themselves_are_accepted():
    c = make_controller("2dof", T, NOMINAL, {"ccc_gain_ratio": 0.0, "gp_x": 0.5, "dob_delay_steps": 2,
                                             "dob_delay_steps_x": 0, "dob_delay_steps_y": 3, "q_order": 2,
                                             "ff_advance_steps_x": 0.5, "blend_time_s": 0.0,
                                             "coulomb_friction_x_N": 0.0})
    assert (c.gp_x, c.gp_y, c.dob_delay_steps_x, c.dob_delay_steps_y) == (0.5, 0.0, 0, 3)
    assert c.q_filter.order == 2 and c.ff_advance_steps_x == 0.5 and c.ff_advance_steps_y == 0.0
    assert c.dob_motor_x.delay_steps == 0 and c.dob_motor_y.delay_steps == 3 and c.dob_y.delay_steps == 3


def test_defaults_in_closed_form():
    c = make_controller("ccc_dob", T, NOMINAL)
    assert (c.kp_x, c.kp_y) == pytest.approx((kp("x"), kp("y")), rel=1e-12)
    assert (c.gp_x, c.gp_y) == pytest.approx((kp("x"), kp("y")), rel=1e-12)  # ratio 1
    assert c.q_filter.order == c.q_filter_motor.order == 4 and c.q_filter.relative_degree == 2
    assert (c.q_filter.tau_s, c.q_filter_motor.tau_s) == (0.015, 0.004)
    assert c.contour_estimate == "linear" and c.dob_sensor == "table" and c.nominal is NOMINAL
    half = make_controller("ccc", T, NOMINAL, {"ccc_gain_ratio": 0.5})
    assert (half.gp_x, half.gp_y) == pytest.approx((0.5 * kp("x"), 0.5 * kp("y")), rel=1e-12)
    dof = make_controller("2dof", T, NOMINAL)
    assert dof.blend_time_s == 0.02 and dof.backlash_force_N == 2.0 and dof.contour_estimate == "circular"
    assert dof.dob_sensor == "auto" and dof.ff_advance_steps == 0.0


@pytest.mark.parametrize("sensor", ["table", "motor", "auto"])
def test_the_observers_built_for_each_sensor_with_their_filters_and_delays(sensor):
    c = make_controller("ccc_dob", T, NOMINAL, {"dob_sensor": sensor, "q_order": 5, "q_rel_degree": 3,
                                                "dob_delay_steps_x": 2, "dob_delay_steps_y": 1})
    table, motor = sensor in ("table", "auto"), sensor in ("motor", "auto")
    assert (c.dob_x is not None, c.dob_y is not None) == (table, table)
    assert (c.dob_motor_x is not None, c.dob_motor_y is not None) == (motor, motor)
    assert c.q_filter_motor.order == 5 and c.q_filter_motor.relative_degree == 3
    for dob, delay in ((c.dob_x, 2), (c.dob_y, 1), (c.dob_motor_x, 2), (c.dob_motor_y, 1)):
        if dob is not None:
            assert dob.delay_steps == delay and dob.order == 5 + delay
    for axis, gp, k in (("x", c.gp_x, c.kp_x), ("y", c.gp_y, c.kp_y)):
        loop = c.axis_loop(axis)
        dob = getattr(c, f"dob_motor_{axis}" if motor else f"dob_{axis}")
        assert (loop.kp_V_per_m, loop.gp_V_per_m) == (k, gp)
        assert loop.den is dob.den and loop.y_num is dob.y_num and loop.u_num is dob.u_num
        assert loop.observer_sensor == ("motor" if motor else "table") and loop.blend_alpha == 0.0


def test_the_loops_for_analysis_of_p_ccc_and_2dof():
    p = make_controller("p", T, NOMINAL, {"kp_x": 100.0, "kp_y": 50.0})
    assert [(p.axis_loop(a).kp_V_per_m, p.axis_loop(a).gp_V_per_m, p.axis_loop(a).den) for a in "xy"] == \
        [(100.0, 0.0, None), (50.0, 0.0, None)]
    ccc = make_controller("ccc", T, NOMINAL, {"gp_x": 7.0, "gp_y": 3.0})
    assert [ccc.axis_loop(a).gp_V_per_m for a in "xy"] == [7.0, 3.0]
    dof = make_controller("2dof", T, NOMINAL, {"gp_x": 7.0, "gp_y": 3.0, "blend_time_s": 0.01})
    for axis, gp in (("x", 7.0), ("y", 3.0)):
        loop = dof.axis_loop(axis)
        assert loop.gp_V_per_m == gp and loop.den is getattr(dof, f"dob_motor_{axis}").den
        assert loop.blend_alpha == pytest.approx(T / (0.01 + T), rel=1e-15)


def test_auto_needs_both_motor_angles_and_says_so_when_it_falls_back(caplog):
    c = make_controller("ccc_dob", T, NOMINAL, {"dob_sensor": "auto"})
    with caplog.at_level(logging.WARNING, logger="cosim.controllers"):
        c.update(0.0, Reference(tx=1.0), Measurement(theta_x=0.0, theta_y=math.nan))
    assert c.dob_sensor_used == "table"
    assert caplog.messages == ["ccc_dob: the plant has no motor angle outputs (theta_x, theta_y), so the disturbance "
                               "observer runs on the table scale with tau_s = 0.015 s instead of the motor encoder: "
                               "expect larger contour errors (map theta_x/theta_y in the plant file to use the motor "
                               "encoder)"]
    with pytest.raises(ConfigError, match="dob_sensor=motor needs a plant with motor angles"):
        make_controller("ccc_dob", T, NOMINAL, {"dob_sensor": "motor"}).update(
            0.0, Reference(tx=1.0), Measurement(theta_x=math.nan, theta_y=0.0))


def test_one_axis_advanced_leaves_the_other_alone():
    c = make_controller("2dof", T, NOMINAL, {"ff_advance_steps_x": 2.0, "dob_sensor": "table"})
    out = [c.update(k * T, Reference(vx=0.1, vy=0.2, ax=1.0 + k, ay=3.0 + k, tx=1.0), Measurement())
           for k in range(3)]
    gy = (NOMINAL.y.J / (NOMINAL.y.K * LEAD), NOMINAL.y.B / (NOMINAL.y.K * LEAD))
    gx = (NOMINAL.x.J / (NOMINAL.x.K * LEAD), NOMINAL.x.B / (NOMINAL.x.K * LEAD))
    for k, row in enumerate(out):
        assert row[3] == pytest.approx(gy[0] * (3.0 + k) + gy[1] * 0.2, rel=1e-12)  # y as it is
        ax_ahead = (1.0 + k) + (1.0 if k else 0.0) * 2.0  # the last change of acceleration, 1 per sample, x2
        assert row[2] == pytest.approx(gx[0] * ax_ahead + gx[1] * (0.1 + (1.0 + k) * 2.0 * T), rel=1e-12)


def test_a_mechanics_override_replaces_the_plant_knowledge():
    nominal = dataclasses.replace(NOMINAL, mechanics=PlantMechanics.from_table({"coulomb_friction_x_N": 40.0}))
    c = make_controller("2dof", T, nominal, {"coulomb_friction_x_N": 10.0})
    assert c.terms["x"].coulomb_N == 10.0 and c.mechanics_overrides == {"coulomb_friction_x_N": 10.0}
    assert c.parameters()["mechanics_used"] == {"coulomb_friction_x_N": 10.0}

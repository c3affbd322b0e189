"""The XY-table FMU's parameter checks at ``fmi2ExitInitializationMode`` (``fmu_model_check`` in
``fmus/xytable/model.c``) on both axes, each at its boundary with the numbers of its message, and the coupled
inertia of rigid axes against the matrix of ``fmus/xytable/README.md``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from test_fmu_support import TWO_PI, Plant, start_values

QUIET = {"encoder_resolution": 0.0, "noise_std": 0.0}
PRM = start_values()
P = PRM["lead"] / TWO_PI


def initialise(params: dict) -> tuple[bool, list[tuple[int, str, str]]]:
    """(whether exitInitializationMode succeeded, every message logged)."""
    messages: list = []
    plant = Plant({**QUIET, **params}, initialize=False, messages=messages)
    plant.fmu.enterInitializationMode()
    try:
        plant.fmu.exitInitializationMode()
    except FMICallException:
        return False, messages
    finally:
        plant.free()
    return True, messages


def errors(messages) -> list[str]:
    return [m for status, _, m in messages if status >= 3]


def warnings(messages) -> list[str]:
    return [m for status, _, m in messages if status == 1]


@pytest.mark.parametrize("axis", "xy")
def test_static_friction_below_coulomb_is_refused_on_its_axis_equal_is_taken(axis):
    f_c = PRM[f"F_c_{axis}"]
    ok, messages = initialise({f"F_s_{axis}": 0.5 * f_c})
    assert not ok
    assert errors(messages)[-1].startswith(f"F_s_{axis} = {0.5 * f_c:g} N is below F_c_{axis} = {f_c:g} N")
    assert initialise({f"F_s_{axis}": f_c})[0]
    assert initialise({f"F_s_{axis}": 0.5 * f_c, "friction": False})[0]  # not checked without friction


@pytest.mark.parametrize("axis", "xy")
@pytest.mark.parametrize("effects", [{"compliance": True, "inertial_coupling": False},
                                     {"compliance": False, "inertial_coupling": True}])
def test_a_table_as_heavy_as_its_axis_inertia_is_refused_on_its_axis(axis, effects):
    """m p^2 < J strictly, when the table mass enters the model; the bound reached exactly is refused."""
    j = PRM[f"J_{axis}"]
    m = 4.0
    exact_j = m * P * P  # computed as the FMU does: (m p) p
    heavy = {**effects, f"J_{axis}": exact_j, f"m_{axis}": m, "m_x": max(m, PRM["m_x"]) if axis == "y" else m,
             "m_y": min(m, PRM["m_y"]) if axis == "x" else m}
    ok, messages = initialise(heavy)
    assert not ok
    assert errors(messages)[-1].startswith(
        f"m_{axis} (lead/2pi)^2 = {exact_j:g} kg m^2 (m_{axis} = {m:g} kg, lead = {PRM['lead']:g} m/rev) must be "
        f"less than J_{axis} = {exact_j:g} kg m^2")
    assert initialise({**heavy, f"J_{axis}": math.nextafter(exact_j, math.inf)})[0]
    assert j > m * P * P  # the defaults are well inside


@pytest.mark.parametrize("axis", "xy")
def test_a_heavy_table_is_not_checked_when_its_mass_is_not_in_the_model(axis):
    assert initialise({"compliance": False, "inertial_coupling": False, "backlash": False,
                       f"m_{axis}": 2.0 * PRM[f"J_{axis}"] / (P * P)})[0]


@pytest.mark.parametrize("axis", "xy")
def test_a_compliant_screw_needs_a_table_mass(axis):
    ok, messages = initialise({f"m_{axis}": 0.0, "inertial_coupling": False})
    assert not ok
    assert errors(messages)[-1].startswith(f"m_{axis} = 0 kg: the table mass must be > 0 with compliance on")
    assert initialise({f"m_{axis}": 0.0, "inertial_coupling": False, "compliance": False, "backlash": False})[0]


def test_the_x_stage_must_carry_at_least_the_y_stage_with_inertial_coupling():
    ok, messages = initialise({"m_x": 7.0, "m_y": 8.0})
    assert not ok
    assert errors(messages)[-1] == "m_x = 7 kg is less than m_y = 8 kg, but the X axis carries the Y stage"
    assert initialise({"m_x": 8.0, "m_y": 8.0})[0]
    assert initialise({"m_x": 7.0, "m_y": 8.0, "inertial_coupling": False})[0]


@pytest.mark.parametrize("compliance, backlash, warned", [(False, True, True), (True, True, False),
                                                          (False, False, False)])
def test_backlash_without_compliance_is_warned_of(compliance, backlash, warned):
    ok, messages = initialise({"compliance": compliance, "backlash": backlash})
    assert ok
    assert any("backlash acts in the compliant screw" in m for m in warnings(messages)) is warned


def _fastest_mode_rad_s(axis: str, friction: bool) -> float:
    m, k = PRM[f"m_{axis}"], PRM[f"k_screw_{axis}"]
    rate2 = k * (P * P / (PRM[f"J_{axis}"] - m * P * P) + 1.0 / m)
    if friction:
        rate2 = max(rate2, (k + PRM[f"sigma0_{axis}"]) / m)
    return math.sqrt(rate2)


@pytest.mark.parametrize("friction, extra", [(False, {}), (True, {}), (True, {"c_screw_x": 1e14})])
def test_the_coarse_step_warning_names_each_axis_and_its_fastest_mode(friction, extra):
    """A step coarse for both axes gives one warning per axis, with w = sqrt(k (p^2 / J_m + 1 / m)), or
    sqrt((k + sigma0) / m) where the bristles are stiffer; the screw's damping does not enter."""
    rates = {a: _fastest_mode_rad_s(a, friction) for a in "xy"}
    h = 0.6 / min(rates.values())
    ok, messages = initialise({"friction": friction, "internal_step": h, **extra})
    assert ok
    coarse = [m for m in warnings(messages) if "is coarse for the fastest" in m]
    assert coarse == [f"internal_step = {h:g} s is coarse for the fastest {a} mode ({rates[a]:g} rad/s): results "
                      "lose accuracy above omega h = 0.5" for a in "xy"]


def test_rigid_coupled_axes_accelerate_as_the_inverse_of_their_inertia_matrix():
    """Rigid axes without damping or friction, from rest under held torques: theta = M^-1 T h^2 / 2 exactly (RK4 is
    exact on a quadratic), with M = [[J_x, m_y sin(g) p^2], [m_y sin(g) p^2, J_y]]."""
    gamma = 0.1
    params = {"friction": False, "compliance": False, "backlash": False, "saturation": False,
              "inertial_coupling": True, "squareness_angle": gamma, "B_x": 0.0, "B_y": 0.0}
    plant = Plant({**QUIET, **params})
    u = np.array([2.0, -3.0])
    h = 1e-3
    plant.step(h, u_x=u[0], u_y=u[1], d_x=0.0, d_y=0.0)
    coupling = PRM["m_y"] * math.sin(gamma) * P * P
    inertia = np.array([[PRM["J_x"], coupling], [coupling, PRM["J_y"]]])
    torque = np.array([PRM["K_x"], PRM["K_y"]]) * u
    expected = np.linalg.solve(inertia, torque) * h * h / 2
    np.testing.assert_allclose(plant.get("theta_x", "theta_y"), expected, rtol=1e-12, atol=0)
    np.testing.assert_allclose(plant.get("omega_x", "omega_y"), np.linalg.solve(inertia, torque) * h, rtol=1e-12,
                               atol=0)

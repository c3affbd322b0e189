"""The Model Exchange build of the XY table (``cosim build-fmu --model-exchange``): its right-hand side at given
states against the equations of ``fmus/xytable/README.md`` (``reference_derivatives``, written from the document),
the linear and the rigid plants in closed form, and the state nominals it reports."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Model, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE)

from cosim.fmi.build import build_fmu
from test_fmu_support import MODEL_DIR, TWO_PI, reference_derivatives, start_values

N_STATES = 10
PRM = start_values()
P = PRM["lead"] / TWO_PI
QUIET = {"encoder_resolution": 0.0, "noise_std": 0.0}


@pytest.fixture(scope="module")
def me_fmu(tmp_path_factory):
    path = build_fmu(MODEL_DIR, tmp_path_factory.mktemp("me") / "xytable-me.fmu", model_exchange=True)
    return extract(str(path)), read_model_description(str(path))


class Model:
    """One ME instance, initialised with ``params``, in continuous-time mode."""

    def __init__(self, me_fmu, params: dict) -> None:
        unzip_dir, md = me_fmu
        self.vr = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
        self.fmu = FMU2Model(guid=md.guid, unzipDirectory=unzip_dir,
                             modelIdentifier=md.modelExchange.modelIdentifier, instanceName="me")
        self.messages: list[str] = []

        def log(env, instance_name, status, category, message):  # noqa: ANN001 - ctypes callback
            self.messages.append(message.decode())

        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.fmu.instantiate(callbacks=self._callbacks)
        self.fmu.setupExperiment(startTime=0.0)
        self.set(**{**QUIET, **params})
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.fmu.enterContinuousTimeMode()

    def set(self, **values) -> None:
        for name, value in values.items():
            vr, kind = self.vr[name]
            if kind == "Real":
                self.fmu.setReal([vr], [float(value)])
            else:
                self.fmu.setBoolean([vr], [bool(value)])

    def derivatives(self, state_by_fmu_index: np.ndarray) -> np.ndarray:
        x = (ctypes.c_double * N_STATES)(*state_by_fmu_index)
        self.fmu.setContinuousStates(x, N_STATES)
        dx = (ctypes.c_double * (N_STATES + 4))(*([7.0] * (N_STATES + 4)))  # four sentinels past the end
        self.fmu.getDerivatives(dx, N_STATES)
        assert list(dx)[N_STATES:] == [7.0] * 4, "wrote past the array it was given"
        return np.array(dx[:N_STATES])


def fmu_order(reference_state: np.ndarray) -> np.ndarray:
    """Reference order [theta, omega, s, v, z] per axis -> the FMU's 2 q + axis."""
    return np.array([reference_state[5 * axis + q] for q in range(5) for axis in range(2)])


def random_states(seed: int, n: int) -> list[np.ndarray]:
    """States in the reference order near a moving table: deflections of a few um, bristles of a few um."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        theta = rng.uniform(-50.0, 50.0, 2)
        omega = rng.uniform(-100.0, 100.0, 2)
        s = P * theta + rng.uniform(-5e-6, 5e-6, 2)
        v = P * omega + rng.uniform(-1e-3, 1e-3, 2)
        z = rng.uniform(-5e-6, 5e-6, 2)
        states.append(np.array([theta[0], omega[0], s[0], v[0], z[0], theta[1], omega[1], s[1], v[1], z[1]]))
    return states


@pytest.mark.parametrize("effects", [{}, {"friction": False}, {"backlash": False, "inertial_coupling": False},
                                     {"saturation": False}])
def test_the_compliant_right_hand_side_is_the_documented_equations(me_fmu, effects):
    u, d = (12.0, -4.0), (0.05, -0.02)  # X saturates
    model = Model(me_fmu, effects)
    model.set(u_x=u[0], u_y=u[1], d_x=d[0], d_y=d[1])
    rhs = reference_derivatives({**PRM, **QUIET, **effects}, u, d)
    for state in random_states(1, 6):
        np.testing.assert_allclose(model.derivatives(fmu_order(state)), fmu_order(rhs(0.0, state)), rtol=1e-9,
                                   atol=1e-9 * np.abs(fmu_order(rhs(0.0, state))).max())


def test_an_axis_without_static_friction_has_a_frictionless_right_hand_side(me_fmu):
    """F_s_y = F_c_y = 0: Y's entries are those of the frictionless equations, X keeps its friction (the axes
    uncoupled, so each axis's entries are its own)."""
    u, d = (1.0, -2.0), (0.0, 0.0)
    effects = {"inertial_coupling": False, "F_s_y": 0.0, "F_c_y": 0.0}
    model = Model(me_fmu, effects)
    model.set(u_x=u[0], u_y=u[1], d_x=d[0], d_y=d[1])
    with_friction = reference_derivatives({**PRM, **QUIET, "inertial_coupling": False}, u, d)
    without = reference_derivatives({**PRM, **QUIET, "inertial_coupling": False, "friction": False}, u, d)
    for state in random_states(4, 4):
        expected = np.concatenate([with_friction(0.0, state)[:5], without(0.0, state)[5:]])
        got = model.derivatives(fmu_order(state))
        np.testing.assert_allclose(got, fmu_order(expected), rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_the_linear_right_hand_side_is_eq3(me_fmu):
    """nonlinear = false: d theta/dt = omega, J d omega/dt = K u + d - B omega on each axis, nothing else moves."""
    model = Model(me_fmu, {"nonlinear": False})
    u, d = (3.0, -20.0), (0.1, 0.2)  # no saturation in the linear plant
    model.set(u_x=u[0], u_y=u[1], d_x=d[0], d_y=d[1])
    for state in random_states(2, 3):
        expected = np.zeros(N_STATES)
        for axis, a in enumerate("xy"):
            omega = state[5 * axis + 1]
            expected[axis] = omega
            expected[2 + axis] = (PRM[f"K_{a}"] * u[axis] + d[axis] - PRM[f"B_{a}"] * omega) / PRM[f"J_{a}"]
        np.testing.assert_allclose(model.derivatives(fmu_order(state)), expected, rtol=1e-13, atol=0)


def test_the_rigid_right_hand_side_couples_the_motors_through_the_inertia_matrix(me_fmu):
    gamma = 0.08
    model = Model(me_fmu, {"compliance": False, "backlash": False, "friction": False, "saturation": False,
                           "squareness_angle": gamma})
    u, d = (2.0, -1.0), (0.0, 0.03)
    model.set(u_x=u[0], u_y=u[1], d_x=d[0], d_y=d[1])
    coupling = PRM["m_y"] * math.sin(gamma) * P * P
    inertia = np.array([[PRM["J_x"], coupling], [coupling, PRM["J_y"]]])
    for state in random_states(3, 3):
        omega = state[[1, 6]]
        torque = np.array([PRM["K_x"] * u[0] + d[0] - PRM["B_x"] * omega[0],
                           PRM["K_y"] * u[1] + d[1] - PRM["B_y"] * omega[1]])
        expected = np.zeros(N_STATES)
        expected[0:2] = omega
        expected[2:4] = np.linalg.solve(inertia, torque)
        np.testing.assert_allclose(model.derivatives(fmu_order(state)), expected, rtol=1e-12, atol=0)


def test_the_nominals_are_the_scales_the_readme_states_and_fill_only_the_array_asked_for(me_fmu):
    """fmus/xytable/README.md: 1 rad, 10 rad/s, 1 mm, 10 p m/s and 1 um for theta, omega, s, v and z."""
    model = Model(me_fmu, {})
    nominal = (ctypes.c_double * (N_STATES + 4))(*([-1.0] * (N_STATES + 4)))
    model.fmu.getNominalsOfContinuousStates(nominal, N_STATES)
    expected = [scale for scale in (1.0, 10.0, 1e-3, 10.0 * P, 1e-6) for _ in range(2)]
    assert list(nominal)[:N_STATES] == pytest.approx(expected, rel=1e-15, abs=0)
    assert list(nominal)[N_STATES:] == [-1.0] * 4


def test_states_and_derivatives_are_also_real_variables_after_the_models_own(me_fmu):
    """The ME description lists state[i] and der(state[i]) after the model's variables: reading them gives the
    continuous states and their derivatives; one past them is unknown."""
    _, md = me_fmu
    model = Model(me_fmu, {})
    model.set(u_x=1.5, u_y=-0.5)
    state = fmu_order(random_states(5, 1)[0])
    derivatives = model.derivatives(state)
    by_name = {v.name: v.valueReference for v in md.modelVariables}
    states = [by_name[f"state[{i + 1}]"] for i in range(N_STATES)]
    ders = [by_name[f"der(state[{i + 1}])"] for i in range(N_STATES)]
    assert model.fmu.getReal(states) == list(state)
    assert model.fmu.getReal(ders) == list(derivatives)
    assert model.fmu.getReal([ders[3], states[0], by_name["x_true"]])[:2] == [derivatives[3], state[0]]
    last = max(by_name.values())
    with pytest.raises(Exception):
        model.fmu.getReal([last + 1])
    assert model.messages[-1] == (f"fmi2GetReal: unknown value reference {last + 1} (this FMU has value references "
                                  f"0 to {last})")


def test_only_the_states_given_are_checked_and_taken(me_fmu):
    """A NaN past the nx states given is neither refused nor read."""
    model = Model(me_fmu, {})
    state = fmu_order(random_states(7, 1)[0])
    x = (ctypes.c_double * (N_STATES + 1))(*state, math.nan)
    model.fmu.setContinuousStates(x, N_STATES)
    read = (ctypes.c_double * N_STATES)()
    model.fmu.getContinuousStates(read, N_STATES)
    assert list(read) == list(state)


def test_the_outputs_follow_the_state_the_host_set_also_after_terminate(me_fmu):
    model = Model(me_fmu, {"squareness": False})
    state = fmu_order(random_states(6, 1)[0])
    x = (ctypes.c_double * N_STATES)(*state)
    model.fmu.setContinuousStates(x, N_STATES)
    model.fmu.terminate()
    s_x, s_y = state[4], state[5]  # table positions: 2 S_POS + axis
    assert model.fmu.getReal([model.vr["x"][0], model.vr["y"][0], model.vr["theta_x"][0]]) == [s_x, s_y, state[0]]


def test_no_event_indicators_come_as_a_null_array(me_fmu):
    model = Model(me_fmu, {})
    assert model.fmu.fmi2GetEventIndicators(model.fmu.component, None, 0) == 0


def test_a_co_simulation_instance_of_the_me_build_keeps_its_last_outputs_after_a_failed_step(me_fmu):
    """The build exports both interfaces; as Co-Simulation the outputs are those of the last step that succeeded
    (a step whose state stops being finite does not update them)."""
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi1 import FMICallException

    unzip_dir, md = me_fmu
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip_dir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="cs")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.setReal([vr["encoder_resolution"], vr["x0"]], [0.0, 0.01])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.setReal([vr["u_x"]], [1.0])
    fmu.doStep(0.0, 1e-3)
    before = fmu.getReal([vr["x"], vr["theta_x"]])
    fmu.setReal([vr["d_x"], vr["d_y"]], [1e308, -1e308])
    with pytest.raises(FMICallException):
        fmu.doStep(1e-3, 1e-3)
    assert fmu.getReal([vr["x"], vr["theta_x"]]) == before

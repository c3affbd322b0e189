"""The Model Exchange driver against closed forms, and its failures with their messages.

* An FMI 3.0 first-order lag (tests/vendor_models/decay3.py, ``dx/dt = u - k x``) with the held input jumping:
  x against ``u / k + (x - u / k) exp(-k h)`` step by step, within a few times the relative tolerance, tighter
  as the tolerance is; time events (on and off the communication grid) where x jumps, state events where x
  crosses a level, counted as the closed form counts them.
* Failures inside CVode's callbacks reach the user as the FMU's own failure: a NaN derivative (FMI 3.0), an
  fmi2Error of fmi2SetContinuousStates (the oscillator of fmus/oscillator driven to overflow); an event that
  asks to end the simulation; an event iteration that never settles.
* The FMI calls that set the run up carry the tolerance, the start and the stop time (checked on the calls).
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import FmuFailure, FmuTerminated, VariableError
from cosim.fmi import FmuArchive, FmuSlave
from cosim.fmi.build import build_fmu
from cosim.fmi.model_exchange import DEFAULT_TOLERANCE, Fmi2ModelExchange, Fmi3ModelExchange

pytest.importorskip("pythonfmu3")

ROOT = Path(__file__).resolve().parents[1]
STEP_S = 0.01
K_PER_S = 3.0


@pytest.fixture(scope="module")
def decay(tmp_path_factory) -> Path:
    from vendor_models.build import build_model3

    return build_model3("decay3.py", tmp_path_factory.mktemp("decay3"))


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("oscillator_me")
    return build_fmu(ROOT / "fmus" / "oscillator", folder / "oscillator-me.fmu", model_exchange=True)


class Run:
    """The outputs at t = 0, h, 2h, ... of an ME FMU with ``inputs`` held over each step, and what stopped it."""

    def __init__(self, fmu: Path, parameters: dict, inputs: dict[str, np.ndarray], outputs: list[str], n: int,
                 tolerance: float | None = None, step_s: float = STEP_S) -> None:
        names = list(inputs)
        self.error: Exception | None = None
        self.block = np.full((n + 1, len(names) + len(outputs)), np.nan)
        for column, name in enumerate(names):
            self.block[:, column] = np.append(inputs[name], inputs[name][-1])
        with FmuArchive(fmu, interface="me", tolerance=tolerance) as archive:
            slave = FmuSlave(archive, inputs=names, outputs=outputs)
            slave.start(0.0, None, parameters)
            slave.bind(self.block, 0, len(names))
            slave.read_outputs(0)
            self.steps = 0
            try:
                for k in range(n):
                    slave.write_inputs(k)
                    slave.do_step(k * step_s, step_s)
                    slave.read_outputs(k + 1)
                    self.steps = k + 1
            except (FmuFailure, FmuTerminated) as exc:
                self.error = exc
            self.events = list(slave._instance.integrator.events)
            self.worst_status = slave._instance.worst_status  # 2: discard or terminate; 3: error
            slave.close()
        self.outputs = {name: self.block[:, len(names) + j] for j, name in enumerate(outputs)}


def lag_closed_form(u: np.ndarray, x0: float, event_times: list[float] = (), jump: float = 0.0,
                    step_s: float = STEP_S) -> tuple[np.ndarray, list[int]]:
    """x at every communication point of dx/dt = u - K x with u held over each step, x jumping by ``jump`` at
    each of ``event_times``; and the number of events handled by each point. An event at a communication point
    belongs to the step that ends there (the FMU's output there is after the jump)."""
    x, out, counts, pending = x0, [x0], [0], list(event_times)
    for n, un in enumerate(u):
        start_s, end_s = n * step_s, n * step_s + step_s  # as the master and the driver compute them
        at_s = start_s
        while pending and pending[0] <= end_s:
            te = pending.pop(0)
            x = un / K_PER_S + (x - un / K_PER_S) * math.exp(-K_PER_S * (te - at_s)) + jump
            at_s = te
        x = un / K_PER_S + (x - un / K_PER_S) * math.exp(-K_PER_S * (end_s - at_s))
        out.append(x)
        counts.append(len(event_times) - len(pending))
    return np.array(out), counts


def held_steps(n: int, every: int = 20) -> np.ndarray:
    """An input that jumps every ``every`` steps (the held input changes at communication points)."""
    return np.resize(np.repeat([1.0, -0.5, 2.0, 0.0], every), n)


@pytest.mark.parametrize("tolerance", [1e-6, 1e-9])
def test_a_first_order_lag_follows_its_closed_form_through_input_jumps(decay, tolerance):
    u = held_steps(80)
    run = Run(decay, {"k": K_PER_S}, {"u": u}, ["x"], 80, tolerance=tolerance)
    expected, _ = lag_closed_form(u, 1.0)
    error = np.max(np.abs(run.outputs["x"] - expected))
    assert run.error is None and run.events == [0, 0, 0]
    assert error <= 20 * tolerance  # x is of order 1; measured: 6.3 (1e-6) and 13.8 (1e-9) times the tolerance
    assert error >= 0.01 * tolerance  # CVode integrated at that tolerance, not at a far tighter one


def test_the_default_tolerance_is_used_when_none_is_given(decay):
    u = held_steps(60)
    expected, _ = lag_closed_form(u, 1.0)
    errors = {tol: np.max(np.abs(Run(decay, {"k": K_PER_S}, {"u": u}, ["x"], 60, tolerance=tol).outputs["x"]
                                 - expected)) for tol in (None, DEFAULT_TOLERANCE, 1e-4)}
    assert DEFAULT_TOLERANCE == 1e-6
    assert errors[None] == errors[DEFAULT_TOLERANCE]  # the same integration
    assert errors[1e-4] > 10 * errors[None]


def test_a_held_input_that_changes_restarts_the_solver_and_one_that_does_not_leaves_it(decay):
    with FmuArchive(decay, interface="me") as archive:
        slave = FmuSlave(archive, inputs=["u"], outputs=["x"])
        slave.start(0.0, None, {"k": K_PER_S})
        block = np.zeros((4, 2))
        block[:, 0] = [1.0, 1.0, 2.0, 2.0]
        slave.bind(block, 0, 1)
        instance = slave._instance
        assert instance.inputs_changed  # a new start: the solver starts from the initial state
        seen = []
        for k in range(3):
            slave.write_inputs(k)
            seen.append(instance.inputs_changed)
            slave.do_step(k * STEP_S, STEP_S)
            assert not instance.inputs_changed
        assert seen == [True, False, True]
        slave.set_value("u", 2.0)  # a value set between steps (a manipulator's) counts as a change too
        assert instance.inputs_changed
        slave.close()


@pytest.mark.parametrize("period_s", [0.0737, 0.1, 0.15])
def test_time_events_jump_the_state_at_their_closed_form_times(decay, period_s):
    """0.0737 s lies between communication points. 0.1 s and 0.15 s lie on them as far as rounding lets them:
    0.2, 0.4 and 0.5 equal the ends of their steps (0.19 + 0.01 ...), 0.1 and 0.3 lie one rounding unit after
    them, and 0.15 one before (0.14 + 0.01 = 0.15000000000000002, a step CVode cannot take); the input jumps
    at the same points, so CVode restarts there too."""
    n, jump = 60, 0.25
    u = held_steps(n, every=10)
    run = Run(decay, {"k": K_PER_S, "period": period_s, "jump": jump}, {"u": u}, ["x", "time_events"], n,
              tolerance=1e-9)
    times = [period_s * j for j in range(1, 20)]
    expected, counts = lag_closed_form(u, 1.0, times, jump)
    assert run.error is None
    assert np.max(np.abs(run.outputs["x"] - expected)) < 1e-7
    assert list(run.outputs["time_events"]) == counts
    assert run.events == [counts[-1], 0, 0]


def test_a_state_event_is_found_where_the_closed_form_crosses_the_level(decay):
    n, level = 60, 0.5
    u = np.zeros(n)
    run = Run(decay, {"k": K_PER_S, "level": level}, {"u": u}, ["x", "crossings"], n, tolerance=1e-9)
    crossing_s = math.log(1.0 / level) / K_PER_S  # x = exp(-K t) = level
    t = np.arange(n + 1) * STEP_S
    assert run.events == [0, 1, 0]
    assert list(run.outputs["crossings"]) == list((t >= crossing_s).astype(float))
    expected, _ = lag_closed_form(u, 1.0)
    assert np.max(np.abs(run.outputs["x"] - expected)) < 1e-7  # the restart at the event kept the state


def test_time_and_state_events_together_are_counted_apart(decay):
    """x decays from 1 through the level 0.6, jumps back above it at each time event, and falls through again."""
    n, period_s, jump, level = 60, 0.15, 0.3, 0.6
    u = np.zeros(n)
    run = Run(decay, {"k": K_PER_S, "period": period_s, "jump": jump, "level": level}, {"u": u},
              ["x", "time_events", "crossings"], n, tolerance=1e-9)
    times = [period_s * j for j in range(1, 5)]
    expected, counts = lag_closed_form(u, 1.0, times, jump)
    # crossings in closed form: x(t) on a fine grid between the events, each fall through the level
    fine_t = np.linspace(0.0, n * STEP_S, 60001)
    x = np.ones_like(fine_t)
    for j, t in enumerate(fine_t):
        before = [te for te in times if te <= t]
        start, x0 = 0.0, 1.0
        for te in before:
            x0, start = x0 * math.exp(-K_PER_S * (te - start)) + jump, te
        x[j] = x0 * math.exp(-K_PER_S * (t - start))
    falls = int(np.sum((x[:-1] >= level) & (x[1:] < level)))  # the jumps up are time events, no crossings
    assert falls == 3
    assert np.max(np.abs(run.outputs["x"] - expected)) < 1e-7
    assert run.events == [counts[-1], falls, 0]
    assert run.outputs["crossings"][-1] == falls and run.outputs["time_events"][-1] == counts[-1]


def test_a_nan_derivative_stops_the_run_with_its_name_and_time(decay, monkeypatch):
    fault_s = 0.2345
    u = np.zeros(50)
    spies = spy_on(monkeypatch, Fmi3ModelExchange, ["fmi3GetContinuousStateDerivatives"], keep=lambda a: a[1][0])
    run = Run(decay, {"k": K_PER_S, "fault": 1, "fault_time": fault_s}, {"u": u}, ["x"], 50)
    derivatives = spies["fmi3GetContinuousStateDerivatives"].calls
    assert len(derivatives) > 20 and sum(math.isnan(d) for d in derivatives) == 1  # CVode stopped at the first
    assert isinstance(run.error, FmuFailure)
    message = str(run.error)
    assert "the derivative 'der_x' is nan at t = " in message and run.worst_status == 3
    assert float(message.split(" at t = ")[1].split(" s")[0]) >= fault_s  # where CVode evaluated it
    # CVode may look past the communication point it integrates to; every step before the fault was kept
    assert 0.2 - 1e-12 <= run.steps * STEP_S <= fault_s and run.error.last_time_s == pytest.approx(run.steps * STEP_S)
    expected, _ = lag_closed_form(u, 1.0)
    kept = run.steps + 1
    np.testing.assert_allclose(run.outputs["x"][:kept], expected[:kept], rtol=0, atol=1e-5)


def test_an_fmi2_error_inside_the_solver_is_the_fmus_own_error(oscillator):
    """A drive of 1e308 overflows the state: the oscillator's fmi2SetContinuousStates refuses it (fmi2Error),
    and the run reports that call and the FMU's message, not a convergence failure of CVode."""
    run = Run(oscillator, {}, {"f": np.full(20, 1e308)}, ["x"], 20)
    assert isinstance(run.error, FmuFailure) and run.steps == 0 and run.worst_status == 3
    message = str(run.error)
    assert "fmi2SetContinuousStates returned fmi2Error" in message
    assert "fmi2SetContinuousStates: state 0 is" in message  # the FMU's log
    assert "CVode failed" not in message


def test_an_event_that_asks_to_end_the_simulation_keeps_the_steps_before_it(decay):
    fault_s = 0.2345
    u = np.zeros(50)
    run = Run(decay, {"k": K_PER_S, "fault": 3, "fault_time": fault_s}, {"u": u}, ["x"], 50, tolerance=1e-9)
    assert isinstance(run.error, FmuTerminated) and run.worst_status == 2
    assert "fault injected: the simulation ends at t = 0.2345" in str(run.error)  # the FMU's log, kept
    assert f"asked to end the simulation at an event at t = {fault_s:.9g} s (terminateSimulation = true)" \
        in str(run.error)
    assert run.steps == 23 and run.events == [1, 0, 0]  # the event lies in the step from 0.23 to 0.24
    assert run.error.last_time_s == pytest.approx(0.23, rel=1e-12, abs=0)
    expected, _ = lag_closed_form(u, 1.0)
    np.testing.assert_allclose(run.outputs["x"][:24], expected[:24], rtol=0, atol=1e-7)


def test_an_event_iteration_that_never_settles_is_a_failure(decay, monkeypatch):
    fault_s = 0.2345
    spies = spy_on(monkeypatch, Fmi3ModelExchange, ["fmi3UpdateDiscreteStates"])
    run = Run(decay, {"k": K_PER_S, "fault": 4, "fault_time": fault_s}, {"u": np.zeros(50)}, ["x"], 50)
    assert len(spies["fmi3UpdateDiscreteStates"].calls) == 1 + 10_000  # the initial one, then 10000 at the event
    assert isinstance(run.error, FmuFailure) and run.steps == 23
    assert str(run.error).startswith(f"Decay3.fmu (Decay3): the event iteration at t = {fault_s:.9g} s did not "
                                     "settle in 10000 updates of the discrete states")
    assert run.error.last_time_s == pytest.approx(0.23, rel=1e-12, abs=0)


def test_the_master_steps_model_exchange_in_python_with_the_closed_form_result(decay):
    from cosim.master.algorithm import Master

    class Keep:
        def start(self, columns, total_steps):
            self.parts = []

        def chunk(self, rows):
            self.parts.append(rows.copy())

        def finish(self, outcome):
            self.outcome = outcome

    keep, n = Keep(), 30
    with FmuArchive(decay, interface="me", tolerance=1e-9) as archive:
        master = Master(FmuSlave(archive, inputs=["u"], outputs=["x"]), STEP_S, n * STEP_S, observers=[keep],
                        initial_inputs={"u": 1.5})
        assert master.run({"k": K_PER_S}).error is None and master.loop == "python"
    expected, _ = lag_closed_form(np.full(n, 1.5), 1.0)
    np.testing.assert_allclose(np.vstack(keep.parts)[:, 2], expected, rtol=0, atol=1e-7)
    with FmuArchive(decay, interface="me") as archive:
        slave = FmuSlave(archive, inputs=["u"], outputs=["x"])
        slave.start(0.0, None, {})
        with pytest.raises(FmuFailure, match="the compiled loop steps Co-Simulation FMUs only"):
            slave._instance.native_functions()
        slave.close()


class CallSpy:
    """Wraps one C function of an instance, keeping the arguments of each call (or ``keep(args)`` after it)."""

    def __init__(self, function, keep=None) -> None:
        self.function, self.keep, self.calls = function, keep, []

    def __call__(self, *args):
        code = self.function(*args)
        self.calls.append(args if self.keep is None else self.keep(args))
        return code


def spy_on(monkeypatch, cls, names: list[str], keep=None) -> dict[str, CallSpy]:
    """Spies on ``names`` of every instance of ``cls`` from its instantiation on."""
    spies: dict[str, CallSpy] = {}
    original = cls.instantiate

    def instantiate(self) -> None:
        for name in names:
            spies[name] = self.f[name] = CallSpy(self.f[name], keep)
        original(self)

    monkeypatch.setattr(cls, "instantiate", instantiate)
    return spies


@pytest.mark.parametrize("stop_s", [None, 0.5])
def test_fmi2_setup_experiment_gets_the_tolerance_and_the_times(oscillator, monkeypatch, stop_s):
    spies = spy_on(monkeypatch, Fmi2ModelExchange, ["fmi2SetupExperiment"])
    with FmuArchive(oscillator, interface="me", tolerance=1e-7) as archive:
        slave = FmuSlave(archive, inputs=["f"], outputs=["x"])
        slave.start(0.25, stop_s, {})
        _, tolerance_defined, tolerance, start, stop_defined, stop = spies["fmi2SetupExperiment"].calls[0]
        slave.close()
    assert (tolerance_defined, tolerance, start) == (1, 1e-7, 0.25)
    assert (stop_defined, stop) == ((0, 0.0) if stop_s is None else (1, stop_s))


def test_fmi2_instantiation_asks_for_model_exchange_with_the_fmus_guid_and_resources(oscillator, monkeypatch):
    from fmpy.fmi2 import fmi2ModelExchange

    captured = {}
    with FmuArchive(oscillator, interface="me") as archive:
        slave = FmuSlave(archive, inputs=["f"], outputs=["x"])
        original = Fmi2ModelExchange.instantiate

        def instantiate(self):
            real = self._library.fmi2Instantiate

            def recorded(*args):
                captured["args"] = args
                return real(*args)

            self._library.fmi2Instantiate = recorded
            original(self)

        monkeypatch.setattr(Fmi2ModelExchange, "instantiate", instantiate)
        slave.start(0.0, None, {})
        name, kind, guid, resources, _, visible, logging_on = captured["args"]
        assert kind == fmi2ModelExchange and guid == archive.guid.encode() and visible == 0
        assert resources.decode() == (archive.unzip_dir() / "resources").as_uri()
        assert name == slave._instance.instance_name.encode() and logging_on == int(slave._instance.messages.debug)
        slave.close()


@pytest.mark.parametrize("stop_s", [None, 0.5])
def test_fmi3_initialisation_and_instantiation_get_the_tolerance_the_times_and_the_resources(decay, monkeypatch,
                                                                                              stop_s):
    spies = spy_on(monkeypatch, Fmi3ModelExchange, ["fmi3EnterInitializationMode", "fmi3InstantiateModelExchange"])
    with FmuArchive(decay, interface="me", tolerance=1e-7) as archive:
        slave = FmuSlave(archive, inputs=["u"], outputs=["x"])
        slave.start(0.25, stop_s, {"k": K_PER_S})
        _, tolerance_defined, tolerance, start, stop_defined, stop = spies["fmi3EnterInitializationMode"].calls[0]
        name, token, resources, visible, logging_on, _, logger = spies["fmi3InstantiateModelExchange"].calls[0]
        assert slave._instance.t_s == 0.25  # the time failures before the first step report
        with pytest.raises(VariableError, match="cannot change during a run"):
            slave.set_value("k", 4.0)  # a fixed parameter of an initialised instance
        assert resources.decode() == str(archive.unzip_dir() / "resources") + os.sep
        assert (name, token) == (slave._instance.instance_name.encode(), archive.guid.encode())
        assert visible is False and logging_on == slave._instance.messages.debug and logger
        slave.close()
    assert (tolerance_defined, tolerance, start) == (True, 1e-7, 0.25)
    assert (stop_defined, stop) == ((False, 0.0) if stop_s is None else (True, stop_s))


# -- FMI 2.0 event flags: the oscillator's real calls, with what they report changed by the test -------------------
class Doctored:
    """The FMI 2.0 oscillator with the event flags of fmi2NewDiscreteStates and fmi2CompletedIntegratorStep set
    by the test after the FMU's own call (``updates(k, t)`` and ``completed(k, t)`` give the flags of call k)."""

    def __init__(self, monkeypatch, updates=None, completed=None) -> None:
        self.update_times: list[float] = []
        self.completed_times: list[float] = []
        self.resets: list[float] = []
        self.no_prior: set = set()
        original, doctor = Fmi2ModelExchange.instantiate, self

        def instantiate(instance) -> None:
            original(instance)
            real_update, real_completed = instance.f["fmi2NewDiscreteStates"], instance.f["fmi2CompletedIntegratorStep"]

            def update(component, info):
                code = real_update(component, info)
                if updates is not None:
                    for name, value in updates(len(doctor.update_times), instance._time_s).items():
                        setattr(instance._event_info, name, value)
                doctor.update_times.append(instance._time_s)
                return code

            def complete(component, no_prior, enter, terminate):
                doctor.no_prior.add(no_prior)
                code = real_completed(component, no_prior, enter, terminate)
                if completed is not None:
                    flags = completed(len(doctor.completed_times), instance._time_s)
                    instance._completed[0].value, instance._completed[1].value = flags
                doctor.completed_times.append(instance._time_s)
                return code

            instance.f["fmi2NewDiscreteStates"], instance.f["fmi2CompletedIntegratorStep"] = update, complete

        monkeypatch.setattr(Fmi2ModelExchange, "instantiate", instantiate)

    def run(self, fmu: Path, n: int, step_s: float = STEP_S, tolerance: float = 1e-9):
        """x of the undriven oscillator (omega 2 pi, x0 1, v0 0) at every point, the events, and any failure."""
        block = np.zeros((n + 1, 3))
        error = None
        with FmuArchive(fmu, interface="me", tolerance=tolerance) as archive:
            slave = FmuSlave(archive, inputs=["f"], outputs=["x", "crossings"])
            slave.start(0.0, None, {"omega": 2 * math.pi, "x0": 1.0, "v0": 0.0})
            solver = slave._instance.integrator.solver
            reset = solver.reset

            def counted_reset(time_s):
                self.resets.append(time_s)
                reset(time_s)

            solver.reset = counted_reset
            slave.bind(block, 0, 1)
            slave.read_outputs(0)
            try:
                for k in range(n):
                    slave.write_inputs(k)
                    slave.do_step(k * step_s, step_s)
                    slave.read_outputs(k + 1)
            except (FmuFailure, FmuTerminated) as exc:
                error = exc
            events = list(slave._instance.integrator.events)
            self.worst_status = slave._instance.worst_status
            slave.close()
        return block[:, 1], events, error


def cosine(n: int, step_s: float = STEP_S) -> np.ndarray:
    return np.cos(2 * math.pi * np.arange(n + 1) * step_s)


def test_an_fmi2_time_event_stops_the_solver_at_its_time_and_the_next_is_taken_from_it(oscillator, monkeypatch):
    """The first update announces an event at 0.0505 s, that one at 0.1234 s, that one none."""
    times = {0: 0.0505, 1: 0.1234}

    def updates(k, t):
        return {"nextEventTimeDefined": int(k in times), "nextEventTime": times.get(k, 0.0)}

    doctor = Doctored(monkeypatch, updates=updates)
    x, events, error = doctor.run(oscillator, 20)
    assert error is None and events == [2, 0, 0]
    assert doctor.update_times == [0.0, 0.0505, 0.1234]  # the initial iteration, then at each event exactly
    assert doctor.resets == [0.0, 0.0505, 0.1234]  # CVode restarts at a time event
    assert doctor.no_prior == {1}  # noSetFMUStatePriorToCurrentPoint = fmi2True: cosim never goes back
    np.testing.assert_allclose(x, cosine(20), rtol=0, atol=1e-7)


def test_an_fmi2_event_iteration_repeats_while_the_fmu_needs_more(oscillator, monkeypatch):
    def updates(k, t):
        return {"newDiscreteStatesNeeded": int(1 <= k <= 3), "nextEventTimeDefined": int(k == 0),
                "nextEventTime": 0.0505}

    doctor = Doctored(monkeypatch, updates=updates)
    _, events, error = doctor.run(oscillator, 10)
    assert error is None and events == [1, 0, 0]
    assert doctor.update_times == [0.0] + [0.0505] * 4  # three more after the first at the event


def test_an_fmi2_update_that_asks_to_end_the_simulation(oscillator, monkeypatch):
    def updates(k, t):
        return {"terminateSimulation": int(k == 1), "nextEventTimeDefined": int(k == 0), "nextEventTime": 0.0505}

    x, events, error = Doctored(monkeypatch, updates=updates).run(oscillator, 10)
    assert isinstance(error, FmuTerminated) and events == [1, 0, 0]
    assert "asked to end the simulation at an event at t = 0.0505 s" in str(error)
    assert error.last_time_s == pytest.approx(0.05, rel=1e-12, abs=0)
    np.testing.assert_allclose(x[:6], cosine(5), rtol=0, atol=1e-7)


@pytest.mark.parametrize("flag", [None, "nominalsOfContinuousStatesChanged", "valuesOfContinuousStatesChanged"])
def test_fmi2_step_events_restart_the_solver_only_when_the_states_or_their_nominals_changed(oscillator,
                                                                                           monkeypatch, flag):
    """completedIntegratorStep asks for an event at its calls 2, 7 and 15 (one per communication step here)."""
    asking = (2, 7, 15)

    def updates(k, t):
        return {} if flag is None or k == 0 else {flag: 1}

    doctor = Doctored(monkeypatch, updates=updates, completed=lambda k, t: (int(k in asking), 0))
    x, events, error = doctor.run(oscillator, 20)  # x = cos(2 pi t) > 0 until 0.25 s: no state event
    assert error is None and events == [0, 0, 3]
    event_times = doctor.update_times[1:]
    assert event_times == [doctor.completed_times[k] for k in asking]
    assert doctor.resets == [0.0] + ([] if flag is None else event_times)  # the first at the start's new inputs
    np.testing.assert_allclose(x, cosine(20), rtol=0, atol=1e-7)


def test_an_fmi2_integrator_step_that_asks_to_end_the_simulation(oscillator, monkeypatch):
    doctor = Doctored(monkeypatch, completed=lambda k, t: (0, int(t >= 0.0305)))
    x, events, error = doctor.run(oscillator, 10)
    assert isinstance(error, FmuTerminated) and doctor.worst_status == 2
    assert "(fmi2CompletedIntegratorStep: terminateSimulation)" in str(error)
    assert f"asked to end the simulation at t = {doctor.completed_times[-1]:.9g} s" in str(error)
    assert 0.0305 <= doctor.completed_times[-1] and error.last_time_s == pytest.approx(0.03, rel=1e-12, abs=0)


def long_step(fmu: Path, step_s: float) -> tuple[np.ndarray, bool, FmuFailure | None]:
    """The oscillator driven about x = 3 from x = 2 at rest (x = 3 - cos(2 pi t), never crossing 0: no state
    event splits the step), one step of ``step_s`` at a tolerance of 1e-9: (x, v) at its end, whether the
    instance counts as failed, and the failure."""
    omega = 2 * math.pi
    with FmuArchive(fmu, interface="me", tolerance=1e-9) as archive:
        slave = FmuSlave(archive, inputs=["f"], outputs=["x", "v"])
        slave.start(0.0, None, {"omega": omega, "x0": 2.0, "v0": 0.0})
        block = np.full((2, 3), 3 * omega**2)
        slave.bind(block, 0, 1)
        slave.write_inputs(0)
        error = None
        try:
            slave.do_step(0.0, step_s)
            slave.read_outputs(1)
        except FmuFailure as exc:
            error = exc
        failed = slave.failed and slave._instance.worst_status == 3  # fmi2Error, not fmi2Fatal
        slave.close()
    return block[1, 1:], failed, error


def test_one_long_communication_step_takes_as_many_solver_steps_as_it_needs(oscillator):
    """Five periods in one step at 1e-9 take more than CVode's default of 500 internal steps."""
    (x, v), failed, error = long_step(oscillator, 5.25)
    omega = 2 * math.pi
    assert error is None and not failed
    assert x == pytest.approx(3 - math.cos(omega * 5.25), rel=0, abs=1e-6)  # measured 1.5e-7
    assert v == pytest.approx(omega * math.sin(omega * 5.25), rel=0, abs=1e-5)


def test_a_cvode_failure_names_the_step_and_what_may_help(oscillator, monkeypatch):
    import cosim.fmi.model_exchange as model_exchange

    monkeypatch.setattr(model_exchange, "MAX_SOLVER_STEPS", 50)
    _, failed, error = long_step(oscillator, 5.25)
    message = str(error)
    assert message.startswith("oscillator-me.fmu (oscillator): CVode failed between t = 0 s and 5.25 s: CVode error")
    assert message.endswith("A looser --tolerance or a smaller --step may help.")
    assert error.last_time_s == 0.0 and failed  # an error status: the instance may not be terminated


def test_an_fmu_whose_guid_does_not_match_is_refused_with_its_message(oscillator, tmp_path):
    from vendor_models.build import edited_copy

    wrong = edited_copy(oscillator, tmp_path / "wrong_guid.fmu",
                        lambda xml: re.sub(r'guid="[^"]*"', 'guid="{00000000-0000-0000-0000-000000000000}"', xml))
    with FmuArchive(wrong, interface="me") as archive:
        slave = FmuSlave(archive, inputs=["f"], outputs=["x"])
        with pytest.raises(FmuFailure) as info:
            slave.start(0.0, None, {})
        slave.close()
    message = str(info.value)
    assert message.startswith("wrong_guid.fmu refused to instantiate for Model Exchange (fmi2Instantiate returned "
                              "NULL).")
    assert "does not match the FMU's GUID" in message  # the FMU's own log, kept


def test_a_state_event_restarts_the_solver_at_its_root_though_the_fmu_changed_nothing(oscillator, monkeypatch):
    """x = cos(2 pi t) crosses 0 at 0.25 s: one state event, CVode restarted there (the FMI 2.0 oscillator reports
    no changed states, only its count)."""
    doctor = Doctored(monkeypatch)
    x, events, error = doctor.run(oscillator, 30)
    assert error is None and events == [0, 1, 0]
    assert len(doctor.resets) == 2 and doctor.resets[0] == 0.0
    assert doctor.resets[1] == pytest.approx(0.25, rel=0, abs=1e-9) and doctor.update_times[1:] == doctor.resets[1:]
    np.testing.assert_allclose(x, cosine(30), rtol=0, atol=1e-7)


def test_the_fmi2_calls_of_an_event_come_in_the_standards_order(oscillator, monkeypatch):
    """Initialisation ends in Event Mode: the first update, then Continuous-Time Mode; each state event enters
    Event Mode, updates, and goes back."""
    log: list[str] = []
    names = ["fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode"]
    spy_on(monkeypatch, Fmi2ModelExchange, names, keep=lambda args: None)
    original = CallSpy.__call__

    def logged(self, *args):
        log.append(next(name for name in names if self.function.__name__ == name))
        return original(self, *args)

    monkeypatch.setattr(CallSpy, "__call__", logged)
    run = Run(oscillator, {"omega": 2 * math.pi, "x0": 1.0, "v0": 0.0}, {"f": np.zeros(80)}, ["x", "crossings"], 80,
              tolerance=1e-9)
    assert run.error is None and run.events == [0, 2, 0]  # x = cos(2 pi t): zeros at 0.25 and 0.75 s
    event = ["fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode"]
    assert log == ["fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode"] + event + event
    assert list(run.outputs["crossings"][[24, 26, 74, 76]]) == [0.0, 1.0, 1.0, 2.0]


def test_fmi3_completed_integrator_step_says_no_state_is_set_before_it(decay, monkeypatch):
    spies = spy_on(monkeypatch, Fmi3ModelExchange, ["fmi3CompletedIntegratorStep"], keep=lambda args: args[1])
    run = Run(decay, {"k": K_PER_S}, {"u": np.ones(5)}, ["x"], 5)
    assert run.error is None and spies["fmi3CompletedIntegratorStep"].calls == [True] * 5


@pytest.mark.parametrize("t_s", [0.0, 0.15, 1.0, 1000.0])
def test_two_times_are_one_instant_within_1e_13_of_the_larger_and_at_least_1e_13_s(t_s):
    from cosim.fmi.model_exchange import INSTANT, _one_instant

    assert INSTANT == 1e-13
    scale = max(1.0, t_s)
    for a, b, same in ((t_s, t_s, True), (t_s, t_s + 0.9e-13 * scale, True), (t_s, t_s + 1.1e-13 * scale, False),
                       (t_s + 0.9e-13 * scale, t_s, True), (t_s + 1.1e-13 * scale, t_s, False)):
        assert _one_instant(a, b) is same, (a, b)
    assert _one_instant(-t_s, -t_s - 0.9e-13 * scale) and not _one_instant(-t_s, -t_s - 1.1e-13 * scale)


def refusing(monkeypatch, cls, name: str, result):
    """``name`` of every instance of ``cls`` replaced by a function that returns ``result`` (an FMU refusing)."""
    original = cls.instantiate

    def instantiate(self) -> None:
        self.f[name] = lambda *args: result
        original(self)

    monkeypatch.setattr(cls, "instantiate", instantiate)


def test_an_fmi3_fmu_that_refuses_to_instantiate_is_named_with_the_call(decay, monkeypatch):
    refusing(monkeypatch, Fmi3ModelExchange, "fmi3InstantiateModelExchange", None)
    with FmuArchive(decay, interface="me") as archive:
        slave = FmuSlave(archive, inputs=["u"], outputs=["x"])
        with pytest.raises(FmuFailure) as info:
            slave.start(0.0, None, {})
        slave.close()
    assert str(info.value).startswith("Decay3.fmu refused to instantiate for Model Exchange "
                                      "(fmi3InstantiateModelExchange returned NULL). The FMU logged nothing")


@pytest.mark.parametrize("fmu, cls, call", [
    ("oscillator", Fmi2ModelExchange, "fmi2SetupExperiment"),
    ("decay", Fmi3ModelExchange, "fmi3EnterInitializationMode"),
    ("decay", Fmi3ModelExchange, "fmi3ExitInitializationMode"),
])
def test_an_error_status_while_setting_up_names_the_call(request, monkeypatch, fmu, cls, call):
    refusing(monkeypatch, cls, call, 3)  # fmi2Error / fmi3Error
    with FmuArchive(request.getfixturevalue(fmu), interface="me") as archive:
        slave = FmuSlave(archive, inputs=["f" if fmu == "oscillator" else "u"], outputs=["x"])
        with pytest.raises(FmuFailure, match=f": {call} returned fmi[23]Error"):
            slave.start(0.0, None, {})
        slave.close()


def test_an_fmu_that_asks_to_end_at_the_end_of_its_initialisation_is_refused_at_its_start_time(decay):
    with FmuArchive(decay, interface="me") as archive:
        slave = FmuSlave(archive, inputs=["u"], outputs=["x"])
        with pytest.raises(FmuTerminated, match="asked to end the simulation at an event at t = 0.25 s"):
            slave.start(0.25, None, {"fault": 5})
        slave.close()

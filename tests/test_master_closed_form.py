"""The master's loop against the same loop written out in the test, row by row, on a plant of known formulas.

The plant (``Drift``) moves each axis by ``h·(u + 3 d)`` per step and reports a motor angle ``position / lead``;
the controller (``Echo``) returns numbers made of everything it was given, so every field of the reference and the
measurement, the time and the sample instants show up in the record. The test then steps the same scheme itself:
the time ``t0 + n h``, the outputs read before the controller samples every ``P`` steps, the command held in
between, the last row read but not stepped, and the error columns of eq. 12 and 18 from their definitions.
"""

from __future__ import annotations

import contextlib
import math
import os
import signal

import numpy as np
import pytest

from cosim.control.controller import Controller
from cosim.control.nominal import NominalPlant
from cosim.errors import ConfigError, ControllerError, NonFiniteOutput, SimulationError
from cosim.master.algorithm import (BLOCK_BYTES, Master, SignalMap, block_rows, controller_period_steps,
                                    steps_in)
from cosim.master.manipulators import Manipulator, ParameterChanges, ValueChange
from cosim.plant import Plant
from cosim.trajectories.base import ReferenceSamples, Trajectory
from fakes import Keep

LEAD_M_PER_RAD = 0.01 / (2.0 * math.pi)


class Drift(Plant):
    """``x(t + h) = x(t) + h (u_x + 3 d_x)`` (and y); outputs x, y and the motor angles ``x / lead``."""

    input_names = ("d_x", "d_y", "u_x", "u_y")
    output_names = ("x", "y", "theta_x", "theta_y")

    def __init__(self, nan_at_step=None, fail_at_step=None):
        self.nan_at_step, self.fail_at_step = nan_at_step, fail_at_step
        self.steps, self.changes, self.closed = [], [], 0

    def start(self, start_time_s, stop_time_s, parameters):
        self.position = [float(parameters.get("x0", 0.0)), float(parameters.get("y0", 0.0))]
        self.gain = float(parameters.get("gain", 1.0))
        self.window = (start_time_s, stop_time_s)

    def bind(self, block, input_column, output_column):
        self.block, self.ic, self.oc = block, input_column, output_column

    def write_inputs(self, row):
        self.inputs = self.block[row, self.ic:self.ic + 4].tolist()

    def read_outputs(self, row):
        x, y = self.position
        if self.nan_at_step is not None and len(self.steps) >= self.nan_at_step:
            y = math.nan
        self.block[row, self.oc:self.oc + 4] = (x, y, x / LEAD_M_PER_RAD, y / LEAD_M_PER_RAD)

    def do_step(self, t_s, step_s):
        if self.fail_at_step is not None and len(self.steps) == self.fail_at_step:
            raise SimulationError(f"the plant gave up at t = {t_s:.9g} s. Nothing to do", t_s)
        self.steps.append((t_s, step_s, tuple(self.inputs)))
        d_x, d_y, u_x, u_y = self.inputs
        self.position[0] += step_s * self.gain * (u_x + 3.0 * d_x)
        self.position[1] += step_s * self.gain * (u_y + 3.0 * d_y)

    def set_value(self, name, value):
        self.changes.append((len(self.steps), name, value))
        if name == "gain":
            self.gain = float(value)

    def close(self):
        self.closed += 1


class Arc(Trajectory):
    """A circle of radius R about the origin at angular speed w, with its derivatives."""

    name = "arc"

    def __init__(self, radius_m=0.02, w_rad_s=3.0):
        self.radius_m, self.w = radius_m, w_rad_s

    @property
    def start_point_m(self):
        return (self.radius_m, 0.0)

    @property
    def motion_start_s(self):
        return 0.0

    @property
    def motion_end_s(self):
        return 2.0 * math.pi / self.w

    def sample(self, t_s):
        c, s, r, w = np.cos(self.w * t_s), np.sin(self.w * t_s), self.radius_m, self.w
        return ReferenceSamples(x=r * c, y=r * s, vx=-r * w * s, vy=r * w * c, ax=-r * w * w * c, ay=-r * w * w * s,
                                tx=-s, ty=c)

    def contour_error_m(self, x_m, y_m):
        return np.hypot(x_m, y_m) - self.radius_m


class Echo(Controller):
    """Commands from the error, and signals that carry every field of the reference and the measurement."""

    signal_names = ("s_time", "s_vel", "s_acc", "s_tangent", "s_theta")

    def update(self, t_s, ref, meas):
        return (40.0 * (ref.x - meas.x), 50.0 * (ref.y - meas.y), t_s, ref.vx + 2.0 * ref.vy,
                ref.ax - 3.0 * ref.ay, ref.tx + 5.0 * ref.ty, meas.theta_x - 7.0 * meas.theta_y)

    def reset(self):
        self.resets = getattr(self, "resets", 0) + 1


class Load(Manipulator):
    """``d_x = sin(t)``, ``d_y = t^2`` at every step."""

    signals = ("d_x", "d_y")

    def fill(self, t_s, columns):
        columns["d_x"][:] = np.sin(t_s)
        columns["d_y"][:] = t_s ** 2


T0, H, STOP, PERIOD = 0.25, 0.002, 0.25 + 0.002 * 23, 3


def by_hand(x0=0.02, y0=0.0, gain_change=None, signals_seen=True):
    """The record of the closed loop, stepped in the test: {column: array}."""
    arc, echo = Arc(), Echo(PERIOD * H, NominalPlant.canonical())
    x, y, gain = x0, y0, 1.0
    rows = []
    held = None
    for n in range(24):
        if gain_change is not None and n == gain_change[0]:
            gain = gain_change[1]
        t = T0 + n * H
        ref = arc.sample(np.array([t]))
        if n % PERIOD == 0:
            from cosim.control.controller import Measurement, Reference

            r = Reference(x=ref.x[0], y=ref.y[0], vx=ref.vx[0], vy=ref.vy[0], ax=ref.ax[0], ay=ref.ay[0],
                          tx=ref.tx[0], ty=ref.ty[0])
            m = Measurement(x=x, y=y, theta_x=x / LEAD_M_PER_RAD if signals_seen else math.nan,
                            theta_y=y / LEAD_M_PER_RAD if signals_seen else math.nan)
            held = echo.update(t, r, m)
        d_x, d_y = math.sin(t), t * t
        e_x, e_y = ref.x[0] - x, ref.y[0] - y
        rows.append({"time": t, "x_ref": ref.x[0], "y_ref": ref.y[0], "d_x": d_x, "d_y": d_y, "u_x": held[0],
                     "u_y": held[1], "s_time": held[2], "s_vel": held[3], "s_acc": held[4], "s_tangent": held[5],
                     "s_theta": held[6], "x": x, "y": y, "theta_x": x / LEAD_M_PER_RAD, "theta_y": y / LEAD_M_PER_RAD,
                     "tracking_error": math.hypot(e_x, e_y), "contour_error": math.hypot(x, y) - arc.radius_m,
                     "contour_error_estimate": -ref.ty[0] * e_x + ref.tx[0] * e_y, "error_x": e_x, "error_y": e_y})
        if n < 23:
            x += H * gain * (held[0] + 3.0 * d_x)
            y += H * gain * (held[1] + 3.0 * d_y)
    return {name: np.array([row[name] for row in rows]) for name in rows[0]}


def closed_loop(plant=None, chunk_steps=5, manipulators=(), signals=SignalMap()):
    plant = plant or Drift()
    keep = Keep()
    master = Master(plant, H, STOP, Echo(PERIOD * H, NominalPlant.canonical()), Arc(), [Load(), *manipulators],
                    [keep], signals, start_time_s=T0, chunk_steps=chunk_steps)
    outcome = master.run({"x0": 0.02})
    return master, plant, keep, outcome


@pytest.mark.parametrize("chunk_steps", [5, 4096])
def test_every_column_of_the_closed_loop_by_hand(chunk_steps):
    master, plant, keep, outcome = closed_loop(chunk_steps=chunk_steps)
    assert outcome.error is None and outcome.steps == 23 and outcome.last_time_s == pytest.approx(STOP, abs=1e-15)
    assert keep.total == 23 and master.loop == "python"
    expected = by_hand()
    assert keep.columns == list(expected)
    for name, values in expected.items():
        np.testing.assert_allclose(keep.col(name), values, rtol=1e-12, atol=1e-15, err_msg=name)
    # stepped from t0 + n h by h, for every row but the last, which is read only
    assert [t for t, _, _ in plant.steps] == pytest.approx([T0 + n * H for n in range(23)], abs=1e-15)
    assert {h for _, h, _ in plant.steps} == {H}
    assert plant.window == (T0, pytest.approx(STOP, abs=1e-15)) and plant.closed == 1
    assert master.controller.resets == 1


def test_without_motor_angles_the_controller_sees_nan_and_a_change_is_applied_at_its_step():
    class NoAngles(Drift):
        output_names = ("x", "y", "theta_x", "theta_y")

    changes = ParameterChanges([ValueChange(T0 + 7 * H, "gain", 0.5)])
    master, plant, keep, outcome = closed_loop(NoAngles(), chunk_steps=4, manipulators=[changes],
                                               signals=SignalMap(motor_angles=("theta_a", "theta_b")))
    assert outcome.error is None
    assert plant.changes == [(7, "gain", 0.5)]  # before the step from row 7
    expected = by_hand(gain_change=(7, 0.5), signals_seen=False)
    for name in ("x", "y", "u_x", "s_time"):
        np.testing.assert_allclose(keep.col(name), expected[name], rtol=1e-12, atol=1e-15, err_msg=name)
    assert np.isnan(keep.col("s_theta")).all()


def test_open_loop_reads_every_row_and_steps_all_but_the_last():
    plant, keep = Drift(), Keep()
    outcome = Master(plant, H, 10 * H, manipulators=[Load()], observers=[keep], chunk_steps=3,
                     initial_inputs={"u_x": 2.0, "u_y": -1.0}).run()
    assert outcome.error is None and outcome.steps == 10 and len(plant.steps) == 10
    assert keep.columns == ["time", "d_x", "d_y", "u_x", "u_y", "x", "y", "theta_x", "theta_y"]
    t = np.arange(11) * H
    x = np.concatenate([[0.0], np.cumsum(H * (2.0 + 3.0 * np.sin(t[:-1])))])
    y = np.concatenate([[0.0], np.cumsum(H * (-1.0 + 3.0 * t[:-1] ** 2))])
    np.testing.assert_array_equal(keep.col("time"), t)
    np.testing.assert_allclose(keep.col("x"), x, rtol=1e-12, atol=1e-16)
    np.testing.assert_allclose(keep.col("y"), y, rtol=1e-12, atol=1e-16)
    np.testing.assert_array_equal(keep.col("u_x"), 2.0)


def test_a_nan_output_keeps_the_rows_up_to_it_and_names_time_and_step():
    master, plant, keep, outcome = closed_loop(Drift(nan_at_step=11), chunk_steps=5)
    assert isinstance(outcome.error, NonFiniteOutput)
    t = T0 + 11 * H
    assert f"'y' is nan at t = {t:.9g} s (step 11)" in str(outcome.error)
    assert len(keep.col("time")) == 12 and outcome.steps == 11
    assert outcome.last_time_s == pytest.approx(t, abs=1e-15)
    np.testing.assert_allclose(keep.col("x"), by_hand()["x"][:12], rtol=1e-12)


def test_a_plant_failure_names_its_step_and_keeps_the_rows_before():
    master, plant, keep, outcome = closed_loop(Drift(fail_at_step=8), chunk_steps=5)
    assert isinstance(outcome.error, SimulationError)
    assert "the plant gave up at t = 0.266 s (step 8 of 23). Nothing to do" in str(outcome.error)
    assert len(keep.col("time")) == 9 and outcome.steps == 8


@pytest.mark.parametrize("failure, message", [
    (ValueError("bad gain"), "the controller failed at t = 0.262 s: ValueError: bad gain"),
    (SystemExit(3), "the controller called sys.exit(3) at t = 0.262 s (step 6)"),
])
def test_a_controller_failure_names_its_time(failure, message):
    class Fails(Echo):
        def update(self, t_s, ref, meas):
            if t_s > T0 + 5 * H:
                raise failure
            return super().update(t_s, ref, meas)

    keep = Keep()
    outcome = Master(Drift(), H, STOP, Fails(PERIOD * H, NominalPlant.canonical()), Arc(), [Load()], [keep],
                     start_time_s=T0, chunk_steps=4).run()
    assert isinstance(outcome.error, ControllerError) and message in str(outcome.error)
    assert outcome.error.last_time_s == pytest.approx(0.262)
    assert len(keep.col("time")) == 7 and outcome.steps == 6


def test_steps_periods_and_block_rows_in_closed_form():
    assert steps_in(0.75, 0.25) == 3 and steps_in(0.0, 0.1) == 0
    assert steps_in(1e3 + 0.5e-6, 1e-3) == 10 ** 6  # within 1e-9 of the duration
    with pytest.raises(ConfigError, match="not a whole number"):
        steps_in(1e3 + 2e-6, 1e-3)
    assert steps_in(0.5 + 0.5e-9, 0.25) == 2  # below 1 s, within 1e-9 s
    with pytest.raises(ConfigError, match="not a whole number"):
        steps_in(0.5 + 2e-9, 0.25)
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ConfigError, match="finite time after the start"):
            steps_in(bad, 1e-3)
    for bad in (0.0, -1e-3, math.nan, math.inf):
        with pytest.raises(ConfigError, match="positive number of seconds"):
            steps_in(1.0, bad)
    with pytest.raises(ConfigError, match=r"choose e\.g\. 0\.003 s"):
        steps_in(0.0031, 1e-3)
    assert controller_period_steps(3e-3, 1e-3) == 3 and controller_period_steps(1e-3, 1e-3) == 1
    for bad in (0.5e-3, 2.5e-3, 0.0, math.nan, math.inf):
        with pytest.raises(ConfigError, match="whole multiple"):
            controller_period_steps(bad, 1e-3)
    with pytest.raises(ConfigError, match=r"e\.g\. 0\.002 s"):
        controller_period_steps(2.4e-3, 1e-3)
    with pytest.raises(ConfigError, match=r"e\.g\. 0\.001 s"):
        controller_period_steps(0.3e-3, 1e-3)
    assert block_rows(4096, 10) == 4096
    assert block_rows(4096, BLOCK_BYTES // 8 // 100) == 100
    assert block_rows(4096, BLOCK_BYTES) == 1 and block_rows(0, 10) == 1 and block_rows(7, 0) == 7


def test_a_layout_the_loop_cannot_use_is_refused():
    class Reordered(Drift):
        input_names = ("u_x", "u_y", "d_x", "d_y")

    def master(plant=None, **kw):
        return Master(plant or Drift(), H, STOP, Echo(H, NominalPlant.canonical()), Arc(), **kw)

    with pytest.raises(ConfigError, match="commands last"):
        master(Reordered())
    with pytest.raises(ConfigError, match="no input 'v_x'"):
        master(signals=SignalMap(commands=("u_x", "v_x")))
    with pytest.raises(ConfigError, match="no output 'z'"):
        master(signals=SignalMap(measurements=("x", "z")))
    with pytest.raises(ConfigError, match="^U drives 'u_x', which the controller writes"):
        master(manipulators=[ParameterChanges([]), type("U", (Manipulator,), {"signals": ("u_x",)})()])
    with pytest.raises(ConfigError, match="^V drives 'v', which is not a plant input"):
        master(manipulators=[type("V", (Manipulator,), {"signals": ("v",)})()])
    with pytest.raises(ConfigError, match="needs a trajectory"):
        Master(Drift(), H, STOP, Echo(H, NominalPlant.canonical()))

    class Clash(Echo):
        signal_names = ("x", "s_vel", "s_acc", "s_tangent", "s_theta")

    with pytest.raises(ConfigError, match=r"\['x'\] appear twice"):
        Master(Drift(), H, STOP, Clash(H, NominalPlant.canonical()), Arc())
    m = master()
    assert m.command_column == 1 + 2 + 2 and m.signal_column == 7 and m.output_column == 12
    assert Master(Drift(), H, STOP).command_column == 1 + 4


def test_a_reset_that_fails_is_reported_and_nothing_is_stepped():
    class BadReset(Echo):
        def reset(self):
            raise ValueError("no memory")

    class ExitReset(Echo):
        def reset(self):
            raise SystemExit(2)

    class ConfigReset(Echo):
        def reset(self):
            raise ConfigError("the controller's own words")

    for controller, message in ((BadReset, "the controller's reset() raised ValueError: no memory; nothing was stepped"),
                                (ExitReset, "the controller's reset() called sys.exit(2); nothing was stepped")):
        plant, keep = Drift(), Keep()
        outcome = Master(plant, H, STOP, controller(H, NominalPlant.canonical()), Arc(), observers=[keep]).run()
        assert message == str(outcome.error) and outcome.steps == 0 and plant.steps == [] and plant.closed == 1
        assert keep.parts == [] and keep.outcome is outcome
    plant = Drift()
    with pytest.raises(ConfigError, match="the controller's own words"):  # a configuration error is raised
        Master(plant, H, STOP, ConfigReset(H, NominalPlant.canonical()), Arc()).run()
    assert plant.closed == 1


def test_a_plant_that_cannot_start_closes_and_reports():
    class NoStart(Drift):
        def start(self, *args):
            raise SimulationError("the FMU refused its parameters", 0.0)

    plant = NoStart()
    outcome = Master(plant, H, STOP).run()
    assert str(outcome.error) == "the FMU refused its parameters" and outcome.steps == 0 and plant.closed == 1


def test_an_observer_that_cannot_write_loses_the_result_with_a_reason():
    import errno

    from cosim.errors import OutputError

    class Full(Keep):
        def __init__(self, at):
            self.at = at

        def chunk(self, rows):
            if self.at == "chunk" and len(self.parts) == 1:
                raise OSError(errno.ENOSPC, "No space left on device", "timeseries.csv")
            super().chunk(rows)

        def finish(self, outcome):
            super().finish(outcome)
            if self.at == "finish":
                raise OSError(errno.ENOSPC, "No space left on device", "timeseries.csv")

    for at in ("chunk", "finish"):
        plant, full = Drift(), Full(at)
        outcome = Master(plant, H, STOP, Echo(H, NominalPlant.canonical()), Arc(), observers=[full],
                         start_time_s=T0, chunk_steps=5).run()
        assert isinstance(outcome.error, OutputError) and "the disk is full" in str(outcome.error)
        assert plant.closed == 1
    assert outcome.steps == 23  # every row was stepped before the last write failed


def sigint_to_self():
    os.kill(os.getpid(), signal.SIGINT)


@contextlib.contextmanager
def ctrl_c_as_in_a_shell():
    """Python's own SIGINT handler inside the block, as in a shell's foreground (a background job may have SIGINT
    ignored, which the master then leaves alone); a Ctrl-C that escapes the run fails the test."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    except KeyboardInterrupt:
        pytest.fail("Ctrl-C escaped the run: its rows are lost")
    finally:
        signal.signal(signal.SIGINT, previous)


class InterruptsAfter(Echo):
    """Echo that sends Ctrl-C to the process in its first update after ``after_s``."""

    def __init__(self, sample_time_s, nominal, after_s):
        super().__init__(sample_time_s, nominal)
        self.after_s = after_s

    def update(self, t_s, ref, meas):
        if t_s > self.after_s:
            sigint_to_self()
        return super().update(t_s, ref, meas)


class InterruptsInSecondChunk(Keep):
    """An observer that sends Ctrl-C to the process once it has the second chunk."""

    def chunk(self, rows):
        super().chunk(rows)
        if len(self.parts) == 2:
            sigint_to_self()


def test_ctrl_c_stops_the_python_loop_at_once_and_keeps_the_rows_before():
    with ctrl_c_as_in_a_shell():
        keep = Keep()
        outcome = Master(Drift(), H, STOP, InterruptsAfter(H, NominalPlant.canonical(), T0 + 10.5 * H), Arc(),
                         [Load()], [keep], start_time_s=T0, chunk_steps=4).run()
        assert str(outcome.error).startswith("interrupted (Ctrl-C) at t = 0.272 s")
        assert outcome.error.last_time_s == pytest.approx(0.272)
        # the row the controller was interrupted in is kept (its outputs were read), not stepped
        assert outcome.error.exit_code == 130 and len(keep.col("time")) == 12 and outcome.steps == 11
        later = InterruptsInSecondChunk()  # outside the stepping: the chunk in hand is recorded, then the run stops
        outcome = Master(Drift(), H, STOP, Echo(H, NominalPlant.canonical()), Arc(), [Load()], [later],
                         start_time_s=T0, chunk_steps=4).run()
        assert str(outcome.error).startswith("interrupted (Ctrl-C) at t = 0.264 s") and len(later.col("time")) == 8
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_outputs_in_any_order_and_a_single_motor_angle():
    """The measured position read by name wherever the plant lists it; one motor angle alone is no motor encoder."""
    class Shuffled(Drift):
        output_names = ("theta_x", "y", "x", "theta_y")

        def read_outputs(self, row):
            x, y = self.position
            self.block[row, self.oc:self.oc + 4] = (x / LEAD_M_PER_RAD, y, x, y / LEAD_M_PER_RAD)

    class OneAngle(Drift):
        output_names = ("y", "theta_x", "x", "other")

        def read_outputs(self, row):
            x, y = self.position
            self.block[row, self.oc:self.oc + 4] = (y, x / LEAD_M_PER_RAD, x, 123.0)

    expected = by_hand()
    for plant, sees_angles in ((Shuffled(), True), (OneAngle(), False)):
        master, _, keep, outcome = closed_loop(plant)
        assert outcome.error is None
        for name in ("x", "y", "u_x", "u_y", "tracking_error", "contour_error"):
            np.testing.assert_allclose(keep.col(name), expected[name], rtol=1e-12, atol=1e-15, err_msg=name)
        theta = keep.col("s_theta")
        if sees_angles:
            np.testing.assert_allclose(theta, expected["s_theta"], rtol=1e-12)
        else:
            assert np.isnan(theta).all()


def test_changes_are_applied_in_time_order_and_must_fall_on_a_step():
    plant = Drift()
    late, early = ParameterChanges([ValueChange(T0 + 9 * H, "gain", 2.0)]), ParameterChanges(
        [ValueChange(T0 + 4 * H, "gain", 0.5), ValueChange(T0 + 9 * H, "other", 1.0)])
    Master(plant, H, STOP, Echo(H, NominalPlant.canonical()), Arc(), [late, early], start_time_s=T0).run()
    assert plant.changes == [(4, "gain", 0.5), (9, "gain", 2.0), (9, "other", 1.0)]
    off_grid = ParameterChanges([ValueChange(T0 + 4.5 * H, "gain", 0.5)])
    with pytest.raises(ConfigError, match=r"^the time of the change of gain 0\.009\d* s is not a whole number of 0\.002 s steps"):
        Master(Drift(), H, STOP, Echo(H, NominalPlant.canonical()), Arc(), [off_grid], start_time_s=T0).run()


def test_a_failure_in_the_first_row_of_a_chunk_names_that_step_and_its_time():
    master, plant, keep, outcome = closed_loop(Drift(fail_at_step=8), chunk_steps=4)  # rows 8-11 are a chunk
    assert str(outcome.error) == "the plant gave up at t = 0.266 s (step 8 of 23). Nothing to do"
    assert outcome.error.last_time_s == pytest.approx(0.266)
    already = Drift(fail_at_step=3)
    already.do_step = lambda t, h: (_ for _ in ()).throw(SimulationError("gave up (step 99 of mine)", t))
    outcome = Master(already, H, STOP, Echo(H, NominalPlant.canonical()), Arc(), start_time_s=T0).run()
    assert str(outcome.error) == "gave up (step 99 of mine)"  # a message that names its step is left alone


def test_failures_carry_the_time_they_happened_at():
    class Fails(Echo):
        def update(self, t_s, ref, meas):
            if t_s > T0 + 5 * H:
                raise ValueError("bad gain")
            return super().update(t_s, ref, meas)

    outcome = Master(Drift(), H, STOP, Fails(H, NominalPlant.canonical()), Arc(), start_time_s=T0).run()
    assert str(outcome.error) == ("the controller failed at t = 0.262 s: ValueError: bad gain; the results up to it "
                                  "are kept")
    assert outcome.error.last_time_s == pytest.approx(T0 + 6 * H)


def test_the_controller_period_accepts_rounding_but_not_more():
    assert controller_period_steps(3e-3 * (1 + 5e-10), 1e-3) == 3
    with pytest.raises(ConfigError, match="whole multiple"):
        controller_period_steps(3e-3 * (1 + 2e-9), 1e-3)


class FiniteOnlyArc(Arc):
    """An arc whose contour error refuses positions that are not finite (as a path built of segments may)."""

    def contour_error_m(self, x_m, y_m):
        if not (np.isfinite(x_m).all() and np.isfinite(y_m).all()):
            raise ValueError("the contour error of a position that is not finite")
        return super().contour_error_m(x_m, y_m)


def test_the_contour_error_of_a_row_with_one_nan_coordinate_is_nan_and_never_computed():
    """Row 11 has y = NaN and a finite x: its contour error is NaN, the trajectory is only asked for finite rows."""
    keep = Keep()
    master = Master(Drift(nan_at_step=11), H, STOP, Echo(PERIOD * H, NominalPlant.canonical()), FiniteOnlyArc(),
                    [Load()], [keep], start_time_s=T0, chunk_steps=5)
    outcome = master.run({"x0": 0.02})
    assert isinstance(outcome.error, NonFiniteOutput) and len(keep.col("time")) == 12
    contour = keep.col("contour_error")
    np.testing.assert_allclose(contour[:11], by_hand()["contour_error"][:11], rtol=1e-12, atol=1e-15)
    assert np.isfinite(keep.col("x")[11]) and np.isnan(contour[11])


def test_a_second_ctrl_c_while_the_first_unwinds_only_marks_the_run_interrupted():
    """Ctrl-C raises at once in the Python loop; the next one, while the rows are being kept, does not."""
    from cosim.master.algorithm import _Interrupts

    interrupts = _Interrupts()
    interrupts.immediate = True
    with pytest.raises(KeyboardInterrupt):
        interrupts._handle(2, None)
    assert not interrupts.immediate and not interrupts.pending
    interrupts._handle(2, None)  # no exception
    assert interrupts.pending


def test_ctrl_c_in_the_middle_of_a_chunk_stops_at_that_row_and_after_a_chunk_at_its_end():
    """In the Python loop the interrupted row (10, inside the chunk of rows 8-11) is the last kept, read but not
    stepped; a Ctrl-C in an observer lets the chunk in hand (rows 4-7) be recorded and stepped, then stops."""
    with ctrl_c_as_in_a_shell():
        plant, keep = Drift(), Keep()
        outcome = Master(plant, H, STOP, InterruptsAfter(H, NominalPlant.canonical(), T0 + 9.5 * H), Arc(), [Load()],
                         [keep], start_time_s=T0, chunk_steps=4).run()
        assert str(outcome.error).startswith(f"interrupted (Ctrl-C) at t = {T0 + 10 * H:.9g} s")
        assert len(keep.col("time")) == 11 and outcome.steps == 10 and len(plant.steps) == 10
        assert outcome.last_time_s == pytest.approx(T0 + 10 * H, rel=1e-12, abs=0)
        plant, later = Drift(), InterruptsInSecondChunk()
        outcome = Master(plant, H, STOP, Echo(H, NominalPlant.canonical()), Arc(), [Load()], [later],
                         start_time_s=T0, chunk_steps=4).run()
        assert len(later.col("time")) == 8 and outcome.steps == 7 and len(plant.steps) == 8
        assert outcome.last_time_s == pytest.approx(T0 + 7 * H, rel=1e-12, abs=0)


def test_changes_at_consecutive_steps_are_each_applied_before_their_own_step():
    """Changes at rows 7 and 8 split the chunks there: the gain of each step as changed, x by hand."""
    plant, keep = Drift(), Keep()
    changes = ParameterChanges([ValueChange(T0 + 7 * H, "gain", 0.5), ValueChange(T0 + 8 * H, "gain", 3.0)])
    outcome = Master(plant, H, STOP, observers=[keep], manipulators=[changes], start_time_s=T0,
                     initial_inputs={"u_x": 1.0}).run()
    assert outcome.error is None and plant.changes == [(7, "gain", 0.5), (8, "gain", 3.0)]
    gains = np.where(np.arange(23) < 7, 1.0, np.where(np.arange(23) < 8, 0.5, 3.0))
    np.testing.assert_allclose(keep.col("x"), np.concatenate([[0.0], np.cumsum(H * gains)]), rtol=1e-12, atol=0)


def test_a_manipulator_that_fails_before_a_chunk_keeps_exactly_the_chunks_before():
    class FailsLater(Load):
        def fill(self, t_s, columns):
            if t_s[0] > T0 + 6 * H:
                raise ConfigError("the input table ends before t = 0.264 s")
            super().fill(t_s, columns)

    plant, keep = Drift(), Keep()
    outcome = Master(plant, H, STOP, Echo(H, NominalPlant.canonical()), Arc(), [FailsLater()], [keep],
                     start_time_s=T0, chunk_steps=4).run()
    assert str(outcome.error) == "the input table ends before t = 0.264 s"
    assert len(keep.col("time")) == 8 and outcome.steps == 7 and len(plant.steps) == 8  # chunks 0-3 and 4-7
    np.testing.assert_array_equal(keep.col("time"), T0 + np.arange(8) * H)


def test_a_failure_after_a_nan_in_the_same_chunk_keeps_the_rows_up_to_the_nan():
    master, plant, keep, outcome = closed_loop(Drift(nan_at_step=11, fail_at_step=14), chunk_steps=4096)
    assert isinstance(outcome.error, NonFiniteOutput) and "(step 11)" in str(outcome.error)
    assert len(keep.col("time")) == 12 and outcome.steps == 11
    assert np.isnan(keep.col("y")[11]) and np.isfinite(keep.col("y")[:11]).all()


def test_a_full_disk_reports_the_last_time_whose_rows_were_handed_over():
    import errno

    from cosim.errors import OutputError

    class Full(Keep):
        def chunk(self, rows):
            if len(self.parts) == 2:
                raise OSError(errno.ENOSPC, "No space left on device", "timeseries.csv")
            super().chunk(rows)

    outcome = Master(Drift(), H, STOP, Echo(H, NominalPlant.canonical()), Arc(), observers=[Full()],
                     start_time_s=T0, chunk_steps=5).run()
    assert isinstance(outcome.error, OutputError)
    assert outcome.error.last_time_s == pytest.approx(T0 + 9 * H, rel=1e-12, abs=0)  # rows 0-9 were handed over




@pytest.mark.parametrize("when", ["start", "close"])
def test_ctrl_c_while_the_plant_starts_or_closes_ends_the_run_interrupted_with_its_rows(when):
    """Before the first chunk (the FMU instantiating) and after the last (the FMU freed) Ctrl-C only marks the run
    interrupted: the first chunk (rows 0-3) is stepped and kept, or every row is."""

    class Interrupting(Drift):
        def start(self, start_time_s, stop_time_s, parameters):
            super().start(start_time_s, stop_time_s, parameters)
            if when == "start":
                sigint_to_self()

        def close(self):
            super().close()
            if when == "close":
                sigint_to_self()

    with ctrl_c_as_in_a_shell():
        keep = Keep()
        outcome = Master(Interrupting(), H, STOP, Echo(H, NominalPlant.canonical()), Arc(), [Load()], [keep],
                         start_time_s=T0, chunk_steps=4).run()
    rows = 4 if when == "start" else 24
    t_s = T0 + (rows - 1) * H
    assert str(outcome.error).startswith(f"interrupted (Ctrl-C) at t = {t_s:.9g} s")
    assert outcome.error.last_time_s == pytest.approx(t_s, rel=1e-12, abs=0) and outcome.error.exit_code == 130
    assert len(keep.col("time")) == rows and outcome.steps == rows - 1


def test_a_process_that_ignores_ctrl_c_keeps_ignoring_it_and_a_thread_runs_without_a_handler():
    import threading

    class Watching(Drift):
        def do_step(self, t_s, step_s):
            self.handlers = getattr(self, "handlers", set()) | {signal.getsignal(signal.SIGINT)}
            super().do_step(t_s, step_s)

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        plant = Watching()
        assert Master(plant, H, STOP, Echo(H, NominalPlant.canonical()), Arc(), start_time_s=T0).run().error is None
        assert plant.handlers == {signal.SIG_IGN}
    finally:
        signal.signal(signal.SIGINT, previous)
    plant, outcomes = Watching(), []
    worker = threading.Thread(target=lambda: outcomes.append(
        Master(plant, H, STOP, Echo(H, NominalPlant.canonical()), Arc(), start_time_s=T0).run()))
    worker.start()
    worker.join()
    assert outcomes[0].error is None and outcomes[0].steps == 23
    assert plant.handlers == {signal.getsignal(signal.SIGINT)}  # the main thread's, untouched


def test_the_record_comes_in_chunks_of_chunk_steps_rows_4096_unless_given():
    import time

    def chunks(**kw):
        keep = Keep()
        before = time.perf_counter()
        outcome = Master(Drift(), H, 5000 * H, observers=[keep], **kw).run()
        assert 0.0 <= outcome.wall_time_s <= time.perf_counter() - before
        return [len(part) for part in keep.parts]

    assert chunks() == [4096, 5001 - 4096]
    assert chunks(chunk_steps=1000) == [1000] * 5 + [1]
    assert set(chunks(chunk_steps=1)) == {1} and set(chunks(chunk_steps=0)) == {1}


def test_the_edges_of_steps_in_and_block_rows_and_the_loop_before_a_run():
    # below 1 s the tolerance is 1e-9 s: 1.5e-9 s over a whole number of steps is refused, 0.5e-9 s accepted
    assert steps_in(1.0 + 0.5e-9, 0.5) == 2
    with pytest.raises(ConfigError, match="not a whole number"):
        steps_in(1.0 + 1.5e-9, 0.5)
    with pytest.raises(ConfigError) as info:
        steps_in(0.009, 0.002)
    assert str(info.value) == ("the stop time 0.009 s is not a whole number of 0.002 s steps (4.5 steps); choose "
                               "e.g. 0.008 s")
    # a block of one column (the time alone) holds BLOCK_BYTES / 8 rows, as does a block of none
    assert block_rows(10 ** 9, 1) == BLOCK_BYTES // 8 and block_rows(10 ** 9, 0) == BLOCK_BYTES // 8
    assert block_rows(10 ** 9, 3) == BLOCK_BYTES // 24
    assert Master(Drift(), H, STOP, start_time_s=T0).loop == "python"  # until a run says otherwise


@pytest.mark.parametrize("interruptible", [True, False])
def test_ctrl_c_during_a_compiled_chunk_stops_at_once_only_where_the_loop_can_be_interrupted(interruptible):
    """A native loop stepping in process cannot be interrupted: the chunk (rows 4-7) is finished, then the run
    stops. A loop that waits for a child (an isolated plant) can: the run stops at the row it was in (6)."""

    class Loop:
        def __init__(self, plant, layout):
            self.plant, self.layout, self.row = plant, layout, -1
            self.interruptible = interruptible

        def run(self, n0, rows, reference):
            for i in range(rows):
                self.row = i
                self.plant.read_outputs(i)
                if n0 + i == 6:
                    sigint_to_self()
                if n0 + i < self.layout.last_step:
                    self.plant.write_inputs(i)
                    self.plant.do_step(self.layout.start_time_s + (n0 + i) * self.layout.step_s, self.layout.step_s)
            self.row = rows

    class Native(Drift):
        def compiled_loop(self, layout, controller_form, progress=None):
            return Loop(self, layout)

    with ctrl_c_as_in_a_shell():
        plant, keep = Native(), Keep()
        master = Master(plant, H, STOP, observers=[keep], start_time_s=T0, chunk_steps=4,
                        initial_inputs={"u_x": 1.0})
        outcome = master.run()
    assert master.loop == "compiled" and str(outcome.error).startswith("interrupted (Ctrl-C)")
    rows = 7 if interruptible else 8
    assert len(keep.col("time")) == rows and len(plant.steps) == rows - 1 + (not interruptible)
    assert outcome.last_time_s == pytest.approx(T0 + (rows - 1) * H, rel=1e-12, abs=0)

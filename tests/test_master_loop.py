"""The master against small fake plants: timing, recording, controller rate, manipulators, failures."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from cosim.errors import ConfigError, FmuDiscard, NonFiniteOutput, SimulationError
from cosim.master.manipulators import ParameterChanges, StepSchedule, ValueChange
from cosim.master.algorithm import Master, steps_in
from cosim.control.nominal import NominalPlant
from cosim.results.recorders import CsvRecorder
from fakes import DoubleIntegratorPlant, Keep, PdController, PointTrajectory


def test_open_loop_constant_input_matches_closed_form():
    plant = DoubleIntegratorPlant(b=2.0, g=1.0)
    keep = Keep()
    master = Master(plant, 1e-3, 0.5, manipulators=[StepSchedule("u_x", [], [], initial=3.0),
                                                    StepSchedule("d_y", [], [], initial=-1.0)],
                    observers=[keep], chunk_steps=64)
    outcome = master.run()
    assert outcome.completed and outcome.steps == 500
    t = keep.col("time")
    assert len(t) == 501
    np.testing.assert_array_equal(t, np.arange(501) * 1e-3)  # t0 + n*h, not accumulated
    np.testing.assert_allclose(keep.col("x"), 0.5 * 2.0 * 3.0 * t ** 2, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(keep.col("y"), 0.5 * -1.0 * t ** 2, rtol=1e-12, atol=1e-15)
    assert plant.closed == 1


def test_results_do_not_depend_on_the_chunk_size():
    def run(chunk):
        keep = Keep()
        Master(DoubleIntegratorPlant(), 1e-3, 0.3, controller=PdController(1e-3, NominalPlant.canonical()),
               trajectory=PointTrajectory(), observers=[keep], chunk_steps=chunk).run()
        return keep.rows

    np.testing.assert_array_equal(run(7), run(4096))


def test_closed_loop_pd_settles_on_the_point_and_records_signals():
    keep = Keep()
    ctrl = PdController(1e-3, NominalPlant.canonical())
    outcome = Master(DoubleIntegratorPlant(), 1e-3, 2.0, controller=ctrl, trajectory=PointTrajectory(),
                     observers=[keep]).run()
    assert outcome.completed
    assert keep.col("x")[-1] == pytest.approx(0.01, abs=1e-7)
    assert keep.col("y")[-1] == pytest.approx(-0.02, abs=1e-7)
    # the recorded controller signal is the error the controller saw
    np.testing.assert_allclose(keep.col("e_x"), keep.col("x_ref") - keep.col("x"), atol=1e-15)
    np.testing.assert_allclose(keep.col("tracking_error"),
                               np.hypot(keep.col("e_x"), keep.col("e_y")), atol=1e-15)
    # the command recorded in row n is the one applied over [t_n, t_n + h)
    np.testing.assert_allclose(keep.col("u_x"), 400 * keep.col("e_x") - 40 * np.r_[0, np.diff(keep.col("x"))] / 1e-3,
                               atol=1e-9)


def test_controller_at_a_multiple_of_the_step_holds_its_command():
    keep = Keep()
    ctrl = PdController(3e-3, NominalPlant.canonical())
    Master(DoubleIntegratorPlant(), 1e-3, 0.03, controller=ctrl, trajectory=PointTrajectory(),
           observers=[keep]).run()
    u = keep.col("u_x")
    assert ctrl.calls == 11  # steps 0, 3, ..., 30
    assert np.all(u[0:3] == u[0]) and np.all(u[3:6] == u[3]) and u[3] != u[0]


def test_controller_sample_time_must_be_a_multiple_of_the_step():
    with pytest.raises(ConfigError, match="whole multiple"):
        Master(DoubleIntegratorPlant(), 1e-3, 1.0, controller=PdController(1.5e-3, NominalPlant.canonical()),
               trajectory=PointTrajectory())


def test_stop_time_must_be_a_whole_number_of_steps():
    assert steps_in(3.0, 1e-3) == 3000
    with pytest.raises(ConfigError, match="not a whole number"):
        steps_in(1.0005, 1e-3 * 0.7)
    with pytest.raises(ConfigError, match="positive"):
        steps_in(1.0, 0.0)
    with pytest.raises(ConfigError):
        Master(DoubleIntegratorPlant(), 1e-3, 0.0105)


def test_parameter_change_is_applied_at_its_step():
    plant = DoubleIntegratorPlant(b=1.0)
    keep = Keep()
    Master(plant, 1e-3, 0.2, manipulators=[StepSchedule("u_x", [], [], initial=1.0),
                                           ParameterChanges([ValueChange(0.1, "b", 3.0)])],
           observers=[keep], chunk_steps=1000).run()
    assert plant.changes == [(pytest.approx(0.1), "b", 3.0)]
    v = keep.col("v_x")
    np.testing.assert_allclose(v[100], 0.1, rtol=1e-12)
    np.testing.assert_allclose(v[200], 0.1 + 3.0 * 0.1, rtol=1e-12)


def test_step_schedule_switches_at_its_times():
    keep = Keep()
    Master(DoubleIntegratorPlant(), 1e-3, 0.01, manipulators=[StepSchedule("d_x", [0.004, 0.007], [2.0, -1.0])],
           observers=[keep]).run()
    np.testing.assert_array_equal(keep.col("d_x"), [0, 0, 0, 0, 2, 2, 2, -1, -1, -1, -1])


def test_nan_output_stops_the_run_naming_variable_and_time(tmp_path):
    keep = Keep()
    recorder = CsvRecorder(tmp_path / "ts.csv")
    outcome = Master(DoubleIntegratorPlant(nan_at_step=123), 1e-3, 1.0,
                     controller=PdController(1e-3, NominalPlant.canonical()), trajectory=PointTrajectory(),
                     observers=[keep, recorder], chunk_steps=50).run()
    assert isinstance(outcome.error, NonFiniteOutput)
    message = str(outcome.error)
    assert "'y'" in message and "t = 0.123 s" in message
    assert outcome.error.last_time_s == pytest.approx(0.123)
    # everything up to and including the NaN row is kept, nothing after it
    assert len(keep.rows) == 124
    with open(tmp_path / "ts.csv") as fh:
        rows = list(csv.reader(fh))
    assert rows[0][0] == "time" and len(rows) == 1 + 124
    assert float(rows[-1][0]) == pytest.approx(0.123)
    assert np.isfinite(keep.col("x")).all()


def test_discard_stops_at_the_last_successful_time_and_keeps_results():
    keep = Keep()
    outcome = Master(DoubleIntegratorPlant(discard_at_s=0.25), 1e-3, 1.0,
                     manipulators=[StepSchedule("u_x", [], [], initial=1.0)], observers=[keep],
                     chunk_steps=64).run()
    assert isinstance(outcome.error, FmuDiscard)
    assert outcome.last_time_s == pytest.approx(0.25)
    assert keep.col("time")[-1] == pytest.approx(0.25)
    np.testing.assert_allclose(keep.col("x")[-1], 0.5 * 2.0 * 0.25 ** 2, rtol=1e-12)
    assert keep.outcome is outcome


def test_a_controller_that_raises_is_reported_with_the_time():
    class Broken(PdController):
        def update(self, t_s, ref, meas):
            if t_s > 0.05:
                raise ZeroDivisionError("oops")
            return super().update(t_s, ref, meas)

    keep = Keep()
    outcome = Master(DoubleIntegratorPlant(), 1e-3, 1.0, controller=Broken(1e-3, NominalPlant.canonical()),
                     trajectory=PointTrajectory(), observers=[keep]).run()
    assert isinstance(outcome.error, SimulationError)
    assert "ZeroDivisionError" in str(outcome.error) and "t = 0.051 s" in str(outcome.error)
    assert len(keep.rows) == 52


def test_manipulator_on_a_missing_input_is_refused():
    with pytest.raises(ConfigError, match="not a plant input"):
        Master(DoubleIntegratorPlant(), 1e-3, 1.0, manipulators=[StepSchedule("torque", [], [])])


def test_a_controller_returning_the_wrong_count_is_named():
    class Short(PdController):
        def update(self, t_s, ref, meas):
            return super().update(t_s, ref, meas)[:3]

    keep = Keep()
    outcome = Master(DoubleIntegratorPlant(), 1e-3, 0.1, controller=Short(1e-3, NominalPlant.canonical()),
                     trajectory=PointTrajectory(), observers=[keep]).run()
    assert isinstance(outcome.error, ConfigError)
    assert "wrong number of values" in str(outcome.error) and "4 in all" in str(outcome.error)

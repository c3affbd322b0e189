"""Small plants, controllers and trajectories for testing the master without a compiler."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from cosim.control.controller import Controller, Measurement, Reference
from cosim.errors import FmuDiscard
from cosim.plant import Plant
from cosim.results.observer import Observer
from cosim.trajectories.base import ReferenceSamples, Trajectory


class DoubleIntegratorPlant(Plant):
    """Two axes x'' = b·u + g·d, integrated exactly over each step (zero-order hold).

    Outputs ``x, y, v_x, v_y``; inputs ``d_x, d_y, u_x, u_y``. Optional faults: a NaN output from
    step ``nan_at_step`` on, fmi2Discard-like refusal of the step starting at ``discard_at_s``.
    """

    input_names = ("d_x", "d_y", "u_x", "u_y")
    output_names = ("x", "y", "v_x", "v_y")

    def __init__(self, b: float = 2.0, g: float = 1.0, nan_at_step: int | None = None,
                 discard_at_s: float | None = None) -> None:
        self.b, self.g = b, g
        self.nan_at_step = nan_at_step
        self.discard_at_s = discard_at_s
        self.changes: list[tuple[float, str, Any]] = []
        self.closed = 0

    def start(self, start_time_s: float, stop_time_s: float | None, parameters: Mapping[str, Any]) -> None:
        self.state = np.array([float(parameters.get("x0", 0.0)), float(parameters.get("y0", 0.0)), 0.0, 0.0])
        self.b = float(parameters.get("b", self.b))
        self.t = start_time_s
        self.steps = 0

    def bind(self, block: np.ndarray, input_column: int, output_column: int) -> None:
        self.block, self.ic, self.oc = block, input_column, output_column

    def write_inputs(self, row: int) -> None:
        self.inputs = self.block[row, self.ic:self.ic + 4].copy()

    def read_outputs(self, row: int) -> None:
        out = self.state.copy()
        if self.nan_at_step is not None and self.steps >= self.nan_at_step:
            out[1] = math.nan
        self.block[row, self.oc:self.oc + 4] = out

    def do_step(self, t_s: float, step_s: float) -> None:
        if self.discard_at_s is not None and t_s >= self.discard_at_s - 1e-12:
            raise FmuDiscard(f"fake plant refused the step at t = {t_s}", t_s)
        d_x, d_y, u_x, u_y = self.inputs
        for k, acc in ((0, self.b * u_x + self.g * d_x), (1, self.b * u_y + self.g * d_y)):
            p, v = self.state[k], self.state[k + 2]
            self.state[k] = p + v * step_s + 0.5 * acc * step_s ** 2
            self.state[k + 2] = v + acc * step_s
        self.t = t_s + step_s
        self.steps += 1

    def set_value(self, name: str, value: Any) -> None:
        self.changes.append((self.t, name, value))
        if name == "b":
            self.b = float(value)

    def close(self) -> None:
        self.closed += 1


class PointTrajectory(Trajectory):
    """Hold a point; contour error is the distance to it."""

    name = "point"

    def __init__(self, x_m: float = 0.01, y_m: float = -0.02, end_s: float = 1.0) -> None:
        self.x_m, self.y_m, self.end_s = x_m, y_m, end_s

    @property
    def start_point_m(self):
        return (0.0, 0.0)

    @property
    def motion_start_s(self) -> float:
        return 0.0

    @property
    def motion_end_s(self) -> float:
        return self.end_s

    def sample(self, t_s: np.ndarray) -> ReferenceSamples:
        n = len(t_s)
        z = np.zeros(n)
        return ReferenceSamples(x=np.full(n, self.x_m), y=np.full(n, self.y_m), vx=z, vy=z, ax=z, ay=z,
                                tx=np.ones(n), ty=z.copy())

    def contour_error_m(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        return np.hypot(x_m - self.x_m, y_m - self.y_m)


class PdController(Controller):
    """u = kp·e − kd·(measured velocity by differences); records the error."""

    signal_names = ("e_x", "e_y")

    def __init__(self, sample_time_s: float, nominal, kp: float = 400.0, kd: float = 40.0) -> None:
        super().__init__(sample_time_s, nominal)
        self.kp, self.kd = kp, kd
        self.reset()

    def reset(self) -> None:
        self.last = None
        self.calls = 0

    def update(self, t_s: float, ref: Reference, meas: Measurement) -> tuple[float, ...]:
        self.calls += 1
        e_x, e_y = ref.x - meas.x, ref.y - meas.y
        if self.last is None:
            v_x = v_y = 0.0
        else:
            v_x = (meas.x - self.last[0]) / self.sample_time_s
            v_y = (meas.y - self.last[1]) / self.sample_time_s
        self.last = (meas.x, meas.y)
        return (self.kp * e_x - self.kd * v_x, self.kp * e_y - self.kd * v_y, e_x, e_y)


class Keep(Observer):
    """An observer that keeps a copy of every chunk and the outcome."""

    def start(self, columns, total_steps):
        self.columns, self.parts, self.total = list(columns), [], total_steps

    def chunk(self, rows):
        self.parts.append(rows.copy())

    def finish(self, outcome):
        self.outcome = outcome

    @property
    def rows(self) -> np.ndarray:
        """Every row kept, in order."""
        return np.vstack(self.parts) if self.parts else np.zeros((0, len(self.columns)))

    def col(self, name: str) -> np.ndarray:
        return self.rows[:, self.columns.index(name)]

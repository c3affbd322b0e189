"""The fixed-step master algorithm: plant, controller, manipulators and observers stepped together.

Each communication step ``n`` (time ``t = t0 + n·h``, never accumulated) the master reads the
plant's outputs, lets the controller compute the commands from the outputs and the reference
(every ``controller_period_steps`` steps; the command is held in between), sends the inputs,
and calls ``do_step(t, h)``. Everything is recorded into a preallocated block of
``chunk_steps`` rows that is handed to the observers (recording, metrics, progress) when full,
so memory does not grow with the length of the run.
"""

from __future__ import annotations

import dataclasses
import math
import re
import signal
import struct
import threading
import time
from typing import Any, Sequence

import numpy as np

from cosim.control.controller import Controller, Measurement, Reference
from cosim.results.observer import Observer, RunOutcome
from cosim.errors import ConfigError, ControllerError, CosimError, NonFiniteOutput, OutputError, SimulationError
from cosim.master.manipulators import Manipulator, ValueChange
from cosim.plant import LoopLayout, Plant
from cosim.trajectories.base import Trajectory


@dataclasses.dataclass(frozen=True)
class SignalMap:
    """Which plant variables carry the controller's signals.

    Attributes
    ----------
    commands : tuple of str
        Plant inputs receiving ``u_x, u_y`` [V].
    measurements : tuple of str
        Plant outputs read as the measured table position ``x, y`` [m].
    motor_angles : tuple of str
        Plant outputs read as the motor angles ``theta_x, theta_y`` [rad] where the plant has them
        (dual feedback); otherwise the controller sees ``nan``.
    """

    commands: tuple[str, str] = ("u_x", "u_y")
    measurements: tuple[str, str] = ("x", "y")
    motor_angles: tuple[str, str] = ("theta_x", "theta_y")


def steps_in(duration_s: float, step_s: float, what: str = "stop time") -> int:
    """Number of steps of ``step_s`` in ``duration_s``; :class:`ConfigError` unless it is a whole number."""
    if not (math.isfinite(step_s) and step_s > 0.0):
        raise ConfigError(f"the communication step must be a positive number of seconds, got {step_s!r}")
    if not (math.isfinite(duration_s) and duration_s >= 0.0):
        raise ConfigError(f"the {what} must be a finite time after the start, got {duration_s!r} s")
    n = round(duration_s / step_s)
    if abs(n * step_s - duration_s) > 1e-9 * max(1.0, abs(duration_s)):
        raise ConfigError(f"the {what} {duration_s!r} s is not a whole number of {step_s!r} s steps "
                          f"({duration_s / step_s:.6g} steps); choose e.g. {n * step_s:.9g} s")
    return int(n)


#: The most memory the record block of a run takes [bytes]; a plant with very many outputs gets fewer rows.
BLOCK_BYTES = 32 * 2 ** 20


def block_rows(chunk_steps: int, columns: int) -> int:
    """Rows of the record block: ``chunk_steps``, fewer where ``columns`` of float64 would exceed
    :data:`BLOCK_BYTES` (at least one row)."""
    return max(1, min(int(chunk_steps), BLOCK_BYTES // (8 * max(1, columns))))


def controller_period_steps(sample_time_s: float, step_s: float) -> int:
    """Communication steps per controller sample; :class:`ConfigError` unless ``sample_time_s`` is a whole
    multiple (at least 1) of ``step_s``."""
    ratio = sample_time_s / step_s
    steps = round(ratio) if math.isfinite(ratio) else 0
    if steps < 1 or abs(ratio - steps) > 1e-9 * ratio:
        raise ConfigError(f"the controller's sample time (--controller-sample-time) {sample_time_s!r} s must be a "
                          f"whole multiple of the communication step (--step) {step_s!r} s, e.g. "
                          f"{max(1, steps) * step_s:.9g} s")
    return steps


class Master:
    """Fixed-step co-simulation of one plant with an optional controller.

    Parameters
    ----------
    plant : Plant
        The plant role (an FMU instance, or any :class:`Plant`).
    step_s : float
        Communication step h [s].
    stop_time_s : float
        End of the run [s]; ``stop_time_s - start_time_s`` must be a whole number of steps.
    controller : Controller or None
        ``None`` runs open loop: inputs at their start values or from manipulators.
    trajectory : Trajectory or None
        The reference; required with a controller.
    manipulators : sequence of Manipulator
    observers : sequence of Observer
    signals : SignalMap
    start_time_s : float
    chunk_steps : int
        Rows of the record block (fewer for a plant whose outputs would make it larger than
        :data:`BLOCK_BYTES`).
    initial_inputs : dict
        Values of the plant inputs before any manipulator fills them (e.g. their start values).
    """

    def __init__(self, plant: Plant, step_s: float, stop_time_s: float, controller: Controller | None = None,
                 trajectory: Trajectory | None = None, manipulators: Sequence[Manipulator] = (),
                 observers: Sequence[Observer] = (), signals: SignalMap = SignalMap(),
                 start_time_s: float = 0.0, chunk_steps: int = 4096,
                 initial_inputs: dict[str, float] | None = None) -> None:
        self.plant = plant
        self.step_s = float(step_s)
        self.start_time_s = float(start_time_s)
        self.total_steps = steps_in(float(stop_time_s) - self.start_time_s, self.step_s)
        self.controller = controller
        self.trajectory = trajectory
        self.manipulators = list(manipulators)
        self.observers = list(observers)
        self.signals = signals
        self.chunk_steps = max(1, int(chunk_steps))
        self.initial_inputs = dict(initial_inputs or {})
        #: How the last run stepped: "compiled" (native loop) or "python".
        self.loop = "python"
        if controller is not None:
            if trajectory is None:
                raise ConfigError("a closed-loop run needs a trajectory")
            self.controller_period_steps = controller_period_steps(controller.sample_time_s, self.step_s)
        self._layout()

    # -- the record block ----------------------------------------------------------------------
    def _layout(self) -> None:
        plant = self.plant
        inputs, outputs = list(plant.input_names), list(plant.output_names)
        closed = self.controller is not None
        if closed:
            for name in self.signals.commands:
                if name not in inputs:
                    raise ConfigError(f"the plant has no input {name!r} for the controller's command; "
                                      f"its inputs are {inputs}")
            for name in self.signals.measurements:
                if name not in outputs:
                    raise ConfigError(f"the plant has no output {name!r} for the measured position; "
                                      f"its outputs are {outputs}")
            # commands last among the inputs, so commands and controller signals are adjacent
            others = [n for n in inputs if n not in self.signals.commands]
            if inputs != others + list(self.signals.commands):
                raise ConfigError("the plant's inputs must list the commands last "
                                  f"(got {inputs}, commands {list(self.signals.commands)})")
        for m in self.manipulators:
            for name in m.signals:
                if name not in inputs:
                    raise ConfigError(f"{type(m).__name__} drives {name!r}, which is not a plant input; "
                                      f"the plant's inputs are {inputs}")
                if closed and name in self.signals.commands:
                    raise ConfigError(f"{type(m).__name__} drives {name!r}, which the controller writes")
        columns = ["time"]
        if self.trajectory is not None:
            columns += ["x_ref", "y_ref"]
        self.input_column = len(columns)
        columns += inputs
        self.signal_column = len(columns)
        signal_names = list(self.controller.signal_names) if closed else []
        columns += signal_names
        self.output_column = len(columns)
        columns += outputs
        if self.trajectory is not None:
            self.derived_column = len(columns)
            columns += ["tracking_error", "contour_error", "contour_error_estimate", "error_x", "error_y"]
        seen: set[str] = set()
        duplicates = {c for c in columns if c in seen or seen.add(c)}  # one pass: FMUs may have 10^5 variables
        if duplicates:
            raise ConfigError(f"signal names {sorted(duplicates)} appear twice (a controller signal named like a "
                              "plant variable?); rename the controller's signal_names")
        self.columns = tuple(columns)
        self.command_column = self.input_column + len(inputs) - (2 if closed else 0)

    # -- the loop ------------------------------------------------------------------------------
    def run(self, parameters: dict[str, Any] | None = None) -> RunOutcome:
        """Start the plant with ``parameters``, step to the stop time, and close everything.

        Failures of the plant or the controller end the run early; the rows computed before are
        handed to the observers and the error is returned in :attr:`RunOutcome.error` (it is
        not raised). Configuration errors found before the first step are raised.
        """
        plant, h, t0 = self.plant, self.step_s, self.start_time_s
        nc = len(self.columns)
        chunk = block_rows(self.chunk_steps, nc)
        block = np.zeros((chunk, nc))
        flat = memoryview(block).cast("B").cast("d")
        events = sorted((ev for m in self.manipulators for ev in m.events()), key=lambda e: e.time_s)
        event_steps = [(self._event_step(ev), ev) for ev in events]
        t_start = time.perf_counter()
        n_done, last_t, error, rows = 0, t0, None, 0
        with _Interrupts() as interrupts:
            for obs in self.observers:
                obs.start(self.columns, self.total_steps)
            try:
                plant.start(t0, t0 + self.total_steps * h, parameters or {})
                plant.bind(block, self.input_column, self.output_column)
                if self.controller is not None:
                    _reset(self.controller)
                compiled = self._compiled_loop()
                self.loop = "python" if compiled is None else "compiled"
                state = _LoopState(self.controller)
                n = 0
                while n <= self.total_steps:
                    while event_steps and event_steps[0][0] <= n:
                        _, ev = event_steps.pop(0)
                        plant.set_value(ev.name, ev.value)
                    stop = min(self.total_steps + 1, n + chunk)
                    if event_steps:
                        stop = min(stop, max(event_steps[0][0], n + 1))
                    rows = stop - n
                    self._rows_reached = -1
                    try:
                        self._prepare_chunk(block, n, rows, lists=compiled is None)
                        if compiled is None:
                            interrupts.immediate = True  # Python stepping: Ctrl-C stops at the current step
                            self._step_chunk(block, flat, n, rows, state)
                        else:  # native code in process cannot be interrupted; a wait for a child can
                            interrupts.immediate = compiled.interruptible
                            self._step_compiled(compiled, n, rows)
                    except (Exception, KeyboardInterrupt, SystemExit) as exc:  # plant, controller (user code), Ctrl-C
                        raise _ChunkFailed(self._rows_reached + 1, exc) from exc
                    finally:
                        interrupts.immediate = False
                    bad_row = self._first_nonfinite_row(block, rows)
                    if bad_row is not None:
                        raise _ChunkFailed(bad_row + 1, None)
                    self._finish_chunk(block, rows)
                    last_t = t0 + (n + rows - 1) * h
                    n_done = min(n + rows - 1, self.total_steps)
                    n = stop
                    if interrupts.pending:  # Ctrl-C during native code or the observers: stop after the chunk
                        error = self._interrupted(last_t)
                        break
            except _ChunkFailed as failed:
                rows = failed.rows
                bad_row = self._first_nonfinite_row(block, rows)
                if bad_row is not None:  # what follows a NaN output is its consequence: drop it
                    rows = bad_row + 1
                error = self._explain(block, n, rows, failed.cause)
                if rows:
                    self._finish_chunk(block, rows)
                    last_t = t0 + (n + rows - 1) * h
                    n_done = n + rows - 1
            except SimulationError as exc:  # from plant.start or the controller's reset(): nothing was stepped
                error = exc
            except OSError as exc:  # an observer could not write (disk full, file-size limit): the result is lost
                error = OutputError.from_os_error(exc)
                error.last_time_s = last_t
            finally:
                plant.close()
            if error is None and interrupts.pending:
                error = self._interrupted(last_t)
            outcome = RunOutcome(steps=n_done, last_time_s=last_t, error=error,
                                 wall_time_s=time.perf_counter() - t_start)
            for obs in self.observers:
                try:
                    obs.finish(outcome)
                except OSError as exc:  # the last buffered rows could not be written
                    if not isinstance(outcome.error, OutputError):
                        outcome.error = OutputError.from_os_error(exc)
        return outcome

    def _compiled_loop(self):
        """The plant's native stepper with the controller's compiled form, or ``None`` (Python loop)."""
        from cosim import native

        if not native.enabled():
            return None
        form = None
        if self.controller is not None:
            if not type(self.controller).__module__.startswith("cosim.controllers."):
                return None  # a user's controller: Python
            from cosim.controllers.compiled import compiled_form

            form = compiled_form(self.controller)
            if form is None:
                return None
        outputs = self.plant.output_names
        column = {name: self.output_column + k for k, name in enumerate(outputs)}
        mx, my = self.signals.measurements
        tx, ty = self.signals.motor_angles
        motor = (column[tx], column[ty]) if tx in column and ty in column else (-1, -1)
        layout = LoopLayout(
            input_column=self.input_column, output_column=self.output_column, command_column=self.command_column,
            x_column=column.get(mx, -1), y_column=column.get(my, -1), theta_x_column=motor[0],
            theta_y_column=motor[1], start_time_s=self.start_time_s, step_s=self.step_s,
            last_step=self.total_steps,
            controller_period_steps=getattr(self, "controller_period_steps", 1),
            n_values=0 if form is None else form.n_values)
        return self.plant.compiled_loop(layout, form)

    def _step_compiled(self, compiled, n0: int, rows: int) -> None:
        ref = self._ref
        reference = None if ref is None else (ref.x, ref.y, ref.vx, ref.vy, ref.ax, ref.ay, ref.tx, ref.ty)
        try:
            compiled.run(n0, rows, reference)
        finally:
            self._rows_reached = compiled.row

    def _interrupted(self, t: float) -> SimulationError:
        from cosim.master import termination

        error = SimulationError(f"interrupted ({termination.interruption()}) at t = {t:.9g} s; the results up to "
                                "it are kept", t)
        error.exit_code = termination.interrupted_exit_code()
        return error

    def _event_step(self, ev: ValueChange) -> int:
        return steps_in(ev.time_s - self.start_time_s, self.step_s, f"time of the change of {ev.name}")

    def _prepare_chunk(self, block: np.ndarray, n0: int, rows: int, lists: bool = True) -> None:
        """Fill what is known before stepping: time, reference, manipulated inputs."""
        t = self.start_time_s + np.arange(n0, n0 + rows) * self.step_s
        view = block[:rows]
        view[:] = 0.0
        view[:, 0] = t
        names = self.plant.input_names
        columns = {name: view[:, self.input_column + k] for k, name in enumerate(names)}
        for name, value in self.initial_inputs.items():
            if name in columns:
                columns[name][:] = value
        for m in self.manipulators:
            m.fill(t, columns)
        self._ref = None
        if self.trajectory is not None:
            ref = self.trajectory.sample(t)
            view[:, 1] = ref.x
            view[:, 2] = ref.y
            self._ref = ref
            if lists:  # the Python loop reads floats from lists, the fastest per element
                self._ref_lists = (ref.x.tolist(), ref.y.tolist(), ref.vx.tolist(), ref.vy.tolist(),
                                   ref.ax.tolist(), ref.ay.tolist(), ref.tx.tolist(), ref.ty.tolist())

    def _step_chunk(self, block: np.ndarray, flat: memoryview, n0: int, rows: int, state: "_LoopState") -> int:
        """Step ``rows`` rows; on failure :attr:`_rows_reached` is the row that failed."""
        try:
            if self.controller is None:
                return self._step_open_loop(n0, rows)
            return self._step_closed_loop(block, flat, n0, rows, state)
        except struct.error as exc:
            raise ConfigError(f"the controller returned the wrong number of values ({exc}); it must return u_x, "
                              f"u_y and one value per name in signal_names "
                              f"({2 + len(self.controller.signal_names)} in all)") from exc

    def _step_open_loop(self, n0: int, rows: int) -> int:
        plant = self.plant
        read, write, step = plant.read_outputs, plant.write_inputs, plant.do_step
        h, t0, last_n = self.step_s, self.start_time_s, self.total_steps
        i = 0
        try:
            for i in range(rows):
                read(i)
                n = n0 + i
                if n < last_n:
                    write(i)
                    step(t0 + n * h, h)
        finally:
            self._rows_reached = i
        return rows

    def _step_closed_loop(self, block: np.ndarray, flat: memoryview, n0: int, rows: int,
                          state: "_LoopState") -> int:
        plant = self.plant
        read, write, step = plant.read_outputs, plant.write_inputs, plant.do_step
        h, t0, nc, last_n = self.step_s, self.start_time_s, block.shape[1], self.total_steps
        update = self.controller.update
        ref, meas = state.ref, state.meas
        rx, ry, rvx, rvy, rax, ray, rtx, rty = self._ref_lists
        outputs = plant.output_names
        jx = self.output_column + outputs.index(self.signals.measurements[0])
        jy = self.output_column + outputs.index(self.signals.measurements[1])
        ju = self.command_column
        motor = [self.output_column + outputs.index(n) if n in outputs else -1 for n in self.signals.motor_angles]
        jtx, jty = motor if -1 not in motor else (-1, -1)
        period = self.controller_period_steps
        out = state.out
        pack = struct.Struct(f"={2 + len(self.controller.signal_names)}d").pack_into
        raw = flat.cast("B")
        i = 0
        try:
            for i in range(rows):
                n = n0 + i
                t = t0 + n * h
                read(i)
                b = i * nc
                if n % period == 0:
                    meas.x = flat[b + jx]
                    meas.y = flat[b + jy]
                    if jtx >= 0:
                        meas.theta_x = flat[b + jtx]
                        meas.theta_y = flat[b + jty]
                    ref.x = rx[i]
                    ref.y = ry[i]
                    ref.vx = rvx[i]
                    ref.vy = rvy[i]
                    ref.ax = rax[i]
                    ref.ay = ray[i]
                    ref.tx = rtx[i]
                    ref.ty = rty[i]
                    out = update(t, ref, meas)
                pack(raw, (b + ju) * 8, *out)  # struct.error if the controller returned the wrong count
                if n < last_n:
                    write(i)
                    step(t, h)
        finally:
            self._rows_reached = i
            state.out = out
        return rows

    def _first_nonfinite_row(self, block: np.ndarray, rows: int) -> int | None:
        outputs = block[:rows, self.output_column:self.output_column + len(self.plant.output_names)]
        finite = np.isfinite(outputs).all(axis=1)
        return None if finite.all() else int(np.argmin(finite))

    def _finish_chunk(self, block: np.ndarray, rows: int) -> None:
        """Compute the error columns and hand the rows to the observers."""
        view = block[:rows]
        if self.trajectory is not None and rows:
            from cosim.metrics import statistics as metrics

            d = self.derived_column
            x = view[:, self.output_column + self.plant.output_names.index(self.signals.measurements[0])]
            y = view[:, self.output_column + self.plant.output_names.index(self.signals.measurements[1])]
            ref = self._ref
            view[:, d] = metrics.tracking_error_m(view[:, 1], view[:, 2], x, y)
            finite = np.isfinite(x) & np.isfinite(y)
            contour = np.full(rows, np.nan)
            if finite.any():
                contour[finite] = self.trajectory.contour_error_m(x[finite], y[finite])
            view[:, d + 1] = contour
            view[:, d + 2] = metrics.contour_error_estimate_m(view[:, 1], view[:, 2], x, y,
                                                              ref.tx[:rows], ref.ty[:rows])
            view[:, d + 3] = view[:, 1] - x
            view[:, d + 4] = view[:, 2] - y
        for obs in self.observers:
            obs.chunk(view)

    def _explain(self, block: np.ndarray, n0: int, rows: int, cause: BaseException | None) -> CosimError:
        """The error to report: a non-finite output first, since it explains what followed.

        ``rows`` rows of the chunk starting at step ``n0`` are kept; the last of them failed.
        """
        outputs = block[:rows, self.output_column:self.output_column + len(self.plant.output_names)]
        bad = ~np.isfinite(outputs)
        if bad.any():
            row, col = np.argwhere(bad)[0]
            t = self.start_time_s + (n0 + row) * self.step_s
            name = self.plant.output_names[col]
            return NonFiniteOutput(f"the plant output {name!r} is {outputs[row, col]} at t = {t:.9g} s (step "
                                   f"{n0 + row}); the run stopped there and the results up to it are kept. "
                                   "Check the plant's parameters and inputs before that time.", t)
        step = n0 + max(rows - 1, 0)
        if isinstance(cause, SimulationError) and cause.args and not re.search(r"\(step \d+", str(cause)):
            first, sep, rest = str(cause).partition(". ")
            cause.args = (f"{first} (step {step} of {self.total_steps}){sep}{rest}", *cause.args[1:])
        if isinstance(cause, CosimError):
            return cause
        t = self.start_time_s + step * self.step_s
        if isinstance(cause, KeyboardInterrupt):
            return self._interrupted(t)
        if isinstance(cause, SystemExit):
            return ControllerError(f"the controller called sys.exit({cause.code!r}) at t = {t:.9g} s (step {step}); "
                                   "a controller must return its commands or raise an exception. The results up "
                                   "to it are kept", t)
        return ControllerError(f"the controller failed at t = {t:.9g} s: {type(cause).__name__}: {cause}; the "
                               "results up to it are kept", t)


def _reset(controller: Controller) -> None:
    """``controller.reset()``, its failure a :class:`ControllerError` (nothing was stepped yet)."""
    try:
        controller.reset()
    except CosimError:
        raise
    except (Exception, SystemExit) as exc:  # user code
        what = f"called sys.exit({exc.code!r})" if isinstance(exc, SystemExit) else f"raised {type(exc).__name__}: {exc}"
        raise ControllerError(f"the controller's reset() {what}; nothing was stepped") from exc


class _Interrupts:
    """SIGINT (Ctrl-C) during a run, from the main thread's view.

    While :attr:`immediate` is set (the Python stepping loop) it raises :class:`KeyboardInterrupt`
    at once, which stops the run at the current step; elsewhere (native stepping, observers,
    recorders) it only sets :attr:`pending`, and the master stops after the chunk in hand has
    been recorded, so no computed row is lost. Installed only where Python's own handler is
    (a process that ignores SIGINT keeps ignoring it).
    """

    def __init__(self) -> None:
        self.immediate = False
        self.pending = False
        self._previous = None

    def __enter__(self) -> "_Interrupts":
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def _handle(self, signum, frame) -> None:
        if self.immediate:
            self.immediate = False
            raise KeyboardInterrupt
        self.pending = True

    def __exit__(self, *exc_info) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


class _LoopState:
    """What persists between chunks: the reference and measurement objects and the held command."""

    def __init__(self, controller: Controller | None) -> None:
        self.ref = Reference()
        self.meas = Measurement()
        n = 2 + len(controller.signal_names) if controller is not None else 0
        self.out: tuple[float, ...] = (0.0,) * n


class _ChunkFailed(Exception):
    def __init__(self, rows: int, cause: BaseException) -> None:
        super().__init__(str(cause))
        self.rows = rows
        self.cause = cause

"""One run from a configuration: FMU, controller, trajectory, scenario -> a result directory.

This is what ``cosim run`` and ``cosim paper`` call; it wires the roles of the master together
and writes ``timeseries.csv``, ``summary.json`` and the plots (docs/reference.md).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import sys
import time
from pathlib import Path
from typing import Any

from cosim.version import __version__
from cosim.controllers.loading import controller_label, controller_parameters, make_controller
from cosim.errors import UNHEALTHY_STATUSES, ConfigError, CosimError, FmuCrash, OutputError, UnhealthyRun
from cosim.fmi import FmuArchive, FmuSlave
from cosim.master.manipulators import InputTable, Manipulator
from cosim.master.algorithm import Master, RunOutcome, SignalMap, controller_period_steps, steps_in
from cosim.control.nominal import NominalPlant
from cosim.bundled_files import bundled_fmu
from cosim.results.recorders import (CountingRecorder, CsvRecorder, ErrorObserver, HealthObserver, MemoryRecorder,
                                     NpyRecorder, ProgressBar, ToolPointErrorObserver, path_size_m)
from cosim.results.files import write_json_atomic
from cosim.results.folder import ResultFolder
from cosim.master import native_exit
from cosim.master.scenarios import get_scenario

log = logging.getLogger("cosim.run")

DEFAULT_CONTROLLER = "ccc_dob"

#: The most communication steps a run takes without an explicit ``--max-steps`` (10^8 steps: a day of
#: simulated time at 1 ms, about 30 GB of timeseries.csv).
MAX_STEPS = 100_000_000


@dataclasses.dataclass
class RunConfig:
    """Everything one run needs; the fields mirror the options of ``cosim run``.

    Attributes
    ----------
    fmu : Path
        The plant FMU (default: the bundled XY table, :func:`cosim.plants.bundled.bundled_fmu`).
    plant : Path or None
        A plant description file (:mod:`cosim.plants.plantfile`); it replaces ``fmu`` and names the
        FMUs, the signal map and the controller's nominal model.
    controller : str or type
        Preset name, path to a ``.py`` file, ``"none"`` for open loop, or a
        :class:`~cosim.control.controller.Controller` subclass.
    trajectory : str or Trajectory
        Trajectory spec (see :func:`cosim.trajectories.from_spec`) or a trajectory object.
    scenario : str
        ``nominal``, ``dc_disturbance`` or ``model_error``.
    step_s : float
        Communication step [s].
    stop_time_s : float or None
        End of the run [s]; ``None``: end of one pass of the trajectory (closed loop) or the
        FMU's default experiment (open loop).
    params : dict
        Plant parameters and start values (override the scenario's).
    controller_params : dict
        Keyword parameters of the controller.
    nominal : dict
        Overrides of the controller's nominal model (the canonical values of docs/reference.md by default).
    identified : Path or None
        An ``identified.toml`` of ``cosim identify`` (or any file with its ``[nominal]`` and ``[mechanics]``
        tables): the controller's nominal model and mechanics, in place of the canonical model or the plant
        file's; ``nominal`` overrides apply on top.
    tuned : Path or None
        A ``tuned.toml`` of ``cosim tune``: its preset and parameters (``controller_params`` override them) and its
        identified model, as ``identified`` would give it (give one of the two).
    controller_sample_time_s : float or None
        Controller sample time [s], a multiple of ``step_s``; ``None``: ``step_s``.
    input_csv : Path or None
        Open-loop inputs in the FMI Cross-Check layout.
    out : Path or None
        Result directory; ``None``: nothing is written, the time series is kept in memory
        (:attr:`RunReport.timeseries`).
    plot : bool
        Write the PNG plots.
    progress : bool
        Show a progress bar on long runs.
    timeseries_format : str
        ``csv`` (``timeseries.csv``), ``npy`` (``timeseries.npy``, binary, ten times cheaper per
        row) or ``none`` (summary only, as sweeps do).
    isolate : bool
        Run the FMU in a child process (:class:`cosim.fmi.isolation.IsolatedPlant`): a crash or a
        hang of its native code ends the run with an error instead of ending this process.
    timeout_s : float or None
        With ``isolate``: wall-clock limit of the run [s], for the FMU and the controller; ``None``: none.
    max_steps : int or None
        Allow a run of more than :data:`MAX_STEPS` communication steps (up to this many).
    interface : str or None
        ``"me"``: run the FMU's Model Exchange interface (integrated by CVode inside each step) although it
        has Co-Simulation too; ``"cs"``: Co-Simulation only; ``None``: Co-Simulation where there is one. For a
        plant file, the default of every ``[fmu.NAME]`` without an ``interface`` of its own.
    tolerance : float or None
        Relative tolerance of the Model Exchange solver (default
        :data:`cosim.fmi.model_exchange.DEFAULT_TOLERANCE`); likewise the plant file's default.
    """

    fmu: Path = dataclasses.field(default_factory=bundled_fmu)
    plant: Path | None = None
    controller: Any = DEFAULT_CONTROLLER
    trajectory: Any = "circle"
    scenario: str = "nominal"
    step_s: float = 1e-3
    stop_time_s: float | None = None
    params: dict[str, Any] = dataclasses.field(default_factory=dict)
    controller_params: dict[str, Any] = dataclasses.field(default_factory=dict)
    nominal: dict[str, Any] = dataclasses.field(default_factory=dict)
    identified: Path | None = None
    tuned: Path | None = None
    controller_sample_time_s: float | None = None
    input_csv: Path | None = None
    out: Path | None = Path("results/run")
    plot: bool = True
    progress: bool = True
    timeseries_format: str = "csv"
    isolate: bool = False
    timeout_s: float | None = None
    max_steps: int | None = None
    interface: str | None = None
    tolerance: float | None = None

    @property
    def closed_loop(self) -> bool:
        return not (isinstance(self.controller, str) and self.controller.lower() == "none")


@dataclasses.dataclass
class RunReport:
    """The outcome of :func:`run` and where its files are."""

    config: RunConfig
    outcome: RunOutcome
    summary: dict[str, Any]
    out: Path
    #: The run failed before it recorded a row: ``out`` holds the previous result, untouched.
    kept_previous: bool = False
    #: Column name -> recorded values, for a run with ``out=None`` (else in the result directory).
    timeseries: dict[str, Any] | None = None

    @property
    def exit_code(self) -> int:
        if self.outcome.error is not None:
            return self.outcome.error.exit_code
        return UnhealthyRun.exit_code if self.summary.get("status") in UNHEALTHY_STATUSES else 0


class PlantCache:
    """FMUs kept open, instances kept alive and trajectories kept built between runs of one process (sweep
    workers)."""

    def __init__(self) -> None:
        self._archives: dict[tuple, FmuArchive] = {}
        self._slaves: dict[tuple, FmuSlave] = {}
        self._trajectories: dict[str, Any] = {}

    def trajectory(self, spec: str):
        """The trajectory of ``spec``, built once (trajectories are not changed by a run)."""
        from cosim.trajectories import from_spec

        if spec not in self._trajectories:
            self._trajectories[spec] = from_spec(spec)
        return self._trajectories[spec]

    def archive(self, path: Path, interface: str | None = None, tolerance: float | None = None) -> FmuArchive:
        key = (Path(path).resolve(), interface, tolerance)
        if key not in self._archives:
            self._archives[key] = FmuArchive(path, interface=interface, tolerance=tolerance)
        return self._archives[key]

    def slave(self, archive: FmuArchive, inputs: list[str]) -> FmuSlave:
        key = (archive.path.resolve(), tuple(inputs))
        slave = self._slaves.get(key)
        if slave is None or slave.failed:
            if slave is not None:
                slave.release()
            slave = self._slaves[key] = FmuSlave(archive, inputs=inputs, outputs=None, reusable=True)
        return slave

    def close(self) -> None:
        for slave in self._slaves.values():
            slave.release()
        for archive in self._archives.values():
            archive.close()
        self._slaves.clear()
        self._archives.clear()


_WORKER_CACHE: PlantCache | None = None


def worker_cache() -> PlantCache:
    """This process's :class:`PlantCache`, closed at exit."""
    global _WORKER_CACHE
    if _WORKER_CACHE is None:
        import atexit

        _WORKER_CACHE = PlantCache()
        atexit.register(_WORKER_CACHE.close)
    return _WORKER_CACHE


def run(config: RunConfig, cache: PlantCache | None = None) -> RunReport:
    """Run one co-simulation and write its result directory.

    The run writes into a staging folder beside ``config.out`` that replaces ``config.out`` when it
    ends (:class:`cosim.results.folder.ResultFolder`): an error before the first step leaves the
    previous result untouched.

    Raises
    ------
    CosimError
        For problems found before the first step (bad FMU, variable, option), a busy or unusable
        ``config.out`` (:class:`cosim.errors.OutputError`). Failures during the run are reported in
        the returned :class:`RunReport` with the results so far on disk.
    """
    check_options(config)
    if config.tuned is not None:
        config = _with_tuned(config)
    scenario = get_scenario(config.scenario).without(config.params)
    if config.out is None:
        return _run_in_memory(config, scenario, cache)
    with ResultFolder(config.out) as folder:
        staged = dataclasses.replace(config, out=folder.staging)
        try:
            with native_exit.armed(lambda status: _salvage_after_exit(folder, status)):
                if config.plant is not None:
                    report = _run_plant_file(staged, scenario)
                else:
                    report = _run_fmu(staged, scenario, cache)
        except BaseException as exc:
            if (folder.staging / "summary.json").is_file():  # the run's own account of what happened
                with contextlib.suppress(CosimError):
                    folder.commit()
            if isinstance(exc, OSError):
                raise OutputError.from_os_error(exc) from exc
            raise
        finally:
            _LIVE.clear()
        report.kept_previous = (not report.summary.get("rows_written") and report.outcome.error is not None
                                and folder.out.is_dir() and any(folder.out.iterdir()))
        if not report.kept_previous:  # a run that recorded nothing does not replace an earlier result
            folder.commit()
    report.config, report.out = config, Path(config.out)
    return report


def check_options(config: RunConfig) -> None:
    """Refuse options that no run can use (:class:`ConfigError`), before anything is opened or written."""
    if not (math.isfinite(config.step_s) and config.step_s > 0):
        raise ConfigError(f"--step must be a positive number of seconds, got {config.step_s!r}")
    if config.max_steps is not None and not (isinstance(config.max_steps, int) and config.max_steps >= 1):
        raise ConfigError(f"--max-steps must be a whole number of at least 1, got {config.max_steps!r}")
    if config.timeout_s is not None and not (math.isfinite(config.timeout_s) and config.timeout_s > 0):
        raise ConfigError(f"--timeout must be a positive number of seconds, got {config.timeout_s!r}")
    if config.stop_time_s is not None and not (isinstance(config.stop_time_s, (int, float))
                                               and math.isfinite(config.stop_time_s) and config.stop_time_s > 0):
        raise ConfigError(f"--stop-time must be a positive number of seconds, got {config.stop_time_s!r}; leave it "
                          "out to run one pass of the trajectory")
    if config.stop_time_s is not None:
        ratio = config.stop_time_s / config.step_s
        steps = round(ratio) if abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio) else math.ceil(ratio)
        check_step_budget(steps, config.max_steps, MAX_STEPS, "the run",
                          "shorten --stop-time or lengthen --step")
    _sample_time_s(config)
    if config.timeout_s is not None and not config.isolate:
        raise ConfigError("--timeout needs --isolate: an FMU that hangs can only be stopped when it runs in its "
                          "own process")


def _run_in_memory(config: RunConfig, scenario, cache: PlantCache | None) -> RunReport:
    """A run that writes nothing: its time series stays in :attr:`RunReport.timeseries`."""
    try:
        if config.plant is not None:
            return _run_plant_file(config, scenario)
        return _run_fmu(config, scenario, cache)
    finally:
        _LIVE.clear()


#: The run in progress in this process (what a salvage after a native ``exit()`` needs).
_LIVE: dict[str, Any] = {}


def _salvage_after_exit(folder: ResultFolder, status: int) -> int:
    """Native code called ``exit(status)`` during the run: write a failed summary, keep the rows, say so."""
    recorder, master = _LIVE.get("recorder"), _LIVE.get("master")
    rows = getattr(recorder, "rows_written", 0)
    message = (f"the FMU or the controller (its own code or a library it calls) called exit({status}) (or "
               f"os._exit) during the run, after {rows} recorded rows, which ended the process; the run is lost "
               "from there. Run an FMU that does this with --isolate; a controller must return its commands or "
               "raise an exception")
    summary = {"status": "failed", "complete": False, "error": message, "exit_code": FmuCrash.exit_code,
               "rows_written": rows, "steps_planned": getattr(master, "total_steps", None),
               "columns": list(getattr(master, "columns", ())), "cosim_version": __version__}
    print(f"cosim: error: {message}", file=sys.stderr)
    try:
        if recorder is not None and getattr(recorder, "_fh", None) is not None:
            recorder._fh.flush()
        write_json_atomic(folder.staging / "summary.json", summary)
        folder.commit()
        folder.release()
        print(f"cosim: the rows written before are in {folder.out}", file=sys.stderr)
    except (OSError, CosimError) as exc:
        print(f"cosim: the partial results could not be kept: {exc}", file=sys.stderr)
    return FmuCrash.exit_code


def _run_fmu(config: RunConfig, scenario, cache: PlantCache | None) -> RunReport:
    """A run of the FMU of ``config.fmu`` (no plant file)."""
    from cosim.trajectories import from_spec

    if config.timeseries_format not in ("csv", "npy", "none"):
        raise ConfigError(f"the time-series format must be csv, npy or none, got {config.timeseries_format!r}")
    with (contextlib.nullcontext(cache.archive(config.fmu, config.interface, config.tolerance)) if cache else
          FmuArchive(config.fmu, interface=config.interface, tolerance=config.tolerance)) as archive:
        md = archive.model_description
        nominal, described_by = _fmu_nominal(config, archive)
        real_inputs = [v.name for v in archive.variables.values()
                       if v.causality == "input" and v.fmi_type in ("Real", "Float64") and v.unsupported() is None]
        signals = SignalMap()
        controller = trajectory = None
        manipulators: list[Manipulator] = list(scenario.manipulators())
        parameters: dict[str, Any] = {}
        if config.closed_loop:
            trajectory = cache.trajectory(config.trajectory) if cache else from_spec(config.trajectory)
            for name in signals.commands:
                archive.variable(name, "command input")
            for name in signals.measurements:
                archive.variable(name, "measured output")
            inputs = [n for n in real_inputs if n not in signals.commands] + list(signals.commands)
            sample_time = _sample_time_s(config)
            controller = make_controller(config.controller, sample_time, nominal, config.controller_params)
            x0, y0 = trajectory.start_point_m
            for name, value in (("x0", x0), ("y0", y0)):
                if name in archive.variables:
                    parameters[name] = value
            stop = _stop_time_s(config, trajectory=trajectory)
        else:
            inputs = real_inputs
            if config.input_csv is not None:
                manipulators.append(InputTable.from_csv(config.input_csv))
            stop = _stop_time_s(config, default_experiment=md.defaultExperiment)
        for name in scenario.disturbance_Nm:
            archive.variable(name, "disturbance input")
        parameters.update(scenario.plant_parameters(nominal))
        initial_inputs = {}
        for name in inputs:
            start = archive.variables[name].start
            initial_inputs[name] = float(start) if start is not None else 0.0
        for name, value in config.params.items():  # an input given as a parameter is held constant
            if name in initial_inputs:
                if name in signals.commands and controller is not None:
                    raise ConfigError(f"--param {name}: the controller drives {name}")
                initial_inputs[name] = float(value)
            else:
                parameters[name] = value
        if config.isolate:
            from cosim.fmi.isolation import IsolatedPlant

            plant = IsolatedPlant(archive, inputs=inputs, outputs=None, timeout_s=config.timeout_s)
        else:
            plant = cache.slave(archive, inputs) if cache else FmuSlave(archive, inputs=inputs, outputs=None)
        start_hint = ("" if {"x0", "y0"} <= set(archive.variables) else
                      f"; {archive.path.name} has no parameters x0, y0 for the start position: describe the plant "
                      "with a plant file that maps its start-position parameters to x0 and y0 (cosim plant --help)")
        unknown = described_by is None and config.identified is None and config.tuned is None
        return _execute(config, plant, archive.describe(), controller, trajectory, scenario, nominal, parameters,
                        manipulators, signals, initial_inputs, stop,
                        extra_summary={"plant_description": None if described_by is None else str(described_by)},
                        notes=_mechanics_note(controller, nominal, unknown, f"the FMU {archive.path.name} (no "
                                              "description of it was found)"), start_hint=start_hint)


def _fmu_nominal(config: RunConfig, archive: FmuArchive) -> tuple[NominalPlant, Path | None]:
    """The controller's nominal model for a run of ``archive`` without a plant file: the bundled plant's own
    description (:mod:`cosim.plants.bundled`: its ``[nominal]`` and the ``[mechanics]`` that apply with the run's
    parameters), else the canonical model with unknown mechanics; then the ``--nominal`` overrides. Also returns
    the description file used, if any."""
    from cosim.plants.bundled import bundled_nominal, description_file

    if config.identified is not None or config.tuned is not None:
        return _controller_nominal(config, None), None
    md = archive.model_description
    base = NominalPlant.canonical()
    path = description_file(archive.path, md.modelName, md.generationTool)
    if path is not None:
        effective = {name: config.params.get(name, variable.start) for name, variable in archive.variables.items()
                     if variable.causality == "parameter"}
        base = bundled_nominal(path, effective)
    return NominalPlant.from_mapping(config.nominal, base=base), path


def _sample_time_s(config: RunConfig) -> float:
    """The controller's sample time [s]: ``--controller-sample-time``, else the step."""
    value = config.controller_sample_time_s
    if value is None:
        return config.step_s
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"--controller-sample-time must be a positive number of seconds (a whole multiple of "
                          f"--step), got {value!r}; leave it out to sample at every step")
    controller_period_steps(float(value), config.step_s)
    return float(value)


def _check_steps(config: RunConfig, total_steps: int) -> None:
    """Refuse a run longer than :data:`MAX_STEPS` (or ``--max-steps``) before it starts."""
    check_step_budget(total_steps, config.max_steps, MAX_STEPS, "the run",
                      "shorten --stop-time or lengthen --step")


def check_step_budget(total_steps: float, max_steps: int | None, default_limit: int, what: str, advice: str,
                      at_least: bool = False) -> None:
    """The one step budget of every command: :class:`LimitError` before anything runs if ``what`` takes more
    than ``default_limit`` communication steps (or ``max_steps``, the command's ``--max-steps``).

    ``advice`` names the command's own options that shorten it; ``--max-steps`` is added. ``at_least``: the
    count is what was found before the limit was reached, the whole takes longer.
    """
    from cosim.errors import LimitError

    if max_steps is not None and not (isinstance(max_steps, int) and max_steps >= 1):
        raise ConfigError(f"--max-steps must be a whole number of at least 1, got {max_steps!r}")
    limit = max_steps if max_steps is not None else default_limit
    if not total_steps <= limit:
        if at_least or not math.isfinite(total_steps):
            raise LimitError(f"{what} would take more than {limit:.3g} communication steps, the limit; {advice}, "
                             "or allow more with --max-steps N")
        raise LimitError(f"{what} would take {total_steps:.3g} communication steps, more than the limit of "
                         f"{limit:.3g}; {advice}, or allow it with --max-steps {math.ceil(total_steps)}")


@contextlib.contextmanager
def _bounded_wall_time(timeout_s: float | None):
    """Raise :class:`RunTimeout` in this thread once ``timeout_s`` of wall-clock time have passed (a controller
    that hangs in Python code); a wait for the isolated FMU is left to the FMU's own deadline."""
    import signal
    import threading

    if timeout_s is None or threading.current_thread() is not threading.main_thread():
        yield
        return
    from cosim.errors import RunTimeout

    def expired(signum, frame):
        while frame is not None:  # waiting for the isolated FMU: its own deadline ends that wait
            if frame.f_code.co_filename.endswith(str(Path("fmi") / "isolation.py")):
                signal.setitimer(signal.ITIMER_REAL, 0.25)
                return
            frame = frame.f_back
        raise RunTimeout(f"the run exceeded its --timeout of {timeout_s:g} s outside the FMU (in the controller "
                         "or the recorders); it was stopped there")

    previous = signal.signal(signal.SIGALRM, expired)
    signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _stop_time_s(config: RunConfig, trajectory=None, default_experiment=None) -> float:
    """The end of the run [s]: ``--stop-time``, else one pass of the trajectory (closed loop, rounded up to whole
    steps), else the FMU's default experiment (open loop), else 1 s."""
    if config.stop_time_s is not None and trajectory is not None:
        return config.stop_time_s
    if trajectory is not None:
        return math.ceil(trajectory.motion_end_s / config.step_s - 1e-9) * config.step_s
    stop = config.stop_time_s
    if stop is None:
        de = default_experiment
        stop = float(de.stopTime) if de is not None and de.stopTime is not None else 1.0
    return steps_in(stop, config.step_s) * config.step_s


def _execute(config, plant, fmu_description, controller, trajectory, scenario, nominal, parameters, manipulators,
             signals, initial_inputs, stop, extra_summary=None, notes=(), start_hint="") -> RunReport:
    """Step ``plant`` to ``stop`` and write the result directory (shared by FMU and plant-file runs).

    ``notes`` (what the run uses that the user should know) are said before the run, one console line each,
    and recorded as ``notes``; ``start_hint`` tells a run whose plant starts away from the reference how to fix
    it (the start mapping).
    """
    _check_steps(config, steps_in(stop, config.step_s))
    out = None if config.out is None else Path(config.out)
    if out is None:
        recorder = MemoryRecorder()
    else:
        out.mkdir(parents=True, exist_ok=True)
        recorder = {"csv": CsvRecorder, "npy": NpyRecorder, "none": CountingRecorder}[config.timeseries_format](
            out / f"timeseries.{config.timeseries_format}")
    observers = [recorder]
    errors = ErrorObserver(trajectory) if trajectory is not None else None
    tool_point = ToolPointErrorObserver(trajectory) if trajectory is not None else None
    health = (HealthObserver(config.step_s, _command_limits(controller, nominal), path_size_m(trajectory))
              if controller is not None and trajectory is not None else None)
    if errors is not None:
        observers += [errors, tool_point]
    if health is not None:
        observers.append(health)
    if config.progress:
        observers.append(ProgressBar())
    design = _design_check(controller, nominal)
    warnings = list(design["warnings"]) if design else []
    for message in [*notes, *warnings]:
        log.warning(message)
    master = Master(plant, config.step_s, stop, controller=controller, trajectory=trajectory,
                    manipulators=manipulators, observers=observers, signals=signals,
                    initial_inputs=initial_inputs)
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    controller_values = (controller_parameters(controller, controller_label(config.controller))
                         if controller is not None else None)
    _LIVE.update(recorder=recorder, master=master)
    with _bounded_wall_time(config.timeout_s if config.isolate else None):
        outcome = master.run(parameters)
    if getattr(recorder, "error", None) and outcome.error is None:  # the rows were computed but not all kept
        outcome.error = OutputError(recorder.error)
    if controller is not None and outcome.steps:  # what the controller decided at its first sample
        with contextlib.suppress(CosimError):
            controller_values = controller_parameters(controller, config.controller)
    summary = _summary(config, fmu_description, controller, controller_values, trajectory, scenario, nominal,
                       parameters, master, outcome, errors, recorder, started)
    verdict = _verdict(health, start_hint) if outcome.steps else None
    _record_health(summary, verdict, design, warnings, outcome)
    summary["notes"] = list(notes)
    if tool_point is not None:
        summary.update(tool_point.summary())
    summary.update(extra_summary or {})
    if getattr(recorder, "error", None):
        summary.update(complete=False, timeseries_error=recorder.error)
    if out is None:
        return RunReport(config, outcome, summary, out, timeseries=recorder.timeseries())
    interrupted = getattr(outcome.error, "exit_code", None) in (130, 143)  # the user wants out: no plots then
    unplotted = None if not config.plot or interrupted else _why_no_plots(config, trajectory, recorder.rows_written)
    if unplotted:
        summary["plots_not_drawn"] = unplotted
    write_json_atomic(out / "summary.json", summary)
    report = RunReport(config, outcome, summary, out)
    if config.plot and not interrupted and unplotted is None:
        _plot(report)
    return report


def _why_no_plots(config: RunConfig, trajectory, rows: int) -> str | None:
    """Why a run that asked for plots gets none, or None if it gets them."""
    if trajectory is None:
        return ("an open-loop run has no reference to draw its path against; its signals are in "
                f"timeseries.{config.timeseries_format}" if config.timeseries_format != "none" else
                "an open-loop run has no reference to draw its path against")
    if config.timeseries_format != "csv":
        return f"the plots are drawn from timeseries.csv, and this run wrote --timeseries {config.timeseries_format}"
    if rows <= 1:
        return "fewer than two rows were recorded"
    return None


def _mechanics_note(controller, nominal: NominalPlant, undescribed: bool, source: str) -> list[str]:
    """One sentence when the controller runs on an ``undescribed`` plant with no mechanics known (friction,
    backlash, screw): correct when nothing is known of the plant, but the user should know that every
    compensation that needs them is off."""
    if (controller is None or not undescribed
            or any(getattr(nominal.mechanics, axis).known() for axis in ("x", "y"))):
        return []
    return [f"no mechanics are known for {source}: every compensation that needs friction, backlash or screw "
            "figures is off (state them in a plant file's [mechanics] or with --nominal, or use --identified)"]


def _verdict(health: HealthObserver | None, start_hint: str) -> dict[str, Any] | None:
    """The health verdict of the run; a failure of the judgement itself never costs the run's summary."""
    if health is None:
        return None
    try:
        return health.verdict(start_hint)
    except Exception as exc:  # a bug in the health module: the run's own figures stand
        log.error("the run's health could not be judged (%s: %s); summary.json has no health figures",
                  type(exc).__name__, exc)
        return None


def _command_limits(controller, nominal: NominalPlant) -> dict[str, float | None]:
    """The command limit per axis [V]: the controller's own (``u_max_x``, ``u_max_y``), else the nominal model's."""
    return {axis: getattr(controller, f"u_max_{axis}", getattr(nominal, axis).u_max) for axis in ("x", "y")}


def _design_check(controller, nominal: NominalPlant) -> dict[str, Any] | None:
    """Stability and margins of the preset's loops on its nominal model (:mod:`cosim.analysis.margins`);
    ``None`` in open loop or for a controller that does not describe its loop."""
    if controller is None:
        return None
    from cosim.analysis.margins import design_check

    return design_check(controller, nominal)


def _record_health(summary: dict[str, Any], verdict: dict[str, Any] | None, design: dict[str, Any] | None,
                   warnings: list[str], outcome: RunOutcome) -> None:
    """Put the design check, the run's health and every warning into ``summary``; a run that ended but diverged
    or saturated gets that status and exit code 15 (its error message says why)."""
    summary["design_check"] = design
    summary["health"] = verdict
    said_after = list(verdict["warnings"]) if verdict else []
    for message in said_after:
        log.warning(message)
    summary["warnings"] = [*warnings, *said_after]
    if verdict is not None and outcome.error is None and verdict["status"] in UNHEALTHY_STATUSES:
        summary.update(status=verdict["status"], exit_code=UnhealthyRun.exit_code,
                       error=f"the run {verdict['status']}: " + "; ".join(verdict["reasons"][:2]))


def _run_plant_file(config: RunConfig, scenario) -> RunReport:
    """A run whose plant is described by a plant file (FMUs, signal map with units, nominal model)."""
    from cosim.plants.plantfile import load_plant_file
    from cosim.trajectories import from_spec

    with load_plant_file(config.plant, interface=config.interface, tolerance=config.tolerance) as description:
        nominal = _controller_nominal(config, description.nominal_for(config.params))
        signals = SignalMap()
        manipulators: list[Manipulator] = list(scenario.manipulators())
        for name in scenario.disturbance_Nm:
            if name not in description.inputs:
                raise ConfigError(f"{description.path}: scenario {scenario.name!r} applies a load (torque or force) "
                                  f"on {name}, but [signals] does not map {name}: add {name} = {{ fmu = \"...\", "
                                  "variable = \"...\" } on the FMU's load input, or on its torque (force) input beside "
                                  "the command: several signals on one input are summed. The load is a torque [N m] "
                                  "at the motor shaft for a rotary nominal model, a force [N] at the carriage for a "
                                  "linear one.")
        controller = trajectory = None
        start_point = None
        if config.closed_loop:
            trajectory = from_spec(config.trajectory)
            sample_time = _sample_time_s(config)
            controller = make_controller(config.controller, sample_time, nominal, config.controller_params)
            start_point = trajectory.start_point_m
            stop = _stop_time_s(config, trajectory=trajectory)
        else:
            if config.input_csv is not None:
                manipulators.append(InputTable.from_csv(config.input_csv))
            stop = _stop_time_s(config, default_experiment=description.fmus[0].archive.model_description
                                .defaultExperiment)
        held = description.held_inputs(config.params)
        parameters = description.start_parameters(start_point, scenario.plant_parameters(nominal), config.params)
        plant = description.build_plant(isolate=config.isolate, timeout_s=config.timeout_s)
        initial_inputs = {name: held.get(name, description.start_value(name)) for name in plant.input_names}
        start_hint = ("" if description.starts else
                      f"; {description.path.name} maps no start position: add x0 and y0 to its [signals] (the FMU "
                      "parameters of the initial table position), so that the plant starts where the reference does")
        return _execute(config, plant, description.fmus[0].archive.describe(), controller, trajectory, scenario,
                        nominal, parameters, manipulators, signals, initial_inputs, stop,
                        extra_summary={"plant": description.describe(), "plant_description": str(description.path)},
                        notes=_mechanics_note(controller, nominal,
                                              not description.mechanics_groups and config.identified is None
                                              and config.tuned is None,
                                              f"the plant file {description.path.name} (it has no [mechanics])"),
                        start_hint=start_hint)


def _with_tuned(config: RunConfig) -> RunConfig:
    """``config`` with the preset and parameters of its ``--tuned`` file (the run's own parameters on top)."""
    from cosim.control.tuned import controller_with_tuned, load_tuned

    if config.identified is not None:
        raise ConfigError("give --tuned or --identified, not both: a tuned file carries the identified model it was "
                          "tuned on")
    tuned = load_tuned(config.tuned)
    controller, params = controller_with_tuned(tuned, config.controller, config.controller_params,
                                               DEFAULT_CONTROLLER)
    return dataclasses.replace(config, controller=controller, controller_params=params)


def _controller_nominal(config: RunConfig, plant_file_nominal: NominalPlant | None) -> NominalPlant:
    """The controller's model: ``--tuned``'s or ``--identified``'s, else the plant file's ``[nominal]``, else the
    canonical one; then the ``--nominal`` overrides."""
    if config.tuned is not None:
        from cosim.control.tuned import load_tuned

        return _with_overrides(load_tuned(config.tuned).nominal, config.nominal)
    if config.identified is not None:
        from cosim.control.identified import load_identified

        base = load_identified(config.identified)
    else:
        base = plant_file_nominal if plant_file_nominal is not None else NominalPlant.canonical()
    return _with_overrides(base, config.nominal)


def _with_overrides(nominal: NominalPlant, overrides: dict[str, Any]) -> NominalPlant:
    """``nominal`` with ``--nominal`` values (``J_x``, ``B_x``, ``K_x``, ..., ``u_max``, ``[mechanics]`` keys)
    replaced."""
    if not overrides:
        return nominal
    return NominalPlant.from_mapping(overrides, base=nominal)


def _summary(config, fmu_description, controller, controller_values, trajectory, scenario, nominal, parameters,
             master, outcome, errors, recorder, started) -> dict[str, Any]:
    error = outcome.error
    summary: dict[str, Any] = {
        "status": "completed" if error is None else "failed",
        "complete": error is None,
        "error": None if error is None else str(error),
        "exit_code": 0 if error is None else error.exit_code,
    }
    if errors is not None:
        summary.update(errors.summary())
    summary.update({
        "steps": outcome.steps,
        "steps_planned": master.total_steps,
        "step_size_s": master.step_s,
        "start_time_s": master.start_time_s,
        "last_time_s": outcome.last_time_s,
        "wall_time_s": outcome.wall_time_s,
        "rows_written": recorder.rows_written,
        "timeseries": recorder.path.name if recorder.path is not None and config.timeseries_format != "none" else None,
        "isolate": config.isolate,
        "loop": master.loop,
        "timeout_s": config.timeout_s,
        "interface": config.interface,
        "tolerance": config.tolerance,
        "fmu": fmu_description,
        "controller": None if controller is None else {
            "name": controller_label(config.controller), "class": type(controller).__name__,
            "sample_time_s": controller.sample_time_s, "parameters": controller_values,
            "signals": list(controller.signal_names)},
        "nominal_model": nominal.to_dict() if controller is not None else None,
        "mechanics": getattr(controller, "mechanics", nominal.mechanics).to_table() if controller is not None else None,
        "identified": None if config.identified is None else str(config.identified),
        "tuned": None if config.tuned is None else _tuned_summary(config.tuned),
        "trajectory": None if trajectory is None else trajectory.describe(),
        "scenario": {**scenario.describe(), "plant_values": scenario.plant_parameters(nominal)},
        "parameters": dict(parameters),
        "columns": list(master.columns),
        "cosim_version": __version__,
        "started": started,
    })
    return summary


def _plot(report: RunReport) -> None:
    from cosim.results import plots

    title = f"{controller_label(report.config.controller)}, {report.config.scenario}"
    try:
        plots.plot_run(report.out / "timeseries.csv", report.out, title)
    except CosimError:
        raise
    except Exception as exc:  # a plot must never cost the results
        log.warning("plotting failed (%s: %s); the results are complete without the plots", type(exc).__name__, exc)


def _tuned_summary(path: Path) -> dict[str, Any]:
    """What ``summary.json`` records of the ``--tuned`` file: the file, its preset and its parameters."""
    from cosim.control.tuned import load_tuned

    return load_tuned(path).describe()

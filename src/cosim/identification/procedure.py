"""The identification of ``cosim identify``: run the experiments on a plant (FMU or plant file) and write what they measured."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from cosim.version import __version__
from cosim.control.nominal import NominalPlant
from cosim.errors import ConfigError
from cosim.identification.estimators import AxisIdentification, identify_axis
from cosim.identification.experiments import AxisRecord, ExperimentSettings, build_profile, run_axis_experiment
from cosim.identification import report
from cosim.master import native_exit
from cosim.master.algorithm import SignalMap
from cosim.plant import Plant
from cosim.results.progress import Progress



@dataclasses.dataclass
class PlantSource:
    """How to start the plant for one experiment, and the prior model the experiment's loop is designed from.

    Attributes
    ----------
    label : str
        The FMU or plant file, for the reports.
    make_plant : callable
        A fresh :class:`Plant` per experiment.
    parameters : dict
        Parameters and start values for :meth:`Plant.start`.
    initial_inputs : dict
        Plant inputs before the controller writes its commands (start values).
    prior : NominalPlant
        ``K``, the lead and ``u_max`` are taken as true; ``J`` and ``B`` only size the experiment's loop.
    kind : str
        ``"rotary"`` or ``"linear"`` (how ``identified.toml`` writes the nominal model).
    start_point_m : (float, float)
    """

    label: str
    make_plant: Callable[[], Plant]
    parameters: dict[str, Any]
    initial_inputs: dict[str, float]
    prior: NominalPlant
    kind: str
    start_point_m: tuple[float, float]


@contextlib.contextmanager
def fmu_source(fmu: Path, params: dict[str, Any], nominal: dict[str, Any], isolate: bool = False,
               timeout_s: float | None = None) -> Iterator[PlantSource]:
    """A plant FMU with cosim's signal names (``u_x``, ``x``, optionally ``theta_x``, ...); ``isolate``: each
    experiment's instance in a child process, ``timeout_s`` its wall-clock limit [s]."""
    from cosim.fmi import FmuArchive, FmuSlave
    from cosim.fmi.isolation import IsolatedPlant

    with FmuArchive(fmu) as archive:
        signals = SignalMap()
        for name in signals.commands:
            archive.variable(name, "command input")
        for name in signals.measurements:
            archive.variable(name, "measured output")
        real_inputs = [v.name for v in archive.variables.values()
                       if v.causality == "input" and v.fmi_type in ("Real", "Float64") and v.unsupported() is None]
        inputs = [n for n in real_inputs if n not in signals.commands] + list(signals.commands)
        initial = {}
        for name in inputs:
            start = archive.variables[name].start
            initial[name] = float(start) if start is not None else 0.0
        parameters: dict[str, Any] = {}
        for name, value in params.items():
            if name in signals.commands:
                raise ConfigError(f"--param {name}: the experiment drives {name}")
            if name in initial:
                initial[name] = float(value)
            else:
                parameters[name] = value
        start = (float(params.get("x0", 0.0)), float(params.get("y0", 0.0)))
        def make_plant() -> Plant:
            if isolate:
                return IsolatedPlant(archive, inputs=inputs, outputs=None, timeout_s=timeout_s)
            return FmuSlave(archive, inputs=inputs, outputs=None)

        yield PlantSource(label=str(fmu), make_plant=make_plant,
                          parameters=parameters, initial_inputs=initial, prior=NominalPlant.from_mapping(nominal),
                          kind="rotary", start_point_m=start)


@contextlib.contextmanager
def plant_file_source(path: Path, params: dict[str, Any], nominal: dict[str, Any], isolate: bool = False,
                      timeout_s: float | None = None) -> Iterator[PlantSource]:
    """A plant file: its FMUs, signal map with units, and its ``[nominal]`` table as the prior; ``isolate`` and
    ``timeout_s`` as for :func:`fmu_source`."""
    import functools

    from cosim.master.runner import _with_overrides
    from cosim.plants.plantfile import load_plant_file

    with load_plant_file(path) as description:
        prior = _with_overrides(description.nominal, nominal)
        start = (0.0, 0.0)
        parameters = description.start_parameters(start, {}, params)
        plant = description.build_plant()
        initial = {name: description.start_value(name) for name in plant.input_names}
        yield PlantSource(label=str(path),
                          make_plant=functools.partial(description.build_plant, isolate=isolate, timeout_s=timeout_s), parameters=parameters,
                          initial_inputs=initial, prior=prior, kind=description.nominal_kind, start_point_m=start)


@dataclasses.dataclass
class IdentifyReport:
    """What :func:`identify` measured and where it wrote it (``out`` is ``None`` when it wrote nothing)."""

    plant: NominalPlant
    results: dict[str, AxisIdentification]
    records: dict[str, AxisRecord]
    out: Path | None
    wall_time_s: float
    #: The text of ``identified.toml``.
    toml: str = ""

    @property
    def simulated_s(self) -> float:
        return sum(r.simulated_s for r in self.records.values())


def identify(source: PlantSource, out: Path | None, axes: tuple[str, ...] = ("x", "y"),
             settings: ExperimentSettings = ExperimentSettings(), plot: bool = True) -> IdentifyReport:
    """Run the experiments of every axis in ``axes``, estimate, and write ``out`` (``None``: write nothing).

    Raises
    ------
    ConfigError
        Bad settings or axes.
    SimulationError
        The plant failed during an experiment (nothing is written then; an earlier result in ``out`` stays).
    OutputError
        ``out`` cannot be used (a file, not writable, holding other files) or is in use by another command.
    """
    if not axes:
        raise ConfigError("--axes names no axis: give x, y or x,y")
    for a in axes:
        if a not in ("x", "y"):
            raise ConfigError(f"--axes: unknown axis {a!r}; use x, y or x,y")
    for a in axes:  # every axis's experiment within the step budget before any runs
        build_profile(a, getattr(source.prior, a), source.start_point_m, settings.for_axis(getattr(source.prior, a)))
    if out is None:
        return _identify(source, None, axes, settings, plot)
    from cosim.results.folder import ResultFolder

    with ResultFolder(out, command="identify") as folder:  # locked, staged, replaced whole when it succeeds
        with native_exit.armed(functools.partial(_after_native_exit, folder)):
            rep = _identify(source, folder.staging, axes, settings, plot)
        folder.commit()
    rep.out = Path(out)
    return rep


def _after_native_exit(folder, status: int) -> int:
    """Native code called ``exit(status)`` during an experiment: say so, leave the previous result in place."""
    from cosim.errors import FmuCrash

    print(f"cosim: error: the FMU (or native code it calls) called exit({status}) (or os._exit) during an "
          "identification experiment, which ended the process; nothing was written and the previous result in "
          f"{folder.out} stays. Identify an FMU that does this with --isolate", file=sys.stderr)
    try:
        folder.discard()
        folder.release()
    except OSError as exc:
        print(f"cosim: the staging folder beside {folder.out} could not be removed: {exc}", file=sys.stderr)
    return FmuCrash.exit_code


def _identify(source: PlantSource, out: Path | None, axes: tuple[str, ...], settings: ExperimentSettings,
              plot: bool) -> IdentifyReport:
    started = time.perf_counter()
    records: dict[str, AxisRecord] = {}
    results: dict[str, AxisIdentification] = {}
    writing = 0 if out is None else 1 + (3 if plot else 0)  # the files, then each plot: the bar ends with them
    with Progress(total=2 * len(axes) + writing, desc="identify", unit="stage") as bar:
        for a in axes:
            axis = getattr(source.prior, a)
            record = run_axis_experiment(a, source.make_plant, source.parameters, source.initial_inputs,
                                         source.prior, source.start_point_m, settings)
            records[a] = record
            bar.advance(axis=a, experiment=f"{record.simulated_s:.2f} s simulated")
            try:
                results[a] = identify_axis(record, axis.K, axis.lead_m_per_rad, source.kind, axis.J)
            except ValueError as exc:
                raise ConfigError(f"axis {a}: the experiment did not give enough data: {exc}") from None
            bar.advance(axis=a, estimated="J, B, friction, resonance")
        plant = report.identified_plant(results, source.prior)
        header = [f"cosim identify {__version__}: measured on {source.label} at "
                  f"{time.strftime('%Y-%m-%dT%H:%M:%S%z')}",
                  "Paste into a plant file, or pass as `cosim run --identified FILE` / `cosim analyze --identified "
                  "FILE`.",
                  "Uncertainties are one standard deviation of the fits; identified.json has every number."]
        toml = report.toml_text(plant, source.kind, results, header)
        if out is None:
            return IdentifyReport(plant, results, records, out, time.perf_counter() - started, toml)
        from cosim.identification.responses import FRF_FILE, MeasuredResponse, save_measured

        save_measured(out / FRF_FILE, {a: MeasuredResponse(r.frf.frequency_Hz, r.frf.table, r.frf.motor)
                                       for a, r in results.items()})
        np.savez_compressed(out / "experiments.npz", **{f"{a}.{k}": v for a, r in records.items()
                                                      for k, v in r.data.items()})
        wall = time.perf_counter() - started
        data = {
            "cosim_version": __version__, "plant": source.label, "kind": source.kind,
            "prior_nominal": source.prior.to_dict(), "settings": dataclasses.asdict(settings),
            "identified_nominal": plant.to_dict(), "mechanics": plant.mechanics.to_table(),
            "axes": {a: report.axis_json(results[a], records[a]) for a in axes},
            "status": report.identification_status(results), "warnings": report.identification_warnings(results),
            "simulated_s": sum(r.simulated_s for r in records.values()),
            "experiment_wall_s": sum(r.wall_time_s for r in records.values()), "total_wall_s": wall,
        }
        report.write_text_atomic(out / "identified.toml", toml)
        from cosim.results.files import write_json_atomic

        write_json_atomic(out / "identified.json", data)
        (out / "identified.json").chmod(0o644)
        bar.advance(written="identified.toml, identified.json, experiments.npz")
        if plot:
            for name, draw, what in (("bode.png", report.plot_bode, results),
                                     ("friction.png", report.plot_friction, results),
                                     ("timeseries.png", report.plot_timeseries, records)):
                draw(out / name, what)
                bar.advance(plot=name)
    return IdentifyReport(plant, results, records, out, time.perf_counter() - started, toml)


def format_summary(rep: IdentifyReport) -> str:
    return report.summary_text(rep.results, rep.simulated_s, rep.wall_time_s, rep.out)

"""``cosim identify``: run the experiments on a plant (FMU or plant file) and write what they measured."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import time
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from cosim import __version__
from cosim.control.nominal import NominalPlant
from cosim.errors import ConfigError
from cosim.identify.estimators import AxisIdentification, identify_axis
from cosim.identify.experiments import AxisRecord, ExperimentSettings, run_axis_experiment
from cosim.identify import report
from cosim.master.algorithm import SignalMap
from cosim.plants.plant import Plant
from cosim.results.progress import Progress

OUTPUT_FILES = ("identified.toml", "identified.json", "experiments.npz", "bode.png", "friction.png",
                "timeseries.png")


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
def fmu_source(fmu: Path, params: dict[str, Any], nominal: dict[str, Any]) -> Iterator[PlantSource]:
    """A plant FMU with cosim's signal names (``u_x``, ``x``, optionally ``theta_x``, ...)."""
    from cosim.fmi import FmuArchive, FmuSlave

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
        yield PlantSource(label=str(fmu), make_plant=lambda: FmuSlave(archive, inputs=inputs, outputs=None),
                          parameters=parameters, initial_inputs=initial, prior=NominalPlant.from_mapping(nominal),
                          kind="rotary", start_point_m=start)


@contextlib.contextmanager
def plant_file_source(path: Path, params: dict[str, Any], nominal: dict[str, Any]) -> Iterator[PlantSource]:
    """A plant file: its FMUs, signal map with units, and its ``[nominal]`` table as the prior."""
    from cosim.master.runner import _with_overrides
    from cosim.plants.plantfile import load_plant_file

    with load_plant_file(path) as description:
        prior = _with_overrides(description.nominal, nominal)
        start = (0.0, 0.0)
        parameters = description.start_parameters(start, {}, params)
        plant = description.build_plant()
        initial = {name: description.start_value(name) for name in plant.input_names}
        yield PlantSource(label=str(path), make_plant=description.build_plant, parameters=parameters,
                          initial_inputs=initial, prior=prior, kind=description.nominal_kind, start_point_m=start)


@dataclasses.dataclass
class IdentifyReport:
    """What :func:`identify` measured and where it wrote it."""

    plant: NominalPlant
    results: dict[str, AxisIdentification]
    records: dict[str, AxisRecord]
    out: Path
    wall_time_s: float

    @property
    def simulated_s(self) -> float:
        return sum(r.simulated_s for r in self.records.values())


def identify(source: PlantSource, out: Path, axes: tuple[str, ...] = ("x", "y"),
             settings: ExperimentSettings = ExperimentSettings(), plot: bool = True) -> IdentifyReport:
    """Run the experiments of every axis in ``axes``, estimate, and write ``out``.

    Raises
    ------
    ConfigError
        Bad settings or axes.
    SimulationError
        The plant failed during an experiment (nothing is written then; earlier results in ``out`` are removed).
    """
    for a in axes:
        if a not in ("x", "y"):
            raise ConfigError(f"--axes: unknown axis {a!r}; use x, y or x,y")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name in OUTPUT_FILES:  # no stale result of an earlier identification next to this one
        (out / name).unlink(missing_ok=True)
    started = time.perf_counter()
    records: dict[str, AxisRecord] = {}
    results: dict[str, AxisIdentification] = {}
    with Progress(total=2 * len(axes), desc="identify", unit="stage") as bar:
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
              "Paste into a plant file, or pass as `cosim run --identified FILE` / `cosim analyze --identified FILE`.",
              "Uncertainties are one standard deviation of the fits; identified.json has every number."]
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
    report.write_text_atomic(out / "identified.toml", report.toml_text(plant, source.kind, results, header))
    from cosim.results.files import write_json_atomic

    write_json_atomic(out / "identified.json", data)
    (out / "identified.json").chmod(0o644)
    if plot:
        report.plot_bode(out / "bode.png", results)
        report.plot_friction(out / "friction.png", results)
        report.plot_timeseries(out / "timeseries.png", records)
    return IdentifyReport(plant, results, records, out, time.perf_counter() - started)


def format_summary(rep: IdentifyReport) -> str:
    return report.summary_text(rep.results, rep.simulated_s, rep.wall_time_s, rep.out)


def _handler(args: argparse.Namespace) -> int:
    from cosim.cli import parse_assignments

    if (args.fmu is None) == (args.plant is None):
        raise ConfigError("give either --fmu FMU or --plant PLANT.toml")
    params = parse_assignments(args.param, "--param")
    nominal = parse_assignments(args.nominal, "--nominal")
    axes = tuple(a.strip() for a in args.axes.split(",") if a.strip())
    settings = ExperimentSettings(travel_m=args.travel, step_s=args.step, excitation_fraction=args.excitation,
                                  jog_accel_m_s2=args.jog_accel, loop_bandwidth_Hz=args.loop_bandwidth)
    opener = fmu_source(args.fmu, params, nominal) if args.fmu is not None else plant_file_source(
        args.plant, params, nominal)
    with opener as source:
        rep = identify(source, args.out, axes, settings, plot=not args.no_plot)
    print(format_summary(rep), end="")
    return 0


def register_cli(subparsers: Any) -> None:
    """Add ``cosim identify`` to the command line."""
    p = subparsers.add_parser(
        "identify", help="measure J, B, friction, the first resonance and the encoder by experiments on the plant",
        description="Runs a rest, constant-velocity jogs in both directions and a multisine on each axis through "
                    "the master, using only the plant's commands and measurements, and writes identified.toml "
                    "([nominal] and [mechanics] in the plant-file format), identified.json (every number with its "
                    "uncertainty) and plots. K, the lead and u_max come from the prior nominal model (the plant "
                    "file's [nominal], or the canonical one with --nominal overrides).")
    p.add_argument("--fmu", type=Path, help="plant FMU with cosim's signal names (u_x, x, theta_x, ...)")
    p.add_argument("--plant", type=Path, metavar="PLANT.toml", help="plant description file (instead of --fmu)")
    p.add_argument("--param", action="append", metavar="NAME=VALUE", help="plant parameter (repeatable)")
    p.add_argument("--nominal", action="append", metavar="NAME=VALUE",
                   help="prior nominal model (K_x, lead_mm_per_rev, u_max are taken as true; J, B size the loop)")
    p.add_argument("--axes", default="x,y", help="axes to identify (default x,y)")
    p.add_argument("--travel", type=float, default=0.1, metavar="M",
                   help="travel the experiments may use, centred on the start position [m] (default 0.1)")
    p.add_argument("--step", type=float, default=1e-3, help="communication step and sample time [s] (default 0.001)")
    p.add_argument("--excitation", type=float, default=None, metavar="FRACTION",
                   help="RMS of the multisine as a fraction of u_max (default: what gives the prior model an RMS "
                        "acceleration of 0.05 m/s^2, within 0.0005-0.1)")
    p.add_argument("--jog-accel", type=float, default=None, metavar="M_S2",
                   help="acceleration of the jogs [m/s^2] (default: a fifth of what u_max gives the prior model, "
                        "at most 2)")
    p.add_argument("--loop-bandwidth", type=float, default=8.0, metavar="HZ",
                   help="bandwidth of the experiment's position loop [Hz] (default 8)")
    p.add_argument("--out", type=Path, default=Path("identified"), help="output folder (default identified)")
    p.add_argument("--no-plot", action="store_true", help="do not write the PNG plots")
    p.set_defaults(func=_handler)

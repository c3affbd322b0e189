"""Identification from Python: :func:`identify` and what it measured, :class:`Identified`."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cosim.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class Identified:
    """What :func:`identify` measured, keyed as the tables of ``identified.toml``.

    Attributes
    ----------
    nominal : dict
        The ``[nominal]`` table: ``kind``, ``J_x`` [kg m²], ``B_x`` [N m s/rad], ``K_x`` [N m/V] (given), ...,
        ``lead_m_per_rad``, ``u_max`` [V]; a linear plant has ``mass_x`` [kg], ``damping_x`` [N s/m],
        ``force_constant_x`` [N/V] instead.
    mechanics : dict
        The ``[mechanics]`` table: friction [N], Stribeck velocity [m/s], pre-sliding travel [m], moving mass
        [kg], screw stiffness [N/m] and damping [N s/m], first resonance [Hz] and its damping [-], per axis.
    uncertainty : dict
        One standard deviation of each measured value of ``nominal`` and ``mechanics``, under the same keys and
        in the same units (a key missing here was given, not measured; ``None``: measured but not resolved).
    toml : str
        The text of ``identified.toml``.
    out : Path or None
        The folder written (``identified.toml``, ``identified.json``, plots), or ``None``.
    simulated_s : float
        Simulated time of all experiments [s].
    text : str
        The measured values with their uncertainties, as ``cosim identify`` prints them.
    """

    nominal: dict[str, Any]
    mechanics: dict[str, Any]
    uncertainty: dict[str, float | None]
    toml: str
    out: Path | None = None
    simulated_s: float = 0.0
    text: str = dataclasses.field(default="", repr=False)

    def save(self, path: str | Path) -> Path:
        """Write ``identified.toml`` to ``path`` (a file, or a folder to write it into) and return the file.

        The file is what ``cosim run --identified``, ``simulate(identified=...)`` and ``cosim analyze
        --identified`` read.
        """
        from cosim.identification.report import write_text_atomic

        path = Path(path)
        if path.is_dir():
            path = path / "identified.toml"
        if not path.parent.is_dir():
            raise ConfigError(f"cannot save {path}: the folder {path.parent} does not exist")
        write_text_atomic(path, self.toml)
        return path


def identify(*, fmu: str | Path | None = None, plant: str | Path | None = None,
             params: Mapping[str, Any] | None = None, nominal: Mapping[str, Any] | None = None,
             axes: str | tuple[str, ...] = ("x", "y"), travel_m: float = 0.1, step_s: float = 1e-3,
             excitation_fraction: float | None = None, jog_accel_m_s2: float | None = None,
             loop_bandwidth_Hz: float = 8.0, out: str | Path | None = None,
             plot: bool = True, max_steps: int | None = None, isolate: bool = False,
             timeout_s: float | None = None) -> Identified:
    """Measure a plant's nominal model, friction, first resonance and encoder, as ``cosim identify`` does.

    Parameters
    ----------
    fmu : str or Path, optional
        A plant FMU with cosim's signal names (default: the bundled XY table). Give ``fmu`` or ``plant``.
    plant : str or Path, optional
        A plant description file.
    params : mapping, optional
        Plant parameters (e.g. ``{"nonlinear": False}``).
    nominal : mapping, optional
        The prior nominal model: ``K_x``, the lead and ``u_max`` are taken as true, ``J`` and ``B`` size the
        experiment's loop.
    axes : str or tuple of str
        ``"x"``, ``"y"`` or both.
    travel_m : float
        Travel the experiments may use, centred on the start position [m].
    step_s : float
        Communication step and sample time [s].
    excitation_fraction : float, optional
        RMS of the multisine as a fraction of ``u_max`` [-] (default: sized from the prior model).
    jog_accel_m_s2 : float, optional
        Acceleration of the jogs [m/s^2] (default: sized from the prior model and ``u_max``).
    loop_bandwidth_Hz : float
        Bandwidth of the experiment's position loop [Hz].
    out : str or Path, optional
        Folder to write ``identified.toml``, ``identified.json``, ``experiments.npz`` and the plots into;
        ``None``: nothing is written (:meth:`Identified.save` writes the TOML later).
    plot : bool
        With ``out``: write the PNG plots.
    max_steps : int, optional
        Allow an axis's experiment of more than 10^6 communication steps (up to this many).
    isolate : bool
        Run each experiment's FMU instance in a child process: its crash or hang is an error, not the end of
        the process.
    timeout_s : float, optional
        With ``isolate``: wall-clock limit of each axis's experiment [s] (:class:`cosim.errors.RunTimeout`).

    Returns
    -------
    Identified

    Raises
    ------
    cosim.errors.ConfigError
        Bad options or axes, or an experiment too short to estimate from.
    cosim.errors.SimulationError
        The plant failed during an experiment.
    """
    from cosim.identification.experiments import ExperimentSettings
    from cosim.identification.procedure import fmu_source, format_summary, plant_file_source
    from cosim.identification.procedure import identify as run_identification
    from cosim.identification.report import mechanics_estimates, nominal_estimates
    from cosim.values import parse_toml

    if fmu is not None and plant is not None:
        raise ConfigError("give either fmu or plant, not both")
    if fmu is None and plant is None:
        from cosim.bundled_files import bundled_fmu

        fmu = bundled_fmu()
    if timeout_s is not None and not isolate:
        raise ConfigError("--timeout needs --isolate: an FMU that hangs can only be stopped when it runs in its "
                          "own process")
    if timeout_s is not None and not (isinstance(timeout_s, (int, float)) and math.isfinite(timeout_s)
                                      and timeout_s > 0):
        raise ConfigError(f"--timeout must be a positive number of seconds, got {timeout_s!r}")
    names = tuple(a.strip() for a in axes.split(",") if a.strip()) if isinstance(axes, str) else tuple(axes)
    settings = ExperimentSettings(travel_m=travel_m, step_s=step_s, max_steps=max_steps,
                                  excitation_fraction=excitation_fraction,
                                  jog_accel_m_s2=jog_accel_m_s2, loop_bandwidth_Hz=loop_bandwidth_Hz)
    params, prior = dict(params or {}), dict(nominal or {})
    isolation = {"isolate": isolate, "timeout_s": timeout_s}
    opener = (fmu_source(Path(fmu), params, prior, **isolation) if fmu is not None else
              plant_file_source(Path(plant), params, prior, **isolation))
    with opener as source:
        report = run_identification(source, None if out is None else Path(out), names, settings, plot=plot)
        kind = source.kind
    tables = parse_toml(report.toml, Path("identified.toml"), "identified file")
    estimates = {**nominal_estimates(report.results, kind), **mechanics_estimates(report.results)}
    measured = {**tables["nominal"], **tables.get("mechanics", {})}
    uncertainty = {key: None if e is None else float(e.std) for key, e in estimates.items() if key in measured}
    return Identified(nominal=dict(tables["nominal"]), mechanics=dict(tables.get("mechanics", {})),
                      uncertainty=uncertainty, toml=report.toml, out=report.out, simulated_s=report.simulated_s,
                      text=format_summary(report))

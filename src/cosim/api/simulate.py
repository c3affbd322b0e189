"""One closed-loop (or open-loop) run from Python: :func:`simulate` and its :class:`Result`."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cosim.control.controller import Controller
from cosim.errors import ConfigError, SimulationError
from cosim.trajectories.base import Trajectory

if TYPE_CHECKING:
    from cosim.master.runner import RunConfig, RunReport


class Result:
    """The outcome of one run: its time series and its summary.

    Parameters
    ----------
    summary : dict
        The run's ``summary.json``: status, error statistics (in the unit their keys name: ``_mm``, ``_um``), the
        plant, the controller and its parameters, the nominal model, the scenario.
    out : Path or None
        The result folder, or ``None`` for a run that wrote nothing.
    kept_previous : bool
        The run failed before recording a row, and ``out`` still holds the previous result.
    timeseries : mapping, optional
        Column name -> values of a run kept in memory; ``None``: read from ``out`` when asked for.
    """

    def __init__(self, summary: dict[str, Any], out: Path | None = None, kept_previous: bool = False,
                 timeseries: Mapping[str, np.ndarray] | None = None) -> None:
        self.summary = summary
        self.out = out
        self.kept_previous = kept_previous
        self._timeseries = timeseries

    def __repr__(self) -> str:
        where = "in memory" if self.out is None else str(self.out)
        return f"Result({self.status}, {len(self.columns)} columns, {self.summary.get('rows_written', 0)} rows, {where})"

    @property
    def timeseries(self) -> Mapping[str, np.ndarray]:
        """Column name -> values [SI units: s, m, V, ...], the columns and values of ``timeseries.csv``.

        For a run with ``out`` the file is read (``timeseries.csv`` or ``.npy``); a run with
        ``timeseries="none"`` has none.
        """
        if self._timeseries is not None:
            return self._timeseries
        name = self.summary.get("timeseries")
        if self.out is None or name is None or self.kept_previous:
            raise ConfigError("this run kept no time series (it was run with timeseries='none', or it failed "
                              "before its first step)")
        self._timeseries = read_result_timeseries(self.out / name)
        return self._timeseries

    @property
    def status(self) -> str:
        """``completed`` or ``failed``."""
        return self.summary["status"]

    @property
    def ok(self) -> bool:
        """The run completed."""
        return self.status == "completed"

    @property
    def error(self) -> str | None:
        """Why the run stopped early, or ``None``."""
        return self.summary.get("error")

    @property
    def exit_code(self) -> int:
        """The ``cosim run`` exit code of this run (0: completed; :data:`cosim.errors.EXIT_CODES`)."""
        return int(self.summary.get("exit_code", 0))

    @property
    def columns(self) -> list[str]:
        """The recorded column names, ``time`` first."""
        return list(self.summary.get("columns", []))

    def raise_for_status(self) -> Result:
        """Return this result if the run completed; raise :class:`cosim.errors.SimulationError` if it failed
        (the rows recorded before the failure stay in :attr:`timeseries`)."""
        if not self.ok:
            raise SimulationError(str(self.error), last_time_s=self.summary.get("last_time_s"))
        return self

    def to_pandas(self):
        """The time series as a :class:`pandas.DataFrame` indexed by ``time`` [s].

        Raises
        ------
        ImportError
            pandas is not installed.
        """
        pandas = require_pandas("Result.to_pandas", "Result.timeseries has the same columns as numpy arrays")
        return pandas.DataFrame(dict(self.timeseries)).set_index("time")

    def plot(self, title: str | None = None) -> dict[str, Any]:
        """The run's figures, as ``cosim run`` draws them: ``path``, ``tracking_error``, ``contour_error``.

        Parameters
        ----------
        title : str, optional
            Figure title (default: the controller and the scenario).

        Returns
        -------
        dict of str to matplotlib.figure.Figure
            Open figures, e.g. for a notebook.
        """
        from cosim.results.plots import run_figures

        if "x_ref" not in self.timeseries:
            raise ConfigError("an open-loop run has no reference path to plot; plot Result.timeseries yourself")
        if title is None:
            controller = (self.summary.get("controller") or {}).get("name", "open loop")
            title = f"{controller}, {(self.summary.get('scenario') or {}).get('name', '')}".rstrip(", ")
        return run_figures({"actual": self.timeseries}, title)


def read_result_timeseries(path: Path) -> dict[str, np.ndarray]:
    """A run's ``timeseries.csv`` or ``timeseries.npy`` (with its ``.columns.txt``) as column arrays."""
    path = Path(path)
    if path.suffix == ".npy":
        rows = np.load(path)
        names = path.with_suffix(".columns.txt").read_text().split("\n")
        return {name: rows[:, k].copy() for k, name in enumerate(n for n in names if n)}
    from cosim.studies.check.timeseries import read_timeseries

    return read_timeseries(path)


def simulate(*, fmu: str | Path | None = None, plant: str | Path | None = None,
             controller: str | type[Controller] = "ccc_dob", controller_params: Mapping[str, Any] | None = None,
             trajectory: str | Trajectory = "circle", scenario: str = "nominal",
             params: Mapping[str, Any] | None = None, nominal: Mapping[str, Any] | None = None,
             identified: str | Path | None = None, tuned: str | Path | None = None, step_s: float = 1e-3,
             stop_time_s: float | None = None, out: str | Path | None = None,
             controller_sample_time_s: float | None = None, input_csv: str | Path | None = None,
             plot: bool = True, timeseries: str = "csv", isolate: bool = False, timeout_s: float | None = None,
             interface: str | None = None, tolerance: float | None = None,
             max_steps: int | None = None, progress: bool = False) -> Result:
    """Run one co-simulation, as ``cosim run`` does, and return its time series and summary.

    Parameters
    ----------
    fmu : str or Path, optional
        The plant FMU (default: the bundled XY table). Give ``fmu`` or ``plant``, not both.
    plant : str or Path, optional
        A plant description file (a vendor FMU with its signal map and units, see the plant-file guide).
    controller : str or type
        A preset (``"p"``, ``"ccc"``, ``"ccc_dob"``, ``"2dof"``), a path to a ``.py`` file, ``"none"`` for
        open loop, or a :class:`cosim.Controller` subclass.
    controller_params : mapping, optional
        Keyword parameters of the controller (e.g. ``{"tau_s": 0.002}``).
    trajectory : str or Trajectory
        A trajectory spec (``"circle"``, ``"circle:radius=0.01"``, a ``.csv`` or G-code file) or a
        trajectory object (:func:`cosim.trajectories.from_spec`).
    scenario : str
        ``"nominal"``, ``"dc_disturbance"`` or ``"model_error"``.
    params : mapping, optional
        Plant parameters and start values (e.g. ``{"nonlinear": False}``).
    nominal : mapping, optional
        Overrides of the controller's nominal model (``J_x`` [kg m²], ``B_x`` [N m s/rad], ``K_x`` [N m/V], ...)
        and known mechanics (``[mechanics]`` keys).
    identified : str or Path, optional
        An ``identified.toml`` of :func:`cosim.identify`: the controller's nominal model and mechanics.
    tuned : str or Path, optional
        A ``tuned.toml`` of :func:`cosim.tune`: its preset (``controller`` may be left at its default) with its
        tuned parameters (``controller_params`` override them) and its identified model. Not with
        ``identified``.
    step_s : float
        Communication step [s].
    stop_time_s : float, optional
        End of the run [s] (default: one pass of the trajectory; open loop: the FMU's default experiment).
    out : str or Path, optional
        Result folder written as by ``cosim run`` (``timeseries.csv``, ``summary.json``, plots). ``None``:
        nothing is written to disk and the time series is kept in memory.
    controller_sample_time_s : float, optional
        Controller sample time [s], a whole multiple of ``step_s`` (default ``step_s``).
    input_csv : str or Path, optional
        Open-loop inputs in the FMI Cross-Check layout (with ``controller="none"``).
    plot : bool
        With ``out``: write the PNG plots.
    timeseries : str
        With ``out``: ``"csv"``, ``"npy"`` or ``"none"``.
    isolate : bool
        Run the FMU in a child process, so that its crash or hang becomes a failed run.
    timeout_s : float, optional
        With ``isolate``: wall-clock limit of the run [s].
    interface : {"cs", "me"}, optional
        ``"me"`` runs a Model Exchange interface although the FMU has Co-Simulation too (default: CS where there
        is one).
    tolerance : float, optional
        Relative tolerance of the Model Exchange solver (default 1e-6).
    max_steps : int, optional
        Allow a run of more than 10^8 communication steps (up to this many).
    progress : bool
        Draw a progress bar on standard error (on a terminal, for runs longer than 2 s).

    Returns
    -------
    Result
        A run that failed after its first step is returned too, with its rows so far
        (``result.ok`` is false; :meth:`Result.raise_for_status` raises).

    Raises
    ------
    cosim.errors.CosimError
        A problem found before the first step: a bad option (:class:`~cosim.errors.ConfigError`), FMU file,
        variable, or result folder; each subclass carries its exit code.
    """
    from cosim.master.runner import run

    config = run_config(fmu=fmu, plant=plant, controller=controller, controller_params=controller_params,
                        trajectory=trajectory, scenario=scenario, params=params, nominal=nominal,
                        identified=identified, tuned=tuned, step_s=step_s, stop_time_s=stop_time_s, out=out,
                        controller_sample_time_s=controller_sample_time_s, input_csv=input_csv, plot=plot,
                        timeseries_format=timeseries, isolate=isolate, timeout_s=timeout_s, max_steps=max_steps,
                        interface=interface, tolerance=tolerance,
                        progress=progress)
    return result_of(run(config))


def run_config(*, fmu: str | Path | None = None, plant: str | Path | None = None,
               tuned: str | Path | None = None, **fields: Any) -> RunConfig:
    """The :class:`~cosim.master.runner.RunConfig` of :func:`simulate`'s keyword arguments.

    Raises
    ------
    cosim.errors.ConfigError
        Both ``fmu`` and ``plant``, or a controller that is neither a name, a path nor a ``Controller`` subclass.
    """
    from cosim.master.runner import RunConfig

    if tuned is not None:
        fields["tuned"] = Path(tuned)
    if fmu is not None and plant is not None:
        raise ConfigError("give either fmu or plant (the plant file names its FMUs), not both")
    controller = fields.get("controller")
    if not isinstance(controller, (str, Path, type)):
        raise ConfigError(f"controller must be a preset name, a path to a .py file, 'none' or a cosim.Controller "
                          f"subclass, got {type(controller).__name__} {controller!r}")
    if isinstance(controller, Path):
        fields["controller"] = str(controller)
    for name in ("params", "controller_params", "nominal"):
        fields[name] = dict(fields.get(name) or {})
    for name in ("identified", "input_csv", "out"):
        if fields.get(name) is not None:
            fields[name] = Path(fields[name])
    if fmu is not None:
        fields["fmu"] = Path(fmu)
    if plant is not None:
        fields["plant"] = Path(plant)
    return RunConfig(**fields)


def result_of(report: RunReport) -> Result:
    """The :class:`Result` of a runner's :class:`~cosim.master.runner.RunReport`."""
    from cosim.results.files import jsonable

    return Result(jsonable(report.summary), out=report.out, kept_previous=report.kept_previous,
                  timeseries=report.timeseries)


def require_pandas(what: str, instead: str) -> Any:
    """The pandas module, or an ImportError naming ``what`` needs it and what to use ``instead``."""
    try:
        import pandas
    except ImportError as exc:
        raise ImportError(f"{what} needs pandas (python -m pip install pandas); {instead}") from exc
    return pandas

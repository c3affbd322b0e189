"""Studies from Python: the ISO 230-4 circular test (:func:`circular_test`) and parameter sweeps (:func:`sweep`)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.api.simulate import run_config
from cosim.control.controller import Controller
from cosim.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class CircularTestResult:
    """The outcome of :func:`circular_test`.

    Attributes
    ----------
    figures : dict
        ``circular_test.json``: the ISO 230-4 figures of the tool point [µm] (``circular_deviation_cw_um``,
        ``bidirectional_circular_deviation_um``, ``circular_hysteresis_um``, ...), the ballbar diagnostics
        (backlash [µm], squareness [µm/m], servo mismatch [ms], ...), the same for the feedback signals under
        ``feedback``, and the test's set-up under ``test``.
    out : Path or None
        The test's folder, or ``None`` for a test that wrote nothing.
    exit_code : int
        The ``cosim circular-test`` exit code (0: completed; else that of the failed run).
    traces : dict
        View (``"tool_point"``, ``"feedback"``) -> the evaluated revolutions of each direction
        (:class:`cosim.metrics.circular.CircleTrace`: time [s], x, y [m]).
    nominal_circle : Circle
        The programmed circle (centre and radius [m]).
    """

    figures: dict[str, Any]
    out: Path | None
    exit_code: int = 0
    traces: dict[str, Any] = dataclasses.field(default_factory=dict, repr=False)
    nominal_circle: Any = dataclasses.field(default=None, repr=False)

    @property
    def status(self) -> str:
        """``completed`` or ``failed``."""
        return self.figures.get("status", "failed")

    @property
    def ok(self) -> bool:
        """Every run completed and was evaluated."""
        return self.status == "completed"

    @property
    def error(self) -> str | None:
        """Why the test failed, or ``None``."""
        return self.figures.get("error")

    def table(self) -> str:
        """The figures of both views as the text table ``cosim circular-test`` prints."""
        from cosim.studies.circular_test import format_table

        return format_table(self.figures)

    def plot(self, view: str = "tool_point", scale_um: float | None = None):
        """The polar plot of the radial deviation, CW and CCW overlaid, as ``polar.png``.

        Parameters
        ----------
        view : str
            ``"tool_point"`` (the ballbar's view) or ``"feedback"`` (the position feedback).
        scale_um : float, optional
            Radial deviation per division [µm]; ``None``: chosen from the data.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from cosim.results.plots_polar import polar_figure

        if view not in ("tool_point", "feedback"):
            raise ConfigError(f"view must be 'tool_point' or 'feedback', got {view!r}")
        if not self.ok:
            raise ConfigError(f"the circular test did not complete ({self.error}); there is nothing to plot")
        figures = self.figures if view == "tool_point" else self.figures["feedback"]
        test = self.figures["test"]
        title = f"{view.replace('_', ' ')}: R {test['radius_mm']:g} mm, F {test['feed_mm_s']:g} mm/s"
        fig, _ = polar_figure(self.traces[view], self.nominal_circle, title, figures, scale_um)
        return fig


def circular_test(*, fmu: str | Path | None = None, plant: str | Path | None = None,
                  controller: str | type[Controller] = "ccc_dob", controller_params: Mapping[str, Any] | None = None,
                  scenario: str = "nominal", params: Mapping[str, Any] | None = None,
                  nominal: Mapping[str, Any] | None = None, identified: str | Path | None = None,
                  tuned: str | Path | None = None, radius_m: float = 0.02,
                  centre_m: tuple[float, float] = (0.0, 0.0), feed_m_s: float = 0.05, accel_m_s2: float = 5.0, jerk_m_s3: float | str | None = None, start_angle_deg: float = 0.0,
                  run_in_deg: float = 360.0, revolutions: int = 1, directions: Sequence[str] = ("cw", "ccw"),
                  cyclic_period_m: float | None = None, polar_scale_um: float | None = None, step_s: float = 1e-3,
                  controller_sample_time_s: float | None = None, out: str | Path | None = None,
                  plot: bool = True, isolate: bool = False, timeout_s: float | None = None,
                  progress: bool = False, max_steps: int | None = None) -> CircularTestResult:
    """The ISO 230-4 circular test with ballbar diagnostics, as ``cosim circular-test`` runs it.

    Each direction is one closed-loop run of the circle: at rest at the start point, the feed ramps up, a
    run-in arc lets the start transient settle, then whole revolutions at the programmed feed are evaluated.

    Parameters
    ----------
    fmu, plant, controller, controller_params, scenario, params, nominal, identified, tuned
        The plant and the controller, as for :func:`cosim.simulate`.
    radius_m : float
        Radius of the programmed circle [m].
    centre_m : tuple of float
        Its centre [m].
    feed_m_s : float
        Programmed feed [m/s].
    accel_m_s2 : float
        Path acceleration of the feed ramp [m/s²]; feed²/radius must stay below it.
    jerk_m_s3 : float or str, optional
        Jerk limit of the feed ramp [m/s³], ``"none"`` for none (default: the trajectories' default).
    start_angle_deg : float
        Polar angle of the start point [deg].
    run_in_deg : float
        Arc travelled before the evaluation starts [deg].
    revolutions : int
        Whole revolutions evaluated per direction.
    directions : sequence of str
        ``"cw"``, ``"ccw"`` or both (hysteresis, squareness and servo mismatch need both).
    cyclic_period_m : float, optional
        Period of the cyclic error looked for along each axis [m] (default: the nominal screw lead).
    polar_scale_um : float, optional
        Radial deviation per division of the written polar plot [µm].
    step_s : float
        Communication step [s].
    controller_sample_time_s : float, optional
        Controller sample time [s], a whole multiple of ``step_s``.
    out : str or Path, optional
        The test's folder (``circular_test.json``, the polar plots, one sub-folder per direction); ``None``:
        nothing is written.
    plot : bool
        With ``out``: write the PNG plots.
    isolate : bool
        Run the FMU in a child process.
    timeout_s : float, optional
        With ``isolate``: wall-clock limit of each run [s].
    progress : bool
        Draw the test's progress bar on standard error (on a terminal, for tests longer than 2 s).
    max_steps : int, optional
        Allow a test of more than 10^7 communication steps, all directions together (up to this many).

    Returns
    -------
    CircularTestResult
        Also for a test whose run failed (``result.ok`` is false and ``result.error`` says why).

    Raises
    ------
    cosim.errors.CosimError
        A set-up that cannot be a circular test, or a problem found before the first step of a run.
    """
    from cosim.studies.circular_test import CircularTest, run_circular_test

    run = run_config(fmu=fmu, plant=plant, controller=controller, controller_params=controller_params,
                     scenario=scenario, params=params, nominal=nominal, identified=identified, tuned=tuned,
                     step_s=step_s,
                     controller_sample_time_s=controller_sample_time_s, plot=plot, isolate=isolate,
                     timeout_s=timeout_s, progress=progress, max_steps=max_steps)
    test = CircularTest(run=run, out=None if out is None else Path(out), radius_m=radius_m,
                        centre_m=(float(centre_m[0]), float(centre_m[1])), feed_m_s=feed_m_s, accel_m_s2=accel_m_s2,
                        jerk_m_s3=jerk_m_s3, start_angle_deg=start_angle_deg, run_in_deg=run_in_deg,
                        revolutions=revolutions, directions=_directions(directions),
                        cyclic_period_m=cyclic_period_m, polar_scale_um=polar_scale_um)
    report = run_circular_test(test)
    return CircularTestResult(figures=report.result, out=report.out, exit_code=report.exit_code,
                              traces=report.traces, nominal_circle=test.nominal)


def _directions(directions: Sequence[str] | str) -> tuple[str, ...]:
    """``"cw,ccw"`` or ``("cw", "ccw")`` -> ``("cw", "ccw")``."""
    items = directions.split(",") if isinstance(directions, str) else directions
    return tuple(d.strip().lower() for d in items if d.strip())


@dataclasses.dataclass(frozen=True)
class SweepResult:
    """The table of a sweep: one row per point, in the order of the points.

    Attributes
    ----------
    rows : list of dict
        Per point: ``index``, the swept values, ``status``, ``error``, the error metrics of ``summary.json``
        [mm] (``contour_error_mean_mm``, ...), ``steps``, ``wall_time_s``, ``run_wall_s`` [s].
    out : Path
        The sweep's folder (``sweep.csv``, ``summary.json``, the plot).
    """

    rows: list[dict[str, Any]]
    out: Path

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """Column name -> values of every row (numbers as float arrays, ``nan`` where a point has none; text as
        object arrays)."""
        names: list[str] = []
        for row in self.rows:
            names += [k for k in row if k not in names]
        table = {}
        for name in names:
            values = [row.get(name) for row in self.rows]
            numeric = all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in values)
            table[name] = (np.array([np.nan if v is None else v for v in values], dtype=float) if numeric
                           else np.array(values, dtype=object))
        return table

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The rows of the points that did not complete."""
        return [row for row in self.rows if row.get("status") != "completed"]

    @property
    def ok(self) -> bool:
        """Every point completed."""
        return not self.failed

    def to_pandas(self):
        """The table as a :class:`pandas.DataFrame` (one row per point).

        Raises
        ------
        ImportError
            pandas is not installed.
        """
        from cosim.api.simulate import require_pandas

        return require_pandas("SweepResult.to_pandas", "SweepResult.columns has the same table as numpy arrays"
                              ).DataFrame(self.rows)

    def __len__(self) -> int:
        return len(self.rows)


def sweep(*, grid: Mapping[str, Sequence[Any] | str] | Sequence[str] | None = None,
          random: Mapping[str, str] | Sequence[str] | None = None,
          samples: int = 64, seed: int = 0, fmu: str | Path | None = None, plant: str | Path | None = None,
          controller: str = "ccc_dob", controller_params: Mapping[str, Any] | None = None,
          trajectory: str = "circle", scenario: str = "nominal", params: Mapping[str, Any] | None = None,
          nominal: Mapping[str, Any] | None = None, tuned: str | Path | None = None, step_s: float = 1e-3,
          stop_time_s: float | None = None, workers: int | None = None, scheduler: str | None = None,
          keep_timeseries: bool = False, timeout_s: float | None = None, max_points: int | None = None,
          out: str | Path = "results/sweep", progress: bool = False, run_options: Mapping[str, Any] | None = None,
          plot: bool = True, parquet: bool = False) -> SweepResult:
    """A grid or seeded Monte-Carlo study over parameters, run in parallel, as ``cosim sweep`` runs it.

    Swept names: ``plant.NAME``, ``controller.NAME``, ``nominal.NAME`` (a plant parameter or constant input, a
    controller parameter, a nominal-model value), ``J_scale`` and ``B_scale`` (the plant's J and B as multiples
    of the nominal model), ``feed`` [m/s] and ``scenario``.

    Parameters
    ----------
    grid : mapping or sequence of str, optional
        Name -> values (a sequence, or the text of ``--grid``: ``"v1,v2"`` or ``"start:stop:count"``), or the
        ``--grid`` texts themselves (``["J_scale=0.8,1.2"]``); the points are every combination.
    random : mapping or sequence of str, optional
        Name -> distribution (``"uniform:a:b"`` or ``"normal:mean:std"``), or the ``--random`` texts;
        ``samples`` points drawn with ``seed``. Give ``grid`` or ``random``.
    samples : int
        Monte-Carlo sample count.
    seed : int
        Monte-Carlo seed.
    fmu, plant, controller, controller_params, trajectory, scenario, params, nominal, tuned, step_s, stop_time_s
        The base run of every point, as for :func:`cosim.simulate` (``controller`` a preset or a ``.py`` file:
        the points run in worker processes).
    workers : int, optional
        Local worker processes (default: one per core). ``0`` runs the points in this process, one after the
        other: no worker to start, but a crash of an FMU's native code ends the sweep (no ``timeout_s`` then).
    scheduler : str, optional
        Address of a Dask scheduler instead of local workers.
    keep_timeseries : bool
        Write every point's ``timeseries.csv`` under ``out/runs/``.
    timeout_s : float, optional
        End a point that runs longer than this [s] (recorded as ``timed out``).
    max_points : int, optional
        Allow more than 100000 points (up to this many).
    out : str or Path
        The sweep's folder: ``sweep.csv`` grows as points finish (a sweep always writes it).
    progress : bool
        Draw the progress display on standard error.
    run_options : mapping, optional
        Further fields of every point's run (:class:`cosim.master.runner.RunConfig`, e.g. ``{"isolate": True}``);
        they override the arguments above.
    plot : bool
        Draw ``sweep_contour_error_mean_um.png``.
    parquet : bool
        Write ``sweep.parquet`` beside ``sweep.csv`` (needs pyarrow).

    Returns
    -------
    SweepResult
        Failed points are rows with their status and error, not exceptions.

    Raises
    ------
    cosim.errors.ConfigError
        Bad names, values or options (before any point runs).
    """
    from cosim.studies.sweep import grid_points, monte_carlo_points, parse_axis, parse_distribution
    from cosim.studies.sweep.points import check_points, plant_model
    from cosim.studies.sweep.study import sweep as run_sweep

    if grid and random:
        raise ConfigError("give grid={name: values} or random={name: distribution}, not both")
    if not grid and not random:
        raise ConfigError("the sweep varies nothing: give --grid NAME=VALUES (grid=) or --random NAME=DIST "
                          "(random=); without them every point is the same run, which `cosim run` makes once")
    if workers is not None and workers < 0:
        raise ConfigError(f"workers must be 0 (in this process) or more, got {workers}")
    if max_points is not None and max_points < 1:
        raise ConfigError(f"max_points must be at least 1, got {max_points}")
    fields = dict(fmu=fmu, plant=plant, controller=controller, controller_params=controller_params,
                  trajectory=trajectory, scenario=scenario, params=params, nominal=nominal, tuned=tuned,
                  step_s=step_s, stop_time_s=stop_time_s)
    base = run_config(**{**fields, **(run_options or {})})
    if grid:
        texts = ([f"{name}={_grid_text(values)}" for name, values in grid.items()] if isinstance(grid, Mapping)
                 else list(grid))
        points = grid_points([parse_axis(text, max_points) for text in texts], max_points)
    else:
        texts = ([f"{name}={text}" for name, text in random.items()] if isinstance(random, Mapping)
                 else list(random or ()))
        points = monte_carlo_points([parse_distribution(text) for text in texts], samples, seed, max_points)
    check_points(base, points, plant_model(base.plant) if base.plant is not None else None)
    rows = run_sweep(base, points, Path(out), workers=workers, scheduler=scheduler, keep_timeseries=keep_timeseries,
                     progress=progress, timeout_s=timeout_s, plot=plot, parquet=parquet)
    return SweepResult(rows=rows, out=Path(out))


def _grid_text(values: Sequence[Any] | str) -> str:
    """The ``--grid`` text of a grid axis's values."""
    if isinstance(values, str):
        return values
    return ",".join(repr(v) if isinstance(v, float) else str(v) for v in values)

"""``cosim circular-test``: the ISO 230-4 circular test with ballbar diagnostics.

Each direction (CW, CCW) is one closed-loop run of a circle in the XY plane: at rest at the start point, the feed
ramps up, a run-in arc lets the start transient settle, then whole revolutions at the programmed feed are
evaluated. The figures come from two views: the tool point (the ballbar's view: ``x_true, y_true`` when the plant
outputs them) and the feedback signals (``x, y``, ISO 230-4 Annex E). ``docs/circular-test.md`` explains the
figures, the diagnostics and the output folder.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cosim.errors import ConfigError, CosimError
from cosim.master.runner import RunConfig, RunReport, check_options, check_step_budget, run
from cosim.metrics.circular import Circle, CircleTrace, diagnose, iso_230_4, polar
from cosim.results.files import write_json_atomic
from cosim.results.folder import ResultFolder

#: Default radius [m], feed [m/s], path acceleration [m/s^2], run-in arc [deg] and start dwell [s].
#: The most communication steps a circular test takes (all directions) without ``--max-steps``: the default
#: test takes about 20 000; 10^7 write about 3 GB of timeseries.csv.
MAX_STEPS = 10_000_000
#: The option of each set-up field, with the factor from the field's SI unit to the option's.
OPTIONS = {"radius_m": ("--radius-mm", 1e3, "mm"), "feed_m_s": ("--feed-mm-s", 1e3, "mm/s"),
           "accel_m_s2": ("--accel", 1.0, "m/s²")}
DEFAULT_RADIUS_M = 0.02
DEFAULT_FEED_M_S = 0.05
DEFAULT_ACCEL_M_S2 = 5.0
DEFAULT_RUN_IN_DEG = 360.0
DEFAULT_DWELL_S = 0.2
DIRECTIONS = ("cw", "ccw")
#: Keys of ``circular_test.json`` that every view has (the ISO figures and the main diagnostics).
VIEW_KEYS = ("circular_deviation_cw_um", "circular_deviation_ccw_um", "bidirectional_circular_deviation_um",
             "radial_deviation_um", "circular_hysteresis_um", "squareness_um_per_m", "backlash_x_um",
             "backlash_y_um", "servo_mismatch_ms")


@dataclasses.dataclass
class CircularTest:
    """The set-up of a circular test (the plant, controller and run options are in ``run``).

    Attributes
    ----------
    run : RunConfig
        Plant, controller, scenario, step, parameters; its ``trajectory``, ``stop_time_s`` and ``out`` are set
        per direction.
    out : Path or None
        The test's folder: ``circular_test.json``, the polar plots, one sub-folder per direction; ``None``:
        nothing is written (the runs are kept in memory).
    radius_m, centre_m : float, tuple of float
        The programmed circle [m].
    feed_m_s : float
        Programmed feed [m/s].
    accel_m_s2 : float
        Path acceleration of the feed ramp [m/s^2]; the centripetal acceleration feed²/radius must stay below it.
    jerk_m_s3 : float, str or None
        Jerk limit of the feed ramp [m/s^3], ``"none"`` for none; ``None``: the trajectories' default.
    start_angle_deg : float
        Polar angle of the start point [deg].
    run_in_deg : float
        Arc travelled before the evaluation starts (it must hold the feed ramp) [deg].
    revolutions : int
        Whole revolutions evaluated per direction.
    directions : tuple of str
        ``"cw"``, ``"ccw"`` or both (the default; hysteresis, squareness and servo mismatch need both).
    cyclic_period_m : float or None
        Period along each axis of the cyclic error looked for [m]; ``None``: the nominal screw lead.
    polar_scale_um : float or None
        Radial deviation per division of the polar plot [µm]; ``None``: chosen from the data.
    """

    run: RunConfig
    out: Path | None = Path("results/circular-test")
    radius_m: float = DEFAULT_RADIUS_M
    centre_m: tuple[float, float] = (0.0, 0.0)
    feed_m_s: float = DEFAULT_FEED_M_S
    accel_m_s2: float = DEFAULT_ACCEL_M_S2
    jerk_m_s3: float | str | None = None
    start_angle_deg: float = 0.0
    run_in_deg: float = DEFAULT_RUN_IN_DEG
    revolutions: int = 1
    directions: tuple[str, ...] = DIRECTIONS
    dwell_s: float = DEFAULT_DWELL_S
    cyclic_period_m: float | None = None
    polar_scale_um: float | None = None

    def validate(self) -> None:
        """Raise :class:`ConfigError` for a set-up that cannot be a circular test."""
        check_options(self.run)
        for name, (option, factor, unit) in OPTIONS.items():
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                shown = f"{value * factor:g}" if isinstance(value, (int, float)) else repr(value)
                raise ConfigError(f"circular test: {option} must be a positive number of {unit}, got {shown}")
        if not (math.isfinite(self.run_in_deg) and 0 <= self.run_in_deg <= 3600):
            raise ConfigError(f"circular test: the run-in arc must be 0 to 3600 deg, got {self.run_in_deg!r}")
        if not (isinstance(self.revolutions, int) and 1 <= self.revolutions <= 100):
            raise ConfigError(f"circular test: revolutions must be a whole number 1 to 100, got {self.revolutions!r}")
        unknown = [d for d in self.directions if d not in DIRECTIONS]
        if unknown or not self.directions or len(set(self.directions)) != len(self.directions):
            raise ConfigError(f"circular test: directions must be cw, ccw or both, got {','.join(self.directions)}")
        if self.cyclic_period_m is not None and not (math.isfinite(self.cyclic_period_m)
                                                     and self.cyclic_period_m > 0):
            raise ConfigError(f"circular test: the cyclic-error period must be > 0, got {self.cyclic_period_m!r}")
        if self.polar_scale_um is not None and not (math.isfinite(self.polar_scale_um) and self.polar_scale_um > 0):
            raise ConfigError(f"circular test: the polar scale must be > 0 µm, got {self.polar_scale_um!r}")
        if not self.run.closed_loop:
            raise ConfigError("circular test: it needs a controller (--controller none runs open loop)")

    @property
    def nominal(self) -> Circle:
        return Circle(float(self.centre_m[0]), float(self.centre_m[1]), float(self.radius_m))

    def trajectory_spec(self, direction: str) -> str:
        cx, cy = self.centre_m
        return (f"circle:radius={self.radius_m!r},cx={float(cx)!r},cy={float(cy)!r},"
                f"start_angle_deg={float(self.start_angle_deg)!r},direction={direction},feed={self.feed_m_s!r},"
                f"accel={self.accel_m_s2!r},dwell={self.dwell_s!r}"
                + ("" if self.jerk_m_s3 is None else f",jerk={self.jerk_m_s3!r}".replace("'", "")))

    @property
    def jerk_used_m_s3(self) -> float | None:
        """The jerk limit the runs use [m/s^3]: the one given, else the trajectories' default; ``None``: none."""
        from cosim.trajectories.shapes import DEFAULT_JERK_M_S3

        if self.jerk_m_s3 is None:
            return DEFAULT_JERK_M_S3
        return None if isinstance(self.jerk_m_s3, str) else float(self.jerk_m_s3)

    def describe(self) -> dict:
        return {"standard": "ISO 230-4 circular test", "plane": "XY (G17)", "radius_mm": self.radius_m * 1e3,
                "centre_mm": [c * 1e3 for c in self.centre_m], "feed_mm_s": self.feed_m_s * 1e3,
                "feed_mm_min": self.feed_m_s * 6e4, "accel_m_s2": self.accel_m_s2,
                "jerk_m_s3": self.jerk_used_m_s3,
                "start_angle_deg": self.start_angle_deg, "run_in_deg": self.run_in_deg,
                "revolutions": self.revolutions, "directions": list(self.directions), "dwell_s": self.dwell_s}


@dataclasses.dataclass
class EvaluationWindow:
    """When the evaluated revolutions of one direction start and end [s]."""

    start_s: float
    end_s: float


def evaluation_window(test: CircularTest, direction: str) -> EvaluationWindow:
    """The times at which the run-in arc ends and the evaluated revolutions end, for one direction.

    Raises
    ------
    ConfigError
        The feed is capped by the centripetal acceleration, or the run-in arc ends before the feed is steady.
    """
    from cosim.trajectories import from_spec

    trajectory = from_spec(test.trajectory_spec(direction))
    cap = float(trajectory.feed_limits_m_s[0])
    if cap < test.feed_m_s * (1 - 1e-9):
        raise ConfigError(f"circular test: at {test.feed_m_s * 1e3:g} mm/s on a {test.radius_m * 1e3:g} mm radius "
                          f"the centripetal acceleration is {test.feed_m_s ** 2 / test.radius_m:.3g} m/s², above "
                          f"--accel {test.accel_m_s2:g} m/s², so the feed would be capped at {cap * 1e3:.4g} mm/s; "
                          f"raise --accel to at least {test.feed_m_s ** 2 / test.radius_m:.3g}")
    profile = trajectory.profile
    run_in_m = math.radians(test.run_in_deg) * test.radius_m
    ramp_end_s = test.dwell_s + test.feed_m_s / test.accel_m_s2 + 2 * profile.smoothing_s
    ramp_m = float(profile.evaluate(np.array([ramp_end_s])).s[0])
    if run_in_m < ramp_m * (1 + 1e-9):
        raise ConfigError(f"circular test: the run-in arc of {test.run_in_deg:g} deg ({run_in_m * 1e3:.4g} mm) ends "
                          f"before the feed ramp ({ramp_m * 1e3:.4g} mm at {test.accel_m_s2:g} m/s²); give "
                          f"--run-in-deg of at least {math.degrees(ramp_m / test.radius_m):.4g}")
    start_s = ramp_end_s + (run_in_m - ramp_m) / test.feed_m_s
    end_s = start_s + 2 * math.pi * test.radius_m * test.revolutions / test.feed_m_s
    return EvaluationWindow(start_s, end_s)


# -- the test --------------------------------------------------------------------------------------
@dataclasses.dataclass
class CircularTestReport:
    """What :func:`run_circular_test` did: the JSON it wrote, the exit code and the evaluated revolutions."""

    result: dict[str, Any]
    out: Path | None
    exit_code: int
    #: View (``tool_point``, ``feedback``) -> the evaluated revolutions of each direction [m].
    traces: dict[str, list[CircleTrace]] = dataclasses.field(default_factory=dict)


def run_circular_test(test: CircularTest) -> CircularTestReport:
    """Run the circular test and write its folder (``circular_test.json``, polar plots, ``cw/``, ``ccw/``).

    The folder is built beside ``test.out`` and put in its place when done (:class:`ResultFolder`), so
    ``test.out`` holds either the previous complete result or this test's files, never a mix; a test that fails
    keeps the runs done so far and its ``circular_test.json`` says what failed.

    Raises
    ------
    ConfigError
        A bad set-up.
    OutputError
        ``test.out`` is unusable or being written by another process (exit codes 12, 13).
    CosimError
        Problems found before the first step of a run (bad FMU, variable, option).
    """
    test.validate()
    windows = {d: evaluation_window(test, d) for d in test.directions}
    step = test.run.step_s
    check_step_budget(sum(math.ceil(w.end_s / step - 1e-9) + 1 for w in windows.values()), test.run.max_steps,
                      MAX_STEPS, f"the circular test ({', '.join(test.directions)})",
                      "give a smaller --radius-mm (it is in mm), a higher --feed-mm-s, fewer --revolutions, a "
                      "shorter --run-in-deg or a longer --step")
    result: dict[str, Any] = {"status": "running", "test": test.describe()}
    traces: dict[str, list[CircleTrace]] = {}
    if test.out is None:
        exit_code = _run_and_evaluate(test, None, windows, result, traces)
        return CircularTestReport(result, None, exit_code, traces)
    with ResultFolder(test.out, command="circular-test") as folder:
        try:
            exit_code = _run_and_evaluate(test, folder.staging, windows, result, traces)
        except BaseException as exc:
            if any((folder.staging / d).exists() for d in test.directions):  # keep what ran, say what failed
                result.update(status="failed", error=f"{type(exc).__name__}: {exc}")
                write_json_atomic(folder.staging / "circular_test.json", result)
                folder.commit()
            raise  # nothing ran: the previous result stays
        write_json_atomic(folder.staging / "circular_test.json", result)
        folder.commit()
    return CircularTestReport(result, Path(test.out), exit_code, traces)


def _run_and_evaluate(test: CircularTest, staging: Path | None, windows: dict[str, EvaluationWindow],
                      result: dict[str, Any], traces_by_view: dict[str, list[CircleTrace]]) -> int:
    """Run each direction, evaluate both views into ``result`` and ``traces_by_view``; write the direction
    tables and plots into ``staging`` (``None``: write nothing)."""
    from cosim.results.progress import Progress

    stages = len(test.directions) + 1 + (0 if staging is None else 1 + (2 if test.run.plot else 0))
    with Progress(stages, "circular-test", unit="stage", enabled=test.run.progress) as bar:
        return _stages(test, staging, windows, result, traces_by_view, bar)


def _stages(test: CircularTest, staging: Path | None, windows: dict[str, EvaluationWindow], result: dict[str, Any],
            traces_by_view: dict[str, list[CircleTrace]], bar) -> int:
    """The runs, the evaluation, the tables and the plots of :func:`_run_and_evaluate`, each a stage of ``bar``."""
    reports: dict[str, RunReport] = {}
    result["runs"] = {}
    for direction in test.directions:
        window = windows[direction]
        step = test.run.step_s
        config = dataclasses.replace(test.run, trajectory=test.trajectory_spec(direction),
                                     out=None if staging is None else staging / direction,
                                     stop_time_s=math.ceil(window.end_s / step - 1e-9) * step + step,
                                     timeseries_format="csv", progress=False)  # the test's bar shows it
        report = run(config)
        bar.advance(run=direction)
        reports[direction] = report
        result["runs"][direction] = {"folder": direction, "status": report.summary.get("status"),
                                     "evaluated_from_s": window.start_s, "evaluated_to_s": window.end_s,
                                     "contour_error_mean_um": report.summary.get("contour_error_mean_um"),
                                     "contour_error_max_um": report.summary.get("contour_error_max_um")}
        if report.exit_code != 0:
            result.update(status="failed", exit_code=report.exit_code,
                          error=f"the {direction.upper()} run failed: {report.summary.get('error')}")
            return report.exit_code
    first = reports[test.directions[0]].summary
    result["controller"] = first.get("controller")
    result["scenario"] = first.get("scenario")
    result["parameters"] = first.get("parameters")
    data = {d: _read(staging / d / "timeseries.csv" if staging is not None else reports[d].timeseries, windows[d])
            for d in test.directions}
    has_tool_point = all("x_true" in columns and "y_true" in columns for columns in data.values())
    cyclic = test.cyclic_period_m if test.cyclic_period_m is not None else _nominal_lead_m(first)
    views = {"tool_point": ("x_true", "y_true") if has_tool_point else ("x", "y"), "feedback": ("x", "y")}
    evaluated = {}
    for view, (xc, yc) in views.items():
        traces = [CircleTrace(data[d]["time"], data[d][xc], data[d][yc], 1 if d == "ccw" else -1, test.feed_m_s)
                  for d in test.directions]
        evaluated[view] = (traces, _view(traces, test.nominal, cyclic))
        traces_by_view[view] = traces
    result.update(status="completed", exit_code=0,
                  tool_point_source=("x_true, y_true (the plant's tool point)" if has_tool_point else
                                     "x, y: the plant outputs no x_true, y_true, so the tool-point figures are "
                                     "those of the feedback signals"))
    result.update(evaluated["tool_point"][1])
    result["feedback"] = {"source": "x, y (the position feedback, ISO 230-4 Annex E)", **evaluated["feedback"][1]}
    bar.advance(evaluated="ISO 230-4 and diagnostics")
    if staging is None:
        return 0
    for direction in test.directions:
        _write_direction_csv(staging / direction / "circular.csv", data[direction], test.nominal, has_tool_point)
    bar.advance(written="circular.csv")
    if test.run.plot:
        from cosim.results.plots_polar import plot_polar

        label = ", ".join(str(x) for x in (test.run.controller, test.run.scenario))
        result["plots"] = []
        for view, name in (("tool_point", "polar.png"), ("feedback", "polar_feedback.png")):
            traces, figures = evaluated[view]
            title = (f"{'tool point' if view == 'tool_point' and has_tool_point else 'feedback'}: {label}, "
                     f"R {test.radius_m * 1e3:g} mm, F {test.feed_m_s * 1e3:g} mm/s")
            scale = plot_polar(traces, test.nominal, staging / name, title, figures, test.polar_scale_um)
            result["plots"].append({"file": name, "view": view, "um_per_division": scale})
            bar.advance(plot=name)
    return 0


def _view(traces: Sequence[CircleTrace], nominal: Circle, cyclic_period_m: float | None) -> dict[str, Any]:
    figures = iso_230_4(traces, nominal)
    figures.update(diagnose(traces, nominal, cyclic_period_m).to_dict())
    return figures


def flat_figures(result: dict[str, Any]) -> dict[str, Any]:
    """The numbers of a ``circular_test.json`` in one flat mapping (what ``cosim check`` limits name): the
    tool-point figures under their keys, the feedback ones as ``feedback_KEY``, and each reversal spike as
    ``spike_DIRECTION_AXIS_ANGLE_height_um`` (and ``feedback_spike_...``). A diagnostic that was not resolved
    maps to the reason, a string."""
    flat: dict[str, Any] = {}
    for prefix, figures in (("", result), ("feedback_", result.get("feedback") or {})):
        for key, value in figures.items():
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                flat[prefix + key] = float(value)
        for key, reason in (figures.get("not_resolved") or {}).items():
            flat[prefix + key] = f"not resolved: {reason}"
        for direction, spikes in (figures.get("spikes") or {}).items():
            for spike in spikes:
                name = f"{prefix}spike_{direction}_{spike['axis']}_{spike['angle_deg']:g}"
                flat[f"{name}_height_um"] = spike["height_um"]
                flat[f"{name}_length_ms"] = spike["length_ms"]
    flat.pop("exit_code", None)
    return flat


def _nominal_lead_m(summary: dict) -> float | None:
    nominal = summary.get("nominal_model") or {}
    lead = nominal.get("lead_m_per_rad")
    return 2 * math.pi * float(lead) if isinstance(lead, (int, float)) and lead > 0 and lead != 1.0 else None


def _read(source: Path | dict[str, np.ndarray], window: EvaluationWindow) -> dict[str, np.ndarray]:
    """The evaluated samples of a run's ``timeseries.csv`` (or its columns in memory)."""
    from cosim.results.plots import read_timeseries

    path = source if isinstance(source, Path) else "the run"
    columns = read_timeseries(source, ("time", "x_ref", "y_ref", "x", "y", "x_true", "y_true"))
    t = columns["time"]
    inside = (t >= window.start_s - 1e-9) & (t < window.end_s - 1e-9)
    if inside.sum() < 16:
        raise CosimError(f"{path}: only {int(inside.sum())} samples between {window.start_s:g} and "
                         f"{window.end_s:g} s; use a smaller --step or a longer test")
    return {name: values[inside] for name, values in columns.items()}


def _write_direction_csv(path: Path, data: dict[str, np.ndarray], nominal: Circle, has_tool_point: bool) -> None:
    centre = (nominal.centre_x_m, nominal.centre_y_m)
    angle, r_fb = polar(data["x"], data["y"], centre)
    columns = {"time": data["time"], "angle_deg": np.degrees(angle)}
    if has_tool_point:
        angle_tool, r_tool = polar(data["x_true"], data["y_true"], centre)
        columns["angle_tool_point_deg"] = np.degrees(angle_tool)
        columns["radial_deviation_tool_point_um"] = (r_tool - nominal.radius_m) * 1e6
    columns["radial_deviation_feedback_um"] = (r_fb - nominal.radius_m) * 1e6
    names = list(columns)
    table = np.column_stack([columns[n] for n in names])
    with path.open("w") as fh:
        fh.write(",".join(f'"{n}"' for n in names) + "\n")
        np.savetxt(fh, table, delimiter=",", fmt="%.10g")


# -- command line ----------------------------------------------------------------------------------
def format_table(result: dict) -> str:
    """The ISO figures and the diagnostics of both views as a text table."""
    if result.get("status") != "completed":
        return f"circular test {result.get('status')}"
    rows = [("circular deviation G, CW", "circular_deviation_cw_um", "µm"),
            ("circular deviation G, CCW", "circular_deviation_ccw_um", "µm"),
            ("bi-directional circular deviation G(b)", "bidirectional_circular_deviation_um", "µm"),
            ("radial deviation F (max, about the nominal centre)", "radial_deviation_max_um", "µm"),
            ("radial deviation F (min)", "radial_deviation_min_um", "µm"),
            ("circular hysteresis H", "circular_hysteresis_um", "µm"),
            ("squareness", "squareness_um_per_m", "µm/m"),
            ("servo mismatch (Y later than X)", "servo_mismatch_ms", "ms"),
            ("backlash X", "backlash_x_um", "µm"), ("backlash Y", "backlash_y_um", "µm"),
            ("scaling mismatch (X - Y)", "scaling_mismatch_um_per_m", "µm/m"),
            ("least-squares centre offset X", "lsc_centre_offset_x_um", "µm"),
            ("least-squares centre offset Y", "lsc_centre_offset_y_um", "µm"),
            ("cyclic error X", "cyclic_error_x_um", "µm"), ("cyclic error Y", "cyclic_error_y_um", "µm")]
    fb = result.get("feedback", {})
    no_tool_point = str(result.get("tool_point_source", "")).startswith("x, y")
    labels = [f"{label} [{unit}]" for label, _, unit in rows]
    cells = [[*_figure_cells(result, key), *_figure_cells(fb, key)] for _, key, _ in rows]
    width = max(map(len, labels))
    widths = [max(len(row[k]) for row in cells) for k in range(4)]
    view_widths = [widths[0] + 1 + widths[1], widths[2] + 1 + widths[3]]
    heads = ["tool point" + ("*" if no_tool_point else ""), "feedback"]
    lines = [f"{'':{width}}  {heads[0]:>{view_widths[0]}}  {heads[1]:>{view_widths[1]}}".rstrip()]
    for label, (v1, u1, v2, u2) in zip(labels, cells):
        lines.append(f"{label:{width}}  {v1:>{widths[0]}} {u1:<{widths[1]}}  {v2:>{widths[2]}} {u2:<{widths[3]}}"
                     .rstrip())
    if no_tool_point:
        lines.append("* the plant outputs no tool point (x_true, y_true): this column repeats the feedback")
    for view, figures in (("tool point", result), ("feedback", fb)):
        for key, reason in (figures.get("not_resolved") or {}).items():
            lines.append(f"not resolved, {view}, {key}: {reason}")
    for view, figures in (("tool point", result), ("feedback", fb)):
        for direction, spikes in (figures.get("spikes") or {}).items():
            text = ", ".join(f"{s['axis'].upper()}@{s['angle_deg']:g}° {_fmt(s['height_um'])} µm/"
                             f"{_fmt(s['length_ms'])} ms" for s in spikes)
            lines.append(f"reversal spikes, {view}, {direction.upper()}: {text}")
    return "\n".join(lines)


def _figure_cells(figures: dict, key: str) -> tuple[str, str]:
    """A figure as (value, ``± 3 sigma`` or empty), or ("not resolved", "")."""
    if key in (figures.get("not_resolved") or {}):
        return "not resolved", ""
    sigma = (figures.get("uncertainty_um") or {}).get(key)
    text = _fmt(figures.get(key))
    return text, "" if sigma is None or text == "-" else f"± {_fmt(3 * sigma)}"


def _fmt(value: Any) -> str:
    if not isinstance(value, (int, float)) or value is None or not math.isfinite(value):
        return "-"
    return f"{value:.3f}" if abs(value) < 1000 else f"{value:.1f}"

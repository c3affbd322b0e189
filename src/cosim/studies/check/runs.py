"""Running cases: one case (run, limits, golden, failure plots) and many in parallel."""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
import os
import time
import traceback
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cosim.errors import ConfigError
from cosim.studies.check.cases import Case
from cosim.studies.check.golden import BandResult, compare_with_band
from cosim.studies.check.limits import LimitResult, check_limits
from cosim.results.progress import Progress
from cosim.studies.check.plots import LimitLine, display_message, plot_golden_mismatch, plot_worst_window
from cosim.studies.check.timeseries import read_timeseries, write_golden
from cosim.studies.check.worst import (
    WorstPoint,
    metric_prefix,
    metric_signal,
    worst_point,
)


@dataclasses.dataclass
class CaseResult:
    """The outcome of one case.

    Attributes
    ----------
    name : str
        Case name.
    path : str
        Case file.
    out : str
        The case's result folder (timeseries.csv, summary.json, plots of failures).
    limits : list of LimitResult
        Each limit's comparison.
    golden : list of BandResult
        Each golden signal's comparison (empty without [golden], or when updated).
    error : str or None
        Why the case could not be evaluated (the run failed, a file is missing, ...).
    worst_points : list of WorstPoint
        Where the signals of the failed metrics peak.
    plots : list of str
        PNG files saved for the failures.
    golden_updated : str or None
        The golden file written by ``--update``.
    wall_time_s : float
        Time the case took [s].
    description : str
        The case's description.
    run_status : str or None
        The run's ``summary.json`` status (``completed``, ``diverged``, ``saturated``, ``failed``); ``None``
        before it ran.
    warnings : list of str
        The run's warnings (docs/run-health.md).
    """

    name: str
    path: str
    out: str
    limits: list[LimitResult] = dataclasses.field(default_factory=list)
    golden: list[BandResult] = dataclasses.field(default_factory=list)
    error: str | None = None
    worst_points: list[WorstPoint] = dataclasses.field(default_factory=list)
    plots: list[str] = dataclasses.field(default_factory=list)
    golden_updated: str | None = None
    wall_time_s: float = 0.0
    description: str = ""
    run_status: str | None = None
    warnings: list[str] = dataclasses.field(default_factory=list)

    @property
    def passed(self) -> bool:
        return self.error is None and all(r.passed for r in self.limits) and all(r.passed for r in self.golden)

    def failure_messages(self) -> list[str]:
        """One line per failure, with the worst points of the failed metrics."""
        lines = [] if self.error is None else [self.error]
        lines += [f"warning: {w}" for w in self.warnings if w != self.error]
        lines += [r.message for r in self.limits if not r.passed]
        lines += [w.describe() for w in self.worst_points]
        lines += [r.message for r in self.golden if not r.passed]
        if self.plots:
            lines.append("plots: " + ", ".join(self.plots))
        return lines


def run_case(case: Case, out_root: str | Path, update: bool = False) -> CaseResult:
    """Run one case, compare it with its limits and golden file, and plot its failures.

    Never raises for a problem of the case itself: the result carries it as ``error``.

    Parameters
    ----------
    case : Case
        The case.
    out_root : path
        The case writes into ``out_root / case.name``.
    update : bool
        Rewrite the golden file from this run instead of comparing with it.
    """
    from cosim.errors import CosimError
    from cosim.master.runner import RunConfig, run

    started = time.perf_counter()
    out = Path(out_root) / case.name
    result = CaseResult(case.name, str(case.path), str(out), description=case.description)
    try:
        if case.circular_test is not None:
            _run_circular_case(case, result, out)
            return result
        report = run(RunConfig(**case.run, out=out, plot=False, progress=False))
        summary = report.summary
        result.run_status, result.warnings = summary.get("status"), list(summary.get("warnings") or ())
        if report.outcome.error is not None:
            result.error = f"the run failed: {report.outcome.error}"
            return result
        if report.exit_code != 0:  # it ended, but diverged or saturated: its figures mean nothing
            result.error = summary.get("error") or f"the run {result.run_status}"
            return result
        result.limits = check_limits(summary, case.limits)
        columns = read_timeseries(out / "timeseries.csv")
        window = (float(summary.get("error_window_start_s") or 0.0),
                  float(summary.get("error_window_end_s") or columns["time"][-1]))
        _explain_limit_failures(case, result, columns, window)
        if case.golden is not None:
            if update:
                result.golden_updated = str(write_golden(case.golden.file, columns, case.golden.signals,
                                                         case.golden.interval_s))
            else:
                _compare_golden(case, result, columns)
    except CosimError as exc:
        result.error = f"{type(exc).__name__}: {exc}"
    except Exception as exc:  # a broken case must not stop the others
        result.error = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=-3)}"
    finally:
        result.wall_time_s = time.perf_counter() - started
    return result


def _run_circular_case(case: Case, result: CaseResult, out: Path) -> None:
    """A circular-test case: run the test, compare the figures of ``circular_test.json`` with the limits."""
    from cosim.master.runner import RunConfig
    from cosim.studies.circular_test import CircularTest, flat_figures, run_circular_test

    config = RunConfig(**case.run, out=out, plot=False, progress=False)
    report = run_circular_test(CircularTest(run=config, out=out, polar_scale_um=None, **case.circular_test))
    if report.exit_code != 0:
        result.error = f"the circular test failed: {report.result.get('error')}"
        return
    result.limits = check_limits(flat_figures(report.result), case.limits)


def _explain_limit_failures(case: Case, result: CaseResult, columns: dict[str, np.ndarray],
                            window: tuple[float, float]) -> None:
    """Locate and plot the worst point of each signal whose metric failed."""
    seen = set()
    for check in result.limits:
        signal = metric_signal(check.metric)
        if check.passed or signal is None or signal in seen:
            continue
        seen.add(signal)
        worst = worst_point(columns, signal, window)
        if worst is None:
            continue
        result.worst_points.append(worst)
        prefix = metric_prefix(check.metric)
        lines = [LimitLine.of(c) for c in result.limits if metric_prefix(c.metric) == prefix]
        path = Path(result.out) / f"worst_window_{signal}.png"
        try:
            plot_worst_window(columns, worst, path, f"{case.name}: {display_message(check)}",
                              [line for line in lines if line is not None])
            result.plots.append(str(path))
        except Exception as exc:  # the report matters more than its picture
            result.plots.append(f"(plot failed: {type(exc).__name__}: {exc})")


def _compare_golden(case: Case, result: CaseResult, columns: dict[str, np.ndarray]) -> None:
    golden = case.golden
    if not golden.file.is_file():
        result.error = (f"golden file {golden.file} does not exist; run `cosim check {case.path} --update` "
                        f"to write it from this run")
        return
    reference = read_timeseries(golden.file)
    for band in golden.bands:
        if band.signal not in reference:
            result.error = f"golden file {golden.file} has no column {band.signal!r}; rewrite it with --update"
            return
        if band.signal not in columns:
            result.error = f"the run has no column {band.signal!r} to compare with {golden.file}"
            return
        compared = compare_with_band(columns["time"], columns[band.signal], reference["time"],
                                     reference[band.signal], band)
        result.golden.append(compared)
        if not compared.passed and math.isfinite(compared.worst_value):
            path = Path(result.out) / f"golden_{band.signal}.png"
            try:
                plot_golden_mismatch(columns["time"], columns[band.signal], reference["time"],
                                     reference[band.signal], band, compared, path, f"{case.name}: golden {band.signal}")
                result.plots.append(str(path))
            except Exception as exc:
                result.plots.append(f"(plot failed: {type(exc).__name__}: {exc})")


def check_into(cases: Sequence[Case], out: str | Path, jobs: int | None = None,
               update: bool = False) -> list[CaseResult]:
    """Run ``cases`` (:func:`run_cases`) into the folder ``out``, taken as every command takes its folder
    (:class:`cosim.results.folder.ResultFolder`: locked, staged, replaced whole); ``summary.json`` lists the cases.
    Interrupted, nothing replaces the previous result."""
    from cosim.results.files import write_json_atomic
    from cosim.results.folder import ResultFolder

    out = Path(out)
    with ResultFolder(out, command="check") as folder:
        results = run_cases(cases, folder.staging, jobs, update)
        staged = folder.staging

        def moved(path: str) -> str:  # where a case's file will be once the folder is in place
            p = Path(path)
            return str(out / p.relative_to(staged)) if p.is_relative_to(staged) else path

        for result in results:
            result.out = moved(result.out)
            result.plots = [moved(p) for p in result.plots]
        write_json_atomic(folder.staging / "summary.json", {
            "status": "passed" if all(r.passed for r in results) else "failed", "cases": len(results),
            "failed": [r.name for r in results if not r.passed]})
        folder.commit()
    return results


def run_cases(cases: Sequence[Case], out_root: str | Path, jobs: int | None = None,
              update: bool = False) -> list[CaseResult]:
    """Run cases over ``jobs`` processes (default: the number of cores); results in the order of ``cases``."""
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    jobs = min(jobs, len(cases))
    with Progress(len(cases), "check", unit="case") as bar:
        if jobs <= 1:
            results = []
            for case in cases:
                results.append(run_case(case, out_root, update))
                bar.advance(failed=sum(not r.passed for r in results))
            return results
        with concurrent.futures.ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(run_case, case, out_root, update) for case in cases]
            failed = 0
            for future in concurrent.futures.as_completed(futures):
                failed += not future.result().passed
                bar.advance(failed=failed)
            return [f.result() for f in futures]


def default_jobs() -> int:
    """The cores this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1

"""Running the points of a sweep on a local process pool or a Dask cluster; a failed point is a row, not an exception."""

from __future__ import annotations

import os
import re
import signal
import sys
import time
from typing import TYPE_CHECKING, Any, Callable

from cosim.errors import ConfigError, CosimError

if TYPE_CHECKING:
    from cosim.master.runner import RunConfig


#: Summary keys copied into the sweep table.
METRICS = ("tracking_error_mean_mm", "tracking_error_max_mm", "contour_error_mean_mm", "contour_error_max_mm",
           "contour_error_rms_mm", "steps", "wall_time_s")


def _run_point(job: tuple[int, dict[str, Any], "RunConfig"]) -> dict[str, Any]:
    """Run one point in a worker; never raises (a failure is a row with status failed)."""
    return _point(job)[0]


def _point(job: tuple[int, dict[str, Any], "RunConfig"], cache=None) -> tuple[dict[str, Any], bool]:
    """The row of one point run with the worker's :func:`~cosim.master.runner.worker_cache` (or ``cache``), and
    whether Ctrl-C or SIGTERM stopped its run; never raises."""
    from cosim.master import termination
    from cosim.master.runner import run, worker_cache

    index, values, config = job
    row: dict[str, Any] = {"index": index, **values}
    interrupted = False
    t0 = time.perf_counter()
    try:
        report = run(config, cache=worker_cache() if cache is None else cache)
        interrupted = getattr(report.outcome.error, "exit_code", None) == termination.interrupted_exit_code()
        summary = report.summary
        row["status"] = summary["status"]
        row["error"] = summary.get("error") or ""
        row["warnings"] = "; ".join(summary.get("warnings") or ())
        for key in METRICS:
            row[key] = summary.get(key)
        trajectory = summary.get("trajectory") or {}
        if "feed_achieved_m_s" in trajectory:  # the arc cap sqrt(accel R) may hold a swept feed back
            row["feed_achieved_m_s"] = trajectory["feed_achieved_m_s"]
    except CosimError as exc:
        row.update(status="failed", error=str(exc))
    except Exception as exc:  # a sweep records a bug in one point and goes on
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}")
    row["run_wall_s"] = time.perf_counter() - t0
    return row, interrupted


def run_points(jobs: list[tuple[int, dict[str, Any], "RunConfig"]], workers: int | None = None,
               scheduler: str | None = None, progress: bool = True, timeout_s: float | None = None,
               on_row: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Run every job; rows in the order of the jobs.

    Locally every point runs in a worker process: a point that crashes its worker (a segmentation fault, a
    SIGKILL) or runs longer than ``timeout_s`` [s] (its worker is killed) is a failed row, a new worker
    takes the place of the lost one, and the sweep goes on. With ``workers=0`` the points run in this process
    instead, one after the other: no worker to start, but a crash of an FMU's native code then ends the sweep
    (the rows finished before it are in ``sweep.csv``) and ``timeout_s`` cannot be kept (refused). ``on_row``
    sees each row as it finishes.
    """
    rows: list[dict[str, Any]] = []
    bar = _Progress(len(jobs), enabled=progress)  # the same display as every other long command

    def finished(row: dict[str, Any]) -> None:
        rows.append(row)
        if on_row is not None:
            on_row(row)
        bar.tick(row)

    try:
        if scheduler is not None:
            _run_on_dask(jobs, scheduler, finished)
        elif workers == 0:
            if timeout_s is not None:
                raise ConfigError("--timeout needs worker processes (a point that runs too long is ended by killing "
                                  "its worker): give --workers 1 or more, not 0")
            _run_in_process(jobs, finished)
        else:
            _preload()  # forked workers inherit the imports instead of each paying for them
            _LocalPool(workers if workers is not None else os.cpu_count() or 1, timeout_s).run(jobs, finished)
    finally:
        bar.close()
    return sorted(rows, key=lambda r: r["index"])


def _run_in_process(jobs, finished) -> None:
    """Every point in this process, in order, sharing one plant cache that is closed at the end."""
    from cosim.master.runner import PlantCache

    cache = PlantCache()
    try:
        for job in jobs:
            row, interrupted = _point(job, cache)
            finished(row)
            if interrupted:  # the run kept its rows; the sweep stops as it would between points
                raise KeyboardInterrupt
    finally:
        cache.close()


_ADDRESS = re.compile(r"^((tcp|tls|ws|wss|ucx|inproc)://)?\[?[\w.:-]+\]?:\d{1,5}$")


def connect_scheduler(scheduler: str, timeout_s: float = 30.0) -> Any:
    """A ``distributed.Client`` of the Dask scheduler at ``scheduler`` (``tcp://HOST:PORT``).

    Raises
    ------
    ConfigError
        dask.distributed is missing, the address is malformed, or no scheduler answers there.
    """
    try:
        from distributed import Client
    except ImportError:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'xycosim[dask]'") from None
    if not _ADDRESS.match(scheduler.strip()):
        raise ConfigError(f"--scheduler {scheduler!r} is not a scheduler address: give it as tcp://HOST:PORT "
                          "(the address `dask scheduler` prints, e.g. tcp://127.0.0.1:8786)")
    try:
        return Client(scheduler.strip(), timeout=timeout_s)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise ConfigError(f"no Dask scheduler answered at {scheduler} within {timeout_s:g} s ({exc}): start one "
                          "there (`dask scheduler`, and `dask worker ADDRESS` for its workers), or check the host "
                          "and port") from exc


#: A Dask task carries at most this many points (fewer where the workers would get under eight tasks each).
DASK_BATCH_POINTS = 32


def dask_batch_size(points: int, threads: int) -> int:
    """Points per Dask task: one task per point costs the scheduler about a millisecond, as much as a short run."""
    return max(1, min(DASK_BATCH_POINTS, points // (8 * max(threads, 1))))


def _run_on_dask(jobs, scheduler: str, finished) -> None:
    """The points as tasks of a few points each. The points of a task that failed (its worker lost, or its
    files lost with another worker) are sent again one task each; a point that fails again is run once more
    alone, after the others, and only a failure then is its own: a failed row."""
    client = connect_scheduler(scheduler)
    try:
        from cosim.studies.sweep.shipping import ship

        bundle, shipped = ship(jobs)  # the files as bytes: the workers need no shared disk
        size = dask_batch_size(len(shipped), sum(client.nthreads().values()))
        suspects = _dask_round(client, bundle, [shipped[i:i + size] for i in range(0, len(shipped), size)],
                               finished)
        if suspects:
            suspects = _dask_round(client, bundle, [[job] for job in suspects], finished)
        for job in suspects:  # one at a time: nothing else runs that could take its worker down
            _dask_round(client, bundle, [[job]], finished, last=True)
    finally:
        client.close()


def _dask_round(client, bundle, batches: list[list], finished, last: bool = False) -> list:
    """Run ``batches`` (lists of shipped points) as one task each, with the files scattered anew; return the
    points of the tasks that failed, or with ``last`` make each a failed row."""
    from distributed import as_completed as dask_completed

    from cosim.studies.sweep.shipping import run_shipped_points

    files = client.scatter(bundle, broadcast=True, hash=False)
    futures = client.map(run_shipped_points, batches, bundle=files, pure=False)
    batch_of = dict(zip(futures, batches))
    failed: list = []
    for future in dask_completed(futures):
        batch = batch_of[future]
        try:
            rows = future.result()
        except Exception as exc:  # noqa: BLE001 - a lost worker (KilledWorker), files lost with one (cancelled)
            if not last:
                failed += batch
                continue
            rows = [{"index": job.index, **job.values, "status": "failed",
                     "error": f"the Dask task of this point failed: {type(exc).__name__}: {exc}"} for job in batch]
        for row in rows:
            finished(row)
    return failed


_WORKER_LOG = "worker-stderr.log"
_worker_log = None  # the open log of a worker process


def _last_words(temp_folder: str) -> str:
    """The last line a lost worker wrote (what it said before it ended with an exit status), or ''."""
    try:
        with open(os.path.join(temp_folder, _WORKER_LOG), errors="replace") as fh:
            lines = [line.strip() for line in fh.read()[-20000:].splitlines() if line.strip()]
    except OSError:
        return ""
    return lines[-1][:300] if lines else ""


def _worker_main(connection, temp_folder: str) -> None:
    """A pool worker: run the jobs it is sent, one at a time, until it is sent ``None``."""
    import tempfile

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the sweep's to handle
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's SIGTERM-as-Ctrl-C: a SIGTERM ends a worker
    os.environ["TMPDIR"] = temp_folder  # FMU extraction folders go where the sweep cleans up after us
    tempfile.tempdir = temp_folder
    # the worker's own messages (a point's warnings, a crash dump) are its rows' business, not the sweep's output
    global _worker_log
    _worker_log = open(os.path.join(temp_folder, _WORKER_LOG), "a")  # noqa: SIM115 - for the life of the worker
    os.dup2(_worker_log.fileno(), 2)
    import faulthandler

    if faulthandler.is_enabled():  # it may write to a copy of the old stderr (pytest's does): to the log instead
        faulthandler.enable(file=_worker_log, all_threads=True)
    while True:
        try:
            job = connection.recv()
        except (EOFError, OSError):
            return
        if job is None:
            return
        connection.send(_run_point(job))


class _Worker:
    def __init__(self, context) -> None:
        import tempfile

        self.temp_folder = tempfile.mkdtemp(prefix="cosim-sweep-worker-")
        self.connection, theirs = context.Pipe()
        self.process = context.Process(target=_worker_main, args=(theirs, self.temp_folder))  # may start children (--isolate)
        self.process.start()
        theirs.close()
        self.job = None
        self.started = 0.0

    def assign(self, job) -> None:
        self.job, self.started = job, time.monotonic()
        self.connection.send(job)

    def stop(self, kill: bool = False) -> None:
        import shutil

        if kill and self.process.is_alive():
            self.process.kill()
        elif self.process.is_alive():
            try:
                self.connection.send(None)
            except OSError:
                pass
        self.process.join(5)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.connection.close()
        shutil.rmtree(self.temp_folder, ignore_errors=True)


class _LocalPool:
    """Worker processes that each run one point at a time; a lost worker is replaced."""

    def __init__(self, workers: int, timeout_s: float | None) -> None:
        import multiprocessing

        methods = multiprocessing.get_all_start_methods()
        self.context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        self.workers = max(1, int(workers))
        self.timeout_s = timeout_s

    def run(self, jobs, finished) -> None:
        from multiprocessing.connection import wait

        pending = list(reversed(jobs))
        pool = [_Worker(self.context) for _ in range(min(self.workers, len(jobs)))]
        try:
            while True:
                for k, worker in enumerate(pool):
                    if worker.job is None and pending:
                        try:
                            worker.assign(pending[-1])
                            pending.pop()
                        except OSError:  # died while idle: replace it, the job waits
                            worker.stop(kill=True)
                            pool[k] = _Worker(self.context)
                busy = [w for w in pool if w.job is not None]
                if not busy:
                    return
                wait_s = None
                if self.timeout_s is not None:
                    now = time.monotonic()
                    wait_s = max(0.0, min(w.started + self.timeout_s - now for w in busy)) + 0.01
                ready = wait([w.connection for w in busy] + [w.process.sentinel for w in busy], timeout=wait_s)
                for k, worker in enumerate(pool):
                    if worker.job is None:
                        continue
                    row = self._outcome(worker, ready)
                    if row is None:
                        continue
                    lost = row.pop("_lost", False)
                    worker.job = None
                    if lost:
                        worker.stop(kill=True)
                        pool[k] = _Worker(self.context)
                    finished(row)
        finally:
            for worker in pool:
                busy = worker.job is not None
                worker.stop(kill=busy)
                if busy:  # killed mid-point (Ctrl-C, SIGTERM, an error): its staging folder and lock go too
                    _clean_point_folder(worker.job[2].out)

    def _outcome(self, worker: _Worker, ready) -> dict[str, Any] | None:
        """The row of the worker's point if it is over (done, crashed or timed out), else ``None``."""
        if worker.connection in ready:
            try:
                return worker.connection.recv()
            except (EOFError, OSError):
                pass  # the worker died: its exit status says how
        elif worker.process.sentinel not in ready:
            if self.timeout_s is not None and time.monotonic() - worker.started >= self.timeout_s:
                index, values, config = worker.job
                _clean_point_folder(config.out)
                return {"index": index, **values, "status": "timed out", "_lost": True,
                        "error": f"the point ran longer than --timeout {self.timeout_s:g} s; its worker process "
                                 "was killed and the sweep went on", "run_wall_s": time.monotonic() - worker.started}
            return None
        worker.process.join(1)
        index, values, config = worker.job
        _clean_point_folder(config.out)
        code = worker.process.exitcode
        said = _last_words(worker.temp_folder) if code is not None and code >= 0 else ""  # a signal says enough
        return {"index": index, **values, "status": "failed", "_lost": True,
                "error": f"the worker process running this point {_death(worker.process.exitcode)}"
                         + (f" ({said})" if said else "") + "; a new worker took its place and the sweep went on "
                         "(run the point alone with cosim run --isolate to see where it fails)",
                "run_wall_s": time.monotonic() - worker.started}


def _death(exitcode: int | None) -> str:
    if exitcode is not None and exitcode < 0:
        try:
            name = signal.Signals(-exitcode).name
        except ValueError:
            name = f"signal {-exitcode}"
        described = signal.strsignal(-exitcode) or name
        return f"was killed by {name} ({described})"
    return f"ended with exit status {exitcode} before it reported"


def _clean_point_folder(out) -> None:
    """Remove the staging folder and lock file a killed point left beside its result folder."""
    import shutil
    from pathlib import Path

    out = Path(out)
    if out.parent.is_dir():
        for left in out.parent.glob(f".{out.name}.*"):
            if left.is_dir():
                shutil.rmtree(left, ignore_errors=True)
            else:
                left.unlink(missing_ok=True)


def _preload() -> None:
    import cosim.controllers  # noqa: F401  (scipy.signal and the presets)
    import cosim.master.runner  # noqa: F401
    import cosim.metrics.statistics  # noqa: F401
    import cosim.trajectories  # noqa: F401


class _Progress:
    """Counts finished and failed points on the shared progress display."""

    def __init__(self, total: int, enabled: bool) -> None:
        from cosim.results.progress import Progress

        self.failed = 0
        self._bar = Progress(total, "sweep", unit="run", enabled=enabled)

    def tick(self, row: dict[str, Any]) -> None:
        self.failed += row.get("status") != "completed"
        self._bar.advance(failed=self.failed)

    def close(self) -> None:
        self._bar.close()

"""A large Monte Carlo sweep on a local Dask cluster and on the local pool: points per second and memory.

The benchmark starts a real Dask cluster on this machine: ``dask scheduler`` and ``dask worker`` processes on
localhost (one thread per worker, no nanny), first with one worker, then with ``--workers``. It runs a share of the
points (``--single-share``) on the one-worker cluster and all ``--points`` canonical-circle points of ``ccc_dob``
(``J_scale`` drawn from ``uniform:0.8:1.5``) on the full one; then the same on the local process pool (one worker,
then ``--workers``). It prints points per second, each engine's ratio to its own single-worker rate, and the peak
resident memory of the sweep's process and of the largest worker (sampled every 0.5 s) in the first and the last
tenth of each sweep, so that growth shows. No assertions.

    python benchmarks/bench_scale.py --points 10000          # about 10 minutes on two free cores
    python benchmarks/bench_scale.py --points 400 --single-share 0.5
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


class MemoryWatch:
    """Peak RSS [MB] of this process and of its largest descendant, sampled in a thread; the first and last
    samples kept, to show whether memory grows with the points."""

    def __init__(self, period_s: float = 0.5) -> None:
        import psutil

        self._me = psutil.Process()
        self._period_s = period_s
        self.samples: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, daemon=True)

    def _sample(self) -> tuple[float, float]:
        import psutil

        own = self._me.memory_info().rss
        children = []
        for child in self._me.children(recursive=True):
            try:
                children.append(child.memory_info().rss)
            except psutil.Error:
                pass
        return own / 1e6, max(children, default=0) / 1e6

    def _watch(self) -> None:
        while not self._stop.is_set():
            self.samples.append(self._sample())
            self._stop.wait(self._period_s)

    def __enter__(self) -> "MemoryWatch":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()

    def describe(self) -> str:
        if not self.samples:
            return "no samples"
        tenth = max(1, len(self.samples) // 10)
        first, last = self.samples[:tenth], self.samples[-tenth:]
        peak = (max(s[0] for s in self.samples), max(s[1] for s in self.samples))
        return (f"peak RSS {peak[0]:.0f} MB (this process), {peak[1]:.0f} MB (largest worker); first tenth "
                f"{max(s[0] for s in first):.0f}/{max(s[1] for s in first):.0f} MB, last tenth "
                f"{max(s[0] for s in last):.0f}/{max(s[1] for s in last):.0f} MB")


def _peaks(memory: str) -> str:
    """The first and last tenth's peaks of a :meth:`MemoryWatch.describe` text, as ``first -> last`` MB."""
    first, last = memory.split("first tenth ")[1].split(", last tenth ")
    return f"{first} -> {last.removesuffix(' MB')} MB".replace(" MB ->", " ->")


def run_sweep(points: list, workers: int | None = None, scheduler: str | None = None) -> tuple[float, str]:
    from cosim.master.runner import RunConfig
    from cosim.studies.sweep.study import sweep

    base = RunConfig(fmu=ROOT / "fmus" / "xytable.fmu", controller="ccc_dob", plot=False, progress=False)
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as out, MemoryWatch() as memory:
        t0 = time.perf_counter()
        rows = sweep(base, points, Path(out) / "sweep", workers=workers, scheduler=scheduler, progress=False,
                     plot=False)
        wall = time.perf_counter() - t0
    failed = sum(r["status"] != "completed" for r in rows)
    assert failed == 0, f"{failed} points failed"
    return len(points) / wall, memory.describe()


class DaskCluster:
    """``dask scheduler`` and ``dask worker`` processes on localhost, each in a session of its own."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.address = f"tcp://127.0.0.1:{_free_port()}"
        self._processes: list[subprocess.Popen] = []
        self._home = tempfile.TemporaryDirectory(prefix="cosim-bench-dask-")

    def __enter__(self) -> "DaskCluster":
        port = self.address.rsplit(":", 1)[1]
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "start_new_session": True,
                 "cwd": self._home.name, "env": env}
        self._processes.append(subprocess.Popen(_dask("scheduler", "--host", "127.0.0.1", "--port", port,
                                                      "--no-dashboard"), **quiet))
        for _ in range(self.workers):
            self._processes.append(subprocess.Popen(_dask("worker", self.address, "--no-nanny", "--nthreads", "1",
                                                          "--no-dashboard", "--local-directory",
                                                          self._home.name), **quiet))
        from distributed import Client

        with Client(self.address, timeout=60) as client:
            client.wait_for_workers(self.workers, timeout=60)
        return self

    def __exit__(self, *exc) -> None:
        for process in reversed(self._processes):
            os.killpg(process.pid, signal.SIGTERM)
        for process in self._processes:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        self._home.cleanup()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask(*args: str) -> list[str]:
    script = Path(sys.executable).with_name("dask")
    return [str(script), *args] if script.is_file() else [sys.executable, "-m", "dask", *args]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--single-share", type=float, default=0.1,
                        help="share of the points run on one worker for the single-worker rate (default 0.1)")
    parser.add_argument("--readme", action="store_true", help="write the figures into README.md's speed table")
    args = parser.parse_args()
    from cosim.studies.sweep import monte_carlo_points, parse_distribution

    points = monte_carlo_points([parse_distribution("J_scale=uniform:0.8:1.5")], args.points, seed=0)
    single = points[:max(1, int(len(points) * args.single_share))]
    load_before = os.getloadavg()[0]
    print(f"{os.cpu_count()} cores; load average before {load_before:.2f}")
    run_sweep(points[:4], workers=1)  # warm-up: imports, native library
    with DaskCluster(1) as cluster:
        dask_one_rate, dask_one_memory = run_sweep(single, scheduler=cluster.address)
    with DaskCluster(args.workers) as cluster:
        dask_rate, dask_memory = run_sweep(points, scheduler=cluster.address)
    one_rate, one_memory = run_sweep(single, workers=1)
    pool_rate, pool_memory = run_sweep(points, workers=args.workers)
    print(f"Dask, 1 worker, {len(single)} points: {dask_one_rate:.1f} points/s; {dask_one_memory}")
    print(f"Dask, {args.workers} workers, {len(points)} points: {dask_rate:.1f} points/s = "
          f"{dask_rate / dask_one_rate:.2f} x one Dask worker; {dask_memory}")
    print(f"local pool, 1 worker, {len(single)} points: {one_rate:.1f} points/s; {one_memory}")
    print(f"local pool, {args.workers} workers, {len(points)} points: {pool_rate:.1f} points/s = "
          f"{pool_rate / one_rate:.2f} x one local worker; {pool_memory}")
    load_after = os.getloadavg()[0]
    print(f"load average after {load_after:.2f}")
    if args.readme:
        from readme_table import write_block

        lines = ["| engine | points | points/s | over one worker of the same engine | peak RSS, sweep / largest worker |",
                 "|---|---|---|---|---|",
                 f"| Dask, 1 worker | {len(single)} | {dask_one_rate:.1f} | | {_peaks(dask_one_memory)} |",
                 f"| Dask, {args.workers} workers | {len(points)} | {dask_rate:.1f} | {dask_rate / dask_one_rate:.2f} "
                 f"(goal >= 1.8) | {_peaks(dask_memory)} |",
                 f"| local pool, 1 worker | {len(single)} | {one_rate:.1f} | | {_peaks(one_memory)} |",
                 f"| local pool, {args.workers} workers | {len(points)} | {pool_rate:.1f} | {pool_rate / one_rate:.2f} "
                 f"(goal >= 1.8) | {_peaks(pool_memory)} |"]
        write_block("scale", lines, "python benchmarks/bench_scale.py " + " ".join(sys.argv[1:]), load_before,
                    load_after)


if __name__ == "__main__":
    main()

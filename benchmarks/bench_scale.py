"""A large Monte Carlo sweep on a local Dask cluster and on the local pool: points per second and memory.

The benchmark starts a real Dask cluster on this machine (a scheduler and ``--workers`` worker processes, one
thread each, ``distributed.LocalCluster``), runs ``--points`` canonical-circle points of ``ccc_dob`` with
``J_scale`` drawn from ``uniform:0.8:1.5`` there, then the same points on the local pool with the same number of
workers, then a share of them (``--single-share``) on one local worker for the single-worker rate. It prints points
per second, the ratio to the single-worker rate, and the peak resident memory of the sweep's process and of the
largest worker (sampled every 0.5 s), at the start and the end of each sweep, so that growth shows. No assertions.

    python benchmarks/bench_scale.py --points 10000          # about 10 minutes on two free cores
    python benchmarks/bench_scale.py --points 400 --single-share 0.5
"""

from __future__ import annotations

import argparse
import os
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--single-share", type=float, default=0.1,
                        help="share of the points run on one worker for the single-worker rate (default 0.1)")
    args = parser.parse_args()
    from distributed import LocalCluster

    from cosim.studies.sweep import monte_carlo_points, parse_distribution

    points = monte_carlo_points([parse_distribution("J_scale=uniform:0.8:1.5")], args.points, seed=0)
    single = points[:max(1, int(len(points) * args.single_share))]
    print(f"{os.cpu_count()} cores; load average before {os.getloadavg()[0]:.2f}")
    run_sweep(points[:4], workers=1)  # warm-up: imports, native library
    with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        dask_rate, dask_memory = run_sweep(points, scheduler=cluster.scheduler_address)
    pool_rate, pool_memory = run_sweep(points, workers=args.workers)
    one_rate, one_memory = run_sweep(single, workers=1)
    print(f"one local worker, {len(single)} points: {one_rate:.1f} points/s; {one_memory}")
    print(f"Dask, {args.workers} workers, {len(points)} points: {dask_rate:.1f} points/s = "
          f"{dask_rate / one_rate:.2f} x one worker; {dask_memory}")
    print(f"local pool, {args.workers} workers, {len(points)} points: {pool_rate:.1f} points/s = "
          f"{pool_rate / one_rate:.2f} x one worker; {pool_memory}")
    print(f"load average after {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()

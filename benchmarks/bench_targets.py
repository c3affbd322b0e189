"""Every figure of the target tables of issues 18 and 27, measured side by side in one run on the bundled FMU.

Each row is a ratio of two measurements made next to each other (interleaved, repeated; the median
of the paired ratios is printed), so that the load of a shared machine moves both alike. The load
average is printed before and after.

    python benchmarks/bench_targets.py                  # about two minutes on two cores
    python benchmarks/bench_targets.py --repeat 5 --long 400000

Rows:

1. marginal cost per step of ``cosim`` ``ccc_dob`` on the canonical circle with binary (npy)
   recording, over fmpy's open-loop ``simulate_fmu`` recording the plant's outputs every step:
   ``(t(long) - t(short)) / (long - short)`` for both (start-up and imports cancel);
2. the same with CSV recording; also with the CSV formatted and written by the master thread alone
   (``background=False``: what a machine without a free core gets);
3. a whole process: ``cosim run --no-plot`` of the canonical circle against a script running
   ``simulate_fmu`` on the same steps (both fresh interpreters, bytecode caching on);
4. a sweep (one worker, summary only) per canonical-circle point (the median of the points' own
   wall times: trajectory, controller, FMU reset, stepping, statistics, result folder and summary),
   against ``simulate_fmu`` of the same steps in process (median of three);
5. ``--isolate`` per step over the in-process run, marginal, ``ccc_dob``, no time series;
6. ``2dof`` (with the bundled plant's own mechanics: friction and compliance terms on) marginal per step,
   npy recording, compiled loop over the Python loop (``COSIM_NATIVE=0``) in the same process;
7. a mapped plant file over the same ``xytable.fmu`` (every X signal through a conversion, so that it runs as
   a :class:`~cosim.plants.mapped.MappedPlant`), ``ccc_dob``, npy, marginal per step, over ``--fmu``;
8. a whole sweep of canonical-circle points (``--workers 1``, summary only, with its plot): its wall time per
   point, from the call to its return (worker start, plot and table included), over the same steps at fmpy's
   marginal per-step cost.

``--rows 1,6`` measures only the rows named (``--rows 6 --short 20000 --long 80000`` is a quick 2dof figure).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "fmus" / "xytable.fmu"
OUTPUTS = ["x", "y", "theta_x", "theta_y", "omega_x", "omega_y"]
CIRCLE_STEPS = 2738  # the canonical circle: 2739 rows of 1 ms


MAPPED_PLANT = ROOT / "benchmarks" / "xytable_mapped.toml"


def cosim_run_s(steps: int, timeseries: str, isolate: bool = False, controller: str = "ccc_dob",
                native_on: bool = True, plant: Path | None = None, csv_thread: bool = True) -> float:
    from cosim.master.runner import RunConfig, run
    from cosim.results.recorders import CsvRecorder

    init = CsvRecorder.__init__
    if not csv_thread:
        CsvRecorder.__init__ = lambda self, path, background=None, **kw: init(self, path, False, **kw)

    saved = os.environ.get("COSIM_NATIVE")
    os.environ["COSIM_NATIVE"] = "1" if native_on else "0"
    try:
        with tempfile.TemporaryDirectory(prefix="cosim-bench-") as out:
            source = {"fmu": FMU} if plant is None else {"plant": plant}
            config = RunConfig(**source, controller=controller, stop_time_s=steps * 1e-3, out=Path(out) / "run",
                               plot=False, progress=False, timeseries_format=timeseries, isolate=isolate)
            t0 = time.perf_counter()
            report = run(config)
            wall = time.perf_counter() - t0
        assert report.outcome.completed, report.outcome.error
        assert report.summary["loop"] == ("compiled" if native_on else "python"), report.summary["loop"]
    finally:
        CsvRecorder.__init__ = init
        if saved is None:
            os.environ.pop("COSIM_NATIVE", None)
        else:
            os.environ["COSIM_NATIVE"] = saved
    return wall


def fmpy_simulate_s(steps: int) -> float:
    from fmpy import simulate_fmu

    t0 = time.perf_counter()
    result = simulate_fmu(str(FMU), stop_time=steps * 1e-3, step_size=1e-3, output_interval=1e-3,
                          output=OUTPUTS, fmi_type="CoSimulation")
    wall = time.perf_counter() - t0
    assert len(result) == steps + 1
    return wall


def sweep_s(points: int) -> float:
    """The wall time of a whole sweep of ``points`` canonical circles (one worker, summary only)."""
    from cosim.master.runner import RunConfig
    from cosim.studies.sweep import monte_carlo_points, parse_distribution, sweep

    base = RunConfig(fmu=FMU, controller="ccc_dob", plot=False, progress=False)
    chosen = monte_carlo_points([parse_distribution("J_scale=uniform:0.8:1.5")], points, seed=0)
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as out:
        t0 = time.perf_counter()
        rows = sweep(base, chosen, Path(out) / "sweep", workers=1, progress=False)
        wall = time.perf_counter() - t0
    assert all(r["status"] == "completed" for r in rows), [r["error"] for r in rows if r["error"]]
    return wall


def sweep_point_s(points: int) -> float:
    """The median wall time of one point of a sweep of ``points`` canonical circles (one worker)."""
    from cosim.master.runner import RunConfig
    from cosim.studies.sweep import monte_carlo_points, parse_distribution, sweep

    base = RunConfig(fmu=FMU, controller="ccc_dob", plot=False, progress=False)
    chosen = monte_carlo_points([parse_distribution("J_scale=uniform:0.8:1.5")], points, seed=0)
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as out:
        rows = sweep(base, chosen, Path(out) / "sweep", workers=1, progress=False)
    assert all(r["status"] == "completed" for r in rows), [r["error"] for r in rows if r["error"]]
    return statistics.median(r["run_wall_s"] for r in rows)


FMPY_SCRIPT = """
import sys
from fmpy import simulate_fmu
simulate_fmu(sys.argv[1], stop_time=float(sys.argv[2]), step_size=1e-3, output_interval=1e-3,
             output=%r, fmi_type="CoSimulation")
""" % (OUTPUTS,)


def process_s(command: list[str]) -> float:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}  # as a user's Python runs
    t0 = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env=env)
    return time.perf_counter() - t0


def paired(pairs: list[tuple[float, float]]) -> float:
    return statistics.median(a / b for a, b in pairs)


#: The rows measured in this run: (row, what, ratio, figures, goal), for --readme.
MEASURED: list[tuple[str, str, float, str, str]] = []


def report(row: str, what: str, ratio: float, figures: str = "", goal: str = "") -> None:
    """Print one row's ratio and keep it for the README's table."""
    print(f"  {row}. {what} : {ratio:.2f}" + (f"  ({figures})" if figures else "") + (f"   target {goal}" if goal else ""))
    MEASURED.append((row, what, ratio, figures, goal))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", type=int, default=50_000, help="steps of the short runs (rows 1, 2)")
    parser.add_argument("--long", type=int, default=200_000, help="steps of the long runs (rows 1, 2)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--processes", type=int, default=7, help="pairs of processes (row 3)")
    parser.add_argument("--points", type=int, default=32, help="points of the sweep (row 4)")
    parser.add_argument("--isolate-steps", type=int, default=400_000, help="steps of the long isolated run (row 5)")
    parser.add_argument("--rows", default="1,2,3,4,5,6,7,8", help="the rows to measure, e.g. 6 or 1,2,6")
    parser.add_argument("--readme", action="store_true",
                        help="write the rows measured into README.md's speed table")
    args = parser.parse_args()
    rows = {int(r) for r in args.rows.split(",") if r.strip()}
    load_before = os.getloadavg()
    from cosim import native

    print(f"cosim fast path: native helpers {'on' if native.library() is not None else 'OFF'}; "
          f"{os.cpu_count()} cores; Python {sys.version.split()[0]}")
    print(f"load average before (1, 5, 15 min): {load_before[0]:.2f} {load_before[1]:.2f} {load_before[2]:.2f}")
    cosim_run_s(2000, "npy")  # warm-up: imports, native library, caches
    cosim_run_s(2000, "csv")
    fmpy_simulate_s(2000)
    span = args.long - args.short
    if rows & {1, 2}:
        marginal_rows(args, span)
    if 3 in rows:
        whole_process_row(args)
    if 4 in rows:
        sweep_row(args)
    if 5 in rows:
        isolate_row(args)
    if 6 in rows:
        two_dof_row(args, span)
    if 7 in rows:
        plant_file_row(args, span)
    if 8 in rows:
        whole_sweep_row(args, span)
    load_after = os.getloadavg()
    print(f"\nload average after (1, 5, 15 min): {load_after[0]:.2f} {load_after[1]:.2f} {load_after[2]:.2f}")
    if args.readme:
        from readme_table import write_block

        lines = ["| row | ratio | figures | goal |", "|---|---|---|---|"]
        lines += [f"| {row}. {what} | {ratio:.2f} | {figures} | {goal} |" for row, what, ratio, figures, goal in MEASURED]
        command = "python benchmarks/bench_targets.py " + " ".join(sys.argv[1:])
        write_block("targets", lines, command, load_before[0], load_after[0])


def two_dof_row(args, span: int) -> None:
    cosim_run_s(2000, "npy", controller="2dof")  # warm-up
    cosim_run_s(2000, "npy", controller="2dof", native_on=False)
    pairs = []
    for _ in range(args.repeat):
        fast = (cosim_run_s(args.long, "npy", controller="2dof")
                - cosim_run_s(args.short, "npy", controller="2dof")) / span
        slow = (cosim_run_s(args.long, "npy", controller="2dof", native_on=False)
                - cosim_run_s(args.short, "npy", controller="2dof", native_on=False)) / span
        pairs.append((fast, slow))
    print(f"\n2dof, npy, marginal per step, {args.short}-{args.long} steps, {args.repeat} interleaved repeats "
          f"(compiled {statistics.median(a for a, _ in pairs) * 1e6:.2f} us/step, "
          f"Python loop {statistics.median(b for _, b in pairs) * 1e6:.2f} us/step)")
    report("6", "2dof compiled / Python loop", paired(pairs))


def plant_file_row(args, span: int) -> None:
    cosim_run_s(2000, "npy", plant=MAPPED_PLANT)  # warm-up
    pairs = []
    for _ in range(args.repeat):
        mapped = (cosim_run_s(args.long, "npy", plant=MAPPED_PLANT) - cosim_run_s(args.short, "npy",
                                                                                   plant=MAPPED_PLANT)) / span
        direct = (cosim_run_s(args.long, "npy") - cosim_run_s(args.short, "npy")) / span
        pairs.append((mapped, direct))
    print(f"\nmapped plant file over xytable.fmu, ccc_dob, npy, marginal per step, {args.short}-{args.long} steps, "
          f"{args.repeat} interleaved repeats (plant file {statistics.median(a for a, _ in pairs) * 1e6:.2f} us/step, "
          f"--fmu {statistics.median(b for _, b in pairs) * 1e6:.2f} us/step)")
    report("7", "a mapped plant file per step / `--fmu` per step", paired(pairs),
           f"{statistics.median(a for a, _ in pairs) * 1e6:.2f} / {statistics.median(b for _, b in pairs) * 1e6:.2f} us",
           "<= 1.3")


def whole_sweep_row(args, span: int) -> None:
    sweep_s(2)  # warm-up
    pairs = []
    for _ in range(args.repeat):
        fmpy_m = (fmpy_simulate_s(args.long) - fmpy_simulate_s(args.short)) / span
        pairs.append((sweep_s(args.points) / args.points, CIRCLE_STEPS * fmpy_m))
    print(f"\nwhole sweep of {args.points} canonical circles, --workers 1, summary only "
          f"(cosim {statistics.median(a for a, _ in pairs) * 1e3:.1f} ms/point, the same steps at fmpy's marginal "
          f"cost {statistics.median(b for _, b in pairs) * 1e3:.1f} ms)")
    report("8", "24-point sweep, `--workers 1`, wall time per point / fmpy's marginal cost of its steps",
           paired(pairs), f"{statistics.median(a for a, _ in pairs) * 1e3:.1f} / "
           f"{statistics.median(b for _, b in pairs) * 1e3:.1f} ms", "<= 1.0")


def marginal_rows(args, span: int) -> None:
    npy, csv, csv_alone, fm = [], [], [], []
    for _ in range(args.repeat):
        fmpy_m = (fmpy_simulate_s(args.long) - fmpy_simulate_s(args.short)) / span
        npy_m = (cosim_run_s(args.long, "npy") - cosim_run_s(args.short, "npy")) / span
        csv_m = (cosim_run_s(args.long, "csv") - cosim_run_s(args.short, "csv")) / span
        alone_m = (cosim_run_s(args.long, "csv", csv_thread=False)
                   - cosim_run_s(args.short, "csv", csv_thread=False)) / span
        fm.append(fmpy_m)
        npy.append((npy_m, fmpy_m))
        csv.append((csv_m, fmpy_m))
        csv_alone.append((alone_m, fmpy_m))
    fmpy_us = statistics.median(fm) * 1e6
    print(f"\nmarginal per step, {args.short}-{args.long} steps, {args.repeat} interleaved repeats "
          f"(fmpy simulate_fmu open loop {fmpy_us:.2f} us/step)")
    report("1", "`ccc_dob` with npy, per step / fmpy `simulate_fmu` per step", paired(npy),
           f"{statistics.median(a for a, _ in npy) * 1e6:.2f} us", "<= 0.5")
    report("2", "`ccc_dob` with CSV, per step / fmpy per step", paired(csv),
           f"{statistics.median(a for a, _ in csv) * 1e6:.2f} us", "<= 0.35")
    report("2b", "the same, CSV written by the master thread alone (no second core)", paired(csv_alone),
           f"{statistics.median(a for a, _ in csv_alone) * 1e6:.2f} us")


def whole_process_row(args) -> None:
    cosim_command = [sys.executable, "-m", "cosim.cli", "run", "--fmu", str(FMU), "--no-plot", "--out"]
    fmpy_command = [sys.executable, "-c", FMPY_SCRIPT, str(FMU), str(CIRCLE_STEPS * 1e-3)]
    with tempfile.TemporaryDirectory(prefix="cosim-bench-") as out:
        process_s(cosim_command + [out + "/w"])  # warm-up (bytecode caches)
        process_s(fmpy_command)
        whole = [(process_s(cosim_command + [f"{out}/{k}"]), process_s(fmpy_command)) for k in range(args.processes)]
    print(f"\nwhole process, canonical circle ({CIRCLE_STEPS + 1} rows), median of {args.processes} pairs "
          f"(cosim {statistics.median(a for a, _ in whole):.3f} s, script {statistics.median(b for _, b in whole):.3f} s)")
    report("3", "whole process, canonical circle, `cosim run --no-plot` / a fmpy script of the same steps",
           paired(whole), f"{statistics.median(a for a, _ in whole):.3f} / {statistics.median(b for _, b in whole):.3f} s",
           "<= 1.3")


def sweep_row(args) -> None:
    sweep_point_s(2)  # warm-up
    sweeps = []
    for _ in range(args.repeat):
        per_point = sweep_point_s(args.points)
        circle = statistics.median(fmpy_simulate_s(CIRCLE_STEPS) for _ in range(3))
        sweeps.append((per_point, circle))
    print(f"\nsweep of {args.points} canonical circles, one worker, summary only, median time of a point's run "
          f"(cosim {statistics.median(a for a, _ in sweeps) * 1e3:.1f} ms/point, "
          f"simulate_fmu {statistics.median(b for _, b in sweeps) * 1e3:.1f} ms)")
    report("4", "sweep, a point's own run / `simulate_fmu` of the same steps", paired(sweeps), goal="<= 1.5")


def isolate_row(args) -> None:
    short_iso = max(args.isolate_steps // 4, 1000)
    cosim_run_s(1000, "none", isolate=True)  # warm-up
    iso = []
    for _ in range(args.repeat):
        isolated = (cosim_run_s(args.isolate_steps, "none", True) - cosim_run_s(short_iso, "none", True))
        inproc = (cosim_run_s(args.isolate_steps, "none") - cosim_run_s(short_iso, "none"))
        iso.append((isolated / (args.isolate_steps - short_iso), inproc / (args.isolate_steps - short_iso)))
    print(f"\n--isolate, ccc_dob, no time series, marginal over {short_iso}-{args.isolate_steps} steps "
          f"(isolated {statistics.median(a for a, _ in iso) * 1e6:.2f} us/step, "
          f"in process {statistics.median(b for _, b in iso) * 1e6:.2f} us/step)")
    report("5", "`--isolate` per step / in process", paired(iso), goal="<= 1.5")


if __name__ == "__main__":
    main()

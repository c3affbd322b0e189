"""Set the limits of the ``cosim check`` cases by the band rule: ``python tools/check_bands.py [ci/] [--write]``.

Every case runs as it is and twice more with the plant's amplifier gains ``K_x``, ``K_y`` scaled by 1 ± 1e-9: a
stand-in, about 10^7 times larger, for the rounding differences between platforms and compilers. The largest change
of each figure under that perturbation is its spread; :func:`cosim.studies.check.limits.suggested_band` turns the
measured figure and its spread into the band (docs/check.md, "How the limits were set"). A run case that has no
limit yet on the contour estimate or the IAE gets one. Without ``--write`` the lines are printed, not written.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import tempfile
from pathlib import Path

from cosim.studies.check import Limit, LimitResult, discover_cases, rewrite_limits, run_cases
from cosim.studies.check.limits import band_line

#: Every run case (not a circular test) gets a limit on these figures.
RUN_METRICS = ("contour_error_mean_mm", "contour_error_max_mm", "tracking_error_mean_mm", "tracking_error_max_mm",
               "contour_error_estimate_mean_mm", "contour_error_estimate_max_mm", "contour_error_iae_mm_s",
               "tracking_error_iae_mm_s")
PERTURBATION = 1e-9


def _perturbed(case, factor: float):
    params = dict(case.run.get("params") or {})
    for name in ("K_x", "K_y"):
        params[name] = float(params.get(name, 0.49)) * factor
    return dataclasses.replace(case, run={**case.run, "params": params}, golden=None)


def _with_run_metrics(case):
    if case.circular_test is not None:
        return case
    have = {limit.metric for limit in case.limits}
    missing = tuple(Limit(m, max=math.inf) for m in RUN_METRICS if m not in have)
    return dataclasses.replace(case, limits=case.limits + missing)


def _add_missing_lines(path: Path, metrics: list[str]) -> None:
    """Placeholder lines ``METRIC = { max = 0 }`` at the end of ``[limits]``, for rewrite_limits to fill."""
    lines = path.read_text().splitlines(keepends=True)
    start = next(k for k, line in enumerate(lines) if line.strip().startswith("[limits]"))
    end = next((k for k in range(start + 1, len(lines)) if lines[k].lstrip().startswith("[")), len(lines))
    while end > start + 1 and not lines[end - 1].strip():
        end -= 1
    lines[end:end] = [f"{m} = {{ max = 0 }}\n" for m in metrics]
    path.write_text("".join(lines))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", nargs="?", type=Path, default=Path("ci"))
    parser.add_argument("--write", action="store_true", help="rewrite the case files' limits")
    parser.add_argument("--jobs", type=int, default=None)
    args = parser.parse_args(argv)
    cases = [_with_run_metrics(c) for c in discover_cases([args.folder])]
    with tempfile.TemporaryDirectory(prefix="cosim-bands-") as tmp:
        runs = {label: run_cases([_perturbed(c, factor) if factor != 1.0 else dataclasses.replace(c, golden=None)
                                  for c in cases], Path(tmp) / label, args.jobs)
                for label, factor in (("as_is", 1.0), ("up", 1.0 + PERTURBATION), ("down", 1.0 - PERTURBATION))}
    failed = 0
    for k, case in enumerate(cases):
        results = {label: r[k] for label, r in runs.items()}
        if any(r.error for r in results.values()):
            print(f"{case.name}: a run failed: {[r.error for r in results.values() if r.error]}", file=sys.stderr)
            failed += 1
            continue
        measured = {c.metric: c.measured for c in results["as_is"].limits}
        spreads = {m: max(abs(c.measured - measured[m]) for label in ("up", "down")
                          for c in results[label].limits if c.metric == m) for m in measured}
        print(f"# {case.name}")
        for metric, value in measured.items():
            print(band_line(metric, value, spreads[metric]))
        if args.write:
            missing = [m for m in measured if f"\n{m} =" not in "\n" + case.path.read_text()]
            if missing:
                _add_missing_lines(case.path, missing)
            checks = [LimitResult(Limit(m), v, True) for m, v in measured.items()]
            rewrite_limits(case.path, checks, spreads)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

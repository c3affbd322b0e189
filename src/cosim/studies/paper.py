"""``cosim paper``: the paper's Table 1 and Figs. 4-9 regenerated on the bundled plant, then beaten.

Both Table 1 cases (``dc_disturbance``, ``model_error``) run with ``ccc`` and ``ccc_dob`` (the
paper's two controllers) and ``2dof`` (ours) on the canonical circle, first on the linear plant
(nonlinear effects off, as the paper simulated) and then with the plant's nonlinear effects on.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any, Sequence

from cosim.errors import CosimError
from cosim.results.progress import Progress

#: Table 1 of the paper: average errors on a circle [mm] (tracking, contour).
PAPER_TABLE1 = {
    ("dc_disturbance", "ccc"): (5.221, 3.454),
    ("dc_disturbance", "ccc_dob"): (2.332, 1.528),
    ("model_error", "ccc"): (3.639, 2.537),
    ("model_error", "ccc_dob"): (2.625, 1.489),
}
#: The paper's printed ratio rows [%] (tracking, contour).
PAPER_RATIOS = {"dc_disturbance": (46.67, 44.24), "model_error": (72.16, 58.69)}
CASE_TITLES = {"dc_disturbance": "DC disturbance, no modelling error",
               "model_error": "J = 1.2 Jn, B = 1.2 Bn, no disturbance"}
CONTROLLER_TITLES = {"ccc": "CCC", "ccc_dob": "CCC & D.O", "2dof": "2DOF (ours)"}
CASES = ("dc_disturbance", "model_error")
CONTROLLERS = ("ccc", "ccc_dob", "2dof")
PLANTS = {"linear": {"nonlinear": False}, "nonlinear": {"nonlinear": True}}
#: How the figures' titles name each plant.
PLANT_TITLES = {"linear": "linear plant (nonlinear effects off)", "nonlinear": "nonlinear plant (all effects on)"}
TABLE_COLUMNS = ("case", "controller", "plant", "tracking_error_mean_mm", "contour_error_mean_mm",
                 "contour_error_max_mm", "paper_tracking_error_mm", "paper_contour_error_mm")


@dataclasses.dataclass(frozen=True)
class PaperRun:
    case: str
    controller: str
    plant: str

    @property
    def folder(self) -> str:
        return f"{self.case}-{self.controller}-{self.plant}"


def _run_one(job: tuple[PaperRun, str, str]) -> dict[str, Any]:
    """Run one case in a worker process; return its summary (or the error)."""
    from cosim.master.runner import RunConfig, run

    spec, fmu, out = job
    config = RunConfig(fmu=Path(fmu), controller=spec.controller, trajectory="circle", scenario=spec.case,
                       params=dict(PLANTS[spec.plant]), out=Path(out) / "runs" / spec.folder, plot=False,
                       progress=False)
    try:
        report = run(config)
    except CosimError as exc:
        return {"status": "failed", "error": str(exc)}
    return report.summary


def run_all(fmu: Path, out: Path, jobs: int | None = None, plants: Sequence[str] = tuple(PLANTS),
            progress: Progress | None = None) -> dict[PaperRun, dict[str, Any]]:
    """Run every case, controller and plant; ``jobs`` worker processes (default: all cores).

    ``progress`` advances by one per finished run.
    """
    specs = [PaperRun(c, k, p) for p in plants for c in CASES for k in CONTROLLERS]
    work = [(s, str(fmu), str(out)) for s in specs]
    jobs = jobs or os.cpu_count() or 1
    results = []
    with contextlib.ExitStack() as stack:
        if jobs == 1:
            finished = map(_run_one, work)
        else:
            pool = stack.enter_context(ProcessPoolExecutor(max_workers=min(jobs, len(work))))
            finished = pool.map(_run_one, work)
        for result in finished:
            results.append(result)
            if progress is not None:
                progress.advance()
    return dict(zip(specs, results))


def table_rows(results: dict[PaperRun, dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows of ``table1.csv``."""
    rows = []
    for spec, s in results.items():
        paper = PAPER_TABLE1.get((spec.case, spec.controller)) if spec.plant == "linear" else None
        rows.append({
            "case": spec.case, "controller": spec.controller, "plant": spec.plant,
            "tracking_error_mean_mm": s.get("tracking_error_mean_mm"),
            "contour_error_mean_mm": s.get("contour_error_mean_mm"),
            "contour_error_max_mm": s.get("contour_error_max_mm"),
            "paper_tracking_error_mm": paper[0] if paper else None,
            "paper_contour_error_mm": paper[1] if paper else None,
        })
    return rows


def _fmt(value: Any, digits: int = 4) -> str:
    """Millimetres as the paper prints them; small values keep their micrometre digits."""
    if value is None:
        return ""
    return f"{value:.{digits}f}" if abs(value) >= 0.1 else f"{value:.{digits + 2}f}"


def format_table(results: dict[PaperRun, dict[str, Any]], markdown: bool = False) -> str:
    """Table 1 in the paper's layout, ours beside the paper's, with the ratio rows."""
    lines: list[str] = []
    header = ("case", "controller", "tracking mean [mm]", "paper", "contour mean [mm]", "paper",
              "contour max [mm]")
    plants = sorted({s.plant for s in results}, key=list(PLANTS).index)
    for plant in plants:
        title = ("Linear plant (nonlinear effects off, as the paper simulated)" if plant == "linear" else
                 "Plant with its nonlinear effects on (friction, backlash, compliance, coupling, ...)")
        body: list[tuple[str, ...]] = []
        for case in CASES:
            got = {k: results.get(PaperRun(case, k, plant), {}) for k in CONTROLLERS}
            for k in CONTROLLERS:
                paper = PAPER_TABLE1.get((case, k)) if plant == "linear" else None
                s = got[k]
                if s.get("status") == "failed" and "tracking_error_mean_mm" not in s:
                    body.append((CASE_TITLES[case] if k == CONTROLLERS[0] else "", CONTROLLER_TITLES[k],
                                 "failed: " + str(s.get("error"))[:60], "", "", "", ""))
                    continue
                body.append((CASE_TITLES[case] if k == CONTROLLERS[0] else "", CONTROLLER_TITLES[k],
                             _fmt(s.get("tracking_error_mean_mm")), _fmt(paper[0], 3) if paper else "",
                             _fmt(s.get("contour_error_mean_mm")), _fmt(paper[1], 3) if paper else "",
                             _fmt(s.get("contour_error_max_mm"))))
                if k == "ccc_dob":
                    ratio = _ratios(got["ccc"], got["ccc_dob"])
                    pr = PAPER_RATIOS[case] if plant == "linear" else None
                    body.append(("", "ratio CCC&D.O / CCC", ratio[0], f"{pr[0]:.2f} %" if pr else "",
                                 ratio[1], f"{pr[1]:.2f} %" if pr else "", ""))
        if markdown:
            lines += [f"**{title}**", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(row) + " |" for row in body]
            lines.append("")
        else:
            widths = [max(len(r[i]) for r in [header, *body]) for i in range(len(header))]
            lines += [title, "  ".join(h.ljust(w) for h, w in zip(header, widths)),
                      "  ".join("-" * w for w in widths)]
            lines += ["  ".join(c.ljust(w) for c, w in zip(row, widths)) for row in body]
            lines.append("")
    return "\n".join(lines)


def _ratios(ccc: dict[str, Any], dob: dict[str, Any]) -> tuple[str, str]:
    out = []
    for key in ("tracking_error_mean_mm", "contour_error_mean_mm"):
        a, b = ccc.get(key), dob.get(key)
        out.append(f"{100.0 * b / a:.2f} %" if a and b is not None else "")
    return out[0], out[1]


def write_table(results: dict[PaperRun, dict[str, Any]], out: Path) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = out / "table1.csv", out / "table1.md"
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=TABLE_COLUMNS)
        writer.writeheader()
        for row in table_rows(results):
            writer.writerow({k: ("" if v is None else v) for k, v in row.items()})
    md_path.write_text("# Table 1 of the paper, regenerated by `cosim paper`\n\nAverage errors over the motion "
                       "on the canonical circle (R = 20 mm, 50 mm/s), exact contour error.\n\n"
                       + format_table(results, markdown=True))
    return csv_path, md_path


def write_figures(out: Path, plant: str = "linear", progress: Progress | None = None) -> list[Path]:
    """The paper's Figs. 4-9 for ``plant``: path, tracking error, contour error for each case; ``progress``
    advances by one per case drawn."""
    from cosim.results import plots

    from cosim.trajectories import canonical_circle

    circle = canonical_circle()
    window = (circle.motion_start_s, circle.motion_end_s)
    paths = []
    number = 4
    for case in CASES:
        runs = {CONTROLLER_TITLES[k]: out / "runs" / PaperRun(case, k, plant).folder / "timeseries.csv"
                for k in CONTROLLERS}
        runs = {label: p for label, p in runs.items() if p.is_file()}
        drawn = plots.plot_comparison(runs, out, prefix=f"{case}-{plant}-",
                                      title=f"{CASE_TITLES[case]}; {PLANT_TITLES[plant]}",
                                      window_s=window)
        for k, path in enumerate(drawn):  # path, tracking error, contour error: the paper's order
            paths.append(path.replace(path.with_name(f"fig{number + k}-{path.name}")))
        number += 3
        if progress is not None:
            progress.advance(figures=f"{plant}, {case}")
    return paths


def paper(fmu: Path, out: Path, jobs: int | None = None, figures: bool = True) -> dict[PaperRun, dict[str, Any]]:
    """Run everything, print the table, write ``table1.csv``, ``table1.md``, the figures and ``summary.json``.

    ``out`` is taken as every command takes its folder (:class:`cosim.results.folder.ResultFolder`): staged and
    replaced whole. Interrupted (Ctrl-C, SIGTERM), it keeps the runs that finished, without table or figures, and
    ``summary.json`` says ``interrupted``.
    """
    from cosim.results.files import write_json_atomic
    from cosim.results.folder import ResultFolder

    runs = len(PLANTS) * len(CASES) * len(CONTROLLERS)
    with ResultFolder(out, command="paper") as folder:
        staging = folder.staging
        state: dict[str, Any] = {"status": "running", "runs": runs, "table": "table1.csv"}
        try:
            with Progress(runs + (len(PLANTS) * len(CASES) if figures else 0), "paper", unit="step") as bar:
                results = run_all(fmu, staging, jobs, progress=bar)
                bar.print(format_table(results))
                write_table(results, staging)
                if figures:
                    for plant in PLANTS:
                        write_figures(staging, plant, progress=bar)
        except BaseException as exc:
            for png in staging.glob("*.png"):  # half a set of figures is no result
                png.unlink()
            state.update(status="interrupted" if isinstance(exc, KeyboardInterrupt) else "failed",
                         error=str(exc) or type(exc).__name__, table=None)
            if (staging / "runs").is_dir():  # the runs that finished are kept
                write_json_atomic(staging / "summary.json", state)
                folder.commit()
            raise
        failed = sorted(s.folder for s, r in results.items() if r.get("status") != "completed")
        state.update(status="completed" if not failed else "completed with failed runs", failed=failed)
        write_json_atomic(staging / "summary.json", state)
        folder.commit()
    return results


README_START, README_END = "<!-- paper-table:start -->", "<!-- paper-table:end -->"
README_FIGURE = "fig6-dc_disturbance-linear-contour_error.png"
DIFFERENCES = ("The paper gives no plant numbers, so these runs use the published UBC MECH 467 table of "
               "docs/reference.md with gains and filters designed from it. The tracking errors land in the paper's "
               "regime (a few mm, dominated by the load offset under CCC alone, and the DOB removes the offset), "
               "while our contour errors with the DOB are several times below the paper's: the paper gives too "
               "little to say why (its sign error in eq. 17, corrected here, and its eq. 19, which does not "
               "measure the contour error and is replaced by the exact distance to the path, are candidates).")


def update_readme(readme: Path, out: Path, results: dict[PaperRun, dict[str, Any]]) -> None:
    """Replace the generated block of ``readme`` with the table and one figure (copied to docs/figures)."""
    import shutil

    text = readme.read_text()
    if README_START not in text or README_END not in text:
        raise CosimError(f"{readme} has no {README_START} ... {README_END} block to fill")
    if not (out / README_FIGURE).is_file():
        raise CosimError(f"{out / README_FIGURE} is missing: run cosim paper without --no-figures to use --readme")
    figures = readme.parent / "docs" / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(out / README_FIGURE, figures / README_FIGURE)
    block = "\n".join([README_START, "", "*Generated by `cosim paper --readme README.md`; do not edit by hand.*",
                        "", format_table(results, markdown=True).rstrip(), "", DIFFERENCES, "",
                        f"![Contour error, DC disturbance, linear plant](docs/figures/{README_FIGURE})", "",
                        README_END])
    head, rest = text.split(README_START, 1)
    readme.write_text(head + block + rest.split(README_END, 1)[1])

"""Mutation testing of cosim's numeric core: ``python tools/mutation.py MODULE [MODULE ...]``.

Python modules are mutated by mutmut (its mutants run in forked copies of one warmed-up pytest process, against
only the tests that cover the mutated function, so a module takes minutes); C sources by the small mutator below,
each mutant a rebuild of the native library or the FMU and a run of the module's tests. Both work in a scratch copy
of the checkout, never in it. The kill rate is counted over the non-equivalent mutants: ``tools/mutation_equivalent.txt``
lists the mutants judged equivalent, each with its reason.

Examples::

    python tools/mutation.py plants/units.py                  # one module and its tests (TARGETS)
    python tools/mutation.py --all                           # every module of TARGETS
    python tools/mutation.py native/fast_loop.c --sample 40   # C: 40 mutants spread over the file

See docs/contributing.md for the modules, their tests and the latest rates.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
EQUIVALENT = REPO / "tools" / "mutation_equivalent.txt"

#: Each core module (its path under src/cosim/, controllers/ or fmus/) and the tests that guard it.
TARGETS: dict[str, list[str]] = {
    "plants/units.py": ["tests/test_units_closed_form.py", "tests/test_plant_units.py", "tests/test_plant_file.py"],
    "plants/mapped.py": ["tests/test_mapped_closed_form.py", "tests/test_plant_file_units.py", "tests/test_plant_file.py",
                         "tests/test_plant_runs.py", "tests/test_plant_inputs_honest.py"],
    "plants/plantfile/variables.py": ["tests/test_plant_file_units.py", "tests/test_plant_file.py",
                                      "tests/test_plant_units.py"],
    "plants/plantfile/routes.py": ["tests/test_plant_file_units.py", "tests/test_plant_file.py"],
    "plants/plantfile/connections.py": ["tests/test_plant_file_units.py", "tests/test_plant_file.py"],
    "identification/estimators.py": ["tests/test_friction_points.py", "tests/test_estimators_closed_form.py",
                                     "tests/test_estimators_fits.py", "tests/test_estimators_edges.py",
                                     "tests/test_identify_axis_synthetic.py"],
    "identification/gates.py": ["tests/test_gates_closed_form.py"],
    "tuning/margins.py": ["tests/test_tuning_closed_form.py"],
    "tuning/model.py": ["tests/test_tuning_closed_form.py"],
    "metrics/circular.py": ["tests/test_circular_closed_form.py", "tests/test_circular_edges.py",
                            "tests/test_circular_hand_traces.py", "tests/test_circular_metrics.py"],
    "metrics/health.py": ["tests/test_run_health_closed_form.py", "tests/test_run_health.py"],
    "metrics/statistics.py": ["tests/test_statistics_streaming.py", "tests/test_metrics_errors.py",
                              "tests/test_summary_tool_point.py"],
    "master/algorithm.py": ["tests/test_master_closed_form.py", "tests/test_master_compiled_layout.py",
                            "tests/test_master_loop.py", "tests/test_fast_loop.py"],
    "control/qfilter.py": ["tests/test_qfilter_closed_form.py", "tests/test_qfilter.py"],
    "controllers/presets.py": ["tests/test_transcribed_numbers.py", "tests/test_presets_construction.py",
                               "tests/test_controllers_presets.py",
                               "tests/test_controllers_dual.py", "tests/test_controllers_circle.py"],
    "controllers/_blocks.py": ["tests/test_transcribed_numbers.py", "tests/test_controllers_presets.py",
                               "tests/test_controllers_dual.py", "tests/test_controllers_circle.py"],
    "native/fast_loop.c": ["tests/test_fast_loop_closed_form.py", "tests/test_saturation.py", "tests/test_fast_loop.py",
                           "tests/test_fast_loop_plant.py"],
    "native/csv_format.c": ["tests/test_csv_format.py"],
    "fmus/xytable/model.c": ["tests/test_fmu_closed_form.py", "tests/test_fmu_model_table.py",
                             "tests/test_fmu_model_check.py", "tests/test_fmu_me_derivatives.py",
                             "tests/test_fmu_framework_edges.py", "tests/test_fmu_accuracy.py"],
    "fmi/model_exchange.py": ["tests/test_model_exchange_closed_form.py", "tests/test_model_exchange.py"],
    "plants/ssp/reader.py": ["tests/test_ssp.py", "tests/test_ssp_closed_form.py"],
    "plants/ssp/system.py": ["tests/test_ssp.py", "tests/test_ssp_closed_form.py"],
    "fmus/framework/fmu_framework.c": ["tests/test_fmu_framework_edges.py", "tests/test_fmu_model_check.py",
                                       "tests/test_fmu_me_derivatives.py", "tests/test_fmu_calls.py"],
    "fmus/framework/me/fmu_model_exchange.c": ["tests/test_fmu_me_derivatives.py", "tests/test_model_exchange.py"],
    "fmus/framework/fmi3/fmu_framework3.c": ["tests/test_fmu_fmi3_edges.py", "tests/test_fmi3.py"],
    "fmus/framework/fmu_core.c": ["tests/test_fmu_framework_edges.py", "tests/test_fmu_closed_form.py",
                                  "tests/test_fmu_calls.py"],
}


def _source(module: str) -> Path:
    """The file of ``module`` in the checkout."""
    if module.startswith("controllers/"):
        return REPO / module
    if module.startswith("fmus/"):
        return REPO / module
    return REPO / "src" / "cosim" / module


# -- Python: mutmut in a scratch copy ----------------------------------------------------------------------------------
def _ignore_for_copy(top: Path):
    """shutil.copytree's ignore: caches and mutmut's folder everywhere; run outputs (``results``, ``site``) only at
    the top of the checkout, never a package of that name (``src/cosim/results``)."""
    everywhere = shutil.ignore_patterns("__pycache__", "*.pyc", "mutants", ".git")
    top = top.resolve()

    def ignore(directory: str, names: list[str]) -> set[str]:
        skipped = set(everywhere(directory, names))
        if Path(directory).resolve() == top:
            skipped |= {name for name in names if name in ("results", "site")}
        return skipped

    return ignore


def _scratch_copy() -> Path:
    """A copy of the checkout with one source tree, src/cosim (controllers and fmus inside it, as installed)."""
    root = Path(tempfile.mkdtemp(prefix="cosim-mutation-"))
    ignore = _ignore_for_copy(REPO)
    shutil.copytree(REPO / "src" / "cosim", root / "src" / "cosim", ignore=ignore)
    shutil.copytree(REPO / "controllers", root / "src" / "cosim" / "controllers", ignore=ignore)
    shutil.copytree(REPO / "fmus", root / "src" / "cosim" / "fmus", ignore=ignore)
    for name in ("tests", "fmus", "ci", "examples", "docs", ".ci"):
        if (REPO / name).exists():
            shutil.copytree(REPO / name, root / name, ignore=ignore)
    for name in ("README.md", "mkdocs.yml", ".gitignore"):
        if (REPO / name).exists():
            shutil.copy2(REPO / name, root / name)
    return root


def _mutmut_config(module: str, tests: list[str]) -> str:
    path = f"src/cosim/{module}"
    also = ["tests", "fmus", "ci", "examples", "docs", ".ci", "README.md", "mkdocs.yml", ".gitignore"]
    return "\n".join([
        "[tool.mutmut]",
        'source_paths = ["src"]',
        f"only_mutate = [{json.dumps(path)}]",
        f"tests_dir = {json.dumps(tests)}",
        f"also_copy = {json.dumps(also)}",
        # the wording of messages is not the numeric core: its literals are not mutated (tests still check the
        # messages where the user's words matter)
        'disable_mutation_types = ["string"]',
        "",
        "[tool.pytest.ini_options]",
        'testpaths = ["tests"]',
        # a mutant that blocks the loop (waiting, so mutmut's CPU-time limit never fires) is killed after a minute:
        # no targeted test takes more than a few seconds unmutated
        "timeout = 60",
        "",
    ])


@dataclass
class Outcome:
    """The mutants of one module by status, and those judged equivalent."""

    module: str
    status: dict[str, str] = field(default_factory=dict)
    equivalent: dict[str, str] = field(default_factory=dict)
    wall_s: float = 0.0

    def count(self, *statuses: str) -> int:
        return sum(1 for name, s in self.status.items() if s in statuses and name not in self.equivalent)

    @property
    def killed(self) -> int:
        return self.count("killed", "timeout", "caught by type check", "segfault")

    @property
    def survived(self) -> list[str]:
        return sorted(n for n, s in self.status.items() if s == "survived" and n not in self.equivalent)

    @property
    def unreached(self) -> list[str]:
        """Mutants of code that only runs at import (a table built once): mutmut's trampolines cannot reach them."""
        return sorted(n for n, s in self.status.items() if s == "no tests" and n not in self.equivalent)

    @property
    def counted(self) -> int:
        return self.killed + len(self.survived)

    @property
    def rate(self) -> float:
        return self.killed / self.counted if self.counted else float("nan")


def run_python(module: str, tests: list[str], max_children: int, keep: bool) -> Outcome:
    root = _scratch_copy()
    (root / "pyproject.toml").write_text(_mutmut_config(module, tests))
    started = time.perf_counter()
    env = {**os.environ, "XDG_CACHE_HOME": str(root / ".cache")}  # the native library built fresh, not shared
    try:
        subprocess.run([sys.executable, "-m", "mutmut", "run", "--max-children", str(max_children)], cwd=root,
                       env=env, check=False, stdout=subprocess.DEVNULL)
        listing = subprocess.run([sys.executable, "-m", "mutmut", "results", "--all", "true"], cwd=root, env=env,
                                 capture_output=True, text=True, check=False).stdout
    finally:
        if not keep:
            shutil.rmtree(root, ignore_errors=True)
        else:
            print(f"scratch copy kept: {root}")
    outcome = Outcome(module, wall_s=time.perf_counter() - started)
    for line in listing.splitlines():
        name, sep, status = line.strip().rpartition(": ")
        if sep and name:
            outcome.status[name] = status.strip()
    outcome.equivalent = {n: r for n, r in equivalents().get(module, {}).items() if n in outcome.status}
    return outcome


# -- C: our own mutator ------------------------------------------------------------------------------------------------
#: (pattern, replacement, what it models): one mutant per match.
C_OPERATORS: list[tuple[str, str, str]] = [
    (r"(?<![<>=!&|+\-*/])<(?![<=])", "<=", "< to <="),
    (r"<=", "<", "<= to <"),
    (r"(?<![-<>=!])>(?![>=])", ">=", "> to >="),
    (r">=", ">", ">= to >"),
    (r"(?<![+\-*/=!<>&|])\+(?![+=])", "-", "+ to -"),
    (r"(?<![+\-*/=!<>&|eE])-(?![-=>])(?=[ (a-zA-Z_])", "+", "- to +"),
    (r"(?<![*/])\*(?![*/=])(?= )", "/", "* to /"),
    (r"&&", "||", "&& to ||"),
    (r"\|\|", "&&", "|| to &&"),
    (r"(?<![\w.])(\d+\.\d*)(?![\w.])", None, "constant + 10 %"),
    (r"\bfabs\(", "(", "fabs dropped"),
]


#: Marks a C mutant inside a comment after code: kept in the list (the numbers of the others stay), never run.
COMMENT_MARK = " (in a comment)"


def c_mutants(text: str) -> list[tuple[int, str, str]]:
    """Every (line number, mutated text, description) of ``text``, skipping comments and preprocessor lines."""
    mutants = []
    lines = text.splitlines(keepends=True)
    in_comment = False
    for k, line in enumerate(lines):
        stripped = line.strip()
        if in_comment:
            in_comment = "*/" not in stripped
            continue
        if stripped.startswith("/*"):
            in_comment = "*/" not in stripped
            continue
        if stripped.startswith(("#", "//", "*")) or not stripped:
            continue
        code = line.split("//")[0]
        comment_at = code.find("/*")  # a comment after the code: its mutants are listed but never run
        if comment_at >= 0 and "*/" not in code[comment_at:]:
            in_comment = True
        for pattern, replacement, operator in C_OPERATORS:
            for match in re.finditer(pattern, code):
                if code.count('"', 0, match.start()) % 2:  # inside a string
                    continue
                what = operator + (COMMENT_MARK if 0 <= comment_at <= match.start() else "")
                new = replacement
                if new is None:
                    value = float(match.group(1))
                    if value in (0.0, 1.0):
                        continue
                    new = repr(value * 1.1)
                mutated = code[:match.start()] + new + code[match.end():] + line[len(code):]
                mutants.append((k + 1, "".join(lines[:k]) + mutated + "".join(lines[k + 1:]), what))
    return mutants


def run_c(module: str, tests: list[str], limit: int | None, keep: bool, sample: int | None = None,
          only: list[int] | None = None) -> Outcome:
    """Each mutant of a C source: copy, rebuild (the native library is compiled on first use; the FMU by
    ``cosim build-fmu``), run the tests; a failing test or build kills it."""
    source = _source(module)
    text = source.read_text()
    mutants = list(enumerate(c_mutants(text)))[:limit] if limit else list(enumerate(c_mutants(text)))
    if sample and sample < len(mutants):  # evenly spread over the file, the same ones every time
        mutants = [mutants[round(k * (len(mutants) - 1) / max(sample - 1, 1))] for k in range(sample)]
    if only is not None:  # the mutants of these numbers (the last field of a mutant's name)
        mutants = [m for m in mutants if m[0] in set(only)]
    outcome = Outcome(module)
    started = time.perf_counter()
    root = Path(tempfile.mkdtemp(prefix="cosim-mutation-c-"))
    try:
        shutil.copytree(REPO, root / "repo", ignore=_ignore_for_copy(REPO))
        copy = root / "repo" / source.relative_to(REPO)
        t0 = time.perf_counter()
        if _c_verdict(root, module, tests, timeout_s=900.0) != "survived":
            raise SystemExit(f"the tests of {module} fail without a mutant: {' '.join(tests)}")
        timeout_s = max(30.0, 10.0 * (time.perf_counter() - t0))  # a mutant that hangs the tests is caught
        for k, (line_no, mutated, what) in mutants:  # k: the mutant's number in the whole file
            if what.endswith(COMMENT_MARK):
                continue
            name = f"{module}:{line_no}:{what}:{k}"
            copy.write_text(mutated)
            outcome.status[name] = _c_verdict(root, module, tests, timeout_s)
            print(f"  {outcome.status[name]:9s} {name}", flush=True)
        copy.write_text(text)
    finally:
        if keep:
            print(f"scratch copy kept: {root}")
        else:
            shutil.rmtree(root, ignore_errors=True)
    outcome.wall_s = time.perf_counter() - started
    outcome.equivalent = {n: r for n, r in equivalents().get(module, {}).items() if n in outcome.status}
    return outcome


def _c_verdict(root: Path, module: str, tests: list[str], timeout_s: float) -> str:
    """``killed`` if the mutant in ``root`` does not build, fails a test or makes them run past ``timeout_s``."""
    repo = root / "repo"
    env = {**os.environ, "XDG_CACHE_HOME": str(root / "cache"), "PYTHONPATH": str(repo / "src")}
    if module.startswith("native/"):  # a mutant the compiler refuses is caught (cosim would fall back to Python)
        built = subprocess.run([sys.executable, "-c", "from cosim import native; import sys; "
                                "sys.exit(native.library() is None)"], cwd=repo, env=env, capture_output=True)
        if built.returncode != 0:
            return "killed"
    # the framework is built into the bundled (FMI 2.0 CS) model; its ME and FMI 3.0 entry points are not, and the
    # tests that exercise them build their own FMUs from the sources
    if module.startswith("fmus/") and Path(module).parent.name not in ("me", "fmi3"):
        model = repo / ("fmus/xytable" if module.startswith("fmus/framework/") else Path(module).parent)
        built = subprocess.run([sys.executable, "-m", "cosim.cli", "build-fmu", str(model), "--out",
                                str(repo / "fmus" / f"{model.name}.fmu")], cwd=repo, env=env, capture_output=True)
        if built.returncode != 0:
            return "killed"  # does not compile
    try:
        run = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                              "-o", f"rootdir={repo}", *tests], cwd=repo, env=env, capture_output=True,
                             timeout=timeout_s)
    except subprocess.TimeoutExpired:  # the child is killed by subprocess.run
        return "killed"
    return "killed" if run.returncode != 0 else "survived"


# -- equivalents and the report -----------------------------------------------------------------------------------------
def equivalents() -> dict[str, dict[str, str]]:
    """``module -> {mutant: reason}`` from tools/mutation_equivalent.txt (``MODULE MUTANT  # REASON``)."""
    table: dict[str, dict[str, str]] = {}
    if not EQUIVALENT.is_file():
        return table
    for line in EQUIVALENT.read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        head, _, reason = line.partition("#")
        parts = head.split(None, 1)
        if len(parts) == 2 and reason.strip():
            table.setdefault(parts[0], {})[parts[1].strip()] = reason.strip()
    return table


def report(outcomes: list[Outcome]) -> str:
    lines = ["| module | mutants | equivalent | import-time only | killed | survived | kill rate | wall |",
             "|---|---|---|---|---|---|---|---|"]
    for o in outcomes:
        lines.append(f"| `{o.module}` | {len(o.status)} | {len(o.equivalent)} | {len(o.unreached)} | {o.killed} | "
                     f"{len(o.survived)} | {100 * o.rate:.1f} % | {o.wall_s:.0f} s |")
    for o in outcomes:
        if o.survived:
            lines += ["", f"survivors of {o.module}:"] + [f"  {name}" for name in o.survived]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("modules", nargs="*", help=f"modules of the core: {', '.join(TARGETS)}")
    parser.add_argument("--all", action="store_true", help="every module of the core")
    parser.add_argument("--tests", nargs="+", help="tests to run instead of the module's own (TARGETS)")
    parser.add_argument("--max-children", type=int, default=max(1, (os.cpu_count() or 2)),
                        help="parallel mutants (Python modules; default: the cores)")
    parser.add_argument("--limit", type=int, help="C: only the first N mutants")
    parser.add_argument("--sample", type=int, help="C: N mutants spread evenly over the file")
    parser.add_argument("--only", type=lambda text: [int(k) for k in text.split(",")],
                        help="C: only the mutants of these numbers (e.g. 12,40: the survivors of a run)")
    parser.add_argument("--keep", action="store_true", help="keep the scratch copy (to look at a survivor)")
    parser.add_argument("--json", type=Path, help="also write the outcomes as JSON")
    args = parser.parse_args(argv)
    modules = list(TARGETS) if args.all else args.modules
    if not modules:
        parser.error("name a module (or --all)")
    outcomes = []
    for module in modules:
        if module not in TARGETS and not args.tests:
            parser.error(f"{module} is not a core module ({', '.join(TARGETS)}); give --tests for another one")
        tests = [t for t in (args.tests or TARGETS[module]) if (REPO / t.split("::")[0]).is_file()]  # files or node ids
        if not tests:
            parser.error(f"none of the tests of {module} exists")
        print(f"{module}: mutating against {', '.join(tests)}", flush=True)
        if module.endswith(".c"):
            outcomes.append(run_c(module, tests, args.limit, args.keep, args.sample, args.only))
        else:
            outcomes.append(run_python(module, tests, args.max_children, args.keep))
        print(report(outcomes[-1:]), flush=True)
    print()
    print(report(outcomes))
    if args.json:
        args.json.write_text(json.dumps([{"module": o.module, "status": o.status, "equivalent": o.equivalent,
                                          "killed": o.killed, "survived": o.survived, "unreached": o.unreached, "rate": o.rate,
                                          "wall_s": o.wall_s} for o in outcomes], indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

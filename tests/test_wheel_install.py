"""The built wheel, installed outside the checkout, runs its own plant: `cosim run`, `cosim paper`, `cosim build-fmu`.

The wheel is built from this checkout and installed (``--no-deps``) into a new virtual environment
that does not see the checkout. Its dependencies are not downloaded again: a ``.pth`` file puts
the test environment's site-packages folders behind the new environment's own (a ``.pth`` line adds
a folder to ``sys.path`` without running the ``.pth`` files inside it, so the checkout's editable
install stays invisible; the test asserts that ``cosim`` is imported from the new environment).
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import site
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(command: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 300
         ) -> subprocess.CompletedProcess:
    result = subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert result.returncode == 0, f"{' '.join(command)} exited {result.returncode}:\n{result.stdout}\n{result.stderr}"
    return result


_ROOT_FOLDERS_LEFT_OUT = {".git", "build", "dist", "tests", "benchmarks", "docs", "ci"}


def _not_sources(folder: str, names: list[str]) -> set[str]:
    """Names copytree leaves out: virtual environments, caches, build output, and the checkout's result folders."""
    left_out = {n for n in names if n == "__pycache__" or n.endswith(".egg-info") or
                (Path(folder, n) / "pyvenv.cfg").is_file()}
    if Path(folder) == REPO:
        left_out |= {n for n in names if n in _ROOT_FOLDERS_LEFT_OUT or not (Path(folder, n).is_file() or
                                                                             n in ("src", "controllers", "fmus"))}
    return left_out


def _build_wheel(out: Path) -> Path:
    """The wheel of the checkout; without build isolation when this environment can build one (no download)."""
    setuptools_version = tuple(int(p) for p in __import__("setuptools").__version__.split(".")[:2])
    offline = importlib.util.find_spec("wheel") is not None or setuptools_version >= (70, 1)
    command = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "-w", str(out), str(REPO)]
    if offline:
        command.insert(4, "--no-build-isolation")
    # build from a copy: an in-tree build would leave build/ and egg-info folders in the checkout
    source = out / "src"
    shutil.copytree(REPO, source, ignore=_not_sources)
    command[-1] = str(source)
    _run(command, cwd=out)
    wheels = list(out.glob("xycosim-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str], Path]:
    """(the new environment's bin folder, its environment variables, the wheel)."""
    root = tmp_path_factory.mktemp("wheel")
    wheel = _build_wheel(root)
    env_dir = root / "env"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    bin_dir = env_dir / "bin"
    python = bin_dir / "python"
    purelib = Path(_run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                        cwd=root).stdout.strip())
    _run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", "--quiet",
          str(wheel)], cwd=root)
    outer = [p for p in site.getsitepackages() + [site.getusersitepackages()] if Path(p).is_dir()]
    (purelib / "zz_test_dependencies.pth").write_text("\n".join(outer) + "\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    env.update(PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}", MPLBACKEND="Agg", PYTHONNOUSERSITE="1")
    where = _run([str(python), "-c", "import cosim; print(cosim.__file__)"], cwd=root, env=env).stdout.strip()
    assert Path(where).is_relative_to(env_dir), f"cosim imported from {where}, not from the installed wheel"
    return bin_dir, env, wheel


def test_wheel_carries_the_bundled_plant_and_its_sources(installed) -> None:
    _, _, wheel = installed
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
    for name in ("cosim/fmus/xytable.fmu", "cosim/fmus/xytable.toml", "cosim/fmus/framework/fmu_framework.c",
                 "cosim/fmus/framework/fmu_framework.h", "cosim/fmus/xytable/model.c", "cosim/fmus/xytable/model.h",
                 "cosim/fmus/xytable/modelDescription.xml", "cosim/fmus/faulty/model.c"):
        assert name in names, name
    with zipfile.ZipFile(wheel) as archive:
        assert archive.read("cosim/fmus/xytable.fmu") == (REPO / "fmus" / "xytable.fmu").read_bytes()


def test_run_and_paper_from_an_empty_folder(installed, tmp_path: Path) -> None:
    bin_dir, env, _ = installed
    cosim = str(bin_dir / "cosim")
    result = _run([cosim, "run"], cwd=tmp_path, env=env)
    assert "contour error mean" in result.stdout
    summary = json.loads((tmp_path / "results" / "run" / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["steps"] > 2000
    assert Path(summary["fmu"]["file"]).is_relative_to(bin_dir.parent)  # the wheel's bundled plant
    assert sorted(p.name for p in (tmp_path / "results" / "run").glob("*.png"))  # the plots import from the wheel
    _run([cosim, "paper"], cwd=tmp_path, env=env)  # its default folder beside the run's
    assert (tmp_path / "results" / "paper" / "table1.md").is_file()
    assert len(list((tmp_path / "results" / "paper").glob("fig*.png"))) == 12
    assert (tmp_path / "results" / "run" / "summary.json").is_file()


@pytest.mark.skipif(shutil.which(os.environ.get("CC", "gcc")) is None, reason="no C compiler")
def test_build_fmu_from_the_installed_sources(installed, tmp_path: Path) -> None:
    bin_dir, env, _ = installed
    result = _run([str(bin_dir / "cosim"), "build-fmu"], cwd=tmp_path, env=env)
    built = tmp_path / "xytable.fmu"
    assert built.is_file() and str(built) in result.stdout
    with zipfile.ZipFile(built) as fresh, zipfile.ZipFile(REPO / "fmus" / "xytable.fmu") as bundled:
        assert fresh.read("modelDescription.xml") == bundled.read("modelDescription.xml")
        assert sorted(fresh.namelist()) == sorted(bundled.namelist())
    _run([str(bin_dir / "cosim"), "run", "--fmu", "xytable.fmu", "--no-plot", "--out", "rebuilt"], cwd=tmp_path,
         env=env)


def test_pyproject_lists_every_package_of_the_source_tree() -> None:
    """A subpackage missing from [tool.setuptools] packages is silently left out of the wheel."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {"cosim." + ".".join(p.parent.relative_to(REPO / "src" / "cosim").parts) if p.parent != REPO / "src" / "cosim"
             else "cosim" for p in (REPO / "src" / "cosim").rglob("__init__.py")}
    found |= {"cosim.controllers", "cosim.fmus"}
    assert found <= listed, f"add {sorted(found - listed)} to packages in pyproject.toml"


def _pyproject() -> dict:
    try:
        import tomllib
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib
    return tomllib.loads((REPO / "pyproject.toml").read_text())


def test_license_file_matches_the_declared_license() -> None:
    project = _pyproject()["project"]
    assert project["license"] == {"text": "MIT"}
    assert (REPO / "LICENSE").read_text().startswith("MIT License")


def test_ci_workflow_tests_every_python_the_package_claims() -> None:
    import re

    project = _pyproject()["project"]
    claimed = sorted(c.rsplit(" ", 1)[1] for c in project["classifiers"] if c.startswith("Programming Language :: Python :: 3."))
    assert project["requires-python"] == f">={claimed[0]}"
    workflow = (REPO / ".github" / "workflows" / "ci.yml").read_text()
    matrix = re.search(r"python-version: \[([^]]+)\]", workflow).group(1)
    assert sorted(v.strip().strip('"') for v in matrix.split(",")) == claimed

"""The output folder holds one consistent run, and the exit code tells the truth (issue 13).

Each test reproduces a way a result used to be lost, mixed or misreported: two runs into one folder, a run
that fails over an older result, a killed run, a full disk or a file-size limit, a controller that calls
``sys.exit``, an FMU that calls ``exit()``.
"""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.fmi.build import build_fmu
from cosim.results.recorders import CsvRecorder

REPO = Path(__file__).resolve().parents[1]
XYTABLE = REPO / "fmus" / "xytable.fmu"
COMMAND = [sys.executable, "-c", "from cosim.cli import console_main; console_main()"]

CONTROLLER = """
import os, sys, time
from cosim.controller import Controller

class Held(Controller):
    def __init__(self, sample_time_s, nominal):
        super().__init__(sample_time_s, nominal)

    def reset(self):
        {reset}

    def update(self, t, ref, meas):
        {update}
        return 0.0, 0.0
"""


def controller_file(folder: Path, reset: str = "pass", update: str = "pass", head: str = "") -> Path:
    path = folder / f"controller_{abs(hash((reset, update, head)))}.py"
    path.write_text(head + textwrap.dedent(CONTROLLER).format(reset=reset, update=update))
    return path


def run_args(out: Path, *extra: str, stop_time_s: float = 0.2) -> list[str]:
    return ["run", "--fmu", str(XYTABLE), "--stop-time", str(stop_time_s), "--no-plot", "--out", str(out),
            "--controller", "p", *extra]


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def data_rows(out: Path) -> int:
    with (out / "timeseries.csv").open() as fh:
        return sum(1 for _ in fh) - 1


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def wait_for(path: Path, timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while not path.exists():
        assert time.monotonic() < end, f"{path} did not appear"
        time.sleep(0.05)


@pytest.fixture
def blocked_run(tmp_path: Path):
    """A ``cosim run`` subprocess into ``tmp_path/out`` that holds the folder until ``go`` exists."""
    started, go = tmp_path / "started", tmp_path / "go"
    wait = f"open({str(started)!r}, 'w').close()\n        while not os.path.exists({str(go)!r}): time.sleep(0.02)"
    ctrl = controller_file(tmp_path, reset=wait)
    proc = subprocess.Popen(COMMAND + run_args(tmp_path / "out", "--controller", str(ctrl)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(started)
        yield proc, go
    finally:
        go.touch()
        if proc.poll() is None:
            proc.kill()
        proc.communicate()


# ---------------------------------------------------------------------------------------- one folder, one run

def test_a_second_run_into_a_busy_folder_is_refused(blocked_run, tmp_path: Path, capsys) -> None:
    proc, go = blocked_run
    assert main(run_args(tmp_path / "out")) == 13
    err = capsys.readouterr().err
    assert "is in use by another run" in err and f"pid {proc.pid}" in err
    go.touch()
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert data_rows(tmp_path / "out") == 201  # the first run's rows only, never interleaved
    assert summary(tmp_path / "out")["status"] == "completed"


def test_a_killed_run_releases_the_folder_and_its_staging_is_removed(blocked_run, tmp_path: Path) -> None:
    proc, _ = blocked_run
    staging = [p for p in tmp_path.iterdir() if p.name.startswith(".out.staging-")]
    assert staging, "the run writes into a staging folder beside --out"
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert main(run_args(tmp_path / "out")) == 0
    assert not any(p.name.startswith(".out.") for p in tmp_path.iterdir())  # no staging, no lock left
    assert summary(tmp_path / "out")["status"] == "completed" and data_rows(tmp_path / "out") == 201


def test_a_run_killed_between_the_renames_of_its_commit_leaves_the_previous_result(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(run_args(out)) == 0
    before = snapshot(out)
    os.rename(out, tmp_path / ".out.old-99999")  # the state right after the first of the two renames
    (tmp_path / ".out.staging-99999").mkdir()
    from cosim.results.folder import ResultFolder

    # and the lock file of the killed run, which only a release removes
    ResultFolder(out)._lock_path.write_text("pid 99999 since 2026-12-24 12:00:00\n")

    with ResultFolder(out) as folder:
        assert snapshot(out) == before  # the previous result is back in place
        assert not (tmp_path / ".out.staging-99999").exists()
        folder.discard()


# ---------------------------------------------------------------------------------------- no stale results

@pytest.mark.parametrize("reset", ["raise RuntimeError('boom')", "sys.exit(0)"])
def test_a_run_failing_before_its_first_step_leaves_the_previous_result_untouched(tmp_path: Path, capsys,
                                                                                  reset) -> None:
    out = tmp_path / "out"
    assert main(run_args(out)) == 0
    before = snapshot(out)
    assert main(run_args(out, "--controller", str(controller_file(tmp_path, reset=reset)))) == 5
    assert "reset()" in capsys.readouterr().err
    assert snapshot(out) == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out")] == []


def test_a_failed_run_replaces_the_folder_with_its_rows_and_a_failed_summary(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main([a for a in run_args(out, stop_time_s=0.5) if a != "--no-plot"]) == 0
    assert (out / "contour_error.png").is_file()  # a plot of the earlier run
    ctrl = controller_file(tmp_path, update="if t > 0.1: raise ValueError('diverged')")
    assert main(run_args(out, "--controller", str(ctrl))) == 5
    assert sorted(p.name for p in out.iterdir()) == [".cosim-result.json", "summary.json",
                                                     "timeseries.csv"]  # no stale plot
    s = summary(out)
    assert s["status"] == "failed" and s["complete"] is False and s["exit_code"] == 5
    assert "diverged" in s["error"] and data_rows(out) == s["rows_written"] == 102


def test_a_folder_holding_other_files_is_refused(tmp_path: Path, capsys) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    assert main(run_args(tmp_path)) == 12
    assert "holds files that are not part of a cosim result (notes.txt" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("where, message", [("file", "is a file, not a folder"),
                                            ("under", "which is a file, not a folder")])
def test_out_that_is_a_file_or_under_one_is_a_message(tmp_path: Path, capsys, where, message) -> None:
    f = tmp_path / "afile"
    f.write_text("x")
    assert main(run_args(f if where == "file" else f / "sub")) == 12
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_summary_has_the_mode_of_the_other_result_files(tmp_path: Path) -> None:
    assert main(run_args(tmp_path / "out")) == 0
    modes = {p.name: p.stat().st_mode & 0o777 for p in (tmp_path / "out").iterdir()}
    assert modes["summary.json"] == modes["timeseries.csv"]


# ---------------------------------------------------------------------------------------- no exit 0 on a lost result

def _file_size_limit(limit_bytes: int):
    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails with EFBIG instead of killing us
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return limit


@pytest.mark.parametrize("stop_time_s", [2.0, 25.0])  # rows written in process, and by the background writer
def test_a_file_size_limit_truncating_the_time_series_is_an_error(tmp_path: Path, stop_time_s: float) -> None:
    out = tmp_path / "out"
    proc = subprocess.run(COMMAND + run_args(out, stop_time_s=stop_time_s), capture_output=True, text=True,
                          preexec_fn=_file_size_limit(200_000), timeout=120)
    assert proc.returncode == 12, proc.stderr
    assert "Traceback" not in proc.stderr and "file-size limit" in proc.stderr
    s = summary(out)
    assert s["status"] == "failed" and s["complete"] is False and s["exit_code"] == 12
    assert (out / "timeseries.csv").stat().st_size <= 200_000


def test_a_full_disk_is_an_error_and_the_rows_before_are_kept(tmp_path: Path, monkeypatch, capsys) -> None:
    written = CsvRecorder.chunk

    def chunk(self, rows):
        if self.rows_written >= 4096:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path))
        written(self, rows)

    monkeypatch.setattr(CsvRecorder, "chunk", chunk)
    out = tmp_path / "out"
    assert main(run_args(out, stop_time_s=10.0)) == 12
    assert "the disk is full" in capsys.readouterr().err
    s = summary(out)
    assert s["status"] == "failed" and s["exit_code"] == 12 and data_rows(out) == 4096


def test_sys_exit_at_import_is_a_controller_failure(tmp_path: Path, capsys) -> None:
    ctrl = controller_file(tmp_path, head="import sys\nsys.exit(0)\n")
    assert main(run_args(tmp_path / "out", "--controller", str(ctrl))) == 5
    assert "called sys.exit(0) while it was imported" in capsys.readouterr().err


@pytest.mark.parametrize("code", [0, 3])
def test_sys_exit_in_update_is_a_controller_failure_with_the_rows_kept(tmp_path: Path, capsys, code) -> None:
    ctrl = controller_file(tmp_path, update=f"if t >= 0.05: sys.exit({code})")
    out = tmp_path / "out"
    assert main(run_args(out, "--controller", str(ctrl))) == 5
    assert f"called sys.exit({code})" in capsys.readouterr().err
    s = summary(out)
    assert s["status"] == "failed" and s["exit_code"] == 5 and data_rows(out) == 51


@pytest.fixture(scope="module")
def faulty_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_fmu(REPO / "fmus" / "faulty", tmp_path_factory.mktemp("faulty") / "faulty.fmu")


def test_an_fmu_calling_exit_in_process_is_a_failed_run(faulty_fmu: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = ["run", "--fmu", str(faulty_fmu), "--controller", "p", "--param", "fault=7", "--param",
            "fault_time=0.2", "--stop-time", "0.5", "--no-plot", "--out", str(out)]
    proc = subprocess.run(COMMAND + args, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 9, proc.stderr
    assert "called exit(3)" in proc.stderr
    s = summary(out)
    assert s["status"] == "failed" and s["complete"] is False and s["exit_code"] == 9
    assert not any(p.name.startswith(".out.") for p in tmp_path.iterdir())

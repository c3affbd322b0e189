"""One rule for every command's output folder: locked, staged, replaced whole, never mixed with the user's files
or another command's result (:class:`cosim.results.folder.ResultFolder`)."""

from __future__ import annotations

import errno
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.results.folder import MARKER, ResultFolder, read_marker

REPO = Path(__file__).resolve().parents[1]
XYTABLE = REPO / "fmus" / "xytable.fmu"
COMMAND = [sys.executable, "-c", "from cosim.cli import console_main; console_main()"]
QUICK_RUN = ["--stop-time", "0.2", "--no-plot", "--controller", "p"]
QUICK_IDENTIFY = ["--axes", "x", "--no-plot", "--param", "nonlinear=false"]


def leftovers(parent: Path) -> list[str]:
    """Staging folders, locks and temporary files beside or inside the results."""
    return sorted(str(p.relative_to(parent)) for p in parent.rglob(".*")
                  if p.name != MARKER and (".staging-" in p.name or p.name.endswith((".lock", ".tmp"))
                                           or ".old-" in p.name))


def test_the_default_folders_of_every_command_coexist(tmp_path, monkeypatch):
    """circular-test, check and identify, then the main command with its defaults: each has a folder of its own."""
    monkeypatch.chdir(tmp_path)
    assert main(["circular-test", "--controller", "p", "--directions", "ccw", "--no-plot", "--param",
                 "nonlinear=false"]) == 0
    assert main(["check", str(REPO / "ci" / "circle_nominal_p.toml")]) == 0
    assert main(["identify", *QUICK_IDENTIFY]) == 0
    assert main(["run", *QUICK_RUN]) == 0
    assert main(["run", *QUICK_RUN]) == 0  # and again: it replaces its own result
    results = tmp_path / "results"
    assert {p.name for p in results.iterdir()} == {"circular-test", "check", "identify", "run"}
    assert {p.name: read_marker(p)["command"] for p in results.iterdir()} == {
        "circular-test": "circular-test", "check": "check", "identify": "identify", "run": "run"}
    assert (results / "identify" / "identified.toml").is_file() and (results / "run" / "summary.json").is_file()
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("owner, command", [
    ("paper", ["run", *QUICK_RUN]),
    ("run", ["identify", *QUICK_IDENTIFY]),
    ("identify", ["circular-test", "--directions", "ccw", "--no-plot"]),
    ("sweep", ["check", str(REPO / "ci" / "circle_nominal_p.toml")]),
])
def test_a_result_of_another_command_is_not_replaced(tmp_path, capsys, owner, command):
    out = tmp_path / "taken"
    out.mkdir()
    (out / MARKER).write_text(json.dumps({"command": owner, "entries": ["table1.csv"]}))
    (out / "table1.csv").write_text("a result\n")
    assert main([*command, "--out", str(out)]) == 12
    err = capsys.readouterr().err
    assert f"holds the result of `cosim {owner}`" in err and f"`cosim {command[0]}` replaces its whole" in err
    assert (out / "table1.csv").read_text() == "a result\n" and leftovers(tmp_path) == []


def test_a_folder_holding_other_results_is_not_replaced(tmp_path, capsys):
    """`--out results` while results/ holds the default folders of other commands."""
    assert main(["run", *QUICK_RUN, "--out", str(tmp_path / "results" / "run")]) == 0
    assert main(["run", *QUICK_RUN, "--out", str(tmp_path / "results")]) == 12
    assert "holds other cosim results (run/)" in capsys.readouterr().err
    assert (tmp_path / "results" / "run" / "summary.json").is_file()


@pytest.mark.parametrize("command", [["identify", *QUICK_IDENTIFY], ["paper", "--no-figures", "--jobs", "1"],
                                     ["check", str(REPO / "ci" / "circle_nominal_p.toml")]])
def test_every_command_refuses_a_folder_of_the_users_files(tmp_path, capsys, command):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    assert main([*command, "--out", str(out)]) == 12
    assert "holds files that are not part of a cosim result (notes.txt)" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"] and leftovers(tmp_path) == []


@pytest.mark.parametrize("where", ["a file", "under a file", "read-only"])
def test_identify_into_an_unusable_folder_is_a_message(tmp_path, capsys, where):
    if where == "read-only" and os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    blocker = tmp_path / "blocker"
    blocker.write_text("x")
    out = {"a file": blocker, "under a file": blocker / "out", "read-only": tmp_path / "ro" / "out"}[where]
    if where == "read-only":
        out.parent.mkdir()
        out.parent.chmod(0o500)
    try:
        assert main(["identify", *QUICK_IDENTIFY, "--out", str(out)]) == 12
    finally:
        if where == "read-only":
            out.parent.chmod(0o700)
    err = capsys.readouterr().err
    assert err.startswith("cosim: error: ") and "Traceback" not in err


def test_a_second_identify_into_a_busy_folder_is_refused_and_the_first_is_kept(tmp_path, capsys):
    out = tmp_path / "id"
    assert main(["identify", *QUICK_IDENTIFY, "--out", str(out)]) == 0
    before = (out / "identified.toml").read_bytes()
    with ResultFolder(out, command="identify"):  # another identify holds it
        assert main(["identify", *QUICK_IDENTIFY, "--out", str(out)]) == 13
    assert "is in use by another run" in capsys.readouterr().err
    assert (out / "identified.toml").read_bytes() == before


def test_an_interrupted_identify_keeps_the_previous_result_and_leaves_nothing(tmp_path, monkeypatch):
    out = tmp_path / "id"
    assert main(["identify", *QUICK_IDENTIFY, "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    from cosim.identification import report

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "write_text_atomic", interrupted)
    assert main(["identify", *QUICK_IDENTIFY, "--out", str(out)]) == 130
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert leftovers(tmp_path) == []


def test_identify_with_no_axes_is_refused(tmp_path, capsys):
    assert main(["identify", "--axes", "", "--out", str(tmp_path / "id")]) == 2
    assert "--axes names no axis" in capsys.readouterr().err and not (tmp_path / "id").exists()


def test_a_full_disk_at_lock_time_is_a_message(tmp_path, monkeypatch, capsys):
    real_open = os.open

    def full_disk(path, *args, **kwargs):
        if str(path).endswith(".lock"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(os, "open", full_disk)
    for command in (["run", *QUICK_RUN], ["identify", *QUICK_IDENTIFY],
                    ["circular-test", "--directions", "ccw", "--no-plot"],
                    ["sweep", "--grid", "J_scale=1,2", "--stop-time", "0.05", "--workers", "1"]):
        assert main([*command, "--out", str(tmp_path / command[0])]) == 12, command
        err = capsys.readouterr().err
        assert "the disk is full" in err and "Traceback" not in err, command


def test_a_file_size_limit_leaves_the_rows_counted_and_whole(tmp_path):
    out = tmp_path / "out"
    limit = 300_000  # bytes: about 1 000 rows of the 20 000 asked for

    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    proc = subprocess.run(COMMAND + ["run", "--fmu", str(XYTABLE), "--controller", "p", "--stop-time", "20",
                                     "--no-plot", "--out", str(out)], capture_output=True, text=True, timeout=120,
                          preexec_fn=limited)
    assert proc.returncode == 12, proc.stderr
    assert "file-size limit" in proc.stderr
    s = json.loads((out / "summary.json").read_text())
    lines = (out / "timeseries.csv").read_text().splitlines()
    columns = lines[0].count(",")
    assert all(line.count(",") == columns for line in lines[1:])  # no half-written row
    assert s["rows_written"] == len(lines) - 1 < s["steps_planned"]


CONTROLLER_EXITING = '''
import os
from cosim.controller import Controller


class Exiting(Controller):
    def __init__(self, sample_time_s, nominal, **params):
        super().__init__(sample_time_s, nominal)

    def reset(self):
        pass

    def update(self, t, ref, meas):
        if t >= 0.05:
            os._exit(0)
        return 0.0, 0.0
'''


def test_a_controller_calling_os_exit_is_a_failed_run_not_a_success(tmp_path):
    out = tmp_path / "out"
    assert main(["run", *QUICK_RUN, "--out", str(out)]) == 0  # an earlier, completed result
    controller = tmp_path / "exiting.py"
    controller.write_text(CONTROLLER_EXITING)
    proc = subprocess.run(COMMAND + ["run", "--fmu", str(XYTABLE), "--controller", str(controller), "--stop-time",
                                     "0.2", "--no-plot", "--out", str(out)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 9, proc.stderr
    assert "called exit(0) (or os._exit) during the run" in proc.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "failed" and s["exit_code"] == 9
    assert leftovers(tmp_path) == []


def test_a_sigterm_to_a_sweep_ends_it_interrupted_and_its_workers_with_it(tmp_path):
    psutil = pytest.importorskip("psutil")
    out = tmp_path / "sweep"
    grid = "J_scale=" + ",".join(f"{1 + k / 100:g}" for k in range(12))
    proc = subprocess.Popen(COMMAND + ["sweep", "--fmu", str(XYTABLE), "--grid", grid, "--stop-time", "20",
                                       "--workers", "2", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        table = out / "sweep.csv"
        while not (table.is_file() and len(table.read_text().splitlines()) >= 3):  # two points done
            assert time.monotonic() < deadline and proc.poll() is None, "the sweep finished no point"
            time.sleep(0.05)
        workers = psutil.Process(proc.pid).children()
        assert workers
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    assert "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and 2 <= s["finished"] < 12
    assert len(table.read_text().splitlines()) == s["finished"] + 1  # every finished point is kept
    gone, alive = psutil.wait_procs(workers, timeout=10)
    assert not alive
    assert leftovers(tmp_path) == []  # the lock is gone: a next sweep may start


def test_the_ci_script_then_the_readme_main_command_in_one_folder(tmp_path, monkeypatch):
    """What `.ci/run` writes after the tests (`cosim check ci/ --junit results/check-junit.xml`), then the README's
    main command as written, then both again: every one succeeds."""
    (tmp_path / "ci").symlink_to(REPO / "ci")  # the checkout's files, as a clone has them
    (tmp_path / "fmus").symlink_to(REPO / "fmus")
    monkeypatch.chdir(tmp_path)
    ci_step = (REPO / ".ci" / "run").read_text().strip().splitlines()[-1].split()
    assert ci_step[:2] == ["cosim", "check"]
    for _ in range(2):
        assert main(ci_step[1:]) == 0
        assert main(["run", "--fmu", "fmus/xytable.fmu", "--no-plot"]) == 0
    assert (tmp_path / "results" / "check-junit.xml").is_file()
    assert json.loads((tmp_path / "results" / "run" / "summary.json").read_text())["status"] == "completed"


def test_a_check_folder_written_before_the_marker_is_a_check_result(tmp_path, capsys):
    """results/check of an earlier version: case folders with their summaries and no markers."""
    out = tmp_path / "check"
    for case in ("circle_a", "circle_b"):
        (out / case).mkdir(parents=True)
        (out / case / "summary.json").write_text("{}")
        (out / case / "timeseries.csv").write_text('"time"\n0\n')
    assert main(["run", *QUICK_RUN, "--out", str(out)]) == 12
    assert "holds the result of `cosim check`" in capsys.readouterr().err
    assert main(["check", str(REPO / "ci" / "circle_nominal_p.toml"), "--out", str(out)]) == 0
    assert read_marker(out)["command"] == "check" and not (out / "circle_a").exists()


def test_only_a_lock_left_by_a_killed_run_makes_a_folder_look_for_its_leftovers(tmp_path, monkeypatch):
    """Looking means listing the parent folder: a sweep's ten thousand point folders would make that quadratic."""
    from cosim.results.folder import ResultFolder

    looked = []
    monkeypatch.setattr(ResultFolder, "_recover", lambda self: looked.append(self.out.name))
    for k in range(3):
        with ResultFolder(tmp_path / f"point{k}") as folder:
            folder.discard()
    assert looked == []  # each lock was new: nothing can have been left
    ResultFolder(tmp_path / "killed")._lock_path.write_text("pid 99999 since 2026-12-24 12:00:00\n")
    with ResultFolder(tmp_path / "killed") as folder:
        folder.discard()
    assert looked == ["killed"]
    assert not ResultFolder(tmp_path / "killed")._lock_path.exists()  # released as any other

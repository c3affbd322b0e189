"""A sweep survives a point that crashes, a worker that is killed and a point that hangs (issue 13, item 5).

Each used to end the whole sweep in a ``BrokenProcessPool`` traceback with no ``sweep.csv``, or never end.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.fmi.build import build_fmu

REPO = Path(__file__).resolve().parents[1]
XYTABLE = REPO / "fmus" / "xytable.fmu"

CONTROLLER = """
import os, signal, time
from cosim.controller import Controller

class Risky(Controller):
    def __init__(self, sample_time_s, nominal, kill=0, sleep_s=0.0):
        super().__init__(sample_time_s, nominal)
        self.kill, self.sleep_s = kill, sleep_s

    def reset(self):
        pass

    def update(self, t, ref, meas):
        if self.kill and t > 0.05:
            os.kill(os.getpid(), signal.SIGKILL)
        if self.sleep_s:
            time.sleep(self.sleep_s)
        return 0.0, 0.0
"""


@pytest.fixture(scope="module")
def faulty_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_fmu(REPO / "fmus" / "faulty", tmp_path_factory.mktemp("faulty") / "faulty.fmu")


@pytest.fixture
def private_tmp(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def table(out: Path) -> list[dict[str, str]]:
    with (out / "sweep.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_segfaulting_point_is_a_failed_row_and_the_sweep_goes_on(faulty_fmu, tmp_path, private_tmp, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", "--fmu", str(faulty_fmu), "--controller", "p", "--stop-time", "0.3", "--param",
            "fault_time=0.1", "--grid", "plant.fault=0,6,0,6,0", "--workers", "2", "--out", str(out)]
    assert main(args) == 1  # some points failed
    rows = table(out)
    assert [r["status"] for r in rows] == ["completed", "failed", "completed", "failed", "completed"]
    assert all("killed by SIGSEGV" in rows[k]["error"] for k in (1, 3))
    assert "Fatal Python error" not in capsys.readouterr().err  # the workers' crash dumps stay theirs
    assert rows[0]["contour_error_mean_mm"] == rows[2]["contour_error_mean_mm"] != ""
    assert list(private_tmp.iterdir()) == []  # the killed workers' extraction folders are gone
    assert json.loads((out / "summary.json").read_text())["status"] == "completed with failed points"


def test_a_worker_killed_with_sigkill_is_a_failed_row(tmp_path, private_tmp):
    ctrl = tmp_path / "risky.py"
    ctrl.write_text(textwrap.dedent(CONTROLLER))
    out = tmp_path / "sweep"
    args = ["sweep", "--fmu", str(XYTABLE), "--controller", str(ctrl), "--stop-time", "0.2",
            "--grid", "controller.kill=0,1,0", "--workers", "1", "--out", str(out)]
    assert main(args) == 1
    rows = table(out)
    assert [r["status"] for r in rows] == ["completed", "failed", "completed"]
    assert "killed by SIGKILL" in rows[1]["error"]
    assert not any(p.name.startswith(".") for p in (out / "runs").iterdir())  # no staging left by the point


def test_timeout_ends_a_hung_point_without_isolate(faulty_fmu, tmp_path, private_tmp):
    out = tmp_path / "sweep"
    args = ["sweep", "--fmu", str(faulty_fmu), "--controller", "p", "--stop-time", "0.3", "--param",
            "fault_time=0.1", "--grid", "plant.fault=0,5,0", "--workers", "2", "--timeout", "2", "--out", str(out)]
    assert main(args) == 1
    rows = table(out)
    assert [r["status"] for r in rows] == ["completed", "timed out", "completed"]
    assert "--timeout 2 s" in rows[1]["error"]


def test_a_killed_sweep_keeps_the_rows_it_had(tmp_path):
    ctrl = tmp_path / "risky.py"
    ctrl.write_text(textwrap.dedent(CONTROLLER))
    out = tmp_path / "sweep"
    args = ["sweep", "--fmu", str(XYTABLE), "--controller", str(ctrl), "--stop-time", "0.2", "--grid",
            "controller.sleep_s=0,0,0,1", "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen([sys.executable, "-c", "from cosim.cli import console_main; console_main()", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not ((out / "sweep.csv").is_file() and len(table(out)) >= 3):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    rows = table(out)
    assert [r["index"] for r in rows] == ["0", "1", "2"] and {r["status"] for r in rows} == {"completed"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "running" and summary["points"] == 4  # it never ended


@pytest.mark.parametrize("flags, message", [
    (["--random", "J_scale=uniform:1:2", "--samples", "10000000"], "--samples 10000000 has 1e+07 points"),
    (["--grid", "J_scale=0:1:1000000000"], "--grid J_scale has 1e+09 points"),
    (["--grid", "J_scale=1,2,3,4,5,6,7,8,9,10", "--grid", "B_scale=1,2,3,4,5,6,7,8,9,10", "--max-points", "50"],
     "the grid has 100 points, more than the limit of 50"),
])
def test_a_sweep_of_too_many_points_is_refused_before_it_starts(tmp_path, capsys, flags, message):
    assert main(["sweep", "--fmu", str(XYTABLE), "--out", str(tmp_path / "s"), *flags]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("address", ["not a url", "notanaddress"])
def test_a_scheduler_address_that_is_not_an_address_is_a_message_and_keeps_the_previous_sweep(tmp_path, capsys,
                                                                                               address):
    pytest.importorskip("distributed")
    out = tmp_path / "s"
    assert main(["sweep", "--fmu", str(XYTABLE), "--grid", "J_scale=1,2", "--stop-time", "0.05", "--workers", "1",
                 "--out", str(out)]) == 0
    before = (out / "sweep.csv").read_bytes()
    capsys.readouterr()
    assert main(["sweep", "--fmu", str(XYTABLE), "--grid", "J_scale=1,2", "--scheduler", address,
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"--scheduler {address!r} is not a scheduler address: give it as tcp://HOST:PORT" in err
    assert "Traceback" not in err
    assert (out / "sweep.csv").read_bytes() == before  # the previous sweep is untouched

"""cosim sweep --scheduler on a real Dask scheduler and worker, the worker in another working folder: the FMU, the
bundled plant's own description, a plant file and the FMUs it names reach the worker as bytes (issue 15 item 6)."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cosim.cli import main
from vendor_models.build import build_model

pytest.importorskip("distributed")
pytest.importorskip("pythonfmu")
ROOT = Path(__file__).resolve().parents[1]
METRICS = ("tracking_error_mean_mm", "tracking_error_max_mm", "contour_error_mean_mm", "contour_error_max_mm")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def dask_command(*args: str) -> list[str]:
    script = Path(sys.executable).with_name("dask")
    return [str(script), *args] if script.is_file() else [sys.executable, "-m", "dask", *args]


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A scheduler and one worker process on localhost, the worker in a folder of its own with its own temp."""
    home = tmp_path_factory.mktemp("worker_home")
    worker_tmp = home / "tmp"
    worker_tmp.mkdir()
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    scheduler = subprocess.Popen(dask_command("scheduler", "--host", "127.0.0.1", "--port", str(port),
                                              "--no-dashboard"), cwd=home, env=env, start_new_session=True,
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen(dask_command("worker", address, "--no-nanny", "--nthreads", "1",
                                           "--no-dashboard", "--local-directory", str(home / "dask")),
                              cwd=home, env={**env, "TMPDIR": str(worker_tmp)}, start_new_session=True,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(1, timeout=30)
        yield address, worker_tmp
    finally:  # each in a session of its own: the signal reaches only what this test started
        for process in (worker, scheduler):
            os.killpg(process.pid, signal.SIGTERM)
        for process in (worker, scheduler):
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


def rows_of(folder: Path) -> list[dict[str, str]]:
    with (folder / "sweep.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def same_rows(remote: list[dict[str, str]], local: list[dict[str, str]]) -> None:
    assert [r["status"] for r in remote] == ["completed"] * len(local) == [r["status"] for r in local]
    for a, b in zip(remote, local):
        for key in METRICS:
            assert float(a[key]) == float(b[key]), key


def test_a_sweep_on_a_dask_worker_in_another_folder_gets_its_files_as_bytes(cluster, tmp_path, monkeypatch):
    address, worker_tmp = cluster
    submit = tmp_path / "submit"
    (submit / "plant").mkdir(parents=True)
    shutil.copy(ROOT / "fmus" / "xytable.fmu", submit / "plant" / "xytable.fmu")
    shutil.copy(ROOT / "fmus" / "xytable.toml", submit / "plant" / "xytable.toml")
    vendor = submit / "vendor"
    build_model("torque_stage.py", vendor)
    shutil.copy(ROOT / "tests" / "vendor_models" / "torque_stage.toml", vendor / "stage.toml")
    monkeypatch.chdir(submit)  # every path below is relative to the submitting folder

    common = ["--controller", "2dof", "--stop-time", "0.2", "--grid", "J_scale=1.0,1.3"]
    assert main(["sweep", "--fmu", "plant/xytable.fmu", *common, "--scheduler", address, "--out", "remote"]) == 0
    assert main(["sweep", "--fmu", "plant/xytable.fmu", *common, "--workers", "1", "--out", "local"]) == 0
    same_rows(rows_of(submit / "remote"), rows_of(submit / "local"))

    stage = ["--plant", "vendor/stage.toml", "--controller", "ccc_dob", "--scenario", "dc_disturbance",
             "--stop-time", "0.2", "--grid", "J_scale=1.0,1.2"]
    assert main(["sweep", *stage, "--scheduler", address, "--out", "remote_stage"]) == 0
    assert main(["sweep", *stage, "--workers", "1", "--out", "local_stage"]) == 0
    same_rows(rows_of(submit / "remote_stage"), rows_of(submit / "local_stage"))

    # the worker holds the files under their content hash in its own temporary folder, written once each
    bundles = sorted((worker_tmp / "cosim-files").iterdir())
    names = {p.relative_to(b).as_posix() for b in bundles for p in b.rglob("*") if p.is_file()}
    assert {"xytable.fmu", "xytable.toml", "stage.toml", "TorqueStage.fmu"} <= names
    assert len([b for b in bundles if not b.name.startswith(".")]) == 2


def test_a_missing_file_fails_before_anything_is_sent(cluster, tmp_path, monkeypatch, capsys):
    address, _ = cluster
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", "--fmu", "nowhere.fmu", "--grid", "J_scale=1.0", "--scheduler", address,
                 "--out", "s"]) == 3  # as `cosim run --fmu nowhere.fmu`: the up-front check runs the base point
    err = capsys.readouterr().err
    assert "the sweep was not started" in err and "nowhere.fmu does not exist" in err
    assert not (tmp_path / "s").exists()


@pytest.fixture
def nanny_cluster(tmp_path):
    """A scheduler that gives up on a task the first time its worker dies, and one worker under a nanny (which
    starts a new worker process when one dies)."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")]),
           "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"}
    quiet = {"cwd": tmp_path, "env": env, "start_new_session": True, "stdout": subprocess.DEVNULL,
             "stderr": subprocess.DEVNULL}
    processes = [subprocess.Popen(dask_command("scheduler", "--host", "127.0.0.1", "--port", str(port),
                                               "--no-dashboard"), **quiet)]
    processes.append(subprocess.Popen(dask_command("worker", address, "--nthreads", "1", "--no-dashboard",
                                                   "--local-directory", str(tmp_path / "dask")), **quiet))
    try:
        from distributed import Client

        with Client(address, timeout=30) as client:
            client.wait_for_workers(1, timeout=30)
        yield address
    finally:
        for process in reversed(processes):
            os.killpg(process.pid, signal.SIGTERM)
        for process in processes:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()


def test_a_point_that_kills_its_dask_worker_is_a_failed_row_and_its_batch_mates_complete(
        nanny_cluster, tmp_path, monkeypatch):
    from cosim.fmi.build import build_fmu
    from cosim.studies.sweep import pool

    faulty = build_fmu(ROOT / "fmus" / "faulty", tmp_path / "faulty.fmu")
    monkeypatch.setattr(pool, "dask_batch_size", lambda points, threads: points)  # all four points in one task
    out = tmp_path / "sweep"
    code = main(["sweep", "--fmu", str(faulty), "--controller", "p", "--stop-time", "0.3", "--param",
                 "fault_time=0.1", "--grid", "plant.fault=0,6,0,0", "--scheduler", nanny_cluster, "--out", str(out)])
    assert code == 1  # some points failed
    rows = rows_of(out)
    assert [r["status"] for r in rows] == ["completed", "failed", "completed", "completed"]
    assert "the Dask task of this point failed" in rows[1]["error"]
    assert rows[0]["contour_error_mean_mm"] == rows[2]["contour_error_mean_mm"] == rows[3]["contour_error_mean_mm"]


def test_a_dask_task_carries_a_few_points_when_the_workers_have_many():
    from cosim.studies.sweep.pool import DASK_BATCH_POINTS, dask_batch_size

    assert dask_batch_size(24, 2) == 1  # a small sweep: one point per task, as before
    assert dask_batch_size(10_000, 2) == DASK_BATCH_POINTS
    assert dask_batch_size(800, 4) == 25  # each worker still gets eight tasks
    assert dask_batch_size(5, 0) == 1

"""`cosim sweep`: points, determinism, failures recorded, local pool and a local Dask cluster."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from cosim.studies import sweep
from cosim.cli import main
from cosim.errors import ConfigError
from cosim.master.runner import RunConfig

FMU = Path(__file__).resolve().parents[1] / "fmus" / "xytable.fmu"
BASE = RunConfig(fmu=FMU, controller="ccc_dob", trajectory="circle:radius=0.005,dwell=0.05", stop_time_s=0.3,
                 params={"nonlinear": False}, plot=False, progress=False)


def test_grid_axis_forms():
    assert sweep.parse_axis("controller.tau_s=0.002,0.004") == ("controller.tau_s", [0.002, 0.004])
    assert sweep.parse_axis("J_scale=0.8:1.2:3") == ("J_scale", [0.8, 1.0, 1.2])
    points = sweep.grid_points([("a", [1, 2]), ("b", [3, 4, 5])])
    assert len(points) == 6 and points[1] == {"a": 1, "b": 4}
    with pytest.raises(ConfigError, match="cannot sweep"):
        sweep.parse_axis("tau=1,2")


def test_monte_carlo_is_seeded():
    dists = [sweep.parse_distribution("J_scale=uniform:0.8:1.5"), sweep.parse_distribution("B_scale=normal:1:0.1")]
    a = sweep.monte_carlo_points(dists, 5, seed=3)
    assert a == sweep.monte_carlo_points(dists, 5, seed=3)
    assert a != sweep.monte_carlo_points(dists, 5, seed=4)
    assert all(0.8 <= p["J_scale"] <= 1.5 for p in a)


def test_apply_point_maps_names_to_the_run():
    config = sweep.apply_point(BASE, {"J_scale": 1.2, "controller.tau_s": 0.006, "feed": 0.02,
                                      "plant.d_x": 0.3}, Path("x"))
    assert config.params["J_x"] == pytest.approx(1.2 * 4.36e-4) and config.params["d_x"] == 0.3
    assert config.controller_params["tau_s"] == 0.006
    assert config.trajectory == "circle:radius=0.005,dwell=0.05,feed=0.02"


def test_local_pool_matches_serial_and_records_failures(tmp_path):
    points = [{"J_scale": 1.0}, {"J_scale": 1.2}, {"plant.no_such_parameter": 1.0}]
    serial = sweep.sweep(BASE, points, tmp_path / "serial", workers=1, progress=False)
    pooled = sweep.sweep(BASE, points, tmp_path / "pool", workers=2, progress=False)
    assert [r["status"] for r in serial] == ["completed", "completed", "failed"]
    assert "no_such_parameter" in serial[2]["error"]
    for a, b in zip(serial[:2], pooled[:2]):
        assert a["contour_error_mean_mm"] == b["contour_error_mean_mm"]
    with (tmp_path / "pool" / "sweep.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 3 and rows[2]["status"] == "failed"


def test_monte_carlo_on_a_local_dask_cluster_equals_local_workers(tmp_path):
    distributed = pytest.importorskip("distributed")
    points = sweep.monte_carlo_points([sweep.parse_distribution("J_scale=uniform:0.8:1.5")], 3, seed=1)
    local = sweep.sweep(BASE, points, tmp_path / "local", workers=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = sweep.sweep(BASE, points, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False)
    assert [r["contour_error_mean_mm"] for r in remote] == [r["contour_error_mean_mm"] for r in local]
    assert all(r["status"] == "completed" for r in remote)


def test_cli_sweep_writes_table_and_heat_map(tmp_path):
    code = main(["sweep", "--fmu", str(FMU), "--controller", "ccc_dob", "--trajectory", BASE.trajectory,
                 "--stop-time", "0.3", "--param", "nonlinear=false", "--grid", "controller.tau_s=0.003,0.006",
                 "--grid", "J_scale=1.0,1.3", "--workers", "2", "--out", str(tmp_path)])
    assert code == 0
    assert (tmp_path / "sweep.csv").is_file() and (tmp_path / "sweep_contour_error_mean_um.png").is_file()


def test_isolated_sweep_gives_the_in_process_results(tmp_path):
    import dataclasses

    points = [{"J_scale": 1.0}, {"J_scale": 1.2}]
    direct = sweep.sweep(BASE, points, tmp_path / "direct", workers=1, progress=False)
    isolated = sweep.sweep(dataclasses.replace(BASE, isolate=True), points, tmp_path / "isolated", workers=1,
                           progress=False)
    assert [r["status"] for r in isolated] == ["completed", "completed"]
    assert [r["contour_error_mean_mm"] for r in isolated] == [r["contour_error_mean_mm"] for r in direct]


def test_a_sweep_in_this_process_gives_the_worker_rows(tmp_path):
    """--workers 0: no worker process; the same rows (a failed point still a row), the table without extras."""
    points = [{"J_scale": 1.0}, {"plant.no_such_parameter": 1.0}, {"J_scale": 1.3}]
    here = sweep.sweep(BASE, points, tmp_path / "here", workers=0, progress=False, plot=False)
    worker = sweep.sweep(BASE, points, tmp_path / "worker", workers=1, progress=False, plot=False)
    assert [r["status"] for r in here] == ["completed", "failed", "completed"]
    for a, b in zip(here, worker):
        assert {k: v for k, v in a.items() if k not in ("run_wall_s", "wall_time_s")} == \
            {k: v for k, v in b.items() if k not in ("run_wall_s", "wall_time_s")}
    assert not list((tmp_path / "here").glob("*.png")) and not (tmp_path / "here" / "sweep.parquet").exists()
    with pytest.raises(ConfigError, match="--timeout needs worker processes"):
        sweep.sweep(BASE, points, tmp_path / "timeout", workers=0, timeout_s=10.0, progress=False)


def test_cli_sweep_draws_and_writes_only_what_is_asked(tmp_path):
    args = ["sweep", "--fmu", str(FMU), "--trajectory", BASE.trajectory, "--stop-time", "0.1", "--grid",
            "J_scale=1.0,1.3", "--workers", "0"]
    assert main([*args, "--no-plot", "--out", str(tmp_path / "bare")]) == 0
    assert not list((tmp_path / "bare").glob("*.png")) and not (tmp_path / "bare" / "sweep.parquet").exists()
    pytest.importorskip("pyarrow")
    assert main([*args, "--parquet", "--out", str(tmp_path / "full")]) == 0
    assert (tmp_path / "full" / "sweep.parquet").is_file()
    assert (tmp_path / "full" / "sweep_contour_error_mean_um.png").is_file()

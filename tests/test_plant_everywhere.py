"""Plant files everywhere (issue 15 item 5): --isolate --plant, cosim sweep --plant, check cases naming a plant
file, each giving the results of the in-process run."""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.master.runner import RunConfig, run
from cosim.studies.check import read_timeseries

pytest.importorskip("pythonfmu")
STOP_S = 0.4
METRICS = ("tracking_error_mean_mm", "tracking_error_max_mm", "contour_error_mean_mm", "contour_error_max_mm")


def in_process(out: Path, **fields) -> dict:
    report = run(RunConfig(out=out, plot=False, progress=False, **fields))
    assert report.outcome.error is None, report.outcome.error
    return report.summary


@pytest.mark.parametrize("plant_file", ["torque_stage.toml", "amplifier_table.toml"])
def test_isolate_with_a_plant_file_gives_the_in_process_results(vendor, tmp_path, plant_file):
    """The plant's FMU instances (two here) in one child process, stepped there in whole chunks of the compiled
    loop, with the same conversions and sums."""
    common = dict(plant=vendor / plant_file, controller="ccc_dob", scenario="dc_disturbance", stop_time_s=STOP_S)
    direct = in_process(tmp_path / "direct", **common)
    isolated = in_process(tmp_path / "isolated", isolate=True, timeout_s=120.0, **common)
    assert isolated["isolate"] is True and direct["isolate"] is False
    a, b = read_timeseries(tmp_path / "isolated" / "timeseries.csv"), read_timeseries(tmp_path / "direct" / "timeseries.csv")
    assert list(a) == list(b)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert np.ptp(a["y"]) > 1e-3 and np.all(a["d_x"] == 0.5)
    from cosim.fmi.isolation import IsolatedPlant
    from cosim.plants.plantfile import load_plant_file

    assert isolated["loop"] == direct["loop"] == "compiled"
    with load_plant_file(vendor / plant_file) as description:  # every FMU instance in one process
        plant = description.build_plant(isolate=True, timeout_s=5.0)
        assert isinstance(plant, IsolatedPlant) and plant.timeout_s == 5.0
        assert [i["instance"] for i in plant.describe()["instances"]] == [u.name for u in description.fmus]
        plant.close()


def read_rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_sweep_over_a_plant_file_gives_the_in_process_runs(vendor, tmp_path):
    """J_scale and B_scale reach the FMU's own parameters through [model_parameters] (in its units: kg.cm2
    for TorqueStage's inertia), so J_scale = B_scale = 1.2 is the model_error scenario."""
    plant = vendor / "torque_stage.toml"
    out = tmp_path / "sweep"
    assert main(["sweep", "--plant", str(plant), "--controller", "ccc_dob", "--stop-time", str(STOP_S),
                 "--grid", "J_scale=1.0,1.2", "--grid", "B_scale=1.2", "--workers", "2", "--out", str(out)]) == 0
    rows = read_rows(out / "sweep.csv")
    assert [r["status"] for r in rows] == ["completed", "completed"]
    scaled = in_process(tmp_path / "model_error", plant=plant, controller="ccc_dob", scenario="model_error",
                        stop_time_s=STOP_S)
    nominal = in_process(tmp_path / "nominal", plant=plant, controller="ccc_dob", stop_time_s=STOP_S)
    for key in METRICS:
        assert float(rows[1][key]) == pytest.approx(scaled[key], rel=1e-12, abs=1e-15), key
    assert scaled["tracking_error_max_mm"] != nominal["tracking_error_max_mm"]
    # the swept runs set the FMU's own parameters, in its units
    summary = json.loads((out / "runs" / "00001" / "summary.json").read_text())
    assert summary["parameters"]["x_axis.rotor_inertia"] == pytest.approx(1.2 * 4.36)  # kg.cm2
    assert summary["parameters"]["y_axis.viscous_damping"] == pytest.approx(1.2 * 9.1e-3)


def test_a_sweep_scaling_a_parameter_the_plant_file_does_not_map_says_so(vendor, tmp_path, capsys):
    text = (vendor / "torque_stage.toml").read_text().split("[model_parameters]")[0]
    plant = vendor / "unmapped.toml"
    plant.write_text(text)
    assert main(["sweep", "--plant", str(plant), "--grid", "J_scale=1.0,1.2", "--workers", "1",
                 "--out", str(tmp_path / "s")]) == 2
    assert "sweep scales the plant's J_x, but [model_parameters]" in capsys.readouterr().err


def test_a_check_case_can_name_a_plant_file(vendor, tmp_path):
    cases = tmp_path / "cases"
    cases.mkdir()
    reference = in_process(tmp_path / "ref", plant=vendor / "torque_stage.toml", controller="ccc_dob",
                           scenario="dc_disturbance", stop_time_s=STOP_S)
    limit = reference["contour_error_max_mm"]
    relative = Path(os.path.relpath(vendor / "torque_stage.toml", cases))  # relative to the case file
    (cases / "stage.toml").write_text(
        f'plant = "{relative.as_posix()}"\ncontroller = "ccc_dob"\nscenario = "dc_disturbance"\n'
        f'stop_time = {STOP_S}\n\n[limits]\ncontour_error_max_mm = {{ max = {limit * 1.000001!r} }}\n')
    (cases / "tight.toml").write_text((cases / "stage.toml").read_text().replace(
        f"{limit * 1.000001!r}", f"{limit * 0.999!r}"))
    out = tmp_path / "check"
    assert main(["check", str(cases / "stage.toml"), "--out", str(out)]) == 0
    summary = json.loads((out / "stage" / "summary.json").read_text())
    for key in METRICS:
        assert summary[key] == reference[key], key
    assert summary["plant_description"].endswith("torque_stage.toml")
    assert main(["check", str(cases / "tight.toml"), "--out", str(tmp_path / "check2")]) == 1

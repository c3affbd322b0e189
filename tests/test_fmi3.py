"""FMI 3.0 Co-Simulation: the bundled models built as FMI 3.0 run as their FMI 2.0 builds do, bit for bit.

The same model.c and the same framework core are compiled behind the fmi3* entry points
(``cosim build-fmu --fmi-version 3``, the FMI 3.0 modelDescription.xml generated from the FMI 2.0 one),
so every closed-loop run, the isolated one, the faults and their exit codes must be those of the FMI 2.0
build; only the status names in the messages differ.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import FmuDiscard, FmuTerminated
from cosim.fmi import FmuArchive
from cosim.fmi.build import build_fmu
from cosim.fmi.fmi3 import Fmi3Instance

REPO = Path(__file__).resolve().parents[1]
FAULT = {"discard": 1, "error": 2, "fatal": 3}


@pytest.fixture(scope="module")
def builds(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("fmi3_builds")
    return {f"{model}{suffix}": build_fmu(REPO / "fmus" / model, folder / f"{model}{suffix}.fmu", fmi_version=version)
            for model in ("xytable", "faulty") for suffix, version in (("", "2.0"), ("3", "3.0"))}


def read_run(out: Path) -> tuple[list[str], np.ndarray, dict]:
    with (out / "timeseries.csv").open() as fh:
        header = next(csv.reader(fh))
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1, ndmin=2)
    return header, data, json.loads((out / "summary.json").read_text())


def test_the_generated_description_is_fmi3_with_the_fmi2_variables(builds):
    with FmuArchive(builds["xytable"]) as fmi2, FmuArchive(builds["xytable3"]) as fmi3:
        assert (fmi2.fmi_version, fmi3.fmi_version) == ("2.0", "3.0")
        assert fmi3.guid == fmi2.guid  # the instantiation token is the GUID
        assert list(fmi3.variables) == ["time", *fmi2.variables]
        assert fmi3.variables["time"].causality == "independent"
        for name, v2 in fmi2.variables.items():
            v3 = fmi3.variables[name]
            assert (v3.type, v3.causality, v3.variability, v3.start, v3.unit, v3.value_reference) == \
                (v2.type, v2.causality, v2.variability, v2.start, v2.unit, v2.value_reference), name
            assert v3.fmi_type == {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}[v2.fmi_type]
        assert fmi3.unit_definitions == fmi2.unit_definitions
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(builds["xytable3"])) == []


@pytest.mark.parametrize("controller, scenario, extra", [
    ("ccc_dob", "dc_disturbance", []),                       # all nonlinear effects on (the default)
    ("2dof", "model_error", []),
    ("ccc", "nominal", ["--param", "nonlinear=false"]),
])
def test_the_fmi3_build_gives_bit_identical_results(builds, tmp_path, controller, scenario, extra):
    runs = {}
    for name in ("xytable", "xytable3"):
        out = tmp_path / name
        assert main(["run", "--fmu", str(builds[name]), "--controller", controller, "--scenario", scenario,
                     "--stop-time", "0.8", "--no-plot", "--out", str(out), *extra]) == 0
        runs[name] = read_run(out)
    (h2, d2, s2), (h3, d3, s3) = runs["xytable"], runs["xytable3"]
    assert h3 == h2
    np.testing.assert_array_equal(d3, d2)  # every column, bit for bit
    assert np.ptp(d2[:, h2.index("x")]) > 1e-3  # the table moved
    assert s3["fmu"]["fmi_version"] == "3.0" and s2["fmu"]["fmi_version"] == "2.0"
    for key in ("tracking_error", "contour_error"):
        assert s3["metrics"][key] == s2["metrics"][key] if "metrics" in s2 else True


def test_an_isolated_fmi3_run_equals_the_in_process_run(builds, tmp_path):
    common = ["--controller", "ccc_dob", "--stop-time", "0.2", "--no-plot"]
    assert main(["run", "--fmu", str(builds["xytable3"]), *common, "--out", str(tmp_path / "in")]) == 0
    assert main(["run", "--fmu", str(builds["xytable3"]), *common, "--isolate", "--out", str(tmp_path / "iso")]) == 0
    np.testing.assert_array_equal(read_run(tmp_path / "iso")[1], read_run(tmp_path / "in")[1])


@pytest.mark.parametrize("fault, exit_code, status", [("discard", 6, "fmi3Discard"), ("error", 7, "fmi3Error"),
                                                      ("fatal", 11, "fmi3Fatal")])
@pytest.mark.parametrize("isolate", [False, True])
def test_fmi3_faults_stop_the_run_with_the_fmi2_exit_codes(builds, tmp_path, capsys, fault, exit_code, status,
                                                           isolate):
    outs = {}
    for name in ("faulty", "faulty3"):
        outs[name] = tmp_path / name
        code = main(["run", "--fmu", str(builds[name]), "--controller", "ccc_dob", "--param", f"fault={FAULT[fault]}",
                     "--param", "fault_time=0.3", "--stop-time", "0.5", "--no-plot", "--out", str(outs[name]),
                     *(["--isolate"] if isolate else [])])
        assert code == exit_code, name
    err = capsys.readouterr().err
    assert f"fmi3DoStep(t=0.3 s, h=0.001 s) returned {status}" in err and "fault injected" in err
    (h2, d2, s2), (h3, d3, s3) = read_run(outs["faulty"]), read_run(outs["faulty3"])
    assert h3 == h2 and s3["status"] == "failed" and s3["exit_code"] == exit_code
    np.testing.assert_array_equal(d3, d2)  # the same rows kept


# ---------------------------------------------------------------------------------------------- the step's flags

class _Archive:
    path = Path("vendor.fmu")


def test_an_early_return_that_was_not_allowed_stops_the_run():
    instance = Fmi3Instance(_Archive(), "plant")
    with pytest.raises(FmuDiscard, match=r"returned early.*lastSuccessfulTime = 0.1005 s.*earlyReturnAllowed = false") \
            as info:
        instance._flags("fmi3DoStep(t=0.1 s, h=0.001 s)", 0.1, 1e-3, terminate=False, early=True, last_s=0.1005)
    assert info.value.last_time_s == 0.1 and info.value.exit_code == 6


def test_terminate_simulation_stops_the_run_with_exit_code_14():
    instance = Fmi3Instance(_Archive(), "plant")
    with pytest.raises(FmuTerminated, match=r"asked to end the simulation.*terminateSimulation = true at t = 0.101 s"):
        instance._flags("fmi3DoStep(t=0.1 s, h=0.001 s)", 0.1, 1e-3, terminate=True, early=False, last_s=0.101)
    assert FmuTerminated.exit_code == 14


# ---------------------------------------------------------------------------------------------- studies

def test_a_sweep_over_the_fmi3_build_equals_the_fmi2_sweep(builds, tmp_path):
    """Each worker reuses its instance with fmi3Reset between points, as with fmi2Reset."""
    import dataclasses

    from cosim.master.runner import RunConfig
    from cosim.studies import sweep

    base = RunConfig(fmu=builds["xytable"], controller="ccc_dob", trajectory="circle:radius=0.005,dwell=0.05",
                     stop_time_s=0.3, params={"nonlinear": False}, plot=False, progress=False)
    points = [{"J_scale": 1.0}, {"J_scale": 1.3}, {"controller.tau_s": 0.01}]
    results = {name: sweep.sweep(dataclasses.replace(base, fmu=builds[name]), points, tmp_path / name, workers=1,
                                 progress=False) for name in ("xytable", "xytable3")}
    assert [r["status"] for r in results["xytable3"]] == ["completed"] * 3
    for a, b in zip(results["xytable"], results["xytable3"]):
        for key in ("tracking_error_mean_mm", "contour_error_max_mm"):
            assert b[key] == a[key], key
    assert results["xytable3"][0]["contour_error_max_mm"] != results["xytable3"][1]["contour_error_max_mm"]


def test_a_check_case_runs_on_the_fmi3_build(builds, tmp_path, capsys):
    case = tmp_path / "cases" / "fmi3.toml"
    case.parent.mkdir()
    case.write_text(f'description = "FMI 3.0 build"\nfmu = "{builds["xytable3"].as_posix()}"\ncontroller = "ccc_dob"\n'
                    'trajectory = "circle"\nscenario = "dc_disturbance"\nstop_time = 1.0\n[params]\nnonlinear = false\n'
                    '[limits]\ncontour_error_max_mm = { max = 0.5 }\ntracking_error_mean_mm = { max = 0.001 }\n')
    assert main(["check", str(case.parent), "--out", str(tmp_path / "check")]) == 1  # the second limit fails
    out = capsys.readouterr().out
    assert "contour_error_max " in out and "tracking_error_mean " in out  # named as shown, in µm


def test_plant_check_of_an_fmi3_plant_file(builds, tmp_path, capsys):
    plant = tmp_path / "plant.toml"
    assert main(["plant", "--fmu", str(builds["xytable3"]), "--template", "--out", str(plant)]) == 0
    assert "FMI 3.0" in plant.read_text() and "instantiation token" in plant.read_text()
    assert main(["plant", "--check", str(plant)]) == 0
    assert "plant file OK" in capsys.readouterr().out

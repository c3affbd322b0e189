"""Building FMUs (``cosim.fmi.build``), the checked-in ``fmus/xytable.fmu`` being up to date with its sources,
and the model description against docs/reference.md."""

from __future__ import annotations

import argparse
import math
import shutil
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from cosim.errors import ConfigError, CosimError
from cosim.cli.build_fmu import register_cli
from cosim.fmi.build import build_fmu, default_fmus_dir, source_files, source_hash
from test_fmu_support import FMU_PATH, MODEL_DIR, REPO, Plant

FRAMEWORK_DIR = REPO / "fmus" / "framework"


@pytest.fixture(scope="module")
def fresh_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_fmu(MODEL_DIR, tmp_path_factory.mktemp("build") / "xytable.fmu")


# ---------------------------------------------------------------------------------------------- build

def test_built_fmu_layout(fresh_fmu: Path) -> None:
    with zipfile.ZipFile(fresh_fmu) as archive:
        names = set(archive.namelist())
    assert {"modelDescription.xml", "binaries/linux64/xytable.so", "sources/fmu_framework.c",
            "sources/fmu_framework.h", "sources/model.c", "sources/model.h", "sources/buildDescription.xml",
            "documentation/XYTable.mo", "documentation/README.md"} <= names


def test_built_fmu_validates_and_simulates(fresh_fmu: Path) -> None:
    assert validate_fmu(str(fresh_fmu)) == []
    result = simulate_fmu(str(fresh_fmu), stop_time=0.5, output_interval=1e-3,
                          start_values={"nonlinear": False, "u_x": 1.0, "d_y": -0.01})
    assert len(result) == 501
    J, B, K = 4.36e-4, 9.4e-3, 0.49
    expected = K * 1.0 / B * (1.0 - math.exp(-B / J * 0.5))
    assert result["omega_x"][-1] == pytest.approx(expected, rel=1e-9)
    J_y, B_y = 3.0e-4, 9.1e-3
    assert result["omega_y"][-1] == pytest.approx(-0.01 / B_y * (1.0 - math.exp(-B_y / J_y * 0.5)), rel=1e-9)


def test_compile_error_is_reported_with_the_compiler_output(tmp_path: Path) -> None:
    broken = tmp_path / "broken"
    shutil.copytree(MODEL_DIR, broken)
    (broken / "model.c").write_text((broken / "model.c").read_text() + "\nthis is not C;\n")
    with pytest.raises(CosimError, match="compiling the FMU failed") as error:
        build_fmu(broken, tmp_path / "broken.fmu", framework_dir=FRAMEWORK_DIR)
    assert "model.c" in str(error.value) and "error" in str(error.value)
    assert not (tmp_path / "broken.fmu").exists()


def test_missing_compiler(tmp_path: Path) -> None:
    with pytest.raises(CosimError, match="no C compiler 'no-such-cc-1234'"):
        build_fmu(MODEL_DIR, tmp_path / "x.fmu", compiler="no-such-cc-1234")


def test_missing_model_description(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(ConfigError, match="modelDescription.xml"):
        build_fmu(tmp_path / "empty", tmp_path / "x.fmu", framework_dir=FRAMEWORK_DIR)


def test_cli_builds_into_the_given_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parser = argparse.ArgumentParser(prog="cosim")
    register_cli(parser.add_subparsers())
    args = parser.parse_args(["build-fmu", str(MODEL_DIR), "--out", str(tmp_path / "cli.fmu")])
    assert args.func(args) == 0
    assert (tmp_path / "cli.fmu").is_file() and "cli.fmu" in capsys.readouterr().out
    assert default_fmus_dir() == REPO / "fmus"


# ---------------------------------------------------------------------------------------------- checked-in FMU

def test_checked_in_fmu_is_up_to_date_with_its_sources() -> None:
    """Fails when fmus/framework or fmus/xytable changed without rebuilding: run `cosim build-fmu`."""
    hint = "fmus/xytable.fmu is out of date with its sources; rebuild it with `cosim build-fmu`"
    files = source_files(MODEL_DIR, FRAMEWORK_DIR)
    with zipfile.ZipFile(FMU_PATH) as archive:
        assert archive.read("modelDescription.xml") == (MODEL_DIR / "modelDescription.xml").read_bytes(), hint
        packed = {n[len("sources/"):] for n in archive.namelist()
                  if n.startswith("sources/") and n != "sources/buildDescription.xml"}
        assert packed == {p.name for p in files}, hint
        for path in files:
            assert archive.read(f"sources/{path.name}") == path.read_bytes(), f"{hint} ({path.name})"
        for doc in ("XYTable.mo", "README.md"):
            assert archive.read(f"documentation/{doc}") == (MODEL_DIR / doc).read_bytes(), f"{hint} ({doc})"
        binary = archive.read("binaries/linux64/xytable.so")
    digest = source_hash(files, MODEL_DIR / "modelDescription.xml")
    assert f"fmu-source-sha256:{digest}".encode() in binary, f"{hint} (the binary was built from other sources)"


def test_checked_in_fmu_validates() -> None:
    assert validate_fmu(str(FMU_PATH)) == []


# ---------------------------------------------------------------------------------------------- model description

REFERENCE_DEFAULTS = {"J_x": 4.36e-4, "J_y": 3.0e-4, "B_x": 9.4e-3, "B_y": 9.1e-3, "K_x": 0.49, "K_y": 0.49,
                      "lead": 0.01, "u_max": 10.0, "encoder_resolution": 1e-6, "noise_std": 0.0,
                      "x0": 0.0, "y0": 0.0}
REFERENCE_UNITS = {"u_x": "V", "u_y": "V", "d_x": "N.m", "d_y": "N.m", "x": "m", "y": "m", "theta_x": "rad",
                   "theta_y": "rad", "omega_x": "rad/s", "omega_y": "rad/s", "x0": "m", "y0": "m",
                   "encoder_resolution": "m", "noise_std": "m"}


def test_model_description_names_units_and_defaults() -> None:
    md = read_model_description(str(FMU_PATH))
    assert md.fmiVersion == "2.0" and md.coSimulation.modelIdentifier == "xytable"
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    variables = {v.name: v for v in md.modelVariables}
    assert all(v.description for v in md.modelVariables)
    assert {n for n, v in variables.items() if v.causality == "input"} == {"u_x", "u_y", "d_x", "d_y"}
    assert {"x", "y", "theta_x", "theta_y", "omega_x", "omega_y"} <= {
        n for n, v in variables.items() if v.causality == "output"}
    for name, value in REFERENCE_DEFAULTS.items():
        assert float(variables[name].start) == pytest.approx(value, rel=1e-15), name
    for name, unit in REFERENCE_UNITS.items():
        assert variables[name].unit == unit, name
    assert variables["nonlinear"].type == "Boolean" and variables["nonlinear"].start in ("true", True)
    assert variables["seed"].type == "Integer"
    units = {u.name: u for u in md.unitDefinitions}
    assert all(v.unit in units for v in md.modelVariables if v.type == "Real")
    lead = units["m/rev"].baseUnit
    assert (lead.m, lead.rad, lead.factor) == (1, -1, pytest.approx(1 / (2 * math.pi)))
    assert (units["V"].baseUnit.kg, units["V"].baseUnit.m, units["V"].baseUnit.s, units["V"].baseUnit.A) == \
        (1, 2, -3, -1)
    outputs = [md.modelVariables.index(variables[n]) for n, v in variables.items() if v.causality == "output"]
    assert sorted(md.modelVariables.index(o.variable) for o in md.outputs) == sorted(outputs)


def test_start_values_in_the_xml_are_the_ones_in_the_c_code() -> None:
    """Each variable's start in modelDescription.xml equals what the binary holds, read with the XML's type."""
    md = read_model_description(str(FMU_PATH))
    plant = Plant(initialize=False)
    plant.fmu.enterInitializationMode()
    for v in md.modelVariables:
        if v.start is None:
            continue
        if v.type == "Real":
            assert plant.fmu.getReal([v.valueReference])[0] == float(v.start), v.name
        elif v.type == "Integer":
            assert plant.fmu.getInteger([v.valueReference])[0] == int(v.start), v.name
        else:
            assert plant.fmu.getBoolean([v.valueReference])[0] == (v.start in ("true", True)), v.name
    plant.free()


# ---------------------------------------------------------------------------------------------- a second model

LAG_MODEL_H = """
#define MODEL_GUID "{lag-model-for-tests}"
enum { VR_U = 0, VR_Y = 1, VR_TAU = 2, MODEL_N_VARIABLES };
enum { MODEL_N_STATES = 1, MODEL_N_CACHE = 1 };
"""

LAG_MODEL_C = """
#include <math.h>
#include "fmu_framework.h"
/* first-order lag tau dy/dt = u - y, exact over each step */
const FmuVariable fmu_model_variables[MODEL_N_VARIABLES] = {
    [VR_U] = {"u", FMU_REAL, FMU_INPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_Y] = {"y", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0},
    [VR_TAU] = {"tau", FMU_REAL, FMU_PARAMETER, 0.1, 0.0, INFINITY, 1},
};
fmi2Status fmu_model_check(FmuInstance *inst) { (void)inst; return fmi2OK; }
void fmu_model_initialize(FmuInstance *inst) { inst->s.x[0] = 0.0; }
fmi2Status fmu_model_step(FmuInstance *inst, double t, double h) {
    double u = inst->s.values[VR_U];
    (void)t;
    inst->s.x[0] = u + (inst->s.x[0] - u) * exp(-h / inst->s.values[VR_TAU]);
    return fmi2OK;
}
void fmu_model_outputs(FmuInstance *inst) { inst->s.values[VR_Y] = inst->s.x[0]; }
"""

LAG_MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Lag" guid="{lag-model-for-tests}" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="lag" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"
                canSerializeFMUstate="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous" description="input">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" description="output">
      <Real/></ScalarVariable>
    <ScalarVariable name="tau" valueReference="2" causality="parameter" variability="fixed" initial="exact"
                    description="time constant"><Real start="0.1" min="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="2"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def test_a_second_model_reuses_the_framework(tmp_path: Path) -> None:
    """A model folder anywhere, with only its physics, builds against fmus/framework and behaves."""
    model_dir = tmp_path / "lag"
    model_dir.mkdir()
    (model_dir / "model.h").write_text(LAG_MODEL_H)
    (model_dir / "model.c").write_text(LAG_MODEL_C)
    (model_dir / "modelDescription.xml").write_text(LAG_MODEL_DESCRIPTION)
    fmu = build_fmu(model_dir, tmp_path / "lag.fmu", framework_dir=FRAMEWORK_DIR)
    assert validate_fmu(str(fmu)) == []
    result = simulate_fmu(str(fmu), stop_time=0.3, output_interval=1e-3, start_values={"u": 2.0, "tau": 0.05})
    assert result["y"][-1] == pytest.approx(2.0 * (1.0 - math.exp(-0.3 / 0.05)), rel=1e-12)
    with pytest.raises(Exception):
        simulate_fmu(str(fmu), stop_time=0.1, start_values={"tau": -1.0})  # the framework's range check

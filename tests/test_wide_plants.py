"""A plant with tens of thousands of outputs runs within a bounded record block and records every output
(issue 26: 60 000 outputs were a MemoryError, and binding them took 20 s)."""

from __future__ import annotations

import csv
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosim.fmi.build import build_fmu
from cosim.master.algorithm import BLOCK_BYTES, block_rows

REPO = Path(__file__).resolve().parents[1]
OUTPUTS = 60_000


def write_wide_model(folder: Path, outputs: int) -> Path:
    """A model whose state x integrates the input u (start 1) and whose outputs are y_k = k x, k = 1..outputs."""
    folder.mkdir(parents=True)
    (folder / "model.h").write_text(f'#define MODEL_GUID "{{wide-model-for-tests}}"\n'
                                    f"enum {{ VR_U = 0, MODEL_N_VARIABLES = {outputs + 1} }};\n"
                                    "enum { MODEL_N_STATES = 1, MODEL_N_CACHE = 1 };\n")
    rows = ",\n".join(f'    {{"y{k}", FMU_REAL, FMU_OUTPUT, 0.0, -INFINITY, INFINITY, 0}}' for k in range(1, outputs + 1))
    (folder / "model.c").write_text(f"""#include <math.h>
#include "fmu_framework.h"
const FmuVariable fmu_model_variables[MODEL_N_VARIABLES] = {{
    {{"u", FMU_REAL, FMU_INPUT, 1.0, -INFINITY, INFINITY, 0}},
{rows}
}};
fmi2Status fmu_model_check(FmuInstance *inst) {{ (void)inst; return fmi2OK; }}
void fmu_model_initialize(FmuInstance *inst) {{ inst->s.x[0] = 0.0; }}
fmi2Status fmu_model_step(FmuInstance *inst, double t, double h) {{
    (void)t;
    inst->s.x[0] += inst->s.values[VR_U] * h;
    return fmi2OK;
}}
void fmu_model_outputs(FmuInstance *inst) {{
    for (int k = 1; k < MODEL_N_VARIABLES; k++) inst->s.values[k] = k * inst->s.x[0];
}}
""")
    variables = "\n".join(f'    <ScalarVariable name="y{k}" valueReference="{k}" causality="output" '
                          f'variability="continuous"><Real/></ScalarVariable>' for k in range(1, outputs + 1))
    unknowns = "".join(f'<Unknown index="{k + 1}" dependencies=""/>' for k in range(1, outputs + 1))
    (folder / "modelDescription.xml").write_text(f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Wide" guid="{{wide-model-for-tests}}" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="wide" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"><Real start="1"/></ScalarVariable>
{variables}
  </ModelVariables>
  <ModelStructure><Outputs>{unknowns}</Outputs></ModelStructure>
</fmiModelDescription>
""")
    return folder


@pytest.fixture(scope="module")
def wide_fmu(tmp_path_factory) -> Path:
    folder = write_wide_model(tmp_path_factory.mktemp("wide") / "wide", OUTPUTS)
    return build_fmu(folder, folder.parent / "wide.fmu", framework_dir=REPO / "fmus" / "framework")


@pytest.mark.parametrize("columns", [3, 100, 1024, 60_002, 200_002, 10 ** 9])
def test_the_record_block_stays_within_its_memory_budget(columns):
    rows = block_rows(4096, columns)
    assert rows >= 1
    assert rows * columns * 8 <= BLOCK_BYTES or rows == 1
    assert rows == min(4096, max(1, BLOCK_BYTES // (8 * columns)))


def test_a_plant_with_60000_outputs_runs_in_a_process_with_1_5_GB_and_records_each_output(wide_fmu, tmp_path):
    """Under an address-space limit that a 4096-row block of 60 002 columns (1.8 GiB) exceeds."""
    out = tmp_path / "w"
    code = ("import resource, sys\n"
            "resource.setrlimit(resource.RLIMIT_AS, (1536 * 2 ** 20, resource.RLIM_INFINITY))\n"
            "from cosim.cli import main\n"
            f"sys.exit(main(['run', '--fmu', {str(wide_fmu)!r}, '--controller', 'none', '--stop-time', '0.01',"
            f" '--no-plot', '--out', {str(out)!r}]))\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with (out / "timeseries.csv").open() as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = np.array([[float(v) for v in row] for row in reader])
    assert len(header) == OUTPUTS + 2 and header[-1] == f"y{OUTPUTS}"
    assert rows.shape == (11, OUTPUTS + 2)
    t = rows[:, 0]
    k = np.arange(1, OUTPUTS + 1)
    np.testing.assert_allclose(rows[:, 2:], np.outer(t, k), rtol=1e-9, atol=1e-12)  # y_k = k x, x = t (u = 1)

"""`cosim run` imports only what the run needs: no scipy, matplotlib, numpy.ma or other subcommands for a preset
run; of `cosim.analysis` only the loops and margins of its design check."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

PROBE = """
import json, sys
from cosim.cli import main
code = main(sys.argv[1:])
design_check = ('cosim.analysis.loops', 'cosim.analysis.margins', 'cosim.analysis.two_mass')
print(json.dumps({"code": code, "modules": sorted(m for m in sys.modules if m.split('.')[0] in
                  ('scipy', 'matplotlib', 'pyarrow') or m.startswith(('cosim.studies', 'numpy.ma.')) or m == 'numpy.ma'
                  or (m.startswith('cosim.analysis.') and m not in design_check))}))
"""


@pytest.mark.parametrize("controller", ["p", "ccc", "ccc_dob", "2dof"])
def test_a_preset_run_imports_no_scipy_matplotlib_numpy_ma_or_studies(tmp_path, controller):
    result = subprocess.run([sys.executable, "-c", PROBE, "run", "--fmu", str(REPO / "fmus" / "xytable.fmu"),
                             "--controller", controller, "--stop-time", "0.2", "--no-plot", "--out",
                             str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    probe = json.loads(result.stdout.strip().splitlines()[-1])
    assert probe["code"] == 0, result.stderr
    assert probe["modules"] == []

"""Ctrl-C in a terminal: SIGINT to the whole process group of a real ``cosim run`` keeps every computed row.

The run must exit 130 without a traceback, and ``timeseries.csv`` must hold exactly the rows that
``summary.json`` counts, each complete, in order, up to the time the summary names.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def _cosim_script() -> list[str]:
    script = Path(sys.executable).with_name("cosim")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "cosim.cli"]


def _default_sigint() -> None:  # a shell starts background jobs with SIGINT ignored: undo that for the child
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _staged_bytes(parent: Path) -> int:
    """Bytes of the time series the run writes into its staging folder beside ``--out``."""
    return sum(p.stat().st_size for p in parent.glob(".run.staging-*/timeseries.csv"))


@pytest.mark.parametrize("how", ["sigint-group", "sigterm"])
@pytest.mark.parametrize("controller", ["ccc_dob", str(REPO / "examples" / "feedforward_p_controller.py")],
                         ids=["compiled-preset", "python-controller"])
def test_sigint_to_the_process_group_or_sigterm_keeps_every_row(tmp_path, controller, how):
    """Ctrl-C (SIGINT to the group) exits 130; SIGTERM (``kill PID``, a CI timeout) is handled the same, exit 143;
    either way no plot is drawn and no extracted FMU is left in TMPDIR."""
    out = tmp_path / "run"
    temp = tmp_path / "tmp"
    temp.mkdir()
    command = _cosim_script() + ["run", "--fmu", str(REPO / "fmus" / "xytable.fmu"), "--controller", controller,
                                 "--stop-time", "400", "--out", str(out)]
    child = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True,
                             preexec_fn=_default_sigint, cwd=tmp_path, env={**os.environ, "TMPDIR": str(temp)})
    csv_path = out / "timeseries.csv"
    deadline = time.monotonic() + 60
    try:
        while _staged_bytes(tmp_path) < 200_000 and child.poll() is None:
            assert time.monotonic() < deadline, "the run wrote nothing"
            time.sleep(0.02)
        assert child.poll() is None, "the run ended before the interrupt"
        if how == "sigint-group":
            os.killpg(child.pid, signal.SIGINT)  # what the terminal does on Ctrl-C
        else:
            child.send_signal(signal.SIGTERM)  # what kill PID does
        _, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
    err = err.decode()
    code = 130 if how == "sigint-group" else 143
    assert child.returncode == code, err
    assert "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exit_code"] == code and summary["status"] == "failed" and "interrupted" in summary["error"]
    assert ("SIGTERM" in summary["error"]) == (how == "sigterm")
    assert not list(out.glob("*.png"))  # interrupted: no plots drawn
    assert not list(temp.iterdir())  # no extracted FMU left behind
    lines = csv_path.read_text().splitlines()
    header = lines[0].split(",")
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert all(line.count(",") == len(header) - 1 for line in lines[1:])  # no half-written row
    assert rows.shape[0] == summary["rows_written"] == summary["steps"] + 1
    assert 0 < summary["steps"] < summary["steps_planned"]
    np.testing.assert_array_equal(rows[:, 0], np.arange(rows.shape[0]) * 1e-3)
    assert rows[-1, 0] == summary["last_time_s"]

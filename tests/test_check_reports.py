"""`cosim check` reports: an empty --summary (an unset $GITHUB_STEP_SUMMARY) writes none, an unwritable one is a
clear error before any case runs, and the worst-window plot draws the limit that failed, in µm."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest

from cosim.cli.check import main
from cosim.studies.check.cases import Limit
from cosim.studies.check.limits import LimitResult
from cosim.studies.check.plots import LimitLine, display_message, plot_worst_window
from cosim.studies.check.worst import WorstPoint

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "ci" / "circle_nominal_p.toml"


def test_empty_summary_and_junit_write_nothing_and_the_check_passes(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main([str(CASE), "--summary", "", "--junit", "", "--out", str(tmp_path / "out")]) == 0
    assert "1 of 1 cases passed" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_unwritable_summary_folder_is_a_clear_error_before_running(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        assert main([str(CASE), "--summary", str(locked / "summary.md"), "--out", str(tmp_path / "out")]) == 2
    finally:
        locked.chmod(0o700)
    err = capsys.readouterr().err
    assert "--summary" in err and "not a writable folder" in err
    assert not (tmp_path / "out").exists()  # nothing ran


def test_a_folder_as_summary_is_a_clear_error_before_running(tmp_path, capsys):
    """What `--summary "$GITHUB_STEP_SUMMARY"` once did with the variable unset in some shells: a folder."""
    assert main([str(CASE), "--summary", str(tmp_path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "is a folder" in err and "cases passed" not in err
    assert not (tmp_path / "out").exists()


def test_summary_under_a_file_is_a_clear_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main([str(CASE), "--junit", str(blocker / "junit.xml"), "--out", str(tmp_path / "out")]) == 2
    assert "--junit" in capsys.readouterr().err


def _check(metric: str, measured_mm: float, max_mm: float) -> LimitResult:
    passed = measured_mm <= max_mm
    message = "" if passed else f"{metric} = {measured_mm * 1e3:.3f} µm exceeds its limit {max_mm * 1e3:.3f} µm"
    return LimitResult(Limit(metric, max=max_mm), measured_mm, passed, message)


def test_the_failed_mean_limit_is_drawn_not_only_the_passing_max(tmp_path, monkeypatch):
    mean_failed = _check("contour_error_mean_mm", 0.0153, 0.0103)
    max_passed = _check("contour_error_max_mm", 0.030, 0.050)
    lines = [LimitLine.of(mean_failed), LimitLine.of(max_passed)]
    assert [(l.statistic, l.failed) for l in lines] == [("mean", True), ("max", False)]
    assert lines[0].limit_um == pytest.approx(10.3) and lines[0].measured_um == pytest.approx(15.3)
    assert LimitLine.of(_check("steps", 3.0, 4.0)) is None  # not a length: not drawn
    t = np.arange(0, 1, 1e-3)
    columns = {"time": t, "x_ref": np.cos(t), "y_ref": np.sin(t), "x": np.cos(t), "y": np.sin(t),
               "contour_error": 1e-5 + 2e-5 * np.exp(-((t - 0.5) / 0.01) ** 2)}
    worst = WorstPoint("contour_error", 0.5, 3e-5, math.cos(0.5), math.sin(0.5))
    import matplotlib.figure

    drawn = {}
    real = matplotlib.figure.Figure.savefig

    def keep(self, *args, **kwargs):
        drawn["figure"] = self
        return real(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", keep)
    plot_worst_window(columns, worst, tmp_path / "w.png", f"case: {display_message(mean_failed)}", lines)
    assert (tmp_path / "w.png").stat().st_size > 0
    figure = drawn["figure"]
    error_axes = figure.get_axes()[1]
    horizontal = {line.get_label(): line.get_ydata()[0] for line in error_axes.get_lines()
                  if len(set(line.get_ydata())) == 1 and len(line.get_ydata()) == 2}
    mean_label = next(k for k in horizontal if k.startswith("mean limit"))
    assert "FAILED" in mean_label and horizontal[mean_label] == pytest.approx(10.3)
    assert any(k.startswith("max limit") and "passed" in k for k in horizontal)
    assert any(v == pytest.approx(15.3) for v in horizontal.values())  # the run's mean beside its limit
    title = figure._suptitle.get_text()
    assert "_mm" not in title and "contour_error_mean = 15.300 µm" in title

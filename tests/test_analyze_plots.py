"""cosim analyze's figures hold the curves they promise: every panel, both axes, finite values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim import analysis as analyze
from cosim.analysis import analysis as analyze_command


def _capture_figures(monkeypatch) -> dict:
    captured: dict = {}
    real = analyze.analysis_figures

    def spy(*args, **kwargs):
        figures = real(*args, **kwargs)
        captured.update(figures)
        return figures

    monkeypatch.setattr(analyze_command, "analysis_figures", spy)
    return captured


def _curves(ax) -> list:
    """The data lines of a panel (the Nyquist marker is a vertical line at one x)."""
    return [line for line in ax.get_lines() if len(np.unique(line.get_xdata())) > 1]


@pytest.mark.parametrize("compliance", [True, False])
def test_every_panel_of_every_figure_has_finite_curves(tmp_path, monkeypatch, compliance):
    figures = _capture_figures(monkeypatch)
    # a short tau grid keeps the test fast; the figures do not depend on it
    monkeypatch.setattr(analyze, "tau_study", lambda *a, **k: ([], None))
    analyze.run_analysis("ccc_dob", 1e-3, 1e-6, {}, tmp_path, compliance=compliance)
    expected = {"q_filter.png": 2, "sensitivity.png": 2 * len(analyze.PLANT_SCALES),
                "command_response.png": len(analyze.PLANT_SCALES),
                "disturbance_response.png": len(analyze.PLANT_SCALES)}
    assert set(figures) == set(expected)
    for name, lines_per_panel in expected.items():
        assert (tmp_path / name).stat().st_size > 0
        axes = figures[name].get_axes()
        assert [ax.get_title().rsplit(" ", 1)[-1] for ax in axes] == ["x", "y"], name
        for ax in axes:
            curves = _curves(ax)
            assert len(curves) == lines_per_panel, (name, ax.get_title())
            for line in curves:
                values = np.asarray(line.get_ydata(), float)
                assert np.all(np.isfinite(values)) and np.all(values > 0), (name, line.get_label())


def test_q_filter_figure_shows_q_and_one_minus_q_of_the_implemented_filter(tmp_path, monkeypatch):
    figures = _capture_figures(monkeypatch)
    monkeypatch.setattr(analyze, "tau_study", lambda *a, **k: ([], None))
    analyze.run_analysis("ccc_dob", 1e-3, 1e-6, {"tau_s": 0.01}, tmp_path, compliance=False)
    ax = figures["q_filter.png"].get_axes()[0]
    lines = {line.get_label(): line for line in _curves(ax)}
    q = np.asarray(lines["|Q|"].get_ydata())
    one_minus_q = np.asarray(lines["|1-Q|"].get_ydata())
    hz = np.asarray(lines["|Q|"].get_xdata())
    assert q[0] == pytest.approx(1.0, abs=1e-3) and one_minus_q[0] < 1e-3  # Q -> 1 at low frequency
    assert q[-1] < 0.05 and one_minus_q[-1] == pytest.approx(1.0, abs=0.05)  # and -> 0 far above 1/tau
    # |Q| crosses 1/sqrt(2) within a factor 3 of 1/(2 pi tau) (a 4th-order Umeno-Hori filter)
    crossing = hz[np.argmax(q < 1 / math.sqrt(2))]
    assert 1 / 3 < crossing / (1 / (2 * math.pi * 0.01)) < 3


def test_p_controller_has_no_q_filter_figure(tmp_path, monkeypatch):
    figures = _capture_figures(monkeypatch)
    analyze.run_analysis("p", 1e-3, 1e-6, {}, tmp_path, compliance=False)
    assert "q_filter.png" not in figures and not (tmp_path / "q_filter.png").exists()
    for ax in figures["sensitivity.png"].get_axes():
        assert len(_curves(ax)) == 2 * len(analyze.PLANT_SCALES)

"""Plots of a long run are computed from the rows that draw at pixel resolution, with every error extreme kept
(issue 26: a 600 s run spent 17 s plotting); their labels say what the sign of a deviation means."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.results.plots import (PLOT_BINS, extreme_rows, plot_run, radius_ticks, side_deviation,
                                 signed_deviation, thin_for_plotting)


def test_extreme_rows_keep_each_bins_minimum_and_maximum_of_every_curve():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=100_003), rng.uniform(size=100_003)
    b[5_000] = np.nan
    rows = extreme_rows([a, b], bins=100)
    size = math.ceil(a.size / 100)
    for start in range(0, a.size, size):
        chunk = slice(start, min(start + size, a.size))
        for curve in (a, b):
            assert start + int(np.nanargmax(curve[chunk])) in rows
            assert start + int(np.nanargmin(curve[chunk])) in rows
    assert rows[0] == 0 and rows[-1] == a.size - 1 and np.all(np.diff(rows) > 0)
    assert rows.size <= 100 * 5 + 1


def long_circle(n: int, spike_at: int) -> dict[str, np.ndarray]:
    """A circle of radius 20 mm driven 50 times, the actual point 10 µm outside, 60 µm once."""
    t = np.arange(n) * 1e-3
    angle = 2 * np.pi * 50 * t / t[-1]
    deviation = np.full(n, 10e-6)
    deviation[spike_at] = 60e-6
    r = 0.02 + deviation
    return {"time": t, "x_ref": 0.02 * np.cos(angle), "y_ref": 0.02 * np.sin(angle), "x": r * np.cos(angle),
            "y": r * np.sin(angle), "tracking_error": deviation, "contour_error": deviation}


def test_a_long_run_is_thinned_with_its_extremes_and_its_whole_path_kept():
    data = long_circle(200_000, spike_at=123_457)
    thinned = thin_for_plotting(data)
    assert thinned["time"].size <= PLOT_BINS * 5 + 1
    assert thinned["contour_error"].max() == pytest.approx(60e-6)
    assert thinned["reference_x"] is data["x_ref"] and thinned["path_x"] is data["x"]
    deviation = signed_deviation(thinned, (0.0, 0.0))  # against the whole reference: no chord error
    assert deviation.max() == pytest.approx(60e-6, rel=1e-6)
    assert deviation.min() == pytest.approx(10e-6, rel=1e-3)
    short = long_circle(8 * PLOT_BINS, spike_at=5)
    assert thin_for_plotting(short) is short


def test_a_long_run_draws_its_figures(tmp_path):
    files = plot_run(long_circle(200_000, spike_at=99_999), tmp_path, "long")
    assert sorted(f.name for f in files) == ["contour_error.png", "path.png", "tracking_error.png"]
    assert all(f.stat().st_size > 10_000 for f in files)


@pytest.mark.parametrize("span, ticks", [(0.44, [-0.2, 0.0, 0.2]), (1.0, [-1.0, 0.0, 1.0]), (7.3, [-5.0, 0.0, 5.0]),
                                         (0.0, [0.0])])
def test_three_radius_labels_with_a_round_step(span, ticks):
    assert radius_ticks(span) == pytest.approx(ticks)


def test_an_open_paths_deviation_is_signed_by_the_side_of_travel():
    x = np.linspace(0.0, 0.05, 501)
    for offset, sign in ((1e-6, 1.0), (-1e-6, -1.0)):
        data = {"time": x, "x_ref": x, "y_ref": np.zeros_like(x), "x": x, "y": np.full_like(x, offset)}
        np.testing.assert_allclose(side_deviation(data), sign * 1e-6, rtol=1e-9)
        backwards = {k: v[::-1] for k, v in data.items()}  # travelling -x: left is -y
        np.testing.assert_allclose(side_deviation(backwards), -sign * 1e-6, rtol=1e-9)


# -- the sweep plot ---------------------------------------------------------------------------------------------
def test_heat_map_cells_show_the_digits_their_spread_needs():
    from cosim.studies.sweep.table import cell_texts

    texts, note = cell_texts(np.array([191.03, 191.08, 191.13]))
    assert texts == ["191.03", "191.08", "191.13"] and note == ""  # 0.1 µm spread: two decimals
    texts, note = cell_texts(np.array([4243.0, 4308.4, 61.2]))
    assert texts == ["4243", "4308", "61.2"]
    texts, _ = cell_texts(np.array([0.31, 0.35, 3000.0]), off_scale=np.array([False, False, True]))
    assert texts == ["0.310", "0.350", "3e+03"]
    texts, note = cell_texts(np.array([191.00001, 191.00002]))
    assert "negligible" in note and "2 values within 1e-05 µm" in note


def test_a_grid_with_scenario_as_an_axis_is_a_heat_map(tmp_path, monkeypatch):
    import matplotlib.axes

    from cosim.studies.sweep.table import plot_sweep

    calls = []
    original = matplotlib.axes.Axes.pcolormesh
    monkeypatch.setattr(matplotlib.axes.Axes, "pcolormesh",
                        lambda self, *a, **k: calls.append(np.asarray(a[2]).shape) or original(self, *a, **k))
    rows = [{"J_scale": j, "scenario": s, "status": "completed", "contour_error_mean_mm": 1e-3 * (j + k)}
            for k, s in enumerate(("nominal", "dc_disturbance")) for j in (0.9, 1.0, 1.1)]
    paths = plot_sweep(rows, ["J_scale", "scenario"], tmp_path)
    assert [p.name for p in paths] == ["sweep_contour_error_mean_um.png"]
    assert calls[0] == (2, 3)  # scenarios as rows, J_scale as columns (then the colour bar's)
    calls.clear()
    plot_sweep(rows, ["scenario", "J_scale"], tmp_path)
    assert calls[0] == (3, 2)


# -- labels and titles ------------------------------------------------------------------------------------------
def test_titles_break_between_phrases():
    from cosim.results.plots import wrap_title

    title = "DC disturbance, no modelling error; two-mass plant with friction and backlash - contour error"
    lines = wrap_title(title, 60).splitlines()
    assert lines == ["DC disturbance, no modelling error;",
                     "two-mass plant with friction and backlash - contour error"]
    assert wrap_title("short title", 60) == "short title"
    assert max(map(len, wrap_title("a" * 50 + " " + "b" * 50, 60).splitlines())) <= 60


def test_an_error_panel_scaled_to_the_window_says_what_it_cuts():
    from cosim.results.plots import run_figures

    t = np.linspace(0.0, 2.0, 2001)
    error = np.where(t < 0.5, 300e-6, 2e-6)  # a start transient of 300 µm, then 2 µm in the window
    run = {"time": t, "x_ref": np.cos(t), "y_ref": np.sin(t), "x": np.cos(t), "y": np.sin(t),
           "tracking_error": error, "contour_error": error}
    figures = run_figures({"2DOF": run}, "case", window_s=(0.5, 2.0))
    texts = [text.get_text() for ax in figures["contour_error"].get_axes() for text in ax.texts]
    assert any("cut at the top: 2DOF reaches 300 µm outside the evaluation window" in text for text in texts)
    figures = run_figures({"2DOF": run}, "case", window_s=(0.0, 2.0))
    assert not [text for ax in figures["contour_error"].get_axes() for text in ax.texts]
    import matplotlib.pyplot as plt

    plt.close("all")


def test_friction_axis_ticks_keep_clear_of_zero():
    from cosim.identification.report import symlog_ticks

    assert symlog_ticks(0.55, 128.0) == [-100.0, -10.0, 0.0, 10.0, 100.0]
    assert symlog_ticks(0.04, 5.0) == [-1.0, -0.1, 0.0, 0.1, 1.0]
    ticks = symlog_ticks(0.3, 50.0)
    assert all(t == 0 or abs(t) >= 0.6 for t in ticks)

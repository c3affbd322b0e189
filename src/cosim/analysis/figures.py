"""The analysis figures: |Q|, |1-Q|, |S|, |T|, command and disturbance responses."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: J and B scale factors of the plotted plant family.
PLANT_SCALES = (0.8, 1.0, 1.2, 1.5)
_NOMINAL_KEYS = {"J_x", "J_y", "B_x", "B_y", "K_x", "K_y", "lead_m_per_rad", "lead_mm_per_rev", "u_max"}



def magnitude_figure(omega: np.ndarray, panels: dict[str, list[tuple[str, np.ndarray, str]]], title: str,
                     ylabel: str, sample_time_s: float) -> Any:
    """Log-log magnitude plot, one panel per axis; curves are (label, response, line style).

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot (no global state): save it with ``savefig``.
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.5))
    axes = fig.subplots(1, len(panels), squeeze=False)
    hz = omega / (2 * math.pi)
    for ax, (panel, curves) in zip(axes[0], panels.items()):
        dashed = sum(1 for c in curves if c[2] == "--")
        for i, (label, values, style) in enumerate(curves):
            colour = f"C{i // 2 if dashed and dashed * 2 == len(curves) else i}"
            ax.loglog(hz, np.maximum(np.abs(values), 1e-300), style, color=colour, label=label)
        ax.axvline(1.0 / (2 * sample_time_s), color="grey", lw=0.8, ls=":", label="Nyquist")
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{title}, axis {panel}", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.12, top=0.92, wspace=0.25)
    return fig


def analysis_figures(omega: np.ndarray, curves: dict[str, dict[str, list]], sample_time_s: float
                     ) -> dict[str, Any]:
    """The figures of ``cosim analyze`` by file name (``q_filter.png`` only for a controller with an observer)."""
    figures = {}
    if any(curves["q"].values()):
        figures["q_filter.png"] = magnitude_figure(omega, curves["q"], "Q and 1-Q (discrete, as implemented)",
                                                   "|.|", sample_time_s)
    figures["sensitivity.png"] = magnitude_figure(omega, curves["st"], "S and T, nominal and J,B scaled", "|.|",
                                                  sample_time_s)
    figures["command_response.png"] = magnitude_figure(omega, curves["gup"], "G_up: reference -> position", "|.|",
                                                       sample_time_s)
    figures["disturbance_response.png"] = magnitude_figure(omega, curves["gdp"], "G_dp: load torque -> position",
                                                           "m / (N m)", sample_time_s)
    return figures

"""The polar plot of a circular test, drawn as ballbar reports draw it.

The radial deviation r - R of each direction about the nominal centre, plotted against the polar angle, magnified
about the nominal circle: the nominal circle is the heavy ring, and each grid ring is one division of the stated
number of micrometres.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from cosim.metrics.circular import Circle, CircleTrace, polar

#: Divisions of the radial deviation shown outside (and inside) the nominal circle.
DIVISIONS = 4
#: The nominal circle is drawn at this many divisions from the plot's centre.
NOMINAL_RING_DIVISIONS = 8
_COLOURS = {"cw": "tab:blue", "ccw": "tab:red"}


def division_um(max_abs_um: float) -> float:
    """A round number of µm per division (1, 2 or 5 x 10^k) so that ``max_abs_um`` fits in :data:`DIVISIONS`."""
    if not (math.isfinite(max_abs_um) and max_abs_um > 0):
        return 1.0
    raw = max_abs_um / (DIVISIONS - 0.5)
    exponent = math.floor(math.log10(raw))
    for mantissa in (1.0, 2.0, 5.0, 10.0):
        if mantissa * 10 ** exponent >= raw:
            return mantissa * 10 ** exponent
    return 10.0 ** (exponent + 1)  # pragma: no cover


def plot_polar(traces: Sequence[CircleTrace], nominal: Circle, file: str | Path, title: str = "",
               figures: dict | None = None, scale_um: float | None = None) -> float:
    """Draw the CW and CCW radial deviations of ``traces`` overlaid and write ``file`` (PNG).

    Parameters
    ----------
    traces : sequence of CircleTrace
        The evaluated revolutions of each direction [m].
    nominal : Circle
        The programmed circle [m].
    file : str or Path
        The PNG written.
    title : str
        First title line.
    figures : dict, optional
        ISO figures and diagnostics (``circular_test.json`` keys) printed beside the plot.
    scale_um : float, optional
        µm per division; ``None`` chooses a round number from the data.

    Returns
    -------
    float
        The µm per division used.
    """
    centre = (nominal.centre_x_m, nominal.centre_y_m)
    curves = []
    for tr in traces:
        angle, r = polar(tr.x_m, tr.y_m, centre)
        curves.append((tr.name, angle, (r - nominal.radius_m) * 1e6))
    worst = max(float(np.max(np.abs(dev))) for _, _, dev in curves)
    scale = float(scale_um) if scale_um else division_um(worst)
    magnification = nominal.radius_m * 1e6 / (NOMINAL_RING_DIVISIONS * scale)
    fig = plt.figure(figsize=(10.0, 6.8))
    ax = fig.add_axes([0.02, 0.05, 0.6, 0.8], projection="polar")
    ax.set_rorigin(-NOMINAL_RING_DIVISIONS * scale)
    ax.set_ylim(-DIVISIONS * scale, DIVISIONS * scale)
    ax.set_yticks(np.arange(-DIVISIONS, DIVISIONS + 1) * scale)
    ax.set_yticklabels([f"{v:+g}" if v else "0" for v in np.arange(-DIVISIONS, DIVISIONS + 1) * scale], fontsize=7)
    ax.set_rlabel_position(100)
    ring = np.linspace(0, 2 * math.pi, 721)
    ax.plot(ring, np.zeros_like(ring), color="black", linewidth=1.2, label="nominal circle")
    limit = DIVISIONS * scale
    for name, angle, dev in curves:
        ax.plot(angle, np.clip(dev, -limit, limit), color=_COLOURS.get(name, None), linewidth=0.9, label=name.upper())
    for name in ("inner", "start", "end"):  # only the outer edge
        ax.spines[name].set_visible(False)
    ax.legend(loc="lower left", bbox_to_anchor=(1.02, 0.0), fontsize=8)
    fig.suptitle(f"{title}\nradial deviation about the nominal centre (heavy ring): 1 division = {scale:g} µm, "
                 f"deviations magnified {magnification:,.0f}x", fontsize=9, x=0.03, ha="left")
    if worst > limit:
        fig.text(0.03, 0.02, f"deviations beyond ±{limit:g} µm are drawn at the edge (largest {worst:.4g} µm)",
                 fontsize=8, color="darkred")
    if figures:
        fig.text(0.66, 0.80, _figure_text(figures), fontsize=8, family="monospace", va="top")
    fig.savefig(file, dpi=110)
    plt.close(fig)
    return scale


def _figure_text(f: dict) -> str:
    def num(key: str, digits: int = 2) -> str:
        if key in (f.get("not_resolved") or {}):
            return "n.r."
        value = f.get(key)
        return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"

    lines = ["ISO 230-4", f"G  CW   {num('circular_deviation_cw_um')} µm", f"G  CCW  {num('circular_deviation_ccw_um')} µm",
             f"G(b)    {num('bidirectional_circular_deviation_um')} µm",
             f"F max   {num('radial_deviation_max_um')} µm", f"F min   {num('radial_deviation_min_um')} µm",
             f"H       {num('circular_hysteresis_um')} µm", "", "diagnostics",
             f"squareness     {num('squareness_um_per_m')} µm/m",
             f"servo mismatch {num('servo_mismatch_ms', 3)} ms",
             f"backlash X     {num('backlash_x_um')} µm", f"backlash Y     {num('backlash_y_um')} µm",
             f"scaling X-Y    {num('scaling_mismatch_um_per_m')} µm/m",
             f"LSC offset X   {num('lsc_centre_offset_x_um')} µm", f"LSC offset Y   {num('lsc_centre_offset_y_um')} µm"]
    spikes = f.get("spikes") or {}
    if spikes:
        lines += ["", "reversal spikes: height, length"]
        for direction, items in spikes.items():
            for s in items:
                lines.append(f"{direction.upper():3} {s['axis'].upper()} at {s['angle_deg']:3.0f}°  "
                             f"{s['height_um']:+8.2f} µm {s['length_ms']:6.1f} ms")
    return "\n".join(lines)

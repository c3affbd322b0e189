"""What ``cosim tune`` writes: ``tuned.toml`` (the identified model and the tuned preset), ``tuned.json`` (margins,
choices and figures), ``loop_shapes.png`` (the loops on the measured response)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cosim.tuning.margins import model_loop, open_loop_on


def toml_value(value: Any) -> str:
    """``value`` (a number, Boolean, string or list of them) as TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(float(value)) if isinstance(value, float) else str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {type(value).__name__} {value!r}")


def tuned_toml(identified_toml: str, preset: str, parameters: Mapping[str, Any], header: list[str]) -> str:
    """The text of ``tuned.toml``: ``header`` as comments, the identified ``[nominal]`` and ``[mechanics]`` (their
    comments kept), and the ``[controller]`` table with the preset and its parameters."""
    lines = identified_toml.splitlines()
    first_table = next(i for i, line in enumerate(lines) if line.startswith("["))
    body = "\n".join(lines[first_table:]).rstrip()
    controller = "\n".join([f"[controller]   # read by --tuned; a run's --controller-param overrides a value",
                            f"preset = {toml_value(preset)}",
                            *(f"{k} = {toml_value(v)}" for k, v in parameters.items())])
    return "\n".join(f"# {h}" for h in header) + "\n\n" + body + "\n\n" + controller + "\n"


def plot_loop_shapes(path: Path, controllers: Mapping[str, Any], models: Mapping[str, Any],
                     measured: Mapping[str, Any]) -> None:
    """``|L|`` and ``|S|`` of each axis, for each labelled controller (default, tuned), on the model (lines) and on
    the measured response (dots)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    axes = list(models)
    fig, grid = plt.subplots(2, len(axes), figsize=(6 * len(axes), 7), squeeze=False, sharex=True)
    for col, axis in enumerate(axes):
        top, bottom = grid[0][col], grid[1][col]
        for k, (label, controller) in enumerate(controllers.items()):
            loop = model_loop(controller, axis, models[axis])
            step = loop.sample_time_s
            omega = np.geomspace(2 * math.pi * 0.5, math.pi / step, 800)
            with np.errstate(divide="ignore", invalid="ignore"):
                open_loop = 1.0 / loop.responses(omega)["S"] - 1.0
            hz = omega / (2 * math.pi)
            top.loglog(hz, np.abs(open_loop), color=f"C{k}", label=f"{label}, model")
            bottom.loglog(hz, np.abs(1.0 / (1.0 + open_loop)), color=f"C{k}")
            m = measured.get(axis)
            if m is not None:
                w = 2 * math.pi * m.frequency_Hz
                lm = open_loop_on(loop, w, m.table, m.motor if loop.h_num is not None else None)
                top.loglog(m.frequency_Hz, np.abs(lm), ".", ms=3, color=f"C{k}", label=f"{label}, measured")
                bottom.loglog(m.frequency_Hz, np.abs(1.0 / (1.0 + lm)), ".", ms=3, color=f"C{k}")
        top.axhline(1.0, color="0.6", lw=0.8)
        bottom.axhline(2.0, color="r", lw=0.8, ls="--", label="|S| = 2 (modulus margin 0.5)")
        top.set_title(f"axis {axis}: open loop |L|")
        bottom.set_title(f"axis {axis}: sensitivity |S|")
        bottom.set_xlabel("frequency [Hz]")
        top.legend(fontsize=8)
        bottom.legend(fontsize=8)
        for a in (top, bottom):
            a.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

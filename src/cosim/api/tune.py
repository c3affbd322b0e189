"""Tuning from Python: :func:`tune` and the design it found, :class:`Tuned`."""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cosim.errors import ConfigError
from cosim.trajectories.base import Trajectory


@dataclasses.dataclass(frozen=True)
class Tuned:
    """The design :func:`tune` wrote, with its margins and its figures before and after.

    Attributes
    ----------
    controller : str
        The preset tuned.
    parameters : dict
        Its tuned parameters (``bandwidth_rad_s``, ``tau_s`` or ``tau_motor_s``, ``ccc_gain_ratio``, ...).
    margins : dict
        Per axis: ``model`` and ``measured`` (``gain_margin_dB``, ``phase_margin_deg``, ``modulus_margin``, their
        frequencies [Hz], ...), ``meets``.
    before, after : dict
        The preset's defaults and the tuned design in simulation on the plant: ``trajectory`` (``healthy``,
        ``contour_error_mean_um``, ``contour_error_max_um``, ...) and ``circular_test`` (ISO 230-4 figures [um]).
    data : dict
        Everything of ``tuned.json`` (the design choices with their reasons, the identified dead times, ...).
    toml : str
        The text of ``tuned.toml``.
    out : Path or None
        The folder written, or ``None``.
    """

    controller: str
    parameters: dict[str, Any]
    margins: dict[str, Any]
    before: dict[str, Any]
    after: dict[str, Any]
    data: dict[str, Any] = dataclasses.field(repr=False)
    toml: str = dataclasses.field(repr=False)
    out: Path | None = None

    def save(self, path: str | Path) -> Path:
        """Write ``tuned.toml`` to ``path`` (a file, or a folder to write it into) and return the file: what
        ``cosim run --tuned`` and ``simulate(tuned=...)`` read."""
        from cosim.identification.report import write_text_atomic

        path = Path(path)
        if path.is_dir():
            path = path / "tuned.toml"
        if not path.parent.is_dir():
            raise ConfigError(f"cannot save {path}: the folder {path.parent} does not exist")
        write_text_atomic(path, self.toml)
        return path

    @property
    def text(self) -> str:
        """The design, its margins and the figures before and after, as ``cosim tune`` prints them."""
        return summary_text(self.data)


def summary_text(data: Mapping[str, Any]) -> str:
    """The lines ``cosim tune`` prints of a ``tuned.json``."""
    lines = [f"cosim tune: {data['controller']}"]
    for axis, model in data.get("identified_model", {}).items():
        dead = model.get("dead_time_identified_s")
        lines.append(f"  axis {axis}: {model['structure']}, dead time "
                     f"{'none' if not dead else f'{dead * 1e3:.3g} ms'}")
    if data.get("parameters"):
        import textwrap

        text = ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
                         for k, v in data["parameters"].items())
        lines += textwrap.wrap(text, 118, initial_indent="  parameters: ", subsequent_indent="    ")
    for axis, m in (data.get("margins") or {}).items():
        for source in ("model", "measured"):
            f = m.get(source)
            if f:
                lines.append(f"  margins {axis} {source:8s}: " + _margins_text(f))
    for label in ("before", "after"):
        part = data.get(label)
        if part:
            run, circle = part["trajectory"], part["circular_test"]
            why = "; ".join(run.get("health_warnings") or [str(run.get("status"))])
            lines.append(f"  {label:6s}: trajectory {_um(run.get('contour_error_mean_um'))} mean / "
                         f"{_um(run.get('contour_error_max_um'))} max contour error"
                         f"{'' if run.get('healthy') else f' (not healthy: {why})'}"
                         f"; circular test {_um(circle.get('contour_error_mean_um'))} mean, G(b) "
                         f"{_um(circle.get('bidirectional_circular_deviation_um'))}")
    lines.append(f"  {'written' if data.get('written') else 'NOT written'}: {data.get('reason', '')}")
    return "\n".join(lines) + "\n"


def _um(value: Any) -> str:
    return "n/a" if value is None else f"{value:.4g} um"


def _margins_text(f: Mapping[str, Any]) -> str:
    parts = []
    for key, fmt in (("gain_margin_dB", "gain {:.3g} dB"), ("phase_margin_deg", "phase {:.3g} deg"),
                     ("modulus_margin", "modulus {:.3g}")):
        parts.append(fmt.format(f[key]) if f.get(key) is not None else fmt.split(" ")[0] + " n/a")
    return ", ".join(parts)


def tune(*, fmu: str | Path | None = None, plant: str | Path | None = None, controller: str = "2dof",
         params: Mapping[str, Any] | None = None, nominal: Mapping[str, Any] | None = None,
         identified: str | Path | None = None, trajectory: str | Trajectory = "circle",
         scenario: str = "nominal", step_s: float = 1e-3, out: str | Path | None = None,
         progress: bool = False) -> Tuned:
    """Design a preset for the plant to stated margins and prove it in simulation, as ``cosim tune`` does.

    Identifies the plant first (unless ``identified`` is given), checks every candidate design on the identified
    model and the measured frequency response (gain margin >= 6 dB, phase margin >= 40 deg, modulus margin >= 0.5
    on both axes), simulates the fastest designs on the plant itself, and keeps the best only if it beats the
    preset's defaults on ``trajectory`` and on the circular test.

    Parameters
    ----------
    fmu, plant, params, scenario, step_s
        The plant and its run, as for :func:`cosim.simulate`.
    controller : str
        The preset to tune: ``"p"``, ``"ccc"``, ``"ccc_dob"`` or ``"2dof"``.
    nominal : mapping, optional
        The prior nominal model for the identification (as :func:`cosim.identify`).
    identified : str or Path, optional
        An ``identified.toml`` of :func:`cosim.identify` to tune on (its ``frequency_response.npz`` beside it is the
        measurement; without it the margins are checked on the model only). Default: identify first.
    trajectory : str or Trajectory
        The trajectory the design is proved on (and chosen by).
    out : str or Path, optional
        Folder for ``tuned.toml``, ``tuned.json``, ``loop_shapes.png``, ``identification/`` and ``proof/`` (the
        polar plots); ``None``: nothing is written (:meth:`Tuned.save` writes the TOML later).
    progress : bool
        Print what it is doing on standard error.

    Returns
    -------
    Tuned

    Raises
    ------
    cosim.errors.TuningError
        No design met the margins, or the best was worse than the defaults in simulation (``out/tuned.json``
        says why; no ``tuned.toml`` is written).
    cosim.errors.ConfigError
        Bad options.
    """
    from cosim.api.simulate import run_config
    from cosim.tuning.procedure import tune as run_tuning

    if fmu is None and plant is None:
        from cosim.bundled_files import bundled_fmu

        fmu = bundled_fmu()
    base = run_config(fmu=fmu, plant=plant, controller=controller, trajectory=trajectory, scenario=scenario,
                      params=params, nominal=nominal, step_s=step_s)

    def say(text: str) -> None:
        if progress:
            print(f"cosim tune: {text}", file=sys.stderr, flush=True)

    report = run_tuning(base, controller, None if identified is None else Path(identified),
                        None if out is None else Path(out), say)
    d = report.data
    return Tuned(controller=report.preset, parameters=dict(report.parameters or {}), margins=d["margins"],
                 before=d["before"], after=d["after"], data=d, toml=report.toml or "", out=report.out)

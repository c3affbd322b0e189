"""``identified.toml`` (plant-file format), ``identified.json`` (numbers and uncertainties) and the plots.

``identified.toml`` holds a ``[nominal]`` table and a ``[mechanics]`` table exactly as a plant file does, so
that it can be pasted into one, or passed as ``cosim run --identified FILE`` and ``cosim analyze
--identified FILE``; :func:`cosim.control.identified.load_identified` reads it back.
"""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from cosim.control.mechanics import AxisMechanics, PlantMechanics, table_key
from cosim.control.nominal import NominalAxis, NominalPlant
from cosim.identification.estimators import AxisIdentification, Estimate
from cosim.identification.experiments import AxisRecord


def _est(e: Estimate | None) -> dict[str, Any] | None:
    return None if e is None else e.to_dict()


def axis_mechanics(result: AxisIdentification) -> AxisMechanics:
    """What the experiments measured of the axis's mechanics (forces at the table, SI)."""
    fr, dyn = result.friction, result.dynamics

    def value(e: Estimate | None) -> float | None:
        return None if e is None else float(max(e.value, 0.0))

    return AxisMechanics(
        coulomb_friction=value(fr.coulomb), static_friction=value(fr.static),
        stribeck_velocity=value(fr.stribeck_velocity), presliding_travel=value(result.presliding),
        viscous_friction=0.0,  # all viscous friction measured is in the nominal B
        moving_mass=value(dyn.moving_mass), screw_stiffness=value(dyn.screw_stiffness),
        screw_damping=value(dyn.screw_damping), resonance_frequency=value(dyn.resonance_frequency),
        resonance_damping=value(dyn.resonance_damping))


def identified_plant(results: dict[str, AxisIdentification], prior: NominalPlant) -> NominalPlant:
    """The nominal model (J and B measured, K, lead and u_max given) with the measured mechanics."""
    axes = {}
    mechanics = {}
    for name in ("x", "y"):
        base = getattr(prior, name)
        if name in results:
            r = results[name]
            axes[name] = NominalAxis(J=float(r.dynamics.J.value), B=float(r.B.value), K=base.K,
                                     lead_m_per_rad=base.lead_m_per_rad, u_max=base.u_max)
            mechanics[name] = axis_mechanics(r)
        else:
            axes[name] = base
            mechanics[name] = AxisMechanics()
    return NominalPlant(x=axes["x"], y=axes["y"], mechanics=PlantMechanics(**mechanics))


def axis_json(result: AxisIdentification, record: AxisRecord) -> dict[str, Any]:
    fr, dyn = result.friction, result.dynamics
    lead = result.lead_m_per_rad

    def sensor(s):
        if s is None:
            return None
        return {"resolution": _est(s.resolution), "noise_at_rest": _est(s.noise_at_rest),
                "finest_step": s.finest_step}

    return {
        "J": _est(dyn.J), "B": _est(result.B),
        "K_given": result.K, "lead_m_per_rad_given": lead,
        "coulomb_friction": _est(fr.coulomb), "static_friction": _est(fr.static),
        "stribeck_velocity": _est(fr.stribeck_velocity), "presliding_travel": _est(result.presliding),
        "viscous_friction_at_table": _est(fr.viscous),
        "friction_offset": _est(fr.offset), "friction_fit_rms_N": fr.rms_residual_N,
        "friction_points": {"velocity_m_s": fr.points.velocity_m_s.tolist(), "force_N": fr.points.force_N.tolist(),
                            "force_std_N": fr.points.force_std_N.tolist()},
        "resonance_frequency": _est(dyn.resonance_frequency), "resonance_damping": _est(dyn.resonance_damping),
        "moving_mass": _est(dyn.moving_mass), "screw_stiffness": _est(dyn.screw_stiffness),
        "screw_damping": _est(dyn.screw_damping),
        "damping_while_sliding": _est(dyn.B_dynamic),
        "frequency_response_fit": {"band_Hz": list(dyn.fitted_band_Hz), "rms_weighted_log_residual":
                                   dyn.rms_log_residual, "lines": len(result.frf.frequency_Hz),
                                   "motor_encoder": result.frf.motor is not None},
        "table_encoder": sensor(result.table_sensor), "motor_encoder": sensor(result.motor_sensor),
        "experiment": {"simulated_s": record.simulated_s, "wall_s": record.wall_time_s,
                       "frf_speed_m_s": record.frf_speed_m_s,
                       "jog_speeds_m_s": sorted({abs(w.speed_m_s) for w in record.profile.windows if w.kind == "jog"}),
                       "multisine": {"period_s": record.multisine.period_s,
                                     "band_Hz": [float(record.multisine.frequencies_Hz[0]),
                                                 float(record.multisine.frequencies_Hz[-1])],
                                     "line_amplitude_V": record.multisine.amplitude_V,
                                     "lines": len(record.multisine.harmonics)},
                       "position_range_m": [float(record.column("position").min()),
                                            float(record.column("position").max())],
                       "command_peak_V": float(np.max(np.abs(record.column("u"))))},
    }


def _number(value: float) -> str:
    return f"{value:.6g}" if math.isfinite(value) else "nan"


def nominal_estimates(results: dict[str, AxisIdentification], kind: str) -> dict[str, Estimate]:
    """The measured values of the ``[nominal]`` table by key (``J_x``, ``B_x``; ``mass_x``, ``damping_x`` for a
    linear ``kind``), with their uncertainties."""
    names = ("J", "B") if kind == "rotary" else ("mass", "damping")
    estimates: dict[str, Estimate] = {}
    for axis, r in results.items():
        estimates.update({f"{names[0]}_{axis}": r.dynamics.J, f"{names[1]}_{axis}": r.B})
    return estimates


def mechanics_estimates(results: dict[str, AxisIdentification]) -> dict[str, Estimate | None]:
    """The measured values of the ``[mechanics]`` table by key (``coulomb_friction_x_N``, ...), with their
    uncertainties (``None``: not resolved)."""
    estimates: dict[str, Estimate | None] = {}
    for name, r in results.items():
        fr, dyn = r.friction, r.dynamics
        estimates.update({
            table_key("coulomb_friction", name): fr.coulomb, table_key("static_friction", name): fr.static,
            table_key("stribeck_velocity", name): fr.stribeck_velocity,
            table_key("presliding_travel", name): r.presliding,
            table_key("moving_mass", name): dyn.moving_mass, table_key("screw_stiffness", name): dyn.screw_stiffness,
            table_key("screw_damping", name): dyn.screw_damping,
            table_key("resonance_frequency", name): dyn.resonance_frequency,
            table_key("resonance_damping", name): dyn.resonance_damping})
    return estimates


def toml_text(plant: NominalPlant, kind: str, results: dict[str, AxisIdentification], header: list[str]) -> str:
    """``identified.toml``: ``[nominal]`` and ``[mechanics]`` with each measured value's uncertainty as a comment."""
    lines = [f"# {h}" for h in header] + ["", "[nominal]", f'kind = "{kind}"']

    def entry(key: str, value: float, note: str = "") -> str:
        return f"{key} = {_number(value)}" + (f"   # {note}" if note else "")

    def pm(e: Estimate | None) -> str:
        return "" if e is None else f"+- {e.std:.2g} (1 sigma, measured)"

    for name in ("x", "y"):
        axis = getattr(plant, name)
        r = results.get(name)
        if kind == "rotary":
            lines.append(entry(f"J_{name}", axis.J, pm(r.dynamics.J) if r else "not measured: prior"))
            lines.append(entry(f"B_{name}", axis.B, pm(r.B) if r else "not measured: prior"))
            lines.append(entry(f"K_{name}", axis.K, "given"))
        else:
            lines.append(entry(f"mass_{name}", axis.J, pm(r.dynamics.J) if r else "not measured: prior"))
            lines.append(entry(f"damping_{name}", axis.B, pm(r.B) if r else "not measured: prior"))
            lines.append(entry(f"force_constant_{name}", axis.K, "given"))
    if kind == "rotary":
        lines.append(entry("lead_m_per_rad", plant.x.lead_m_per_rad, "given"))
    lines.append(entry("u_max", plant.x.u_max, "given"))
    lines += ["", "[mechanics]   # forces at the table; a key left out was not measured (unknown)"]
    uncertainty = mechanics_estimates(results)
    for key, value in plant.mechanics.to_table().items():
        note = pm(uncertainty.get(key)) if key in uncertainty else ""
        if key.startswith("viscous_friction"):
            note = "all viscous friction measured is in the nominal B"
        lines.append(entry(key, value, note))
    return "\n".join(lines) + "\n"


def write_text_atomic(path: Path, text: str) -> None:
    """Write through a temporary file and a rename: the old file or the new one, never half of one."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def identified_encoder_resolution(path: str | Path) -> float | None:
    """The coarser table-encoder resolution of the ``identified.json`` beside ``path`` [m]; ``None`` if there is
    none (or no grid was seen)."""
    import json

    data_path = Path(path).with_name("identified.json")
    try:
        data = json.loads(data_path.read_text())
        values = [a["table_encoder"]["resolution"]["value"] for a in data["axes"].values()
                  if (a.get("table_encoder") or {}).get("resolution")]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return max(values) if values else None


# -- plots --------------------------------------------------------------------------------------------------
def plot_bode(path: Path, results: dict[str, AxisIdentification]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(results), figsize=(6.5 * len(results), 7), squeeze=False, sharex="col")
    for col, (name, r) in enumerate(results.items()):
        f = r.frf.frequency_Hz
        dense = np.geomspace(f[0], f[-1], 800)
        table_fit, motor_fit = r.dynamics.model(dense)
        mag, ph = axes[0, col], axes[1, col]
        mag.loglog(f, np.abs(r.frf.table), ".", ms=3, color="C0", label="table position, measured")
        mag.loglog(dense, np.abs(table_fit), "-", color="C0", lw=1, label="table position, fitted")
        ph.semilogx(f, np.angle(r.frf.table, deg=True), ".", ms=3, color="C0")
        ph.semilogx(dense, np.angle(table_fit, deg=True), "-", color="C0", lw=1)
        if r.frf.motor is not None and motor_fit is not None:
            mag.loglog(f, np.abs(r.frf.motor), ".", ms=3, color="C1", label="motor angle x lead, measured")
            mag.loglog(dense, np.abs(motor_fit), "-", color="C1", lw=1, label="motor angle x lead, fitted")
            ph.semilogx(f, np.angle(r.frf.motor, deg=True), ".", ms=3, color="C1")
            ph.semilogx(dense, np.angle(motor_fit, deg=True), "-", color="C1", lw=1)
        res = r.dynamics.resonance_frequency
        title = f"axis {name}: J = {r.dynamics.J.value:.4g} kg m2, B = {r.B.value:.3g} N m s/rad"
        if res is not None:
            for a in (mag, ph):
                a.axvline(res.value, color="grey", ls=":", lw=1)
            title += f"\nfirst resonance {res.value:.1f} Hz, damping {r.dynamics.resonance_damping.value:.3f}"
        mag.set_title(title, fontsize=9)
        mag.set_ylabel("|position / command| [m/V]")
        ph.set_ylabel("phase [deg]")
        ph.set_xlabel("frequency [Hz]")
        for a in (mag, ph):
            a.grid(True, which="both", alpha=0.3)
        mag.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_friction(path: Path, results: dict[str, AxisIdentification]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(6.5 * len(results), 4.5), squeeze=False)
    for col, (name, r) in enumerate(results.items()):
        fr = r.friction
        ax = axes[0, col]
        v = fr.points.velocity_m_s
        vmax = float(np.max(np.abs(v)))
        vmin = float(np.min(np.abs(v)))
        dense = np.concatenate([-np.geomspace(vmax, vmin / 3, 300), np.geomspace(vmin / 3, vmax, 300)])
        ax.errorbar(v * 1e3, fr.points.force_N, yerr=fr.points.force_std_N, fmt="o", ms=4, label="jogs (measured)")
        ax.plot(dense * 1e3, fr.force_N(dense), "-", lw=1, label="fitted")
        ax.set_xscale("symlog", linthresh=vmin * 1e3)
        text = f"Coulomb {fr.coulomb.value:.3g} N"
        if fr.static is not None:
            text += f", static {fr.static.value:.3g} N, Stribeck {fr.stribeck_velocity.value * 1e3:.3g} mm/s"
        text += f", viscous {fr.viscous.value:.4g} N s/m"
        ax.set_title(f"axis {name}: {text}", fontsize=8)
        ax.set_xlabel("velocity [mm/s] (symmetric log scale)")
        ax.set_ylabel("force at the table [N]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_timeseries(path: Path, records: dict[str, AxisRecord]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(records), figsize=(6.5 * len(records), 6), squeeze=False, sharex="col")
    colours = {"rest": "0.85", "jog": "C2", "frf": "C4", "reversal": "w"}
    for col, (name, rec) in enumerate(records.items()):
        t = rec.data["time"]
        pos, ax_u = axes[0, col], axes[1, col]
        pos.plot(t, rec.data[f"{name}_ref"] * 1e3, "-", lw=0.8, color="0.5", label="reference")
        pos.plot(t, rec.column("position") * 1e3, "-", lw=0.8, color="C0", label="table position")
        ax_u.plot(t, rec.column("u"), "-", lw=0.5, color="C3", label="command")
        for w in rec.profile.windows:
            for a in (pos, ax_u):
                a.axvspan(w.start_s, w.end_s, color=colours[w.kind], alpha=0.2, lw=0)
        pos.set_title(f"axis {name}: rest (grey), jog windows (green), multisine periods (purple)", fontsize=9)
        pos.set_ylabel("position [mm]")
        ax_u.set_ylabel("command [V]")
        ax_u.set_xlabel("time [s]")
        pos.legend(fontsize=7)
        for a in (pos, ax_u):
            a.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)

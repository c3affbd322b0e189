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
from cosim.errors import ConfigError
from cosim.identification import gates
from cosim.identification.estimators import AxisIdentification, Estimate
from cosim.identification.experiments import AxisRecord


def _est(e: Estimate | None) -> dict[str, Any] | None:
    return None if e is None else e.to_dict()


#: Estimate name (gates.estimates) -> AxisMechanics field, for what [mechanics] holds.
MECHANICS_FIELDS = {"coulomb_friction": "coulomb_friction", "static_friction": "static_friction",
                    "stribeck_velocity": "stribeck_velocity", "presliding_travel": "presliding_travel",
                    "moving_mass": "moving_mass", "screw_stiffness": "screw_stiffness",
                    "screw_damping": "screw_damping", "resonance_frequency": "resonance_frequency",
                    "resonance_damping": "resonance_damping", "ground_stiffness": "ground_stiffness",
                    "dead_time": "dead_time", "backlash": "backlash"}


def axis_mechanics(result: AxisIdentification) -> AxisMechanics:
    """What the experiments measured of the axis's mechanics (forces at the table, SI): the estimates that pass
    their gates, 0 for those below detection, unknown for the rest."""
    verdicts = gates.axis_verdicts(result)
    values: dict[str, float | None] = {"viscous_friction": 0.0}  # all viscous friction measured is in the nominal B
    for name, estimate in gates.estimates(result).items():
        field = MECHANICS_FIELDS.get(name)
        verdict = verdicts.get(name)
        if field is None or estimate is None or verdict is None:
            continue
        if verdict.measured:
            values[field] = float(estimate.value)
        elif verdict.status == gates.BELOW_DETECTION:
            values[field] = 0.0
    if values.get("coulomb_friction") == 0.0:  # nothing to build a Stribeck curve on
        values.pop("static_friction", None)
        values.pop("stribeck_velocity", None)
    return AxisMechanics(**values)


def nominal_axis(result: AxisIdentification, prior: NominalAxis) -> NominalAxis:
    """J and B measured where they pass their gates (B below detection: 0), else the prior's; K, lead and u_max
    given."""
    verdicts = gates.axis_verdicts(result)
    J = float(result.dynamics.J.value) if verdicts["J"].measured else prior.J
    b = verdicts["B"]
    B = float(result.B.value) if b.measured else (0.0 if b.status == gates.BELOW_DETECTION else prior.B)
    return NominalAxis(J=J, B=B, K=prior.K, lead_m_per_rad=prior.lead_m_per_rad, u_max=prior.u_max)


def identified_plant(results: dict[str, AxisIdentification], prior: NominalPlant) -> NominalPlant:
    """The nominal model (J and B measured, K, lead and u_max given) with the measured mechanics."""
    axes = {}
    mechanics = {}
    for name in ("x", "y"):
        base = getattr(prior, name)
        if name in results:
            axes[name] = nominal_axis(results[name], base)
            mechanics[name] = axis_mechanics(results[name])
        else:
            axes[name] = base
            mechanics[name] = AxisMechanics()
    return NominalPlant(x=axes["x"], y=axes["y"], mechanics=PlantMechanics(**mechanics))


def identification_warnings(results: dict[str, AxisIdentification]) -> list[str]:
    """Every warning of every axis (an estimate not resolved, a drift at rest), one sentence each."""
    return [w for name, r in results.items() for w in gates.axis_warnings(name, r, gates.axis_verdicts(r))]


def identification_status(results: dict[str, AxisIdentification]) -> str:
    """``"complete"``, or ``"incomplete"`` when the nominal model (J or B) of an axis is not resolved and the
    prior's value stands in ``[nominal]``."""
    for r in results.values():
        verdicts = gates.axis_verdicts(r)
        if any(verdicts[name].status == gates.NOT_RESOLVED for name in ("J", "B")):
            return "incomplete"
    return "complete"


def axis_json(result: AxisIdentification, record: AxisRecord) -> dict[str, Any]:
    fr, dyn = result.friction, result.dynamics
    lead = result.lead_m_per_rad
    verdicts = gates.axis_verdicts(result)

    def sensor(s):
        if s is None:
            return None
        return {"resolution": _est(s.resolution), "noise_at_rest": _est(s.noise_at_rest),
                "drift_at_rest": _est(s.drift_at_rest), "finest_step": s.finest_step}

    def gated(name: str, e: Estimate | None) -> dict[str, Any] | None:
        if e is None:
            return None
        return {**e.to_dict(), **(verdicts[name].to_dict() if name in verdicts else {})}

    return {
        "J": gated("J", dyn.J), "B": gated("B", result.B),
        "K_given": result.K, "lead_m_per_rad_given": lead,
        "coulomb_friction": gated("coulomb_friction", fr.coulomb),
        "static_friction": gated("static_friction", fr.static),
        "stribeck_velocity": gated("stribeck_velocity", fr.stribeck_velocity),
        "presliding_travel": gated("presliding_travel", result.presliding),
        "viscous_friction_at_table": _est(fr.viscous),
        "friction_offset": _est(fr.offset), "friction_fit_rms_N": fr.rms_residual_N,
        "friction_points": {"velocity_m_s": fr.points.velocity_m_s.tolist(), "force_N": fr.points.force_N.tolist(),
                            "force_std_N": fr.points.force_std_N.tolist()},
        "resonance_frequency": gated("resonance_frequency", dyn.resonance_frequency),
        "resonance_damping": gated("resonance_damping", dyn.resonance_damping),
        "moving_mass": gated("moving_mass", dyn.moving_mass),
        "screw_stiffness": gated("screw_stiffness", dyn.screw_stiffness),
        "screw_damping": gated("screw_damping", dyn.screw_damping),
        "ground_stiffness": gated("ground_stiffness", dyn.ground_stiffness),
        "dead_time": gated("dead_time", dyn.dead_time),
        "backlash": gated("backlash", result.backlash),
        "damping_while_sliding": _est(dyn.B_dynamic),
        "model_structure": {"chosen": dyn.structure, "reason": dyn.structure_reason, "criterion": "BIC",
                            "candidates": dyn.candidates},
        "frequency_response_fit": {"band_Hz": list(dyn.fitted_band_Hz), "rms_weighted_log_residual":
                                   dyn.rms_log_residual, "residual_limit": gates.MAX_FIT_RESIDUAL,
                                   "lines": len(result.frf.frequency_Hz),
                                   "motor_encoder": result.frf.motor is not None},
        "table_encoder": sensor(result.table_sensor), "motor_encoder": sensor(result.motor_sensor),
        "warnings": gates.axis_warnings(result.axis, result, verdicts),
        "experiment": {"simulated_s": record.simulated_s, "wall_s": record.wall_time_s,
                       "frf_speed_m_s": record.frf_speed_m_s, "jog_accel_m_s2": record.profile.accel_m_s2,
                       "jog_speeds_m_s": sorted({abs(w.speed_m_s) for w in record.profile.windows if w.kind == "jog"}),
                       "multisine": {"period_s": record.multisine.period_s,
                                     "band_Hz": [float(record.multisine.frequencies_Hz[0]),
                                                 float(record.multisine.frequencies_Hz[-1])],
                                     "line_amplitude_V": record.multisine.amplitude_V,
                                     "rms_V": record.multisine.amplitude_V * math.sqrt(
                                         len(record.multisine.harmonics) / 2.0),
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
    """The estimates behind the ``[mechanics]`` table by key (``coulomb_friction_x_N``, ...), with their
    uncertainties (``None``: not estimated)."""
    estimates: dict[str, Estimate | None] = {}
    for name, r in results.items():
        for field, e in gates.estimates(r).items():
            if field in MECHANICS_FIELDS:
                estimates[table_key(MECHANICS_FIELDS[field], name)] = e
    return estimates


def toml_text(plant: NominalPlant, kind: str, results: dict[str, AxisIdentification], header: list[str]) -> str:
    """``identified.toml``: ``[nominal]`` and ``[mechanics]`` with each measured value's uncertainty as a comment,
    and a comment for each estimate not resolved (with the reason) or below detection (with the limit)."""
    lines = [f"# {h}" for h in header] + ["", "[nominal]", f'kind = "{kind}"']

    def entry(key: str, value: float, note: str = "") -> str:
        return f"{key} = {_number(value)}" + (f"   # {note}" if note else "")

    def note(e: Estimate | None, verdict: gates.Verdict | None) -> str:
        if e is None:
            return ""
        if verdict is None or verdict.measured:
            return f"+- {e.std:.2g} (1 sigma, measured)"
        if verdict.status == gates.BELOW_DETECTION:
            return f"below detection (limit {verdict.detection_limit:.2g})"
        return f"not resolved, prior kept: {verdict.reason}"

    for name in ("x", "y"):
        axis = getattr(plant, name)
        r = results.get(name)
        v = gates.axis_verdicts(r) if r else {}
        j_note = note(r.dynamics.J, v["J"]) if r else "not measured: prior"
        b_note = note(r.B, v["B"]) if r else "not measured: prior"
        if kind == "rotary":
            lines.append(entry(f"J_{name}", axis.J, j_note))
            lines.append(entry(f"B_{name}", axis.B, b_note))
            lines.append(entry(f"K_{name}", axis.K, "given"))
        else:
            lines.append(entry(f"mass_{name}", axis.J, j_note))
            lines.append(entry(f"damping_{name}", axis.B, b_note))
            lines.append(entry(f"force_constant_{name}", axis.K, "given"))
    if kind == "rotary":
        lines.append(entry("lead_m_per_rad", plant.x.lead_m_per_rad, "given"))
    lines.append(entry("u_max", plant.x.u_max, "given"))
    lines += ["", "[mechanics]   # forces at the table; a key left out was not measured (unknown)"]
    notes: dict[str, str] = {}
    left_out: list[str] = []
    for name, r in results.items():
        verdicts = gates.axis_verdicts(r)
        for field, e in gates.estimates(r).items():
            if field not in MECHANICS_FIELDS or e is None:
                continue
            key = table_key(MECHANICS_FIELDS[field], name)
            verdict = verdicts.get(field)
            if verdict is not None and verdict.status == gates.NOT_RESOLVED:
                left_out.append(f"# {key} left out: not resolved, {verdict.reason}")
            else:
                notes[key] = note(e, verdict)
    for key, value in plant.mechanics.to_table().items():
        text = notes.get(key, "")
        if key.startswith("viscous_friction"):
            text = "all viscous friction measured is in the nominal B"
        lines.append(entry(key, value, text))
    lines += left_out
    return "\n".join(lines) + "\n"


def summary_text(results: dict[str, AxisIdentification], simulated_s: float, wall_s: float, out: Path) -> str:
    """The console summary: each estimate with its uncertainty, or why it is not written, then the warnings."""

    def fmt(e: Estimate | None, verdict: gates.Verdict | None, scale: float = 1.0, unit: str = "",
            missing: str = "not resolved") -> str:
        if e is None:
            return missing
        text = f"{e.value * scale:.4g} +- {e.std * scale:.2g} {unit}".rstrip()
        if verdict is None or verdict.measured:
            return text
        if verdict.status == gates.BELOW_DETECTION:
            return f"0 (below detection, limit {verdict.detection_limit * scale:.2g} {unit})".replace(" )", ")")
        return f"not resolved ({text}: {verdict.reason})"

    lines = []
    for a, r in results.items():
        d, f = r.dynamics, r.friction
        v = gates.axis_verdicts(r)
        linear = r.kind == "linear"
        resonance = fmt(d.resonance_frequency, v.get("resonance_frequency"), 1, "Hz")
        if d.resonance_frequency is None:
            resonance += f" (none in the fitted band, {d.fitted_band_Hz[0]:g}-{d.fitted_band_Hz[1]:g} Hz)"
        elif d.resonance_damping is not None:
            resonance += f", damping {fmt(d.resonance_damping, v.get('resonance_damping'))}"
        drift = r.table_sensor.drift_at_rest
        unmeasured_backlash = ("not measured (no motor encoder)" if r.frf.motor is None else
                               "not measured (no screw stiffness)")
        lines += [f"axis {a}: {d.structure} ({d.structure_reason})",
                  f"  {'mass' if linear else 'J':19s} {fmt(d.J, v['J'], 1, d.J.unit)}",
                  f"  {'damping' if linear else 'B':19s} {fmt(r.B, v['B'], 1, r.B.unit)}",
                  f"  Coulomb friction    {fmt(f.coulomb, v['coulomb_friction'], 1, 'N')}",
                  f"  static friction     {fmt(f.static, v.get('static_friction'), 1, 'N')}",
                  f"  Stribeck velocity   {fmt(f.stribeck_velocity, v.get('stribeck_velocity'), 1e3, 'mm/s')}",
                  f"  pre-sliding travel  {fmt(r.presliding, v.get('presliding_travel'), 1e6, 'um')}",
                  f"  first resonance     {resonance}",
                  f"  moving mass         {fmt(d.moving_mass, v.get('moving_mass'), 1, 'kg')}",
                  f"  screw stiffness     {fmt(d.screw_stiffness, v.get('screw_stiffness'), 1e-6, 'N/um')}",
                  f"  backlash            {fmt(r.backlash, v.get('backlash'), 1e6, 'um', unmeasured_backlash)}",
                  f"  spring to ground    {fmt(d.ground_stiffness, v.get('ground_stiffness'), 1, 'N/m', 'none')}",
                  f"  dead time           {fmt(d.dead_time, v.get('dead_time'), 1e3, 'ms', 'none')}",
                  f"  table encoder       resolution {fmt(r.table_sensor.resolution, None, 1e6, 'um')}, noise at "
                  f"rest {r.table_sensor.noise_at_rest.value * 1e6:.3g} um"
                  + (f", drift at rest {drift.value * 1e6:.3g} +- {drift.std * 1e6:.2g} um/s" if drift else "")]
    lines += [f"warning: {w}" for w in identification_warnings(results)]
    lines.append(f"{simulated_s:.2f} s simulated, {wall_s:.2f} s in all -> {out}")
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
        title = (f"axis {name} ({r.dynamics.structure}): J = {r.dynamics.J.value:.4g} {r.dynamics.J.unit}, "
                 f"B = {r.B.value:.3g} {r.B.unit}")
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


def symlog_ticks(linthresh: float, largest: float) -> list[float]:
    """Ticks of a symmetric log axis: 0 and the decades from the first one at least twice ``linthresh`` (so that
    none crowds 0) up to ``largest``, both signs."""
    first = math.ceil(math.log10(2 * linthresh))
    last = math.floor(math.log10(largest)) if largest > 0 else first
    decades = [10.0 ** k for k in range(first, max(first, last) + 1)]
    return [-d for d in reversed(decades)] + [0.0] + decades


def plot_friction(path: Path, results: dict[str, AxisIdentification]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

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
        ticks = symlog_ticks(vmin * 1e3, vmax * 1e3)  # 0 and whole decades clear of it: no labels collide
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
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

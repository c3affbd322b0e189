"""The analysis of ``cosim analyze``: the report, its figures and its text table."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from cosim.control.nominal import NominalPlant
from cosim.errors import ConfigError
from cosim.results.progress import Progress

#: J and B scale factors of the plotted plant family.
PLANT_SCALES = (0.8, 1.0, 1.2, 1.5)
_NOMINAL_KEYS = {"J_x", "J_y", "B_x", "B_y", "K_x", "K_y", "lead_m_per_rad", "lead_mm_per_rev", "u_max"}
from cosim.analysis.figures import analysis_figures
from cosim.analysis.loops import discrete_loop
from cosim.analysis.robustness import compliance_stability, contiguous_range, inertia_stability_range
from cosim.analysis.tau import tau_study
from cosim.analysis.two_mass import TWO_MASS_KEYS, TwoMassAxis, screws_from_mechanics, screws_from_params

_NOMINAL_KEYS = {"J_x", "J_y", "B_x", "B_y", "K_x", "K_y", "lead_m_per_rad", "lead_mm_per_rev", "u_max"}


def _parse_params(items: list[str]) -> dict[str, Any]:
    params: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ConfigError(f"--param expects NAME=VALUE, got {item!r}")
        key, text = item.split("=", 1)
        key, text = key.strip(), text.strip()
        value: Any = text
        if text.lower() in ("true", "false"):
            value = text.lower() == "true"
        else:
            try:
                value = int(text)
            except ValueError:
                try:
                    value = float(text)
                except ValueError:
                    value = text
        params[key] = value
    return params


def run_analysis(controller_spec: str, sample_time_s: float, encoder_resolution_m: float, params: dict[str, Any],
                 out_dir: Path | None, noise_budget_fraction: float = 0.01,
                 inertia_range: tuple[float, float] = (0.5, 2.0), compliance: bool = True,
                 stiffness_range: tuple[float, float] = (0.5, 2.0), nominal: NominalPlant | None = None
                 ) -> dict[str, Any]:
    """Compute everything ``cosim analyze`` reports; write plots and tables to ``out_dir`` if given.

    ``nominal`` (e.g. from ``cosim identify``) replaces the canonical model under the nominal keys of ``params``;
    its mechanics then give the two-mass screws (moving mass, screw stiffness and damping of both axes), and
    without them the compliance evaluation is off.

    With ``compliance`` the loop is also evaluated on the two-mass plant (screws from ``params``
    keys ``table_mass_x``, ``screw_stiffness_x``, ``screw_damping_x`` and the same for y, else
    :data:`TWO_MASS_DEFAULTS`), and a suggested tau must keep it stable over ``stiffness_range``.
    """
    from cosim.controllers.loading import make_controller

    if not (sample_time_s > 0 and math.isfinite(sample_time_s)):
        raise ConfigError(f"--step must be a positive number of seconds, got {sample_time_s!r}")
    if not (encoder_resolution_m >= 0 and math.isfinite(encoder_resolution_m)):
        raise ConfigError(f"--encoder-resolution must be >= 0 m, got {encoder_resolution_m!r}")
    if not (0 < stiffness_range[0] <= 1.0 <= stiffness_range[1]):
        raise ConfigError(f"--stiffness-range must satisfy 0 < LOW <= 1 <= HIGH, got {stiffness_range}")
    overrides = {k: v for k, v in params.items() if k in _NOMINAL_KEYS}
    if nominal is None:
        nominal = NominalPlant.from_mapping(overrides)
        screws = screws_from_params(params) if compliance else None
    else:
        nominal = NominalPlant.from_mapping(overrides, base=nominal) if overrides else nominal
        screws = screws_from_mechanics(nominal, params) if compliance else None
    ctrl_params = {k: v for k, v in params.items() if k not in _NOMINAL_KEYS and k not in TWO_MASS_KEYS}
    controller = make_controller(controller_spec, sample_time_s, nominal, ctrl_params)
    taus = sample_time_s * np.geomspace(0.5, 40.0, 20) if hasattr(controller, "q_filter") else np.array([])
    with Progress(2 + len(taus) + (out_dir is not None), "analyze", unit="step") as bar:
        return _analysis(controller, controller_spec, nominal, ctrl_params, screws, taus, sample_time_s,
                         encoder_resolution_m, out_dir, noise_budget_fraction, inertia_range, stiffness_range, bar)


def _analysis(controller: Any, controller_spec: str, nominal: NominalPlant, ctrl_params: dict[str, Any],
              screws: dict[str, TwoMassAxis] | None, taus: np.ndarray, sample_time_s: float,
              encoder_resolution_m: float, out_dir: Path | None, noise_budget_fraction: float,
              inertia_range: tuple[float, float], stiffness_range: tuple[float, float], bar: Progress
              ) -> dict[str, Any]:
    """The body of :func:`run_analysis` with validated inputs; ``bar`` advances per axis, tau and plot set."""
    from cosim.controllers.loading import make_controller

    omega = np.geomspace(0.1, math.pi / sample_time_s, 600)
    ratios = np.geomspace(0.1, 10.0, 81)
    report: dict[str, Any] = {"controller": controller_spec, "parameters": controller.parameters(),
                              "sample_time_s": sample_time_s, "encoder_resolution_m": encoder_resolution_m,
                              "axes": {}}
    curves: dict[str, dict[str, list]] = {k: {"x": [], "y": []} for k in ("q", "st", "gup", "gdp")}
    for name, axis in (("x", nominal.x), ("y", nominal.y)):
        loop = discrete_loop(controller, name, axis)
        resp = loop.responses(omega)
        step, h2 = loop.noise_to_command()
        rs = inertia_stability_range(controller, name, axis, ratios)
        rs_across = inertia_stability_range(controller, name, axis, ratios, across_path=True)
        both = rs["stable"] & rs_across["stable"]
        sg = rs["small_gain"] & rs_across["small_gain"]
        report["axes"][name] = {
            "spectral_radius_nominal": loop.spectral_radius(),
            "stable_inertia_range": contiguous_range(ratios, both),
            "small_gain_inertia_range": contiguous_range(ratios, sg),
            "peak_S": float(np.max(np.abs(resp["S"]))), "peak_T": float(np.max(np.abs(resp["T"]))),
            "command_step_per_count_V": step * encoder_resolution_m,
            "command_noise_rms_V": h2 * encoder_resolution_m / math.sqrt(12.0),
        }
        if screws is not None:
            two_mass = discrete_loop(controller, name, axis, screw=screws[name])
            report["axes"][name].update({
                "observer_sensor": controller.axis_loop(name).observer_sensor if loop.den.size > 1 else None,
                "mode_Hz": screws[name].mode_frequency_Hz(axis),
                "spectral_radius_two_mass": max(
                    discrete_loop(controller, name, axis, across_path=a, screw=screws[name]).spectral_radius()
                    for a in (False, True)),
                "peak_S_two_mass": float(np.max(np.abs(two_mass.responses(omega)["S"]))),
            })
        if loop.den.size > 1:
            curves["q"][name] += [("|Q|", resp["Q"], "-"), ("|1-Q|", resp["1-Q"], "--")]
        for scale in PLANT_SCALES:
            scaled = discrete_loop(controller, name, axis.scaled(scale, scale)).responses(omega)
            tag = f"J,B x{scale:g}"
            curves["st"][name] += [(f"|S| {tag}", scaled["S"], "-"), (f"|T| {tag}", scaled["T"], "--")]
            curves["gup"][name].append((f"|G_up| {tag}", scaled["G_up"], "-"))
            curves["gdp"][name].append((f"|G_dp| {tag}", scaled["G_dp"], "-"))
        bar.advance(axis=name)
    if screws is not None:
        scales = np.geomspace(0.1, 10.0, 41)
        cs = compliance_stability(controller, nominal, screws, scales)
        half = compliance_stability(controller, nominal, screws, scales, damping_scale=0.5)
        for name in ("x", "y"):
            report["axes"][name]["stable_stiffness_range"] = contiguous_range(scales, cs[name]["spectral_radius"] < 1)
            report["axes"][name]["stable_stiffness_range_half_damping"] = contiguous_range(
                scales, half[name]["spectral_radius"] < 1)
    u_max = nominal.x.u_max
    if len(taus):
        tau_key = "tau_motor_s" if controller.axis_loop("x").observer_sensor == "motor" else "tau_s"
        candidates, best = tau_study(lambda tau: make_controller(controller_spec, sample_time_s, nominal,
                                                                 {**ctrl_params, tau_key: tau}),
                                     nominal, encoder_resolution_m, taus, noise_budget_fraction * u_max,
                                     inertia_range, screws, stiffness_range, progress=bar)
        report["tau_study"] = [dataclasses.asdict(c) for c in candidates]
        report["suggested_tau_s"] = best.tau_s if best else None
        report["tau_parameter"] = tau_key
    else:
        report["suggested_tau_s"] = None
    report["criteria"] = {"noise_budget_V": noise_budget_fraction * u_max, "inertia_range": list(inertia_range),
                          "stiffness_range": list(stiffness_range) if screws is not None else None}
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        for file_name, figure in analysis_figures(omega, curves, sample_time_s).items():
            figure.savefig(out_dir / file_name, dpi=100)
        bar.advance()
        (out_dir / "analysis.json").write_text(json.dumps(report, indent=2, default=_json_default))
        (out_dir / "analysis.txt").write_text(format_report(report))
    return report


def _json_default(value: Any) -> Any:
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def format_report(report: dict[str, Any]) -> str:
    """The short text table of ``cosim analyze``."""
    lines = [f"controller {report['controller']}, sample time {report['sample_time_s'] * 1e3:g} ms, "
             f"encoder {report['encoder_resolution_m'] * 1e6:g} um"]
    lines.append(f"{'axis':4s} {'pole radius':>11s} {'stable J/Jn':>14s} {'small-gain J/Jn':>16s} "
                 f"{'peak |S|':>8s} {'peak |T|':>8s} {'du/count V':>10s} {'u noise Vrms':>12s}")

    def rng(r):
        return "none" if r is None else f"{r[0]:.2f}-{r[1]:.2f}"

    for name, a in report["axes"].items():
        lines.append(f"{name:4s} {a['spectral_radius_nominal']:11.4f} {rng(a['stable_inertia_range']):>14s} "
                     f"{rng(a['small_gain_inertia_range']):>16s} {a['peak_S']:8.2f} {a['peak_T']:8.2f} "
                     f"{a['command_step_per_count_V']:10.4f} {a['command_noise_rms_V']:12.4f}")
    if any("mode_Hz" in a for a in report["axes"].values()):
        lines.append("")
        lines.append("two-mass plant (compliant screw, table scale non-collocated, motor encoder collocated)")
        lines.append(f"{'axis':4s} {'mode Hz':>7s} {'observer on':>11s} {'pole radius':>11s} {'peak |S|':>8s} "
                     f"{'stable k/k_id':>13s} {'at half damping':>15s}")
        for name, a in report["axes"].items():
            lines.append(f"{name:4s} {a['mode_Hz']:7.1f} {str(a['observer_sensor'] or '-'):>11s} "
                         f"{a['spectral_radius_two_mass']:11.4f} {a['peak_S_two_mass']:8.2f} "
                         f"{rng(a['stable_stiffness_range']):>13s} {rng(a['stable_stiffness_range_half_damping']):>15s}")
    if "tau_study" in report:
        crit = report["criteria"]
        stiff = crit.get("stiffness_range")
        lines.append("")
        lines.append(f"tau study of {report.get('tau_parameter', 'tau_s')} (worse axis; criteria: u noise <= "
                     f"{crit['noise_budget_V']:g} V rms, stable for J/Jn "
                     f"{crit['inertia_range'][0]:g}-{crit['inertia_range'][1]:g}"
                     + (f", and on the two-mass plant for k/k_id {stiff[0]:g}-{stiff[1]:g} at half damping)"
                        if stiff else ")"))
        lines.append(f"{'tau ms':>7s} {'Q -3dB Hz':>9s} {'du/count V':>10s} {'u noise Vrms':>12s} "
                     f"{'y noise um':>10s} {'stable J/Jn':>12s} {'stable k/k_id':>13s} ok")
        for c in report["tau_study"]:
            lines.append(f"{c['tau_s'] * 1e3:7.3f} {c['q_bandwidth_Hz']:9.1f} {c['command_step_per_count_V']:10.4f} "
                         f"{c['command_noise_rms_V']:12.4f} {c['position_noise_rms_m'] * 1e6:10.3f} "
                         f"{rng(c['stable_inertia_range']):>12s} "
                         f"{rng(c['stable_stiffness_range']) if stiff else '-':>13s} "
                         f"{'yes' if c['acceptable'] else 'no'}")
    tau = report.get("suggested_tau_s")
    lines.append("")
    lines.append(f"suggested {report.get('tau_parameter', 'tau_s')}: {tau * 1e3:.3g} ms" if tau else
                 "suggested tau: none (no observer, or no tau meets the criteria)")
    return "\n".join(lines) + "\n"

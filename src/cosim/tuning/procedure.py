"""``cosim tune`` from start to end: identify (unless given), design to the margins, prove in simulation, write."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cosim.errors import ConfigError, TuningError
from cosim.master.runner import RunConfig
from cosim.tuning import design, proof
from cosim.tuning.margins import CRITERIA

#: Designs best on the trajectory that the circular test decides between.
FINALISTS = 3
#: What ``cosim tune`` writes into its folder (besides ``identification/`` and ``proof/``).


@dataclasses.dataclass
class TuneReport:
    """What :func:`tune` found: the design (``None`` if none was written), its margins and figures, the text of
    ``tuned.toml`` and the content of ``tuned.json``."""

    preset: str
    parameters: dict[str, Any] | None
    data: dict[str, Any]
    toml: str | None
    out: Path | None
    identified: Path | None
    knowledge: design.PlantKnowledge | None = None


def _identify(base: RunConfig, folder: Path, plot: bool, progress: Callable[[str], None]) -> Path:
    """Run ``cosim identify`` on ``base``'s plant into ``folder``; the ``identified.toml`` written."""
    from cosim.identification.experiments import ExperimentSettings
    from cosim.identification.procedure import fmu_source, identify, plant_file_source

    progress(f"identifying the plant (experiments into {folder})")
    opener = (plant_file_source(base.plant, dict(base.params), dict(base.nominal)) if base.plant is not None
              else fmu_source(base.fmu, dict(base.params), dict(base.nominal)))
    with opener as source:
        report = identify(source, folder, ("x", "y"), ExperimentSettings(step_s=base.step_s), plot=plot)
    progress(f"identified in {report.wall_time_s:.1f} s")
    return folder / "identified.toml"


def knowledge_of(identified: Path, sample_time_s: float) -> tuple[design.PlantKnowledge, list[str]]:
    """The identified model of both axes and the measured responses beside ``identified`` (with notes on what is
    missing)."""
    from cosim.control.identified import load_identified
    from cosim.identification.responses import FRF_FILE, load_measured
    from cosim.tuning.model import axis_model

    nominal = load_identified(identified)
    notes = []
    frf = identified.parent / FRF_FILE
    measured: dict[str, Any] = {}
    if frf.is_file():
        measured = load_measured(frf)
    else:
        notes.append(f"no measured frequency response beside {identified} ({FRF_FILE}): the margins are checked on "
                     "the identified model only")
    models = {a: axis_model(getattr(nominal, a), getattr(nominal.mechanics, a), sample_time_s) for a in ("x", "y")}
    for a in ("x", "y"):
        if a not in measured and frf.is_file():
            notes.append(f"axis {a} has no measured frequency response: its margins are checked on the model only")
    motor = (all(measured.get(a) is not None and measured[a].motor is not None for a in ("x", "y")) if measured
             else all(getattr(nominal.mechanics, a).moving_mass is not None for a in ("x", "y")))
    return design.PlantKnowledge(nominal, models, {a: measured.get(a) for a in ("x", "y")}, motor,
                                 sample_time_s), notes


def encoder_noise_um(identified: Path) -> float:
    """The larger table-encoder noise at rest of the axes [um], from the ``identified.json`` beside ``identified``
    (0 without one)."""
    import json

    path = identified.parent / "identified.json"
    if not path.is_file():
        return 0.0
    try:
        axes = json.loads(path.read_text()).get("axes", {})
    except (OSError, ValueError):
        return 0.0
    values = [((a.get("table_encoder") or {}).get("noise_at_rest") or {}).get("value") for a in axes.values()]
    return max((float(v) * 1e6 for v in values if v is not None), default=0.0)


def _choices(preset: str, best: design.Candidate, knowledge: design.PlantKnowledge, simulated: int) -> list[dict]:
    """The design choices with their reasons."""
    p = best.params
    observer, feedforward = design.PRESETS[preset]
    out = [{"parameter": "bandwidth_rad_s", "value": p["bandwidth_rad_s"],
            "reason": f"from the highest of {len(design.BANDWIDTHS_RAD_S)} bandwidths (10-80 rad/s) whose loops meet "
                      "the margins on both axes with each observer, bisected up to them, then moved by the local "
                      f"search in simulation; of the {simulated} designs simulated, the best on the trajectory that "
                      "the proof found no worse than the defaults. One bandwidth for both axes, each axis's gain "
                      "from its own identified mass: X and Y get the same nominal servo lag"}]
    if observer:
        key = "tau_motor_s" if p["dob_sensor"] == "motor" else "tau_s"
        out += [{"parameter": key, "value": p[key],
                 "reason": "the observer's time constant on the sensor it runs on; faster ones cost the margins "
                           "(the resonance, the dead time) or did worse in simulation"},
                {"parameter": "dob_sensor", "value": p["dob_sensor"],
                 "reason": "the motor encoder: the plant has one" if p["dob_sensor"] == "motor"
                 else "the table scale: the plant has no motor encoder"},
                {"parameter": "q_order, q_rel_degree", "value": [p["q_order"], p["q_rel_degree"]],
                 "reason": f"the Q-filter shape of {design.Q_SHAPES} that gave the best simulated design meeting "
                           "the margins (a lower order has less phase lag at the crossover)"}]
    if preset != "p":
        out.append({"parameter": "ccc_gain_ratio", "value": p.get("ccc_gain_ratio", 1.0),
                    "reason": f"the best in simulation of {design.CCC_RATIOS} whose across-path loop (position plus "
                              "CCC gain) meets the margins"})
    if feedforward:
        dead = {a: round(m.delay_steps * knowledge.sample_time_s * 1e3, 3) for a, m in knowledge.models.items()}
        out.append({"parameter": "ff_advance_steps_x, ff_advance_steps_y",
                    "value": [p["ff_advance_steps_x"], p["ff_advance_steps_y"]],
                    "reason": f"each axis's identified dead time ({dead['x']:g} / {dead['y']:g} ms on x / y) in "
                              "samples, so that both axes lag the reference equally; refined by half and whole "
                              "samples in simulation"})
    if observer:
        out.append({"parameter": "dob_delay_steps_x, dob_delay_steps_y",
                    "value": [p.get("dob_delay_steps_x", 0), p.get("dob_delay_steps_y", 0)],
                    "reason": "each axis's identified dead time in samples, in the observer's nominal model "
                              "(Q Pn^-1 y - Q z^-d u): the observer then does not read the command's late arrival "
                              "as a disturbance"})
    if "blend_time_s" in p:
        out.append({"parameter": "blend_time_s", "value": p["blend_time_s"],
                    "reason": "the time constant of the table scale's blend into the motor-encoder observer, found "
                              "by the local search in simulation among the designs that meet the margins"})
    out.append({"parameter": "notch / low-pass", "value": None,
                "reason": "none: the presets have no notch or low-pass filter, so where a resonance limits the "
                          "margins the bandwidth and the observer stay below it"})
    return out


def tune(base: RunConfig, preset: str = "2dof", identified: Path | None = None, out: Path | None = None,
         progress: Callable[[str], None] = lambda text: None) -> TuneReport:
    """Tune ``preset`` for ``base``'s plant on ``base``'s trajectory and write ``out`` (``None``: nothing written).

    Raises
    ------
    ConfigError
        An unknown preset, or ``base`` with a controller file, ``--identified`` or ``--tuned`` of its own.
    TuningError
        No design met the margins, or the best one was worse than the preset's defaults in simulation
        (``tuned.json`` in ``out`` says why; no ``tuned.toml`` is written).
    """
    if preset not in design.PRESETS:
        raise ConfigError(f"--controller: cosim tune designs the presets {', '.join(design.PRESETS)}, not "
                          f"{preset!r}")
    started = time.perf_counter()
    kept_previous = False
    with contextlib.ExitStack() as stack:
        if out is None:
            work = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="cosim-tune-")))
        else:  # taken as every command takes its folder: locked, staged, replaced whole
            from cosim.results.folder import ResultFolder

            folder = stack.enter_context(ResultFolder(out, command="tune"))
            work = folder.staging
        if identified is None:
            identified = _identify(base, work / "identification", out is not None, progress)
            identified_written = None if out is None else Path(out) / "identification" / identified.name
        else:
            identified = Path(identified)
            identified_written = identified
        report = _design_and_prove(base, preset, identified, work, out is not None, progress)
        report.identified = identified_written
        if identified_written is not None:  # where it is once the folder is in place
            report.data["identified"] = str(identified_written)
        report.data["wall_time_s"] = time.perf_counter() - started
        if out is not None:
            _write(work, report)
            kept_previous = report.toml is None and (Path(out) / "tuned.toml").is_file()
            if not kept_previous:  # a run that designed nothing does not replace an earlier design
                folder.commit()
        report.out = None if out is None else Path(out)
    if report.toml is None:
        where = "" if out is None else (f" ({Path(out)} keeps the earlier design)" if kept_previous
                                        else f" (see {Path(out) / 'tuned.json'})")
        raise TuningError(f"cosim tune wrote no design for {preset}: {report.data['reason']}{where}")
    return report


def _design_and_prove(base: RunConfig, preset: str, identified: Path, work: Path, write: bool,
                      progress: Callable[[str], None]) -> TuneReport:
    from cosim.version import __version__

    knowledge, notes = knowledge_of(identified, base.controller_sample_time_s or base.step_s)
    noise_um = encoder_noise_um(identified)
    run_base = dataclasses.replace(base, identified=identified, tuned=None)
    observer, _ = design.PRESETS[preset]
    default_params = ({"dob_sensor": "motor" if knowledge.motor_encoder else "table"} if observer else {})
    progress(f"the {preset} defaults on the plant")
    default = proof.run_figures(run_base, preset, {})
    simulated = [0]

    def simulate(params):
        simulated[0] += 1
        return proof.run_figures(run_base, preset, params)

    best, candidates = design.search(preset, knowledge, simulate, progress)
    data: dict[str, Any] = {
        "cosim_version": __version__, "controller": preset, "identified": str(identified),
        "plant": str(base.plant if base.plant is not None else base.fmu), "trajectory": str(base.trajectory),
        "criteria": CRITERIA, "notes": notes,
        "identified_model": {a: {"structure": m.structure, "dead_time_s": m.delay_steps * knowledge.sample_time_s,
                                 "dead_time_identified_s": getattr(knowledge.nominal.mechanics, a).dead_time}
                             for a, m in knowledge.models.items()},
        "default": {"parameters": default_params,
                    "margins": design.check_margins(preset, default_params, knowledge),
                    "trajectory": default},
        "candidates": {"checked": len(candidates), "meeting_margins": sum(c.meets_margins for c in candidates),
                       "simulated": simulated[0]},
    }
    if best is None:
        closest = max(candidates, key=_slack_of)
        data.update(written=False, reason=(
            f"no design meets the margins (gain >= {CRITERIA['min_gain_margin_dB']:g} dB, phase >= "
            f"{CRITERIA['min_phase_margin_deg']:g} deg, modulus >= {CRITERIA['min_modulus_margin']:g}) and runs "
            f"healthy; the closest, {closest.params}, misses: "
            + "; ".join(s for m in closest.margins.values() for s in m["shortfalls"])))
        return TuneReport(preset, None, data, None, None, None)
    finalists = sorted((c for c in candidates if c.simulated is not None and math.isfinite(c.score)),
                       key=lambda c: c.score)[:FINALISTS]
    progress(f"best on the trajectory {best.score:.4g} um mean contour error (defaults: "
             f"{default.get('contour_error_mean_um')}); circular tests of the defaults and {len(finalists)} designs")
    circle_default = proof.circular_test_figures(run_base, preset, {}, work / "proof" / "default" if write else None)
    circles = [proof.circular_test_figures(run_base, preset, c.params, None) for c in finalists]
    best, circle_tuned = _proved_best(finalists, circles, default, circle_default, noise_um)
    if proof.worse_than_default(best.simulated, circle_tuned, default, circle_default, noise_um) is not None:
        progress("the best is worse than the defaults in simulation: a local search on both (trajectory and "
                 "circular test)")
        best, circle_tuned, proved = _search_on_the_proof(run_base, preset, best, circle_tuned, knowledge, default,
                                                          circle_default, simulated)
        candidates += proved
    if write:  # its polar plots
        circle_tuned = proof.circular_test_figures(run_base, preset, best.params, work / "proof" / "tuned")
    data.update(parameters=best.params, margins=best.margins, choices=_choices(preset, best, knowledge, simulated[0]),
                before={"trajectory": default, "circular_test": circle_default},
                after={"trajectory": best.simulated, "circular_test": circle_tuned})
    worse = proof.worse_than_default(best.simulated, circle_tuned, default, circle_default, noise_um)
    data["encoder_noise_um"] = noise_um
    if worse is not None:
        data.update(written=False, reason=f"the best design that meets the margins is worse than the {preset} "
                                          f"defaults in simulation: {worse}")
        return TuneReport(preset, None, data, None, None, None)
    header = [f"cosim tune {__version__}: {preset} designed for {data['plant']} at "
              f"{time.strftime('%Y-%m-%dT%H:%M:%S%z')}",
              "Use it with `cosim run --tuned FILE` (also circular-test, sweep, check: tuned = ...).",
              "The margins, the choices and the figures before and after are in tuned.json."]
    from cosim.tuning.report import tuned_toml

    text = tuned_toml(identified.read_text(), preset, best.params, header)
    data.update(written=True, reason="meets the margins on the model and the measured response, and beats the "
                                     "defaults in simulation")
    return TuneReport(preset, dict(best.params), data, text, None, None, knowledge)


def _proved_best(finalists: list[design.Candidate], circles: list[dict[str, Any]], default: dict[str, Any],
                 circle_default: dict[str, Any], noise_um: float) -> tuple[design.Candidate, dict[str, Any]]:
    """Of the finalists not worse than the defaults (trajectory and circular test), the best on the trajectory;
    if every one is worse, the least worse relative to the defaults."""
    pairs = list(zip(finalists, circles))
    proved = [(c, circle) for c, circle in pairs
              if proof.worse_than_default(c.simulated, circle, default, circle_default, noise_um) is None]
    if proved:
        return min(proved, key=lambda pair: pair[0].score)
    return min(pairs, key=lambda pair: proof.relative_to_default(pair[0].simulated, pair[1], default,
                                                                  circle_default))


#: Most designs the local search on the proof runs (each: the trajectory and a circular test).
PROOF_SEARCH_BUDGET = 12


def _search_on_the_proof(run_base: RunConfig, preset: str, start: design.Candidate, start_circle: dict[str, Any],
                         knowledge: design.PlantKnowledge, default: dict[str, Any], circle_default: dict[str, Any],
                         simulated: list[int]) -> tuple[design.Candidate, dict[str, Any], list[design.Candidate]]:
    """A local search (:func:`cosim.tuning.design.local_search`) from ``start`` whose objective is the proof's: the
    worse of the trajectory's and the circular test's mean contour error relative to the defaults'.

    Returns the best design, its circular test and every design tried."""
    circles = {id(start): start_circle}

    def run_trajectory(params):
        simulated[0] += 1
        return proof.run_figures(run_base, preset, params)

    def objective(c: design.Candidate) -> float:
        if id(c) not in circles:
            circles[id(c)] = proof.circular_test_figures(run_base, preset, c.params, None)
        return proof.relative_to_default(c.simulated, circles[id(c)], default, circle_default)

    best, tried = design.local_search(preset, start, knowledge, run_trajectory, PROOF_SEARCH_BUDGET, objective)
    return best, circles[id(best)], tried


def _slack_of(candidate: design.Candidate) -> float:
    from cosim.tuning.margins import slack

    values = [slack(m[src]) for m in candidate.margins.values() for src in ("model", "measured")
              if m.get(src) is not None]
    return min(values, default=-math.inf)


def _write(work: Path, report: TuneReport) -> None:
    from cosim.identification.report import write_text_atomic
    from cosim.results.files import write_json_atomic

    write_json_atomic(work / "tuned.json", report.data)
    if report.toml is None:
        return
    write_text_atomic(work / "tuned.toml", report.toml)
    knowledge = report.knowledge
    if knowledge is not None:
        from cosim.controllers.loading import make_controller
        from cosim.tuning.report import plot_loop_shapes

        default = make_controller(report.preset, knowledge.sample_time_s, knowledge.nominal,
                                  report.data["default"]["parameters"])
        tuned = make_controller(report.preset, knowledge.sample_time_s, knowledge.nominal, report.parameters)
        plot_loop_shapes(work / "loop_shapes.png", {"defaults": default, "tuned": tuned}, knowledge.models,
                         knowledge.measured)

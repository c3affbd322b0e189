"""``cosim identify`` on test axes whose true values are known: what it writes, against the truth.

Each case is LabAxis.fmu (tests/vendor_models/lab_axis.py, pythonfmu) behind a plant file
(tests/lab_plants.py), table encoder noise 0.1 um (seed 7) unless the case says otherwise; only the X axis is
identified. Per case it prints the exit code, the model structure chosen, and each estimate that is written
(value +- one standard deviation, and its distance from the truth in standard deviations) or why it is not.

    python benchmarks/bench_identify_lab.py [--cases spring,deadtime]

Cases: rigid (20 kg, 100 N s/m, no friction), spring (and 2e4 N/m to ground), heavy (400 kg, 50 N/V),
twomass (8 + 12 kg, 2e6 N/m screw, motor encoder), twomass-delay (the same with one step of dead
time, --loop-bandwidth 4), deadtime (one step), friction (15 N Coulomb), noisy (2 um
encoder noise), noisy-excited (the same with --excitation 0.05).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOISE = {"noise_std": 1e-7, "seed": 7}
#: case -> (LabAxis parameters of X, plant-file options, true values by estimate name, extra identify arguments)
CASES = {
    "rigid": ({"m1": 20.0, "c1": 100.0, **NOISE}, {}, {"J": 20.0, "B": 100.0, "coulomb_friction": 0.0},
                           []),
    "spring": ({"m1": 20.0, "c1": 100.0, "k_ground": 2e4, **NOISE}, {},
                         {"J": 20.0, "B": 100.0, "ground_stiffness": 2e4}, []),
    "heavy": ({"m1": 400.0, "c1": 500.0, **NOISE},
                       {"force_constant_N_V": 50.0, "prior_mass_kg": 400.0, "prior_damping_N_s_m": 500.0},
                       {"J": 400.0, "B": 500.0}, []),
    "twomass": ({"m1": 8.0, "m2": 12.0, "k12": 2e6, "c12": 200.0, "c1": 100.0, **NOISE},
                                {"motor_encoder": True},
                                {"J": 20.0, "moving_mass": 12.0, "screw_stiffness": 2e6, "screw_damping": 200.0,
                                 "backlash": 0.0}, []),
    "twomass-delay": ({"m1": 8.0, "m2": 12.0, "k12": 2e6, "c12": 200.0, "c1": 100.0, "delay_steps": 1, **NOISE},
                      {"motor_encoder": True},
                      {"J": 20.0, "moving_mass": 12.0, "screw_stiffness": 2e6, "dead_time": 1e-3},
                      ["--loop-bandwidth", "4"]),
    "deadtime": ({"m1": 20.0, "c1": 100.0, "delay_steps": 1, **NOISE}, {},
                              {"J": 20.0, "B": 100.0, "dead_time": 1e-3}, []),
    "friction": ({"m1": 20.0, "c1": 100.0, "F_c": 15.0, **NOISE}, {},
                              {"J": 20.0, "B": 100.0, "coulomb_friction": 15.0}, []),
    "noisy": ({"m1": 20.0, "c1": 100.0, "noise_std": 2e-6, "seed": 1}, {}, {"J": 20.0, "B": 100.0}, []),
    "noisy-excited": ({"m1": 20.0, "c1": 100.0, "noise_std": 2e-6, "seed": 1}, {},
                                      {"J": 20.0, "B": 100.0}, ["--excitation", "0.05"]),
}


def describe(name: str, estimate: dict | None, truth: float | None) -> str:
    if estimate is None:
        return f"{name}: none"
    if estimate["value"] is None:
        return f"{name}: {estimate.get('status')} ({estimate.get('reason')})"
    status = estimate.get("status", "measured")
    text = f"{name} = {estimate['value']:.6g} +- {estimate['std']:.2g} {estimate['unit']}"
    if truth is not None and estimate["std"]:
        text += f" ({(estimate['value'] - truth) / estimate['std']:+.1f} sigma from {truth:g})"
    if status != "measured":
        text += f" [{status}: {estimate.get('reason', '')}]"
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated case names")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(ROOT / "src"))
    sys.path.insert(0, str(ROOT / "tests"))
    from cosim.cli import main as cosim
    from lab_plants import lab_plant_file
    from vendor_models.build import build_model

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        build_model("lab_axis.py", folder)
        for index, name in enumerate(c.strip() for c in args.cases.split(",")):
            x_params, plant, truth, extra = CASES[name]
            path = lab_plant_file(folder, f"case{index}", x_params, **plant)
            out = folder / f"id{index}"
            stdout, stderr = io.StringIO(), io.StringIO()
            with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
                code = cosim(["identify", "--plant", str(path), "--axes", "x", "--out", str(out), "--no-plot",
                              *extra])
            print(f"== {name}: exit {code}")
            if code != 0:
                print("   " + stderr.getvalue().strip())
                continue
            data = json.loads((out / "identified.json").read_text())
            axis = data["axes"]["x"]
            print(f"   structure: {axis['model_structure']['chosen']}; status {data['status']}")
            for key in ("J", "B", "coulomb_friction", "ground_stiffness", "dead_time", "moving_mass",
                        "screw_stiffness", "screw_damping", "resonance_frequency", "backlash"):
                if axis.get(key) is not None or key in truth:
                    print("   " + describe(key, axis.get(key), truth.get(key)))
            for warning in data["warnings"]:
                print("   warning: " + warning)
    return 0


if __name__ == "__main__":
    sys.exit(main())

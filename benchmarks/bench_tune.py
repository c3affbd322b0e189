"""``cosim tune`` against the full grid of the same preset: the figures of docs/tune.md.

Each lab case is LabAxis.fmu (tests/vendor_models/lab_axis.py, pythonfmu) behind a plant file (tests/lab_plants.py),
table encoder noise 0.1 um (seed 7), X the axis under test and Y a plain 20 kg axis; ``bundled`` is the bundled
XY table. Per case: identify (timed), tune 2dof on the canonical circle (timed), then every point of the grid
bandwidth_rad_s 10-80 x tau 2-20 ms (tau_motor_s where the plant has a motor encoder) of 2dof on the same
identified model, and prints the identified dead time, the design, its margins, the contour error before
(the preset's defaults) and after, and the grid's best point: of every run that completed healthy, and of those
with no health warning (the tuned run must have none).

    python benchmarks/bench_tune.py [--cases light,screw,delay,bundled] [--out DIR]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import logging
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOISE = {"noise_std": 1e-7, "seed": 7}
#: case -> (LabAxis parameters of X, motor encoder)
CASES = {
    "light": ({"m1": 20.0, "c1": 6.3, "k_ground": 2e4}, False),
    "screw": ({"m1": 8.0, "m2": 12.0, "k12": 3e5, "c12": 100.0, "c1": 100.0}, True),
    "delay": ({"m1": 20.0, "c1": 100.0, "delay_steps": 1}, False),
    "bundled": (None, True),
}
BANDWIDTHS = (10.0, 15.0, 20.0, 30.0, 40.0, 60.0, 80.0)
TAUS = (0.002, 0.003, 0.005, 0.008, 0.012, 0.02)


def plant_of(name: str, folder: Path) -> dict:
    """The ``plant=``/``fmu=`` keyword of a case."""
    params, motor = CASES[name]
    if params is None:
        return {}
    sys.path.insert(0, str(ROOT / "tests"))
    from lab_plants import lab_plant_file
    from vendor_models.build import build_model

    if not (folder / "LabAxis.fmu").exists():
        build_model("lab_axis.py", folder)
    return {"plant": lab_plant_file(folder, name, {**NOISE, **params}, motor_encoder=motor)}


def grid(plant: dict, identified: Path, tau_key: str) -> list[dict]:
    import cosim

    rows = []
    for bandwidth in BANDWIDTHS:
        for tau in TAUS:
            r = cosim.simulate(**plant, controller="2dof", identified=identified, plot=False,
                               controller_params={"bandwidth_rad_s": bandwidth, tau_key: tau})
            health = r.summary.get("health") or {}
            rows.append({"bandwidth_rad_s": bandwidth, tau_key: tau, "status": r.status,
                         "healthy": r.ok and health.get("status") == "healthy",
                         "warnings": len(health.get("warnings") or []),
                         "mean_um": r.summary.get("contour_error_mean_um"),
                         "max_um": r.summary.get("contour_error_max_um")})
    return rows


def run_case(name: str, folder: Path) -> None:
    import cosim
    from cosim.api.tune import summary_text

    plant = plant_of(name, folder)
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        cosim.identify(**plant, out=folder / f"id_{name}", plot=False)
    identify_s = time.perf_counter() - t0
    identified = folder / f"id_{name}" / "identified.toml"
    t0 = time.perf_counter()
    try:
        cosim.tune(**plant, identified=identified, out=folder / f"tune_{name}")
    except cosim.errors.TuningError as exc:
        print(f"  refused: {exc}")
    tune_s = time.perf_counter() - t0
    data = json.loads((folder / f"tune_{name}" / "tuned.json").read_text())
    print(f"== {name}: identify {identify_s:.1f} s, tune {tune_s:.1f} s (wall)")
    print(summary_text(data), end="")
    motor = data.get("parameters", {}).get("dob_sensor") == "motor" or CASES[name][1]
    rows = grid(plant, identified, "tau_motor_s" if motor else "tau_s")
    healthy = sorted((r for r in rows if r["healthy"] and r["mean_um"] is not None), key=lambda r: r["mean_um"])
    quiet = [r for r in healthy if r["warnings"] == 0]
    for label, chosen in (("grid best (completed healthy)", healthy), ("grid best (no health warning)", quiet)):
        print(f"  {label}: " + (f"{chosen[0]}" if chosen else "none"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--out", type=Path, default=None, help="folder to keep (default: a temporary one)")
    args = parser.parse_args()
    logging.getLogger("cosim").setLevel(logging.ERROR)
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.out or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        for name in args.cases.split(","):
            run_case(name.strip(), folder)


if __name__ == "__main__":
    main()

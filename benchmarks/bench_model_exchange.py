"""Model Exchange against Co-Simulation: the per-step cost of the same model through cosim's FMU layer.

The bundled XY table and the harmonic oscillator (fmus/oscillator) are built with ``cosim build-fmu
--model-exchange`` (one binary exporting both interfaces) into a temporary folder. For each, the plant alone
(``FmuSlave``: write the inputs, step, read the outputs) is stepped with a command that changes every 20 steps
(each change restarts CVode), once through its CS interface (``fmi2DoStep``) and once through ME (CVode with
``--tolerance``), interleaved; medians of ``--repeat`` pairs, per step, and the ratio ME / CS. Also printed:
the largest difference of the positions of the two runs [m], relative to the largest position.

    python benchmarks/bench_model_exchange.py --steps 2000 --repeat 5
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CASES = {  # name: (model folder, inputs, outputs, parameters)
    "xytable linear": ("xytable", ("u_x", "u_y"), ("x", "y"), {"nonlinear": False, "encoder_resolution": 0.0}),
    "xytable nonlinear": ("xytable", ("u_x", "u_y"), ("x", "y"), {"encoder_resolution": 0.0}),
    "oscillator": ("oscillator", ("f",), ("x",), {}),
}


def run(fmu: Path, inputs, outputs, parameters, steps: int, interface: str, tolerance: float | None):
    """Seconds per step and the outputs of one open-loop run."""
    from cosim.fmi import FmuArchive, FmuSlave

    with FmuArchive(fmu, interface=interface, tolerance=tolerance) as archive:
        slave = FmuSlave(archive, inputs=list(inputs), outputs=list(outputs))
        slave.start(0.0, None, parameters)
        block = np.zeros((steps + 1, len(inputs) + len(outputs)))
        k = np.arange(steps)
        for column in range(len(inputs)):
            block[:steps, column] = np.sign(np.sin(2 * np.pi * k / 40 + column)) + 0.2
        slave.bind(block, 0, len(inputs))
        slave.read_outputs(0)
        start = time.perf_counter()
        for row in range(steps):
            slave.write_inputs(row)
            slave.do_step(row * 1e-3, 1e-3)
            slave.read_outputs(row + 1)
        elapsed = time.perf_counter() - start
        slave.close()
    return elapsed / steps, block[:, len(inputs):]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--tolerance", type=float, default=None, help="ME relative tolerance (default 1e-6)")
    args = parser.parse_args()
    from cosim.fmi.build import build_fmu

    with tempfile.TemporaryDirectory() as tmp:
        built = {name: build_fmu(ROOT / "fmus" / name, Path(tmp) / f"{name}-me.fmu", model_exchange=True)
                 for name in ("xytable", "oscillator")}
        print(f"{'case':<20} {'CS us/step':>11} {'ME us/step':>11} {'ME/CS':>7} {'max |ME-CS| / max |CS|':>24}")
        for case, (model, inputs, outputs, parameters) in CASES.items():
            cs_times, me_times = [], []
            for _ in range(args.repeat):
                cs_s, cs_out = run(built[model], inputs, outputs, parameters, args.steps, "cs", None)
                me_s, me_out = run(built[model], inputs, outputs, parameters, args.steps, "me", args.tolerance)
                cs_times.append(cs_s)
                me_times.append(me_s)
            cs_us, me_us = statistics.median(cs_times) * 1e6, statistics.median(me_times) * 1e6
            difference = np.max(np.abs(me_out - cs_out)) / np.max(np.abs(cs_out))
            print(f"{case:<20} {cs_us:>11.1f} {me_us:>11.1f} {me_us / cs_us:>7.0f} {difference:>24.2e}")


if __name__ == "__main__":
    main()

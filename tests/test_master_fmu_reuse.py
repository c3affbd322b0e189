"""A reusable FMU instance (fmi2Reset between runs) gives the same runs as fresh instances."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.controllers.loading import make_controller
from cosim.fmi import FmuArchive, FmuSlave
from cosim.master.algorithm import Master
from cosim.control.nominal import NominalPlant
from cosim.master.scenarios import get_scenario
from cosim.trajectories import canonical_circle
from fakes import Keep

FMU = Path(__file__).resolve().parents[1] / "fmus" / "xytable.fmu"


def run_once(plant, params):
    keep = Keep()
    ctrl = make_controller("ccc_dob", 1e-3, NominalPlant.canonical())
    Master(plant, 1e-3, 0.4, controller=ctrl, trajectory=canonical_circle(), observers=[keep],
           manipulators=get_scenario("dc_disturbance").manipulators()).run(params)
    return keep.rows


def test_reset_reuse_matches_fresh_instances():
    inputs = ["d_x", "d_y", "u_x", "u_y"]
    first = {"x0": 0.02, "y0": 0.0, "nonlinear": False}
    second = {"x0": 0.02, "y0": 0.0, "nonlinear": False, "J_x": 1.2 * 4.36e-4}
    with FmuArchive(FMU) as archive:
        fresh_a = run_once(FmuSlave(archive, inputs), first)
        fresh_b = run_once(FmuSlave(archive, inputs), second)
        reused = FmuSlave(archive, inputs, reusable=True)
        try:
            again_a = run_once(reused, first)
            again_b = run_once(reused, second)
            again_a2 = run_once(reused, first)
        finally:
            reused.release()
    np.testing.assert_array_equal(again_a, fresh_a)
    np.testing.assert_array_equal(again_b, fresh_b)
    np.testing.assert_array_equal(again_a2, fresh_a)
    assert not np.array_equal(fresh_a, fresh_b)  # the parameter change mattered

"""The compiled loop on plants that lack signals the layout names: the record against a loop written out here.

``Master._compiled_loop`` tells the C loop where the measured position and the motor angles are, with -1 for a
signal the plant does not have. An open loop needs neither, so a plant without ``x`` or ``y`` steps compiled;
a closed loop on a plant with one motor angle only has no motor encoder (the controller sees NaN), as in the
Python loop. Each record is compared with the bundled FMU stepped by hand (read every row, then write and step
all but the last) or with the Python loop, value for value.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cosim import native
from cosim.control.nominal import NominalPlant
from cosim.controllers.loading import make_controller
from cosim.fmi import FmuArchive, FmuSlave
from cosim.master.algorithm import Master
from cosim.trajectories import from_spec
from fakes import Keep

FMU = Path(__file__).resolve().parents[1] / "fmus" / "xytable.fmu"
INPUTS = ["d_x", "d_y", "u_x", "u_y"]
H_S, STEPS = 1e-3, 40
COMMAND = {"u_x": 0.8, "u_y": -0.5}

pytestmark = pytest.mark.skipif(native.library() is None, reason="no C compiler for the native helpers")


def by_hand(outputs: list[str]) -> np.ndarray:
    """The open loop stepped here: time, the held inputs, the outputs read at every row."""
    with FmuArchive(FMU) as archive:
        slave = FmuSlave(archive, inputs=INPUTS, outputs=outputs)
        slave.start(0.0, STEPS * H_S, {})
        block = np.zeros((STEPS + 1, 1 + len(INPUTS) + len(outputs)))
        block[:, 0] = np.arange(STEPS + 1) * H_S
        for k, name in enumerate(INPUTS):
            block[:, 1 + k] = COMMAND.get(name, 0.0)
        slave.bind(block, 1, 1 + len(INPUTS))
        for n in range(STEPS + 1):
            slave.read_outputs(n)
            if n < STEPS:
                slave.write_inputs(n)
                slave.do_step(n * H_S, H_S)
        slave.close()
    return block


@pytest.mark.parametrize("outputs", [["theta_x", "theta_y"], ["x", "omega_y"], ["omega_x", "y"]],
                         ids=["no position", "no y", "no x"])
def test_an_open_loop_without_the_measured_position_steps_compiled_as_by_hand(outputs):
    keep = Keep()
    with FmuArchive(FMU) as archive:
        master = Master(FmuSlave(archive, inputs=INPUTS, outputs=outputs), H_S, STEPS * H_S, observers=[keep],
                        initial_inputs=COMMAND)
        outcome = master.run({})
    assert outcome.error is None and master.loop == "compiled"
    assert keep.columns == ["time", *INPUTS, *outputs]
    expected = by_hand(outputs)
    assert np.ptp(expected[:, -2:], axis=0).min() > 0  # the outputs moved
    np.testing.assert_array_equal(keep.rows, expected)


def closed_loop(outputs: list[str], controller: str, params: dict) -> tuple[str, np.ndarray, list[str]]:
    keep = Keep()
    with FmuArchive(FMU) as archive:
        slave = FmuSlave(archive, inputs=INPUTS, outputs=outputs)
        law = make_controller(controller, H_S, NominalPlant.from_mapping({}), params)
        master = Master(slave, H_S, STEPS * H_S, controller=law, trajectory=from_spec("circle"), observers=[keep])
        outcome = master.run({})
    assert outcome.error is None
    return master.loop, keep.rows, keep.columns


@pytest.mark.parametrize("controller, params", [("p", {}), ("ccc_dob", {"dob_sensor": "auto"})])
def test_one_motor_angle_is_no_motor_encoder_in_the_compiled_loop_either(monkeypatch, controller, params):
    outputs = ["x", "y", "theta_x"]
    loop, fast, columns = closed_loop(outputs, controller, params)
    monkeypatch.setenv("COSIM_NATIVE", "0")
    python_loop, slow, _ = closed_loop(outputs, controller, params)
    assert (loop, python_loop) == ("compiled", "python")
    assert np.abs(fast[:, columns.index("u_x")]).max() > 0  # the controller acted
    np.testing.assert_array_equal(fast, slow)

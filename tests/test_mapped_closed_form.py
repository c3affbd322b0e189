"""MappedPlant's per-step arithmetic against a hand computation, on FMU stand-ins whose outputs are known formulas.

The stand-ins (``Formula``) take the place of FmuSlave through ``slave_factory``: each computes its outputs at the
end of a step from the inputs it received and the step's end time, and records what it received. The test then
repeats the plant's scheme by hand: every signal and connection ``gain * value + offset`` (the unit's offset
included), summed inputs, and the Gauss-Seidel order (an earlier instance's output at t + h, a later one's at t).
These are the methods ``fast_loop.c`` transcribes (``mapped.TRANSCRIBED``): a wrong change to them fails here by
its numbers, not only by the fingerprint.
"""

from __future__ import annotations

import numpy as np
import pytest

from cosim.errors import VariableError
from cosim.plants.mapped import MappedPlant, RenamedSlave
from cosim.plants.plantfile.description import Connection, FmuUnit, Route
from cosim.plants.units import Affine


class Archive:
    """What MappedPlant reads of an FMU archive: its variables (for bare parameter names) and the formulas."""

    def __init__(self, variables, law, initial):
        self.variables = dict.fromkeys(variables)
        self.law = law          # (t_end_s, {input: value}) -> {output: value}
        self.initial = initial  # {output: value} before the first step


class Formula:
    """An FMU stand-in: outputs = ``archive.law(t + h, inputs)`` after each step."""

    def __init__(self, archive, inputs, outputs, instance_name):
        self.archive, self.name = archive, instance_name
        self.input_names, self.output_names = tuple(inputs), tuple(outputs)
        self.received: list[tuple[float, dict]] = []
        self.reads = 0
        self.started = self.closed = None
        self.changed = []

    def start(self, t0_s, stop_s, values):
        self.started = (t0_s, stop_s, dict(values))
        self.outputs = dict(self.archive.initial)
        self.sent = dict.fromkeys(self.input_names, 0.0)

    def bind(self, local, input_column, output_column):
        self.local, self.n_in = local, output_column
        assert input_column == 0 and output_column == len(self.input_names)

    def write_inputs(self, row):
        self.sent = {name: float(self.local[row, k]) for k, name in enumerate(self.input_names)}

    def do_step(self, t_s, h_s):
        self.received.append((t_s, dict(self.sent)))
        self.outputs = self.archive.law(t_s + h_s, self.sent)

    def read_outputs(self, row):
        self.reads += 1
        for k, name in enumerate(self.output_names):
            self.local[row, self.n_in + k] = self.outputs[name]

    def set_value(self, name, value):
        self.changed.append((name, value))

    def close(self):
        self.closed = True

    def describe(self):
        return {"instance": self.name}


A = Archive(["a_in", "w", "y_out", "q_out", "p_a", "shared", "body.mass", "b"],
            lambda t, i: {"y_out": i["a_in"] + i["w"] + t, "q_out": 2.0 * i["a_in"]}, {"y_out": 0.7, "q_out": 1.25})
B = Archive(["u", "z_out", "shared"], lambda t, i: {"z_out": 2.0 * i["u"] + t * t}, {"z_out": -0.2})

U_X = Affine(2.0, 0.5)          # SI -> raw of A.a_in, with a unit offset
D_X = Affine(4.0, -0.5)         # first signal on B.u, which a connection also feeds
D_Y = Affine(-1.0, 0.125)       # second signal on B.u
U_Y = Affine(1e-3, 273.15)      # A.w is fed by u_y and by B.z_out (later in the order: one step late)
X = Affine(1e-3, 0.1)           # raw A.y_out -> SI x
Y = Affine(-2.0, 0.3)           # raw B.z_out -> SI y
A_TO_B = Affine(0.5, 1.0)       # A.y_out -> B.u, A steps first: at t + h
B_TO_A = Affine(3.0, 0.25)      # B.z_out -> A.w, B steps later: at t
Q_TO_B = Affine(-0.25, 0.5)     # A.q_out -> B.u as well: two connections summed into one input


def two_instances(order=("a", "b")):
    units = {"a": FmuUnit("a", A, {"p_a": 1.5}), "b": FmuUnit("b", B, {})}
    inputs = {"d_x": Route("d_x", "b", "u", D_X), "d_y": Route("d_y", "b", "u", D_Y),
              "u_x": Route("u_x", "a", "a_in", U_X), "u_y": Route("u_y", "a", "w", U_Y)}
    outputs = {"y": Route("y", "b", "z_out", Y), "x": Route("x", "a", "y_out", X)}  # output_names set the order
    connections = [Connection("a", "y_out", "b", "u", A_TO_B), Connection("b", "z_out", "a", "w", B_TO_A),
                   Connection("a", "q_out", "b", "u", Q_TO_B)]
    return MappedPlant([units[k] for k in order], inputs, outputs, connections,
                       input_names=("d_x", "d_y", "u_x", "u_y"), output_names=("x", "y"), slave_factory=Formula)


def drive(plant, inputs, t0_s=0.25, h_s=0.01):
    """The master's order per row: read the outputs, write the inputs, step; returns the block."""
    rows = len(inputs)
    block = np.zeros((rows, 1 + len(plant.input_names) + len(plant.output_names)))
    block[:, 1:1 + len(plant.input_names)] = inputs
    plant.start(t0_s, t0_s + rows * h_s, {})
    plant.bind(block, 1, 1 + len(plant.input_names))
    for n in range(rows):
        plant.read_outputs(n)
        plant.write_inputs(n)
        plant.do_step(t0_s + n * h_s, h_s)
    return block


INPUTS = np.array([[0.3, -1.2, 0.8, 2.0], [-0.7, 0.4, 1.9, -3.0], [1.1, 2.2, -0.6, 0.5], [0.0, -0.9, 0.25, 7.0]])


def by_hand(inputs, t0_s=0.25, h_s=0.01, a_first=True):
    """Every raw value the instances receive and every SI output, from the plant file's scheme."""
    y, z, q = 0.7, -0.2, 1.25
    got_a, got_b, outputs = [], [], []
    for n, (d_x, d_y, u_x, u_y) in enumerate(inputs):
        outputs.append((X(y), Y(z)))
        t_end = t0_s + (n + 1) * h_s
        if a_first:
            a = {"a_in": U_X(u_x), "w": U_Y(u_y) + B_TO_A(z)}    # z at t: b has not stepped yet
            y_new, q_new = a["a_in"] + a["w"] + t_end, 2.0 * a["a_in"]
            b = {"u": D_X(d_x) + D_Y(d_y) + A_TO_B(y_new) + Q_TO_B(q_new)}  # a's outputs at t + h: it has stepped
            z = 2.0 * b["u"] + t_end * t_end
        else:
            b = {"u": D_X(d_x) + D_Y(d_y) + A_TO_B(y) + Q_TO_B(q)}  # a's outputs at t
            z_new = 2.0 * b["u"] + t_end * t_end
            a = {"a_in": U_X(u_x), "w": U_Y(u_y) + B_TO_A(z_new)}  # z at t + h
            z = z_new
            y_new, q_new = a["a_in"] + a["w"] + t_end, 2.0 * a["a_in"]
        y, q = y_new, q_new
        got_a.append(a)
        got_b.append(b)
    return got_a, got_b, outputs


@pytest.mark.parametrize("order", [("a", "b"), ("b", "a")])
def test_conversions_sums_and_the_stepping_order_by_hand(order):
    plant = two_instances(order)
    block = drive(plant, INPUTS)
    slaves = {s.name: s for s in plant.slaves}
    got_a, got_b, outputs = by_hand(INPUTS, a_first=order == ("a", "b"))
    for n in range(len(INPUTS)):
        t, sent_a = slaves["a"].received[n]
        assert t == pytest.approx(0.25 + n * 0.01, abs=1e-15)
        assert sent_a == pytest.approx(got_a[n], rel=1e-14)
        assert slaves["b"].received[n][1] == pytest.approx(got_b[n], rel=1e-14)
        assert tuple(block[n, 5:7]) == pytest.approx(outputs[n], rel=1e-14)
    # every instance is read at the start and once per step (a source right after its step, the others before
    # the next row), never twice
    assert slaves["a"].reads == slaves["b"].reads == len(INPUTS) + 1


def test_one_instance_summed_signals_carry_each_its_own_gain_and_offset():
    single = Archive(["load", "pos"], lambda t, i: {"pos": 10.0 * i["load"] - t}, {"pos": 5.0})
    unit = FmuUnit("table", single, {})
    first, second, out = Affine(0.49, 0.02), Affine(-1.5, 0.0), Affine(25.4e-3, -0.125)
    plant = MappedPlant([unit], {"d_x": Route("d_x", "table", "load", second), "u_x": Route("u_x", "table", "load", first)},
                        {"x": Route("x", "table", "pos", out)}, input_names=("d_x", "u_x"), output_names=("x",),
                        slave_factory=Formula)
    inputs = np.array([[0.1, 3.0], [-2.0, 0.5], [4.0, -6.0]])
    block = drive(plant, inputs, t0_s=0.0, h_s=0.5)
    pos = 5.0
    for n, (d, u) in enumerate(inputs):
        assert block[n, 3] == pytest.approx(out(pos), rel=1e-14)
        load = second(d) + first(u)
        assert plant.slaves[0].received[n][1]["load"] == pytest.approx(load, rel=1e-14)
        pos = 10.0 * load - (n + 1) * 0.5
    assert plant.slaves[0].reads == len(inputs)  # no connection: read once per row, never right after its step


def test_start_splits_parameters_between_instances_and_set_value_reaches_one():
    plant = two_instances()
    plant.start(0.5, 2.0, {"b.u": 3.0, "p_a": 9.0, "a.shared": 1.0, "b": 2.0, "body.mass": 4.0})
    a, b = plant.slaves
    # a bare name that is also an instance's, and a structured name whose head is none, are variables
    assert a.started == (0.5, 2.0, {"p_a": 9.0, "shared": 1.0, "b": 2.0, "body.mass": 4.0})
    assert b.started == (0.5, 2.0, {"u": 3.0})
    with pytest.raises(VariableError, match="FMUs that have it: a, b"):
        plant.start(0.0, 1.0, {"shared": 1.0})
    with pytest.raises(VariableError, match="FMUs that have it: none"):
        plant.set_value("nowhere", 1.0)
    plant.set_value("b.u", 4.0)
    plant.set_value("y_out", -1.0)
    assert b.changed == [("u", 4.0)] and a.changed == [("y_out", -1.0)]
    assert plant.describe()["instances"] == [{"instance": "a"}, {"instance": "b"}]
    plant.close()
    assert a.closed and b.closed


def test_without_names_the_mappings_order_the_columns():
    unit = FmuUnit("a", A, {})
    plant = MappedPlant([unit], {"u_x": Route("u_x", "a", "a_in", U_X), "u_y": Route("u_y", "a", "w", U_Y)},
                        {"y": Route("y", "a", "q_out", X), "x": Route("x", "a", "y_out", Y)}, slave_factory=Formula)
    assert plant.input_names == ("u_x", "u_y") and plant.output_names == ("y", "x")
    block = drive(plant, np.array([[1.0, 2.0], [0.0, 0.0]]))
    assert tuple(block[1, 3:]) == pytest.approx((X(2.0 * U_X(1.0)), Y(U_X(1.0) + U_Y(2.0) + 0.25 + 0.01)), rel=1e-14)


def test_the_record_block_must_be_contiguous_float64():
    plant = two_instances()
    plant.start(0.0, 1.0, {})
    with pytest.raises(ValueError, match="C-contiguous float64"):
        plant.bind(np.zeros((3, 7), dtype=np.float32), 1, 5)
    with pytest.raises(ValueError, match="C-contiguous float64"):
        plant.bind(np.zeros((7, 3)).T, 1, 5)


def test_a_renamed_slave_is_only_for_identity_routes():
    assert RenamedSlave.is_identity([Route("x", "f", "x", Affine(1.0, 0.0))])
    assert not RenamedSlave.is_identity([Route("x", "f", "x", Affine(1.0, 1e-3))])
    assert not RenamedSlave.is_identity([Route("x", "f", "x", Affine(0.999, 0.0))])


def test_a_renamed_slave_steps_the_fmu_under_the_controllers_names():
    """RenamedSlave on the bundled table: the controller's names in the FMU's column order, the instance's file
    parameters overridden by qualified or bare ones, and a constant command giving the linear axis' closed form."""
    from pathlib import Path

    from cosim.fmi import FmuArchive, FmuSlave

    fmu = Path(__file__).resolve().parents[1] / "fmus" / "xytable.fmu"
    if not fmu.is_file():
        pytest.skip("fmus/xytable.fmu not built")
    archive = FmuArchive(fmu)
    unit = FmuUnit("plant", archive, {"nonlinear": False, "x0": 0.5})
    same = Affine(1.0, 0.0)
    inputs = {"u_x": Route("u_x", "plant", "u_y", same), "u_y": Route("u_y", "plant", "u_x", same)}
    outputs = {"x": Route("x", "plant", "y", same), "y": Route("y", "plant", "x", same)}
    slave = RenamedSlave(unit, inputs, outputs, ("u_x", "u_y"), ("x", "y"), description={"plant_file": "p.toml"})
    seen = []
    original = FmuSlave.start

    def start(self, t0_s, stop_s, values):
        seen.append((t0_s, stop_s, dict(values)))
        original(self, t0_s, stop_s, values)
    assert slave.input_names == ("u_x", "u_y") and slave.output_names == ("x", "y")
    block = np.zeros((2, 4))
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(FmuSlave, "start", start)
        slave.start(0.0, 1.0, {"plant.y0": 0.25, "B_y": 0.0, "J_y": 1e-3})
    assert seen == [(0.0, 1.0, {"nonlinear": False, "x0": 0.5, "y0": 0.25, "B_y": 0.0, "J_y": 1e-3})]
    try:
        slave.bind(block, 0, 2)
        slave.read_outputs(0)
        assert tuple(block[0, 2:]) == pytest.approx((0.25, 0.5), abs=1e-12)  # x is the FMU's y, and y its x
        block[0, :2] = (2.0, 0.0)  # u_x drives the FMU's u_y: theta'' = K u / J with B = 0
        slave.set_value("plant.u_y", 2.0)
        slave.write_inputs(0)
        slave.do_step(0.0, 0.01)
        slave.read_outputs(1)
        lead = 0.01 / (2.0 * np.pi)
        assert block[1, 2] == pytest.approx(0.25 + 0.5 * 0.49 * 2.0 / 1e-3 * 0.01 ** 2 * lead, rel=1e-6)
        assert block[1, 3] == pytest.approx(0.5, abs=1e-12)
        description = slave.describe()
        assert description["plant_file"] == "p.toml" and description["instances"][0]["instance"] == "plant"
    finally:
        slave.close()

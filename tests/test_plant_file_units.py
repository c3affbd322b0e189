"""A plant file over an FMU with offset units, inches and the centi prefix, checked in closed form.

The bundled table's modelDescription is edited: its position outputs and start values are declared in an inch
counted from a home mark 3 mm from the origin (``in_home``: SI = 0.0254 raw + 0.003, an FMU ``offset``), one of them
as a ``relativeQuantity`` (the offset then does not apply), and some variables lose their unit so that the plant
file states it (``cV``, ``crad``, ``inch``, ``cm``). The conversions the loader derives are compared with those
numbers written out by hand, and a MappedPlant built from the file (on FMU stand-ins that return known raw values)
must deliver the SI values the hand computation gives: the offsets of signals and of a connection included.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import ConfigError
from cosim.plants.mapped import MappedPlant
from cosim.plants.plantfile import load_plant_file
from test_mapped_closed_form import Archive, Formula, drive
from vendor_models.build import edited_copy
from plant_files import NOMINAL_TOML

REPO = Path(__file__).resolve().parents[1]
FMU = REPO / "fmus" / "xytable.fmu"
pytestmark = pytest.mark.skipif(not FMU.is_file(), reason="fmus/xytable.fmu not built")

INCH_M = 0.0254
HOME_M = 0.003

IN_HOME = f'<Unit name="in_home"><BaseUnit m="1" factor="{INCH_M!r}" offset="{HOME_M!r}"/></Unit>'


def _declare(xml: str, variable: str, unit: str | None, relative: bool = False) -> str:
    """Give ``variable`` the unit ``unit`` (None: no unit), optionally as a relative quantity."""
    pattern = re.compile(r'(<ScalarVariable name="%s".*?<Real)([^/]*?)(/>)' % variable, re.S)
    match = pattern.search(xml)
    assert match, variable
    attributes = re.sub(r'\s(unit|relativeQuantity)="[^"]*"', "", match.group(2))
    if unit is not None:
        attributes = f' unit="{unit}"' + attributes
    if relative:
        attributes = ' relativeQuantity="true"' + attributes
    return xml[:match.start(2)] + attributes + xml[match.end(2):]


def edit(xml: str) -> str:
    xml = xml.replace("</UnitDefinitions>", IN_HOME + "</UnitDefinitions>")
    for variable in ("x", "x0"):
        xml = _declare(xml, variable, "in_home")
    xml = _declare(xml, "y", "in_home", relative=True)
    for variable in ("u_x", "d_x", "theta_x", "y0", "x_true"):
        xml = _declare(xml, variable, None)
    # a local variable with an exact start value: settable, though neither a parameter nor an input
    xml = xml.replace('name="omega_y" valueReference="9" causality="output"',
                      'name="omega_y" valueReference="9" causality="local" initial="exact"')
    return _start_omega_y(xml)


def _start_omega_y(xml: str) -> str:
    head, sep, tail = xml.partition('name="omega_y"')
    return head + sep + tail.replace('<Real unit="rad/s"/>', '<Real unit="rad/s" start="0.0"/>', 1)


PLANT = """
[plant]
name = "offsets, inches and centi"
order = ["a", "b"]
[fmu.a]
file = "{fmu}"
[fmu.b]
file = "{fmu}"
{nominal}[signals]
u_x = {{ fmu = "a", variable = "u_x", unit = "cV" }}
u_y = {{ fmu = "b", variable = "u_y", gain = 2.0 }}
d_x = {{ fmu = "b", variable = "d_x", unit = "N.cm" }}
x = {{ fmu = "a", variable = "x" }}
y = {{ fmu = "a", variable = "y" }}
theta_x = {{ fmu = "a", variable = "theta_x", unit = "crad" }}
theta_y = {{ fmu = "b", variable = "x_true", unit = "inch", gain = 2.0, gain_unit = "rad/m" }}
x0 = {{ fmu = "a", variable = "x0" }}
y0 = {{ fmu = "a", variable = "y0", unit = "cm" }}

[[connections]]
from = "a.x"
to = "b.d_x"
gain = 5.0
gain_unit = "N.m/m"
to_unit = "N.cm"
"""


@pytest.fixture(scope="module")
def plant_file(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("units")
    fmu = edited_copy(FMU, folder / "inch_table.fmu", edit)
    path = folder / "plant.toml"
    path.write_text(PLANT.format(fmu=fmu, nominal=NOMINAL_TOML))
    return path


def affine(route):
    return route.affine.gain, route.affine.offset


def test_the_conversions_of_offset_inch_and_centi_units(plant_file):
    with load_plant_file(plant_file) as plant:
        # outputs: raw -> SI
        assert affine(plant.outputs["x"]) == pytest.approx((INCH_M, HOME_M), rel=1e-15)
        assert affine(plant.outputs["y"]) == pytest.approx((INCH_M, 0.0), abs=0.0, rel=1e-15)  # relative: no offset
        assert affine(plant.outputs["theta_x"]) == pytest.approx((0.01, 0.0), rel=1e-15)
        assert affine(plant.outputs["theta_y"]) == pytest.approx((2.0 * INCH_M, 0.0), rel=1e-15)
        # inputs and start values: SI -> raw
        assert affine(plant.inputs["u_x"]) == pytest.approx((100.0, 0.0), rel=1e-15)
        assert affine(plant.inputs["u_y"]) == pytest.approx((2.0, 0.0), rel=1e-15)
        assert affine(plant.inputs["d_x"]) == pytest.approx((100.0, 0.0), rel=1e-15)  # N.m -> N.cm
        assert affine(plant.starts["x0"]) == pytest.approx((1.0 / INCH_M, -HOME_M / INCH_M), rel=1e-15)
        assert affine(plant.starts["y0"]) == pytest.approx((100.0, 0.0), rel=1e-15)
        # the connection a.x [in_home] -> b.d_x [N.cm]: 5 N.m per metre of the absolute position
        (connection,) = plant.connections
        assert (connection.affine.gain, connection.affine.offset) == pytest.approx(
            (5.0 * INCH_M * 100.0, 5.0 * HOME_M * 100.0), rel=1e-15)
        assert plant.input_sums == {"b.d_x": ["d_x", "a.x"]}
        # a start position of 20 mm is (20 - 3) mm / 25.4 mm in the FMU's inches
        values = plant.start_parameters((0.02, -0.01), {}, {})
        assert values["a.x0"] == pytest.approx((0.02 - HOME_M) / INCH_M, rel=1e-14)
        assert values["a.y0"] == pytest.approx(-1.0, rel=1e-14)


def test_a_mapped_plant_of_the_file_delivers_the_si_values_by_hand(plant_file):
    """The FMU stand-ins return fixed raw values; the block must hold their SI values, the FMUs the raw inputs."""
    raw = {"x": 1.5, "y": -0.75, "theta_x": 40.0, "x_true": 0.125}
    law = Archive(list(raw), lambda t, inputs: dict(raw), dict(raw))
    with load_plant_file(plant_file) as plant:
        mapped = MappedPlant(plant.fmus, plant.inputs, plant.outputs, plant.connections,
                             input_names=plant.input_names, output_names=plant.output_names,
                             slave_factory=lambda archive, **kw: Formula(law, **kw))
        assert mapped.input_names == ("d_x", "u_x", "u_y") and mapped.output_names == ("x", "y", "theta_x", "theta_y")
        d_x, u_x, u_y = 0.3, -2.5, 4.0
        block = drive(mapped, np.array([[d_x, u_x, u_y]] * 2))
    x, y, theta_x, theta_y = block[1, 4:8]
    assert x == pytest.approx(INCH_M * 1.5 + HOME_M, rel=1e-15)
    assert y == pytest.approx(INCH_M * -0.75, rel=1e-15)
    assert theta_x == pytest.approx(0.4, rel=1e-15)
    assert theta_y == pytest.approx(2.0 * INCH_M * 0.125, rel=1e-15)
    a, b = mapped.slaves
    sent_a, sent_b = a.received[0][1], b.received[0][1]
    assert sent_a == pytest.approx({"u_x": 100.0 * u_x}, rel=1e-15)
    # d_x in N.cm: the signal's torque plus 5 N.m/m times a's absolute position in metres (home offset included)
    assert sent_b["d_x"] == pytest.approx(100.0 * (d_x + 5.0 * (INCH_M * 1.5 + HOME_M)), rel=1e-14)
    assert sent_b["u_y"] == pytest.approx(2.0 * u_y, rel=1e-15)


def test_a_unit_that_contradicts_the_declared_one_names_both_factors(plant_file, tmp_path):
    text = plant_file.read_text().replace("[signals]", '[signals]\nd_y = { fmu = "b", variable = "d_y", unit = "N.cm" }')
    path = tmp_path / "contradicts.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"1 N\.m = 1 SI, 1 N\.cm = 0\.01 SI"):
        load_plant_file(path)


def test_a_variables_own_relative_quantity_is_read_in_fmi2_and_fmi3():
    """fmpy 0.3 reads relativeQuantity only from declared types; cosim reads the variable's own attribute."""
    from cosim.fmi.variables import stated_relative_quantities

    fmi2 = b"""<fmiModelDescription fmiVersion="2.0"><ModelVariables>
      <ScalarVariable name="dT" valueReference="0"><Real unit="degC" relativeQuantity="true"/></ScalarVariable>
      <ScalarVariable name="T" valueReference="1"><Real unit="degC" relativeQuantity="false"/></ScalarVariable>
      <ScalarVariable name="p" valueReference="2"><Real unit="Pa"/></ScalarVariable>
    </ModelVariables></fmiModelDescription>"""
    fmi3 = b"""<fmiModelDescription fmiVersion="3.0"><ModelVariables>
      <Float64 name="dT" valueReference="0" unit="degC" relativeQuantity="1"/>
      <Float64 name="T" valueReference="1" unit="degC"/>
    </ModelVariables></fmiModelDescription>"""
    assert stated_relative_quantities(fmi2) == {"dT": True, "T": False}
    assert stated_relative_quantities(fmi3) == {"dT": True}


# -- the plant file's unit parsing, function by function, on the edited archive ----------------------------------

@pytest.fixture(scope="module")
def archive(plant_file):
    from cosim.fmi import FmuArchive

    return FmuArchive(plant_file.parent / "inch_table.fmu")


def test_the_conversions_of_a_variable_from_its_unit_or_scale(archive):
    from cosim.plants.plantfile.variables import raw_to_si
    from cosim.plants.units import Affine

    var = archive.variables
    assert raw_to_si(archive, var["x"], "here", None, None)[0] == Affine(INCH_M, HOME_M)
    to_si, unit = raw_to_si(archive, var["x0"], "here", None, None)
    assert (to_si.gain, to_si.offset, unit.name) == (INCH_M, HOME_M, "in_home")
    to_si, unit = raw_to_si(archive, var["y"], "here", None, None)  # relative: the offset does not apply
    assert (to_si.gain, to_si.offset) == (INCH_M, 0.0)
    to_si, unit = raw_to_si(archive, var["u_x"], "here", 0.25, None)  # no unit: the stated scale, no dimension
    assert (to_si.gain, to_si.offset, unit) == (0.25, 0.0, None)
    to_si, unit = raw_to_si(archive, var["theta_x"], "here", None, "mrad")
    assert (to_si.gain, to_si.offset, unit.name) == (pytest.approx(1e-3, rel=1e-15), 0.0, "mrad")
    with pytest.raises(ConfigError, match=r"here: inch_table.fmu's variable 'u_x' declares no unit.*state "
                                          r"from_scale = .* or from_unit"):
        raw_to_si(archive, var["u_x"], "here", None, None, keys=("from_scale", "from_unit"))
    with pytest.raises(ConfigError, match=r"declares the unit 'in_home' for 'x'.*remove scale"):
        raw_to_si(archive, var["x"], "here", 1e-3, None)
    with pytest.raises(ConfigError, match="give unit or scale, not both"):
        raw_to_si(archive, var["theta_x"], "here", 1e-3, "mrad")
    for bad in ("1", True, math.nan):
        with pytest.raises(ConfigError, match="^here: scale must be a finite number"):
            raw_to_si(archive, var["u_x"], "here", bad, None)
    with pytest.raises(ConfigError, match=r"^here: unit = \"inch\" contradicts"):
        raw_to_si(archive, var["x"], "here", None, "inch")  # a connection end: no unit_override
    with pytest.raises(ConfigError, match=r"^here: unit 'furlong'|^here: .*furlong"):
        raw_to_si(archive, var["u_x"], "here", None, "furlong")


def test_a_stated_unit_must_agree_with_the_declared_one_unless_overridden(archive):
    from cosim.plants.plantfile.variables import declared_unit

    var = archive.variables["x"]
    assert declared_unit(archive, var, "here", None).name == "in_home"
    same = declared_unit(archive, archive.variables["d_y"], "here", "N.m")  # as declared: accepted
    assert same.factor == 1.0
    with pytest.raises(ConfigError, match=r"unit = \"inch\" contradicts .*\(1 in_home = 0.0254 SI, 1 inch = 0.0254 SI\)"):
        declared_unit(archive, var, "here", "inch")  # same factor, but the declared unit has an offset
    with pytest.raises(ConfigError, match=r"unit = \"cN.m\" contradicts"):
        declared_unit(archive, archive.variables["d_y"], "here", "cN.m")
    assert declared_unit(archive, var, "here", "inch", on_purpose=True).offset == 0.0
    assert declared_unit(archive, archive.variables["u_x"], "here", None) is None


def test_units_that_differ_below_a_part_in_a_billion_are_the_same():
    from cosim.plants.plantfile.variables import _same_unit
    from cosim.plants.units import Unit

    metre = (0, 1, 0, 0, 0, 0, 0, 0)
    base = Unit("a", metre, 0.0254, 0.003)
    assert _same_unit(base, Unit("b", metre, 0.0254 * (1 + 5e-10), 0.003 * (1 - 5e-10)))
    assert not _same_unit(base, Unit("b", metre, 0.0254 * (1 + 2e-9), 0.003))
    assert not _same_unit(base, Unit("b", metre, 0.0254, 0.003 * (1 + 2e-9)))
    assert _same_unit(Unit("c", metre, 1.0, 0.0), Unit("d", metre, 1.0, 5e-13))  # offsets near 0: absolute
    assert not _same_unit(Unit("c", metre, 1.0, 0.0), Unit("d", metre, 1.0, 2e-12))
    assert not _same_unit(base, Unit("e", (0, 0, 1, 0, 0, 0, 0, 0), 0.0254, 0.003))


def test_gain_sign_and_gain_unit():
    from cosim.plants.plantfile.variables import read_gain

    gain, unit = read_gain({"gain": 2.5, "sign": -1, "gain_unit": "mm/V"}, "here")
    assert gain == pytest.approx(-2.5e-3, rel=1e-15) and unit.exponents == (-1, -1, 3, 1, 0, 0, 0, 0)
    assert read_gain({}, "here")[0] == 1.0 and read_gain({"sign": 1}, "here")[0] == 1.0
    for sign in (2, 0, True, "-1"):
        with pytest.raises(ConfigError, match="sign must be 1 or -1"):
            read_gain({"sign": sign}, "here")
    with pytest.raises(ConfigError, match="^here: .*furlong"):
        read_gain({"gain_unit": "furlong"}, "here")
    with pytest.raises(ConfigError, match="gain_unit cannot have an offset"):
        read_gain({"gain_unit": "degC"}, "here")
    with pytest.raises(ConfigError, match="here: gain must be a finite number"):
        read_gain({"gain": math.inf}, "here")


def test_which_variables_can_carry_what(archive):
    from cosim.errors import VariableError
    from cosim.plants.plantfile.variables import check_causality, check_settable, find_variable

    variables = archive.variables
    with pytest.raises(VariableError, match=r"here: name the FMU variable .*outputs are: x, y, theta_x"):
        find_variable(archive, None, "here", "output")
    with pytest.raises(VariableError, match=r"inputs are: u_x, u_y, d_x, d_y$"):
        find_variable(archive, "", "here", "input")
    with pytest.raises(VariableError, match=r"parameters are: x0, y0, J_x"):
        find_variable(archive, "", "here", "parameter")
    assert find_variable(archive, "x", "here", "output") is variables["x"]
    check_causality(variables["u_x"], archive, "here", "input")
    check_causality(variables["x_true"], archive, "here", "output")
    check_causality(variables["J_x"], archive, "here", "start")
    with pytest.raises(VariableError, match="'x' of inch_table.fmu is a Real output, not a Real input"):
        check_causality(variables["x"], archive, "here", "input")
    with pytest.raises(VariableError, match="'J_x' of inch_table.fmu is a Real parameter; a measured signal"):
        check_causality(variables["J_x"], archive, "here", "output")
    with pytest.raises(VariableError, match="'nonlinear' of inch_table.fmu is Boolean, not Real"):
        check_causality(variables["nonlinear"], archive, "here", "start")
    with pytest.raises(VariableError, match="'x' of inch_table.fmu is a continuous output and cannot be set"):
        check_settable(variables["x"], archive, "here")
    check_settable(variables["u_x"], archive, "here")  # an input may be set before the run
    check_settable(variables["omega_y"], archive, "here")  # a local with an exact start value, too
    with pytest.raises(VariableError, match="^here: 'x' of inch_table.fmu is a continuous output and cannot be set"):
        check_causality(variables["x"], archive, "here", "start")
    with pytest.raises(VariableError, match=r"^here: inch_table.fmu has no output named 'nowhere'"):
        find_variable(archive, "nowhere", "here", "output")


@pytest.mark.parametrize("old, new, message", [
    ('theta_y = {', 'v_z = "x"\ntheta_y = {', r"\[signals\] v_z: unknown signal"),
    ('u_y = { fmu = "b", variable = "u_y", gain = 2.0 }', 'u_y = 3', r"u_y: write \{ fmu = .* got 3"),
    ('u_y = { fmu = "b", variable = "u_y", gain = 2.0 }', 'u_y = "u_y"', r"the plant has several FMUs \(a, b\)"),
    ('u_y = { fmu = "b",', 'u_y = { fmu = "c",', r"no \[fmu\.c\] table\..* FMUs: a, b"),
    ('x = { fmu = "a", variable = "x" }', 'x = { fmu = "a", variable = "x", unit_override = 1 }',
     "unit_override must be true or false, got 1"),
    ('x = { fmu = "a", variable = "x" }', 'x = { fmu = "a", variable = "x", unit_override = true }',
     r"unit_override = true needs the unit it puts in place"),
    ('x = { fmu = "a", variable = "x" }', 'x = { fmu = "a", variable = "x", unit = "inch", unit_override = true }',
     None),
    ('[[connections]]', '[model_parameters]\nJ_z = "J_x"\n\n[[connections]]', r"J_z: not a rotary model parameter"),
    ('from = "a.x"', 'from = "x"', r"from: write \"FMU\.variable\" with FMU one of a, b, got 'x'"),
    ('from = "a.x"', 'from = "c.x"', r"from: write \"FMU\.variable\" with FMU one of a, b, got 'c\.x'"),
    ('to = "b.d_x"', 'to = "a.d_x"', "connects a to itself"),
    ('to_unit = "N.cm"', 'to_unit = "N.cm"\nsign = -1', None),
])
def test_what_a_plant_file_may_not_say(plant_file, tmp_path, old, new, message):
    text = plant_file.read_text()
    assert old in text, old
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, new, 1))
    if message is None:
        with load_plant_file(path) as plant:
            assert plant.outputs["x"].affine.gain == pytest.approx(INCH_M, rel=1e-15)
            assert plant.connections[0].affine.gain == pytest.approx(
                (-1 if "sign" in new else 1) * 5.0 * INCH_M * 100.0, rel=1e-15)
            assert plant.outputs["x"].affine.offset == (0.0 if "inch" in new else HOME_M)
        return
    with pytest.raises(ConfigError, match=message):
        load_plant_file(path)


def test_connections_must_be_tables(plant_file, tmp_path):
    text = plant_file.read_text()
    head = text[:text.index("[[connections]]")]
    for tail, message in (("connections = 3\n", r":1: connections: write each connection as a \[\[connections\]\] table"),
                          ("connections = [3]\n", r"\[connections\] 0: must be a table with from = ")):
        path = tmp_path / "bad.toml"
        path.write_text(tail + head)  # a top-level key, before any table
        with pytest.raises(ConfigError, match=message):
            load_plant_file(path)


@pytest.mark.parametrize("old, new, message", [
    ('[[connections]]', '[model_parameters]\nJ_z = "J_x"\n\n[[connections]]',
     r":\d+: \[model_parameters\] J_z: not a rotary model parameter\."),
    ('u_y = { fmu = "b",', 'u_y = { fmu = "aa",', r":\d+: \[signals\] u_y: no \[fmu\.aa\] table\. Did you mean 'a'\? "),
    ('x = { fmu = "a", variable = "x" }', 'x = { fmu = "a", variable = "xx" }',
     r":\d+: \[signals\] x: inch_table\.fmu has no output named 'xx'\."),
    ('x = { fmu = "a", variable = "x" }', 'x = { fmu = "a", variable = "u_x" }',
     r":\d+: \[signals\] x: 'u_x' of inch_table\.fmu is a Real input; a measured signal must be a Real output"),
    ('x = { fmu = "a", variable = "x" }', 'x = { fmu = "a", variable = "x", colour = 1 }',
     r":\d+: \[signals\.x\] colour: unknown key\."),
    ('u_y = { fmu = "b", variable = "u_y", gain = 2.0 }', 'u_y = { fmu = "b", variable = "u_y", sign = 2 }',
     r":\d+: \[signals\] u_y: sign must be 1 or -1, got 2"),
    ('x = { fmu = "a", variable = "x" }', 'x = { fmu = "a", variable = "theta_x", unit = "crad" }',
     r":\d+: \[signals\] x: unit mismatch: x \[m\] from 'theta_x' \[crad\]: "),
    ('gain_unit = "rad/m" }', 'gain_unit = "m/rad" }',
     r":\d+: \[signals\] theta_y: unit mismatch: theta_y \[rad\] from 'x_true' \[inch\] times gain_unit m/rad: "),
    ('u_y = { fmu = "b", variable = "u_y", gain = 2.0 }', 'u_y = { fmu = "b", variable = "d_y" }',
     r":\d+: \[signals\] u_y: unit mismatch: u_y \[V\] into 'd_y' \[N\.m\]: "),
    ('gain = 5.0', 'gain = 5.0\ncolour = 1', r":\d+: \[connections #1\] colour: unknown key\."),
    ('from = "a.x"', 'from = "a.nowhere"', r":\d+: \[connections #1\] from: inch_table\.fmu has no output named"),
    ('from = "a.x"', 'from = "a.u_x"',
     r":\d+: \[connections #1\] from: 'u_x' of inch_table\.fmu is a Real input; a measured signal must be a Real"),
    ('gain = 5.0', 'gain = 5.0\nsign = 3', r":\d+: \[connections\] 0: sign must be 1 or -1, got 3"),
    ('to = "b.d_x"', 'to = "a.d_x"', r":\d+: \[connections\] 0: connects a to itself"),
    ('gain_unit = "N.m/m"\n', '',
     r":\d+: \[connections\] 0: unit mismatch: 'x' \[in_home\] into 'd_x' \[N\.cm\]: "),
    ('to_unit = "N.cm"', 'to_unit = "N.m"',
     r":\d+: \[connections\] 0: b\.d_x is also fed by d_x \(.*\), which gives it another unit"),
])
def test_a_plant_files_mistake_is_named_where_it_is(plant_file, tmp_path, old, new, message):
    import re as regex

    text = plant_file.read_text()
    assert old in text, old
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(old, new, 1))
    from cosim.errors import VariableError

    with pytest.raises((ConfigError, VariableError)) as raised:
        load_plant_file(path)
    assert regex.search(message, str(raised.value)), str(raised.value)


def test_an_input_with_an_offset_unit_and_three_terms_counts_the_offset_once():
    from cosim.plants.plantfile.routes import Feeds
    from cosim.plants.units import Affine

    to_si_map = Affine(0.5, 273.15)
    feeds = Feeds()
    gains = (2.0, 3.0, -1.5)
    terms = [feeds.feed("a", "T", label, "here", to_si_map, Affine(g).then(to_si_map.inverse()))
             for label, g in zip(("u_x", "d_x", "b.y"), gains)]
    values = (1.5, -4.0, 0.25)
    assert sum(t(v) for t, v in zip(terms, values)) == pytest.approx(
        (sum(g * v for g, v in zip(gains, values)) - 273.15) / 0.5, rel=1e-14)
    assert feeds.sums() == {"a.T": ["u_x", "d_x", "b.y"]}


def test_the_routes_carry_their_signal_names(plant_file):
    with load_plant_file(plant_file) as plant:
        for group in (plant.inputs, plant.outputs, plant.starts):
            assert all(route.signal == name for name, route in group.items())

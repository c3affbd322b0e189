"""Plant files: validation before the run, with the line to fix; the template; `cosim plant --check`.

The vendor FMUs are built from tests/vendor_models with pythonfmu (once per session).
"""

from __future__ import annotations

import math
import re

try:
    import tomllib
except ModuleNotFoundError:  # Python < 3.11
    import tomli as tomllib
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.errors import ConfigError, FmuFileError, VariableError
from cosim.plants.plantfile import load_plant_file, template_text
from vendor_models.build import build_model, edited_copy

pytest.importorskip("pythonfmu")


def variant(vendor: Path, tmp_path: Path, source: str, old: str, new: str, name: str = "plant.toml") -> Path:
    """The plant file ``source`` of ``vendor`` with ``old`` replaced by ``new``, next to the FMUs."""
    text = (vendor / source).read_text()
    assert old in text, old
    path = vendor / f"{tmp_path.name}_{name}"
    path.write_text(text.replace(old, new))
    return path


def line_of(path: Path, needle: str) -> int:
    return next(n for n, line in enumerate(path.read_text().splitlines(), 1) if needle in line)


def test_the_example_plant_files_load_with_the_conversions_they_imply(vendor):
    with load_plant_file(vendor / "torque_table.toml") as plant:
        assert plant.nominal_kind == "rotary"
        assert plant.input_names == ("d_x", "d_y", "u_x", "u_y")
        assert plant.output_names == ("x", "y", "theta_x", "theta_y")
        assert plant.inputs["u_x"].affine.gain == pytest.approx(0.49)   # V -> N.m through K
        assert plant.outputs["x"].affine.gain == pytest.approx(1e-3)    # mm -> m
        assert plant.outputs["theta_x"].affine.gain == pytest.approx(math.pi / 180)  # deg -> rad
        assert plant.starts["x0"].affine.gain == pytest.approx(1e3)     # m -> mm
        assert plant.unit("table").parameters["friction_x"] == pytest.approx(9.4e-3)
    with load_plant_file(vendor / "linear_axes.toml") as plant:
        assert [u.name for u in plant.fmus] == ["x_axis", "y_axis"]
        assert plant.fmus[0].archive is plant.fmus[1].archive  # one file, two instances
        # a linear axis is a NominalAxis with J = m, B = c, K = Kf and a lead of 1 m/rad
        assert plant.nominal.x.J == pytest.approx(172.12590075499838) and plant.nominal.x.lead_m_per_rad == 1.0
        assert plant.nominal.y.K == pytest.approx(307.8760800517997)
        assert set(plant.model_parameters) == {"J_x", "J_y", "B_x", "B_y"}
        values = plant.start_parameters((0.02, -0.01), {"J_x": 200.0}, {"y_axis.damping": 10.0})
        assert values == {"x_axis.start_position": 0.02, "y_axis.start_position": -0.01, "x_axis.mass": 200.0,
                          "y_axis.damping": 10.0}


def test_a_wrong_variable_name_names_the_line_and_close_matches(vendor, tmp_path):
    path = variant(vendor, tmp_path, "torque_table.toml", 'variable = "tau_x"', 'variable = "tau_xx"')
    with pytest.raises(VariableError) as info:
        load_plant_file(path)
    message = str(info.value)
    assert f"{path}:{line_of(path, 'tau_xx')}:" in message and "[signals] u_x" in message
    assert "'tau_x'" in message  # the close match


def test_a_force_mapped_to_a_position_is_a_unit_mismatch_on_its_line(vendor, tmp_path):
    path = variant(vendor, tmp_path, "linear_axes.toml", 'x = { fmu = "x_axis", variable = "carriage_position" }',
                   'x = { fmu = "x_axis", variable = "load_force" }')
    with pytest.raises(VariableError, match="not a Real output|is a Real input"):
        load_plant_file(path)  # an input cannot be measured
    path = variant(vendor, tmp_path, "linear_axes.toml", 'x0 = { fmu = "x_axis", variable = "start_position" }',
                   'x0 = { fmu = "x_axis", variable = "mass" }', "mass.toml")
    with pytest.raises(ConfigError) as info:
        load_plant_file(path)
    assert f":{line_of(path, 'x0 = ')}: [signals] x0: unit mismatch" in str(info.value)
    assert "m is not kg" in str(info.value)


def test_a_command_without_its_amplifier_gain_is_a_unit_mismatch(vendor, tmp_path):
    path = variant(vendor, tmp_path, "torque_table.toml",
                   'u_x = { variable = "tau_x", gain = 0.49, gain_unit = "N.m/V" }', 'u_x = "tau_x"')
    with pytest.raises(ConfigError, match=r"u_x: unit mismatch: .*gain_unit"):
        load_plant_file(path)


def test_a_missing_fmu_file_names_the_line(vendor, tmp_path):
    path = variant(vendor, tmp_path, "linear_axes.toml", 'file = "LinearAxis.fmu"\nparameters = { mass = 118',
                   'file = "LinearAxs.fmu"\nparameters = { mass = 118')
    with pytest.raises(FmuFileError) as info:
        load_plant_file(path)
    assert f"{path}:{line_of(path, 'LinearAxs')}: [fmu.y_axis] file" in str(info.value)
    assert "does not exist" in str(info.value)


def test_undeclared_and_undefined_units(vendor, tmp_path):
    path = variant(vendor, tmp_path, "torque_table.toml", 'd_x = { variable = "load_x", scale = 1.0 }',
                   'd_x = { variable = "load_x" }')
    with pytest.raises(ConfigError, match=r"\[signals\] d_x: .*declares no unit.*scale"):
        load_plant_file(path)
    path = variant(vendor, tmp_path, "torque_table.toml", 'x = "pos_x"', 'x = { variable = "pos_x", scale = 0.001 }',
                   "scaled.toml")
    with pytest.raises(ConfigError, match="converts automatically: remove scale"):
        load_plant_file(path)
    # a unit the FMU uses but does not define: fmpy's validation refuses the FMU, on the line of its file
    edited_copy(vendor / "TorqueTableXY.fmu", vendor / "Undefined.fmu",
                lambda xml: xml.replace('<Unit name="mm">', '<Unit name="millimetre">'))
    path = variant(vendor, tmp_path, "torque_table.toml", 'file = "TorqueTableXY.fmu"', 'file = "Undefined.fmu"',
                   "undefined.toml")
    with pytest.raises(FmuFileError, match=r"(?s)\[fmu.table\] file.*unit \"mm\" of variable \"pos_x\".*not defined"):
        load_plant_file(path)
    # a unit defined without base units cannot be converted: refused unless the plant file says what it means
    edited_copy(vendor / "TorqueTableXY.fmu", vendor / "NoBase.fmu",
                lambda xml: re.sub(r'<Unit name="mm">\s*<BaseUnit[^>]*/>\s*</Unit>', '<Unit name="mm"/>', xml))
    path = variant(vendor, tmp_path, "torque_table.toml", 'file = "TorqueTableXY.fmu"', 'file = "NoBase.fmu"',
                   "nobase.toml")
    with pytest.raises(ConfigError, match="declares the unit 'mm' .* does not define it"):
        load_plant_file(path)
    fixed = path.read_text().replace('x = "pos_x"', 'x = { variable = "pos_x", unit = "mm" }').replace(
        'y = "pos_y"', 'y = { variable = "pos_y", unit = "mm" }').replace(
        'x0 = "start_x"', 'x0 = { variable = "start_x", unit = "mm" }').replace(
        'y0 = "start_y"', 'y0 = { variable = "start_y", unit = "mm" }')
    path.write_text(fixed)
    with load_plant_file(path) as plant:
        assert plant.outputs["x"].affine.gain == pytest.approx(1e-3)


def test_unknown_keys_and_signals_are_named_with_suggestions(vendor, tmp_path):
    path = variant(vendor, tmp_path, "torque_table.toml", "[model_parameters]", "[model_parameter]")
    with pytest.raises(ConfigError, match="unknown key.*'model_parameters'"):
        load_plant_file(path)
    path = variant(vendor, tmp_path, "torque_table.toml", 'y = "pos_y"', 'yy = "pos_y"', "yy.toml")
    with pytest.raises(ConfigError, match=r"\[signals\] y: missing"):
        load_plant_file(path)
    path = variant(vendor, tmp_path, "linear_axes.toml", "force_constant_y = 307.8760800517997\n", "", "kf.toml")
    with pytest.raises(ConfigError, match="linear nominal model needs force_constant_y"):
        load_plant_file(path)


def test_fmus_that_cannot_run_are_refused_before_the_run(vendor, tmp_path):
    # one instance per process, but the plant file asks for two
    build_model("linear_axis.py", vendor / "once", canBeInstantiatedOnlyOncePerProcess=True)
    path = variant(vendor, tmp_path, "linear_axes.toml", 'file = "LinearAxis.fmu"', 'file = "once/LinearAxis.fmu"',
                   "once.toml")
    with pytest.raises(FmuFileError) as info:
        load_plant_file(path)
    assert "canBeInstantiatedOnlyOncePerProcess" in str(info.value) and "[fmu.y_axis] file" in str(info.value)
    # no binary for this platform
    edited_copy(vendor / "LinearAxis.fmu", vendor / "NoBinary.fmu", drop_prefix="binaries/")
    path = variant(vendor, tmp_path, "linear_axes.toml", 'file = "LinearAxis.fmu"', 'file = "NoBinary.fmu"', "nb.toml")
    with pytest.raises(FmuFileError, match="no binary for this platform"):
        load_plant_file(path)

    # Model Exchange only
    def model_exchange(xml: str) -> str:
        xml = re.sub(r"<CoSimulation([^>]*)/>", lambda m: "<ModelExchange" + re.sub(
            r'\s(canHandleVariableCommunicationStepSize|canInterpolateInputs)="[^"]*"', "", m.group(1)) + "/>", xml)
        assert "<ModelExchange" in xml
        return xml

    edited_copy(vendor / "LinearAxis.fmu", vendor / "MeOnly.fmu", model_exchange)
    path = variant(vendor, tmp_path, "linear_axes.toml", 'file = "LinearAxis.fmu"', 'file = "MeOnly.fmu"', "me.toml")
    with load_plant_file(path) as description:  # runs as Model Exchange now
        assert description.fmus[0].archive.interface == "me"
    with pytest.raises(FmuFileError, match=r"\[fmu.x_axis\] file.*no Co-Simulation interface"):
        load_plant_file(path, interface="cs")


def test_template_lists_the_fmu_and_becomes_a_valid_plant_file(vendor, tmp_path):
    text = template_text(vendor / "TorqueTableXY.fmu", "TorqueTableXY.fmu")
    data = tomllib.loads(text)  # valid TOML as printed
    assert data["fmu"]["plant"]["file"] == "TorqueTableXY.fmu" and data["nominal"]["kind"] == "rotary"
    for name, unit in (("tau_x", "N.m"), ("pos_x", "mm"), ("speed_y", "rpm"), ("pitch", "mm/rev")):
        assert re.search(rf"#\s+{name}\b.*\[{re.escape(unit)}\]", text), name
    assert re.search(r'^x = \{ variable = "" \}.*outputs in m: .*pos_x', text, re.M)  # the candidates, by dimension
    # filled in by the user, it loads
    out = vendor / "filled.toml"
    assert main(["plant", "--fmu", str(vendor / "TorqueTableXY.fmu"), "--template", "--out", str(out)]) == 0
    filled = out.read_text()
    for signal, variable in (("u_x", "tau_x"), ("u_y", "tau_y"), ("x", "pos_x"), ("y", "pos_y")):
        filled = re.sub(rf'^{signal} = \{{ variable = "" \}}', f'{signal} = {{ variable = "{variable}" }}', filled,
                        flags=re.M)
    filled = filled.replace('u_x = { variable = "tau_x" }', 'u_x = { variable = "tau_x", gain = 0.49, gain_unit = "N.m/V" }')
    filled = filled.replace('u_y = { variable = "tau_y" }', 'u_y = { variable = "tau_y", gain = 0.49, gain_unit = "N.m/V" }')
    out.write_text(filled)
    with load_plant_file(out) as plant:
        assert plant.outputs["y"].variable == "pos_y"


def test_cosim_plant_check_prints_the_conversions(vendor, capsys):
    assert main(["plant", "--check", str(vendor / "torque_table.toml")]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"u_x\s+in\s+table.tau_x\s+fmu = 0.49 \* u_x", printed)
    assert re.search(r"x\s+out\s+table.pos_x\s+x = 0.001 \* fmu", printed)
    assert "plant file OK" in printed


def test_cosim_plant_check_fails_with_the_line(vendor, tmp_path, capsys):
    path = variant(vendor, tmp_path, "torque_table.toml", 'x = "pos_x"', 'x = "pos_z"')
    assert main(["plant", "--check", str(path)]) == 4
    assert f"{path}:{line_of(path, 'pos_z')}: [signals] x" in capsys.readouterr().err


def test_cosim_plant_check_names_a_linear_axis_by_its_own_parameters(vendor, capsys):
    assert main(["plant", "--check", str(vendor / "linear_axes.toml")]) == 0
    printed = capsys.readouterr().out
    assert re.search(r"^mass_x\s+parameter\s+x_axis.mass\s+fmu = 1 \* mass_x", printed, flags=re.M)
    assert "nominal model  linear: mass_x=172.126" in printed
    assert not re.search(r"\b[JBK]_[xy]\b", printed), printed


def test_several_signals_on_one_input_are_summed_each_with_its_conversion(vendor, capsys):
    with load_plant_file(vendor / "torque_stage.toml") as plant:
        assert plant.input_sums == {"x_axis.motor_torque": ["u_x", "d_x"], "y_axis.motor_torque": ["u_y", "d_y"]}
        assert plant.inputs["u_x"].affine.gain == pytest.approx(490.0)   # V -> N.m (K) -> mN.m
        assert plant.inputs["d_x"].affine.gain == pytest.approx(1000.0)  # N.m -> mN.m
        assert plant.start_value("u_x") == 0.0 and plant.start_value("d_x") == 0.0
    assert main(["plant", "--check", str(vendor / "torque_stage.toml")]) == 0
    out = capsys.readouterr().out
    assert re.search(r"x_axis\.motor_torque = 490 \* u_x \+ 1000 \* d_x\s*$", out, re.M), out


def test_summed_terms_must_agree_on_the_unit_of_their_input(vendor, tmp_path):
    # load_x declares no unit: two signals on it must state the same scale
    command = 'u_x = { variable = "tau_x", gain = 0.49, gain_unit = "N.m/V" }'
    path = variant(vendor, tmp_path, "torque_table.toml", command, 'u_x = { variable = "load_x", scale = 2.0, gain = 0.49 }')
    with pytest.raises(ConfigError) as info:
        load_plant_file(path)
    assert str(info.value).startswith(f"{path}:{line_of(path, 'd_x = ')}: [signals] d_x")
    assert "also fed by u_x" in str(info.value) and "one input has one unit" in str(info.value)
    path = variant(vendor, tmp_path, "torque_table.toml", command, 'u_x = { variable = "load_x", scale = 1.0, gain = 0.49 }',
                   "same.toml")
    with load_plant_file(path) as plant:
        assert plant.input_sums == {"table.load_x": ["u_x", "d_x"]}


def test_a_unit_offset_counts_once_in_a_sum():
    """Two terms into an input whose raw value r means SI = f r + o: r = (sum of SI terms - o) / f."""
    from cosim.plants.plantfile.routes import Feeds
    from cosim.plants.units import Affine

    to_si_map = Affine(0.5, 273.15)
    feeds = Feeds()
    first = feeds.feed("a", "T", "u_x", "here", to_si_map, Affine(2.0).then(to_si_map.inverse()))
    second = feeds.feed("a", "T", "d_x", "there", to_si_map, Affine(3.0).then(to_si_map.inverse()))
    u, d = 1.5, -4.0
    assert first(u) + second(d) == pytest.approx((2.0 * u + 3.0 * d - 273.15) / 0.5)
    with pytest.raises(ConfigError, match="already fed by u_x"):
        feeds.feed("a", "T", "u_x", "again", to_si_map, Affine(1.0))


def test_template_for_an_fmu_without_units_says_what_is_needed_and_offers_start_values(vendor, tmp_path):
    def strip_units(xml: str) -> str:
        xml = re.sub(r"<UnitDefinitions>.*?</UnitDefinitions>", "", xml, flags=re.S)
        return re.sub(r'\sunit="[^"]*"', "", xml).replace('"initial_position"', '"x1_start"')

    bare = edited_copy(vendor / "TorqueStage.fmu", tmp_path / "Bare.fmu", strip_units)
    text = template_text(bare, "Bare.fmu")
    assert "declares no units" in text and 'unit = "..."' in text and "scale = (SI units per FMU unit" in text
    assert re.search(r'^# x0 = \{ variable = "x1_start" \}.*x1_start has no unit: add unit = .* or scale', text, re.M)
    assert re.search(r'^# y0 = \{ variable = "" \}', text, re.M)  # x1_start is the X axis's, not offered for y0
    # with units, the template does not ask for them
    assert "declares no units" not in template_text(vendor / "TorqueStage.fmu")


def test_start_candidates_are_ranked_by_name():
    from types import SimpleNamespace

    from cosim.plants.plantfile.template import is_start_name, rank_by_name

    names = ["gain", "y_init", "x1_start", "start_y", "pos0", "offset_x"]
    ranked = [v.name for v in rank_by_name("x0", [SimpleNamespace(name=n) for n in names])]
    assert ranked[0] == "x1_start" and ranked.index("offset_x") < ranked.index("gain")
    assert [v.name for v in rank_by_name("y0", [SimpleNamespace(name=n) for n in names])][:2] == ["y_init", "start_y"]
    assert all(map(is_start_name, ("x1_start", "start_x", "x0", "pos_init", "initial_y")))
    assert not any(map(is_start_name, ("gain", "x10", "restart_count_max")))


def test_a_connection_into_an_input_without_unit_names_the_accepted_keys(vendor, tmp_path):
    path = variant(vendor, tmp_path, "amplifier_table.toml", 'to = "table.tau_x"', 'to = "table.load_x"')
    with pytest.raises(ConfigError) as info:
        load_plant_file(path)
    message = str(info.value)
    assert "[connections #1] to" in message and "to_scale = " in message and 'to_unit = "..."' in message
    assert "state scale" not in message
    path.write_text(path.read_text().replace('to = "table.load_x"', 'to = "table.load_x"\nto_scale = 1.0'))
    with load_plant_file(path) as plant:  # d_x and the amplifier's torque, summed on one input
        assert plant.input_sums == {"table.load_x": ["d_x", "amp.torque_x"]}


def test_template_ranks_loads_and_commands_by_name_and_lists_inputs_without_units(vendor):
    linear = template_text(vendor / "LinearAxis.fmu")
    assert re.search(r"^# d_x = .*inputs in N.m or N: load_force, drive_force", linear, re.M)
    assert re.search(r"^u_x = .*inputs: drive_force, load_force", linear, re.M)
    table = template_text(vendor / "TorqueTableXY.fmu")
    assert re.search(r"^# d_x = .*inputs in N.m or N: tau_x, tau_y; without a unit: load_x, load_y", table, re.M)


def test_a_pythonfmu_export_that_needs_its_tool_loads_with_a_warning(vendor, tmp_path, caplog):
    build_model("linear_axis.py", vendor / "tool", needsExecutionTool=True)  # pythonfmu's default export
    path = variant(vendor, tmp_path, "linear_axes.toml", 'file = "LinearAxis.fmu"', 'file = "tool/LinearAxis.fmu"')
    with caplog.at_level("WARNING", logger="cosim.fmu"):
        load_plant_file(path)
    assert "LinearAxis.fmu: it says needsExecutionTool=true" in caplog.text

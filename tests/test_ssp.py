"""SSP systems in plant files: the test amplifier and table (tests/vendor_models) as an SSP system must give
exactly the result of the same FMUs connected in a plant file (amplifier_table.toml), as SSP 1.0 and 2.0,
archived and bare, in-process and isolated; what cosim does not apply is refused by name."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from cosim.cli import main
from cosim.errors import ConfigError, FmuFileError
from cosim.master.runner import RunConfig, run
from cosim.plants.order import Link, late_links, stepping_order
from cosim.plants.plantfile import load_plant_file
from cosim.plants.ssp.reader import read_ssp
from cosim.studies.check import read_timeseries
from vendor_models.ssp_drive import PLANT_FILE, ssd_text, ssv_text, write_ssd, write_ssp

pytest.importorskip("pythonfmu")
RUN = dict(controller="ccc_dob", scenario="dc_disturbance", stop_time_s=0.6, plot=False, progress=False)


def run_to(plant: Path, out: Path, **fields) -> dict[str, np.ndarray]:
    report = run(RunConfig(plant=plant, out=out, **{**RUN, **fields}))
    assert report.outcome.error is None, report.outcome.error
    return read_timeseries(out / "timeseries.csv")


@pytest.fixture(scope="module")
def reference(vendor, tmp_path_factory):
    """amplifier_table.toml's run: the two FMUs connected by hand, amplifier first."""
    return run_to(vendor / "amplifier_table.toml", tmp_path_factory.mktemp("reference") / "out")


def ssp_plant(vendor: Path, folder: Path, packaging: str = "ssp", version: str = "1.0", **options) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    if packaging == "ssp":
        system = write_ssp(vendor, folder / "drive.ssp", version, **options)
    else:
        system = write_ssd(vendor, folder / "system", version, **options)
    plant = folder / "plant.toml"
    plant.write_text(PLANT_FILE.format(ssp=os.path.relpath(system, folder)))
    return plant


@pytest.mark.parametrize("packaging, version, inline", [("ssp", "1.0", False), ("ssp", "2.0", True),
                                                         ("ssd", "2.0", False)])
def test_an_ssp_system_gives_exactly_the_result_of_the_plant_file(vendor, reference, tmp_path, packaging, version,
                                                                  inline):
    plant = ssp_plant(vendor, tmp_path, packaging, version, parameters_inline=inline)
    result = run_to(plant, tmp_path / "out")
    assert result.keys() == reference.keys()
    for column, values in reference.items():
        assert np.array_equal(result[column], values), column


def test_an_isolated_ssp_system_gives_the_same_result(vendor, reference, tmp_path):
    result = run_to(ssp_plant(vendor, tmp_path), tmp_path / "out", isolate=True)
    for column, values in reference.items():
        assert np.array_equal(result[column], values), column


def test_the_linear_transformation_of_a_connection_is_applied(vendor, tmp_path):
    doubled = run_to(ssp_plant(vendor, tmp_path / "ssp", command_factor=2.0), tmp_path / "a", controller="none",
                     input_csv=_commands(tmp_path))
    plant = tmp_path / "gain.toml"
    plant.write_text((vendor / "amplifier_table.toml").read_text().replace(
        "parameters = { gain_x = 0.49, gain_y = 0.49 }", "parameters = { gain_x = 0.98, gain_y = 0.98 }").replace(
        'file = "', f'file = "{vendor.as_posix()}/'))
    expected = run_to(plant, tmp_path / "b", controller="none", input_csv=_commands(tmp_path))
    assert np.max(np.abs(expected["x"])) > 1e-3  # it moved
    np.testing.assert_allclose(doubled["x"], expected["x"], rtol=1e-12, atol=1e-15)


def _commands(folder: Path) -> Path:
    path = folder / "u.csv"
    path.write_text("time,u_x,u_y\n0,1.0,-0.5\n1,1.0,-0.5\n")
    return path


def test_inner_parameters_are_set_as_component_variable(vendor, tmp_path):
    plant = ssp_plant(vendor, tmp_path)
    common = dict(controller="none", input_csv=_commands(tmp_path), stop_time_s=0.05)
    light = run_to(plant, tmp_path / "light", params={"drive.table.inertia_x": 2.18e-4}, **common)
    normal = run_to(plant, tmp_path / "normal", **common)
    # J dw/dt = tau - B w from rest under a constant torque: theta(t) = tau/B (t - J/B (1 - exp(-t B/J)))
    B, k = 0.0094, 20

    def travel(J: float, t: float) -> float:
        return t - J / B * (1.0 - np.exp(-t * B / J))

    t = normal["time"][k] - normal["time"][0]
    ratio = (light["x"][k] - light["x"][0]) / (normal["x"][k] - normal["x"][0])
    assert ratio == pytest.approx(travel(2.18e-4, t) / travel(4.36e-4, t), rel=1e-9)
    with load_plant_file(plant) as description:
        assert description.qualify("drive.amp.gain_x") == "drive.amp.gain_x"
        assert description.unit("drive").archive.parameters["amp"] == {"gain_x": 0.49, "gain_y": 0.49}


def test_the_components_step_from_the_system_inputs_whatever_order_the_ssd_lists(vendor, tmp_path, capsys):
    plant = ssp_plant(vendor, tmp_path)
    assert main(["plant", "--check", str(plant)]) == 0
    out = capsys.readouterr().out
    assert "components in stepping order amp, table; one step late: none" in out


def test_hand_written_connections_are_ordered_along_them_unless_an_order_is_given(vendor, reference, tmp_path):
    text = (vendor / "amplifier_table.toml").read_text().replace('order = ["amp", "table"]\n', "")
    head, _, rest = text.partition("[fmu.amp]")
    amp, _, rest = rest.partition("[fmu.table]")
    table, _, tail = rest.partition("[nominal]")
    plant = vendor / "amplifier_table_unordered.toml"
    plant.write_text(f"{head}[fmu.table]{table}[fmu.amp]{amp}[nominal]{tail}")  # the table declared first
    with load_plant_file(plant) as description:
        assert [u.name for u in description.fmus] == ["amp", "table"]
        assert description.late_connections == [] and not description.order_given
    result = run_to(plant, tmp_path / "out")
    for column, values in reference.items():
        assert np.array_equal(result[column], values), column
    reversed_order = vendor / "amplifier_table_late.toml"
    reversed_order.write_text(text.replace("[plant]\n", '[plant]\norder = ["table", "amp"]\n'))
    with load_plant_file(reversed_order) as description:  # [plant] order overrides, and says what is late
        assert description.order_given and description.late_connections == ["amp.torque_x -> table.tau_x",
                                                                              "amp.torque_y -> table.tau_y"]
        assert "one step late:  amp.torque_x -> table.tau_x, amp.torque_y -> table.tau_y" in description.mapping_text()


def test_a_feedback_loop_is_late_on_the_state_output_and_starts_at_the_driven_instance():
    # the OMSimulator dcmotor case: the inertia is listed first; the motor is fed by the voltage input
    links = [Link("motor", "inertia", True, "motor.tau -> inertia.tau"),
             Link("inertia", "motor", False, "inertia.w -> motor.w")]
    order = stepping_order(["inertia", "motor"], links, entries=["motor"])
    assert order == ["motor", "inertia"]
    assert [l.label for l in late_links(order, links)] == ["inertia.w -> motor.w"]
    # with the motor's torque a state output too, the driven instance still steps first
    weak = [Link("motor", "inertia", False, "a"), Link("inertia", "motor", False, "b")]
    assert stepping_order(["inertia", "motor"], weak, entries=["motor"]) == ["motor", "inertia"]
    # a chain declared backwards steps forwards, without delay
    chain = [Link("a", "b", True, "a->b"), Link("b", "c", True, "b->c")]
    order = stepping_order(["c", "b", "a"], chain, entries=[])
    assert order == ["a", "b", "c"] and late_links(order, chain) == []


def test_the_test_material_is_valid_ssp_1_0_by_the_schema(tmp_path):
    from lxml import etree
    import fmpy.ssp

    schema_dir = Path(fmpy.ssp.__file__).parent / "schema"
    for text, xsd in ((ssd_text("1.0"), "SystemStructureDescription.xsd"),
                      (ssd_text("1.0", command_factor=2.0, parameters_inline=True), "SystemStructureDescription.xsd"),
                      (ssv_text("1.0"), "SystemStructureParameterValues.xsd")):
        schema = etree.XMLSchema(file=str(schema_dir / xsd))
        document = etree.fromstring(text.encode())
        assert schema.validate(document), schema.error_log


def test_the_reader_reads_what_the_ssd_says(vendor, tmp_path):
    structure = read_ssp(write_ssp(vendor, tmp_path / "d.ssp", "2.0", command_factor=2.5))
    system = structure.root
    assert structure.version == "2.0" and system.name == "drive"
    assert [c.name for c in system.components] == ["table", "amp"]
    assert [c.implementation for c in system.components] == ["CoSimulation", "any"]
    command = next(c for c in system.connectors if c.name == "command_x")
    assert (command.kind, command.type, command.unit) == ("input", "Real", "V")
    into_amp = next(c for c in system.connections if c.end_element == "amp" and c.end_connector == "command_x")
    assert (into_amp.start_element, into_amp.factor, into_amp.offset) == (None, 2.5, 0.0)
    assert structure.units["mm"]["factor"] == 0.001 and structure.units["V"]["A"] == -1
    (gains,) = system.parameter_sets
    assert [(p.name, p.value, p.unit) for p in gains.parameters] == [("amp.gain_x", 0.49, "N.m/V"),
                                                                    ("amp.gain_y", 0.49, "N.m/V")]


SSM = ('<ssd:ParameterBinding source="resources/gains.ssv"><ssd:ParameterMapping source="resources/m.ssm"/>'
       '</ssd:ParameterBinding>')


@pytest.mark.parametrize("edit, named", [
    (lambda t: t.replace('<ssd:ParameterBinding source="resources/gains.ssv"/>', SSM), "SSM parameter mapping"),
    (lambda t: t.replace("</ssd:System>", "<ssd:SignalDictionaries/></ssd:System>"), "signal dictionary"),
    (lambda t: t.replace('endConnector="tau_x"/>', 'endConnector="tau_x"><ssc:BooleanMappingTransformation/>'
                         '</ssd:Connection>', 1), "BooleanMappingTransformation"),
    (lambda t: t.replace('type="application/x-fmu-sharedlibrary" source="resources/ServoAmplifier.fmu"',
                         'type="application/x-ssp-definition" source="resources/ServoAmplifier.fmu"'),
     "application/x-ssp-definition"),
    (lambda t: t.replace('implementation="CoSimulation"', 'implementation="ModelExchange"'),
     "no Model Exchange interface"),  # the pythonfmu table is CS only
    (lambda t: t.replace('<ssd:Elements>', '<ssd:Elements><ssd:System name="inner"/>'), "sub-system"),
])
def test_what_cosim_does_not_apply_is_refused_by_name(vendor, tmp_path, edit, named):
    folder = tmp_path / "sys"
    ssd = write_ssd(vendor, folder)
    ssd.write_text(edit(ssd.read_text()))
    plant = tmp_path / "plant.toml"
    plant.write_text(PLANT_FILE.format(ssp="sys/drive.ssd"))
    with pytest.raises((ConfigError, FmuFileError), match=named) as info:
        load_plant_file(plant)
    assert "[fmu.drive] ssp" in str(info.value)


def test_a_missing_system_names_those_there_are(vendor, tmp_path):
    plant = ssp_plant(vendor, tmp_path)
    plant.write_text(plant.read_text().replace('ssp = "drive.ssp"', 'ssp = "drive.ssp"\nsystem = "nope"'))
    with pytest.raises(ConfigError, match="no system 'nope'; it has drive"):
        load_plant_file(plant)


def test_info_and_template_describe_the_ssp(vendor, tmp_path, capsys):
    ssp = write_ssp(vendor, tmp_path / "d.ssp", "1.0", command_factor=2.0)
    assert main(["info", "--ssp", str(ssp)]) == 0
    out = capsys.readouterr().out
    assert "system drive   (plant file: system = \"drive\")" in out
    assert "connector  pos_x (output, Real, mm)" in out and "component  amp: resources/ServoAmplifier.fmu" in out
    assert "(system).command_x -> amp.command_x  (x 2 + 0)" in out and "amp.gain_x = 0.49 N.m/V" in out
    assert main(["plant", "--ssp", str(ssp), "--template", "--out", str(tmp_path / "t.toml")]) == 0
    template = (tmp_path / "t.toml").read_text()
    assert 'ssp = "d.ssp"' in template and 'system = "drive"' in template
    assert "#   table.inertia_x = 0.000436 [kg.m2]" in template and "#   command_x [V]" in template
    # the template, filled in, is the plant file of the tests
    filled = PLANT_FILE.format(ssp="d.ssp")
    (tmp_path / "filled.toml").write_text(filled)
    assert main(["plant", "--check", str(tmp_path / "filled.toml")]) == 0


def test_a_sweep_over_an_ssp_plant_equals_its_runs_alone(vendor, tmp_path):
    import cosim

    plant = ssp_plant(vendor, tmp_path / "ssp")
    values = [2.18e-4, 4.36e-4]
    table = cosim.sweep(grid={"plant.drive.table.inertia_x": values}, plant=plant, controller="ccc_dob",
                        stop_time_s=0.3, workers=1, out=tmp_path / "sweep")
    assert len(table) == 2 and table.ok
    for row, value in zip(table.rows, values):
        alone = cosim.simulate(plant=plant, controller="ccc_dob", params={"drive.table.inertia_x": value},
                               stop_time_s=0.3)
        for metric in ("contour_error_mean_mm", "tracking_error_mean_mm", "steps"):
            assert row[metric] == alone.summary[metric], metric
    assert table.rows[0]["tracking_error_mean_mm"] != table.rows[1]["tracking_error_mean_mm"]


def test_a_sub_system_is_selected_by_its_path(vendor, reference, tmp_path):
    folder = tmp_path / "nested"
    ssd = write_ssd(vendor, folder)
    ssd.write_text(ssd.read_text().replace(
        '<ssd:System name="drive">', '<ssd:System name="outer"><ssd:Elements><ssd:System name="drive">').replace(
        "</ssd:System>\n  <ssd:Units>", "</ssd:System></ssd:Elements></ssd:System>\n  <ssd:Units>"))
    plant = tmp_path / "plant.toml"
    plant.write_text(PLANT_FILE.format(ssp="nested/drive.ssd"))
    with pytest.raises(ConfigError, match="system 'outer' contains the sub-system.*drive.*system = "):
        load_plant_file(plant)
    plant.write_text(plant.read_text().replace('ssp = "nested/drive.ssd"', 'ssp = "nested/drive.ssd"\nsystem = "outer.drive"'))
    result = run_to(plant, tmp_path / "out")
    for column, values in reference.items():
        assert np.array_equal(result[column], values), column

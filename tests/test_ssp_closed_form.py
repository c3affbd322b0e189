"""SSP systems checked in closed form: hand-written ``.ssd``/``.ssp`` files over hand-written FMU archives.

The FMUs hold only a modelDescription.xml (and an empty file where the binary goes): their components are
stepped by the stand-ins of tests/test_mapped_closed_form.py (``Formula``: outputs are known formulas of the
inputs and the step's end time), so no FMU code runs. The test repeats what SSP 1.0 defines, by hand:

* a connection's ``LinearTransformation``: ``end = factor * conversion(start) + offset``, where the unit
  conversion into the end connector's unit comes first (SSP 1.0, SystemStructureCommon.xsd,
  ``LinearTransformation``: "the value of source is already converted to the target unit");
* a unit is ``factor * value + offset`` in SI (``ssc:BaseUnit``), the offset left out for a relative quantity
  (a temperature difference); a system connector is one when the component variables it connects are;
* parameter values converted from their own unit into the variable's, with ``prefix`` and inline sets;
* the components stepped in the order of the connections (Gauss-Seidel: a later component's output one step late).

The readers' refusals of malformed files are checked with their messages.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim.errors import ConfigError, FmuFileError, VariableError
from cosim.fmi.archive import _library_suffix, _platform
from cosim.plants.ssp.reader import read_ssp
from cosim.plants.ssp.system import SspSystem, SystemPlant, make_instance
from cosim.plants.units import Affine
from test_mapped_closed_form import Archive, Formula, drive
from plant_files import NOMINAL_TOML

NAMESPACES = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
              'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
              'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')
ZERO_C_K = 273.15
F_PER_K = 1.8          # 1 K = 1.8 degF
ZERO_F_K = 459.67 / F_PER_K  # 0 degF in kelvin


# -- hand-written FMU archives ------------------------------------------------------------------------------

#: The FMUs' unit definitions (FMI 2.0 BaseUnit attributes), for the units their variables use.
BASE_UNITS = {"V": 'kg="1" m="2" s="-3" A="-1"', "N.m": 'kg="1" m="2" s="-2"', "N.m/V": 's="1" A="1"',
              "N.cm": 'kg="1" m="2" s="-2" factor="0.01"', "mm": 'm="1" factor="0.001"', "K": 'K="1"',
              "degC": 'K="1" offset="273.15"', "V/K": 'kg="1" m="2" s="-3" A="-1" K="-1"'}


def fmu_xml(model: str, variables: list[tuple], units: dict[str, str] | None = None, me: bool = False) -> str:
    """An FMI 2.0 modelDescription: ``variables`` are (name, causality, unit, relative, start, depends_on)."""
    used = {v[2] for v in variables if v[2]}
    bases = {**{n: b for n, b in BASE_UNITS.items() if n in used}, **(units or {})}
    definitions = "".join(f'<Unit name="{n}"><BaseUnit {b}/></Unit>' if b is not None else f'<Unit name="{n}"/>'
                          for n, b in bases.items())
    scalar, outputs = [], []
    index = {v[0]: k + 1 for k, v in enumerate(variables)}
    for k, (name, causality, unit, relative, start, depends) in enumerate(variables):
        variability = "fixed" if causality == "parameter" else "continuous"
        attributes = (f' unit="{unit}"' if unit else "") + (' relativeQuantity="true"' if relative else "")
        attributes += f' start="{start!r}"' if start is not None else ""
        initial = ' initial="exact"' if causality == "local" else ""
        scalar.append(f'<ScalarVariable name="{name}" valueReference="{k}" causality="{causality}" '
                      f'variability="{variability}"{initial}><Real{attributes}/></ScalarVariable>')
        if causality == "output":
            deps = " ".join(str(index[d]) for d in depends)
            outputs.append(f'<Unknown index="{k + 1}" dependencies="{deps}"/>')
    exchange = f'<ModelExchange modelIdentifier="{model}"/>' if me else ""
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="{model}" '
            f'guid="{{{model}}}" generationTool="by hand" variableNamingConvention="flat" '
            f'numberOfEventIndicators="0"><CoSimulation modelIdentifier="{model}"/>{exchange}'
            f'{f"<UnitDefinitions>{definitions}</UnitDefinitions>" if definitions else ""}<ModelVariables>{"".join(scalar)}</ModelVariables>'
            f'<ModelStructure><Outputs>{"".join(outputs)}</Outputs></ModelStructure></fmiModelDescription>')


def fmu_bytes(model: str, variables: list[tuple], units: dict[str, str] | None = None, me: bool = False) -> bytes:
    """A .fmu archive of the modelDescription and an empty binary (never loaded: the stand-ins step it)."""
    import io

    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as zf:
        zf.writestr("modelDescription.xml", fmu_xml(model, variables, units, me))
        zf.writestr(f"binaries/{_platform(2)}/{model}{_library_suffix()}", b"")
    return buffer.getvalue()


#: Amp: torque = gain * (command - feedback) + bias, by its formula below; torque depends on both inputs.
AMP = [("command", "input", "V", False, 0.0, ()), ("feedback", "input", None, False, 0.0, ()),
       ("gain", "parameter", "N.m/V", False, 1.0, ()), ("bias", "parameter", "N.m", False, 0.0, ()),
       ("torque", "output", "N.m", False, None, ("command", "feedback"))]
#: Plate: a thermal stage; its outputs are states (no direct dependency on tau).
PLATE = [("tau", "input", "N.cm", False, 0.0, ()), ("pos", "output", "mm", False, None, ()),
         ("T", "output", "degC", False, None, ()), ("dT", "output", "degC", True, None, ()),
         ("T_set", "local", "degC", False, 20.0, ())]
#: Sensor: reading [mV, declared by the SSD: no unit in the FMU] = T_in + dT_in.
SENSOR = [("T_in", "input", "K", False, 0.0, ()), ("dT_in", "input", "K", True, 0.0, ()),
          ("scale", "parameter", "V/K", False, 1.0, ()), ("offset_K", "parameter", "K", True, 0.0, ()),
          ("reading", "output", None, False, None, ("T_in", "dT_in"))]
FMUS = {"Amp.fmu": fmu_bytes("Amp", AMP), "Plate.fmu": fmu_bytes("Plate", PLATE),
        "Sensor.fmu": fmu_bytes("Sensor", SENSOR, me=True)}

LAWS = {"Amp": Archive([v[0] for v in AMP], lambda t, i: {"torque": 3.0 * (i["command"] - i["feedback"]) + t},
                       {"torque": 0.5}),
        "Plate": Archive([v[0] for v in PLATE], lambda t, i: {"pos": 2.0 * i["tau"] + t, "T": 20.0 + 0.1 * i["tau"],
                                                              "dT": 0.05 * i["tau"] - t, "travel": 0.5 * i["tau"]},
                         {"pos": 1.5, "T": 25.0, "dT": 0.75, "travel": 2.0}),
        "Sensor": Archive([v[0] for v in SENSOR], lambda t, i: {"reading": i["T_in"] - 4.0 * i["dT_in"] + t},
                          {"reading": -2.0})}


def stand_in(archive, inputs, outputs, instance_name):
    return Formula(LAWS[archive.model_description.modelName], inputs, outputs, instance_name)


# -- the system: sensor, plate, amp listed backwards; sensor -> amp closes a loop -----------------------------

def connector(name: str, kind: str, unit: str | None = None, type_: str = "Real") -> str:
    unit_attr = f' unit="{unit}"' if unit else ""
    return f'<ssd:Connector name="{name}" kind="{kind}"><ssc:{type_}{unit_attr}/></ssd:Connector>'


def connection(start: str, end: str, factor: float | None = None, offset: float | None = None) -> str:
    def ends(text: str, side: str) -> str:
        element, _, name = text.rpartition(".")
        return (f'{side}Element="{element}" ' if element else "") + f'{side}Connector="{name}"'

    linear = ""
    if factor is not None or offset is not None:
        linear = ("<ssc:LinearTransformation" + (f' factor="{factor!r}"' if factor is not None else "")
                  + (f' offset="{offset!r}"' if offset is not None else "") + "/>")
    return f'<ssd:Connection {ends(start, "start")} {ends(end, "end")}>{linear}</ssd:Connection>'


def parameter(name: str, value, unit: str | None = None, type_: str = "Real") -> str:
    unit_attr = f' unit="{unit}"' if unit else ""
    return f'<ssv:Parameter name="{name}"><ssv:{type_} value="{value}"{unit_attr}/></ssv:Parameter>'


def parameter_set(name: str, *parameters: str) -> str:
    return (f'<ssv:ParameterSet version="1.0" name="{name}"><ssv:Parameters>{"".join(parameters)}'
            '</ssv:Parameters></ssv:ParameterSet>')


def inline(*parameters: str, prefix: str = "") -> str:
    prefix_attr = f' prefix="{prefix}"' if prefix else ""
    return (f'<ssd:ParameterBinding{prefix_attr}><ssd:ParameterValues>{parameter_set("inline", *parameters)}'
            '</ssd:ParameterValues></ssd:ParameterBinding>')


SYSTEM_CONNECTORS = [connector("command", "input", "mV"), connector("gain_setting", "parameter", "N.m/V"),
                     connector("position", "output", "m"), connector("temperature", "output", "degF"),
                     connector("rise", "output", "K"), connector("rise_F", "output", "degF"),
                     connector("reading", "output", "V")]
CONNECTIONS = [connection("command", "amp.command", 0.5, 0.25),      # mV -> V first, then x 0.5 + 0.25
               connection("gain_setting", "amp.gain", 3.0, 0.5),
               connection("amp.torque", "plate.tau"),                # N.m -> N.cm
               connection("plate.T", "sensor.T_in", 2.0, 1.0),       # degC -> K (absolute), then x 2 + 1
               connection("plate.dT", "sensor.dT_in"),               # degC -> K, a difference: x 1
               connection("sensor.reading", "amp.feedback", -1.0),   # mV -> no unit: the transformation alone
               connection("plate.pos", "position"), connection("plate.T", "temperature"),
               connection("plate.dT", "rise"), connection("plate.dT", "rise_F", offset=0.5),
               connection("sensor.reading", "reading")]
UNITS = ('<ssc:Unit name="mV"><ssc:BaseUnit kg="1" m="2" s="-3" A="-1" factor="0.001"/></ssc:Unit>'
         '<ssc:Unit name="degF"><ssc:BaseUnit K="1" factor="0.5555555555555556" offset="255.37222222222223"/>'
         '</ssc:Unit><ssc:Unit name="degC"><ssc:BaseUnit K="1" offset="273.15"/></ssc:Unit>'
         '<ssc:Unit name="bare"/>')


def ssd(connectors=None, connections=None, system_bindings: str = "", components: str | None = None,
        version: str = "1.0", experiment: str = '<ssd:DefaultExperiment startTime="0.5" stopTime="2.5"/>',
        units: str = UNITS, system_name: str = "drive") -> str:
    if components is None:
        components = (
            '<ssd:Component name="sensor" source="resources/Sensor.fmu" implementation="ModelExchange">'
            f'<ssd:Connectors>{connector("reading", "output", "mV")}{connector("T_in", "input")}</ssd:Connectors>'
            f'<ssd:ParameterBindings>{inline(parameter("scale", 250.0, "mV/K"), parameter("offset_K", 9.0, "degF"))}'
            '</ssd:ParameterBindings></ssd:Component>'
            '<ssd:Component name="plate" type="application/x-fmu-sharedlibrary" source="resources/Plate.fmu" '
            'implementation="CoSimulation"/>'
            '<ssd:Component name="amp" source="resources/Amp.fmu"/>')
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NAMESPACES} '
            f'version="{version}" name="bench">'
            f'<ssd:System name="{system_name}"><ssd:Connectors>{"".join(SYSTEM_CONNECTORS if connectors is None else connectors)}'
            f'</ssd:Connectors><ssd:ParameterBindings>{system_bindings}</ssd:ParameterBindings>'
            f'<ssd:Elements>{components}</ssd:Elements>'
            f'<ssd:Connections>{"".join(CONNECTIONS if connections is None else connections)}</ssd:Connections>'
            f'</ssd:System><ssd:Units>{units}</ssd:Units>{experiment}</ssd:SystemStructureDescription>')


SSV = ('<?xml version="1.0" encoding="UTF-8"?>\n'
       f'<ssv:ParameterSet {NAMESPACES} version="1.0" name="tuning"><ssv:Parameters>'
       f'{parameter("bias", 5.0, "N.cm")}{parameter("gain", 2.0)}</ssv:Parameters></ssv:ParameterSet>')
BINDINGS = ('<ssd:ParameterBinding source="resources/tuning.ssv" prefix="amp."/>'
            + inline(parameter("gain_setting", 40.0, "N.cm/V"), parameter("plate.T_set", 300.0, "K")))


def write_ssp(path: Path, text: str, extra: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("SystemStructure.ssd", text)
        zf.writestr("resources/tuning.ssv", SSV)
        for name, data in {**FMUS, **(extra or {})}.items():
            zf.writestr(f"resources/{name}", data)
    return path


def write_ssd(folder: Path, text: str) -> Path:
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    (folder / "resources" / "tuning.ssv").write_text(SSV)
    for name, data in FMUS.items():
        (folder / "resources" / name).write_bytes(data)
    (folder / "bench.ssd").write_text(text)
    return folder / "bench.ssd"


@pytest.fixture
def bench(tmp_path) -> Path:
    return write_ssp(tmp_path / "bench.ssp", ssd(system_bindings=BINDINGS))


# -- the connections' maps ------------------------------------------------------------------------------------

def test_each_connection_converts_its_unit_first_then_applies_its_linear_transformation(bench):
    with SspSystem(bench) as system:
        (command,) = system.inputs["command"]
        assert command[:2] == ("amp", "command")
        # 1 mV = 1e-3 V, then x 0.5 + 0.25 (in volts, the end's unit)
        assert command[2] == Affine(0.5 * 1e-3, 0.25)
        couplings = {(c.source_fmu, c.source_variable, c.target_fmu, c.target_variable): c.affine
                     for c in system.couplings}
        assert couplings[("amp", "torque", "plate", "tau")] == Affine(100.0, 0.0)
        # degC -> K: T + 273.15, then x 2 + 1
        t_in = couplings[("plate", "T", "sensor", "T_in")]
        assert (t_in.gain, t_in.offset) == pytest.approx((2.0, 2.0 * ZERO_C_K + 1.0), rel=1e-15, abs=0)
        assert couplings[("plate", "dT", "sensor", "dT_in")] == Affine(1.0, 0.0)  # a difference: no offset
        assert couplings[("sensor", "reading", "amp", "feedback")] == Affine(-1.0, 0.0)
        outputs = {name: (fmu, variable, affine) for name, (fmu, variable, affine) in system.outputs.items()}
        assert outputs["position"] == ("plate", "pos", Affine(1e-3, 0.0))
        fmu, variable, temperature = outputs["temperature"]
        assert (fmu, variable) == ("plate", "T")
        assert temperature.gain == pytest.approx(F_PER_K, rel=1e-15, abs=0)
        assert temperature.offset == pytest.approx(32.0, rel=1e-13, abs=0)  # 0 degC = 32 degF
        assert outputs["rise"][2] == Affine(1.0, 0.0)
        rise_f = outputs["rise_F"][2]
        assert (rise_f.gain, rise_f.offset) == pytest.approx((F_PER_K, 0.5), rel=1e-15, abs=0)
        assert outputs["reading"][2] == Affine(1e-3, 0.0)  # mV (the SSD's component connector) -> V
        assert system.parameter_routes == {"gain_setting": [("amp", "gain", Affine(3.0, 0.5))]}


def test_a_system_connector_is_a_relative_quantity_when_its_component_variables_are(bench):
    """The bug fixed here: every system connector was absolute, so a temperature difference in degF or degC read
    by a plant file got the unit's offset added (459.67 degF, 273.15 K)."""
    from cosim.plants.plantfile.variables import raw_to_si

    with SspSystem(bench) as system:
        relative = {name: system.variables[name].relative_quantity for name in
                    ("command", "gain_setting", "position", "temperature", "rise", "rise_F", "reading")}
        assert relative == {"command": False, "gain_setting": False, "position": False, "temperature": False,
                            "rise": True, "rise_F": True, "reading": False}
        rise_si, _ = raw_to_si(system, system.variables["rise_F"], "here", None, None)
        assert (rise_si.gain, rise_si.offset) == pytest.approx((1.0 / F_PER_K, 0.0), rel=1e-15, abs=0)
        temperature_si, _ = raw_to_si(system, system.variables["temperature"], "here", None, None)
        assert (temperature_si.gain, temperature_si.offset) == pytest.approx((1.0 / F_PER_K, ZERO_F_K), rel=1e-14,
                                                                             abs=0)


def test_a_connector_joined_to_absolute_and_relative_variables_is_absolute(tmp_path):
    connections = [*CONNECTIONS, connection("plate.T", "rise_F")]
    with SspSystem(write_ssp(tmp_path / "mixed.ssp", ssd(connections=connections[:9] + connections[10:]))) as system:
        assert system.variables["rise_F"].relative_quantity is False
        assert system.variables["rise"].relative_quantity is True


def test_the_system_variables_are_its_connectors_then_the_components_parameters_and_outputs(bench):
    with SspSystem(bench) as system:
        names = list(system.variables)
        assert names[:7] == ["command", "gain_setting", "position", "temperature", "rise", "rise_F", "reading"]
        assert names[7:] == ["sensor.scale", "sensor.offset_K", "sensor.reading", "plate.pos", "plate.T",
                             "plate.dT", "amp.gain", "amp.bias", "amp.torque"]
        command, gain_setting = system.variables["command"], system.variables["gain_setting"]
        assert (command.causality, command.variability, command.unit, command.type) == (
            "input", "continuous", "mV", "Real")
        assert (gain_setting.causality, gain_setting.variability) == ("parameter", "fixed")
        assert system.variables["position"].causality == "output"
        assert command.description == "connector of system drive"
        assert system.variables["plate.dT"].relative_quantity and system.variables["plate.dT"].name == "plate.dT"
        assert system.variable("amp.bias").unit == "N.m"
        with pytest.raises(VariableError, match=r"no parameter named 'amp.bais'\. Did you mean 'amp.bias'"):
            system.variable("amp.bais", "parameter")
        with pytest.raises(VariableError, match=r"has no variable named 'zzz'\. `cosim info"):
            system.variable("zzz")


def test_parameter_values_are_converted_into_each_variables_unit(bench):
    with SspSystem(bench) as system:
        values = system.parameters
        # the .ssv under prefix "amp.": 5 N.cm = 0.05 N.m; 2.0 without a unit as it is
        assert values["amp"]["bias"] == pytest.approx(0.05, rel=1e-15, abs=0)
        # the parameter connector: 40 N.cm/V = 0.4 N.m/V, then its connection x 3 + 0.5; it comes after the .ssv
        assert values["amp"]["gain"] == pytest.approx(3.0 * 0.4 + 0.5, rel=1e-15, abs=0)
        # a local variable with an exact start value: 300 K = 26.85 degC
        assert values["plate"] == {"T_set": pytest.approx(300.0 - ZERO_C_K, rel=1e-13, abs=0)}
        # the component's own inline set: 250 mV/K = 0.25 V/K; 9 degF on a relative K: 5 K, no offset
        assert values["sensor"] == {"scale": pytest.approx(0.25, rel=1e-15, abs=0),
                                    "offset_K": pytest.approx(5.0, rel=1e-15, abs=0)}


def test_the_components_step_along_the_connections_and_the_loop_is_late_on_the_state_output(bench):
    with SspSystem(bench) as system:
        # amp is fed by the system input; plate's outputs are states: plate -> sensor is the late link
        assert system.order == ["sensor", "amp", "plate"]
        assert system.late == ["plate.T -> sensor.T_in", "plate.dT -> sensor.dT_in"]
        assert system.describe()["order"] == ["sensor", "amp", "plate"]
        assert system.describe()["late_connections"] == system.late


def by_hand(commands_mV, t0_s, h_s):
    """Each component's received inputs and the system's outputs, row by row, from SSP's formulas."""
    torque, pos, T, dT, reading = 0.5, 1.5, 25.0, 0.75, -2.0   # the stand-ins' values before the first step
    rows, received = [], {"sensor": [], "amp": [], "plate": []}
    for n, command in enumerate(commands_mV):
        t_end = t0_s + (n + 1) * h_s
        rows.append([pos * 1e-3, T * F_PER_K + 32.0, dT, dT * F_PER_K + 0.5, reading * 1e-3, torque])
        sent = {"T_in": 2.0 * (T + ZERO_C_K) + 1.0, "dT_in": dT}          # plate at t: one step late
        received["sensor"].append(sent)
        reading = sent["T_in"] - 4.0 * sent["dT_in"] + t_end
        sent = {"command": 0.5 * command * 1e-3 + 0.25, "feedback": -reading}  # sensor at t + h
        received["amp"].append(sent)
        torque = 3.0 * (sent["command"] - sent["feedback"]) + t_end
        sent = {"tau": 100.0 * torque}
        received["plate"].append(sent)
        pos, T, dT = 2.0 * sent["tau"] + t_end, 20.0 + 0.1 * sent["tau"], 0.05 * sent["tau"] - t_end
    return np.array(rows), received


def test_a_system_plant_steps_its_components_by_the_formulas_of_ssp(bench):
    commands = np.array([[120.0], [-40.0], [7.5], [0.0], [300.0]])
    t0_s, h_s = 0.25, 0.01
    with SspSystem(bench) as system:
        plant = make_instance(stand_in, system, ["command"],
                              ["position", "temperature", "rise", "rise_F", "reading", "amp.torque"], "drive")
        assert isinstance(plant, SystemPlant) and plant.instance_name == "drive"
        block = drive(plant, commands, t0_s, h_s)
        expected, received = by_hand(commands[:, 0], t0_s, h_s)
        np.testing.assert_allclose(block[:, 2:], expected, rtol=1e-13, atol=0)
        slaves = {s.name: s for s in plant._inner.slaves}
        for name, sent in received.items():
            got = [inputs for _, inputs in slaves[name].received]
            assert [t for t, _ in slaves[name].received] == pytest.approx(t0_s + h_s * np.arange(5), rel=1e-15)
            for mine, theirs in zip(got, sent):
                assert mine == pytest.approx(theirs, rel=1e-13, abs=0), name
        assert slaves["amp"].started[2] == {"bias": pytest.approx(0.05, rel=1e-15), "gain": pytest.approx(1.7)}
        assert plant.describe()["instance"] == "drive" and plant.describe()["order"] == ["sensor", "amp", "plate"]
        plant.close()
        assert all(s.closed for s in slaves.values())


def test_start_parameters_on_a_parameter_connector_go_through_its_connection(bench):
    with SspSystem(bench) as system:
        plant = SystemPlant(system, ["command"], ["position"], "drive", stand_in)
        plant.start(0.0, 1.0, {"gain_setting": 0.25, "amp.bias": 0.125, "plate.T_set": 30.0})
        slaves = {s.name: s for s in plant._inner.slaves}
        assert slaves["amp"].started == (0.0, 1.0, {"gain": 3.0 * 0.25 + 0.5, "bias": 0.125})
        assert slaves["plate"].started[2] == {"T_set": 30.0}
        assert slaves["sensor"].started[2] == {"scale": pytest.approx(0.25, rel=1e-15), "offset_K": pytest.approx(5.0)}
        plant.set_value("amp.bias", 0.5)
        assert slaves["amp"].changed == [("bias", 0.5)]
        plant.start(0.0, 1.0, {"gain_setting": 2})  # an integer is passed as given
        assert slaves["amp"].started[2]["gain"] == 2


def test_a_component_output_is_read_as_component_variable_and_an_unconnected_output_is_refused(bench):
    with SspSystem(bench) as system:
        plant = SystemPlant(system, ["command"], ["plate.dT", "sensor.reading"], "drive", stand_in)
        block = drive(plant, np.array([[0.0], [0.0]]), 0.0, 0.1)
        assert block[0, 2:].tolist() == [0.75, -2.0]  # raw, without conversion
        with pytest.raises(VariableError, match="the system output 'nothing.x' is connected to no component"):
            SystemPlant(system, ["command"], ["nothing.x"], "drive", stand_in)


def test_make_instance_passes_an_fmu_archive_to_the_factory():
    made = make_instance(lambda archive, **kw: (archive, kw), "an archive", ["u"], ["y"], "a")
    assert made == ("an archive", {"inputs": ["u"], "outputs": ["y"], "instance_name": "a"})


def test_what_the_system_says_of_itself(bench, tmp_path):
    with SspSystem(bench) as system:
        assert (system.fmi_major, system.fmi_version) == (2, "SSP 1.0")
        assert system.can_instantiate_once_only is False
        md = system.model_description
        assert (md.modelName, md.generationTool, md.guid) == ("drive", "SSP 1.0", "")
        assert (md.defaultExperiment.startTime, md.defaultExperiment.stopTime) == (0.5, 2.5)
        assert system.components["sensor"].interface == "me"   # implementation = ModelExchange
        assert system.components["plate"].interface == "cs"
        assert system.components["amp"].interface == "cs"     # any: Co-Simulation where there is one
        described = system.describe()
        assert described["file"] == str(bench) and described["ssp_version"] == "1.0"
        assert described["system"] == "drive" and list(described["components"]) == ["sensor", "plate", "amp"]
        assert system.unit_definitions["degC"] == {"kg": 0, "m": 0, "s": 0, "A": 0, "K": 1, "mol": 0, "cd": 0,
                                                   "rad": 0, "factor": 1.0, "offset": 273.15}
        folder = system._folder
        assert sorted(p.name for p in folder.iterdir()) == ["0_Sensor.fmu", "1_Plate.fmu", "2_Amp.fmu"]
    assert not folder.exists()
    bare = write_ssp(tmp_path / "bare.ssp", ssd(experiment=""))
    with SspSystem(bare) as system:
        assert system.model_description.defaultExperiment is None


def test_a_bare_ssd_beside_its_resources_gives_the_same_system(bench, tmp_path):
    with SspSystem(write_ssd(tmp_path / "bare", ssd(system_bindings=BINDINGS))) as bare, SspSystem(bench) as archived:
        assert bare.parameters == archived.parameters and bare.order == archived.order
        assert bare.inputs == archived.inputs and bare.outputs == archived.outputs


# -- the reader ---------------------------------------------------------------------------------------------

def test_the_reader_reads_units_experiment_types_and_values(tmp_path):
    values = inline(parameter("n", 7, "mm", type_="Integer"), parameter("on", "true", type_="Boolean"),
                    parameter("off", "0", type_="Boolean"), parameter("label", "x1", type_="String"),
                    parameter("k", "2.5e-3", "mV", type_="Float64"), prefix="amp.")
    text = ssd(connectors=[connector("count", "input", type_="Int32"), connector("flag", "output", type_="Boolean"),
                           connector("untyped", "input").replace("<ssc:Real/>", "")],
               connections=[], system_bindings=values, version="2.0")
    structure = read_ssp(write_ssp(tmp_path / "r.ssp", text))
    assert (structure.version, structure.name, structure.file) == ("2.0", "bench", tmp_path / "r.ssp")
    assert structure.default_experiment == {"startTime": 0.5, "stopTime": 2.5}
    assert structure.units["bare"] == {"kg": 0, "m": 0, "s": 0, "A": 0, "K": 0, "mol": 0, "cd": 0, "rad": 0,
                                       "factor": 1.0, "offset": 0.0}
    assert structure.units["mV"] == {"kg": 1, "m": 2, "s": -3, "A": -1, "K": 0, "mol": 0, "cd": 0, "rad": 0,
                                     "factor": 0.001, "offset": 0.0}
    assert structure.units["degF"]["offset"] == 255.37222222222223
    root = structure.root
    assert [(c.name, c.kind, c.type, c.unit) for c in root.connectors] == [
        ("count", "input", "Integer", None), ("flag", "output", "Boolean", None), ("untyped", "input", None, None)]
    (values_set,) = root.parameter_sets
    assert values_set.name == "inline" and values_set.where == "system 'drive', parameter binding (inline)"
    assert [(p.name, p.type, p.value, p.unit) for p in values_set.parameters] == [
        ("amp.n", "Integer", 7, None), ("amp.on", "Boolean", True, None), ("amp.off", "Boolean", False, None),
        ("amp.label", "String", "x1", None), ("amp.k", "Real", 2.5e-3, "mV")]
    sensor, plate, amp = root.components
    assert (sensor.name, sensor.source, sensor.implementation) == ("sensor", "resources/Sensor.fmu", "ModelExchange")
    assert [(c.name, c.kind, c.type, c.unit) for c in sensor.connectors] == [("reading", "output", "Real", "mV"),
                                                                            ("T_in", "input", "Real", None)]
    assert sensor.parameter_sets[0].where == "component drive.sensor, parameter binding (inline)"
    assert (plate.implementation, amp.implementation, amp.connectors, amp.parameter_sets) == (
        "CoSimulation", "any", (), ())
    assert root.find("drive") is root and root.find("nope") is None and root.all_systems() == [root]


def test_the_connections_default_to_the_identity(tmp_path):
    connections = [connection("command", "amp.command").replace("<ssd:Connection ", '<ssd:Connection '
                                                                'suppressUnitConversion="false" '),
                   connection("amp.torque", "plate.tau", 2.0),
                   connection("plate.pos", "position", offset=-1.5)]
    structure = read_ssp(write_ssp(tmp_path / "c.ssp", ssd(connections=connections)))
    got = [(c.start_element, c.start_connector, c.end_element, c.end_connector, c.factor, c.offset)
           for c in structure.root.connections]
    assert got == [(None, "command", "amp", "command", 1.0, 0.0), ("amp", "torque", "plate", "tau", 2.0, 0.0),
                   ("plate", "pos", None, "position", 1.0, -1.5)]
    assert structure.default_experiment == {"startTime": 0.5, "stopTime": 2.5}
    only_stop = read_ssp(write_ssp(tmp_path / "e.ssp", ssd(experiment='<ssd:DefaultExperiment stopTime="4"/>')))
    assert only_stop.default_experiment == {"stopTime": 4.0}
    assert read_ssp(write_ssp(tmp_path / "n.ssp", ssd(experiment=""))).default_experiment == {}



BARE = (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NAMESPACES} version="1.0">'
        '<ssd:System><ssd:Connectors><ssd:Connector><!-- no name, kind or namespaced type --><Real unit="m"/>'
        '</ssd:Connector></ssd:Connectors><ssd:ParameterBindings><ssd:ParameterBinding prefix="amp."/>'
        '<ssd:ParameterBinding prefix="amp."><ssd:ParameterValues><ssv:ParameterSet version="1.0"><ssv:Parameters>'
        '<ssv:Parameter><Other/><ssv:Real value="1.5"/></ssv:Parameter>'
        '<ssv:Parameter name="n"><Integer value="3"/></ssv:Parameter>'
        '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>'
        '<ssd:Elements><ssd:Component source="resources/Amp.fmu"/></ssd:Elements>'
        '<ssd:Connections><ssd:Connection/></ssd:Connections></ssd:System></ssd:SystemStructureDescription>')


def test_attributes_left_out_take_their_defaults(tmp_path):
    """Names, kinds and connectors left out read as empty; a type element counts by its local name in a parameter
    (any namespace) and only in the ssc namespace on a connector; comments are skipped."""
    from cosim.plants.ssp.reader import Component, Connection, Connector, Parameter, ParameterSet

    structure = read_ssp(write_ssp(tmp_path / "bare.ssp", BARE))
    root = structure.root
    assert (structure.name, root.name, root.path) == ("", "", "")
    assert root.connectors == (Connector("", "", None, None),)
    assert root.parameter_sets == (ParameterSet("", "system '', parameter binding (inline)",
                                                (Parameter("amp.", "Real", 1.5, None),
                                                 Parameter("amp.n", "Integer", 3, None))),)
    assert root.components == (Component("", "resources/Amp.fmu", "any", (), ()),)
    assert root.connections == (Connection(None, "", None, "", 1.0, 0.0),)


def test_a_resource_may_have_a_colon_after_its_first_folder(tmp_path):
    text = ssd(system_bindings=BINDINGS.replace("resources/tuning.ssv", "resources/a:b.ssv"))
    structure = read_ssp(write_ssp(tmp_path / "colon.ssp", text, {"a:b.ssv": SSV.encode()}))
    assert [p.name for p in structure.root.parameter_sets[0].parameters] == ["amp.bias", "amp.gain"]


def nested_text() -> str:
    inner = ssd(system_name="inner")
    inner_system = inner[inner.index("<ssd:System "):inner.index("</ssd:System>") + len("</ssd:System>")]
    middle = f'<ssd:System name="middle"><ssd:Elements>{inner_system}</ssd:Elements></ssd:System>'
    return ssd(connectors=[], connections=[], components=middle)


def test_nested_systems_are_found_by_their_dotted_path_and_a_parent_is_refused(tmp_path):
    path = write_ssp(tmp_path / "nested.ssp", nested_text())
    root = read_ssp(path).root
    assert [s.path for s in root.all_systems()] == ["drive", "drive.middle", "drive.middle.inner"]
    inner = root.find("drive.middle.inner")
    assert inner is not None and inner.name == "inner" and len(inner.components) == 3
    assert root.find("middle.inner") is inner and root.find("middle") is root.systems[0]
    assert root.find("drive.nope") is None
    with SspSystem(path, "drive.middle.inner") as system:
        assert system.system == inner and system.order == ["sensor", "amp", "plate"]
    with pytest.raises(ConfigError, match=r"system 'drive.middle' contains the sub-system\(s\) inner, which cosim "
                                          r"does not flatten"):
        SspSystem(path, "middle")
    with pytest.raises(ConfigError, match=r"no system 'outer'; it has drive, drive.middle, drive.middle.inner"):
        SspSystem(path, "outer")


def _ssp_with(tmp_path, text, name="x.ssp", **extra) -> Path:
    return write_ssp(tmp_path / name, text, extra or None)


REFUSED = [
    (lambda t: t.replace("<ssd:Elements>", '<ssd:Elements><ssd:SignalDictionaryReference name="sd" '
                         'dictionary="d"/>'), r"system 'drive', element 'sd': a signal dictionary reference is not "
     r"supported by cosim; the system would compute something else without it, so it is refused rather than ignored"),
    (lambda t: t.replace("<ssd:Elements>", '<ssd:Elements><ssd:Annotation name="odd"/>'),
     r"element 'odd': an element of type Annotation is not supported"),
    (lambda t: t.replace('type="application/x-fmu-sharedlibrary" source="resources/Plate.fmu"',
                         'type="application/x-ssp-package" source="resources/Plate.fmu"'),
     r"component drive.plate: a component of type 'application/x-ssp-package' \(cosim runs FMU components, "
     r"application/x-fmu-sharedlibrary\) is not supported"),
    (lambda t: t.replace('endConnector="tau">', 'endConnector="tau"><ssc:IntegerMappingTransformation/>'),
     r"system 'drive', connection amp.torque -> plate.tau: a IntegerMappingTransformation is not supported"),
    (lambda t: t.replace("<ssd:Elements>", '<ssd:Elements><Loose name="odd"/>'),
     r"system 'drive', element 'odd': an element of type Loose is not supported"),
    (lambda t: t.replace("</ssd:Connections>", "</ssd:Connections><ssd:SignalDictionaries/>"),
     r"system 'drive': a signal dictionary \(ssd:SignalDictionaries\) is not supported"),
    (lambda t: t.replace('<ssd:ParameterBinding source="resources/tuning.ssv" prefix="amp."/>',
                         '<ssd:ParameterBinding source="resources/tuning.ssv"><ssd:ParameterMapping/>'
                         '</ssd:ParameterBinding>'),
     r"system 'drive', parameter binding resources/tuning.ssv: an SSM parameter mapping \(ssd:ParameterMapping\)"),
    (lambda t: t.replace('startConnector="command" endElement="amp" endConnector="command">',
                         'startConnector="command" endElement="amp" endConnector="command" '
                         'suppressUnitConversion="true">'),
     r"connection \(system\).command -> amp.command: suppressUnitConversion=\"true\" is not supported"),
    (lambda t: t.replace('startConnector="command" endElement="amp" endConnector="command">',
                         'startConnector="command" endElement="amp" endConnector="command" '
                         'suppressUnitConversion="1">'), r"suppressUnitConversion=\"true\" is not supported"),
    (lambda t: t.replace('<ssd:ParameterBinding source="resources/tuning.ssv" prefix="amp."/>',
                         '<ssd:ParameterBinding type="application/x-other" source="resources/tuning.ssv"/>'),
     r"parameter binding resources/tuning.ssv: a parameter binding of type 'application/x-other' is not supported"),
    (lambda t: t.replace(parameter("scale", 250.0, "mV/K"), parameter("scale", "AA==", type_="Binary")),
     r"component drive.sensor, parameter binding \(inline\), parameter 'scale': a Binary parameter value"),
    (lambda t: t.replace(parameter("scale", 250.0, "mV/K"), parameter("scale", "High", type_="Enumeration")),
     r"parameter 'scale': an Enumeration parameter value \(by name\) is not supported"),
]


@pytest.mark.parametrize("edit, message", REFUSED)
def test_what_cosim_does_not_apply_is_refused_with_its_place(tmp_path, edit, message):
    path = _ssp_with(tmp_path, edit(ssd(system_bindings=BINDINGS)))
    with pytest.raises(ConfigError, match=message) as info:
        read_ssp(path)
    assert str(info.value).startswith(f"{path}: ")


MALFORMED = [
    (lambda t: t.replace('implementation="ModelExchange"', 'implementation="Both"'),
     r"component drive.sensor: implementation = 'Both'; SSP allows any, CoSimulation, ModelExchange"),
    (lambda t: t.replace('source="resources/Amp.fmu"', 'source=""'),
     r"component drive.amp has no source \(the FMU file it runs\)"),
    (lambda t: t.replace('version="1.0" name="bench"', 'version="3.0" name="bench"'),
     r"SSD version '3.0'; cosim reads SSP 1.0 and 2.0"),
    (lambda t: t.replace('version="1.0" name="bench"', 'name="bench"'), r"SSD version ''; cosim reads"),
    (lambda t: t.replace("<ssd:System ", "<ssd:Other ").replace("</ssd:System>", "</ssd:Other>"),
     r"the SSD has no ssd:System"),
    (lambda t: t.replace("</ssd:Units>", "</ssd:Units"), r"the system structure is not well-formed XML"),
    (lambda t: t.replace("ssd:SystemStructureDescription", "ssd:Description"),
     r"not an SSP system structure description \(root element "
     r"'\{http://ssp-standard.org/SSP1/SystemStructureDescription\}Description', expected "
     r"ssd:SystemStructureDescription\)"),
    (lambda t: t.replace(parameter("scale", 250.0, "mV/K"), '<ssv:Parameter name="scale"><ssv:Complex/>'
                         '</ssv:Parameter>'),
     r"component drive.sensor, parameter binding \(inline\): parameter 'scale' has no value of a known type"),
    (lambda t: t.replace("resources/tuning.ssv", "resources/missing.ssv"),
     r"parameter binding resources/missing.ssv refers to 'resources/missing.ssv', which is not in the archive"),
    (lambda t: t.replace("resources/tuning.ssv", "../tuning.ssv"),
     r"refers to '../tuning.ssv', outside the system's resources; cosim reads resources inside the .ssp archive"),
    (lambda t: t.replace("resources/tuning.ssv", "/etc/tuning.ssv"), r"refers to '/etc/tuning.ssv', outside"),
    (lambda t: t.replace("resources/tuning.ssv", "file:tuning.ssv"), r"refers to 'file:tuning.ssv', outside"),
    (lambda t: t.replace("resources/tuning.ssv", "resources/Amp.fmu"),
     r"parameter binding resources/Amp.fmu: not well-formed XML"),
    (lambda t: t.replace("resources/tuning.ssv", "resources/Bad.ssv"),
     r"parameter binding resources/Bad.ssv: not an SSV parameter set \(root "
     r"'\{http://ssp-standard.org/SSP1/SystemStructureParameterValues\}Parameters'\)"),
]


@pytest.mark.parametrize("edit, message", MALFORMED)
def test_a_malformed_file_is_refused_with_what_is_wrong(tmp_path, edit, message):
    bad = f'<ssv:Parameters {NAMESPACES}/>'.encode()
    path = _ssp_with(tmp_path, edit(ssd(system_bindings=BINDINGS)), **{"Bad.ssv": bad})
    with pytest.raises(ConfigError, match=message) as info:
        read_ssp(path)
    assert str(info.value).startswith(f"{path}: ")


def test_a_file_that_is_not_there_or_not_an_ssd_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"SSP file .*nope.ssp does not exist \(give a .ssp archive or a .ssd"):
        read_ssp(tmp_path / "nope.ssp")
    empty = tmp_path / "empty.ssp"
    with zipfile.ZipFile(empty, "w") as zf:
        zf.writestr("other.txt", "")
    with pytest.raises(ConfigError, match=r"the archive refers to 'SystemStructure.ssd', which is not in the "
                                          r"archive"):
        read_ssp(empty)
    folder = tmp_path / "bare"
    ssd_file = write_ssd(folder, ssd(system_bindings=BINDINGS.replace("tuning.ssv", "gone.ssv")))
    with pytest.raises(ConfigError, match=r"refers to 'resources/gone.ssv', which is not in its folder"):
        read_ssp(ssd_file)
    named = write_ssp(tmp_path / "named.ssp", "")
    with zipfile.ZipFile(named, "a") as zf:
        zf.writestr("Other.ssd", ssd(version="2.0"))
    assert read_ssp(named, "Other.ssd").version == "2.0"


def test_an_inline_binding_without_values_binds_nothing(tmp_path):
    empty = '<ssd:ParameterBinding prefix="amp."/>'
    with SspSystem(write_ssp(tmp_path / "e.ssp", ssd(system_bindings=empty))) as system:
        assert system.system.parameter_sets == ()
        assert system.parameters == {"sensor": {"scale": 0.25, "offset_K": pytest.approx(5.0, rel=1e-15)},
                                     "plate": {}, "amp": {}}


# -- the system's refusals -----------------------------------------------------------------------------------

SYSTEM_ERRORS = [
    (dict(connectors=[*SYSTEM_CONNECTORS, connector("both", "inout")]),
     r"system connector 'both' is of kind 'inout'; cosim maps input, output and parameter connectors"),
    (dict(connections=[*CONNECTIONS, connection("plate.pos", "amp.command")]),
     r"connection plate.pos -> amp.command: unit mismatch: mm into V"),
    (dict(connections=[*CONNECTIONS, connection("command", "reading")]),
     r"connection \(system\).command -> \(system\).reading joins two system connectors; cosim needs a component "
     r"between"),
    (dict(connections=[*CONNECTIONS, connection("plate.T", "position")]),
     r"connection plate.T -> \(system\).position: unit mismatch: degC into m"),
    (dict(connections=[*CONNECTIONS, connection("amp.torque", "reading")]),
     r"unit mismatch: N.m into V"),
    (dict(connections=[*CONNECTIONS, connection("sensor.reading", "reading")]),
     r"connection sensor.reading -> \(system\).reading: the system output 'reading' is connected twice"),
    (dict(connections=[*CONNECTIONS, connection("pump.flow", "amp.command")]),
     r"connection pump.flow -> amp.command: no component 'pump' in system 'drive'"),
    (dict(connections=[*CONNECTIONS, connection("absent", "amp.command")]),
     r"connection \(system\).absent -> amp.command: system 'drive' has no connector 'absent'"),
    (dict(connections=[*CONNECTIONS, '<ssd:Connection startConnector="amp.bias" endElement="amp" '
                                     'endConnector="command"/>']),
     r"connection \(system\).amp.bias -> amp.command: system 'drive' has no connector 'amp.bias'"),
    (dict(connections=[*CONNECTIONS, connection("amp.nope", "plate.tau")]),
     r"Amp.fmu has no variable \(connector of component 'amp'\) named 'nope'"),
    (dict(connections=[*CONNECTIONS, connection("command", "amp.absent")]),
     r"Amp.fmu has no variable \(connector of component 'amp'\) named 'absent'"),
    (dict(system_bindings=inline(parameter("pump.speed", 1.0))),
     r"system 'drive', parameter binding \(inline\): parameter 'pump.speed' names neither COMPONENT.VARIABLE nor "
     r"a parameter connector of the system"),
    (dict(system_bindings=inline(parameter("command", 1.0))), r"parameter 'command' names neither"),
    (dict(system_bindings=inline(parameter("amp.torque", 1.0))),
     r"system 'drive', parameter binding \(inline\): amp.torque is a output, not a parameter"),
    (dict(system_bindings=inline(parameter("amp.zzz", 1.0))),
     r"Amp.fmu has no parameter \(bound by system 'drive', parameter binding \(inline\)\) named 'zzz'"),
    (dict(system_bindings=inline(parameter("amp.bias", 1.0, "furlong"))),
     r"system 'drive', parameter binding \(inline\): unknown unit symbol 'furlong'"),
]


@pytest.mark.parametrize("options, message", SYSTEM_ERRORS)
def test_a_system_that_cannot_be_run_is_refused_with_what_is_wrong(tmp_path, monkeypatch, options, message):
    import tempfile

    path = write_ssp(tmp_path / "bad.ssp", ssd(**options))
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    with pytest.raises((ConfigError, VariableError), match=message):
        SspSystem(path)
    assert list(scratch.iterdir()) == []  # the extracted components removed on the way out


def test_components_that_define_a_unit_differently_are_refused(tmp_path):
    other_c = fmu_bytes("Plate", PLATE, {"degC": 'K="1" offset="273.0"'})
    path = write_ssp(tmp_path / "u.ssp", ssd(), {"Plate.fmu": other_c})
    with pytest.raises(ConfigError, match=r"component 'plate' defines the unit 'degC' differently from the system "
                                          r"or another component"):
        SspSystem(path)
    same = write_ssp(tmp_path / "same.ssp", ssd(units=UNITS.replace('offset="273.15"', 'offset="273.0"')),
                     {"Plate.fmu": other_c})
    with SspSystem(same) as system:   # the same definition twice is one
        assert system.unit_definitions["degC"]["offset"] == 273.0


def test_a_component_fmu_that_cannot_be_opened_names_the_component(tmp_path):
    path = write_ssp(tmp_path / "f.ssp", ssd(), {"Amp.fmu": b"not a zip"})
    with pytest.raises(FmuFileError, match=r"f.ssp: component 'amp' \(resources/Amp.fmu\): .*not a zip archive"):
        SspSystem(path)
    missing = write_ssp(tmp_path / "m.ssp", ssd().replace("resources/Amp.fmu", "resources/Gone.fmu"))
    with pytest.raises(ConfigError, match=r"component 'amp' refers to 'resources/Gone.fmu', which is not in the "
                                          r"archive"):
        SspSystem(missing)
    plate_me = write_ssp(tmp_path / "me.ssp", ssd().replace('implementation="CoSimulation"',
                                                            'implementation="ModelExchange"'))
    with pytest.raises(FmuFileError, match=r"component 'plate' \(resources/Plate.fmu\): .*no Model Exchange"):
        SspSystem(plate_me)


def test_a_unit_the_ssd_does_not_define_is_parsed_from_its_symbols(tmp_path):
    connectors = [connector("command", "input", "kV")]
    with SspSystem(write_ssp(tmp_path / "k.ssp", ssd(connectors=connectors,
                                                      connections=[connection("command", "amp.command")]))) as system:
        assert system.inputs["command"] == [("amp", "command", Affine(1000.0, 0.0))]
    bad = [connector("command", "input", "kQ")]
    with pytest.raises(ConfigError, match=r"connection \(system\).command -> amp.command: unknown unit symbol 'kQ'"):
        SspSystem(write_ssp(tmp_path / "q.ssp", ssd(connectors=bad, connections=[connection("command",
                                                                                             "amp.command")])))



def test_a_relative_input_connector_an_unconnected_one_and_typed_connectors(tmp_path):
    connectors = [*SYSTEM_CONNECTORS, connector("heat_delta", "input", "degF"), connector("spare", "input", "degC"),
                  connector("count", "input", type_="Integer"), connector("plain", "output").replace("<ssc:Real/>", "")]
    connections = [*CONNECTIONS, connection("heat_delta", "sensor.dT_in")]
    with SspSystem(write_ssp(tmp_path / "r.ssp", ssd(connectors=connectors, connections=connections))) as system:
        heat, spare = system.variables["heat_delta"], system.variables["spare"]
        assert heat.relative_quantity is True and spare.relative_quantity is False
        ((_, _, into_sensor),) = system.inputs["heat_delta"]
        assert (into_sensor.gain, into_sensor.offset) == pytest.approx((1.0 / F_PER_K, 0.0), rel=1e-15, abs=0)
        count, plain = system.variables["count"], system.variables["plain"]
        assert (count.type, count.fmi_type, plain.type, plain.fmi_type) == ("Integer", "Integer", "Real", "Real")
        # an input connector that feeds no component: its column is taken and not passed on
        plant = SystemPlant(system, ["spare", "command"], ["position"], "drive", stand_in)
        drive(plant, np.array([[1.0, 120.0], [2.0, 120.0]]), 0.0, 0.1)
        amp = next(s for s in plant._inner.slaves if s.name == "amp")
        assert amp.received[0][1]["command"] == pytest.approx(0.5 * 0.12 + 0.25, rel=1e-15)


def test_a_relative_parameter_connector_keeps_no_offset_and_values_without_unit_or_not_real_pass_as_given(tmp_path):
    connectors = [*SYSTEM_CONNECTORS, connector("offset_setting", "parameter", "K")]
    connections = [*CONNECTIONS, connection("offset_setting", "sensor.offset_K")]
    bindings = inline(parameter("offset_setting", 9.0, "degF"), parameter("gain_setting", 0.25))
    with SspSystem(write_ssp(tmp_path / "p.ssp", ssd(connectors=connectors, connections=connections,
                                                     system_bindings=bindings))) as system:
        assert system.variables["offset_setting"].relative_quantity is True
        # the component's own inline set comes after the system's: offset_K = 9 degF as a difference, 5 K
        assert system.parameters["sensor"]["offset_K"] == pytest.approx(5.0, rel=1e-15, abs=0)
        assert system.parameters["amp"] == {"gain": 3.0 * 0.25 + 0.5}  # no unit given: in the connector's
    components = ssd().split("<ssd:Elements>")[1].split("</ssd:Elements>")[0].replace(
        inline(parameter("scale", 250.0, "mV/K"), parameter("offset_K", 9.0, "degF")), "")
    bindings = inline(parameter("offset_setting", 9.0, "degF"), parameter("gain_setting", 2, type_="Integer"))
    with SspSystem(write_ssp(tmp_path / "q.ssp", ssd(connectors=connectors, connections=connections,
                                                     system_bindings=bindings, components=components))) as system:
        assert system.parameters["sensor"] == {"offset_K": pytest.approx(5.0, rel=1e-15, abs=0)}
        assert system.parameters["amp"] == {"gain": 2} and isinstance(system.parameters["amp"]["gain"], int)


def test_the_place_of_a_unit_cosim_cannot_read_is_named(tmp_path):
    end = [*SYSTEM_CONNECTORS[:-1], connector("reading", "output", "kQ")]
    with pytest.raises(ConfigError, match=r"connection sensor.reading -> \(system\).reading: unknown unit symbol"):
        SspSystem(write_ssp(tmp_path / "a.ssp", ssd(connectors=end)))
    declared = ssd().replace(connector("reading", "output", "mV"), connector("reading", "output", "kQ"))
    with pytest.raises(ConfigError, match=r"connection sensor.reading -> amp.feedback: unknown unit symbol 'kQ'"):
        SspSystem(write_ssp(tmp_path / "b.ssp", declared))
    given = inline(parameter("gain_setting", 1.0, "furlong"))
    with pytest.raises(ConfigError, match=r"b2.ssp: system 'drive', parameter binding \(inline\): unknown unit "
                                          r"symbol 'furlong'"):
        SspSystem(write_ssp(tmp_path / "b2.ssp", ssd(system_bindings=given)))
    output = ssd().replace(parameter("scale", 250.0, "mV/K"), parameter("reading", 1.0))
    with pytest.raises(ConfigError, match=r"c.ssp: component drive.sensor, parameter binding \(inline\): "
                                          r"sensor.reading is a output, not a parameter"):
        SspSystem(write_ssp(tmp_path / "c.ssp", output))


def test_an_fmu_unit_without_a_base_unit_is_read_from_its_symbols_where_a_value_is_bound(tmp_path):
    amp = [v if v[0] != "bias" else ("bias", "parameter", "Nm", False, 0.0, ()) for v in AMP]
    path = write_ssp(tmp_path / "nm.ssp", ssd(system_bindings=BINDINGS), {"Amp.fmu": fmu_bytes("Amp", amp, {"Nm": None})})
    with pytest.raises(ConfigError, match=r"nm.ssp: system 'drive', parameter binding resources/tuning.ssv: unknown "
                                          r"unit symbol 'Nm'"):
        SspSystem(path)


def test_close_matches_are_the_three_closest_at_a_ratio_of_a_half(bench):
    with SspSystem(bench) as system:
        with pytest.raises(VariableError, match=r"Did you mean 'sensor.reading', 'sensor.scale', 'sensor.offset_K'\? "
                                                r"`cosim"):
            system.variable("sensor.readi")   # 'reading' is the fourth above 0.5
        with pytest.raises(VariableError, match=r"Did you mean 'temperature'\?"):
            system.variable("temp")    # 0.53
        with pytest.raises(VariableError, match=r"bench.ssp \(system drive\) has no variable named 'qqq'\. "
                                                r"`cosim info --ssp"):
            system.variable("qqq")


def test_an_open_system_is_a_fresh_folder_closed_once_or_twice(bench):
    system = SspSystem(bench)
    assert system._folder.name.startswith("cosim-ssp-") and system._folder.is_dir()
    assert (system.run_problems, system.run_warnings) == ([], [])
    experiment = system.model_description.defaultExperiment
    assert (experiment.stepSize, experiment.tolerance) == (None, None)
    system.close()
    system.close()
    assert not system._folder.exists()


PLANT_FILE = """
[plant]
name = "thermal bench"
[fmu.bench]
ssp = "bench.ssp"
""" + NOMINAL_TOML + """[signals]
u_x = { fmu = "bench", variable = "command" }
u_y = { fmu = "bench", variable = "command", gain = 2.0 }
x = { fmu = "bench", variable = "travel" }
y = { fmu = "bench", variable = "position", unit = "m" }
"""
INCH_M, HOME_M = 0.0254, 0.003


def test_a_plant_file_reads_a_relative_system_connector_without_its_units_offset(tmp_path):
    """An inch counted from a home mark 3 mm out (SI = 0.0254 raw + 0.003): a travel, relative, keeps no offset."""
    import functools

    from cosim.plants.mapped import MappedPlant
    from cosim.plants.plantfile import load_plant_file

    plate = fmu_bytes("Plate", [*PLATE, ("travel", "output", "in_home", True, None, ())],
                      {"in_home": f'm="1" factor="{INCH_M!r}" offset="{HOME_M!r}"'})
    write_ssp(tmp_path / "bench.ssp", ssd(connectors=[*SYSTEM_CONNECTORS, connector("travel", "output", "in_home")],
                                          connections=[*CONNECTIONS, connection("plate.travel", "travel")],
                                          system_bindings=BINDINGS), {"Plate.fmu": plate})
    (tmp_path / "plant.toml").write_text(PLANT_FILE)
    with load_plant_file(tmp_path / "plant.toml") as description:
        assert description.outputs["x"].affine == Affine(INCH_M, 0.0)
        assert description.inputs["u_x"].affine == Affine(1000.0, 0.0)  # V -> mV
        plant = MappedPlant(description.fmus, description.inputs, description.outputs, description.connections,
                            input_names=description.input_names, output_names=description.output_names,
                            slave_factory=functools.partial(make_instance, stand_in))
        u_x, u_y = 0.12, -0.04
        columns = [{"u_x": u_x, "u_y": u_y}.get(name, 0.0) for name in plant.input_names]
        block = drive(plant, np.array([columns, columns]), 0.0, 0.01)
        x, y = (block[0, 1 + len(columns) + plant.output_names.index(name)] for name in ("x", "y"))
        assert x == pytest.approx(INCH_M * 2.0, rel=1e-15, abs=0) and y == pytest.approx(1.5e-3, rel=1e-15, abs=0)
        amp = next(s for s in plant.slaves[0]._inner.slaves if s.name == "amp")
        command_mV = 1000.0 * u_x + 2000.0 * u_y   # the two signals summed on the connector
        assert amp.received[0][1]["command"] == pytest.approx(0.5 * command_mV * 1e-3 + 0.25, rel=1e-14, abs=0)
        plant.close()

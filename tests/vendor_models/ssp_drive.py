"""An SSP of the test FMUs: ServoAmplifier feeding TorqueTableXY in a system ``drive``, the same plant as
``amplifier_table.toml``; written as an SSP 1.0 or 2.0 ``.ssp`` archive or as a bare ``.ssd`` beside
its resources. The table is listed first, so only a topological stepping order gives the plant file's result."""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

NAMESPACES = ('xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
              'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
              'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')


def _real(version: str) -> str:
    return "Real" if version.startswith("1") else "Float64"


def connector(name: str, kind: str, unit: str | None, version: str) -> str:
    unit_attr = f' unit="{unit}"' if unit else ""
    return f'<ssd:Connector name="{name}" kind="{kind}"><ssc:{_real(version)}{unit_attr}/></ssd:Connector>'


def ssd_text(version: str = "1.0", command_factor: float = 1.0, parameters_inline: bool = False,
             extra_system: str = "", extra_connection: str = "") -> str:
    """The SystemStructure.ssd; ``command_factor`` is the linear transformation of the commands into the amplifier."""
    real = _real(version)
    system_connectors = "".join(connector(n, k, u, version) for n, k, u in (
        ("command_x", "input", "V"), ("command_y", "input", "V"), ("load_x", "input", "N.m"),
        ("load_y", "input", "N.m"), ("pos_x", "output", "mm"), ("pos_y", "output", "mm"),
        ("angle_x", "output", "deg"), ("angle_y", "output", "deg")))
    transform = (f'<ssc:LinearTransformation factor="{command_factor!r}" offset="0.0"/>'
                 if command_factor != 1.0 else "")
    connections = []
    for axis in "xy":
        connections += [
            f'<ssd:Connection startConnector="command_{axis}" endElement="amp" endConnector="command_{axis}">'
            f'{transform}</ssd:Connection>',
            f'<ssd:Connection startElement="amp" startConnector="torque_{axis}" endElement="table" '
            f'endConnector="tau_{axis}"/>',
            f'<ssd:Connection startConnector="load_{axis}" endElement="table" endConnector="load_{axis}"/>',
            f'<ssd:Connection startElement="table" startConnector="pos_{axis}" endConnector="pos_{axis}"/>',
            f'<ssd:Connection startElement="table" startConnector="angle_{axis}" endConnector="angle_{axis}"/>']
    parameter_set = (f'<ssv:ParameterSet version="{version}" name="gains"><ssv:Parameters>'
                     + "".join(f'<ssv:Parameter name="amp.gain_{a}"><ssv:{real} value="0.49" unit="N.m/V"/>'
                               f'</ssv:Parameter>' for a in "xy")
                     + "</ssv:Parameters></ssv:ParameterSet>")
    binding = (f"<ssd:ParameterBinding><ssd:ParameterValues>{parameter_set}</ssd:ParameterValues></ssd:ParameterBinding>"
               if parameters_inline else '<ssd:ParameterBinding source="resources/gains.ssv"/>')
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {NAMESPACES} version="{version}" name="amplified_table">
  <ssd:System name="drive">
    <ssd:Connectors>{system_connectors}</ssd:Connectors>
    <ssd:ParameterBindings>{binding}</ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="table" type="application/x-fmu-sharedlibrary" source="resources/TorqueTableXY.fmu"
                     implementation="CoSimulation"/>
      <ssd:Component name="amp" type="application/x-fmu-sharedlibrary" source="resources/ServoAmplifier.fmu"/>
      {extra_system}
    </ssd:Elements>
    <ssd:Connections>{''.join(connections)}{extra_connection}</ssd:Connections>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="V"><ssc:BaseUnit kg="1" m="2" s="-3" A="-1"/></ssc:Unit>
    <ssc:Unit name="N.m"><ssc:BaseUnit kg="1" m="2" s="-2"/></ssc:Unit>
    <ssc:Unit name="mm"><ssc:BaseUnit m="1" factor="0.001"/></ssc:Unit>
    <ssc:Unit name="deg"><ssc:BaseUnit rad="1" factor="0.017453292519943295"/></ssc:Unit>
  </ssd:Units>
</ssd:SystemStructureDescription>
"""


def ssv_text(version: str = "1.0") -> str:
    real = _real(version)
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet {NAMESPACES} version="{version}" '
            'name="gains"><ssv:Parameters>'
            + "".join(f'<ssv:Parameter name="amp.gain_{a}"><ssv:{real} value="0.49" unit="N.m/V"/></ssv:Parameter>'
                      for a in "xy") + "</ssv:Parameters></ssv:ParameterSet>\n")


def write_ssp(vendor: Path, dest: Path, version: str = "1.0", **options) -> Path:
    """``dest`` (.ssp) holding the SSD and the two FMUs of ``vendor`` (the built test FMUs)."""
    with zipfile.ZipFile(dest, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", ssd_text(version, **options))
        zf.writestr("resources/gains.ssv", ssv_text(version))
        for name in ("TorqueTableXY.fmu", "ServoAmplifier.fmu"):
            zf.write(vendor / name, f"resources/{name}")
    return dest


def write_ssd(vendor: Path, folder: Path, version: str = "1.0", **options) -> Path:
    """A bare ``folder/drive.ssd`` with its resources beside it."""
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    (folder / "drive.ssd").write_text(ssd_text(version, **options))
    (folder / "resources" / "gains.ssv").write_text(ssv_text(version))
    for name in ("TorqueTableXY.fmu", "ServoAmplifier.fmu"):
        shutil.copy(vendor / name, folder / "resources" / name)
    return folder / "drive.ssd"


PLANT_FILE = """[plant]
name = "amplified table as an SSP"

[fmu.drive]
ssp = "{ssp}"

[nominal]
kind = "rotary"

[signals]
u_x = {{ fmu = "drive", variable = "command_x" }}
u_y = {{ fmu = "drive", variable = "command_y" }}
d_x = {{ fmu = "drive", variable = "load_x" }}
d_y = {{ fmu = "drive", variable = "load_y" }}
x = {{ fmu = "drive", variable = "pos_x" }}
y = {{ fmu = "drive", variable = "pos_y" }}
theta_x = {{ fmu = "drive", variable = "angle_x" }}
theta_y = {{ fmu = "drive", variable = "angle_y" }}
x0 = {{ fmu = "drive", variable = "table.start_x" }}
y0 = {{ fmu = "drive", variable = "table.start_y" }}

[model_parameters]
J_x = {{ fmu = "drive", variable = "table.inertia_x" }}
J_y = {{ fmu = "drive", variable = "table.inertia_y" }}
B_x = {{ fmu = "drive", variable = "table.friction_x" }}
B_y = {{ fmu = "drive", variable = "table.friction_y" }}
"""

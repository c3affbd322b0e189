"""Reading SSP 1.0 and 2.0 system structures (``.ssp`` archives, or a bare ``.ssd`` beside its resources).

Only what cosim applies is read: systems, FMU components with their ``implementation``, connectors with
types and units, connections with their linear transformations, units, the default experiment and
parameter bindings (``.ssv`` files and inline parameter sets). Everything else that changes what a system
computes (SSM parameter mappings, signal dictionaries, Boolean/Integer/Enumeration mapping transformations,
components that are not FMUs) is refused by name with :class:`~cosim.errors.ConfigError`.

SSP 2.0 keeps the namespaces of SSP 1.0 (``http://ssp-standard.org/SSP1/...``) and renames the connector
and parameter types (``Float64`` for ``Real``, ``Int32`` ... for ``Integer``); both spellings are read.
"""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

from cosim.errors import ConfigError

NS = {"ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
      "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
      "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"}
#: Connector and parameter type elements of SSP 1.0 and 2.0 -> the kind of value (as cosim.fmi.variables.KINDS).
TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer", "Int8": "Integer",
         "UInt8": "Integer", "Int16": "Integer", "UInt16": "Integer", "Int32": "Integer", "UInt32": "Integer",
         "Int64": "Integer", "UInt64": "Integer", "Boolean": "Boolean", "String": "String",
         "Enumeration": "Enumeration", "Binary": "Binary"}
FMU_TYPE = "application/x-fmu-sharedlibrary"
IMPLEMENTATIONS = ("any", "CoSimulation", "ModelExchange")
_UNIT_KEYS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclasses.dataclass(frozen=True)
class Connector:
    """A connector of a system or component: ``kind`` input, output, inout, parameter or calculatedParameter."""

    name: str
    kind: str
    type: str | None
    unit: str | None


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One value of a parameter set, under its (prefixed) name, in ``unit`` if given."""

    name: str
    type: str
    value: Any
    unit: str | None


@dataclasses.dataclass(frozen=True)
class ParameterSet:
    name: str
    where: str
    parameters: tuple[Parameter, ...]


@dataclasses.dataclass(frozen=True)
class Connection:
    """``end = factor * start + offset``; an element of ``None`` is the system's own connector."""

    start_element: str | None
    start_connector: str
    end_element: str | None
    end_connector: str
    factor: float = 1.0
    offset: float = 0.0


@dataclasses.dataclass(frozen=True)
class Component:
    name: str
    source: str
    implementation: str
    connectors: tuple[Connector, ...]
    parameter_sets: tuple[ParameterSet, ...]


@dataclasses.dataclass(frozen=True)
class System:
    name: str
    path: str
    connectors: tuple[Connector, ...]
    components: tuple[Component, ...]
    systems: tuple["System", ...]
    connections: tuple[Connection, ...]
    parameter_sets: tuple[ParameterSet, ...]

    def find(self, path: str) -> "System | None":
        """The system at the dotted ``path`` (this one's name first, or relative to it), or ``None``."""
        if path in (self.name, self.path):
            return self
        for sub in self.systems:
            found = sub.find(path) or (sub.find(f"{self.name}.{path}") if "." in path else None)
            if found is not None:
                return found
        return None

    def all_systems(self) -> list["System"]:
        return [self, *(s for sub in self.systems for s in sub.all_systems())]


@dataclasses.dataclass(frozen=True)
class SystemStructure:
    """An SSD: its version, root system, units (name -> exponents, factor, offset) and default experiment."""

    file: Path
    version: str
    name: str
    root: System
    units: dict[str, dict[str, float]]
    default_experiment: dict[str, float]
    resources: "Resources"


class Resources:
    """The files an SSD refers to: members of the ``.ssp`` archive, or files beside a bare ``.ssd``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.archive = zipfile.is_zipfile(path)

    def read(self, name: str, where: str) -> bytes:
        pure = PurePosixPath(name)
        if pure.is_absolute() or ".." in pure.parts or ":" in name.split("/")[0]:
            raise ConfigError(f"{self.path}: {where} refers to {name!r}, outside the system's resources; cosim "
                              "reads resources inside the .ssp archive (or beside the .ssd) only")
        try:
            if self.archive:
                with zipfile.ZipFile(self.path) as zf:
                    return zf.read(str(pure))
            return (self.path.parent / pure).read_bytes()
        except (KeyError, OSError) as exc:
            raise ConfigError(f"{self.path}: {where} refers to {name!r}, which is not in "
                              f"{'the archive' if self.archive else 'its folder'} ({exc})") from None


def read_ssp(path: str | Path, ssd_name: str = "SystemStructure.ssd") -> SystemStructure:
    """Read an ``.ssp`` archive (its ``SystemStructure.ssd``) or a bare ``.ssd`` file.

    Raises
    ------
    ConfigError
        The file is missing or broken, or uses an SSP feature that cosim does not apply (named).
    """
    from lxml import etree

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"SSP file {path} does not exist (give a .ssp archive or a .ssd file)")
    resources = Resources(path)
    data = resources.read(ssd_name, "the archive") if resources.archive else path.read_bytes()
    try:
        root = etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        raise ConfigError(f"{path}: the system structure is not well-formed XML: {exc}") from None
    if root.tag != f"{{{NS['ssd']}}}SystemStructureDescription":
        raise ConfigError(f"{path}: not an SSP system structure description (root element {root.tag!r}, expected "
                          "ssd:SystemStructureDescription)")
    version = root.get("version", "")
    if not (version.startswith("1.") or version.startswith("2.")):
        raise ConfigError(f"{path}: SSD version {version!r}; cosim reads SSP 1.0 and 2.0")
    reader = _Reader(path, resources)
    system = root.find("ssd:System", NS)
    if system is None:
        raise ConfigError(f"{path}: the SSD has no ssd:System")
    units = {}
    for u in root.findall("ssd:Units/ssc:Unit", NS):
        base = u.find("ssc:BaseUnit", NS)
        entry = {k: int(base.get(k, 0)) if base is not None else 0 for k in _UNIT_KEYS}
        entry["factor"] = float(base.get("factor", 1.0)) if base is not None else 1.0
        entry["offset"] = float(base.get("offset", 0.0)) if base is not None else 0.0
        units[u.get("name")] = entry
    experiment = root.find("ssd:DefaultExperiment", NS)
    default = ({k: float(experiment.get(k)) for k in ("startTime", "stopTime") if experiment.get(k) is not None}
               if experiment is not None else {})
    return SystemStructure(path, version, root.get("name", ""), reader.system(system, ""), units, default, resources)


class _Reader:
    def __init__(self, path: Path, resources: Resources) -> None:
        self.path, self.resources = path, resources

    def refuse(self, where: str, what: str) -> ConfigError:
        return ConfigError(f"{self.path}: {where}: {what} is not supported by cosim; the system would compute "
                           "something else without it, so it is refused rather than ignored")

    def system(self, element, parent: str) -> System:
        name = element.get("name", "")
        path = f"{parent}.{name}" if parent else name
        where = f"system {path!r}"
        if element.find("ssd:SignalDictionaries", NS) is not None:
            raise self.refuse(where, "a signal dictionary (ssd:SignalDictionaries)")
        components, systems = [], []
        for child in element.findall("ssd:Elements/*", NS):
            tag = child.tag.split("}")[-1]
            if tag == "Component":
                components.append(self.component(child, path))
            elif tag == "System":
                systems.append(self.system(child, path))
            elif tag == "SignalDictionaryReference":
                raise self.refuse(f"{where}, element {child.get('name')!r}", "a signal dictionary reference")
            else:
                raise self.refuse(f"{where}, element {child.get('name')!r}", f"an element of type {tag}")
        connections = tuple(self.connection(c, where) for c in element.findall("ssd:Connections/ssd:Connection", NS))
        return System(name, path, self.connectors(element), tuple(components), tuple(systems), connections,
                      self.bindings(element, where))

    def component(self, element, system: str) -> Component:
        name = element.get("name", "")
        where = f"component {system}.{name}"
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE:
            raise self.refuse(where, f"a component of type {kind!r} (cosim runs FMU components, {FMU_TYPE})")
        implementation = element.get("implementation", "any")
        if implementation not in IMPLEMENTATIONS:
            raise ConfigError(f"{self.path}: {where}: implementation = {implementation!r}; SSP allows "
                              f"{', '.join(IMPLEMENTATIONS)}")
        source = element.get("source")
        if not source:
            raise ConfigError(f"{self.path}: {where} has no source (the FMU file it runs)")
        return Component(name, source, implementation, self.connectors(element), self.bindings(element, where))

    def connectors(self, element) -> tuple[Connector, ...]:
        result = []
        for c in element.findall("ssd:Connectors/ssd:Connector", NS):
            typed = next((t for t in c if isinstance(t.tag, str) and t.tag.startswith(f"{{{NS['ssc']}}}")
                          and t.tag.split("}")[-1] in TYPES), None)
            kind = TYPES[typed.tag.split("}")[-1]] if typed is not None else None
            result.append(Connector(c.get("name", ""), c.get("kind", ""), kind,
                                    typed.get("unit") if typed is not None else None))
        return tuple(result)

    def connection(self, c, where: str) -> Connection:
        start, end = c.get("startElement"), c.get("endElement")
        label = f"{where}, connection {start or '(system)'}.{c.get('startConnector')} -> " \
                f"{end or '(system)'}.{c.get('endConnector')}"
        for tag in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                    "EnumerationMappingTransformation"):
            if c.find(f"ssc:{tag}", NS) is not None:
                raise self.refuse(label, f"a {tag}")
        linear = c.find("ssc:LinearTransformation", NS)
        factor = float(linear.get("factor", 1.0)) if linear is not None else 1.0
        offset = float(linear.get("offset", 0.0)) if linear is not None else 0.0
        if c.get("suppressUnitConversion") in ("true", "1"):  # xs:boolean
            raise self.refuse(label, "suppressUnitConversion=\"true\"")
        return Connection(start, c.get("startConnector", ""), end, c.get("endConnector", ""), factor, offset)

    def bindings(self, element, where: str) -> tuple[ParameterSet, ...]:
        sets = []
        for b in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            here = f"{where}, parameter binding {b.get('source') or '(inline)'}"
            if b.find("ssd:ParameterMapping", NS) is not None:
                raise self.refuse(here, "an SSM parameter mapping (ssd:ParameterMapping)")
            kind = b.get("type", "application/x-ssp-parameter-set")
            if kind != "application/x-ssp-parameter-set":
                raise self.refuse(here, f"a parameter binding of type {kind!r}")
            prefix = b.get("prefix", "")
            source = b.get("source")
            if source:
                from lxml import etree

                try:
                    root = etree.fromstring(self.resources.read(source, here))
                except etree.XMLSyntaxError as exc:
                    raise ConfigError(f"{self.path}: {here}: not well-formed XML: {exc}") from None
            else:
                root = b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
                if root is None:
                    continue
            sets.append(self.parameter_set(root, prefix, here))
        return tuple(sets)

    def parameter_set(self, root, prefix: str, where: str) -> ParameterSet:
        if root.tag != f"{{{NS['ssv']}}}ParameterSet":
            raise ConfigError(f"{self.path}: {where}: not an SSV parameter set (root {root.tag!r})")
        parameters = []
        for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
            typed = next((t for t in p if isinstance(t.tag, str) and t.tag.split("}")[-1] in TYPES), None)
            name = prefix + p.get("name", "")
            if typed is None:
                raise ConfigError(f"{self.path}: {where}: parameter {name!r} has no value of a known type")
            kind = TYPES[typed.tag.split("}")[-1]]
            if kind == "Binary":
                raise self.refuse(f"{where}, parameter {name!r}", "a Binary parameter value")
            value: Any = typed.get("value")
            if kind == "Real":
                value = float(value)
            elif kind == "Integer":
                value = int(value)
            elif kind == "Boolean":
                value = value in ("true", "1")
            elif kind == "Enumeration":
                raise self.refuse(f"{where}, parameter {name!r}", "an Enumeration parameter value (by name)")
            parameters.append(Parameter(name, kind, value, typed.get("unit") if kind == "Real" else None))  # SSV
        return ParameterSet(root.get("name", ""), where, tuple(parameters))

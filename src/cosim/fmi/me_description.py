"""The modelDescription.xml of a framework model built with Model Exchange too (``cosim build-fmu --model-exchange``).

Generated from the model folder's FMI 2.0 Co-Simulation description: a ``<ModelExchange>`` element (same
model identifier: one binary exports both interfaces), ``numberOfEventIndicators`` (``MODEL_N_EVENT_INDICATORS``
of ``model.h``, default 0), and the continuous
states ``state[i]`` and their derivatives ``der(state[i])`` as local variables with value references
``MODEL_N_VARIABLES + i - 1`` and ``MODEL_N_VARIABLES + MODEL_N_STATES + i - 1``, listed under ``<Derivatives>``
and ``<InitialUnknowns>`` of the model structure.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path

from cosim.errors import ConfigError

_COPIED = ("needsExecutionTool", "canBeInstantiatedOnlyOncePerProcess", "canNotUseMemoryManagementFunctions",
           "canGetAndSetFMUstate", "canSerializeFMUstate", "providesDirectionalDerivative")


def number_of_states(model_header: Path) -> int:
    """``MODEL_N_STATES`` of a model's ``model.h`` (``#define MODEL_N_STATES 2`` or an enum entry ``= 10``)."""
    text = model_header.read_text() if model_header.is_file() else ""
    found = re.search(r"MODEL_N_STATES\s*=?\s*(\d+)", text)
    if not found:
        raise ConfigError(f"{model_header} does not define MODEL_N_STATES as a number; a Model Exchange build "
                          "needs the size of the state vector")
    return int(found.group(1))


def number_of_event_indicators(model_header: Path) -> int:
    """``MODEL_N_EVENT_INDICATORS`` of a model's ``model.h``, 0 if it defines none."""
    text = model_header.read_text() if model_header.is_file() else ""
    found = re.search(r"MODEL_N_EVENT_INDICATORS\s*=?\s*(\d+)", text)
    return int(found.group(1)) if found else 0


def with_model_exchange(description: bytes, n_states: int, where: str, n_indicators: int = 0) -> bytes:
    """The FMI 2.0 description ``description`` with the Model Exchange interface and the states added."""
    try:
        root = ET.fromstring(description)
    except ET.ParseError as exc:
        raise ConfigError(f"{where} is not valid XML: {exc}") from exc
    cs = root.find("CoSimulation")
    variables = root.find("ModelVariables")
    structure = root.find("ModelStructure")
    if cs is None or variables is None or structure is None:
        raise ConfigError(f"{where} needs CoSimulation, ModelVariables and ModelStructure for a Model Exchange build")
    me = ET.Element("ModelExchange", {"modelIdentifier": cs.get("modelIdentifier", ""),
                                      "completedIntegratorStepNotNeeded": "false",
                                      **{k: cs.get(k) for k in _COPIED if cs.get(k) is not None}})
    me.tail = cs.tail
    root.insert(list(root).index(cs), me)
    root.set("numberOfEventIndicators", str(n_indicators))
    existing = len(variables.findall("ScalarVariable"))
    first_vr = existing  # the framework's value references are 0 .. MODEL_N_VARIABLES - 1, in order
    for i in range(n_states):
        state = ET.SubElement(variables, "ScalarVariable", {
            "name": f"state[{i + 1}]", "valueReference": str(first_vr + i), "causality": "local",
            "variability": "continuous", "initial": "calculated",
            "description": f"continuous state {i} of the model (model.h)"})
        ET.SubElement(state, "Real")
    for i in range(n_states):
        derivative = ET.SubElement(variables, "ScalarVariable", {
            "name": f"der(state[{i + 1}])", "valueReference": str(first_vr + n_states + i), "causality": "local",
            "variability": "continuous", "initial": "calculated"})
        ET.SubElement(derivative, "Real", {"derivative": str(existing + i + 1)})
    derivatives = ET.Element("Derivatives")
    for i in range(n_states):
        ET.SubElement(derivatives, "Unknown", {"index": str(existing + n_states + i + 1)})
    outputs = structure.find("Outputs")
    structure.insert(0 if outputs is None else list(structure).index(outputs) + 1, derivatives)
    initial = structure.find("InitialUnknowns")
    if initial is None:
        initial = ET.SubElement(structure, "InitialUnknowns")
    for index in range(existing + 1, existing + 2 * n_states + 1):
        ET.SubElement(initial, "Unknown", {"index": str(index)})
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"

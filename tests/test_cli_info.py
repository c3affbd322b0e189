"""`cosim info`: aligned columns whatever the name lengths, and nothing printed as None."""

from __future__ import annotations

import types
from pathlib import Path

from cosim.cli import build_parser, main
from cosim.fmi.archive import FmuArchive
from cosim.fmi.variables import read_variables

REPO = Path(__file__).resolve().parents[1]


def _variable(name, causality="parameter", start=None, unit=None, declared_unit=None):
    declared = types.SimpleNamespace(unit=declared_unit) if declared_unit else None
    return types.SimpleNamespace(name=name, causality=causality, variability="fixed", type="Real", start=start,
                                 unit=unit, declaredType=declared, description=f"about {name}", initial=None,
                                 relativeQuantity=None, valueReference=0, shape=None, dimensions=[], clocks=[])


def _fake_archive(default_experiment):
    md = types.SimpleNamespace(
        modelName="M", fmiVersion="2.0", guid="{g}", generationTool=None, defaultExperiment=default_experiment,
        modelExchange=None,
        coSimulation=types.SimpleNamespace(modelIdentifier="m", canHandleVariableCommunicationStepSize=True,
                                           canGetAndSetFMUstate=False, canSerializeFMUstate=False,
                                           canBeInstantiatedOnlyOncePerProcess=False, needsExecutionTool=False),
        modelVariables=[_variable("x", "output", unit="m"),
                        _variable("drive.controller.speed_loop.integrator_gain_long_name", start="12.5",
                                  declared_unit="1/s"),
                        _variable("k", start="1.0")])
    archive = object.__new__(FmuArchive)  # an archive without a file: only what info_text reads
    archive.path, archive.model_description, archive.fmi_version = Path("m.fmu"), md, "2.0"
    archive.variables, archive.run_problems, archive.run_warnings = read_variables(md), [], []
    archive.interface = "cs"
    return archive


def test_long_names_keep_the_columns_aligned_and_units_come_from_declared_types():
    text = FmuArchive.info_text(_fake_archive(types.SimpleNamespace(startTime=None, stopTime=2.0, stepSize=None,
                                                                    tolerance=None)))
    assert "None" not in text
    assert "default exp.   stop=2.0" in text
    lines = text.splitlines()
    table = lines[lines.index("") + 1:]
    column = table[0].index("unit")
    assert table[2][column:].startswith("1/s") and table[1][column:].startswith("m ")
    description = table[0].index("description")
    assert all(row[description:].startswith("about ") for row in table[1:])


def test_info_of_the_bundled_fmu_and_its_help(capsys):
    assert main(["info", "--fmu", str(REPO / "fmus" / "xytable.fmu")]) == 0
    out = capsys.readouterr().out
    assert "None" not in out and "encoder_resolution" in out
    info = build_parser()._subparsers._group_actions[0].choices["info"]
    assert all(action.help for action in info._actions if action.dest != "help")

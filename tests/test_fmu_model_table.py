"""The variable table compiled into the XY-table FMU (``fmus/xytable/model.c``) against its ``modelDescription.xml``:
every start value as the importer reads it, every declared range enforced at its bounds."""

from __future__ import annotations

import math

import pytest
from fmpy.fmi1 import FMICallException

from test_fmu_support import Plant, unpacked

MD = unpacked()[1]


def _number(variable, text: str | None) -> float | None:
    if text is None:
        return None
    if variable.type == "Boolean":
        return 1.0 if text in ("true", "1", True) else 0.0
    return float(text)


@pytest.fixture
def plant():
    p = Plant({}, initialize=False)
    yield p
    p.free()


def test_every_start_value_is_the_one_the_model_description_declares(plant):
    plant.fmu.enterInitializationMode()  # values can be read from here on; nothing has been set
    for variable in MD.modelVariables:
        if variable.causality not in ("parameter", "input"):
            continue
        read = {"Real": plant.fmu.getReal, "Integer": plant.fmu.getInteger,
                "Boolean": plant.fmu.getBoolean}[variable.type]([variable.valueReference])[0]
        assert float(read) == _number(variable, variable.start), variable.name


def _ranged() -> list[tuple[str, str, float]]:
    cases = []
    for variable in MD.modelVariables:
        if variable.causality != "parameter" or variable.type != "Real":
            continue
        for side in ("min", "max"):
            bound = _number(variable, getattr(variable, side))
            if bound is not None and math.isfinite(bound):
                cases.append((variable.name, side, bound))
    return cases


@pytest.mark.parametrize("name, side, bound", _ranged())
def test_a_declared_bound_is_enforced_just_beyond_it(plant, name, side, bound):
    beyond = bound + (1e-6 if side == "max" else -1e-6) * max(1.0, abs(bound))
    with pytest.raises(FMICallException):
        plant.set(**{name: beyond})
    assert "is out of range" in plant.errors()[-1]
    inside = bound - (1e-6 if side == "max" else -1e-6) * max(1.0, abs(bound))
    plant.set(**{name: inside})
    if side == "max":  # a maximum is inclusive in FMI
        plant.set(**{name: bound})

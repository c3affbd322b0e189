"""Model variables of an FMU as plain Python values, the same for FMI 2.0 and FMI 3.0.

Everything above :mod:`cosim.fmi` reads variables through :class:`Variable`; only this module knows
how fmpy represents an FMI 2.0 ``ScalarVariable`` or an FMI 3.0 ``<Float64 .../>``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

#: The kind of value (``Variable.type``) of each FMI type name of FMI 2.0 and FMI 3.0.
KINDS = {
    "Real": "Real", "Float64": "Real", "Float32": "Real",
    "Integer": "Integer", "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer", "UInt16": "Integer",
    "Int32": "Integer", "UInt32": "Integer", "Int64": "Integer", "UInt64": "Integer",
    "Enumeration": "Enumeration", "Boolean": "Boolean", "String": "String", "Binary": "Binary", "Clock": "Clock",
}
#: Kinds whose values are numbers cosim can record as float64.
NUMERIC_KINDS = ("Real", "Integer", "Enumeration", "Boolean")


@dataclasses.dataclass(frozen=True)
class Variable:
    """One model variable.

    Attributes
    ----------
    name : str
    type : str
        The kind of value: ``Real``, ``Integer``, ``Enumeration``, ``Boolean``, ``String``, ``Binary`` or
        ``Clock`` (FMI 3.0's ``Float64`` and ``Float32`` are ``Real``, its ``Int8`` ... ``UInt64`` ``Integer``).
    fmi_type : str
        The FMI type name as declared (``Real`` or ``Float64``, ``Integer`` or ``Int32``, ...).
    causality, variability, initial : str or None
        As declared (``initial`` may be ``None``).
    start : str or None
        The declared start value as written in the model description.
    unit : str or None
        The variable's unit, or its declared type's.
    relative_quantity : bool
        The unit's offset does not apply (a difference of temperatures, ...).
    description : str or None
    value_reference : int
    shape : tuple of int
        ``()`` for a scalar, the array dimensions (FMI 3.0 ``<Dimension>``) otherwise.
    clocked : bool
        The variable belongs to an FMI 3.0 clock (it changes only at clock ticks, in Event Mode).
    """

    name: str
    type: str
    fmi_type: str
    causality: str | None
    variability: str | None
    initial: str | None
    start: str | None
    unit: str | None
    relative_quantity: bool
    description: str | None
    value_reference: int
    shape: tuple[int, ...] = ()
    clocked: bool = False

    @property
    def is_scalar(self) -> bool:
        return not self.shape

    @property
    def is_numeric(self) -> bool:
        """A scalar number that cosim can record (Real, Integer, Enumeration or Boolean), not clocked."""
        return self.type in NUMERIC_KINDS and self.is_scalar and not self.clocked

    def unsupported(self) -> str | None:
        """Why cosim cannot exchange this variable every step, or ``None`` if it can."""
        if self.type == "Clock":
            return (f"{self.name!r} is an FMI 3.0 clock; cosim steps FMUs without Event Mode and cannot tick or "
                    "watch clocks")
        if self.clocked:
            return (f"{self.name!r} is a clocked variable (it changes only at clock ticks, in Event Mode), which "
                    "cosim does not use")
        if self.shape:
            dims = "x".join(str(n) for n in self.shape) or "?"
            return (f"{self.name!r} is an array ({dims}); cosim exchanges scalar variables only. Ask the vendor "
                    "for an export with scalar variables")
        return None


def read_variables(model_description: Any, stated_relative: dict[str, bool] | None = None) -> dict[str, Variable]:
    """The variables of an fmpy ``ModelDescription`` (FMI 2.0 or 3.0), by name, in declaration order.

    ``stated_relative`` is :func:`stated_relative_quantities` of the same modelDescription.xml: fmpy 0.3 reads a
    variable's ``relativeQuantity`` only from its declared type.
    """
    stated = stated_relative or {}
    return {v.name: _variable(v, stated.get(v.name)) for v in model_description.modelVariables}


def stated_relative_quantities(xml: bytes) -> dict[str, bool]:
    """``relativeQuantity`` as each variable of a modelDescription.xml states it on itself (FMI 2.0: on its
    ``<Real>`` element; FMI 3.0: on the variable's element), by variable name."""
    from xml.etree import ElementTree

    stated: dict[str, bool] = {}
    variables = ElementTree.fromstring(xml).find("ModelVariables")
    for element in variables if variables is not None else ():
        name = element.get("name")
        holders = [element, *element]  # FMI 3.0: the variable itself; FMI 2.0: its type element
        value = next((h.get("relativeQuantity") for h in holders if h.get("relativeQuantity") is not None), None)
        if name is not None and value is not None:
            stated[name] = value.strip() in ("true", "1")
    return stated


def _variable(v: Any, stated_relative: bool | None = None) -> Variable:
    declared = v.declaredType
    unit = v.unit or (getattr(declared, "unit", None) if declared is not None else None)
    relative = stated_relative if stated_relative is not None else v.relativeQuantity
    if relative is None and declared is not None:
        relative = getattr(declared, "relativeQuantity", None)
    shape = tuple(int(n) for n in (v.shape or ())) if (v.dimensions or v.shape) else ()
    if v.dimensions and not shape:
        shape = tuple(0 for _ in v.dimensions)  # dimensions given by structural parameters without a start
    start = v.start
    if isinstance(start, (list, tuple)):
        start = " ".join(str(s) for s in start)
    return Variable(name=v.name, type=KINDS.get(v.type, v.type), fmi_type=v.type, causality=v.causality,
                    variability=v.variability, initial=v.initial, start=None if start is None else str(start),
                    unit=unit or None, relative_quantity=bool(relative), description=v.description,
                    value_reference=int(v.valueReference), shape=shape, clocked=bool(v.clocks))


def unit_definitions(model_description: Any) -> dict[str, dict[str, float]]:
    """The units defined with a BaseUnit, by name: ``{"kg": 1, ..., "factor": f, "offset": o}`` (FMI 2.0 and 3.0)."""
    result = {}
    for u in model_description.unitDefinitions or []:
        b = u.baseUnit
        if b is None:
            continue
        entry = {k: int(getattr(b, k, 0) or 0) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")}
        entry["factor"] = float(b.factor) if getattr(b, "factor", None) is not None else 1.0
        entry["offset"] = float(b.offset) if getattr(b, "offset", None) is not None else 0.0
        result[u.name] = entry
    return result

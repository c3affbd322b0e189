"""What is known of a plant's mechanics beyond the nominal model: friction, moving mass, screw, backlash.

The plant-file table ``[mechanics]`` (and ``cosim identify``'s ``identified.toml``) fills a
:class:`PlantMechanics`. Every value is optional: ``None`` means unknown, and a controller must leave
the compensation that needs it off.

Keys of the table, per axis (``_x`` or ``_y``), all SI:

===============================  ========  ===============================================
key                              unit      meaning
===============================  ========  ===============================================
``coulomb_friction_{a}_N``       N         Coulomb (sliding) friction force at the table
``static_friction_{a}_N``        N         static (break-away, Stribeck peak) friction force
``stribeck_velocity_{a}_m_s``    m/s       Stribeck velocity
``viscous_friction_{a}_N_s_m``   N s/m     viscous friction at the table, beyond the nominal B
``moving_mass_{a}_kg``           kg        mass moved by the screw (table and what it carries)
``screw_stiffness_{a}_N_m``      N/m       axial stiffness of the screw drive
``backlash_{a}_m``               m         lost motion (total play) of the drive
``presliding_travel_{a}_m``      m         travel over which friction builds up after a reversal
``screw_damping_{a}_N_s_m``      N s/m     axial damping of the screw drive
``resonance_frequency_{a}_Hz``   Hz        first resonance of the axis (command to table)
``resonance_damping_{a}_ratio``  1         damping ratio of that resonance
``ground_stiffness_{a}_N_m``     N/m       spring from the table to the frame (none: 0)
``dead_time_{a}_s``              s         pure delay of the loop (command to measurement)
===============================  ========  ===============================================
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from cosim.errors import ConfigError

#: Field name of :class:`AxisMechanics` -> unit, in table-key order.
FIELDS = {
    "coulomb_friction": "N",
    "static_friction": "N",
    "stribeck_velocity": "m_s",
    "viscous_friction": "N_s_m",
    "moving_mass": "kg",
    "screw_stiffness": "N_m",
    "backlash": "m",
    "presliding_travel": "m",
    "screw_damping": "N_s_m",
    "resonance_frequency": "Hz",
    "resonance_damping": "ratio",
    "ground_stiffness": "N_m",
    "dead_time": "s",
}


def table_key(field: str, axis: str) -> str:
    """The ``[mechanics]`` key of one field of one axis, e.g. ``coulomb_friction_x_N``."""
    return f"{field}_{axis}_{FIELDS[field]}"


@dataclasses.dataclass(frozen=True)
class AxisMechanics:
    """Known mechanics of one axis; ``None`` = unknown. Units as in the module table."""

    coulomb_friction: float | None = None
    static_friction: float | None = None
    stribeck_velocity: float | None = None
    viscous_friction: float | None = None
    moving_mass: float | None = None
    screw_stiffness: float | None = None
    backlash: float | None = None
    presliding_travel: float | None = None
    screw_damping: float | None = None
    resonance_frequency: float | None = None
    resonance_damping: float | None = None
    ground_stiffness: float | None = None
    dead_time: float | None = None

    def __post_init__(self) -> None:
        for field in FIELDS:
            value = getattr(self, field)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise ConfigError(f"mechanics {field} must be a non-negative finite number or unknown, got {value!r}")
            if field in ("stribeck_velocity", "moving_mass", "screw_stiffness", "resonance_frequency") and value == 0:
                raise ConfigError(f"mechanics {field} must be positive, got 0")

    def known(self) -> dict[str, float]:
        """The fields that are known, as ``field -> value``."""
        return {f: getattr(self, f) for f in FIELDS if getattr(self, f) is not None}


@dataclasses.dataclass(frozen=True)
class PlantMechanics:
    """Known mechanics of both axes; the default knows nothing."""

    x: AxisMechanics = AxisMechanics()
    y: AxisMechanics = AxisMechanics()

    @classmethod
    def from_table(cls, table: Mapping[str, Any], where: str = "[mechanics]") -> "PlantMechanics":
        """Read a ``[mechanics]`` table (keys of the module table).

        Raises
        ------
        ConfigError
            An unknown key (with the accepted ones), or a value that is not a non-negative number.
        """
        keys = {table_key(f, a): (a, f) for a in "xy" for f in FIELDS}
        values: dict[str, dict[str, float]] = {"x": {}, "y": {}}
        for key, value in table.items():
            if key not in keys:
                raise ConfigError(f"{where}: unknown key {key!r}; accepted: {', '.join(keys)}")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{where}: {key} must be a number, got {value!r}")
            axis, field = keys[key]
            values[axis][field] = float(value)
        try:
            return cls(x=AxisMechanics(**values["x"]), y=AxisMechanics(**values["y"]))
        except ConfigError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    @staticmethod
    def accepted_keys() -> list[str]:
        """Every key of a ``[mechanics]`` table, X axis first."""
        return [table_key(f, a) for a in "xy" for f in FIELDS]

    def updated(self, table: Mapping[str, Any], where: str = "[mechanics]") -> "PlantMechanics":
        """These mechanics with the keys of ``table`` replaced (as :meth:`from_table` reads them)."""
        return PlantMechanics.from_table({**self.to_table(), **table}, where)

    def to_table(self) -> dict[str, float]:
        """The known values as ``[mechanics]`` keys (the inverse of :meth:`from_table`)."""
        return {table_key(f, a): v for a in "xy" for f, v in getattr(self, a).known().items()}

    def is_empty(self) -> bool:
        return not self.to_table()


def is_table_key(key: str) -> bool:
    """Is ``key`` one of the ``[mechanics]`` keys?"""
    return any(key == table_key(f, a) for a in "xy" for f in FIELDS)

"""The bundled plant's own description (``fmus/xytable.toml`` beside ``fmus/xytable.fmu``).

The description is a plant file of the bundled FMU. A run of the bundled FMU without a plant file
gives the controllers its ``[nominal]`` model and what its ``[[mechanics]]`` tables state, the way a
vendor's data sheet would: each table applies while the FMU's Boolean parameters named in its
``when`` table have those values (with ``nonlinear=false`` the plant has no friction, and the
controllers are told none). Any other FMU gets no description from here: its mechanics are unknown
unless a plant file or ``--nominal`` states them.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Mapping

from cosim.control.nominal import NominalPlant
from cosim.plants.plantfile.nominal import mechanics_for, read_mechanics, read_nominal, with_mechanics
from cosim.plants.plantfile.source import PlantSource

#: modelName and generationTool of the bundled XY table.
BUNDLED_MODEL = ("XYTable", "cosim fmus/framework")


def description_file(fmu_path: Path, model_name: str, generation_tool: str | None) -> Path | None:
    """The description beside the bundled FMU (``xytable.toml`` for ``xytable.fmu``); None for other FMUs."""
    if (model_name, generation_tool) != BUNDLED_MODEL:
        return None
    path = Path(fmu_path).with_suffix(".toml")
    return path if path.is_file() else None


def bundled_nominal(path: Path, parameter: Mapping[str, Any]) -> NominalPlant:
    """The nominal model and the mechanics ``path`` states for a plant whose parameters have the values
    ``parameter`` (a given value, else the start value, by name).

    The description is read without opening the FMU (``cosim plant --check`` checks its signals).

    Raises
    ------
    ConfigError
        A malformed description (unknown key, bad number, ``when`` naming no parameter).
    """
    path = Path(path)
    stat = path.stat()
    nominal, groups = _read_description(path, stat.st_mtime_ns, stat.st_size)
    return with_mechanics(nominal, mechanics_for(groups, parameter, str(path)))


@functools.lru_cache(maxsize=8)
def _read_description(path: Path, mtime_ns: int, size: int) -> tuple[NominalPlant, tuple]:
    """``[nominal]`` and the ``[mechanics]`` groups of ``path``, read once per version of the file (every point of a
    sweep runs with them)."""
    source = PlantSource(path)
    _kind, nominal = read_nominal(source, source.table(source.data, "nominal"))
    return nominal, tuple(read_mechanics(source, source.data.get("mechanics", {})))

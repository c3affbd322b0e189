"""A ``tuned.toml`` of ``cosim tune`` read back: the identified model and the preset with its tuned parameters."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from cosim.control.identified import nominal_of_tables
from cosim.control.nominal import NominalPlant
from cosim.errors import ConfigError

#: The tables of a tuned file.
TUNED_TABLES = ("nominal", "mechanics", "controller")


@dataclasses.dataclass(frozen=True)
class TunedFile:
    """What ``--tuned FILE`` gives a run.

    Attributes
    ----------
    path : Path
    nominal : NominalPlant
        The identified nominal model and mechanics (the controller's model).
    preset : str
        The preset the parameters are for.
    parameters : dict
        The preset's tuned parameters.
    """

    path: Path
    nominal: NominalPlant
    preset: str
    parameters: dict[str, Any]

    def describe(self) -> dict[str, Any]:
        """What ``summary.json`` records of it."""
        return {"file": str(self.path), "controller": self.preset, "parameters": dict(self.parameters)}


def load_tuned(path: str | Path) -> TunedFile:
    """Read a ``tuned.toml``.

    Raises
    ------
    ConfigError
        Missing file, bad TOML, unknown tables, no ``[controller]`` with its ``preset``, or bad model values.
    """
    from cosim.config import read_toml

    path = Path(path)
    data = read_toml(path, "tuned file")
    unknown = set(data) - set(TUNED_TABLES)
    if unknown:
        raise ConfigError(f"{path}: unknown tables {sorted(unknown)}; a tuned file has [nominal], [mechanics] and "
                          "[controller]")
    controller = data.get("controller")
    if not isinstance(controller, dict) or not isinstance(controller.get("preset"), str):
        raise ConfigError(f"{path}: no [controller] table with preset = \"...\" (write the file with `cosim tune "
                          "... --out DIR`; an identified.toml goes to --identified)")
    parameters = {k: v for k, v in controller.items() if k != "preset"}
    return TunedFile(path, nominal_of_tables(data, path), controller["preset"], parameters)


def controller_with_tuned(tuned: TunedFile, controller: Any, params: dict[str, Any], default_controller: Any
                          ) -> tuple[str, dict[str, Any]]:
    """The preset and parameters of a run with ``--tuned``: the file's preset (``controller`` must be it or the
    default) and its parameters, with those the run states on top.

    Raises
    ------
    ConfigError
        ``controller`` names another controller.
    """
    if controller not in (tuned.preset, default_controller):
        raise ConfigError(f"--tuned {tuned.path} was tuned for the preset {tuned.preset!r}, not {controller!r}: "
                          f"leave out --controller, or tune {controller!r} with `cosim tune --controller`")
    return tuned.preset, {**tuned.parameters, **params}

"""The controller's nominal model and mechanics read from an ``identified.toml`` of ``cosim identify``."""

from __future__ import annotations

from pathlib import Path

from cosim.control.mechanics import PlantMechanics
from cosim.control.nominal import NominalAxis, NominalPlant
from cosim.errors import ConfigError


def load_identified(path: str | Path) -> NominalPlant:
    """The nominal model and mechanics of an ``identified.toml`` (or any file with those two tables).

    Raises
    ------
    ConfigError
        Missing file, bad TOML, a table other than ``[nominal]``/``[mechanics]``, or bad values.
    """
    from cosim.config import read_toml

    path = Path(path)
    data = read_toml(path, "identified file")
    unknown = set(data) - {"nominal", "mechanics"}
    if unknown:
        hint = (" (a tuned.toml of `cosim tune`: pass it as --tuned)" if "controller" in unknown else "")
        raise ConfigError(f"{path}: unknown tables {sorted(unknown)}; an identified file has [nominal] and "
                          f"[mechanics] only{hint}")
    return nominal_of_tables(data, path)


def nominal_of_tables(data: dict, path: Path) -> NominalPlant:
    """The :class:`NominalPlant` of the ``[nominal]`` and ``[mechanics]`` tables of the file ``path``."""
    table = data.get("nominal")
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: no [nominal] table (write it with `cosim identify ... --out DIR`)")
    values = dict(table)
    kind = values.pop("kind", "rotary")
    try:
        if kind == "rotary":
            nominal = NominalPlant.from_mapping(values)
        elif kind == "linear":
            allowed = {f"{q}_{a}" for q in ("mass", "damping", "force_constant") for a in "xy"} | {"u_max"}
            extra = set(values) - allowed
            missing = allowed - {"u_max"} - set(values)
            if extra or missing:
                raise ConfigError(f"a linear [nominal] needs mass_x/_y, damping_x/_y, force_constant_x/_y and "
                                  f"optionally u_max (unknown {sorted(extra)}, missing {sorted(missing)})")
            u_max = float(values.get("u_max", 10.0))
            axes = {a: NominalAxis(J=float(values[f"mass_{a}"]), B=float(values[f"damping_{a}"]),
                                   K=float(values[f"force_constant_{a}"]), lead_m_per_rad=1.0, u_max=u_max)
                    for a in "xy"}
            nominal = NominalPlant(x=axes["x"], y=axes["y"])
        else:
            raise ConfigError(f"kind must be \"rotary\" or \"linear\", got {kind!r}")
    except (ConfigError, TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: [nominal]: {exc}") from None
    mechanics = PlantMechanics.from_table(data.get("mechanics", {}), where=f"{path}: [mechanics]")
    return NominalPlant(x=nominal.x, y=nominal.y, mechanics=mechanics)

"""The points of a sweep: swept names, grids, seeded Monte-Carlo draws, and the run configuration of a point."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from cosim.errors import ConfigError

if TYPE_CHECKING:
    from cosim.master.runner import RunConfig


SHORTHANDS = ("J_scale", "B_scale", "feed", "scenario")

PREFIXES = ("plant.", "controller.", "nominal.")


def _check_name(name: str) -> str:
    if name in SHORTHANDS or (name.startswith(PREFIXES) and name.split(".", 1)[1]):
        return name
    raise ConfigError(f"cannot sweep {name!r}: use plant.NAME, controller.NAME, nominal.NAME or one of "
                      f"{', '.join(SHORTHANDS)}")


#: The most points a sweep runs without an explicit ``--max-points``.
MAX_POINTS = 100_000


def check_point_count(count: int, max_points: int | None, what: str) -> None:
    """Refuse a sweep of more than :data:`MAX_POINTS` (or ``max_points``) points before anything is built."""
    from cosim.errors import LimitError

    limit = MAX_POINTS if max_points is None else max_points
    if count > limit:
        raise LimitError(f"{what} has {count:.3g} points, more than the limit of {limit:.3g}; sweep fewer values, "
                         f"or allow it with --max-points {count}")


def parse_axis(text: str, max_points: int | None = None) -> tuple[str, list[Any]]:
    """``NAME=v1,v2,...`` or ``NAME=start:stop:count`` (evenly spaced, both ends included)."""
    from cosim.config import parse_value

    name, sep, values = text.partition("=")
    if not sep or not values.strip():
        raise ConfigError(f"--grid expects NAME=v1,v2,... or NAME=start:stop:count, got {text!r}")
    name = _check_name(name.strip())
    if ":" in values:
        parts = values.split(":")
        try:
            start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
        except (ValueError, IndexError):
            raise ConfigError(f"--grid {text!r}: a range is start:stop:count with a whole count") from None
        if len(parts) != 3 or count < 1:
            raise ConfigError(f"--grid {text!r}: a range is start:stop:count with count >= 1")
        check_point_count(count, max_points, f"--grid {name}")
        return name, np.linspace(start, stop, count).tolist()
    try:
        return name, [parse_value(v.strip()) for v in values.split(",")]
    except ConfigError as exc:
        raise ConfigError(f"--grid {name}: {exc}") from None


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A random parameter: ``uniform`` on [a, b] or ``normal`` with mean a and standard deviation b."""

    name: str
    kind: str
    a: float
    b: float

    def draw(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.kind == "uniform":
            return rng.uniform(self.a, self.b, n)
        return rng.normal(self.a, self.b, n)


def parse_distribution(text: str) -> Distribution:
    """``NAME=uniform:a:b`` or ``NAME=normal:mean:std``."""
    name, sep, spec = text.partition("=")
    parts = spec.split(":")
    if not sep or len(parts) != 3 or parts[0] not in ("uniform", "normal"):
        raise ConfigError(f"--random expects NAME=uniform:a:b or NAME=normal:mean:std, got {text!r}")
    try:
        a, b = float(parts[1]), float(parts[2])
    except ValueError:
        raise ConfigError(f"--random {text!r}: the bounds must be numbers") from None
    if parts[0] == "uniform" and not b >= a or parts[0] == "normal" and not b >= 0:
        raise ConfigError(f"--random {text!r}: need a <= b (uniform) or std >= 0 (normal)")
    return Distribution(_check_name(name.strip()), parts[0], a, b)


def grid_points(axes: Sequence[tuple[str, list[Any]]], max_points: int | None = None) -> list[dict[str, Any]]:
    """Every combination of the axes' values, the last axis varying fastest."""
    names = [n for n, _ in axes]
    check_point_count(math.prod(len(v) for _, v in axes), max_points, "the grid")
    return [dict(zip(names, combo)) for combo in itertools.product(*(v for _, v in axes))]


def monte_carlo_points(distributions: Sequence[Distribution], n: int, seed: int,
                       max_points: int | None = None) -> list[dict[str, Any]]:
    """``n`` points drawn with ``numpy.random.default_rng(seed)``: the same seed, the same points."""
    if n < 1:
        raise ConfigError(f"--samples must be at least 1, got {n}")
    check_point_count(n, max_points, f"--samples {n}")
    rng = np.random.default_rng(seed)
    columns = {d.name: d.draw(rng, n) for d in distributions}
    return [{name: float(values[k]) for name, values in columns.items()} for k in range(n)]


def apply_point(base: "RunConfig", values: dict[str, Any], out: Path,
                plant_model: "PlantModel | None" = None) -> "RunConfig":
    """The run configuration of one point.

    ``plant_model`` (from :func:`plant_model`) is what a plant-file run needs: its nominal model and which
    FMU parameter holds ``J_x``, ``B_x``, ... ; without it the FMU's parameters are those names.
    """
    from cosim.control.nominal import NominalPlant

    params, cparams, nominal = dict(base.params), dict(base.controller_params), dict(base.nominal)
    changes: dict[str, Any] = {"out": out, "plot": False, "progress": False}
    nominal_plant = NominalPlant.from_mapping(nominal, base=plant_model.nominal if plant_model else None)
    nominal_values = nominal_plant.to_dict()

    def set_model(name: str, value: float) -> None:
        params.update(plant_model.fmu_values(name, value) if plant_model else {name: value})

    for name, value in values.items():
        if name in ("J_scale", "B_scale"):
            quantity = name[0]
            for axis in "xy":
                set_model(f"{quantity}_{axis}", nominal_values[f"{quantity}_{axis}"] * float(value))
        elif name == "feed":
            spec = base.trajectory
            changes["trajectory"] = f"{spec}{',' if ':' in spec else ':'}feed={float(value)!r}"
        elif name == "scenario":
            changes["scenario"] = str(value)
        else:
            prefix, key = name.split(".", 1)
            if prefix == "plant" and plant_model is not None and key in plant_model.refused:
                raise ConfigError(f"--grid {name}: {plant_model.refused[key]}")
            {"plant": params, "controller": cparams, "nominal": nominal}[prefix][key] = value
    return dataclasses.replace(base, params=params, controller_params=cparams, nominal=nominal, **changes)


@dataclasses.dataclass(frozen=True)
class PlantModel:
    """What a sweep over a plant file needs of it: the nominal model and the FMU parameters of ``J_x``, ...

    Attributes
    ----------
    nominal : NominalPlant
        The plant file's nominal model (before ``--nominal``).
    routes : dict
        ``J_x``, ``B_x``, ... (``mass_x`` ... of a linear model as ``J_x`` ...) -> (``fmu.variable``,
        gain, offset) from the SI value to the FMU's.
    path : Path
        The plant file.
    refused : dict
        ``plant.NAME`` names a sweep may not set (FMU inputs that ``[signals]`` drives every step, the commands)
        -> why, and how to load the axis instead.
    """

    nominal: Any
    routes: dict[str, tuple[str, float, float]]
    path: Path
    refused: dict[str, str] = dataclasses.field(default_factory=dict)

    def fmu_values(self, name: str, value: float) -> dict[str, float]:
        """``{"fmu.variable": FMU value}`` of model parameter ``name`` at ``value`` (SI)."""
        if name not in self.routes:
            mapped = ", ".join(self.routes) or "none"
            raise ConfigError(f"{self.path}: the sweep scales the plant's {name}, but [model_parameters] does not "
                              f"say which FMU parameter holds it (mapped: {mapped})")
        target, gain, offset = self.routes[name]
        return {target: gain * value + offset}


def plant_model(path: Path) -> PlantModel:
    """Read the plant file ``path`` once for a sweep (it is validated against its FMUs)."""
    from cosim.plants.plantfile import load_plant_file

    with load_plant_file(path) as description:
        routes = {name: (f"{r.fmu}.{r.variable}", r.affine.gain, r.affine.offset)
                  for name, r in description.model_parameters.items()}
        refused = {}
        for key in [*description.driven_inputs(), *description.inputs]:
            try:
                description.held_inputs({key: 0.0})
            except ConfigError as exc:
                refused[key] = str(exc).removeprefix(f"--param {key}: ")
        return PlantModel(description.nominal, routes, Path(path), refused)


def check_points(base: "RunConfig", points: list[dict[str, Any]], plant_model: "PlantModel | None" = None) -> None:
    """Refuse a sweep whose base run or any swept name or value cannot run, before any point runs.

    The first point, and each other value of each swept name on it, is set up as its run would be and stepped
    once in memory (the FMU, its parameters, the controller and its parameters, the trajectory, the scenario).

    Raises
    ------
    CosimError
        Of the first probe that fails, its message naming the swept value (``--grid NAME=VALUE: ...``).
    """
    from cosim.errors import ConfigError, CosimError, VariableError
    from cosim.master.runner import PlantCache, check_options, run

    check_options(base)
    if not points:
        return
    first = points[0]
    probes = [dict(first)]
    seen = {(name, repr(value)) for name, value in first.items()}
    for point in points[1:]:
        for name, value in point.items():
            if (name, repr(value)) not in seen:
                seen.add((name, repr(value)))
                probes.append({**first, name: value})
    cache = PlantCache()
    try:
        for probe in probes:
            changed = [name for name in probe if name not in first or probe[name] is not first[name]]
            try:
                config = dataclasses.replace(apply_point(base, probe, Path("."), plant_model), out=None,
                                             stop_time_s=base.step_s, isolate=False, timeout_s=None)
                run(config, cache)
            except CosimError as exc:
                where = (f"the point with {changed[0]}={probe[changed[0]]!r}" if changed else
                         f"its first point ({', '.join(f'{name}={value!r}' for name, value in first.items())})")
                # a name the sweep's options spell that the plant lacks is a mistake in the options: exit 2
                kind = ConfigError if isinstance(exc, VariableError) else type(exc)
                raise kind(f"the sweep was not started: {where} cannot run: {exc}") from exc
    finally:
        cache.close()

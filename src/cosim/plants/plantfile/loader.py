"""Reading a plant file: every table checked against its FMUs before the first step."""

from __future__ import annotations

from pathlib import Path

from cosim.fmi import FmuArchive
from cosim.plants.plantfile.connections import read_connections
from cosim.plants.plantfile.description import PlantDescription
from cosim.plants.plantfile.fmus import read_fmus
from cosim.plants.plantfile.nominal import read_mechanics, read_nominal
from cosim.plants.plantfile.routes import Feeds, read_model_parameters, read_signals
from cosim.plants.plantfile.source import PlantSource
from cosim.plants.order import Link, direct_outputs, late_links, stepping_order

TOP_LEVEL_TABLES = ("plant", "fmu", "nominal", "mechanics", "signals", "model_parameters", "connections")


def load_plant_file(path: str | Path, interface: str | None = None, tolerance: float | None = None
                    ) -> PlantDescription:
    """Read and validate a plant file against its FMUs.

    ``interface`` and ``tolerance`` (``--interface``, ``--tolerance``) are the defaults of every ``[fmu.NAME]``
    that does not give its own: the FMI interface to run and the Model Exchange solver's relative tolerance.

    Raises
    ------
    ConfigError
        Bad TOML, unknown keys, missing signals, unit mismatches, bad nominal model.
    FmuFileError
        A missing or unusable FMU file (with the line that names it).
    VariableError
        A variable that does not exist (with close matches) or cannot be used as mapped.
    """
    source = PlantSource(Path(path))
    archives: dict[tuple, FmuArchive] = {}
    try:
        return _read(source, archives, {"interface": interface, "tolerance": tolerance})
    except BaseException:
        for archive in archives.values():
            archive.close()
        raise


def _read(source: PlantSource, archives: dict, run_options: dict) -> PlantDescription:
    data = source.data
    source.check_keys(data, (), TOP_LEVEL_TABLES)
    plant = source.table(data, "plant")
    source.check_keys(plant, ("plant",), {"name", "order", "description"})
    fmus = read_fmus(source, source.table(data, "fmu"), plant.get("order"), archives, run_options)
    units = {u.name: u for u in fmus}
    kind, nominal = read_nominal(source, source.table(data, "nominal"))
    mechanics = read_mechanics(source, data.get("mechanics", {}))
    feeds = Feeds()
    inputs, outputs, starts = read_signals(source, units, feeds, source.table(data, "signals"), kind)
    model = read_model_parameters(source, units, feeds, source.table(data, "model_parameters"), kind)
    connections = read_connections(source, units, feeds, data.get("connections", []))
    links = connection_links(units, connections)
    if plant.get("order") is None:
        fed = [route.fmu for route in inputs.values()]
        order = stepping_order([u.name for u in fmus], links, fed)
        fmus = [units[name] for name in order]
    late = [link.label for link in late_links([u.name for u in fmus], links)]
    return PlantDescription(path=source.path, name=str(plant.get("name", source.path.stem)), nominal_kind=kind,
                            nominal=nominal, fmus=fmus, inputs=inputs, outputs=outputs, starts=starts,
                            model_parameters=model, connections=connections,
                            order_given=plant.get("order") is not None, late_connections=late,
                            input_sums=feeds.sums(), mechanics_groups=mechanics, run_options=dict(run_options),
                            _archives=list(archives.values())).with_file_mechanics()


def connection_links(units, connections) -> list[Link]:
    """The ``[[connections]]`` as links between instances, each ``direct`` unless the source FMU's
    ModelStructure says its output depends on none of its inputs."""
    direct = {name: direct_outputs(unit.archive) for name, unit in units.items()}
    return [Link(c.source_fmu, c.target_fmu, direct[c.source_fmu] is None or c.source_variable in direct[c.source_fmu],
                 f"{c.source_fmu}.{c.source_variable} -> {c.target_fmu}.{c.target_variable}") for c in connections]

"""Plant description files: a vendor FMU (or several) described in TOML, with units.

A plant file says which FMU files make up the plant, how the controller's signals map onto their
variables, which parameters set the start position and the model parameters that scenarios change,
and the controller's nominal model. ``cosim run --plant PLANT.toml`` runs it; ``cosim plant --fmu
FMU --template`` writes a starting file; ``cosim plant --check PLANT.toml`` validates one. The format
is documented in the README ("Bring your own FMU"). Every problem is reported before the first step,
as ``FILE:LINE: [table] key: what is wrong``.

Modules: :mod:`.source` (TOML and line numbers), :mod:`.fmus` (``[fmu.*]``), :mod:`.variables`
(variables, units, gains), :mod:`.routes` (``[signals]``, ``[model_parameters]``), :mod:`.connections`,
:mod:`.nominal`, :mod:`.loader` (all of it in order), :mod:`.description` (the result),
and :mod:`.template`; the command is :mod:`cosim.cli.plant`.
"""

from cosim.plants.plantfile.description import (INPUT_ORDER, NOMINAL_KEYS, OUTPUT_ORDER, REQUIRED_SIGNALS, SIGNALS,
                                                Connection, FmuUnit, PlantDescription, Route)
from cosim.plants.plantfile.loader import load_plant_file
from cosim.plants.plantfile.template import template_text

__all__ = ["Connection", "FmuUnit", "INPUT_ORDER", "NOMINAL_KEYS", "OUTPUT_ORDER", "PlantDescription",
           "REQUIRED_SIGNALS", "Route", "SIGNALS", "load_plant_file", "template_text"]

"""cosim: fixed-step FMI 2.0/3.0 co-simulation of multi-axis servo controllers.

The Python API (:mod:`cosim.api`)::

    import cosim

    result = cosim.simulate(controller="ccc_dob", trajectory="circle", scenario="dc_disturbance")
    result.timeseries["contour_error"]        # numpy array [m], one value per step
    result.summary["contour_error_max_um"]

Its names are loaded on first use, so that ``import cosim`` (and every ``cosim`` command) imports only what it
needs.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import TYPE_CHECKING, Any

from cosim.version import __version__

#: Public name -> the module that defines it.
_EXPORTS = {
    "simulate": "cosim.api.simulate", "Result": "cosim.api.simulate",
    "identify": "cosim.api.identify", "Identified": "cosim.api.identify",
    "circular_test": "cosim.api.studies", "CircularTestResult": "cosim.api.studies",
    "sweep": "cosim.api.studies", "SweepResult": "cosim.api.studies",
    "tune": "cosim.api.tune", "Tuned": "cosim.api.tune",
    "Controller": "cosim.control.controller", "Reference": "cosim.control.controller",
    "Measurement": "cosim.control.controller", "NominalPlant": "cosim.control.nominal",
    "from_spec": "cosim.trajectories",
}

__all__ = ["__version__", *_EXPORTS]

if TYPE_CHECKING:  # what type checkers and documentation tools see
    from cosim.api.identify import Identified, identify
    from cosim.api.simulate import Result, simulate
    from cosim.api.studies import CircularTestResult, SweepResult, circular_test, sweep
    from cosim.api.tune import Tuned, tune
    from cosim.control.controller import Controller, Measurement, Reference
    from cosim.control.nominal import NominalPlant
    from cosim.trajectories import from_spec


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        if importlib.util.find_spec(f"cosim.{name}") is not None:  # a subpackage: cosim.errors, cosim.api, ...
            return importlib.import_module(f"cosim.{name}")
        raise AttributeError(f"module 'cosim' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)

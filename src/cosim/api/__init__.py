"""cosim's Python API: runs, identification and studies called with keyword arguments, returning arrays and
tables; the ``cosim`` command line is a layer over the same functions.

:mod:`.simulate` (one run), :mod:`.identify` (the plant's model measured), :mod:`.studies` (the circular test,
sweeps), :mod:`.tune` (a preset designed for the plant). Everything here is also importable from :mod:`cosim` itself.
"""

from cosim.api.identify import Identified, identify
from cosim.api.simulate import Result, simulate
from cosim.api.studies import CircularTestResult, SweepResult, circular_test, sweep
from cosim.api.tune import Tuned, tune

__all__ = ["CircularTestResult", "Identified", "Result", "SweepResult", "Tuned", "circular_test", "identify",
           "simulate", "sweep", "tune"]

"""cosim: fixed-step FMI 2.0 co-simulation of multi-axis servo controllers."""

from cosim.version import __version__

__all__ = ["__version__"]

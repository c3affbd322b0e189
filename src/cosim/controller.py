"""The controller interface, where user controller files import it from (see :mod:`cosim.control.controller`)."""

from cosim.control.controller import Controller, Measurement, Reference
from cosim.controllers.loading import load_controller_class, make_controller

__all__ = ["Controller", "Measurement", "Reference", "load_controller_class", "make_controller"]

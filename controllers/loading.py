"""A controller from its spec: a preset name, a ``.py`` file, or a :class:`~cosim.control.controller.Controller`
subclass, built with its keyword parameters; its failures as cosim's errors."""

from __future__ import annotations

import difflib
import importlib.util
import inspect
import re
from pathlib import Path
from typing import Any, Mapping

from cosim.control.controller import Controller
from cosim.control.nominal import NominalPlant
from cosim.errors import ConfigError, ControllerError, CosimError
from cosim.values import not_a_regular_file


def controller_label(spec: str | type[Controller]) -> str:
    """How a controller spec is named in messages and ``summary.json``: the spec, or a class's qualified name."""
    if isinstance(spec, type):
        return f"{spec.__module__}.{spec.__qualname__}"
    return str(spec)


def load_controller_class(spec: str | type[Controller]) -> type[Controller]:
    """Find a controller class from a preset name (``p``, ``ccc``, ...), a ``path/to/file.py``, or take the
    :class:`Controller` subclass given.

    A file must define exactly one :class:`Controller` subclass, or name it ``CONTROLLER``.
    """
    from cosim.controllers import PRESETS

    if isinstance(spec, type):
        if not issubclass(spec, Controller) or spec is Controller:
            raise ConfigError(f"controller {controller_label(spec)} is not a subclass of cosim.Controller; derive "
                              "it from cosim.Controller and implement update() and reset()")
        return spec

    preset = PRESETS.get(spec, PRESETS.get(str(spec).strip().lower()))
    if preset is not None:
        return preset
    path = Path(spec)
    if path.suffix != ".py":
        names = ", ".join(sorted(PRESETS))
        raise ConfigError(f"unknown controller {spec!r}{_nearest(str(spec).lower(), PRESETS)}: use one of {names}, "
                          "'none', or a path to a .py file")
    problem = not_a_regular_file(path)
    if problem:
        raise ConfigError(f"controller file {spec} {problem}")
    if not path.is_file():
        raise ConfigError(f"controller file {spec} does not exist")
    module_spec = importlib.util.spec_from_file_location(f"cosim_user_controller_{path.stem}", path)
    module = importlib.util.module_from_spec(module_spec)
    try:
        module_spec.loader.exec_module(module)
    except SystemExit as exc:  # a controller failure, not cosim's own exit
        raise ControllerError(f"controller file {spec} called sys.exit({exc.code!r}) while it was imported; a "
                              "controller file must only define its class") from exc
    except RecursionError as exc:
        raise ConfigError(f"controller file {spec} failed to import: it recursed too deeply") from exc
    except Exception as exc:  # a user's file: report, don't crash
        raise ConfigError(f"controller file {spec} failed to import: {type(exc).__name__}: {exc}") from exc
    chosen = getattr(module, "CONTROLLER", None)
    if chosen is None:
        found = [v for v in vars(module).values()
                 if isinstance(v, type) and issubclass(v, Controller) and v is not Controller
                 and v.__module__ == module.__name__]
        if len(found) != 1:
            raise ConfigError(f"controller file {spec} defines {len(found)} Controller subclasses; "
                              "define exactly one, or set CONTROLLER = YourClass")
        chosen = found[0]
    if not (isinstance(chosen, type) and issubclass(chosen, Controller)):
        raise ConfigError(f"CONTROLLER in {spec} is not a subclass of cosim.controller.Controller")
    return chosen


def make_controller(spec: str | type[Controller], sample_time_s: float, nominal: NominalPlant,
                    params: Mapping[str, Any] | None = None) -> Controller:
    """Build a controller from a preset name, a file or a class, with keyword parameters ``params``."""
    cls = load_controller_class(spec)
    spec = controller_label(spec)
    try:
        controller = cls(sample_time_s, nominal, **dict(params or {}))
    except CosimError:
        raise
    except TypeError as exc:
        raise ConfigError(f"controller {spec!r}: {_parameter_problem(cls, exc)}") from exc
    except (ValueError, ArithmeticError) as exc:  # a parameter value the design cannot use
        model = ", ".join(f"{q}_{a} {getattr(getattr(nominal, a), q):.4g}" for a in "xy" for q in "JB")
        raise ConfigError(f"controller {spec!r} cannot be designed for a sample time of {sample_time_s:g} s, the "
                          f"nominal model ({model}) and these parameters ({_listed(params)}): {type(exc).__name__}: "
                          f"{exc}; choose values in the range the controller documents") from exc
    except (Exception, SystemExit) as exc:  # the controller's own code
        raise ControllerError(f"controller {spec!r} failed in __init__: {_failure(exc)}") from exc
    check_signal_names(controller, spec)
    return controller


def controller_parameters(controller: Controller, spec: str) -> dict[str, Any]:
    """``controller.parameters()``, its failure a :class:`ControllerError`."""
    try:
        values = controller.parameters()
    except CosimError:
        raise
    except (Exception, SystemExit) as exc:
        raise ControllerError(f"controller {spec!r} failed in parameters(): {_failure(exc)}") from exc
    if not isinstance(values, Mapping):
        raise ControllerError(f"controller {spec!r}: parameters() must return a dict of name: value, got "
                              f"{type(values).__name__}")
    return dict(values)


def check_signal_names(controller: Controller, spec: str) -> None:
    """Refuse ``signal_names`` that are not a tuple or list of non-empty, printable strings (:class:`ConfigError`)."""
    names = controller.signal_names
    if isinstance(names, (str, bytes)) or not isinstance(names, (tuple, list)):
        raise ConfigError(f"controller {spec!r}: signal_names must be a tuple of names, e.g. ({names!r},), not "
                          f"{type(names).__name__} {names!r}")
    for name in names:
        if not isinstance(name, str) or not name.strip():
            raise ConfigError(f"controller {spec!r}: every entry of signal_names must be a non-empty string, got "
                              f"{name!r}")
        if not name.isprintable():
            raise ConfigError(f"controller {spec!r}: signal name {name!r} holds a line break or control character; "
                              "use letters, digits and _")


def keyword_parameters(cls: type[Controller]) -> list[str]:
    """The keyword parameters of ``cls``'s constructor, those its bases take through ``**kwargs`` included."""
    names: list[str] = []
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        try:
            signature = inspect.signature(init)
        except (TypeError, ValueError):
            break
        parameters = list(signature.parameters.values())[3:]  # self, sample_time_s, nominal
        names += [p.name for p in parameters if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)
                  and p.name not in names]
        if not any(p.kind is p.VAR_KEYWORD for p in parameters):
            break
    return names


def _parameter_problem(cls: type[Controller], exc: TypeError) -> str:
    """The constructor's TypeError in the user's words: the parameter not known, its nearest names, the list."""
    match = re.search(r"unexpected keyword argument '([^']+)'", str(exc))
    known = keyword_parameters(cls)
    if match is None or not known:
        return str(exc)
    name = match.group(1)
    return (f"no parameter named {name!r} (--controller-param {name}=...){_nearest(name, known)}. Its "
            f"parameters: {', '.join(known)}")


def _nearest(name: str, known) -> str:
    """`` (did you mean 'x'?)`` for the names in ``known`` closest to ``name``, else an empty string."""
    close = difflib.get_close_matches(name, list(known), n=3, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"


def _listed(params: Mapping[str, Any] | None) -> str:
    return ", ".join(f"{k}={v!r}" for k, v in (params or {}).items()) or "the defaults"


def _failure(exc: BaseException) -> str:
    if isinstance(exc, SystemExit):
        return f"it called sys.exit({exc.code!r})"
    return f"{type(exc).__name__}: {exc}"

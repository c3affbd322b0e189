"""Where the bundled plant's files are: ``xytable.fmu``, its description and the C sources it is built from.

In a source checkout they are the repository's ``fmus/`` folder; an installed package carries the
same files as package data in ``cosim/fmus/`` (``pyproject.toml`` maps that folder, so there is one
copy).
"""

from __future__ import annotations

from pathlib import Path

from cosim.errors import ConfigError

#: File name of the bundled plant FMU.
BUNDLED_FMU_NAME = "xytable.fmu"

_PACKAGE_DIR = Path(__file__).resolve().parent


def fmus_dir() -> Path:
    """The folder holding ``xytable.fmu``, ``framework/`` and the model folders.

    Raises
    ------
    ConfigError
        If neither the installed package nor the source checkout has it (a broken installation).
    """
    candidates = (_PACKAGE_DIR / "fmus", _PACKAGE_DIR.parents[1] / "fmus")  # installed; src/cosim of a checkout
    for candidate in candidates:
        if (candidate / "framework").is_dir():
            return candidate
    raise ConfigError("the bundled plant's folder is missing (looked in " + ", ".join(map(str, candidates)) +
                      "); reinstall cosim (pip install --force-reinstall xycosim)")


def is_installed_copy(folder: Path) -> bool:
    """True if ``folder`` is the package-data copy of an installed cosim (not to be written to), not a checkout's."""
    return Path(folder).resolve() == (_PACKAGE_DIR / "fmus").resolve()


def bundled_fmu() -> Path:
    """The bundled plant FMU (``fmus/xytable.fmu``); :class:`ConfigError` if it is missing."""
    path = fmus_dir() / BUNDLED_FMU_NAME
    if not path.is_file():
        raise ConfigError(f"the bundled plant {path} is missing; rebuild it with `cosim build-fmu` "
                          "or reinstall cosim")
    return path

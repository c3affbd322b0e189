"""The measured frequency responses of ``cosim identify``, kept beside ``identified.toml`` for ``cosim tune``."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from cosim.errors import ConfigError

#: File of the measured frequency responses that ``cosim identify`` writes beside ``identified.toml``.
FRF_FILE = "frequency_response.npz"


@dataclasses.dataclass(frozen=True)
class MeasuredResponse:
    """The multisine lines of ``cosim identify``: command [V] to table position [m], and to motor angle x lead."""

    frequency_Hz: np.ndarray
    table: np.ndarray
    motor: np.ndarray | None


def save_measured(path: Path, responses: dict[str, MeasuredResponse]) -> None:
    """Write the measured responses of each axis to ``path`` (``.npz``)."""
    arrays = {}
    for name, r in responses.items():
        arrays[f"{name}.frequency_Hz"] = r.frequency_Hz
        arrays[f"{name}.table"] = r.table
        if r.motor is not None:
            arrays[f"{name}.motor"] = r.motor
    np.savez_compressed(path, **arrays)


def load_measured(path: Path) -> dict[str, MeasuredResponse]:
    """The measured responses of :func:`save_measured`, per axis.

    Raises
    ------
    ConfigError
        The file is missing or is not such a file.
    """
    if not Path(path).is_file():
        raise ConfigError(f"{path}: no measured frequency response (run `cosim identify --out DIR`, which writes "
                          f"{FRF_FILE} beside identified.toml)")
    try:
        with np.load(path) as data:
            arrays = {key: data[key] for key in data.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a frequency-response file of cosim identify ({exc})") from None
    axes = sorted({key.split(".")[0] for key in arrays})
    return {a: MeasuredResponse(arrays[f"{a}.frequency_Hz"], arrays[f"{a}.table"], arrays.get(f"{a}.motor"))
            for a in axes if f"{a}.frequency_Hz" in arrays and f"{a}.table" in arrays}

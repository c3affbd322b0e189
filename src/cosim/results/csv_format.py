"""CSV text of recorded rows: one number format for every run, C or Python.

Every value is written as ``"%.17g"``: 17 significant digits, which read back to the same float64
(round-trip exact), with ``nan``, ``inf`` and ``-inf`` for non-finite values. The native helper
(:mod:`cosim.native`) formats about ten times faster than Python and releases the GIL while it
works, so a writer thread formats on another core while the master steps; without it the same
bytes come from Python's ``%`` operator.
"""

from __future__ import annotations

import ctypes

import numpy as np

from cosim import native

#: The format of every value.
VALUE_FORMAT = "%.17g"
#: Upper bound of the characters of one value and its separator.
_VALUE_WIDTH = 32


def format_rows(rows: np.ndarray) -> bytes:
    """The CSV lines of a 2-D float64 block (no header), one line per row."""
    return bytes(RowFormatter().format(rows))


class RowFormatter:
    """Formats blocks of rows into one buffer it keeps, so that a recorder's chunks cost no allocation.

    The view :meth:`format` returns is valid until its next call.
    """

    def __init__(self) -> None:
        self._buffer = np.empty(0, dtype=np.uint8)

    def format(self, rows: np.ndarray) -> memoryview:
        """The CSV lines of a 2-D float64 block (no header), one line per row."""
        block = np.ascontiguousarray(rows, dtype=np.float64)
        if block.ndim != 2:
            raise ValueError("format_rows needs a 2-D block")
        n_rows, n_cols = block.shape
        if n_rows == 0:
            return memoryview(b"")
        lib = native.library()
        if lib is None or n_cols == 0:
            line = ",".join([VALUE_FORMAT] * n_cols) + "\n"
            return memoryview(((line * n_rows) % tuple(block.ravel().tolist())).encode())
        size = block.size * _VALUE_WIDTH + 64
        if self._buffer.size < size:
            self._buffer = np.empty(size, dtype=np.uint8)
        length = lib.cosim_format_csv(block.ctypes.data, n_rows, n_cols, self._buffer.ctypes.data, size)
        if length < 0:  # pragma: no cover - the buffer is sized for the widest value
            raise RuntimeError("CSV buffer too small")
        return memoryview(self._buffer)[:length]


def header_line(columns) -> bytes:
    """The header row: every name in double quotes (FMI Cross-Check layout), a ``"`` inside doubled (RFC 4180)."""
    return (",".join('"' + c.replace('"', '""') + '"' for c in columns) + "\n").encode()

"""Observers of a run: the time-series recorder, the error statistics and the progress bar."""

from __future__ import annotations

import logging
import os
import queue
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from cosim import native
from cosim.errors import OutputError
from cosim.results.observer import Observer, RunOutcome
from cosim.results.csv_format import RowFormatter, header_line
from cosim.results.progress import Progress
from cosim.trajectories.base import Trajectory


class CsvRecorder(Observer):
    """Streams every recorded row to a CSV file in the FMI Cross-Check layout.

    The header row quotes the names; the first column is ``time`` [s]; every value has 17
    significant digits (:mod:`cosim.results.csv_format`), so the file reads back to the recorded
    floats. Each chunk is appended and flushed, so a run that fails keeps on disk every row
    computed before the failure.

    On long runs (``background_from_steps`` and more, with a second core and the native
    formatter) a thread of this process formats and writes the chunks while the master steps on:
    the native formatter releases the GIL, so the two run on two cores. The thread receives no
    signals; :meth:`finish` waits until it has written everything it was given.

    Parameters
    ----------
    path : Path
        The CSV file (created or overwritten).
    background : bool or None
        Write from a thread; ``None`` decides from the run length and the core count.
    background_from_steps : int
        Run length from which ``background=None`` uses the thread.
    """

    def __init__(self, path: str | Path, background: bool | None = None,
                 background_from_steps: int = 20_000) -> None:
        self.path = Path(path)
        self.background = background
        self.background_from_steps = background_from_steps
        self._fh = None
        self._thread: threading.Thread | None = None
        self._formatter = RowFormatter()
        self.rows_written = 0
        #: Why the file is incomplete, if it is (writing failed).
        self.error: str | None = None

    def start(self, columns: Sequence[str], total_steps: int) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = self.path.open("wb", buffering=0)  # unbuffered: what a write returns is on disk or refused
        self._write_all(header_line(columns))
        self._good_bytes = self._fh.tell()
        background = self.background
        if background is None:
            background = (total_steps >= self.background_from_steps and (os.cpu_count() or 1) >= 2
                          and native.library() is not None)
        if background:
            # bounded: 16 blocks (about 13 MB) keep memory flat if the disk falls behind
            self._queue: queue.Queue = queue.Queue(maxsize=16)
            self._thread = threading.Thread(target=self._write_queued, name="cosim-csv-writer", daemon=True)
            self._thread.start()

    def _write(self, rows: np.ndarray) -> None:
        try:
            self._write_all(self._formatter.format(rows))
        except OSError:  # a full disk, a size limit: cut the file back to the rows written whole
            self._cut_back()
            raise
        self._good_bytes = self._fh.tell()
        self.rows_written += len(rows)

    def _write_all(self, data: bytes | memoryview) -> None:
        view = memoryview(data)
        while view:
            view = view[self._fh.write(view):]

    def _cut_back(self) -> None:
        import contextlib

        with contextlib.suppress(OSError, ValueError):
            os.truncate(self._fh.fileno(), self._good_bytes)
            self._fh.seek(self._good_bytes)

    def _write_queued(self) -> None:
        while True:
            rows = self._queue.get()
            if rows is None:
                return
            if self.error is None:
                try:
                    self._write(rows)
                except OSError as exc:  # full disk, size limit: reported by finish()
                    self.error = self._failure(exc)

    def _failure(self, exc: OSError) -> str:
        return f"{OutputError.from_os_error(exc, self.path)}; the file lacks the last rows"

    def chunk(self, rows: np.ndarray) -> None:
        if self._thread is not None:
            self._queue.put(np.array(rows, dtype=np.float64))  # a copy: the block is refilled
        elif self.error is None:
            try:
                self._write(rows)
            except OSError as exc:
                self.error = self._failure(exc)

    def finish(self, outcome: RunOutcome) -> None:
        if self._thread is not None:
            thread, self._thread = self._thread, None
            self._queue.put(None)
            thread.join()
        if self._fh is not None:
            try:
                self._fh.close()
            except OSError as exc:
                self.error = self.error or self._failure(exc)
            self._fh = None
        if self.error:
            logging.getLogger("cosim.run").error(self.error)


class NpyRecorder(Observer):
    """Streams every recorded row to a binary ``.npy`` file (float64, rows x columns).

    Ten times cheaper per row than CSV. The header is rewritten after every chunk, so the file
    is always a valid ``.npy`` holding exactly the rows written so far; the column names go to
    ``<name>.columns.txt`` beside it. Read it with ``numpy.load(path, mmap_mode="r")``.
    """

    HEADER_BYTES = 128  # fixed, so the shape can grow in place

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fh = None
        self.rows_written = 0

    def _header(self) -> bytes:
        text = repr({"descr": "<f8", "fortran_order": False, "shape": (self.rows_written, self._ncols)})
        magic = b"\x93NUMPY\x01\x00"
        pad = self.HEADER_BYTES - len(magic) - 2 - len(text) - 1
        return magic + (self.HEADER_BYTES - len(magic) - 2).to_bytes(2, "little") + text.encode() + b" " * pad + b"\n"

    def start(self, columns: Sequence[str], total_steps: int) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._ncols = len(columns)
        self.path.with_suffix(".columns.txt").write_text("\n".join(columns) + "\n")
        self._fh = self.path.open("wb")
        self._fh.write(self._header())

    def chunk(self, rows: np.ndarray) -> None:
        self._fh.write(np.ascontiguousarray(rows, dtype="<f8").tobytes())
        self.rows_written += len(rows)
        end = self._fh.tell()
        self._fh.seek(0)
        self._fh.write(self._header())
        self._fh.seek(end)
        self._fh.flush()

    def finish(self, outcome: RunOutcome) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class CountingRecorder(Observer):
    """Records nothing but the number of rows (runs that only need their summary)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.rows_written = 0

    def chunk(self, rows: np.ndarray) -> None:
        self.rows_written += len(rows)


class ErrorObserver(Observer):
    """Accumulates the tracking and contour error statistics over the trajectory's motion window."""

    def __init__(self, trajectory: Trajectory, x_column: str = "x", y_column: str = "y") -> None:
        from cosim.metrics.statistics import ErrorStatistics

        self.statistics = ErrorStatistics.for_trajectory(trajectory)
        self._names = ("time", "x_ref", "y_ref", x_column, y_column, "contour_error", "contour_error_estimate")

    def start(self, columns: Sequence[str], total_steps: int) -> None:
        self._index = [list(columns).index(n) for n in self._names]

    def chunk(self, rows: np.ndarray) -> None:
        self.statistics.add(*(rows[:, k] for k in self._index))

    def summary(self) -> dict:
        return self.statistics.summary()


class ToolPointErrorObserver(Observer):
    """Tracking and contour error statistics of the tool point ``x_true, y_true``, where the plant outputs it.

    Its keys are those of :class:`ErrorObserver` for ``tracking_error``, ``contour_error``, ``e_x`` and ``e_y``
    with the signal renamed ``..._true`` (``contour_error_true_mean_um``, ``tracking_error_true_max_mm``, ...,
    ``contour_error_true_max_time_s``); a run without those outputs adds nothing.
    """

    SIGNALS = ("tracking_error", "contour_error", "e_x", "e_y")
    _COLUMNS = ("time", "x_ref", "y_ref", "x_true", "y_true")

    def __init__(self, trajectory: Trajectory) -> None:
        from cosim.metrics.statistics import ErrorStatistics

        self.trajectory = trajectory
        self.statistics = ErrorStatistics.for_trajectory(trajectory)
        self._index: list[int] | None = None

    def start(self, columns: Sequence[str], total_steps: int) -> None:
        names = list(columns)
        self._index = [names.index(n) for n in self._COLUMNS] if all(n in names for n in self._COLUMNS) else None

    def chunk(self, rows: np.ndarray) -> None:
        if self._index is None:
            return
        t, x_ref, y_ref, x, y = (rows[:, k] for k in self._index)
        window = self.statistics.window_s
        inside = (t >= window[0]) & (t <= window[1])
        contour = np.full(t.shape, np.nan)
        if inside.any():
            contour[inside] = self.trajectory.contour_error_m(x[inside], y[inside])
        self.statistics.add(t, x_ref, y_ref, x, y, contour, np.zeros_like(t))

    def summary(self) -> dict:
        if self._index is None:
            return {}
        out = {}
        for key, value in self.statistics.summary().items():
            signal = next((s for s in self.SIGNALS if key.startswith(s + "_") and not key.startswith(
                "contour_error_estimate")), None)
            if signal is not None:
                out[f"{signal}_true{key[len(signal):]}"] = value
        return out


class ProgressBar(Observer):
    """The run's progress (:class:`cosim.results.progress.Progress`), drawn once it takes longer than ``after_s``.

    Nothing is written unless ``stream`` (default standard error) is a terminal.
    """

    def __init__(self, stream: TextIO | None = None, after_s: float = 2.0) -> None:
        self.stream = stream
        self.after_s = after_s
        self._bar: Progress | None = None

    def start(self, columns: Sequence[str], total_steps: int) -> None:
        self._bar = Progress(total_steps + 1, "run", unit="step", stream=self.stream, delay_s=self.after_s)

    def chunk(self, rows: np.ndarray) -> None:
        if self._bar is not None:
            self._bar.advance(len(rows), t_s=f"{rows[-1, 0]:.3f}")

    def finish(self, outcome: RunOutcome) -> None:
        if self._bar is not None:
            self._bar.close()


class MemoryRecorder(Observer):
    """Keeps every recorded row in memory (runs that write nothing to disk).

    :meth:`timeseries` gives the same columns and values a :class:`CsvRecorder` writes.
    """

    def __init__(self) -> None:
        self.path = None
        self.rows_written = 0
        self._columns: list[str] = []
        self._blocks: list[np.ndarray] = []

    def start(self, columns: Sequence[str], total_steps: int) -> None:
        self._columns = list(columns)

    def chunk(self, rows: np.ndarray) -> None:
        self._blocks.append(np.array(rows, dtype=np.float64))  # a copy: the block is refilled
        self.rows_written += len(rows)

    def timeseries(self) -> dict[str, np.ndarray]:
        """Column name -> values of every recorded row (empty arrays before the first row)."""
        rows = (np.concatenate(self._blocks) if self._blocks
                else np.empty((0, len(self._columns)), dtype=np.float64))
        return {name: rows[:, k].copy() for k, name in enumerate(self._columns)}


def path_size_m(trajectory: Trajectory, samples: int = 4001) -> float:
    """The larger side of the bounding box of ``trajectory``'s reference over one pass [m] (sampled)."""
    t = np.linspace(0.0, max(trajectory.motion_end_s, 0.0), samples)
    ref = trajectory.sample(t)
    return float(max(np.ptp(ref.x), np.ptp(ref.y)))


class HealthObserver(Observer):
    """Feeds a closed-loop run to :class:`cosim.metrics.health.HealthMonitor` (saturation, peak error,
    divergence, oscillation); :meth:`verdict` gives its judgement for ``summary.json``.

    Parameters
    ----------
    step_s : float
        Communication step [s].
    u_max : dict
        The controller's command limit per axis [V] (``None``: unknown, no saturation figure).
    path_size_m : float or None
        The size of the whole path [m] (:func:`path_size_m`).
    """

    _COLUMNS = ("time", "x_ref", "y_ref", "error_x", "error_y")

    def __init__(self, step_s: float, u_max: dict[str, float | None], path_size_m: float | None = None) -> None:
        self.step_s = step_s
        self.u_max = u_max
        self.path_size_m = path_size_m
        self.monitor = None

    def start(self, columns: Sequence[str], total_steps: int) -> None:
        from cosim.metrics.health import HealthMonitor

        names = list(columns)
        self.monitor = HealthMonitor(self.step_s, total_steps + 1, self.u_max, self.path_size_m)
        self._index = [names.index(n) for n in self._COLUMNS]
        self._commands = [names.index(n) if n in names else None for n in ("u_x", "u_y")]
        self._contour = names.index("contour_error") if "contour_error" in names else None
        self._positions = [names.index(n) if n in names else None for n in ("x", "y")]

    def chunk(self, rows: np.ndarray) -> None:
        t, x_ref, y_ref, e_x, e_y = (rows[:, k] for k in self._index)
        u_x, u_y = (None if k is None else rows[:, k] for k in self._commands)
        x, y = (None if k is None else rows[:, k] for k in self._positions)
        contour = None if self._contour is None else rows[:, self._contour]
        self.monitor.add(t, x_ref, y_ref, e_x, e_y, u_x, u_y, contour, x, y)

    def verdict(self, start_hint: str = "") -> dict | None:
        """The monitor's verdict (:meth:`cosim.metrics.health.HealthMonitor.verdict`); ``None`` before the run."""
        return None if self.monitor is None else self.monitor.verdict(start_hint)

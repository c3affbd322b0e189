"""Run an FMU in a child process, so that a crash or a hang of its native code becomes an error report.

Running an FMU runs its native code inside the master's process: a segmentation fault there ends
the master, and a ``fmi2DoStep`` that never returns stops it for good. :class:`IsolatedPlant` is
the :class:`~cosim.plant.Plant` that runs an :class:`~cosim.fmi.FmuSlave` in a child process
instead (``cosim run --isolate``): a crash of the child becomes :class:`~cosim.errors.FmuCrash`, a
run that outlives its ``timeout_s`` becomes :class:`~cosim.errors.RunTimeout`, each naming the
call, the time and the step, and the master keeps the rows computed before.

How the two processes talk: they share one small float64 buffer (the plant's inputs, then its
outputs) and one Unix socket. Each communication step costs one round trip: the parent copies the
row's inputs into the buffer and sends ``step t h``; the child sets the inputs, calls
``fmi2DoStep``, reads the outputs into the buffer and answers ``ok``, or the error its FMU raised,
which the parent raises again as the same :mod:`cosim.errors` class with the same message.

:meth:`IsolatedPlant.of_plant` puts a whole plant in the child instead of one FMU: a plant file's instances, with
their conversions and connections (``cosim run --plant ... --isolate``).

With a preset controller (or open loop) and the native helpers, the child runs the compiled loop
(:mod:`cosim.fmi.fastloop`) over a copy of the record block in a file both processes map, one
request per chunk of rows instead of one per step: the isolation then costs a round trip and two
copies of the block per chunk. Before every FMU call the loop writes its row and phase into the
shared file, so a crash or a hang is still reported with the call, the time and the step.
"""

from __future__ import annotations

import functools
import logging
import math
import multiprocessing
import os
import pickle
import select
import shutil
import signal
import struct
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping

import numpy as np

from cosim import errors
from cosim.errors import ConfigError, CosimError, FmuCrash, RunTimeout, SimulationError
from cosim.fmi import FmuArchive, FmuSlave
from cosim.plant import Plant

log = logging.getLogger("cosim.fmi.isolation")

#: How long a child may take to free its FMU and exit when asked to [s]; then it is killed.
CLOSE_WAIT_S = 5.0
#: How long :meth:`IsolatedPlant.close` waits for an interrupted request to finish [s]; then it kills.
INTERRUPTED_WAIT_S = 1.0
#: How often the child checks that its parent is still alive [s].
ORPHAN_CHECK_S = 0.5

# Messages in both directions: kind (1 byte), payload length (uint32), payload. At most one message
# is in flight at a time (each request waits for its answer), so a reader may read ahead freely.
_HEADER = struct.Struct("<cI")
_STEP_MESSAGE = struct.Struct("<cIdd")  # b"S", 16, t [s], h [s]
_START, _STEP, _SET, _CLOSE = b"B", b"S", b"V", b"C"
_LOOP, _CHUNK = b"L", b"K"  # set up the compiled loop over the shared block; step one chunk of it
_CHUNK_MESSAGE = struct.Struct("<cIqq")  # b"K", 16, first step, rows
_OK, _ERROR, _REFUSED = b"k", b"e", b"r"
_NOT_COMPILED = b"python"  # the answer to _LOOP when the child's plant has no compiled loop
_OK_MESSAGE = _HEADER.pack(_OK, 0)
_READ_SIZE = 65536


class IsolatedPlant(Plant):
    """An FMU instance in a child process, as a plant of the master.

    Parameters
    ----------
    archive : FmuArchive
        The opened FMU. The child opens the file again and extracts it into a temporary folder
        that this process creates and removes in :meth:`close`, also after a crash of the child.
    inputs, outputs, instance_name
        As for :class:`~cosim.fmi.FmuSlave`; checked here, before any process starts.
    timeout_s : float or None
        Wall-clock limit of the run [s], counted from :meth:`start` once the child is up: the
        instantiation, the initialisation and every step together. ``None``: no limit.
    start_method : str
        ``"spawn"`` (default) or ``"forkserver"``: how the child is made. Both give a fresh
        interpreter that shares no state with the master.

    Raises
    ------
    ConfigError
        ``timeout_s`` is not a positive number of seconds, or an unknown ``start_method``.
    VariableError
        An input or output the FMU does not have or cannot serve.
    """

    def __init__(self, archive: FmuArchive, inputs: Iterable[str], outputs: Iterable[str] | None = None,
                 instance_name: str | None = None, timeout_s: float | None = None,
                 start_method: str = "spawn") -> None:
        self._check_options(timeout_s, start_method)
        probe = FmuSlave(archive, inputs=inputs, outputs=outputs, instance_name=instance_name)  # loads nothing
        self.input_names = probe.input_names
        self.output_names = probe.output_names
        self.instance_name = probe.instance_name
        self._native_compatible = probe.reads_real_outputs_only and archive.interface == "cs"
        #: How the child makes its plant: the FMU with the same interface and Model Exchange tolerance as ``archive``.
        archive_options = {"interface": archive.requested_interface, "tolerance": archive.tolerance}
        self._factory = functools.partial(_fmu_in_child, str(archive.path), self.input_names, self.output_names,
                                          self.instance_name, archive_options)
        self._step_function = "fmi3DoStep" if archive.fmi_major == 3 else "fmi2DoStep"
        self.fmu_path = Path(archive.path)
        self.timeout_s = None if timeout_s is None else float(timeout_s)
        self.start_method = start_method
        self._description = probe.describe()
        self._counts()

    @classmethod
    def of_plant(cls, factory: Callable[[], tuple[Plant, Callable[[], None]]], input_names: Iterable[str],
                 output_names: Iterable[str], path: Path, name: str, description: Mapping[str, Any],
                 timeout_s: float | None = None, start_method: str = "spawn", native: bool = True,
                 step_function: str = "doStep") -> "IsolatedPlant":
        """A whole plant (e.g. a plant file's FMU instances) in one child process.

        Parameters
        ----------
        factory : callable
            Picklable; called in the child, returns the plant and a function that frees what it opened.
        input_names, output_names : iterable of str
            The plant's, as ``factory``'s plant has them.
        path, name : Path, str
            The file and the name the error messages give.
        description : mapping
            What ran, for ``summary.json``.
        native : bool
            Whether the child's plant can step in the compiled loop (it says so itself when it cannot).
        step_function : str
            The FMI function named when a step crashes or hangs.
        """
        self = cls.__new__(cls)
        self._check_options(timeout_s, start_method)
        self.input_names, self.output_names = tuple(input_names), tuple(output_names)
        self.instance_name = name
        self._native_compatible = native
        self._factory = factory
        self._step_function = step_function
        self.fmu_path = Path(path)
        self.timeout_s = None if timeout_s is None else float(timeout_s)
        self.start_method = start_method
        self._description = dict(description)
        self._counts()
        return self

    @staticmethod
    def _check_options(timeout_s, start_method) -> None:
        if timeout_s is not None and (isinstance(timeout_s, bool) or not isinstance(timeout_s, (int, float))
                                      or not math.isfinite(timeout_s) or timeout_s <= 0):
            raise ConfigError(f"--timeout must be a positive number of seconds, got {timeout_s!r}")
        if start_method not in ("spawn", "forkserver"):
            raise ConfigError(f"start_method must be 'spawn' or 'forkserver', got {start_method!r}")

    def _counts(self) -> None:
        self._n_in = len(self.input_names)
        self._n_out = len(self.output_names)
        #: The child process while one runs (between :meth:`start` and :meth:`close`).
        self.process: multiprocessing.process.BaseProcess | None = None
        self._conn = None  # keeps the socket open; self._fd is its descriptor
        self._fd = -1
        self._poller: select.poll | None = None
        self._work_dir: Path | None = None
        self._deadline: float | None = None
        self._busy = False
        self._t0_s = 0.0
        self._h_s: float | None = None

    # -- life cycle ------------------------------------------------------------------------------
    def start(self, start_time_s: float, stop_time_s: float | None, parameters: Mapping[str, Any]) -> None:
        self.close()
        context = multiprocessing.get_context(self.start_method)
        self._work_dir = Path(tempfile.mkdtemp(prefix="cosim-isolated-"))
        shared = context.RawArray("d", max(self._n_in + self._n_out, 1))
        buffer = np.frombuffer(shared, dtype=np.float64)
        self._shared_inputs = buffer[:self._n_in]
        self._shared_outputs = buffer[self._n_in:self._n_in + self._n_out]
        parent_end, child_end = context.Pipe(duplex=True)
        self.process = context.Process(
            target=_child_main, name=f"cosim-fmu-{self.instance_name}", daemon=True,
            args=(child_end, shared, self._factory, self._n_in, self._n_out, str(self._work_dir),
                  logging.getLogger("cosim").getEffectiveLevel()))
        try:
            self.process.start()
        finally:
            child_end.close()  # so that the child's death reads as end-of-file here
        self._conn, self._fd = parent_end, parent_end.fileno()
        self._poller = select.poll()
        self._poller.register(self._fd, select.POLLIN)
        self._t0_s, self._h_s, self._deadline = float(start_time_s), None, None
        self._finish("the start of the isolated FMU process", start_time_s)  # the child's "ready"
        if self.timeout_s is not None:
            self._deadline = time.monotonic() + self.timeout_s
        self._request(_START, pickle.dumps((start_time_s, stop_time_s, dict(parameters))),
                      "the instantiation and initialisation", start_time_s)

    def close(self) -> None:
        """Ask the child to free its FMU and exit, kill it if it does not, remove its folder; idempotent."""
        process, conn, busy, fd = self.process, self._conn, self._busy, self._fd
        self.process, self._conn, self._busy, self._fd = None, None, False, -1
        try:
            closed = False
            if process is not None and conn is not None and process.is_alive():
                try:
                    finished = not busy or self._readable(INTERRUPTED_WAIT_S)
                    if busy and finished:
                        _receive(fd)  # the answer to the interrupted request
                    if finished:
                        _send(fd, _CLOSE)
                        closed = self._readable(CLOSE_WAIT_S) and _receive(fd)[0] == _OK
                except (OSError, EOFError):
                    pass
            if process is not None:
                process.join(CLOSE_WAIT_S if closed else 0.0)
                if process.is_alive():  # hung in its FMU, or deaf: the OS frees what it held
                    if closed or not busy:
                        log.warning("the isolated FMU process %d did not exit; killing it", process.pid)
                    process.kill()
                    process.join()
        finally:
            if conn is not None:
                conn.close()
            if self._work_dir is not None:
                shutil.rmtree(self._work_dir, ignore_errors=True)
                self._work_dir = None

    # -- the hot path ----------------------------------------------------------------------------
    def bind(self, block: np.ndarray, input_column: int, output_column: int) -> None:
        if block.dtype != np.float64 or not block.flags.c_contiguous:
            raise ValueError("the record block must be a C-contiguous float64 array")
        self._block, self._input_column, self._output_column = block, input_column, output_column
        self._inputs_of_rows = block[:, input_column:input_column + self._n_in]
        self._outputs_of_rows = block[:, output_column:output_column + self._n_out]

    def write_inputs(self, row: int) -> None:
        self._shared_inputs[:] = self._inputs_of_rows[row]

    def read_outputs(self, row: int) -> None:
        self._outputs_of_rows[row] = self._shared_outputs

    def do_step(self, t_s: float, step_s: float) -> None:
        self._h_s = step_s
        fd = self._fd
        try:
            _write_all(fd, _STEP_MESSAGE.pack(_STEP, 16, t_s, step_s))
        except OSError:
            raise self._crashed(self._step_call(t_s, step_s), t_s) from None
        self._busy = True
        if self._deadline is not None and not self._readable(self._deadline - time.monotonic()):
            raise self._timed_out(self._step_call(t_s, step_s), t_s)
        try:
            reply = os.read(fd, _READ_SIZE)
        except OSError:
            reply = b""
        if reply == _OK_MESSAGE:  # the fast path: one read
            self._busy = False
            return
        self._answer(reply, self._step_call(t_s, step_s), t_s)

    def compiled_loop(self, layout, controller_form, progress=None):
        """The child's compiled loop over a shared copy of the block (:class:`IsolatedLoop`), or ``None``."""
        from cosim.fmi import fastloop

        if self._conn is None or not self._native_compatible or not fastloop.available():
            return None
        loop = IsolatedLoop(self, self._block, layout, controller_form)
        return loop if loop.compiled else None

    def _step_call(self, t_s: float, step_s: float) -> str:
        return f"{self._step_function}(t={t_s:.9g} s, h={step_s:.9g} s)"

    def set_value(self, name: str, value: Any) -> None:
        self._request(_SET, pickle.dumps((name, value)), f"setting {name} = {value!r}", None)

    def describe(self) -> dict[str, Any]:
        return {**self._description, "isolated": True, "timeout_s": self.timeout_s}

    # -- requests --------------------------------------------------------------------------------
    def _request(self, kind: bytes, payload: bytes, call: str, t_s: float | None) -> bytes:
        if self._conn is None:
            raise SimulationError(f"the isolated FMU process of {self.instance_name} is not running; "
                                  f"cannot do {call}", t_s)
        try:
            _send(self._fd, kind, payload)
        except OSError:
            raise self._crashed(call, t_s) from None
        return self._finish(call, t_s)

    def _finish(self, call: str, t_s: float | None) -> bytes:
        """Wait for the child's answer to ``call``; raise what it reports, its crash or the timeout."""
        self._busy = True
        if self._deadline is not None and not self._readable(self._deadline - time.monotonic()):
            raise self._timed_out(call, t_s)
        try:
            first = os.read(self._fd, _READ_SIZE)
        except OSError:
            first = b""
        return self._answer(first, call, t_s)

    def _answer(self, first: bytes, call: str, t_s: float | None) -> bytes:
        """Complete and act on an answer whose first bytes are ``first`` (empty: the child is gone)."""
        if not first:
            raise self._crashed(call, t_s)
        data = first
        try:
            while len(data) < _HEADER.size or len(data) < _HEADER.size + _HEADER.unpack_from(data)[1]:
                more = os.read(self._fd, _READ_SIZE)
                if not more:
                    raise self._crashed(call, t_s)
                data += more
        except OSError:
            raise self._crashed(call, t_s) from None
        self._busy = False
        kind, length = _HEADER.unpack_from(data)
        payload = data[_HEADER.size:_HEADER.size + length]
        if kind == _REFUSED:
            from cosim.fmi.fastloop import ControllerRefused

            raise ControllerRefused()
        if kind != _OK:
            raise _rebuild_error(payload, self.instance_name)
        return payload

    def _readable(self, timeout_s: float) -> bool:
        """Whether the child has answered (or died) within ``timeout_s``."""
        return bool(self._poller.poll(max(math.ceil(timeout_s * 1e3), 0)))

    def _where(self, call: str, t_s: float | None) -> str:
        if t_s is None:
            return call
        step = f" (step {round((t_s - self._t0_s) / self._h_s)})" if self._h_s else ""
        return f"{call} at t = {t_s:.9g} s{step}"

    def _stop_child(self, wait_s: float) -> int | None:
        """Wait up to ``wait_s`` for the child to end, kill it if it has not; its exit code."""
        process = self.process
        if process is None:
            return None
        process.join(wait_s)
        if process.is_alive():
            process.kill()
            process.join()
        if self._conn is not None:
            self._conn.close()
        self._conn, self._fd, self._busy = None, -1, False
        return process.exitcode

    def _crashed(self, call: str, t_s: float | None) -> FmuCrash:
        code = self._stop_child(CLOSE_WAIT_S)
        if code is not None and code < 0:
            try:
                name = signal.Signals(-code).name
            except ValueError:
                name = f"signal {-code}"
            how = f"killed by {name} ({signal.strsignal(-code) or 'unknown signal'})"
        else:
            how = f"exited with code {code}"
        return FmuCrash(f"the isolated process running {self.fmu_path.name} ({self.instance_name}) died during "
                        f"{self._where(call, t_s)}: {how}. The FMU's native code crashed; the master is unharmed, "
                        "the run stopped there and the results up to it are kept. Report it to the FMU's vendor "
                        "with the inputs up to that time (timeseries.csv).", t_s)

    def _timed_out(self, call: str, t_s: float | None) -> RunTimeout:
        self._stop_child(0.0)
        return RunTimeout(f"the run exceeded its timeout of {self.timeout_s:g} s: {self.fmu_path.name} "
                          f"({self.instance_name}) had not finished {self._where(call, t_s)}, so its process was "
                          "killed. The run stopped there and the results up to it are kept. The FMU may hang; "
                          "if it is only slow, raise --timeout.", t_s)


class IsolatedLoop:
    """The compiled loop of :mod:`cosim.fmi.fastloop`, run chunk by chunk in the child of an :class:`IsolatedPlant`.

    The block, the chunk's reference and the loop's progress live in a file that both processes
    map (unlinked once both have). :meth:`run` copies the chunk's prepared rows there, asks the
    child to step them and copies the rows back: all of them, or on a failure the rows up to the
    one that failed, which the master keeps.
    """

    #: Ctrl-C stops the wait for the child at once; the plant's :meth:`IsolatedPlant.close` ends the child.
    interruptible = True

    def __init__(self, plant: IsolatedPlant, block: np.ndarray, layout, controller_form) -> None:
        self._plant = plant
        self._block = block
        self._layout = layout
        self._form = controller_form
        rows, columns = block.shape
        count = rows * columns + 8 * rows + 4
        # in memory where the system has a tmpfs (no write-back to a disk), else in the plant's folder;
        # unlinked as soon as the child has mapped it, so nothing is left behind, even after a crash
        memory = Path("/dev/shm")
        folder = memory if memory.is_dir() and os.access(memory, os.W_OK) else plant._work_dir
        fd, name = tempfile.mkstemp(prefix="cosim-loop-", suffix=".bin", dir=folder)
        os.close(fd)
        path = Path(name)
        try:
            shared = np.memmap(path, dtype=np.float64, mode="w+", shape=(count,))
            self._setup(plant, shared, path, rows, columns, layout, controller_form)
        finally:
            path.unlink(missing_ok=True)
        self.row = -1

    def _setup(self, plant, shared, path, rows, columns, layout, controller_form) -> None:
        import dataclasses

        self._shared = shared
        self._shared_block = shared[:rows * columns].reshape(rows, columns)
        self._shared_reference = shared[rows * columns:rows * columns + 8 * rows].reshape(8, rows)
        self._progress = shared[rows * columns + 8 * rows:].view(np.int64)  # row, phase, uses_motor
        self._progress[:] = -1
        form = None if controller_form is None else dataclasses.replace(controller_form, controller=None)
        answer = plant._request(_LOOP, pickle.dumps((str(path), rows, columns, plant._input_column,
                                                     plant._output_column, layout, form)),
                                "the set-up of the compiled loop", None)
        #: False when the child's plant cannot step in the compiled loop (the master then steps it per request).
        self.compiled = answer != _NOT_COMPILED

    @property
    def uses_motor_encoder(self) -> bool | None:
        value = int(self._progress[2])
        return None if value < 0 else bool(value)

    def run(self, n0: int, rows: int, reference) -> None:
        """Step rows ``0 .. rows-1`` (steps ``n0 ..``) in the child; raises as :meth:`CompiledLoop.run` does."""
        plant, layout = self._plant, self._layout
        plant._h_s = layout.step_s
        self._shared_block[:rows] = self._block[:rows]
        if reference is not None:
            for k, values in enumerate(reference):
                self._shared_reference[k, :rows] = values[:rows]
        self._progress[:2] = (0, 0)
        done = False
        try:
            fd = plant._fd
            if plant._conn is None:
                raise SimulationError(f"the isolated FMU process of {plant.instance_name} is not running", None)
            try:
                _write_all(fd, _CHUNK_MESSAGE.pack(_CHUNK, 16, n0, rows))
            except OSError:
                raise plant._crashed(self._call(n0), self._time(n0)) from None
            plant._busy = True
            if plant._deadline is not None and not plant._readable(plant._deadline - time.monotonic()):
                raise plant._timed_out(self._call(n0), self._time(n0))
            try:
                first = os.read(fd, _READ_SIZE)
            except OSError:
                first = b""
            if not first:  # died: name the call it died in
                raise plant._crashed(self._call(n0), self._time(n0))
            try:
                plant._answer(first, self._call(n0), self._time(n0))
            except BaseException as exc:
                if self._form is not None and type(exc).__name__ == "ControllerRefused":
                    raise self._form.refusal() from None
                raise
            done = True
        finally:
            reached = rows if done else min(max(int(self._progress[0]), 0), rows - 1)
            kept = rows if done else reached + 1
            self._block[:kept] = self._shared_block[:kept]
            self.row = reached
            if self._form is not None:
                self._form.synchronise(self.uses_motor_encoder)

    def _time(self, n0: int) -> float:
        return self._layout.start_time_s + (n0 + max(int(self._progress[0]), 0)) * self._layout.step_s

    def _call(self, n0: int) -> str:
        from cosim.fmi.fastloop import PHASES

        phase = int(self._progress[1])
        if phase == 3:
            return self._plant._step_call(self._time(n0), self._layout.step_s)
        names = {"outputs": "the read of the outputs", "controller": "the controller", "inputs": "the write of the inputs"}
        return names.get(PHASES[phase], "the compiled loop") if 0 <= phase < len(PHASES) else "the compiled loop"




def _rebuild_error(payload: bytes, instance_name: str) -> CosimError:
    """The exception the child reported, as the same :mod:`cosim.errors` class with the same message."""
    class_name, message, last_time_s = pickle.loads(payload)
    cls = getattr(errors, class_name, None)
    if not (isinstance(cls, type) and issubclass(cls, CosimError)):
        return SimulationError(f"the isolated FMU process of {instance_name} failed: {class_name}: {message}",
                               last_time_s)
    if issubclass(cls, SimulationError):
        return cls(message, last_time_s)
    return cls(message)


# -- the wire ----------------------------------------------------------------------------------------

def _send(fd: int, kind: bytes, payload: bytes = b"") -> None:
    _write_all(fd, _HEADER.pack(kind, len(payload)) + payload)


def _write_all(fd: int, data: bytes) -> None:
    written = os.write(fd, data)
    while written < len(data):
        written += os.write(fd, data[written:])


def _receive(fd: int) -> tuple[bytes, bytes]:
    """(kind, payload) of the next message; :class:`EOFError` when the other process is gone."""
    data = b""
    while len(data) < _HEADER.size or len(data) < _HEADER.size + _HEADER.unpack_from(data)[1]:
        more = os.read(fd, _READ_SIZE)
        if not more:
            raise EOFError
        data += more
    kind, length = _HEADER.unpack_from(data)
    return kind, data[_HEADER.size:_HEADER.size + length]


# -- the child process ------------------------------------------------------------------------------

def _error_payload(exc: BaseException) -> bytes:
    return pickle.dumps((type(exc).__name__, str(exc), getattr(exc, "last_time_s", None)))


def _exit_when_orphaned() -> None:
    """Exit the child once its parent is gone, even while the FMU hangs in native code.

    The parent is the master (spawn) or the fork server, which exits with the master.
    """
    parent_pid = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(ORPHAN_CHECK_S)
            if os.getppid() != parent_pid:
                os._exit(70)

    threading.Thread(target=watch, name="cosim-orphan-watch", daemon=True).start()


def _fmu_in_child(fmu_path: str, inputs: tuple[str, ...], outputs: tuple[str, ...], instance_name: str,
                  archive_options: dict) -> tuple[FmuSlave, Callable[[], None]]:
    """The child's plant of :class:`IsolatedPlant` over one FMU, and what closes it."""
    archive = FmuArchive(fmu_path, **archive_options)
    try:
        slave = FmuSlave(archive, inputs=inputs, outputs=outputs, instance_name=instance_name)
    except BaseException:
        archive.close()
        raise

    def close() -> None:
        slave.close()
        archive.close()

    return slave, close


def _child_main(conn, shared, factory, n_inputs: int, n_outputs: int, work_dir: str, log_level: int) -> None:
    """The child's loop: the plant ``factory()`` makes, driven by the parent's requests until it asks to close."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it closes us
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # not the parent's SIGTERM-as-Ctrl-C: a SIGTERM ends a worker
    try:  # a crashing FMU leaves no core file behind
        import resource

        resource.setrlimit(resource.RLIMIT_CORE, (0, resource.getrlimit(resource.RLIMIT_CORE)[1]))
    except (ImportError, ValueError, OSError):  # pragma: no cover - no such limit on this platform
        pass
    logging.basicConfig(level=log_level, format="%(levelname)s %(name)s: %(message)s")  # as `cosim` does
    logging.getLogger("cosim").setLevel(log_level)
    tempfile.tempdir = work_dir  # the FMU is extracted where the parent cleans up
    _exit_when_orphaned()
    fd = conn.fileno()
    try:
        plant, close = factory()
        buffer = np.frombuffer(shared, dtype=np.float64)[:n_inputs + n_outputs].reshape(1, -1)
    except BaseException as exc:
        _send(fd, _ERROR, _error_payload(exc))
        return
    _send(fd, _OK)
    try:
        _serve(fd, plant, close, buffer, n_inputs)
    finally:
        close()


def _serve(fd: int, slave: Plant, close: Callable[[], None], buffer: np.ndarray, n_inputs: int) -> None:
    unpack_step = _STEP_MESSAGE.unpack
    loop = None  # the compiled loop, once the parent has set it up
    while True:
        try:
            message = os.read(fd, _READ_SIZE)
        except OSError:
            return
        if not message:
            return  # the parent is gone
        try:
            if message[:1] == _CHUNK and len(message) == _CHUNK_MESSAGE.size:  # the hot path of the compiled loop
                _, _, n0, rows = _CHUNK_MESSAGE.unpack(message)
                loop.run_chunk(n0, rows)
                os.write(fd, _OK_MESSAGE)
                continue
            if message[:1] == _STEP and len(message) == _STEP_MESSAGE.size:  # the hot path
                _, _, t_s, h_s = unpack_step(message)
                slave.write_inputs(0)
                slave.do_step(t_s, h_s)
                slave.read_outputs(0)
                os.write(fd, _OK_MESSAGE)
                continue
            while len(message) < _HEADER.size or len(message) < _HEADER.size + _HEADER.unpack_from(message)[1]:
                more = os.read(fd, _READ_SIZE)
                if not more:
                    return
                message += more
            kind, length = _HEADER.unpack_from(message)
            payload = message[_HEADER.size:_HEADER.size + length]
            if kind == _STEP:
                _, _, t_s, h_s = unpack_step(message[:_STEP_MESSAGE.size])
                slave.write_inputs(0)
                slave.do_step(t_s, h_s)
                slave.read_outputs(0)
            elif kind == _START:
                start_time_s, stop_time_s, parameters = pickle.loads(payload)
                slave.start(start_time_s, stop_time_s, parameters)
                slave.bind(buffer, 0, n_inputs)  # after start: the slave binds its instance too
                slave.read_outputs(0)
            elif kind == _LOOP:
                loop = _ChildLoop(slave, *pickle.loads(payload))
                if loop.native is None:  # back to the per-step buffer the parent writes
                    loop = None
                    slave.bind(buffer, 0, n_inputs)
                    _send(fd, _OK, _NOT_COMPILED)
                    continue
            elif kind == _CHUNK:
                _, _, n0, rows = _CHUNK_MESSAGE.unpack(message[:_CHUNK_MESSAGE.size])
                loop.run_chunk(n0, rows)
            elif kind == _SET:
                name, value = pickle.loads(payload)
                slave.set_value(name, value)
                slave.read_outputs(0)
            elif kind == _CLOSE:
                close()
                _send(fd, _OK)
                return
            _send(fd, _OK)
        except Exception as exc:
            from cosim.fmi.fastloop import ControllerRefused

            try:
                if isinstance(exc, ControllerRefused):
                    _send(fd, _REFUSED)
                else:
                    _send(fd, _ERROR, _error_payload(exc))
            except OSError:
                return  # the parent is gone


class _ChildLoop:
    """The child's side of :class:`IsolatedLoop`: the compiled loop over the shared file."""

    def __init__(self, slave: Plant, path: str, rows: int, columns: int, input_column: int,
                 output_column: int, layout, form) -> None:
        count = rows * columns + 8 * rows + 4
        self._shared = np.memmap(path, dtype=np.float64, mode="r+", shape=(count,))
        block = self._shared[:rows * columns].reshape(rows, columns)
        self._reference = self._shared[rows * columns:rows * columns + 8 * rows].reshape(8, rows)
        self._progress = self._shared[rows * columns + 8 * rows:].view(np.int64)
        self._closed_loop = form is not None
        slave.bind(block, input_column, output_column)
        #: The plant's compiled loop over the shared block, or None (it has none).
        self.native = self._loop = slave.compiled_loop(layout, form, progress=self._progress)

    def run_chunk(self, n0: int, rows: int) -> None:
        reference = [self._reference[k, :rows] for k in range(8)] if self._closed_loop else None
        try:
            self._loop.run(n0, rows, reference)
        finally:
            used = self._loop.uses_motor_encoder
            self._progress[2] = -1 if used is None else int(used)

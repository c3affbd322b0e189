"""Exceptions of cosim, each with the process exit code the command line returns for it."""

from __future__ import annotations


class CosimError(Exception):
    """Base of all errors cosim reports to the user as a message rather than a traceback."""

    exit_code = 1


class ConfigError(CosimError):
    """A bad option, configuration file, parameter value or controller file."""

    exit_code = 2


class FmuFileError(CosimError):
    """The FMU file cannot be used: missing, not a zip, broken modelDescription, wrong FMI version or kind."""

    exit_code = 3


class VariableError(CosimError):
    """A variable name that the FMU does not have, or one used in a way its causality forbids."""

    exit_code = 4


class SimulationError(CosimError):
    """The run stopped early; results up to :attr:`last_time_s` are kept on disk.

    Attributes
    ----------
    last_time_s : float or None
        The last communication point reached successfully [s].
    """

    exit_code = 5

    def __init__(self, message: str, last_time_s: float | None = None) -> None:
        super().__init__(message)
        self.last_time_s = last_time_s


class ControllerError(SimulationError):
    """The controller's own code failed: it raised in ``__init__``, ``reset()``, ``update()`` or
    ``parameters()``, or called ``sys.exit``."""


class FmuDiscard(SimulationError):
    """The FMU returned fmi2Discard or fmi3Discard (the step was refused), or an FMI 3.0 step returned early."""

    exit_code = 6


class FmuFailure(SimulationError):
    """The FMU returned fmi2Error or fmi3Error (or fmi2Pending, which cosim does not use)."""

    exit_code = 7


class FmuFatal(FmuFailure):
    """The FMU returned fmi2Fatal or fmi3Fatal: the instance is unusable and was only freed."""

    exit_code = 11


class FmuTerminated(SimulationError):
    """An FMI 3.0 FMU asked to end the simulation (``fmi3DoStep`` returned ``terminateSimulation = true``)."""

    exit_code = 14


class NonFiniteOutput(SimulationError):
    """The FMU produced a NaN or infinite output."""

    exit_code = 8


class FmuCrash(SimulationError):
    """The process running the FMU died: a segmentation fault of an isolated FMU (``--isolate``), or native code
    that crashed or called ``exit()`` in the cosim process itself."""

    exit_code = 9


class RunTimeout(SimulationError):
    """The run took longer than its ``--timeout``; the isolated FMU process was stopped."""

    exit_code = 10


class OutputError(CosimError):
    """The result cannot be written: ``--out`` is a file, lies under a file, is read-only or holds other files,
    or the disk filled up (or a file-size limit was reached) while the results were written."""

    exit_code = 12

    @classmethod
    def from_os_error(cls, exc: OSError, path=None) -> "OutputError":
        """The error for a failed write of ``path`` (default: the file named by ``exc``), saying why and what
        to do."""
        import errno

        reasons = {
            errno.ENOSPC: "the disk is full: free some space or choose another --out",
            errno.EDQUOT: "the disk quota is exhausted: free some space or choose another --out",
            errno.EFBIG: "a file-size limit was reached (ulimit -f): raise it, or record less (--timeseries npy "
                         "or none)",
            errno.EACCES: "permission denied: choose a folder you can write in",
            errno.EPERM: "permission denied: choose a folder you can write in",
            errno.EROFS: "the file system is read-only: choose another --out",
            errno.ENOTDIR: "a part of the path is a file, not a folder",
            errno.EEXIST: "a file of that name is in the way",
        }
        reason = reasons.get(exc.errno, exc.strerror or str(exc))
        where = path if path is not None else (exc.filename or "the results")
        return cls(f"cannot write {where}: {reason}")


class OutputBusy(OutputError):
    """Another run is writing into the same ``--out`` folder."""

    exit_code = 13


class UnhealthyRun(CosimError):
    """The run ended, with all its files, but its result is not meaningful: the loop diverged (or left any sane
    bound) or its command sat at the limit (``summary.json`` status ``diverged`` or ``saturated``)."""

    exit_code = 15


#: The ``summary.json`` statuses of a run that ended but whose result is not meaningful (exit code 15).
UNHEALTHY_STATUSES = ("diverged", "saturated")


class TuningError(CosimError):
    """``cosim tune`` found no design to write: none met the margins, or the best was worse in simulation than the
    preset's defaults (what it found is in ``tuned.json``)."""

    exit_code = 16


class LimitError(ConfigError):
    """The run or sweep would be larger than a sane limit; an explicit ``--max-steps`` / ``--max-points`` allows
    it."""


EXIT_CODES = {
    0: "success",
    1: "other cosim error",
    2: "bad configuration, option or controller",
    3: "unusable FMU file",
    4: "unknown or misused variable",
    5: "simulation stopped early (e.g. the controller failed or called sys.exit)",
    6: "FMU refused a step (fmi2Discard, fmi3Discard) or returned early from it (FMI 3.0)",
    7: "FMU error (fmi2Error, fmi3Error)",
    8: "non-finite FMU output",
    9: "the FMU crashed or ended its process (a segmentation fault with --isolate, or exit() in native code)",
    10: "run exceeded its --timeout",
    11: "FMU fatal error (fmi2Fatal, fmi3Fatal)",
    12: "the result could not be written (--out unusable, disk full, file-size limit)",
    13: "the --out folder is in use by another run",
    14: "FMU asked to end the simulation (FMI 3.0 terminateSimulation)",
    15: "the run ended but its result is not meaningful: it diverged or its command sat at the limit",
    16: "cosim tune found no design that meets the margins and beats the preset's defaults (nothing written)",
    130: "interrupted (Ctrl-C)",
    143: "terminated (SIGTERM): handled as Ctrl-C, the results so far kept",
}

"""The output folder of one run: locked while the run writes, replaced whole when it ends.

A run writes into a staging folder beside ``--out`` (``.NAME.staging-PID``) and, when it ends, the
staging folder takes the place of ``--out`` in one rename. So ``--out`` always holds one complete
run: the previous one, untouched, until the new run has files, then the new one. A lock file beside
the folder (``.NAME.lock``, an ``fcntl.flock`` lock that the system releases when the process dies,
even of SIGKILL) keeps a second run out of a folder that is being written. Staging folders left by a
killed process are removed by the next run into the same folder.

Every command that writes a folder takes it the same way (run, circular-test, identify, sweep, paper, check). A
result carries a marker (``.cosim-result.json``: the command, the version, the entries it wrote), so that a
command replaces only a result of its own kind, and never a folder holding the user's files or another result.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import ctypes.util
import errno
import fcntl
import logging
import os
import re
import shutil
import time
from pathlib import Path

from cosim.errors import OutputBusy, OutputError

log = logging.getLogger("cosim.run")

#: The marker a result folder carries: which command wrote it and what.
MARKER = ".cosim-result.json"

#: Entries of a result folder written before the marker existed (a folder holding anything else is not replaced).
_RESULT_NAMES = re.compile(r"^(timeseries\.(csv|npy|columns\.txt)|summary\.json|sweep\.(csv|parquet)|runs|"
                           r"table1\.(csv|md)|.*\.png|\.(summary|circular_test)\.json\..*\.tmp|\.sweep\.csv\.tmp|"
                           r"\..*\.lock|circular_test\.json|cw|ccw|identified\.(toml|json)|experiments\.npz|"
                           r"\.identified\.toml\..*\.tmp)$")

#: Entries any folder may hold while a command writes it (temporary files, locks of nested results).
_TRANSIENT = re.compile(r"^(\..*\.tmp|\..*\.lock|\..*\.staging-\d+|\..*\.old-\d+)$")


def read_marker(folder: Path) -> dict | None:
    """The marker of a result folder (``None``: no marker, or unreadable)."""
    try:
        data = json.loads((Path(folder) / MARKER).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _legacy_result_dir(path: Path) -> bool:
    """A folder of one run or circular test written before the marker existed (a case of ``cosim check``)."""
    return path.is_dir() and read_marker(path) is None and any(
        (path / name).is_file() for name in ("summary.json", "circular_test.json"))


def _legacy_command(names: set[str], folder: Path | None = None) -> str:
    """The command that wrote a result folder without a marker, from its files."""
    if folder is not None and names and all(_legacy_result_dir(folder / n) for n in names):
        return "check"  # nothing but case folders
    if "identified.toml" in names or "identified.json" in names:
        return "identify"
    if "table1.csv" in names or "table1.md" in names:
        return "paper"
    if "sweep.csv" in names:
        return "sweep"
    if "circular_test.json" in names:
        return "circular-test"
    return "run"


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2(RENAME_EXCHANGE)``); ``False`` where unsupported."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(a))


class ResultFolder:
    """``--out`` taken for one run: ``with ResultFolder(out) as folder:`` write into ``folder.staging``.

    Parameters
    ----------
    out : Path
        The result folder. It must be new, empty, or hold a result of the same ``command`` (it is replaced whole).
    command : str
        The command writing it (``run``, ``sweep``, ...), as the user types it after ``cosim``.
    in_place : bool
        Write into ``out`` itself (``staging`` is ``out``), for work whose partial results must be
        visible as they grow (a sweep's table): the previous result is moved aside to
        ``.NAME.old-PID`` and removed by :meth:`commit`, or put back by :meth:`discard`.

    Raises
    ------
    OutputBusy
        Another process holds the folder (exit code 13).
    OutputError
        The folder cannot be used: a file, under a file, not writable, holding other files (exit code 12).
    """

    def __init__(self, out: str | Path, command: str = "run", in_place: bool = False) -> None:
        self.command = command
        self.in_place = in_place
        out = Path(out)
        if out.is_symlink():
            out = out.resolve()
        self.out = Path(os.path.abspath(out))
        self.staging = self.out.parent / f".{self.out.name}.staging-{os.getpid()}"
        self._lock_path = self.out.parent / f".{self.out.name}.lock"
        self._lock_fd: int | None = None
        #: The lock file was there before this run took it: its last holder was killed (release removes it).
        self._lock_was_left = False
        self.committed = False

    # -- taking the folder ----------------------------------------------------------------------------------------
    def __enter__(self) -> "ResultFolder":
        self._check_path()
        self._lock()
        try:
            self._check_contents()
            if self._lock_was_left:  # only a run killed while it held the lock leaves anything beside the folder
                self._recover()
            if self.in_place:
                self._aside = self.out.parent / f".{self.out.name}.old-{os.getpid()}"
                if self.out.exists():
                    os.rename(self.out, self._aside)
                self.staging = self.out
            self.staging.mkdir()
            if self.in_place:  # partial results are visible as they grow: mark them as this command's now
                self._write_marker(entries=None)
        except OSError as exc:
            self.release()
            raise OutputError.from_os_error(exc, self.out) from exc
        except BaseException:
            self.release()
            raise
        return self

    def __exit__(self, kind, exc, tb) -> None:
        try:
            if not self.committed:
                self.discard()
        finally:
            self.release()

    def _check_path(self) -> None:
        out = self.out
        if out.exists() and not out.is_dir():
            raise OutputError(f"--out {out} is a file, not a folder: choose a folder for the results")
        for parent in out.parents:
            if parent.exists():
                if not parent.is_dir():
                    raise OutputError(f"--out {out} lies under {parent}, which is a file, not a folder")
                break
        cwd = Path.cwd().resolve()
        if out.exists() and (out.resolve() == cwd or out.resolve() in cwd.parents):
            raise OutputError(f"--out {out} is the current folder or holds it; a run replaces its whole --out "
                              "folder: choose a subfolder, e.g. --out results")
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError.from_os_error(exc, out.parent) from exc
        if not os.access(out.parent, os.W_OK | os.X_OK):
            raise OutputError(f"cannot write in {out.parent} (the folder that holds --out {out.name}): permission "
                              "denied; choose a folder you can write in")

    def _check_contents(self) -> None:
        if not self.out.is_dir():
            return
        names = {p.name for p in self.out.iterdir()} - {MARKER}
        names = {n for n in names if not _TRANSIENT.match(n)}
        if not names:
            return
        marker = read_marker(self.out)
        if marker is not None:
            owner, written = marker.get("command"), marker.get("entries")
            if owner != self.command:
                raise OutputError(self._refusal(f"holds the result of `cosim {owner}`"))
            foreign = sorted(names - set(written)) if isinstance(written, list) else sorted(
                n for n in names if not _RESULT_NAMES.match(n))
        else:
            nested = sorted(n for n in names if read_marker(self.out / n) is not None)
            if nested:
                shown = ", ".join(f"{n}/" for n in nested[:5]) + (", ..." if len(nested) > 5 else "")
                raise OutputError(self._refusal(f"holds other cosim results ({shown})"))
            foreign = sorted(n for n in names if not _RESULT_NAMES.match(n) and not _legacy_result_dir(self.out / n))
            owner = _legacy_command(names, self.out)
            if not foreign and owner != self.command:
                raise OutputError(self._refusal(f"holds the result of `cosim {owner}`"))
        if foreign:
            shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
            raise OutputError(self._refusal(f"holds files that are not part of a cosim result ({shown})"))

    def _refusal(self, what: str) -> str:
        return (f"--out {self.out} {what}; `cosim {self.command}` replaces its whole --out folder, so it leaves "
                "this one alone: give a new or empty folder, or one holding an earlier "
                f"`cosim {self.command}` result")

    def _write_marker(self, entries: list[str] | None) -> None:
        from cosim.version import __version__

        data = {"command": self.command, "cosim_version": __version__,
                "written": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "entries": entries}
        path = self.staging / MARKER
        tmp = path.with_name(f"{MARKER}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        os.replace(tmp, path)

    def _lock(self) -> None:
        while True:
            left = False
            try:
                fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                left = True
                try:
                    fd = os.open(self._lock_path, os.O_RDWR, 0o644)
                except FileNotFoundError:  # its holder released it just now: try again
                    continue
                except OSError as exc:
                    raise OutputError.from_os_error(exc, self._lock_path) from exc
            except OSError as exc:
                raise OutputError.from_os_error(exc, self._lock_path) from exc
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_holder(fd)
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise OutputBusy(f"--out {self.out} is in use by another run{holder}; wait until it ends or "
                                     "choose another --out") from None
                raise OutputError.from_os_error(exc, self._lock_path) from exc
            # the file may have been removed by the previous holder between our open and our lock: retry then
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self._lock_path))
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self._lock_fd = fd
        self._lock_was_left = left
        try:
            note = f"pid {os.getpid()} since {time.strftime('%Y-%m-%d %H:%M:%S')}\n".encode()
            # written, then cut to its length: on ext4 a truncation to 0 makes the close flush (~4 ms per run)
            os.pwrite(fd, note, 0)
            os.ftruncate(fd, len(note))
        except OSError as exc:  # a full disk: the lock holds all the same, only its note of the holder is lost
            if exc.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
                self.release()
                raise OutputError.from_os_error(exc, self._lock_path) from exc

    def release(self) -> None:
        """Give the folder back (the lock file is removed)."""
        fd, self._lock_fd = self._lock_fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self._lock_path)  # while still locked: a waiting process sees the inode change and retries
        os.close(fd)

    def _recover(self) -> None:
        """Remove what killed runs left beside the folder (we hold the lock, so their owners are gone)."""
        prefix = f".{self.out.name}."
        left = [p for p in self.out.parent.iterdir()
                if p.name.startswith(prefix) and re.fullmatch(r"(staging|old)-\d+", p.name[len(prefix):])]
        old = [p for p in left if ".old-" in p.name]
        if old and not self.out.exists():  # killed between the two renames of a commit: the previous result
            old[0].rename(self.out)
            left.remove(old[0])
        for path in left:
            log.warning("removing %s, left by a run that was killed before it finished", path)
            shutil.rmtree(path, ignore_errors=True)

    # -- ending ---------------------------------------------------------------------------------------------------
    def has_files(self) -> bool:
        return self.staging.is_dir() and any(self.staging.iterdir())

    def commit(self) -> None:
        """Put the staging folder in the place of ``--out`` (the previous result is removed)."""
        if self.committed:
            return
        try:
            self._write_marker(sorted(p.name for p in self.staging.iterdir()
                                      if p.name != MARKER and not _TRANSIENT.match(p.name)))
        except OSError as exc:  # the result is kept all the same; a later command treats it as an unmarked one
            log.warning("could not mark %s as a cosim %s result: %s", self.out, self.command,
                        OutputError.from_os_error(exc, self.staging / MARKER))
        if self.in_place:
            shutil.rmtree(self._aside, ignore_errors=True)
            self.committed = True
            return
        try:
            if self.out.exists():
                if _exchange(self.staging, self.out):
                    shutil.rmtree(self.staging, ignore_errors=True)
                else:
                    old = self.out.parent / f".{self.out.name}.old-{os.getpid()}"
                    os.rename(self.out, old)
                    os.rename(self.staging, self.out)
                    shutil.rmtree(old, ignore_errors=True)
            else:
                os.rename(self.staging, self.out)
        except OSError as exc:
            raise OutputError.from_os_error(exc, self.out) from exc
        self.committed = True

    def discard(self) -> None:
        """Remove the staging folder; ``--out`` keeps the previous result."""
        shutil.rmtree(self.staging, ignore_errors=True)
        if self.in_place and self._aside.exists():
            os.rename(self._aside, self.out)


def _read_holder(fd: int) -> str:
    try:
        text = os.pread(fd, 200, 0).decode(errors="replace").strip()
    except OSError:
        return ""
    return f" ({text})" if text else ""

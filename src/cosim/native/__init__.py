"""The native helpers (the compiled closed loop and its FMI 3.0 adapter, the CSV formatter), compiled on first use.

The C sources beside this module are compiled with the C compiler of ``cosim build-fmu`` (``$CC`` or
``gcc``) into a per-user cache folder, once per version of the sources and compiler, and loaded with
ctypes. Without a compiler, or with ``COSIM_NATIVE=0``, :func:`library` returns ``None`` and
cosim runs its Python code instead, with the same results. See ``docs/fast-path.md``.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Callable, Sequence

log = logging.getLogger("cosim.native")

SOURCES = ("fast_loop.c", "csv_format.c", "fmi3_adapter.c")
HEADERS = ("cosim_native.h", "pow10_table.h")
FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-ffp-contract=off", "-fno-fast-math",
         "-Wall")

_LIBRARY: ctypes.CDLL | None = None
_TRIED = False


def enabled() -> bool:
    """False when ``COSIM_NATIVE=0`` asks for the Python code paths only."""
    return os.environ.get("COSIM_NATIVE", "1").strip().lower() not in ("0", "false", "no", "off")


def cache_dir() -> Path:
    """Where compiled libraries are kept: ``$COSIM_CACHE_DIR``, else ``$XDG_CACHE_HOME/cosim``, else
    ``~/.cache/cosim``."""
    explicit = os.environ.get("COSIM_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "cosim"


def library() -> ctypes.CDLL | None:
    """The loaded native library, compiling it first if needed; ``None`` if unavailable or disabled."""
    global _LIBRARY, _TRIED
    if not enabled():
        return None
    if not _TRIED:
        _TRIED = True
        try:
            _LIBRARY = _load(_build())
        except (OSError, RuntimeError) as exc:
            log.info("native helpers unavailable (%s); using the Python code paths", exc)
            _LIBRARY = None
    return _LIBRARY


def _compiler() -> str:
    return os.environ.get("CC") or "gcc"


def _build() -> Path:
    here = Path(__file__).resolve().parent
    compiler = _compiler()
    digest = hashlib.sha256()
    for name in SOURCES + HEADERS:
        digest.update(name.encode() + b"\0" + (here / name).read_bytes())
    digest.update(" ".join((compiler,) + FLAGS).encode())
    digest.update(sys.platform.encode() + os.uname().machine.encode())
    target = cache_dir() / f"cosim_native-{digest.hexdigest()[:16]}.so"
    if target.is_file():
        return target
    if shutil.which(compiler) is None:
        raise RuntimeError(f"no C compiler {compiler!r} on PATH")
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, partial = tempfile.mkstemp(prefix=".cosim_native-", suffix=".so", dir=target.parent)
    os.close(fd)
    try:
        command = [compiler, *FLAGS, *(str(here / s) for s in SOURCES), "-o", partial, "-lm"]
        result = subprocess.run(command, capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f"compiling the native helpers failed: {' '.join(command)}\n{result.stderr}")
        os.replace(partial, target)  # atomic: concurrent first uses each build, one wins
    finally:
        Path(partial).unlink(missing_ok=True)
    log.debug("compiled %s", target)
    return target


def _load(path: Path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    lib.cosim_loop_rows.restype = ctypes.c_int
    lib.cosim_loop_rows.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_long]
    lib.cosim_format_csv.restype = ctypes.c_long
    lib.cosim_format_csv.argtypes = [ctypes.c_void_p, ctypes.c_long, ctypes.c_long, ctypes.c_void_p, ctypes.c_long]
    lib.cosim_csv_slow_values.restype = ctypes.c_long
    lib.cosim_csv_slow_values.argtypes = [ctypes.c_void_p, ctypes.c_long]
    lib.cosim_native_abi.restype = ctypes.c_long
    return lib


def _code_without_docstrings(function: Callable) -> str:
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(function)))
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and body
                and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, annotate_fields=False)


def code_fingerprint(functions: Sequence[Callable]) -> str:
    """A hash of the syntax of ``functions`` (comments and docstrings left out): what a C transcription of
    them was written against."""
    text = "\n".join(_code_without_docstrings(f) for f in functions)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@functools.lru_cache(maxsize=None)
def transcription_current(label: str, functions: tuple[Callable, ...], expected: str) -> bool:
    """Whether ``functions`` still have the fingerprint ``expected`` that their C transcription ``label`` was
    written against; ``False`` (run the Python code) when they changed or their source cannot be read.

    A positive answer is remembered in :func:`cache_dir` under a hash of the functions' source files.
    """
    import inspect

    try:
        files = sorted({inspect.getsourcefile(f) for f in functions})
        key = hashlib.sha256(b"".join(open(name, "rb").read() for name in files) + label.encode()
                             + expected.encode()).hexdigest()[:20]
        marker = cache_dir() / f"transcribed-{key}"
        if marker.is_file():
            return True
        current = code_fingerprint(functions) == expected
        if current:
            try:
                marker.parent.mkdir(parents=True, exist_ok=True)
                marker.touch()
            except OSError:
                pass
    except (OSError, TypeError):  # no source to read (a frozen install): trust nothing
        current = False
    if not current:
        log.debug("the Python code of %s differs from its compiled transcription; it runs in Python", label)
    return current

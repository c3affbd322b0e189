"""Build an FMI 2.0 or FMI 3.0 Co-Simulation FMU from a model folder in ``fmus/`` with plain gcc.

A model folder holds only its physics (``model.c``, ``model.h``) and its FMI 2.0 ``modelDescription.xml``; the
FMI entry points come from the shared framework folder (``fmus/framework``: the core ``fmu_core.c``, the FMI 2.0
entry points ``fmu_framework.c``, the FMI 3.0 ones ``fmi3/fmu_framework3.c``). For FMI 3.0 the model description
is generated from the FMI 2.0 one (:mod:`cosim.fmi.fmi3_description`), so one file describes both builds. The
FMI headers are taken from the installed fmpy package, never copied into the repository. The resulting ``.fmu``
contains::

    modelDescription.xml                   the model folder's file (FMI 2.0) or the generated one (FMI 3.0)
    binaries/linux64/<modelIdentifier>.so  (FMI 3.0: binaries/x86_64-linux/)
    sources/                               framework and model C sources and a buildDescription.xml
    documentation/                         the model's Modelica file and README, if present

Command line: ``cosim build-fmu [MODEL_DIR] [--out FMU] [--fmi-version 3]`` (default ``fmus/xytable`` ->
``fmus/xytable.fmu`` in a checkout; from an installed package, its bundled sources -> ``./xytable.fmu``; with
``--fmi-version 3`` the file name ends in ``-fmi3.fmu``).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import subprocess
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from cosim.errors import ConfigError, CosimError

#: File name endings copied into ``sources/`` of the FMU.
SOURCE_SUFFIXES = (".c", ".h")
#: File name endings copied into ``documentation/`` of the FMU.
DOCUMENTATION_SUFFIXES = (".mo", ".md")
#: Fixed time stamp of every zip entry, so that equal inputs give equal archives.
_ZIP_DATE_TIME = (1980, 1, 1, 0, 0, 0)


def default_fmus_dir() -> Path:
    """The bundled ``fmus`` folder (the checkout's, or the installed package's copy); see :mod:`cosim.plants.bundled`.

    Raises
    ------
    ConfigError
        If it is missing.
    """
    from cosim.bundled_files import fmus_dir

    return fmus_dir()


def default_out_path(model_dir: Path, suffix: str = "") -> Path:
    """``MODEL_DIR<suffix>.fmu`` beside ``model_dir``; for the sources inside an installed package, in the current
    folder."""
    from cosim.bundled_files import is_installed_copy

    model_dir = Path(model_dir)
    if is_installed_copy(model_dir.parent):
        return Path.cwd() / f"{model_dir.name}{suffix}.fmu"
    return model_dir.parent / f"{model_dir.name}{suffix}.fmu"


def fmi_headers_dir() -> Path:
    """The folder of the FMI 2.0 C headers shipped with the installed fmpy package (``<fmpy>/c-code``).

    Raises
    ------
    CosimError
        If fmpy is not installed or has no ``fmi2Functions.h``.
    """
    spec = importlib.util.find_spec("fmpy")
    if spec is None or spec.origin is None:
        raise CosimError("fmpy is not installed; it provides the FMI 2.0 headers (pip install fmpy)")
    headers = Path(spec.origin).parent / "c-code"
    if not (headers / "fmi2Functions.h").is_file():
        raise CosimError(f"the fmpy package has no FMI 2.0 headers at {headers}; reinstall fmpy")
    return headers


def model_identifier(model_description: Path) -> str:
    """The Co-Simulation ``modelIdentifier`` of a ``modelDescription.xml``.

    Raises
    ------
    ConfigError
        If the file is missing, not XML, or has no CoSimulation element with a model identifier.
    """
    if not model_description.is_file():
        raise ConfigError(f"{model_description} does not exist; a model folder needs a modelDescription.xml")
    try:
        root = ET.parse(model_description).getroot()
    except ET.ParseError as error:
        raise ConfigError(f"{model_description} is not valid XML: {error}") from error
    cosim = root.find("CoSimulation")
    identifier = cosim.get("modelIdentifier") if cosim is not None else None
    if not identifier:
        raise ConfigError(f"{model_description} has no <CoSimulation modelIdentifier=...>; only FMI 2.0 "
                          "Co-Simulation models can be built")
    return identifier


#: The framework's FMI 2.0 entry points; the FMI 3.0 ones are in the framework's ``fmi3`` folder.
FMI2_ENTRY_POINTS = "fmu_framework.c"
FMI3_FOLDER = "fmi3"
#: The framework's FMI 2.0 Model Exchange entry points (builds with ``model_exchange``).
ME_FOLDER = "me"
#: The binary folder of each FMI version on this platform (x86-64 Linux).
BINARY_FOLDERS = {2: "linux64", 3: "x86_64-linux"}


def source_files(model_dir: Path, framework_dir: Path, fmi_major: int = 2) -> list[Path]:
    """The C sources and headers of the framework and the model, framework first, each list sorted by name.

    For FMI 3.0 the framework's FMI 2.0 entry points are replaced by those of its ``fmi3`` folder.

    Raises
    ------
    ConfigError
        If a folder is missing, the model has no ``.c`` file, or two files share a name.
    """
    files: list[Path] = []
    folders = (framework_dir, model_dir) if fmi_major == 2 else (framework_dir, framework_dir / FMI3_FOLDER, model_dir)
    for folder in folders:
        if not folder.is_dir():
            raise ConfigError(f"{folder} is not a folder")
        files += sorted(p for p in folder.iterdir() if p.is_file() and p.suffix in SOURCE_SUFFIXES
                        and not (fmi_major == 3 and folder == framework_dir and p.name == FMI2_ENTRY_POINTS))
    if not any(p.suffix == ".c" and p.parent == model_dir for p in files):
        raise ConfigError(f"{model_dir} has no .c file; a model folder needs its model.c")
    names = [p.name for p in files]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ConfigError(f"files {duplicates} exist in both {framework_dir} and {model_dir}; rename the model's")
    return files


def source_hash(files: list[Path], model_description: Path, description_bytes: bytes | None = None) -> str:
    """SHA-256 over the names and bytes of ``files`` and the model description (hex).

    The build compiles it into the binary, so a test can check that a binary matches its sources.
    ``description_bytes`` replaces the file's bytes (the generated FMI 3.0 description).
    """
    digest = hashlib.sha256()
    for path in sorted(files, key=lambda p: p.name) + [model_description]:
        data = description_bytes if path == model_description and description_bytes is not None else path.read_bytes()
        digest.update(f"{path.name}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


def _build_description(identifier: str, files: list[Path]) -> str:
    sources = "\n".join(f'      <SourceFile name="{p.name}"/>' for p in files if p.suffix == ".c")
    return ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{identifier}">\n'
            '    <SourceFileSet language="C99">\n'
            f'{sources}\n'
            '    </SourceFileSet>\n'
            '  </BuildConfiguration>\n'
            '</fmiBuildDescription>\n')


def _compile(compiler: str, files: list[Path], include_dirs: list[Path], defines: dict[str, str],
             binary: Path) -> None:
    if shutil.which(compiler) is None:
        raise CosimError(f"no C compiler {compiler!r} found on PATH; install gcc (e.g. apt-get install gcc) "
                         "or set the CC environment variable")
    command = [compiler, "-std=c99", "-O2", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall"]
    command += [f"-I{d}" for d in include_dirs]
    command += [f"-D{name}={value}" for name, value in defines.items()]
    command += [str(p) for p in files if p.suffix == ".c"]
    command += ["-o", str(binary), "-lm"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise CosimError(f"compiling the FMU failed (exit code {result.returncode}):\n{' '.join(command)}\n"
                         f"{result.stdout}{result.stderr}")


def _write_zip(out_path: Path, entries: list[tuple[str, bytes]]) -> None:
    out_path.parent.mkdir(parents=True, exist_ok=True)
    partial = out_path.with_name(out_path.name + ".partial")
    with zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, data in entries:
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, data)
    os.replace(partial, out_path)


def build_fmu(model_dir: Path, out_path: Path, *, framework_dir: Path | None = None,
              compiler: str | None = None, fmi_version: str = "2.0", model_exchange: bool = False) -> Path:
    """Compile a model folder with the shared framework and package it as an FMI 2.0 or 3.0 CS FMU (x86-64 Linux).

    Parameters
    ----------
    model_dir : Path
        Folder with ``modelDescription.xml``, ``model.h`` and one or more ``.c`` files (the physics).
    out_path : Path
        The ``.fmu`` file to write (replaced atomically; parent folders are created).
    framework_dir : Path, optional
        The FMI framework folder; default ``model_dir/../framework`` if it exists, else the repository's
        ``fmus/framework``.
    compiler : str, optional
        C compiler command; default ``$CC`` or ``gcc``.
    fmi_version : str
        ``"2.0"`` or ``"3.0"`` (the FMI 3.0 description is generated from the folder's FMI 2.0 one).
    model_exchange : bool
        FMI 2.0 only: export Model Exchange too (the framework's ``me`` folder, compiled with
        ``FMU_MODEL_EXCHANGE``; the model then defines ``fmu_model_derivatives`` and ``fmu_model_nominals``);
        the description is generated by :mod:`cosim.fmi.me_description`.

    Returns
    -------
    Path
        ``out_path``.

    Raises
    ------
    ConfigError
        Missing or malformed model folder.
    CosimError
        No compiler, or the compiler failed (the message carries its output).
    """
    model_dir = Path(model_dir).resolve()
    out_path = Path(out_path).resolve()
    if framework_dir is None:
        sibling = model_dir.parent / "framework"
        framework_dir = sibling if sibling.is_dir() else default_fmus_dir() / "framework"
    framework_dir = Path(framework_dir).resolve()
    if fmi_version not in ("2.0", "3.0", "2", "3"):
        raise ConfigError(f"--fmi-version must be 2 or 3, got {fmi_version!r}")
    major = int(str(fmi_version)[0])
    model_description = model_dir / "modelDescription.xml"
    identifier = model_identifier(model_description)
    files = source_files(model_dir, framework_dir, major)
    description = model_description.read_bytes()
    defines = {}
    if model_exchange:
        if major != 2:
            raise ConfigError("--model-exchange builds FMI 2.0 FMUs; drop --fmi-version 3")
        from cosim.fmi.me_description import number_of_event_indicators, number_of_states, with_model_exchange

        me_folder = framework_dir / ME_FOLDER
        files = files[:0] + sorted(p for p in me_folder.iterdir() if p.suffix in SOURCE_SUFFIXES) + files
        description = with_model_exchange(description, number_of_states(model_dir / "model.h"),
                                          str(model_description), number_of_event_indicators(model_dir / "model.h"))
        defines["FMU_MODEL_EXCHANGE"] = "1"
    if major == 3:
        from cosim.fmi.fmi3_description import fmi3_model_description

        description = fmi3_model_description(description, str(model_description))
    digest = source_hash(files, model_description, description)
    compiler = compiler or os.environ.get("CC") or "gcc"
    with tempfile.TemporaryDirectory(prefix="cosim-build-fmu-") as tmp:
        binary = Path(tmp) / f"{identifier}.so"
        _compile(compiler, files, [fmi_headers_dir(), framework_dir, model_dir],
                 {"FMU_SOURCE_HASH": f'"{digest}"', **defines}, binary)
        entries = [("modelDescription.xml", description),
                   (f"binaries/{BINARY_FOLDERS[major]}/{identifier}.so", binary.read_bytes())]
    entries += [(f"sources/{p.name}", p.read_bytes()) for p in files]
    entries.append(("sources/buildDescription.xml", _build_description(identifier, files).encode()))
    entries += [(f"documentation/{p.name}", p.read_bytes())
                for p in sorted(model_dir.iterdir()) if p.is_file() and p.suffix in DOCUMENTATION_SUFFIXES]
    _write_zip(out_path, entries)
    return out_path

"""An FMU file, opened, checked and extracted safely; its model description.

:class:`FmuArchive` refuses unsafe or inconsistent archives before anything is extracted or loaded.
"""

from __future__ import annotations

import difflib
import logging
import re
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath
from typing import Any

from cosim.values import not_a_regular_file
from cosim.errors import FmuFileError, VariableError
from cosim.fmi.variables import Variable, read_variables, stated_relative_quantities, unit_definitions

log = logging.getLogger("cosim.fmu")

_SETTABLE_CAUSALITIES = ("parameter", "input")
#: Largest uncompressed archive we extract [bytes]; a bigger one is almost surely not a plant model.
MAX_UNCOMPRESSED_BYTES = 2 * 1024**3


def _platform(fmi_major: int = 2) -> str:
    """The binary folder of this platform: ``linux64`` style for FMI 2.0, ``x86_64-linux`` style for 3.0."""
    from fmpy import platform, platform_tuple

    return platform_tuple if fmi_major == 3 else platform


def _library_suffix() -> str:
    from fmpy import sharedLibraryExtension

    return sharedLibraryExtension


class FmuArchive:
    """An FMU file, opened and checked; use as a context manager to remove its extraction folder.

    Parameters
    ----------
    path : str or Path
        The ``.fmu`` file.
    runnable : bool
        Refuse an FMU that cosim cannot run here (see :attr:`run_problems`); ``False`` opens it
        anyway, to describe it (``cosim info``, ``cosim plant --template``).

    Attributes
    ----------
    fmi_version : str
        ``"2.0"`` or the FMI 3 version (``"3.0"``, ...).
    variables : dict of str to Variable
        The model variables by name, in declaration order.
    run_problems : list of str
        What stops a run of this FMU here and what to ask its vendor for; empty if it can run.

    Raises
    ------
    FmuFileError
        The file is missing, not a zip, truncated, has no or a broken modelDescription, is neither
        FMI 2.0 nor FMI 3.0, or (with ``runnable``) has a problem of :attr:`run_problems`.
    """

    def __init__(self, path: str | Path, runnable: bool = True, interface: str | None = None,
                 tolerance: float | None = None) -> None:
        self.path = Path(path)
        if interface not in (None, "cs", "me"):
            raise FmuFileError(f"the interface must be 'cs' (Co-Simulation) or 'me' (Model Exchange), got "
                               f"{interface!r}")
        if tolerance is not None and not (isinstance(tolerance, (int, float)) and 0.0 < tolerance < 1.0):
            raise FmuFileError(f"the Model Exchange tolerance must be a number between 0 and 1, got {tolerance!r}")
        #: The interface asked for (``None``: Co-Simulation where there is one, else Model Exchange).
        self.requested_interface = interface
        #: The relative tolerance of the Model Exchange solver (``None``: its default).
        self.tolerance = tolerance
        self._unzip_dir: Path | None = None
        self._instances = 0
        self._check_file()
        self.model_description = self._read_model_description()
        self.fmi_version = str(self.model_description.fmiVersion)
        self.variables: dict[str, Variable] = read_variables(self.model_description, self._stated_relative())
        self._check_value_references()
        #: The interface a run uses: ``"cs"``, ``"me"``, or ``None`` if the FMU has neither asked for.
        self.interface = self._choose_interface()
        self.run_problems = self._run_problems()
        if runnable and self.run_problems:
            raise FmuFileError(f"{self.path}: " + " ".join(self.run_problems))
        self.run_warnings = self._run_warnings()
        if runnable:
            for warning in self.run_warnings:
                log.warning("%s: %s", self.path.name, warning)

    # -- checks ----------------------------------------------------------------------------------
    def _check_file(self) -> None:
        if not self.path.exists():
            source = self.path.with_suffix("")
            build = (f", or build it from its model folder with `cosim build-fmu {source}`"
                     if (source / "modelDescription.xml").is_file() else "")
            raise FmuFileError(f"FMU file {self.path} does not exist. Check the path{build}.")
        if self.path.is_dir():
            raise FmuFileError(f"{self.path} is a folder, not an FMU file: pass the .fmu archive itself.")
        problem = not_a_regular_file(self.path)
        if problem:
            raise FmuFileError(f"{self.path} {problem}: pass the .fmu archive itself.")
        if not zipfile.is_zipfile(self.path):
            raise FmuFileError(f"{self.path} is not a zip archive, so it is not an FMU (or it is truncated so "
                               "badly that no zip directory remains). Re-export or re-download it.")
        try:
            with zipfile.ZipFile(self.path) as zf:
                names = zf.namelist()
                total = sum(info.file_size for info in zf.infolist())
                links = [i.filename for i in zf.infolist() if (i.external_attr >> 16) & 0o170000 == 0o120000]
                # sizes first: testzip decompresses every member, a zip bomb's too
                bad = zf.testzip() if total <= MAX_UNCOMPRESSED_BYTES else None
        except (zipfile.BadZipFile, OSError, EOFError, ValueError) as exc:
            raise FmuFileError(f"{self.path} is a damaged zip archive ({exc}); it is probably truncated. "
                               "Re-export or re-download the FMU.") from exc
        if bad is not None:
            raise FmuFileError(f"{self.path} is damaged: the archive member {bad!r} fails its CRC check "
                               "(truncated or corrupted download). Re-export or re-download the FMU.")
        for name in names:
            pure = PurePosixPath(name)
            if "\\" in name or pure.is_absolute() or ".." in pure.parts or ":" in name:
                raise FmuFileError(f"{self.path} contains the entry {name!r}, which would be written outside the "
                                   "extraction folder; refusing to extract it. Ask the FMU's vendor for a clean export.")
        if links:
            raise FmuFileError(f"{self.path} contains symbolic links ({links[0]!r}); refusing to extract them.")
        if total > MAX_UNCOMPRESSED_BYTES:
            raise FmuFileError(f"{self.path} would unpack to {total / 1e9:.1f} GB, more than the "
                               f"{MAX_UNCOMPRESSED_BYTES / 1e9:.1f} GB limit; refusing to extract it.")
        if "modelDescription.xml" not in names:
            raise FmuFileError(f"{self.path} has no modelDescription.xml at the top of the archive, so it is "
                               "not a valid FMU. Re-export it from the modelling tool.")
        self._names = names

    def _read_model_description(self):
        from fmpy import read_model_description

        try:
            with zipfile.ZipFile(self.path) as zf:
                head = zf.read("modelDescription.xml")[:4096].decode("utf-8", "replace")
        except (zipfile.BadZipFile, OSError, KeyError) as exc:
            raise FmuFileError(f"cannot read modelDescription.xml of {self.path}: {exc}") from exc
        declared = re.search(r"fmiVersion\s*=\s*[\"']([^\"']*)[\"']", head)
        if declared and not _supported_version(declared.group(1)):
            raise FmuFileError(f"{self.path} is an FMI {declared.group(1)} FMU; cosim runs FMI 2.0 and FMI 3.0 "
                               "Co-Simulation FMUs. Re-export the model as FMI 3.0 or 2.0 Co-Simulation.")
        try:
            md = read_model_description(str(self.path), validate=True)
        except Exception as exc:  # fmpy raises plain Exceptions and lxml errors
            raise FmuFileError(f"the modelDescription.xml of {self.path} is broken: {exc}. "
                               "Re-export the FMU or fix its modelDescription.xml.") from exc
        if not _supported_version(md.fmiVersion):
            raise FmuFileError(f"{self.path} is an FMI {md.fmiVersion} FMU; cosim runs FMI 2.0 and FMI 3.0 "
                               "Co-Simulation FMUs. Re-export the model as FMI 3.0 or 2.0 Co-Simulation.")
        return md

    def _stated_relative(self) -> dict[str, bool]:
        """The variables' own ``relativeQuantity`` attributes (fmpy reads only those of declared types)."""
        try:
            with zipfile.ZipFile(self.path) as zf:
                return stated_relative_quantities(zf.read("modelDescription.xml"))
        except (zipfile.BadZipFile, OSError, KeyError, SyntaxError):  # read and validated by fmpy just before
            return {}

    def _check_value_references(self) -> None:
        """Refuse alias sets that FMI 2.0 forbids (fmpy checks unique value references only for FMI 3).

        Variables of one base type that share a value reference are aliases of one value: at most
        one of them may be an input or a parameter, and their start values must agree.
        """
        alias_sets: dict[tuple[str, int], list] = {}
        for v in self.model_description.modelVariables:
            kind = "Integer" if v.type == "Enumeration" else v.type
            alias_sets.setdefault((kind, v.valueReference), []).append(v)
        for (kind, vr), variables in alias_sets.items():
            if len(variables) < 2:
                continue
            names = ", ".join(repr(v.name) for v in variables)
            settable = [v.name for v in variables if v.causality in _SETTABLE_CAUSALITIES]
            if len(settable) > 1:
                raise FmuFileError(f"the modelDescription.xml of {self.path} is inconsistent: the {kind} variables "
                                   f"{names} share the value reference {vr}, and {len(settable)} of them are inputs "
                                   "or parameters, so setting one would change the others (FMI 2.0 allows one "
                                   "input or parameter per value reference). Re-export the FMU or fix its "
                                   "modelDescription.xml.")
            starts = {_start_key(v.start) for v in variables if v.start is not None}
            if len(starts) > 1:
                raise FmuFileError(f"the modelDescription.xml of {self.path} is inconsistent: the {kind} variables "
                                   f"{names} share the value reference {vr} (aliases of one value) but declare "
                                   "different start values "
                                   f"({', '.join(str(v.start) for v in variables if v.start is not None)}). "
                                   "Re-export the FMU or fix its modelDescription.xml.")

    def _choose_interface(self) -> str | None:
        md = self.model_description
        if self.requested_interface == "me":
            return "me" if md.modelExchange is not None else None
        if self.requested_interface == "cs" or md.coSimulation is not None:
            return "cs" if md.coSimulation is not None else None
        return "me" if md.modelExchange is not None else None

    def _run_problems(self) -> list[str]:
        """What stops a run of this FMU on this machine, each with what to ask for."""
        md = self.model_description
        version = "FMI 3.0" if self.fmi_major == 3 else "FMI 2.0"
        if self.interface is None:
            if self.requested_interface == "me":
                return ["it has no Model Exchange interface (--interface me asks for one); drop --interface me "
                        "to run its Co-Simulation interface."]
            if self.requested_interface == "cs" and md.modelExchange is not None:
                return ["it has no Co-Simulation interface (--interface cs asks for one); its Model Exchange "
                        "interface runs without --interface cs."]
            others = [name for name, kind in (("Scheduled-Execution", getattr(md, "scheduledExecution", None)),)
                      if kind is not None]
            kind = f"only a {' and a '.join(others)} interface" if others else "no interface at all"
            return [f"it has {kind}: cosim steps Co-Simulation and Model Exchange FMUs. Ask for (or export) a "
                    f"{version} Co-Simulation or Model Exchange FMU."]
        cs = md.coSimulation if self.interface == "cs" else md.modelExchange
        problems = []
        library = f"binaries/{_platform(self.fmi_major)}/{cs.modelIdentifier}{_library_suffix()}"
        if library not in self._names:
            platforms = sorted({n.split("/")[1] for n in self._names if n.startswith("binaries/") and n.count("/") >= 2})
            sources = [n for n in self._names if n.startswith("sources/") and n.endswith((".c", ".cpp"))]
            has = f"binaries for {', '.join(platforms)}" if platforms else "no binaries"
            hint = (f"It ships {len(sources)} C source file(s) under sources/, so it can be compiled for this "
                    "platform (e.g. with fmpy's `fmpy compile`)." if sources else
                    f"It ships no sources either, so ask its vendor for a build for this platform "
                    f"({_platform(self.fmi_major)}) or for the sources.")
            problems.append(f"it has no binary for this platform ({library} is missing; it has {has}). {hint}")
        clocks = [v.name for v in self.variables.values() if v.type == "Clock"]
        if clocks:
            problems.append(f"it declares the clock{'s' if len(clocks) > 1 else ''} {', '.join(map(repr, clocks))}: "
                            "cosim steps FMI 3.0 FMUs in Step Mode without Event Mode, so it can neither tick "
                            "input clocks nor handle the events of output clocks. Ask for an export without clocks "
                            "(sample times folded into the communication step).")
        return problems

    def _run_warnings(self) -> list[str]:
        """What may stop a run of this FMU but need not: cosim tries it all the same."""
        interface = self._interface()
        if interface is None or not interface.needsExecutionTool:
            return []
        return ["it says needsExecutionTool=true (it may need its modelling tool, or for a pythonfmu build a "
                "Python with pythonfmu, at run time); cosim runs it all the same."]

    def instantiation_hint(self) -> str:
        """What to try when the FMU refused to instantiate, from what it declares; empty if nothing."""
        interface = self._interface()
        if interface is None or not interface.needsExecutionTool:
            return ""
        if self._is_pythonfmu():
            return (" It says needsExecutionTool=true: a pythonfmu or pythonfmu3 build needs, at run time, a Python "
                    "with the pythonfmu package it was built with; install that, or rebuild the FMU with "
                    "`--no-external-tool` (e.g. `pythonfmu build -f MODEL.py --no-external-tool`).")
        return (" It says needsExecutionTool=true: start (or license) its modelling tool first, or ask the vendor "
                "for a standalone export (needsExecutionTool=false).")

    def _is_pythonfmu(self) -> bool:
        return (self.model_description.generationTool or "").lower().startswith("pythonfmu")

    @property
    def fmi_major(self) -> int:
        """2 or 3."""
        return 3 if self.fmi_version.startswith("3") else 2

    @property
    def unit_definitions(self) -> dict[str, dict[str, float]]:
        """The units defined with a BaseUnit: name -> exponents of kg m s A K mol cd rad, factor, offset."""
        return unit_definitions(self.model_description)

    # -- access ----------------------------------------------------------------------------------
    @property
    def guid(self) -> str:
        return self.model_description.guid

    @property
    def model_identifier(self) -> str:
        return self._interface().modelIdentifier

    def _interface(self):
        md = self.model_description
        chosen = getattr(self, "interface", None)
        if chosen == "me":
            return md.modelExchange
        return md.coSimulation or md.modelExchange or getattr(md, "scheduledExecution", None)

    @property
    def can_instantiate_once_only(self) -> bool:
        return bool(self._interface().canBeInstantiatedOnlyOncePerProcess)

    def variable(self, name: str, purpose: str = "variable"):
        """The model variable ``name``; :class:`VariableError` with close matches if there is none."""
        try:
            return self.variables[name]
        except KeyError:
            close = difflib.get_close_matches(name, self.variables, n=3, cutoff=0.5)
            hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise VariableError(f"{self.path.name} has no {purpose} named {name!r}.{hint} "
                                f"`cosim info --fmu {self.path}` lists its variables.") from None

    def unzip_dir(self) -> Path:
        """Extract once into a temporary folder (removed by :meth:`close`) and return it."""
        if self._unzip_dir is None:
            folder = Path(tempfile.mkdtemp(prefix="cosim-fmu-"))
            try:
                with zipfile.ZipFile(self.path) as zf:
                    zf.extractall(folder)
            except (OSError, zipfile.BadZipFile) as exc:
                shutil.rmtree(folder, ignore_errors=True)
                raise FmuFileError(f"cannot extract {self.path}: {exc}") from exc
            self._unzip_dir = folder
        return self._unzip_dir

    def close(self) -> None:
        """Remove the extraction folder."""
        if self._unzip_dir is not None:
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
            self._unzip_dir = None

    def __enter__(self) -> "FmuArchive":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def describe(self) -> dict[str, Any]:
        md = self.model_description
        described = {"file": str(self.path), "fmi_version": self.fmi_version, "guid": md.guid,
                     "model_name": md.modelName, "model_identifier": self.model_identifier,
                     "generation_tool": md.generationTool, "interface": self.interface}
        if self.interface == "me":
            from cosim.fmi.model_exchange import DEFAULT_TOLERANCE

            described["tolerance"] = self.tolerance or DEFAULT_TOLERANCE
        return described

    def info_text(self) -> str:
        """A human-readable listing of capabilities, variables and units (``cosim info``)."""
        md = self.model_description
        interface = self._interface()
        kinds = [name for name, kind in (("Co-Simulation", md.coSimulation), ("Model Exchange", md.modelExchange),
                                         ("Scheduled Execution", getattr(md, "scheduledExecution", None)))
                 if kind is not None]
        token = "token" if self.fmi_major == 3 else "GUID"
        lines = [f"FMU            {self.path}",
                 f"model          {md.modelName} (identifier {self.model_identifier if interface else '-'}, "
                 f"FMI {md.fmiVersion}, {', '.join(kinds) or 'no interface'})",
                 f"{token:<15}{md.guid}",
                 f"generated by   {md.generationTool or '-'}"]
        if interface is not None:
            names = ["canHandleVariableCommunicationStepSize", "canGetAndSetFMUstate", "canSerializeFMUstate",
                     "canBeInstantiatedOnlyOncePerProcess", "needsExecutionTool"]
            if self.fmi_major == 3 and md.coSimulation is not None:
                names += ["hasEventMode", "mightReturnEarlyFromDoStep"]
            lines.append("capabilities   " + ", ".join(f"{k}={getattr(interface, k, '-')}" for k in names))
        if md.defaultExperiment is not None:
            de = md.defaultExperiment
            given = [f"{label}={value}" for label, value in (("start", de.startTime), ("stop", de.stopTime),
                                                            ("step", de.stepSize), ("tolerance", de.tolerance))
                     if value is not None]
            lines.append(f"default exp.   {', '.join(given) if given else '(empty)'}")
        if not self.run_problems:
            lines.append("run as         " + ("Co-Simulation" if self.interface == "cs" else
                                            "Model Exchange, integrated by CVode inside each step") +
                         (" (--interface me: Model Exchange)" if self.interface == "cs" and md.modelExchange
                          is not None else ""))
        if self.run_problems:
            lines.append("")
            lines.append("cosim cannot run this FMU here:")
            lines += [f"  - {p}" for p in self.run_problems]
        lines += [f"warning        {w}" for w in self.run_warnings]
        if not self.run_problems and self.fmi_major == 3 and self.interface == "cs":
            lines.append("run as         FMI 3.0 Co-Simulation in Step Mode (eventModeUsed=false, "
                         "earlyReturnAllowed=false)")
        lines.append("")
        header = ("name", "causality", "variability", "type", "start", "unit", "description")
        rows = []
        for v in self.variables.values():
            note = v.unsupported()
            text = (v.description or "") + (f"  [not supported: {note}]" if note else "")
            rows.append((v.name, v.causality or "", v.variability or "", v.fmi_type or "",
                         "" if v.start is None else str(v.start), v.unit or "", text))
        widths = [max(len(r[k]) for r in [header, *rows]) for k in range(len(header) - 1)]
        for row in [header, *rows]:
            cells = [row[k].rjust(widths[k]) if k == 4 else row[k].ljust(widths[k]) for k in range(len(widths))]
            lines.append(("  ".join(cells) + "  " + row[-1]).rstrip())
        return "\n".join(lines)


def _supported_version(version: str | None) -> bool:
    return version == "2.0" or bool(version) and str(version).startswith("3.")


def _start_key(start: Any) -> Any:
    """A start value as read by fmpy (a string), comparable across spellings: '1', '1.0', 'true'."""
    text = str(start).strip().lower()
    if text in ("true", "false"):
        return 1.0 if text == "true" else 0.0
    try:
        return float(text)
    except ValueError:
        return text

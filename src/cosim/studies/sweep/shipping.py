"""The files of a sweep sent to remote workers as bytes, and cached there by content.

A Dask worker may run on another machine, or in another working folder: the paths of the submitting
folder mean nothing there. Before a sweep goes to a cluster, :func:`ship` collects every file its runs
read (the FMU and, for the bundled plant, its own description beside it; a plant file and the FMUs it
names; an input CSV; a controller file; a G-code or CSV trajectory) into one :class:`FileBundle`, with
the paths relative to the folder that holds them all, and rewrites the runs' paths to point into it.
The bundle is sent to every worker once; :func:`materialise` writes it into the worker's temporary
folder under its content hash (``cosim-files/<sha256>/``), once per content, so that the relative
paths inside a plant file still hold and a worker's FMU cache sees the same path for every point.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tempfile
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable

from cosim.errors import ConfigError

if TYPE_CHECKING:
    from cosim.master.runner import RunConfig

#: Fields of :class:`~cosim.master.runner.RunConfig` that name a file the run reads.
PATH_FIELDS = ("fmu", "plant", "input_csv")


@dataclasses.dataclass(frozen=True)
class FileBundle:
    """Files by their path relative to the bundle's root, and the hash of all of them.

    Attributes
    ----------
    digest : str
        SHA-256 over every relative path and content: the name of the bundle's folder on a worker.
    files : dict
        Relative POSIX path -> content.
    """

    digest: str
    files: dict[str, bytes]

    @property
    def size_bytes(self) -> int:
        return sum(len(data) for data in self.files.values())


@dataclasses.dataclass(frozen=True)
class ShippedJob:
    """A sweep point whose file paths are relative to the bundle (the worker makes them absolute)."""

    index: int
    values: dict[str, Any]
    config: "RunConfig"
    #: RunConfig fields holding a bundle-relative path; ``trajectory`` and ``controller`` if they name a file.
    relative_fields: tuple[str, ...]


def _trajectory_file(spec: str) -> tuple[Path, str] | None:
    from cosim.trajectories.gcode import GCODE_SUFFIXES

    head, sep, tail = spec.partition(":")
    path = Path(head)
    if path.suffix.lower() in (*GCODE_SUFFIXES, ".csv") and path.is_file():
        return path, sep + tail
    return None


def files_of(config: "RunConfig") -> dict[str, list[Path]]:
    """The files a run of ``config`` reads, per RunConfig field (the first of each list is the field's own)."""
    from cosim.plants.plantfile.fmus import fmu_file
    from cosim.plants.plantfile.source import PlantSource

    found: dict[str, list[Path]] = {}
    if config.plant is not None:
        source = PlantSource(Path(config.plant))
        entries = source.table(source.data, "fmu")
        found["plant"] = [Path(config.plant)] + [fmu_file(source, spec["file"]) for spec in entries.values()
                                                 if isinstance(spec, dict) and isinstance(spec.get("file"), str)]
    else:
        own = Path(config.fmu).with_suffix(".toml")  # an FMU's own description (the bundled plant's)
        found["fmu"] = [Path(config.fmu)] + ([own] if own.is_file() else [])
    if config.input_csv is not None:
        found["input_csv"] = [Path(config.input_csv)]
    if str(config.controller).endswith(".py") and Path(config.controller).is_file():
        found["controller"] = [Path(config.controller)]
    trajectory = _trajectory_file(str(config.trajectory))
    if trajectory is not None:
        found["trajectory"] = [trajectory[0]]
    return found


def ship(jobs: Iterable[tuple[int, dict[str, Any], "RunConfig"]]) -> tuple[FileBundle, list[ShippedJob]]:
    """One bundle of every file the jobs read, and the jobs with their paths relative to it.

    Raises
    ------
    ConfigError
        A file a run needs does not exist here (on the submitting machine).
    """
    jobs = list(jobs)
    per_job = [files_of(config) for _, _, config in jobs]
    every = {Path(os.path.realpath(p)) for found in per_job for paths in found.values() for p in paths}
    for path in sorted(every):
        if not path.is_file():
            raise ConfigError(f"the sweep needs {path}, which does not exist on this machine; nothing was sent "
                              "to the cluster")
    root = Path(os.path.commonpath([str(p.parent) for p in every])) if every else Path("/")
    files = {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(every)}
    digest = hashlib.sha256()
    for name, data in sorted(files.items()):
        digest.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
    shipped = []
    for (index, values, config), found in zip(jobs, per_job):
        changes: dict[str, Any] = {}
        for field, paths in found.items():
            relative = Path(os.path.realpath(paths[0])).relative_to(root).as_posix()
            if field == "trajectory":
                relative += _trajectory_file(str(config.trajectory))[1]
            changes[field] = relative if field in ("trajectory", "controller") else Path(relative)
        changes["out"] = Path(os.path.abspath(config.out))
        shipped.append(ShippedJob(index, values, dataclasses.replace(config, **changes), tuple(found)))
    return FileBundle(digest.hexdigest(), files), shipped


_MATERIALISED: dict[str, Path] = {}
_LOCK = threading.Lock()


def materialise(bundle: FileBundle) -> Path:
    """The folder holding ``bundle`` on this machine, written once per content into the temporary folder."""
    with _LOCK:
        if bundle.digest in _MATERIALISED and _MATERIALISED[bundle.digest].is_dir():
            return _MATERIALISED[bundle.digest]
        base = Path(tempfile.gettempdir()) / "cosim-files"
        target = base / bundle.digest
        if not (target / ".complete").is_file():
            base.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=f".{bundle.digest[:12]}-", dir=base))
            for name, data in bundle.files.items():
                path = staging / name
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
            (staging / ".complete").write_text(bundle.digest)
            try:
                os.rename(staging, target)
            except OSError:  # another worker process wrote it first (same content)
                import shutil

                shutil.rmtree(staging, ignore_errors=True)
                if not (target / ".complete").is_file():
                    raise
        _MATERIALISED[bundle.digest] = target
        return target


def localise(job: ShippedJob, root: Path) -> tuple[int, dict[str, Any], "RunConfig"]:
    """The job with its bundle-relative paths made absolute under ``root``."""
    changes = {field: (str(root / getattr(job.config, field)) if field in ("trajectory", "controller")
                       else root / getattr(job.config, field)) for field in job.relative_fields}
    out = Path(job.config.out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError:  # the submitting machine's folder cannot be made here: keep the run in the worker's temp
        out = root.parent / "runs" / root.name / out.name
    changes["out"] = out
    return job.index, job.values, dataclasses.replace(job.config, **changes)


def run_shipped_point(job: ShippedJob, bundle: FileBundle) -> dict[str, Any]:
    """Run one shipped point on a worker (:func:`cosim.studies.sweep.pool.run_point` after localising)."""
    from cosim.studies.sweep.pool import _run_point

    try:
        root = materialise(bundle)
    except OSError as exc:
        return {"index": job.index, **job.values, "status": "failed",
                "error": f"the worker could not write the sweep's files to its temporary folder: {exc}"}
    return _run_point(localise(job, root))


def run_shipped_points(jobs: list[ShippedJob], bundle: FileBundle) -> list[dict[str, Any]]:
    """Run a batch of shipped points on a worker, one row each (:func:`run_shipped_point`)."""
    return [run_shipped_point(job, bundle) for job in jobs]

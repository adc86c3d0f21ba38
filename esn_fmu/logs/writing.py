"""Writing a run directory: the output located and prepared (an existing run replaced or
resumed, never a foreign one), each part written under a temporary name and renamed into place,
the manifest replaced atomically."""

from __future__ import annotations

import errno
import json
import logging
import os
import time
import uuid
from pathlib import Path
from typing import Any, Mapping

import pyarrow as pa
import pyarrow.parquet as pq

from ..digest import file_sha256
from ..errors import DataError, OutputError
from ..storage import Location, locate
from .layout import (
    MANIFEST,
    RUN_ID_KEY,
    _SEED_WRITER_OPTIONS,
    _log_writer_options,
    foreign_names,
    layout_of,
    own_names,
    part_name,
    table_schema,
)
from .manifest import read_manifest

logger = logging.getLogger("esn_fmu.logs")


def resolve_output(
    out: str | os.PathLike[str] | Location, storage_options: Mapping[str, Any] | None = None
) -> Location:
    """Where ``out`` will hold a run (:func:`esn_fmu.storage.locate` with ``write=True``): a
    local path made absolute with its links resolved, or an object-store prefix; an unknown
    scheme is an :class:`OutputError`."""
    location = locate(out, storage_options, write=True)
    location.check_container()  # a missing package (s3fs, gcsfs), bucket or credentials is said now
    return location


def prepare_output(
    out: str | os.PathLike[str] | Location, *, overwrite: bool = False, resume: bool = False
) -> Location:
    """Check that ``out`` can take a new run, before anything is written.

    ``out`` must not exist, unless ``overwrite`` (then it must be an esn-fmu run
    directory or empty, and it is removed) or ``resume`` (then it must be an
    esn-fmu run directory).  A local parent must exist and be writable; an object
    store's bucket must exist and answer.

    Raises
    ------
    OutputError
        Naming the path and what is wrong with it.
    """
    location = locate(out, write=True)
    if not location.is_local:
        location.check_container()
        exists = location.exists()
        if exists or resume:
            _check_existing(
                location,
                location.is_file(MANIFEST),
                location.is_empty(),
                overwrite=overwrite,
                resume=resume,
            )
        return location
    path = location.path
    if path.exists():
        if resume and (path / MANIFEST).is_file() and not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(
                f"--resume: cannot write the run directory {str(path)!r} (it is read-only)"
            )
        _check_existing(
            location,
            (path / MANIFEST).is_file(),
            path.is_dir() and not any(path.iterdir()),
            overwrite=overwrite,
            resume=resume,
            is_dir=path.is_dir(),
        )
        if resume:
            return location
    parent = path.absolute().parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(
            f"cannot write the output directory {str(path)!r}: {str(probe)!r} is not writable"
        )
    return location


def _check_existing(
    location: Location,
    is_run: bool,
    is_empty: bool,
    *,
    overwrite: bool,
    resume: bool,
    is_dir: bool = True,
) -> None:
    """What an existing ``--out`` may be: a run to resume, or a run or nothing to overwrite.  A
    run directory that holds anything esn-fmu did not write (a user's notes, a folder) is never
    overwritten."""
    shown = location.display()
    if resume:
        if not is_run:
            raise OutputError(
                f"--resume: {shown!r} is not an esn-fmu run directory (no {MANIFEST})"
            )
        return
    if not overwrite:
        raise OutputError(
            f"output directory {shown!r} already exists; pass --overwrite to replace it"
        )
    if not is_dir or not (is_run or is_empty):
        raise OutputError(
            f"refusing to overwrite {shown!r}: it is not an esn-fmu run directory (no {MANIFEST}) "
            "nor empty"
        )
    foreign = foreign_names(location)
    if foreign:
        listed = ", ".join(foreign[:5]) + (
            f" and {len(foreign) - 5} more" if len(foreign) > 5 else ""
        )
        raise OutputError(
            f"refusing to overwrite {shown!r}: it holds what esn-fmu did not write ({listed}); "
            "--overwrite deletes only a run's own files: move those elsewhere, or choose another "
            "--out"
        )


class _PartWriter:
    """One Parquet part, written to a staging file (a hidden name beside it, or a local temporary
    file for an object store) and put in place whole on :meth:`commit`."""

    def __init__(
        self,
        location: Location,
        name: str,
        schema: pa.Schema,
        metadata: dict[bytes, bytes],
        options: Mapping[str, Any],
    ) -> None:
        self.location = location
        self.name = name
        self.tmp = location.stage(name)
        try:
            self._writer = pq.ParquetWriter(self.tmp, schema.with_metadata(metadata), **options)
        except BaseException:
            if not location.is_local:
                self.tmp.unlink(missing_ok=True)
            raise

    rows = 0

    def write(self, table: pa.Table) -> None:
        try:
            self._writer.write_table(table)
        except OSError as exc:
            raise self._full(exc) from exc
        self.rows += table.num_rows

    def _full(self, exc: OSError) -> OSError:
        """A full disk (or a file-size limit) as an error that names the part; other errors as
        they are."""
        text = str(exc)
        if (
            exc.errno in (errno.ENOSPC, errno.EFBIG)
            or "No space left" in text
            or "File too large" in text
        ):
            where = (
                ""
                if self.location.is_local
                else (
                    f" (staged in this machine's temporary directory {str(self.tmp.parent)!r} "
                    "before its upload to "
                    f"{self.location.uri}: set TMPDIR to a disk with room)"
                )
            )
            return DataError(
                f"no space left on device writing {self.name}{where} ({text}); the parts written "
                "before are kept: free space, then 'esn-fmu run --resume' with the same settings"
            )
        return exc

    def commit(self) -> dict[str, Any]:
        """Close, sync and put the part in place; return what the manifest records of it."""
        try:
            self._writer.close()
        except OSError as exc:
            raise self._full(exc) from exc
        sha256 = file_sha256(self.tmp, sync=True)
        self.location.publish(self.tmp, self.name)
        return {"rows": self.rows, "sha256": sha256}

    def abort(self) -> None:
        try:
            self._writer.close()
        finally:
            self.tmp.unlink(missing_ok=True)


class RunDirectory:
    """Writes one run's dataset directory: parts per chunk of seeds and an atomic manifest.

    Use :func:`prepare_output` first; this class assumes the path was checked.
    """

    def __init__(self, path: str | os.PathLike[str] | Location, manifest: dict[str, Any]) -> None:
        self.location = locate(path)
        self.manifest = manifest
        self._metadata = {
            b"esn_fmu.config": json.dumps(manifest["config"]).encode(),
            b"esn_fmu.version": str(manifest["version"]).encode(),
        }
        if manifest.get("run_id"):  # every part says which run it belongs to; readers check it
            self._metadata[RUN_ID_KEY] = str(manifest["run_id"]).encode()
        if manifest.get("fmu_provenance") is not None:  # what identifies the FMU file that was run
            self._metadata[b"esn_fmu.fmu"] = json.dumps(manifest["fmu_provenance"]).encode()
        if manifest.get("scaling") is not None:  # plant units <-> the controller's normalised units
            self._metadata[b"esn_fmu.scaling"] = json.dumps(manifest["scaling"]).encode()

    PART_KEYS = ("config", "version", "run_id", "fmu_provenance", "scaling", "record", "signals")
    """What a part's writer needs of the manifest (its metadata, the log's columns and the signal
    layout)."""

    def for_parts(self) -> dict[str, Any]:
        """The manifest's part a chunk's task carries to the worker that writes its parts: not
        the seeds nor the parts recorded so far, so a task stays small at any seed count."""
        return {key: self.manifest[key] for key in self.PART_KEYS if key in self.manifest}

    @property
    def path(self) -> Path | str:
        """The run directory: a local path, or the object store's URI."""
        return self.location.path if self.location.is_local else self.location.uri

    @classmethod
    def create(
        cls,
        path: str | os.PathLike[str] | Location,
        manifest: dict[str, Any],
        *,
        overwrite: bool = False,
    ) -> "RunDirectory":
        location = locate(path)
        if overwrite and location.exists():
            if foreign_names(location):  # written there since prepare_output looked
                _check_existing(location, True, False, overwrite=True, resume=False)
            location.remove(own_names(location))
        location.create()
        run = cls(
            location, {"run_id": uuid.uuid4().hex, **manifest, "parts": {}, "status": "running"}
        )
        run.save()
        return run

    @classmethod
    def open(cls, path: str | os.PathLike[str] | Location) -> "RunDirectory":
        return cls(path, read_manifest(path))

    def save(self) -> None:
        self.location.write_bytes(
            MANIFEST, json.dumps(self.manifest, indent=1, sort_keys=True).encode()
        )

    def part(self, table: str, chunk: int) -> _PartWriter:
        schema = table_schema(table, self.manifest)
        options = (
            _SEED_WRITER_OPTIONS
            if table == "seeds"
            else _log_writer_options(schema, layout_of(self.manifest))
        )
        return _PartWriter(
            self.location,
            part_name(table, chunk),
            schema,
            {**(schema.metadata or {}), **self._metadata},
            options,
        )

    def write_whole(self, table: str, chunk: int, data: pa.Table) -> dict[str, Any]:
        writer = self.part(table, chunk)
        try:
            writer.write(data)
        except BaseException:
            writer.abort()
            raise
        return writer.commit()

    SAVE_SHARE = 0.05
    """The share of the coordinator's time that saving the manifest may take while a run goes on."""

    _next_save = 0.0

    def mark_part(self, chunk: int, record: dict[str, Any]) -> None:
        """Record a finished (or failed) chunk.  The manifest is saved now unless the last save
        was too recent: each save costs ``dt`` (it grows with the seeds: 2 MB at 100,000), so the
        next waits ``dt / SAVE_SHARE``; without that, a run of ``n`` chunks would write
        ``O(n^2)`` bytes.  :meth:`finish` always saves, so only a coordinator killed mid-run
        loses the last few records, and ``--resume`` runs those chunks again."""
        self.manifest["parts"][f"{chunk:05d}"] = record
        if time.monotonic() >= self._next_save:
            started = time.monotonic()
            self.save()
            self._next_save = time.monotonic() + (time.monotonic() - started) * (
                1 / self.SAVE_SHARE - 1
            )

    def finish(self, status: str, **extra: Any) -> None:
        self.manifest.update(status=status, **extra)
        self.save()


def remove_temporaries(path: str | os.PathLike[str] | Location, chunk: int | None = None) -> None:
    """Delete the half-written parts a crashed chunk (every chunk, for ``None``) left behind, and
    with ``None`` also a half-written manifest (their temporary names are this module's).  An
    object store holds none: its parts are staged in the writing process's temporary directory
    and appear whole or not at all."""
    location = locate(path)
    if not location.is_local:
        return
    pattern = "*" if chunk is None else f"{chunk:05d}"
    stale = list(location.path.glob(f"*/.part-{pattern}.parquet.tmp"))
    if chunk is None:
        stale += location.path.glob(f".{MANIFEST}.*.tmp")
    for file in stale:
        file.unlink(missing_ok=True)

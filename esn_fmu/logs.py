"""Parquet logs of a run: a dataset directory written part by part, read back with pandas.

Layout of a run directory::

    run.json              manifest: config, package version, seeds, parts, status
    log/part-00000.parquet    one row per (seed, k): seed, k, t, y_ref, y, y_meas, u, u_bar, u_f,
    u_b seeds/part-00000.parquet  one row per seed: drawn hyperparameters, diverged_at (null if
    finite) prior/part-00000.parquet  TESN only: the prior-phase rows (same columns as log/)
    identify/part-00000.parquet  --scaling identify only: the open-loop excitation (k, t, u, y)

Each part covers one chunk of seeds and is written as it runs, one row group
per block of steps, under a temporary name that is renamed into place when the
chunk is done, so a reader never sees half a part.  The manifest is replaced
atomically too.  Every part's schema metadata carries the run config as JSON
(``esn_fmu.config``) and the package version (``esn_fmu.version``); a scaled FMU plant's
parts also carry the scaling (``esn_fmu.scaling``, :mod:`esn_fmu.scaling`).
"""

from __future__ import annotations

import errno
import json
import logging
import os
import re
import time
import uuid
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .digest import file_sha256
from .errors import ConfigError, DataError, OutputError
from .hyper import HYPER_NAMES
from .signals import SISO, SignalLayout
from .state import ControllerState, check_saved
from .storage import Location, RunLock, locate

logger = logging.getLogger(__name__)

__all__ = [
    "LOG_COLUMNS",
    "layout_of",
    "RunDirectory",
    "read_log",
    "read_seeds",
    "read_prior",
    "read_identification",
    "read_manifest",
    "read_controller",
    "read_controllers",
    "prepare_output",
    "resolve_output",
    "RunLock",
    "check_part",
    "part_name",
    "part_path",
    "part_files",
    "part_filesystem",
    "is_run_directory",
    "own_names",
    "foreign_names",
    "run_status",
    "remove_temporaries",
]

MANIFEST = "run.json"
TABLES = ("log", "seeds", "prior", "identify", "controller")
"""The tables of a run directory, one folder of parts each."""
CONTROLLER_VERSION = 1
"""The version of the ``controller`` table's layout (its parts' ``esn_fmu.controller_version``
metadata)."""
_OWN_NAME = re.compile(
    rf"(?:{re.escape(MANIFEST)}|\.{re.escape(MANIFEST)}\.[^/]+\.tmp"
    rf"|(?:{'|'.join(TABLES)})/\.?part-\d{{5,}}\.parquet(?:\.tmp)?)"
)
"""Every name esn-fmu writes inside a run directory: the manifest, the parts and their temporary
names."""
RUN_ID_KEY = b"esn_fmu.run_id"
"""The Parquet metadata key of the run a part belongs to (the manifest's ``run_id``)."""
LOG_SCHEMA = SISO.log_schema()
"""A SISO run's log (:meth:`esn_fmu.signals.SignalLayout.log_schema` owns every run's)."""
LOG_COLUMNS = tuple(LOG_SCHEMA.names)
IDENTIFY_SCHEMA = pa.schema(
    [
        pa.field("k", pa.int64()),
        pa.field("t", pa.float64()),
        pa.field("u", pa.float64()),
        pa.field("y", pa.float64()),
    ]
)
"""``--scaling identify``'s excitation: the input applied at ``t`` and the output after it, plant
units."""
SEED_SCHEMA = pa.schema(
    [pa.field("seed", pa.int64())]
    + [pa.field(name, pa.float64()) for name in HYPER_NAMES]
    + [pa.field("diverged_at", pa.int64()), pa.field("events", pa.int64())]
)
_LOG_WRITER_OPTIONS: dict[str, Any] = {
    # lz4 after byte-stream splitting: 3 % more bytes than zstd for a quarter to a third less write
    # time
    # (the writer thread shares the cores with the kernel); reading takes about as long
    # (benchmarks/bench.py measures both)
    "compression": "lz4",
    # readers verify them: a flipped byte is an error, not a wrong value
    "write_page_checksum": True,
    # the index-like columns repeat and compress well as dictionaries; the noisy signals do not
    # (trying
    # dictionaries on them cost 4x the write time) and split into byte streams compress better
    "use_dictionary": ["seed", "k", "t"],
}
_SEED_WRITER_OPTIONS: dict[str, Any] = {"compression": "zstd", "write_page_checksum": True}


def _log_writer_options(schema: pa.Schema, layout: SignalLayout = SISO) -> dict[str, Any]:
    """The log's options: the reference's columns as dictionaries (with ``seed``, ``k``, ``t``),
    the signals' and the recorded float columns split into byte streams."""
    options = dict(_LOG_WRITER_OPTIONS)
    dictionary = [*options["use_dictionary"], *layout.reference_columns]
    options["use_dictionary"] = dictionary
    options["use_byte_stream_split"] = [
        f.name for f in schema if f.name not in dictionary and pa.types.is_floating(f.type)
    ]
    return options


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


def own_names(location: Location) -> list[str]:
    """The names inside a run directory that esn-fmu wrote (what ``--overwrite`` may delete)."""
    return [name for name in location.names() if _OWN_NAME.fullmatch(name)]


def foreign_names(location: Location) -> list[str]:
    """What a run directory holds that esn-fmu did not write: files, and locally any folder but a
    table's."""
    foreign = [name for name in location.names() if not _OWN_NAME.fullmatch(name)]
    if location.is_local and location.path.is_dir():
        root = location.path
        foreign += sorted(
            p.relative_to(root).as_posix() + "/"
            for p in root.rglob("*")
            if p.is_dir() and not p.is_symlink() and p.relative_to(root).as_posix() not in TABLES
        )
        foreign += sorted(
            p.relative_to(root).as_posix()
            for p in root.rglob("*")
            if p.is_symlink() or not (p.is_dir() or p.is_file())
        )  # links, sockets, fifos
    return sorted(set(foreign))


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


def arrow_type(dtype: Any) -> pa.DataType:
    """The Parquet column type of a recorded variable's numpy dtype (strings for ``object``)."""
    dtype = np.dtype(dtype)
    return pa.string() if dtype == np.dtype(object) else pa.from_numpy_dtype(dtype)


def log_schema(
    record: Sequence[dict[str, str]] | None = None, layout: SignalLayout = SISO
) -> pa.Schema:
    """The log's schema: the layout's columns and one column per recorded variable
    (``[{"name": ..., "type": arrow type name}, ...]``, as ``run.json`` lists them)."""
    schema = layout.log_schema()
    for column in record or ():
        if column["name"] in schema.names:
            raise ConfigError(
                f"recorded variable {column['name']!r}: the log has a column of that name already "
                f"({', '.join(schema.names)} are the controller's); record another variable, or "
                "map it as --output"
            )
        schema = schema.append(pa.field(column["name"], pa.type_for_alias(column["type"])))
    return schema


def block_table(
    seeds: np.ndarray,
    k0: int,
    y_ref: np.ndarray,
    signals: np.ndarray,
    layout: SignalLayout = SISO,
    step_size: float = 1.0,
    recorded: dict[str, np.ndarray] | None = None,
) -> pa.Table:
    """A log table for ``signals``, the kernel's output ``(n_seeds, layout.n_rows, n_steps)``, rows
    seed-major; ``y_ref`` is ``(n_steps,)`` for one output or ``(p, n_steps)``; ``recorded`` adds
    one column per recorded variable (each ``(n_seeds, n_steps)``)."""
    n_seeds, _, n = signals.shape
    k = np.arange(k0, k0 + n, dtype=np.int64)
    y_ref = np.asarray(y_ref).reshape(layout.p, n)
    columns: dict[str, np.ndarray] = {
        "seed": np.repeat(seeds.astype(np.int64), n),
        "k": np.tile(k, n_seeds),
        "t": np.tile(k * float(step_size), n_seeds),
    }
    for name, values in zip(layout.reference_columns, y_ref):
        columns[name] = np.tile(values, n_seeds)
    for name, values in layout.by_column(signals).items():
        columns[name] = values.ravel()
    schema = layout.log_schema()
    table = pa.Table.from_pydict({c: columns[c] for c in schema.names}, schema=schema)
    for name, values in (recorded or {}).items():
        table = table.append_column(
            pa.field(name, arrow_type(values.dtype)), pa.array(values.ravel())
        )
    return table


def identification_table(
    identification: dict[str, np.ndarray], start_time: float, step_size: float
) -> pa.Table:
    """``--scaling identify``'s excitation as its table: ``t_k = t_0 + k h``."""
    k = np.asarray(identification["k"], dtype=np.int64)
    return pa.table(
        {
            "k": k,
            "t": start_time + k * step_size,
            "u": identification["u"],
            "y": identification["y"],
        },
        schema=IDENTIFY_SCHEMA,
    )


def seed_table_arrow(frame: pd.DataFrame) -> pa.Table:
    return pa.Table.from_pandas(frame, schema=SEED_SCHEMA, preserve_index=False)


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


def read_manifest(
    path: str | os.PathLike[str] | Location,
    *,
    storage_options: Mapping[str, Any] | None = None,
    recover: str = (
        "the run cannot be read or resumed from it; run again with --overwrite (its Parquet parts "
        "are plain files that pandas still reads)"
    ),
) -> dict[str, Any]:
    """The run's manifest (``run.json``): config, version, seeds, parts and status.

    ``path`` is a run directory or an object-store URI (``s3://bucket/runs/r1``, opened with
    ``storage_options`` as pandas does).  A manifest that cannot be read, or is not the shape
    esn-fmu writes, is a :class:`~esn_fmu.errors.DataError` that says how to recover
    (``recover``: the advice for the caller's use of the run).
    """
    location = locate(path, storage_options)
    file = location.display(MANIFEST)
    if not location.is_file(MANIFEST):
        raise OutputError(f"{str(path)!r} is not an esn-fmu run directory (no {MANIFEST})")
    try:
        manifest = json.loads(location.read_bytes(MANIFEST).decode())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{file} is damaged ({exc}): {recover}") from None
    if not isinstance(manifest, dict):
        raise DataError(f"{file} is damaged (a {type(manifest).__name__}, not a table): {recover}")
    problem = manifest_problem(manifest)
    if problem is not None:
        raise DataError(f"{file} is damaged ({problem}): {recover}")
    _warn_if_newer(file, manifest.get("version"))
    return manifest


PART_STATUSES = ("complete", "failed", "crashed")
"""What a chunk's record may say: its parts are whole (``complete``), hold the rows up to a
plant's failure (``failed``), or were never written (``crashed``)."""


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _ints(value: Any) -> bool:
    return isinstance(value, list) and all(_is_int(v) for v in value)


def manifest_problem(manifest: Any) -> str | None:
    """What makes ``manifest`` not one esn-fmu wrote, or ``None``: the kinds of its fields, chunk
    keys that are chunks of this run, each chunk's seeds the run's seeds in its chunking, each
    part's files, and a run said to be complete having every chunk complete (a hand-edited record
    must not make a reader skip or repeat rows)."""
    for key, kind in (("parts", dict), ("seeds", list), ("config", dict)):
        if not isinstance(manifest.get(key), kind):
            return f"{key!r} is {manifest.get(key)!r}, not a {kind.__name__}"
    seeds = manifest["seeds"]
    if not _ints(seeds) or len(set(seeds)) != len(seeds):
        return "'seeds' is not a list of distinct integers"
    chunk_size, n_chunks = manifest.get("chunk_size"), manifest.get("n_chunks")
    for key, value in (("chunk_size", chunk_size), ("n_chunks", n_chunks)):
        if value is not None and not (_is_int(value) and value >= 1):
            return f"{key!r} is {value!r}, not an integer >= 1"
    record_columns = manifest.get("record")
    if record_columns is not None and not (
        isinstance(record_columns, list)
        and all(
            isinstance(c, dict)
            and isinstance(c.get("name"), str)
            and isinstance(c.get("type"), str)
            for c in record_columns
        )
    ):
        return f"'record' is {record_columns!r}, not a list of columns"
    signals = manifest.get("signals")
    if signals is not None:
        try:
            SignalLayout.of_record(signals)
        except (ConfigError, KeyError, TypeError):
            return f"'signals' is {signals!r}, not a layout of named inputs and outputs"
    for chunk, record in manifest["parts"].items():
        if not isinstance(record, dict):
            return f"part {chunk!r} is {record!r}"
        if not (re.fullmatch(r"\d{5,}", chunk) and f"{int(chunk):05d}" == chunk):
            return f"part {chunk!r} is not a chunk number (00000, 00001, ...)"
        if n_chunks is not None and int(chunk) >= n_chunks:
            return f"part {chunk!r}: the run has {n_chunks} chunks"
        if record.get("status") not in PART_STATUSES:
            return (
                f"part {chunk!r} has status {record.get('status')!r}, not one of "
                f"{', '.join(PART_STATUSES)}"
            )
        if "seeds" in record:
            if not _ints(record["seeds"]):
                return f"part {chunk!r}: its seeds {record['seeds']!r} are not a list of integers"
            if (
                chunk_size is not None
                and record["seeds"] != seeds[int(chunk) * chunk_size :][:chunk_size]
            ):
                return f"part {chunk!r}: its seeds are not the run's chunk {int(chunk)}"
        files = record.get("files", {})
        if not isinstance(files, dict):
            return f"part {chunk!r}: its files {files!r} are not a table"
        for table, entry in files.items():
            if (
                table not in TABLES
                or not isinstance(entry, dict)
                or not _is_int(entry.get("rows"))
                or entry["rows"] < 0
                or not isinstance(entry.get("sha256"), str)
            ):
                return f"part {chunk!r}: its file {table!r} is {entry!r}"
    if manifest.get("status") == "complete" and n_chunks is not None:
        missing = [
            c
            for c in range(n_chunks)
            if manifest["parts"].get(f"{c:05d}", {}).get("status") != "complete"
        ]
        if missing:
            return (
                f"the run is said to be complete, but chunk(s) {', '.join(map(str, missing[:5]))} "
                "have no "
                "complete part"
            )
    return None


def _version_tuple(text: Any) -> tuple[int, ...] | None:
    try:
        return tuple(int(part) for part in str(text).split("+")[0].split(".")[:3])
    except ValueError:
        return None


def _warn_if_newer(file: str, version: Any) -> None:
    from ._version import __version__

    theirs, ours = _version_tuple(version), _version_tuple(__version__)
    if theirs is not None and ours is not None and theirs > ours:
        logger.warning(
            "%s was written by esn-fmu %s, newer than this esn-fmu %s: it is read as this version "
            "understands it; upgrade esn-fmu if anything looks wrong",
            file,
            version,
            __version__,
        )


def part_name(table: str, chunk: str | int) -> str:
    """The name of the part of ``table`` (``log``, ``seeds``, ``prior``, ``identify``) for
    ``chunk`` inside a run directory: the layout's one owner."""
    return f"{table}/part-{int(chunk):05d}.parquet"


def part_path(path: str | os.PathLike[str], table: str, chunk: str | int) -> Path:
    """Where the part of ``table`` for ``chunk`` lives in a local run directory."""
    return Path(path) / part_name(table, chunk)


def layout_of(manifest: Mapping[str, Any]) -> SignalLayout:
    """The signal layout a run's ``run.json`` records (SISO for a run that records none)."""
    return SignalLayout.of_record(manifest.get("signals"))


def table_schema(table: str, manifest: Mapping[str, Any]) -> pa.Schema:
    """The schema of a run's ``table``, as its ``run.json`` says: the log's of the run's signal
    layout with the ``record`` columns it lists; the controller's with the reservoir and tap sizes
    of the run's ``config``."""
    if table == "controller":
        ctrl = (manifest.get("config") or {}).get("controller") or {}
        layout = layout_of(manifest)
        return controller_schema(
            int(ctrl.get("reservoir_size", 50)), int(ctrl.get("tap_size", 5)), layout.m, layout.p
        )
    if table == "seeds":
        return SEED_SCHEMA
    if table == "identify":
        return IDENTIFY_SCHEMA
    layout = layout_of(manifest)
    return log_schema(manifest.get("record") if table == "log" else None, layout)


def controller_schema(r: int, delta: int, m: int = 1, p: int = 1) -> pa.Schema:
    """The ``controller`` table of a run whose controllers have reservoir size ``r``, tap size
    ``delta``, ``m`` inputs and ``p`` outputs: one row per seed and saved step, every array of
    :meth:`esn_fmu.state.ControllerState.arrays` as a column (a fixed-size list, row-major, where
    it is not a number), the plant's state and the noise stream's."""
    fields = [pa.field("seed", pa.int64()), pa.field("step", pa.int64())]
    for name, values in ControllerState.zeros(0, r, delta, m, p).arrays().items():
        size = int(np.prod(values.shape[1:]))
        kind = pa.int64() if values.dtype.kind == "i" else pa.float64()
        fields.append(pa.field(name, pa.list_(kind, size) if values.ndim > 1 else kind))
    fields += [
        pa.field("plant_state", pa.list_(pa.float64())),
        pa.field("noise_state", pa.string()),
    ]
    return pa.schema(
        fields, metadata={b"esn_fmu.controller_version": str(CONTROLLER_VERSION).encode()}
    )


def controller_table(
    seeds: np.ndarray, step: int, saved: Mapping[str, Any], schema: pa.Schema
) -> pa.Table:
    """One row per seed of a saved state (:meth:`esn_fmu.simulation.Simulation.saved`) after
    ``step`` steps."""
    n = len(seeds)
    columns: dict[str, pa.Array] = {
        "seed": pa.array(np.asarray(seeds, dtype=np.int64)),
        "step": pa.array(np.full(n, step, dtype=np.int64)),
    }
    for name, values in saved["controller"].items():
        kind = schema.field(name).type
        if values.ndim > 1:  # one fixed-size list per seed
            flat = np.ascontiguousarray(values).reshape(n, -1).ravel()
            columns[name] = pa.FixedSizeListArray.from_arrays(
                pa.array(flat, kind.value_type), kind.list_size
            )
        else:
            columns[name] = pa.array(values, kind)
    plant = saved.get("plant")
    columns["plant_state"] = pa.array(
        [None] * n if plant is None else [list(map(float, row)) for row in plant],
        pa.list_(pa.float64()),
    )
    columns["noise_state"] = pa.array([json.dumps(state) for state in saved["noise"]], pa.string())
    return pa.table(columns, schema=schema)


_NULLABLE = {"diverged_at", "events", "plant_state"}
"""The only columns that hold nulls (a seed that stayed finite; a plant without events; a plant
that cannot hand its state over)."""


def _schema_problem(meta: pq.FileMetaData, expected: pa.Schema, steps: int | None) -> str | None:
    """Whether a part's footer disagrees with its table's schema: other columns or types, nulls
    where esn-fmu writes none, steps outside ``0 .. steps - 1`` (from the row groups'
    statistics)."""
    found = meta.schema.to_arrow_schema()
    if found.names != expected.names:
        return f"has the columns {found.names}, not the run's {expected.names}"
    for field in expected:
        if not found.field(field.name).type.equals(field.type):
            return f"has {field.name!r} as {found.field(field.name).type}, not {field.type}"
    k = expected.names.index("k") if "k" in expected.names else None
    for g in range(meta.num_row_groups):
        group = meta.row_group(g)
        for j, name in enumerate(expected.names):
            stats = group.column(j).statistics
            if stats is not None and stats.null_count and name not in _NULLABLE:
                return f"has nulls in {name!r}"
        stats = group.column(k).statistics if k is not None else None
        if (
            stats is not None
            and stats.has_min_max
            and steps is not None
            and (stats.min < 0 or stats.max >= steps)
        ):
            return f"holds steps {stats.min}..{stats.max}, the run has steps 0..{steps - 1}"
    return None


def check_part(
    path: str | os.PathLike[str] | Location,
    table: str,
    chunk: str,
    record: dict[str, Any],
    *,
    content: bool = False,
    manifest: Mapping[str, Any] | None = None,
) -> str | None:
    """What is wrong with a recorded part, or ``None``: missing, another row count, another run's
    (the ``manifest``'s ``run_id``, from the part's metadata), seeds outside the chunk's,
    columns, types, nulls or steps that are not the run's (from the footer and its statistics),
    (``content``) another hash.  Everything but the hash comes from the part's footer, so every
    read can afford it."""
    manifest = manifest or {}
    run_id = manifest.get("run_id")
    expected = (record.get("files") or {}).get(table)
    if expected is None:
        return None  # written before esn-fmu recorded parts, or a table this chunk does not have
    location = locate(path)
    name = part_name(table, chunk)
    if not location.is_file(name):
        return f"{name} is missing"
    try:
        where, filesystem = location.arrow(name)
        meta = pq.read_metadata(where, filesystem=filesystem)
    except (OSError, pa.ArrowException) as exc:
        return f"{name} cannot be read ({exc})"
    rows = meta.num_rows
    if rows != expected["rows"]:
        return f"{name} has {rows} rows, {expected['rows']} were written (truncated or replaced)"
    if run_id is not None:
        theirs = (meta.metadata or {}).get(RUN_ID_KEY, b"").decode(errors="replace")
        if theirs != run_id:
            return (
                f"{name} belongs to another run ({theirs or 'no run id'}, this run is "
                f"{run_id}): copied or replaced"
            )
    problem = _seeds_outside(meta, record.get("seeds"))
    if problem is not None:
        return f"{name} {problem}: copied or replaced"
    steps = manifest.get("end_step", (manifest.get("config") or {}).get("steps"))
    if table in ("identify", "controller"):
        steps = None
    elif table == "prior":
        steps = (
            ((manifest.get("config") or {}).get("controller") or {}).get("prior", {}).get("steps")
        )
    problem = _schema_problem(
        meta,
        table_schema(table, manifest),
        steps if _is_int(steps) else None,
    )
    if problem is not None:
        return f"{name} {problem}: changed after it was written"
    if content:
        if location.sha256(name) != expected["sha256"]:
            return f"{name} does not have the content that was written (sha256 differs)"
    return None


def _seeds_outside(meta: pq.FileMetaData, seeds: list[int] | None) -> str | None:
    """Whether a part's ``seed`` column (its row groups' statistics) strays outside its chunk's
    seeds."""
    if not seeds or meta.num_rows == 0:
        return None
    column = meta.schema.names.index("seed") if "seed" in meta.schema.names else None
    if column is None:
        return "has no seed column"
    lo, hi = min(seeds), max(seeds)
    for g in range(meta.num_row_groups):
        stats = meta.row_group(g).column(column).statistics
        if stats is not None and stats.has_min_max and (stats.min < lo or stats.max > hi):
            return f"holds seeds {stats.min}..{stats.max}, its chunk has seeds {lo}..{hi}"
    return None


def is_run_directory(
    path: str | os.PathLike[str] | Location, *, storage_options: Mapping[str, Any] | None = None
) -> bool:
    """Whether ``path`` holds an esn-fmu run (its manifest)."""
    return locate(path, storage_options).is_file(MANIFEST)


def run_status(
    path: str | os.PathLike[str] | Location, *, storage_options: Mapping[str, Any] | None = None
) -> str | None:
    """A run directory's status as its manifest says it (``complete``, ``incomplete``,
    ``running``), or ``None`` if it is no run directory; a damaged manifest is a
    :class:`DataError`."""
    location = locate(path, storage_options)
    if not is_run_directory(location):
        return None
    return str(read_manifest(location).get("status"))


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


def part_files(
    path: str | os.PathLike[str] | Location,
    table: str,
    *,
    storage_options: Mapping[str, Any] | None = None,
) -> list[str]:
    """The readable parts of ``table`` of a run, in chunk order (checked: a missing or cut part
    is an error); local paths, or the object store's keys (open them with
    :func:`part_filesystem`)."""
    return _part_files(locate(path, storage_options), table)


def part_filesystem(
    path: str | os.PathLike[str] | Location, *, storage_options: Mapping[str, Any] | None = None
) -> Any:
    """The filesystem :func:`part_files`' names are in (``None``: local), as pyarrow takes it."""
    return locate(path, storage_options).arrow("")[1]


def _part_files(
    location: Location,
    table: str,
    seeds: Iterable[int] | None = None,
    manifest: Mapping[str, Any] | None = None,
) -> list[str]:
    """The parts of ``table`` to read, checked (with ``seeds``, only the parts of the chunks
    holding one of them, as the manifest says: a few seeds of a 2,000-part run on a store cost a
    few parts' footers, not 2,000)."""
    manifest = read_manifest(location) if manifest is None else manifest
    readable = [r for r in manifest["parts"].values() if r.get("status") in ("complete", "failed")]
    if manifest.get("status") != "complete" and table in ("log", "seeds"):
        logger.warning(
            "run %s is %s: %d of its %d seeds have parts to read",
            location.display(),
            manifest.get("status"),
            sum(len(r.get("seeds", ())) for r in readable),
            len(manifest["seeds"]),
        )
    wanted = None if seeds is None else set(seeds)
    files = []
    for chunk, record in sorted(manifest["parts"].items()):
        if record.get("status") not in (
            "complete",
            "failed",
        ):  # a crashed chunk wrote nothing readable
            continue
        if wanted is not None and "seeds" in record and wanted.isdisjoint(record["seeds"]):
            continue
        problem = check_part(location, table, chunk, record, manifest=manifest)
        if problem is not None:
            raise DataError(
                f"run {str(location)!r}: {problem}; 'esn-fmu run --resume' with the same settings "
                "re-runs its chunk"
            )
        if (record.get("files") or {}).get(table) is not None or location.is_file(
            part_name(table, chunk)
        ):
            files.append(location.arrow(part_name(table, chunk))[0])
    return files


def _dataset(
    location: Location,
    table: str,
    seeds: Iterable[int] | None = None,
    manifest: Mapping[str, Any] | None = None,
) -> ds.Dataset | None:
    files = _part_files(location, table, seeds, manifest)
    if not files:
        return None
    verify = ds.ParquetFileFormat(
        default_fragment_scan_options=ds.ParquetFragmentScanOptions(page_checksum_verification=True)
    )
    return ds.dataset(files, format=verify, filesystem=location.arrow("")[1])


def _read(
    path: str | os.PathLike[str] | Location,
    table: str,
    *,
    seeds: Iterable[int] | None,
    steps: tuple[int, int] | None,
    columns: Sequence[str] | None,
    storage_options: Mapping[str, Any] | None,
) -> pd.DataFrame:
    """Read ``table`` of a run; a signal's name in ``columns`` stands for all its elements'
    columns (the run's signal layout)."""
    seeds = None if seeds is None else [int(s) for s in seeds]
    location = locate(path, storage_options)
    manifest = read_manifest(location)
    schema = table_schema(table, manifest)
    if columns is not None and table in ("log", "prior"):
        columns = layout_of(manifest).expand(columns)
    data = _dataset(location, table, seeds, manifest)
    if data is None:
        return schema.empty_table().to_pandas()
    if columns is not None:
        unknown = [c for c in columns if c not in data.schema.names]
        if unknown:
            raise ConfigError(
                f"columns {unknown} are not in the {table} table; it has {data.schema.names}"
            )
    expr = None
    if seeds is not None:
        expr = ds.field("seed").isin(pa.array(seeds, pa.int64()))
    if steps is not None:
        lo, hi = steps
        window = (ds.field("k") >= lo) & (ds.field("k") < hi)
        expr = window if expr is None else expr & window
    cols = (
        None
        if columns is None
        else list(dict.fromkeys(["seed", *(["k"] if "k" in schema.names else []), *columns]))
    )
    try:
        frame = data.to_table(columns=cols, filter=expr).to_pandas()
    except (
        OSError,
        pa.ArrowException,
    ) as exc:  # a page checksum mismatch names no file: name the run
        raise DataError(
            f"run {str(path)!r}: a {table} part is corrupt ({exc}); 'esn-fmu run --resume' re-runs "
            "the chunks whose parts do not have the content that was written"
        ) from None
    order = [c for c in ("seed", "k") if c in frame.columns]
    frame = frame.sort_values(order, kind="stable").reset_index(drop=True)
    keys = [frame[c].to_numpy() for c in order]
    if (
        keys
        and len(frame) > 1
        and np.logical_and.reduce([key[1:] == key[:-1] for key in keys]).any()
    ):
        raise DataError(
            f"run {str(path)!r}: a {table} part repeats rows (the same {' and '.join(order)}): it "
            "was "
            "changed after it was written; 'esn-fmu run --resume' re-runs the chunks whose parts "
            "do not "
            "have the content that was written"
        )
    return frame


def read_log(
    path: str | os.PathLike[str] | Location,
    *,
    seeds: Iterable[int] | None = None,
    steps: tuple[int, int] | None = None,
    columns: Sequence[str] | None = None,
    storage_options: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """Read a run's log as a long DataFrame, sorted by ``(seed, k)``.

    Parameters
    ----------
    path
        The run directory: a local path, ``file://``, or an object store's URI
        (``s3://bucket/runs/r1``).
    seeds
        Only these seeds (row groups of other seeds are skipped on disk).
    steps
        ``(start, stop)``: only steps ``start <= k < stop``.
    columns
        Only these columns (``seed`` and ``k`` are always included); a signal's name (``y``)
        stands for every element's column of a plant with several outputs (``y[h1]``, ``y[h2]``;
        ``docs/logs.md``).
    storage_options
        For a URI: what fsspec opens the store with (pandas' convention), e.g.
        ``{"endpoint_url": "http://localhost:9000"}``; credentials also come from the environment.
    """
    return _read(
        path,
        "log",
        seeds=seeds,
        steps=steps,
        columns=columns,
        storage_options=storage_options,
    )


def read_prior(
    path: str | os.PathLike[str] | Location,
    *,
    seeds: Iterable[int] | None = None,
    columns: Sequence[str] | None = None,
    storage_options: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """TESN's prior-phase rows (empty for other methods)."""
    return _read(
        path,
        "prior",
        seeds=seeds,
        steps=None,
        columns=columns,
        storage_options=storage_options,
    )


def read_identification(
    path: str | os.PathLike[str] | Location, *, storage_options: Mapping[str, Any] | None = None
) -> pd.DataFrame:
    """``--scaling identify``'s open-loop excitation (``k, t, u, y`` in the plant's units; empty
    without one)."""
    frame = _read(
        path,
        "identify",
        seeds=None,
        steps=None,
        columns=None,
        storage_options=storage_options,
    )
    return frame.sort_values("k", kind="stable").reset_index(drop=True)


def read_controllers(
    path: str | os.PathLike[str] | Location,
    seeds: Sequence[int],
    *,
    step: int | None = None,
    storage_options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The saved controllers of ``seeds`` (in that order, a seed may repeat) after ``step`` steps
    (``None``: the last saved): every array of :meth:`esn_fmu.state.ControllerState.arrays` with
    the batch axis first, ``step``, ``plant_state`` (``(n, n_state)``, rows zero-padded to the
    longest, or ``None`` if the plant could not hand its state over) and ``noise_state`` (one
    dict per seed).  A seed or step the run did not save is a :class:`ConfigError` naming what it
    has."""
    location = locate(path, storage_options)
    manifest = read_manifest(location)
    wanted = sorted({int(s) for s in seeds})
    data = _dataset(location, "controller", wanted)
    try:
        table = (
            None
            if data is None
            else data.to_table(filter=ds.field("seed").isin(pa.array(wanted, pa.int64())))
        )
    except (OSError, pa.ArrowException) as exc:  # a part changed after its run wrote it
        raise ConfigError(
            f"run {location.display()!r}: its saved controllers cannot be read ({exc}): the run "
            "was damaged after it was written; run it again to save them"
        ) from None
    if table is None or table.num_rows == 0:
        if not any("controller" in (r.get("files") or {}) for r in manifest["parts"].values()):
            raise ConfigError(
                f"run {location.display()!r} saved no controller state (it was written by an "
                "esn-fmu "
                "that did not save it, or none of its chunks completed)"
            )
        raise ConfigError(
            f"run {location.display()!r} saved no controller of seed(s) {wanted[:5]}; it has seeds "
            f"{manifest['seeds'][:5]}{' ...' if len(manifest['seeds']) > 5 else ''}"
        )
    seed_col, step_col = table.column("seed").to_numpy(), table.column("step").to_numpy()
    if step is None:
        last = {int(s): int(step_col[seed_col == s].max()) for s in np.unique(seed_col)}
        pick = {
            s: int(np.flatnonzero((seed_col == s) & (step_col == k))[0]) for s, k in last.items()
        }
    else:
        pick = {int(s): int(i) for i, (s, k) in enumerate(zip(seed_col, step_col)) if k == step}
    missing = [s for s in wanted if s not in pick]
    if missing:
        steps = sorted({int(k) for s, k in zip(seed_col, step_col) if s in missing})
        raise ConfigError(
            f"run {location.display()!r} saved no controller of seed {missing[0]}"
            + (f" at step {step}; it saved steps {steps}" if step is not None else "")
        )
    where = f"run {location.display()!r}"
    for fragment in data.get_fragments():
        version = (fragment.physical_schema.metadata or {}).get(b"esn_fmu.controller_version")
        if version != str(CONTROLLER_VERSION).encode():
            raise ConfigError(
                f"{where}: {fragment.path.rsplit('/', 1)[-1]} holds a controller table of "
                f"version {(version or b'(none)').decode(errors='replace')!r}; this esn-fmu reads "
                f"version {CONTROLLER_VERSION}"
            )
    order = np.array([pick[int(s)] for s in seeds])
    schema = table_schema("controller", manifest)
    shapes = _controller_shapes(manifest)
    out: dict[str, Any] = {"step": step_col[order]}
    for name, shape in shapes.items():
        column = table.column(name).combine_chunks()
        values = (
            column.flatten().to_numpy()
            if pa.types.is_fixed_size_list(schema.field(name).type)
            else column.to_numpy()
        )
        out[name] = values.reshape(table.num_rows, *shape)[order]
    plant = table.column("plant_state").to_pylist()
    if any(plant[i] is None for i in order):
        out["plant_state"] = None
    else:  # rows saved by other chunks may differ in length (an FMU's state): zero-padded
        width = max(len(plant[i]) for i in order)
        out["plant_state"] = np.array([plant[i] + [0.0] * (width - len(plant[i])) for i in order])
    noise = table.column("noise_state").to_pylist()
    try:
        out["noise_state"] = [json.loads(noise[i]) for i in order]
    except (TypeError, ValueError):
        out["noise_state"] = None
    if out["noise_state"] is None or not all(_is_noise_state(n) for n in out["noise_state"]):
        raise ConfigError(
            f"{where}: a saved noise stream's state is damaged (not the state of numpy's PCG64); "
            "run the saved run again"
        )
    check_saved({name: out[name] for name in shapes}, [int(s) for s in seeds], where)
    return out


def _is_noise_state(state: Any) -> bool:
    """Whether ``state`` is what numpy's PCG64 ``bit_generator.state`` gives (what a run saves)."""
    if not (isinstance(state, dict) and state.get("bit_generator") == "PCG64"):
        return False
    inner = state.get("state")
    return (
        isinstance(inner, dict)
        and all(isinstance(inner.get(k), int) and inner[k] >= 0 for k in ("state", "inc"))
        and state.get("has_uint32") in (0, 1)
        and isinstance(state.get("uinteger"), int)
    )


def _controller_shapes(manifest: Mapping[str, Any]) -> dict[str, tuple[int, ...]]:
    ctrl = manifest["config"].get("controller") or {}
    layout = layout_of(manifest)
    return ControllerState.saved_shapes(
        int(ctrl.get("reservoir_size", 50)), int(ctrl.get("tap_size", 5)), layout.m, layout.p
    )


def read_controller(
    path: str | os.PathLike[str] | Location,
    seed: int,
    step: int | None = None,
    *,
    storage_options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Seed ``seed``'s saved controller as named arrays (``step=None``: at the end of the run).

    The readout ``w_out`` ``(r,)``, the RLS matrix as stored (``P``, its pending update ``q`` and
    scale ``p_scale``: the matrix is ``p_scale * (P - q q^T)``), the reservoir states ``x_c``,
    ``x_l``, the windows ``y_window``, ``u_window`` ``(delta,)``, ``W_rT``, ``W_inT`` and the gains,
    in the controller's normalised units; ``step`` is the number of closed-loop steps it had taken.

    Examples
    --------
    >>> import tempfile
    >>> from esn_fmu import RunConfig, run
    >>> out = Path(tempfile.mkdtemp()) / "r"
    >>> _ = run(RunConfig(method="esn+fb", steps=100), [0, 1], out)
    >>> saved = read_controller(out, seed=1)
    >>> int(saved["step"]), saved["w_out"].shape, saved["P"].shape
    (100, (50,), (50, 50))
    """
    batch = read_controllers(path, [seed], step=step, storage_options=storage_options)
    return {name: None if values is None else values[0] for name, values in batch.items()}


def read_seeds(
    path: str | os.PathLike[str] | Location, *, storage_options: Mapping[str, Any] | None = None
) -> pd.DataFrame:
    """One row per seed: drawn hyperparameters, ``diverged_at`` (``<NA>`` if the seed stayed
    finite) and ``events`` (time, state and step events of a model-exchange FMU plant; ``<NA>``
    for other plants)."""
    frame = _read(
        path,
        "seeds",
        seeds=None,
        steps=None,
        columns=None,
        storage_options=storage_options,
    )
    frame["diverged_at"] = frame["diverged_at"].astype("Int64")
    if "events" in frame:
        frame["events"] = frame["events"].astype("Int64")
    return frame

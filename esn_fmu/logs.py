"""Parquet logs of a run: a dataset directory written part by part, read back with pandas.

Layout of a run directory::

    run.json              manifest: config, package version, seeds, parts, status
    log/part-00000.parquet    one row per (seed, k): seed, k, t, y_ref, y, y_meas, u, u_bar, u_f, u_b
    seeds/part-00000.parquet  one row per seed: drawn hyperparameters, diverged_at (null if finite)
    prior/part-00000.parquet  TESN only: the prior-phase rows (same columns as log/)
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
import hashlib
import json
import logging
import os
import re
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .digest import file_sha256

logger = logging.getLogger(__name__)
from .errors import ConfigError, DataError, OutputError
from .hyper import HYPER_NAMES

__all__ = [
    "LOG_COLUMNS",
    "RunDirectory",
    "read_log",
    "read_seeds",
    "read_prior",
    "read_identification",
    "read_manifest",
    "prepare_output",
    "resolve_output",
    "RunLock",
    "check_part",
    "part_path",
    "part_files",
    "is_run_directory",
    "run_status",
    "remove_temporaries",
]

MANIFEST = "run.json"
RUN_ID_KEY = b"esn_fmu.run_id"
"""The Parquet metadata key of the run a part belongs to (the manifest's ``run_id``)."""
LOG_COLUMNS = ("seed", "k", "t", "y_ref", "y", "y_meas", "u", "u_bar", "u_f", "u_b")
_FLOAT_COLUMNS = LOG_COLUMNS[2:]
LOG_SCHEMA = pa.schema(
    [pa.field("seed", pa.int64()), pa.field("k", pa.int64())] + [pa.field(c, pa.float64()) for c in _FLOAT_COLUMNS]
)
IDENTIFY_SCHEMA = pa.schema([pa.field("k", pa.int64()), pa.field("t", pa.float64()), pa.field("u", pa.float64()),
                             pa.field("y", pa.float64())])
"""``--scaling identify``'s excitation: the input applied at ``t`` and the output after it, plant units."""
SEED_SCHEMA = pa.schema(
    [pa.field("seed", pa.int64())] + [pa.field(name, pa.float64()) for name in HYPER_NAMES]
    + [pa.field("diverged_at", pa.int64()), pa.field("events", pa.int64())]
)
_LOG_WRITER_OPTIONS: dict[str, Any] = {
    # lz4 after byte-stream splitting: 3 % more bytes than zstd for a quarter to a third less write time
    # (the writer thread shares the cores with the kernel); reading takes about as long
    # (benchmarks/bench.py measures both)
    "compression": "lz4",
    "write_page_checksum": True,  # readers verify them: a flipped byte is an error, not a wrong value
    # the index-like columns repeat and compress well as dictionaries; the noisy signals do not (trying
    # dictionaries on them cost 4x the write time) and split into byte streams compress better
    "use_dictionary": ["seed", "k", "t", "y_ref"],
    "use_byte_stream_split": [c for c in _FLOAT_COLUMNS if c not in ("t", "y_ref")],
}
_SEED_WRITER_OPTIONS: dict[str, Any] = {"compression": "zstd", "write_page_checksum": True}


def _log_writer_options(schema: pa.Schema) -> dict[str, Any]:
    """The log's options; recorded float columns are split into byte streams like the signals."""
    extra = [f.name for f in schema if f.name not in LOG_COLUMNS and pa.types.is_floating(f.type)]
    options = dict(_LOG_WRITER_OPTIONS)
    options["use_byte_stream_split"] = [*_LOG_WRITER_OPTIONS["use_byte_stream_split"], *extra]
    return options


class RunLock:
    """One writer per run directory: an advisory lock beside it, held for the whole run.

    The lock file ``.<name>.lock`` sits next to the directory (so ``--overwrite`` can
    delete the directory while holding it) and holds the holder's pid.  The kernel
    releases the lock when its process dies, so a stale file from a dead process
    is simply taken over.
    """

    def __init__(self, out: str | os.PathLike[str]) -> None:
        out = Path(out)
        name = f".{out.name}.lock"
        if len(os.fsencode(name)) > NAME_MAX:  # a legal directory name of 250+ bytes: its lock by its hash
            name = f".{hashlib.sha256(os.fsencode(out.name)).hexdigest()[:32]}.lock"
        self.path = out.parent / name
        self.out = out
        self._fd: int | None = None

    def acquire(self) -> "RunLock":
        import fcntl

        if not self.path.parent.is_dir():
            return self  # prepare_output says what is wrong with the parent
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as exc:
                raise OutputError(f"cannot lock {str(self.out)!r}: {exc.strerror} creating {self.path}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise OutputError(f"{str(self.out)!r} is being written by another esn-fmu process (pid {holder}); "
                                  "wait for it to finish, or choose another --out") from None
            try:  # the file may have been unlinked by its last holder between our open and our lock
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            try:
                self.path.unlink()
            except FileNotFoundError:
                pass
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


NAME_MAX = 255
"""Bytes in one path component (Linux, macOS)."""


def resolve_output(out: str | os.PathLike[str]) -> Path:
    """``out`` as the absolute path it names, symbolic links resolved: what is locked, written and deleted is
    that directory, whatever the link or the working directory becomes later.  A link loop, a path through
    one, or a path too long for the system is an :class:`OutputError`."""
    text = os.fspath(out)
    # a URI (a Path collapses its "//", so "s3:/x" is one too; a drive letter "C:" is not, its scheme is one letter)
    scheme = re.match(r"^([A-Za-z][A-Za-z0-9+.-]+):/", str(text))
    if scheme is not None:  # a URI: file:// is a local path; any other scheme must never become a local folder
        if scheme.group(1).lower() != "file":
            raise OutputError(f"cannot write a run to {str(text)!r}: esn-fmu writes runs to local paths and "
                              f"file:// URIs; {scheme.group(1)}:// (object storage) is not supported yet")
        from urllib.parse import unquote, urlparse

        parsed = urlparse(str(text))
        if parsed.netloc not in ("", "localhost"):
            raise OutputError(f"cannot write a run to {str(text)!r}: a file:// URI names a local path "
                              "(file:///abs/path), not a host")
        text = unquote(parsed.path)
    try:
        resolved = Path(text).expanduser().resolve(strict=False)
    except (RuntimeError, OSError) as exc:  # RuntimeError: a symlink loop (Python < 3.13)
        raise OutputError(f"cannot use {str(out)!r} as the output directory: {exc}") from None
    try:
        limit = os.pathconf("/", "PC_PATH_MAX")
    except (OSError, ValueError, AttributeError):  # pragma: no cover - no pathconf
        limit = 4096
    if len(os.fsencode(resolved)) + len("/log/.part-00000.parquet.tmp") >= limit:
        raise OutputError(f"cannot use {str(out)[:80]!r}... as the output directory: its path is "
                          f"{len(os.fsencode(resolved))} bytes, too long for the files inside it (the system allows "
                          f"{limit})")
    if any(len(os.fsencode(part)) > NAME_MAX for part in resolved.parts):
        raise OutputError(f"cannot use {str(out)[:80]!r}... as the output directory: a name in it is longer than "
                          f"{NAME_MAX} bytes")
    return resolved


def prepare_output(out: str | os.PathLike[str], *, overwrite: bool = False, resume: bool = False) -> Path:
    """Check that ``out`` can take a new run, before anything is written.

    ``out`` must not exist, unless ``overwrite`` (then it must be an esn-fmu run
    directory or empty, and it is removed) or ``resume`` (then it must be an
    esn-fmu run directory).  Its parent must exist and be writable.

    Raises
    ------
    OutputError
        Naming the path and what is wrong with it.
    """
    path = Path(out)
    if path.exists():
        is_run = (path / MANIFEST).is_file()
        if resume:
            if not is_run:
                raise OutputError(f"--resume: {str(path)!r} is not an esn-fmu run directory (no {MANIFEST})")
            if not os.access(path, os.W_OK | os.X_OK):
                raise OutputError(f"--resume: cannot write the run directory {str(path)!r} (it is read-only)")
            return path
        if not overwrite:
            raise OutputError(f"output directory {str(path)!r} already exists; pass --overwrite to replace it")
        if not path.is_dir() or not (is_run or not any(path.iterdir())):
            raise OutputError(
                f"refusing to overwrite {str(path)!r}: it is not an esn-fmu run directory (no {MANIFEST}) nor empty"
            )
    parent = path.absolute().parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir() or not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write the output directory {str(path)!r}: {str(probe)!r} is not writable")
    return path


def _umask() -> int:
    try:  # without changing it (os.umask sets it): Linux says it in /proc
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _atomic_write_text(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; the manifest is as readable as the parts
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class _PartWriter:
    """One Parquet part, written under a temporary name and renamed into place on :meth:`commit`."""

    def __init__(self, final: Path, schema: pa.Schema, metadata: dict[bytes, bytes]) -> None:
        final.parent.mkdir(parents=True, exist_ok=True)
        self.final = final
        self.tmp = final.with_name(f".{final.name}.tmp")
        options = _SEED_WRITER_OPTIONS if schema.equals(SEED_SCHEMA) else _log_writer_options(schema)
        self._writer = pq.ParquetWriter(self.tmp, schema.with_metadata(metadata), **options)

    rows = 0

    def write(self, table: pa.Table) -> None:
        try:
            self._writer.write_table(table)
        except OSError as exc:
            raise self._full(exc) from exc
        self.rows += table.num_rows

    def _full(self, exc: OSError) -> OSError:
        """A full disk (or a file-size limit) as an error that names the part; other errors as they are."""
        text = str(exc)
        if exc.errno in (errno.ENOSPC, errno.EFBIG) or "No space left" in text or "File too large" in text:
            where = Path(*self.final.parts[-2:])
            return DataError(f"no space left on device writing {where} ({text}); the parts written before are "
                             "kept: free space, then 'esn-fmu run --resume' with the same settings")
        return exc

    def commit(self) -> dict[str, Any]:
        """Close, sync and rename the part into place; return what the manifest records of it."""
        try:
            self._writer.close()
        except OSError as exc:
            raise self._full(exc) from exc
        sha256 = file_sha256(self.tmp, sync=True)
        os.replace(self.tmp, self.final)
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


def log_schema(record: Sequence[dict[str, str]] | None = None) -> pa.Schema:
    """The log's schema: :data:`LOG_SCHEMA` and one column per recorded variable
    (``[{"name": ..., "type": arrow type name}, ...]``, as ``run.json`` lists them)."""
    schema = LOG_SCHEMA
    for column in record or ():
        if column["name"] in schema.names:
            raise ConfigError(f"recorded variable {column['name']!r}: the log has a column of that name already "
                              f"({', '.join(LOG_COLUMNS)} are the controller's); record another variable, or map "
                              "it as --output")
        schema = schema.append(pa.field(column["name"], pa.type_for_alias(column["type"])))
    return schema


def block_table(seeds: np.ndarray, k0: int, y_ref: np.ndarray, signals: np.ndarray,
                names: Sequence[str], step_size: float = 1.0,
                recorded: dict[str, np.ndarray] | None = None) -> pa.Table:
    """A log table for ``signals`` of shape ``(n_seeds, len(names), n_steps)``, rows seed-major;
    ``recorded`` adds one column per recorded variable (each ``(n_seeds, n_steps)``)."""
    n_seeds, _, n = signals.shape
    k = np.arange(k0, k0 + n, dtype=np.int64)
    columns: dict[str, np.ndarray] = {
        "seed": np.repeat(seeds.astype(np.int64), n),
        "k": np.tile(k, n_seeds),
        "t": np.tile(k * float(step_size), n_seeds),
        "y_ref": np.tile(y_ref, n_seeds),
    }
    for j, name in enumerate(names):
        columns[name] = signals[:, j, :].ravel()
    table = pa.Table.from_pydict({c: columns[c] for c in LOG_COLUMNS}, schema=LOG_SCHEMA)
    for name, values in (recorded or {}).items():
        table = table.append_column(pa.field(name, arrow_type(values.dtype)), pa.array(values.ravel()))
    return table


def identification_table(identification: dict[str, np.ndarray], start_time: float, step_size: float) -> pa.Table:
    """``--scaling identify``'s excitation as its table: ``t_k = t_0 + k h``."""
    k = np.asarray(identification["k"], dtype=np.int64)
    return pa.table({"k": k, "t": start_time + k * step_size, "u": identification["u"], "y": identification["y"]},
                    schema=IDENTIFY_SCHEMA)


def seed_table_arrow(frame: pd.DataFrame) -> pa.Table:
    return pa.Table.from_pandas(frame, schema=SEED_SCHEMA, preserve_index=False)


class RunDirectory:
    """Writes one run's dataset directory: parts per chunk of seeds and an atomic manifest.

    Use :func:`prepare_output` first; this class assumes the path was checked.
    """

    def __init__(self, path: Path, manifest: dict[str, Any]) -> None:
        self.path = Path(path)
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

    @classmethod
    def create(cls, path: Path, manifest: dict[str, Any], *, overwrite: bool = False) -> "RunDirectory":
        if path.exists() and overwrite:
            shutil.rmtree(path)
        path.mkdir(parents=True)
        run = cls(path, {"run_id": uuid.uuid4().hex, **manifest, "parts": {}, "status": "running"})
        run.save()
        return run

    @classmethod
    def open(cls, path: Path) -> "RunDirectory":
        return cls(path, read_manifest(path))

    def save(self) -> None:
        _atomic_write_text(self.path / MANIFEST, json.dumps(self.manifest, indent=1, sort_keys=True))

    def part(self, table: str, chunk: int) -> _PartWriter:
        schema = {"seeds": SEED_SCHEMA, "log": log_schema(self.manifest.get("record")),
                  "identify": IDENTIFY_SCHEMA}.get(table, LOG_SCHEMA)
        return _PartWriter(self.path / table / f"part-{chunk:05d}.parquet", schema, self._metadata)

    def write_whole(self, table: str, chunk: int, data: pa.Table) -> dict[str, Any]:
        writer = self.part(table, chunk)
        try:
            writer.write(data)
        except BaseException:
            writer.abort()
            raise
        return writer.commit()

    def mark_part(self, chunk: int, record: dict[str, Any]) -> None:
        self.manifest["parts"][f"{chunk:05d}"] = record
        self.save()

    def finish(self, status: str, **extra: Any) -> None:
        self.manifest.update(status=status, **extra)
        self.save()


def read_manifest(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The run's manifest (``run.json``): config, version, seeds, parts and status.

    A manifest that cannot be read, or is not the shape esn-fmu writes, is a
    :class:`~esn_fmu.errors.DataError` that says how to recover.
    """
    file = Path(path) / MANIFEST
    if not file.is_file():
        raise OutputError(f"{str(path)!r} is not an esn-fmu run directory (no {MANIFEST})")
    recover = ("the run cannot be read or resumed from it; run again with --overwrite (its Parquet parts are "
               "plain files that pandas still reads)")
    try:
        manifest = json.loads(file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{file} is damaged ({exc}): {recover}") from None
    if not isinstance(manifest, dict):
        raise DataError(f"{file} is damaged (a {type(manifest).__name__}, not a table): {recover}")
    for key, kind in (("parts", dict), ("seeds", list), ("config", dict)):
        if not isinstance(manifest.get(key), kind):
            raise DataError(f"{file} is damaged ({key!r} is {manifest.get(key)!r}, not a {kind.__name__}): {recover}")
    for chunk, record in manifest["parts"].items():
        if not isinstance(record, dict):
            raise DataError(f"{file} is damaged (part {chunk!r} is {record!r}): {recover}")
    _warn_if_newer(file, manifest.get("version"))
    return manifest


def _version_tuple(text: Any) -> tuple[int, ...] | None:
    try:
        return tuple(int(part) for part in str(text).split("+")[0].split(".")[:3])
    except ValueError:
        return None


def _warn_if_newer(file: Path, version: Any) -> None:
    from ._version import __version__

    theirs, ours = _version_tuple(version), _version_tuple(__version__)
    if theirs is not None and ours is not None and theirs > ours:
        logger.warning("%s was written by esn-fmu %s, newer than this esn-fmu %s: it is read as this version "
                       "understands it; upgrade esn-fmu if anything looks wrong", file, version, __version__)


def part_path(path: str | os.PathLike[str], table: str, chunk: str | int) -> Path:
    """Where the part of ``table`` (``log``, ``seeds`` or ``prior``) for ``chunk`` lives in a run directory."""
    return Path(path) / table / f"part-{int(chunk):05d}.parquet"


def check_part(path: str | os.PathLike[str], table: str, chunk: str, record: dict[str, Any], *,
               content: bool = False, run_id: str | None = None) -> str | None:
    """What is wrong with a recorded part, or ``None``: missing, another row count, another run's (``run_id``,
    from the part's metadata), seeds outside the chunk's (from the footer's statistics), (``content``) another
    hash.  Everything but the hash comes from the part's footer, so every read can afford it."""
    expected = (record.get("files") or {}).get(table)
    file = part_path(path, table, chunk)
    if expected is None:
        return None  # written before esn-fmu recorded parts, or a table this chunk does not have
    if not file.is_file():
        return f"{file.relative_to(path)} is missing"
    try:
        meta = pq.ParquetFile(file).metadata
    except (OSError, pa.ArrowException) as exc:
        return f"{file.relative_to(path)} cannot be read ({exc})"
    rows = meta.num_rows
    if rows != expected["rows"]:
        return f"{file.relative_to(path)} has {rows} rows, {expected['rows']} were written (truncated or replaced)"
    if run_id is not None:
        theirs = (meta.metadata or {}).get(RUN_ID_KEY, b"").decode(errors="replace")
        if theirs != run_id:
            return (f"{file.relative_to(path)} belongs to another run ({theirs or 'no run id'}, this run is "
                    f"{run_id}): copied or replaced")
    problem = _seeds_outside(meta, record.get("seeds"))
    if problem is not None:
        return f"{file.relative_to(path)} {problem}: copied or replaced"
    if content:
        if file_sha256(file) != expected["sha256"]:
            return f"{file.relative_to(path)} does not have the content that was written (sha256 differs)"
    return None


def _seeds_outside(meta: pq.FileMetaData, seeds: list[int] | None) -> str | None:
    """Whether a part's ``seed`` column (its row groups' statistics) strays outside its chunk's seeds."""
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


def is_run_directory(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` holds an esn-fmu run (its manifest)."""
    return (Path(path) / MANIFEST).is_file()


def run_status(path: str | os.PathLike[str]) -> str | None:
    """A run directory's status as its manifest says it (``complete``, ``incomplete``, ``running``), or ``None``
    if it is no run directory; a damaged manifest is a :class:`DataError`."""
    if not is_run_directory(path):
        return None
    return str(read_manifest(path).get("status"))


def remove_temporaries(path: str | os.PathLike[str], chunk: int | None = None) -> None:
    """Delete the half-written parts a crashed chunk (every chunk, for ``None``) left behind, and with ``None``
    also a half-written manifest (their temporary names are this module's)."""
    pattern = "*" if chunk is None else f"{chunk:05d}"
    stale = list(Path(path).glob(f"*/.part-{pattern}.parquet.tmp"))
    if chunk is None:
        stale += Path(path).glob(f".{MANIFEST}.*.tmp")
    for file in stale:
        file.unlink(missing_ok=True)


def part_files(path: str | os.PathLike[str], table: str) -> list[str]:
    """The readable parts of ``table`` of a run, in chunk order (checked: a missing or cut part is an error)."""
    return _part_files(Path(path), table)


def _part_files(path: Path, table: str) -> list[str]:
    manifest = read_manifest(path)
    files = []
    for chunk, record in sorted(manifest["parts"].items()):
        if record.get("status") not in ("complete", "failed"):  # a crashed chunk wrote nothing readable
            continue
        problem = check_part(path, table, chunk, record, run_id=manifest.get("run_id"))
        if problem is not None:
            raise DataError(f"run {str(path)!r}: {problem}; 'esn-fmu run --resume' with the same settings "
                            "re-runs its chunk")
        file = part_path(path, table, chunk)
        if file.is_file():
            files.append(str(file))
    return files


def _dataset(path: str | os.PathLike[str], table: str) -> ds.Dataset | None:
    files = _part_files(Path(path), table)
    if not files:
        return None
    verify = ds.ParquetFileFormat(default_fragment_scan_options=ds.ParquetFragmentScanOptions(
        page_checksum_verification=True))
    return ds.dataset(files, format=verify)


def _read(path: str | os.PathLike[str], table: str, schema: pa.Schema, *, seeds: Iterable[int] | None,
          steps: tuple[int, int] | None, columns: Sequence[str] | None) -> pd.DataFrame:
    data = _dataset(path, table)
    if data is None:
        return schema.empty_table().to_pandas()
    if columns is not None:
        unknown = [c for c in columns if c not in data.schema.names]
        if unknown:
            raise ConfigError(f"columns {unknown} are not in the {table} table; it has {data.schema.names}")
    expr = None
    if seeds is not None:
        expr = ds.field("seed").isin(pa.array(list(seeds), pa.int64()))
    if steps is not None:
        lo, hi = steps
        window = (ds.field("k") >= lo) & (ds.field("k") < hi)
        expr = window if expr is None else expr & window
    cols = None if columns is None else list(dict.fromkeys(["seed", *(["k"] if "k" in schema.names else []), *columns]))
    try:
        frame = data.to_table(columns=cols, filter=expr).to_pandas()
    except (OSError, pa.ArrowException) as exc:  # a page checksum mismatch names no file: name the run
        raise DataError(f"run {str(path)!r}: a {table} part is corrupt ({exc}); 'esn-fmu run --resume' re-runs "
                        "the chunks whose parts do not have the content that was written") from None
    order = [c for c in ("seed", "k") if c in frame.columns]
    return frame.sort_values(order, kind="stable").reset_index(drop=True)


def read_log(path: str | os.PathLike[str], *, seeds: Iterable[int] | None = None,
             steps: tuple[int, int] | None = None, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """Read a run's log as a long DataFrame, sorted by ``(seed, k)``.

    Parameters
    ----------
    path
        The run directory.
    seeds
        Only these seeds (row groups of other seeds are skipped on disk).
    steps
        ``(start, stop)``: only steps ``start <= k < stop``.
    columns
        Only these columns (``seed`` and ``k`` are always included).
    """
    return _read(path, "log", LOG_SCHEMA, seeds=seeds, steps=steps, columns=columns)


def read_prior(path: str | os.PathLike[str], *, seeds: Iterable[int] | None = None,
               columns: Sequence[str] | None = None) -> pd.DataFrame:
    """TESN's prior-phase rows (empty for other methods)."""
    return _read(path, "prior", LOG_SCHEMA, seeds=seeds, steps=None, columns=columns)


def read_identification(path: str | os.PathLike[str]) -> pd.DataFrame:
    """``--scaling identify``'s open-loop excitation (``k, t, u, y`` in the plant's units; empty without one)."""
    frame = _read(path, "identify", IDENTIFY_SCHEMA, seeds=None, steps=None, columns=None)
    return frame.sort_values("k", kind="stable").reset_index(drop=True)


def read_seeds(path: str | os.PathLike[str]) -> pd.DataFrame:
    """One row per seed: drawn hyperparameters, ``diverged_at`` (``<NA>`` if the seed stayed finite) and
    ``events`` (time, state and step events of a model-exchange FMU plant; ``<NA>`` for other plants)."""
    frame = _read(path, "seeds", SEED_SCHEMA, seeds=None, steps=None, columns=None)
    frame["diverged_at"] = frame["diverged_at"].astype("Int64")
    if "events" in frame:
        frame["events"] = frame["events"].astype("Int64")
    return frame

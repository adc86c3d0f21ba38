"""A run's manifest (``run.json``): read, checked, and what it says about the run's state."""

from __future__ import annotations

import json
import logging
import os
import re
from typing import Any, Mapping


from ..errors import ConfigError, DataError, OutputError
from ..signals import SignalLayout
from ..storage import Location, locate
from .layout import MANIFEST, TABLES

logger = logging.getLogger("esn_fmu.logs")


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
    from .._version import __version__

    theirs, ours = _version_tuple(version), _version_tuple(__version__)
    if theirs is not None and ours is not None and theirs > ours:
        logger.warning(
            "%s was written by esn-fmu %s, newer than this esn-fmu %s: it is read as this version "
            "understands it; upgrade esn-fmu if anything looks wrong",
            file,
            version,
            __version__,
        )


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

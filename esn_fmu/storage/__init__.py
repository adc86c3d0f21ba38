"""Where a run lives: a local directory or a prefix in an object store (``s3://``, ``gs://``, any
fsspec protocol).

The one owner of turning what a user gives as ``--out`` (a path, ``file://``,
``s3://bucket/prefix``, ...) into a :class:`Location`, and of every file operation a run directory
needs (:mod:`esn_fmu.logs` knows its layout, this module knows how to read and write it):

* :class:`LocalLocation`: a directory; parts are renamed into place, the manifest is replaced
  atomically, the lock is an advisory ``flock`` (as esn-fmu always did, byte for byte).
* :class:`StoreLocation`: a prefix in an fsspec filesystem.  A part is written to a local temporary
  file by the process that computed it and uploaded in one PUT to its final key (an object appears
  whole or not at all), the manifest is one PUT, and the lock is an object created with a
  conditional write (``If-None-Match: *`` on S3).  Credentials and endpoints come the ecosystem's
  way: the standard environment (``AWS_ENDPOINT_URL``, ``AWS_ACCESS_KEY_ID``, ...) and
  ``storage_options``, the mapping pandas passes to fsspec.

A location pickles as its URI and options, so a task sent to a worker on another machine reopens the
store there; nothing in it names a file on the coordinator.
"""

from __future__ import annotations

import logging
import os
import re
from pathlib import Path
from typing import Any, Mapping

from ..errors import OutputError
from .location import (
    LOCKING_PROTOCOLS,
    NAME_MAX,
    ROOM_INSIDE,
    SUPPORTED,
    _READ_ONLY,
    _URI,
    LocalLocation,
    Location,
    RunLock,
    is_uri,
    lock_name,
)
from .store import LOCK_LEASE, StoreLocation, store_timeout

__all__ = [
    "LOCK_LEASE",
    "LOCKING_PROTOCOLS",
    "LocalLocation",
    "Location",
    "NAME_MAX",
    "ROOM_INSIDE",
    "RunLock",
    "SUPPORTED",
    "StoreLocation",
    "is_uri",
    "locate",
    "lock_name",
    "store_timeout",
]

logger = logging.getLogger(__name__)


def _known_protocols() -> set[str]:
    import fsspec

    return set(fsspec.available_protocols()) | set(
        fsspec.registry
    )  # the known ones and any registered here


def locate(
    where: str | os.PathLike[str] | Location,
    storage_options: Mapping[str, Any] | None = None,
    *,
    write: bool = False,
) -> Location:
    """The :class:`Location` that ``where`` names: a local path, ``file://``, or a URI of an fsspec
    filesystem.

    A local path is made absolute and its links resolved, so what is locked, written and deleted is
    that directory, whatever the link or the working directory becomes later.  ``write``: the
    location will hold a new run, so a read-only protocol is refused too.

    Raises
    ------
    OutputError
        An unknown scheme (naming the supported ones), a store whose package is missing, a link
        loop, a path too long for the system; never a local folder named after a URI.

    Examples
    --------
    >>> locate("s3://bucket/runs/r1", {"endpoint_url": "http://localhost:9000"})
    StoreLocation('s3://bucket/runs/r1')
    >>> locate("s3:/bucket/runs/r1")  # what a pathlib.Path makes of the URI: the same location
    StoreLocation('s3://bucket/runs/r1')
    >>> locate("tape://archive/r1")
    Traceback (most recent call last):
    ...
    esn_fmu.errors.OutputError: cannot use 'tape://archive/r1': tape:// is not a storage esn-fmu
    knows; it reads and writes local paths, file://, s3:// (s3fs), gs:// (gcsfs) and any other
    fsspec filesystem that can write (memory://, az://, ...)
    """
    if isinstance(where, Location):
        return where
    if not isinstance(where, (str, os.PathLike)):
        raise OutputError(f"{where!r}: give a path or a URI")
    text = os.fspath(where)
    scheme = _URI.match(str(text))
    if scheme is not None:
        protocol = scheme.group(1).lower()
        if protocol != "file":
            if protocol not in _known_protocols():
                raise OutputError(
                    f"cannot use {str(text)!r}: {protocol}:// is not a storage esn-fmu knows; it "
                    f"reads and writes {SUPPORTED}"
                )
            if write and protocol in _READ_ONLY:
                raise OutputError(
                    f"cannot write a run to {str(text)!r}: {protocol}:// is read-only; esn-fmu "
                    f"writes to {SUPPORTED}"
                )
            text = re.sub(r"^([A-Za-z][A-Za-z0-9+.-]+):/+", lambda m: f"{m.group(1)}://", str(text))
            if "?" in text or "#" in text:  # fsspec drops a query: ?versionId= wrote the lock
                raise OutputError(  # JSON to the object the prefix names, outside the run
                    f"cannot use {str(where)!r}: a run's location is a prefix of objects; it "
                    "takes no query (?versionId=...) or fragment (#...)"
                )
            if not text[len(protocol) + 3 :].strip("/"):
                raise OutputError(
                    f"cannot use {str(where)!r}: name a bucket (and a prefix) after {protocol}://, "
                    f"e.g. {protocol}://bucket/runs/r1"
                )
            return StoreLocation(text, _checked_options(text, storage_options))
        from urllib.parse import unquote, urlparse

        parsed = urlparse(str(text))
        if parsed.netloc not in ("", "localhost"):
            raise OutputError(
                f"cannot use {str(text)!r}: a file:// URI names a local path (file:///abs/path), "
                "not a host"
            )
        text = unquote(parsed.path)
    return LocalLocation(_resolve_local(where, text))


_NESTED_OPTIONS = ("client_kwargs", "config_kwargs", "s3_additional_kwargs", "headers")
"""Storage options fsspec's stores take as tables of their own (s3fs's, gcsfs's, http's)."""


def _checked_options(uri: str, options: Mapping[str, Any] | None) -> Mapping[str, Any] | None:
    """``options`` if they have the shape a store takes: a table, the nested options tables too
    (``--storage-option client_kwargs=5`` reached s3fs and ended in a traceback)."""
    if options is None:
        return None
    if not isinstance(options, Mapping):
        raise OutputError(f"cannot use {uri!r}: storage options must be a table, got {options!r}")
    for key in _NESTED_OPTIONS:
        if key in options and not isinstance(options[key], Mapping):
            raise OutputError(
                f"cannot use {uri!r}: the storage option {key}={options[key]!r} must be a table "
                f"of options (--storage-option {key}.NAME=VALUE, or [storage_options.{key}] in "
                "TOML)"
            )
    return options


def _resolve_local(given: Any, text: str) -> Path:
    try:
        resolved = Path(text).expanduser().resolve(strict=False)
    except (RuntimeError, OSError) as exc:  # RuntimeError: a symlink loop (Python < 3.13)
        raise OutputError(f"cannot use {str(given)!r} as the output directory: {exc}") from None
    try:
        limit = os.pathconf("/", "PC_PATH_MAX")
    except (OSError, ValueError, AttributeError):  # pragma: no cover - no pathconf
        limit = 4096
    if len(os.fsencode(resolved)) + ROOM_INSIDE >= limit:
        raise OutputError(
            f"cannot use {str(given)[:80]!r}... as the output directory: its path is "
            f"{len(os.fsencode(resolved))} bytes, too long for the files inside it (the system "
            "allows "
            f"{limit})"
        )
    if any(len(os.fsencode(part)) > NAME_MAX for part in resolved.parts):
        raise OutputError(
            f"cannot use {str(given)[:80]!r}... as the output directory: a name in it is longer "
            "than "
            f"{NAME_MAX} bytes"
        )
    return resolved

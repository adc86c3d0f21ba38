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

import contextlib
import getpass
import hashlib
import inspect
import json
import logging
import os
import re
import socket
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

from .digest import file_sha256
from .errors import OutputError, RunError
from .tempfiles import owned_prefix

__all__ = [
    "Location",
    "LocalLocation",
    "StoreLocation",
    "locate",
    "is_uri",
    "SUPPORTED",
    "LOCKING_PROTOCOLS",
    "NAME_MAX",
    "lock_name",
]

logger = logging.getLogger(__name__)

NAME_MAX = 255
"""Bytes in one path component (Linux, macOS)."""

SUPPORTED = (
    "local paths, file://, s3:// (s3fs), gs:// (gcsfs) and any other fsspec filesystem that can "
    "write "
    "(memory://, az://, ...)"
)
"""What ``--out`` accepts, as messages name it."""

LOCKING_PROTOCOLS = frozenset({"s3", "s3a", "memory"})
"""Stores whose conditional create esn-fmu uses for the run lock (S3: ``If-None-Match: *``,
honoured by AWS since 2024 and by moto; memory: one process).  On any other store a run needs
``lock=False`` (``--no-lock``)."""

_READ_ONLY = frozenset(
    {
        "http",
        "https",
        "zip",
        "tar",
        "github",
        "git",
        "libarchive",
        "reference",
        "data",
        "cached",
        "simplecache",
        "filecache",
        "blockcache",
        "dir",
        "jupyter",
    }
)
"""fsspec protocols that cannot hold a run (read-only, or wrappers of another filesystem)."""

_BUCKETS = frozenset({"s3", "s3a", "gs", "gcs", "az", "abfs", "abfss", "oss"})
"""Stores whose first path component is a bucket (or container), which must exist before a run is
written."""

_LISTING_CACHES = frozenset({"s3", "s3a", "gs", "gcs"})
"""fsspec filesystems that cache directory listings unless told not to (``use_listings_cache``)."""

_URI = re.compile(r"^([A-Za-z][A-Za-z0-9+.-]+):/")
"""A URI's scheme (a Path collapses its "//", so "s3:/x" is one too; a drive letter "C:" is not,
its scheme is one letter)."""


def is_uri(text: str | os.PathLike[str]) -> bool:
    """Whether ``text`` names a location by a URI other than ``file://`` (an object store)."""
    if isinstance(text, Location):
        return not text.is_local
    match = _URI.match(os.fspath(text)) if isinstance(text, (str, os.PathLike)) else None
    return match is not None and match.group(1).lower() != "file"


def lock_name(name: str) -> str:
    """The lock's name beside a run called ``name`` (a name too long for its lock's name: by its
    hash)."""
    lock = f".{name}.lock"
    if len(os.fsencode(lock)) > NAME_MAX:
        lock = f".{hashlib.sha256(os.fsencode(name)).hexdigest()[:32]}.lock"
    return lock


class Location:
    """Where one run directory (or a results directory) lives; see :func:`locate`.

    Names inside it are relative posix paths (``log/part-00000.parquet``).
    """

    is_local: bool = True
    uri: str

    def __str__(self) -> str:
        return self.uri

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.uri!r})"

    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and other.uri == self.uri  # type: ignore[attr-defined]

    def __hash__(self) -> int:
        return hash((type(self).__name__, self.uri))

    def display(self, name: str = "") -> str:
        """``name`` inside this location, as messages show it."""
        return f"{self.uri.rstrip('/')}/{name}" if name else self.uri

    def holds(self, other: "Location") -> bool:
        """Whether ``other`` is this location or lies inside it (what replacing this one would
        delete or write over)."""
        if type(other) is not type(self):
            return False
        mine, theirs = self.uri.rstrip("/"), other.uri.rstrip("/")
        return theirs == mine or theirs.startswith(mine + "/")

    # what a run directory needs; each kind of location implements every one (pragma: the abstract
    # ones)

    def exists(self) -> bool:  # pragma: no cover
        """Whether anything is there."""
        raise NotImplementedError

    def is_empty(self) -> bool:  # pragma: no cover
        raise NotImplementedError

    def is_file(self, name: str) -> bool:  # pragma: no cover
        raise NotImplementedError

    def read_bytes(self, name: str) -> bytes:  # pragma: no cover
        raise NotImplementedError

    def write_bytes(self, name: str, data: bytes) -> None:  # pragma: no cover
        """Replace ``name`` atomically: a reader sees the old content or the new, never a part."""
        raise NotImplementedError

    def stage(self, name: str) -> Path:  # pragma: no cover
        """A local file to write ``name`` into before :meth:`publish` puts it in place."""
        raise NotImplementedError

    def publish(self, staged: Path, name: str) -> None:  # pragma: no cover
        """Put a finished staged file in place as ``name``, whole."""
        raise NotImplementedError

    def sha256(self, name: str) -> str:  # pragma: no cover
        raise NotImplementedError

    def arrow(self, name: str) -> tuple[str, Any]:  # pragma: no cover
        """``name`` as pyarrow opens it: a path and a filesystem (``None``: local)."""
        raise NotImplementedError

    def create(self) -> None:  # pragma: no cover
        raise NotImplementedError

    def names(self) -> list[str]:  # pragma: no cover
        """Every file under the location, relative to it."""
        raise NotImplementedError

    def remove(self, names: Iterable[str]) -> None:  # pragma: no cover
        """Delete these names (relative to the location) and, locally, the folders they leave
        empty."""
        raise NotImplementedError

    def check_container(self) -> None:
        """What must exist before a run is written there (a bucket); a local parent is checked by
        its caller."""

    def lock(
        self, *, enabled: bool = True
    ) -> "contextlib.AbstractContextManager[Any]":  # pragma: no cover
        """One writer per run, held for the whole run."""
        raise NotImplementedError

    def break_lock(self) -> bool:  # pragma: no cover
        """Remove a stale lock a killed run left; whether there was one."""
        raise NotImplementedError


class LocalLocation(Location):
    """A directory on this machine (its path absolute, links resolved)."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)
        self.uri = str(self.path)

    def __fspath__(self) -> str:
        return str(self.path)

    def __reduce__(self):
        return (LocalLocation, (self.path,))

    def display(self, name: str = "") -> str:
        return str(self.path / name) if name else str(self.path)

    def exists(self) -> bool:
        return self.path.exists()

    def is_file(self, name: str) -> bool:
        return (self.path / name).is_file()

    def read_bytes(self, name: str) -> bytes:
        return (self.path / name).read_bytes()

    def write_bytes(self, name: str, data: bytes) -> None:
        """Atomically: a temporary file beside it, synced, renamed into place (as readable as the
        parts)."""
        final = self.path / name
        fd, tmp = tempfile.mkstemp(prefix=f".{final.name}.", suffix=".tmp", dir=final.parent)
        try:  # from the moment it exists: a signal at any line after leaves no temporary file
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, final)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def stage(self, name: str) -> Path:
        """A hidden name beside ``name``."""
        final = self.path / name
        final.parent.mkdir(parents=True, exist_ok=True)
        return final.with_name(f".{final.name}.tmp")

    def publish(self, staged: Path, name: str) -> None:
        os.replace(staged, self.path / name)

    def sha256(self, name: str) -> str:
        return file_sha256(self.path / name)

    def arrow(self, name: str) -> tuple[str, Any]:
        return str(self.path / name), None

    def remove(self, names: Iterable[str]) -> None:
        folders = set()
        for name in names:
            (self.path / name).unlink(missing_ok=True)
            folders.update(p for p in (self.path / name).parents if self.path in p.parents)
        for folder in sorted(folders, key=lambda p: len(p.parts), reverse=True):
            with contextlib.suppress(OSError):  # not empty: something esn-fmu did not write stays
                folder.rmdir()
        with contextlib.suppress(OSError):
            self.path.rmdir()

    def is_empty(self) -> bool:
        return self.path.is_dir() and not any(self.path.iterdir())

    def names(self) -> list[str]:
        return sorted(
            p.relative_to(self.path).as_posix() for p in self.path.rglob("*") if p.is_file()
        )

    def create(self) -> None:
        self.path.mkdir(parents=True)

    def lock(self, *, enabled: bool = True) -> "RunLock | contextlib.nullcontext[None]":
        """One writer per run: an advisory lock beside the directory (:class:`RunLock`);
        ``enabled=False`` takes none (the caller makes sure there is one writer)."""
        if not enabled:
            logger.warning(
                "writing %s without a lock: make sure no other esn-fmu writes this run", self.uri
            )
            return contextlib.nullcontext(NO_LOCK)
        return RunLock(self.path)

    def break_lock(self) -> bool:
        """Nothing to break: the kernel drops a dead process's lock, and the next run takes it
        over."""
        return False


class StoreLocation(Location):
    """A prefix in an fsspec filesystem (``s3://bucket/runs/r1``), opened with
    ``storage_options``."""

    is_local = False

    def __init__(self, uri: str, storage_options: Mapping[str, Any] | None = None) -> None:
        self.uri = uri.rstrip("/")
        self.protocol = _URI.match(uri).group(1).lower()  # type: ignore[union-attr]
        self.storage_options = dict(storage_options or {})
        self._fs: Any = None
        self.root = ""  # the fsspec path of the prefix, set by fs

    def __reduce__(self):
        return (StoreLocation, (self.uri, self.storage_options))

    @property
    def fs(self) -> Any:
        """The fsspec filesystem (opened on first use, in each process)."""
        if self._fs is None:
            self._fs, self.root = _open_filesystem(self.uri, self.storage_options)
        return self._fs

    def key(self, name: str = "") -> str:
        """The fsspec path of ``name`` inside this prefix."""
        if self._fs is None:
            self.fs  # noqa: B018 - sets the root
        return f"{self.root.rstrip('/')}/{name}" if name else self.root

    @property
    def parent_key(self) -> str:
        return self.key().rsplit("/", 1)[0]

    @property
    def name(self) -> str:
        return self.key().rsplit("/", 1)[-1]

    # --- what a run directory needs
    # ---------------------------------------------------------------------------

    def is_file(self, name: str) -> bool:
        return bool(self._call("look at", name, self.fs.isfile, self.key(name)))

    def read_bytes(self, name: str) -> bytes:
        return self._call("read", name, self.fs.cat_file, self.key(name))

    def write_bytes(self, name: str, data: bytes) -> None:
        """One PUT: the object appears whole or not at all (what a local rename gives)."""
        self._call("write", name, self.fs.pipe_file, self.key(name), data)

    def stage(self, name: str) -> Path:
        """A local temporary file for ``name``, uploaded by :meth:`publish` (in this process's
        temporary directory: the store is written only once the file is whole)."""
        fd, tmp = tempfile.mkstemp(
            prefix=owned_prefix(name.replace("/", "-"), hidden=True), suffix=".tmp"
        )
        os.close(fd)
        return Path(tmp)

    def publish(self, staged: Path, name: str) -> None:
        """Upload a finished local file to ``name`` (one PUT up to the filesystem's multipart
        threshold: the object appears whole or not at all) and remove the local file."""
        try:
            self._call("write", name, self.fs.put_file, str(staged), self.key(name))
        finally:
            staged.unlink(missing_ok=True)

    def arrow(self, name: str) -> tuple[str, Any]:
        return self.key(name), self.fs

    def exists(self) -> bool:
        return bool(self.names())

    def create(self) -> None:
        """Nothing to do: a prefix exists once an object is under it."""

    def delete(self, name: str) -> None:
        with contextlib.suppress(FileNotFoundError):
            self._call("delete", name, self.fs.rm_file, self.key(name))

    def sha256(self, name: str) -> str:
        digest = hashlib.sha256()
        with self._call("read", name, self.fs.open, self.key(name), "rb") as fh:
            for block in iter(lambda: fh.read(1 << 22), b""):
                digest.update(block)
        return digest.hexdigest()

    def names(self) -> list[str]:
        """Every object under the prefix, relative to it."""
        try:
            found = self._timed(self.fs.find, self.key())
        except FileNotFoundError:
            return []
        except OSError as exc:
            raise self._error("list", "", exc) from None
        prefix = self.key().rstrip("/") + "/"
        return [f[len(prefix) :] for f in found if f.startswith(prefix)]

    def remove(self, names: Iterable[str]) -> None:
        for name in names:
            self.delete(name)
        self.fs.invalidate_cache()

    def is_empty(self) -> bool:
        return not self.names()

    def check_container(self) -> None:
        """The bucket (or container) must exist and answer, before anything is written."""
        bucket = self.key().split("/", 1)[0]
        if self.protocol in _BUCKETS and "/" not in self.key().strip("/"):
            raise OutputError(
                f"cannot use {self.uri!r} as a run: give a prefix inside the bucket, e.g. "
                f"{self.protocol}://{bucket}/runs/r1"
            )
        if self.protocol not in _BUCKETS:
            return
        # not exists(): s3fs's is False for a bad option, bad credentials or a dead endpoint
        try:
            self._timed(self.fs.info, bucket)
            exists = True
        except FileNotFoundError:
            exists = False
        except Exception as exc:  # noqa: BLE001 - credentials, endpoint, network: say which store and why
            raise self._error("reach", "", exc) from None
        if not exists:
            raise OutputError(
                f"cannot write a run to {self.uri!r}: the bucket {bucket!r} does not exist at "
                f"{self._endpoint()} (or these credentials cannot see it); create it first"
            )

    def _endpoint(self) -> str:
        options = self.storage_options
        endpoint = options.get("endpoint_url") or (options.get("client_kwargs") or {}).get(
            "endpoint_url"
        )
        return str(
            endpoint
            or os.environ.get("AWS_ENDPOINT_URL_S3")
            or os.environ.get("AWS_ENDPOINT_URL")
            or f"the default {self.protocol} endpoint"
        )

    def _timed(self, fn: Any, *args: Any, **kwargs: Any) -> Any:
        """``fn(*args, **kwargs)``, a call of the store's filesystem, given at most
        :func:`store_timeout` seconds (a stalled store is a ``TimeoutError`` saying so, not a
        hang)."""
        from fsspec.exceptions import FSTimeoutError

        if inspect.iscoroutinefunction(
            getattr(fn, "__wrapped__", None)
        ):  # fsspec's sync face of an async call
            kwargs.setdefault("timeout", store_timeout())
        try:
            return fn(*args, **kwargs)
        except FSTimeoutError:
            raise TimeoutError(
                f"the store did not answer within {store_timeout():g} s (ESN_FMU_STORE_TIMEOUT)"
            ) from None

    def _call(self, what: str, name: str, fn: Any, *args: Any) -> Any:
        try:
            return self._timed(fn, *args)
        except FileNotFoundError as exc:
            if what == "write":  # nothing to write into: the bucket is gone
                raise self._error(what, name, exc) from None
            raise
        except FileExistsError:
            raise
        except Exception as exc:  # noqa: BLE001 - botocore and aiohttp errors are not OSErrors
            raise self._error(what, name, exc) from exc

    def _error(self, what: str, name: str, exc: BaseException) -> OutputError:
        return OutputError(
            f"cannot {what} {self.display(name)}: {type(exc).__name__}: {str(exc)[:300]} "
            f"(endpoint: {self._endpoint()}; credentials and endpoint come from the environment, "
            "e.g. AWS_ENDPOINT_URL, AWS_ACCESS_KEY_ID, or storage_options)"
        )

    # --- the lock
    # -------------------------------------------------------------------------------------------

    @property
    def lock_key(self) -> str:
        return f"{self.parent_key}/{lock_name(self.name)}"

    @contextlib.contextmanager
    def lock(self, *, enabled: bool = True) -> Iterator[None]:
        """One writer per run: a lock object beside the prefix, created only if absent (a
        conditional write).

        Without a store esn-fmu trusts for that (:data:`LOCKING_PROTOCOLS`), refuse unless
        ``enabled`` is false (the caller makes sure there is one writer).  A lock left by a killed
        run stays until it is deleted (``--break-lock``): the message names it and its holder.
        """
        if not enabled:
            logger.warning(
                "writing %s without a lock: make sure no other esn-fmu writes this run", self.uri
            )
            yield NO_LOCK
            return
        if self.protocol not in LOCKING_PROTOCOLS:
            raise OutputError(
                f"cannot lock {self.uri!r}: esn-fmu takes a run's lock with a conditional write, "
                f"which it uses on {', '.join(sorted(p + '://' for p in LOCKING_PROTOCOLS))} only; "
                "pass --no-lock (lock=False) if you make sure that only one esn-fmu writes this run"
            )
        token = uuid.uuid4().hex
        holder = {
            "token": token,
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "user": _user(),
            "since": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "renewed": time.time(),
            "lease_s": LOCK_LEASE,
        }
        where = f"{self.protocol}://{self.lock_key}"
        try:
            self._timed(
                self.fs.pipe_file, self.lock_key, json.dumps(holder).encode(), mode="create"
            )
        except FileExistsError:
            raise OutputError(
                f"{self.uri!r} is being written by another esn-fmu process ({self._holder()}); "
                "wait "
                "for it to finish or choose another --out; if that process is gone, its lock "
                "object "
                f"{where} is stale: --break-lock removes it once its holder is provably gone"
            ) from None
        except Exception as exc:  # noqa: BLE001
            raise self._error("lock", "", exc) from None
        try:  # a store that ignored the condition: the lock read back is someone else's
            theirs = json.loads(self._timed(self.fs.cat_file, self.lock_key)).get("token")
        except Exception as exc:  # noqa: BLE001 - cannot read what was just written: say why, leave nothing
            self._remove_own_lock(token)
            raise OutputError(
                f"cannot lock {self.uri!r}: the lock object {where} was written but cannot be read "
                f"back ({type(exc).__name__}: {exc}); esn-fmu needs to read, write and delete "
                "objects "
                "beside the prefix (check the credentials' permissions)"
            ) from None
        if theirs != token:
            raise OutputError(
                f"cannot lock {self.uri!r}: the lock object {where} holds another writer's token "
                "after a conditional create (this store may not honour If-None-Match): pass "
                "--no-lock "
                "if you make sure that only one esn-fmu writes this run"
            )
        held = _StoreLease(self, token, holder)
        try:
            yield held
        finally:
            held.stop()
            self._remove_own_lock(token)

    def _remove_own_lock(self, token: str) -> None:
        with contextlib.suppress(Exception):
            if json.loads(self._timed(self.fs.cat_file, self.lock_key)).get("token") == token:
                self._timed(self.fs.rm_file, self.lock_key)
                return
        with contextlib.suppress(
            Exception
        ):  # unreadable: delete it only if it is still there and unreadable
            self._timed(self.fs.cat_file, self.lock_key)
            return
        with contextlib.suppress(Exception):
            self._timed(self.fs.rm_file, self.lock_key)

    def _read_holder(self) -> dict[str, Any] | None:
        try:
            holder = json.loads(self._timed(self.fs.cat_file, self.lock_key))
        except FileNotFoundError:
            return None
        except Exception:  # noqa: BLE001 - unreadable: nothing is known of its holder
            return {}
        return holder if isinstance(holder, dict) else {}

    def _holder(self) -> str:
        h = self._read_holder() or {}
        if not h:
            return "holder unknown"
        age = time.time() - float(h.get("renewed", self._written_at()))
        return (
            f"host {h.get('host')}, pid {h.get('pid')}, since {h.get('since')}, renewed "
            f"{age:.0f} s ago"
        )

    def _written_at(self) -> float:
        """When the lock object was last written, by the store's clock (a lock written without
        ``renewed``)."""
        try:
            modified = self._timed(self.fs.info, self.lock_key).get("LastModified")
            return modified.timestamp() if hasattr(modified, "timestamp") else float(modified)
        except Exception:  # noqa: BLE001
            return time.time()

    def break_lock(self) -> bool:
        """Delete the lock object of a writer that is provably gone (its process on this host is
        dead, or it has not renewed its lease for :data:`LOCK_LEASE` seconds); whether there was
        one.  A live writer's lock is an :class:`OutputError`, naming it."""
        holder = self._read_holder()
        if holder is None:
            return False
        gone, why = _holder_gone(holder, self._written_at)
        if not gone:
            raise OutputError(
                f"--break-lock: the lock on {self.uri!r} is held by a live writer "
                f"({self._holder()}): "
                f"{why}; it can be broken once its process is gone or it has not been renewed for "
                f"{LOCK_LEASE:.0f} s"
            )
        try:
            self._timed(self.fs.rm_file, self.lock_key)
            return True
        except FileNotFoundError:
            return False
        except Exception as exc:  # noqa: BLE001
            raise self._error("delete the lock", "", exc) from None


def store_timeout() -> float:
    """Seconds one call of an object store may take (``ESN_FMU_STORE_TIMEOUT``, default 120): a
    stalled store fails the call, naming the store, instead of hanging the run."""
    try:
        value = float(os.environ.get("ESN_FMU_STORE_TIMEOUT", "120"))
    except ValueError:
        return 120.0
    return value if value > 0 else 120.0


LOCK_LEASE = 60.0
"""Seconds a store lock stays its holder's without a renewal: the holder rewrites it every
``LOCK_LEASE / 6`` s, and ``--break-lock`` takes only a lock not renewed for this long (or one
whose process on this host is dead)."""


def _holder_gone(holder: dict[str, Any], written_at: Any) -> tuple[bool, str]:
    """Whether a lock's holder is provably gone, and why not."""
    if holder.get("host") == socket.gethostname() and isinstance(holder.get("pid"), int):
        try:
            os.kill(holder["pid"], 0)
        except ProcessLookupError:
            return True, ""
        except (PermissionError, OverflowError):
            pass
        return False, f"its process {holder['pid']} runs on this host"
    try:
        renewed = float(holder["renewed"]) if "renewed" in holder else written_at()
    except (TypeError, ValueError):
        renewed = written_at()
    age = time.time() - renewed
    if age > LOCK_LEASE:
        return True, ""
    return False, f"it renewed its lease {age:.0f} s ago"


class _StoreLease:
    """A held store lock: renewed in the background while the run goes on; :meth:`check` says
    whether it is still this writer's (before the manifest is saved as complete)."""

    def __init__(self, location: "StoreLocation", token: str, holder: dict[str, Any]) -> None:
        import threading

        self.location, self.token, self.holder = location, token, dict(holder)
        self.lost: str | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._renew, name="esn-fmu-lock-lease", daemon=True)
        self._thread.start()

    def _renew(self) -> None:
        while not self._stop.wait(LOCK_LEASE / 6):
            self._still_ours(renew=True)

    def _still_ours(self, *, renew: bool = False) -> bool:
        location = self.location
        try:
            current = json.loads(location._timed(location.fs.cat_file, location.lock_key))
        except FileNotFoundError:
            current = None
        except Exception:  # noqa: BLE001 - a store that does not answer now: try again at the next renewal
            return self.lost is None
        if not isinstance(current, dict) or current.get("token") != self.token:
            self.lost = (
                "deleted"
                if current is None
                else f"taken by {current.get('host')}, pid {current.get('pid')}"
            )
            return False
        if renew:
            self.holder["renewed"] = time.time()
            with contextlib.suppress(Exception):
                location._timed(
                    location.fs.pipe_file, location.lock_key, json.dumps(self.holder).encode()
                )
        return True

    def check(self) -> None:
        """Raise a :class:`RunError` if the lock is no longer this writer's."""
        if not self._still_ours():
            raise RunError(
                f"the lock on {self.location.uri!r} is no longer this run's ({self.lost}): another "
                "writer may have written the run too; the run is not marked complete: check it, "
                "and run "
                "again with --overwrite"
            )

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def _user() -> str:
    try:
        return getpass.getuser()
    except Exception:  # noqa: BLE001 - no user name in a container
        return "?"


def _open_filesystem(uri: str, storage_options: Mapping[str, Any]) -> tuple[Any, str]:
    try:
        import fsspec.core
    except ImportError:  # pragma: no cover - fsspec comes with pandas' optional stack
        raise OutputError(
            f"cannot use {uri!r}: object storage needs fsspec (pip install 'esn-fmu[cloud]')"
        ) from None
    options = dict(storage_options)
    if _URI.match(uri).group(1).lower() in _LISTING_CACHES:  # type: ignore[union-attr]
        # another process writes the run: a listing cached here would hide its parts (and show
        # deleted ones)
        options.setdefault("use_listings_cache", False)
    try:
        fs, root = fsspec.core.url_to_fs(uri, **options)
    except (
        ImportError
    ) as exc:  # a known protocol whose package is missing: fsspec says which to install
        raise OutputError(f"cannot use {uri!r}: {exc}") from None
    except (ValueError, TypeError) as exc:
        raise OutputError(f"cannot use {uri!r}: {exc}") from None
    return fs, root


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


ROOM_INSIDE = 48
"""Bytes a run directory's path must leave for the names written inside it (``/`` and the longest
name :mod:`esn_fmu.logs` stages there; a test holds that one to it)."""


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


class _NoLock:
    """What a run without a lock holds (``lock=False``): nothing to check."""

    def check(self) -> None:
        return None


NO_LOCK = _NoLock()


class RunLock:
    """One writer per run directory: an advisory lock beside it, held for the whole run.

    The lock file ``.<name>.lock`` sits next to the directory (so ``--overwrite`` can
    delete the directory while holding it) and holds the holder's pid.  The kernel
    releases the lock when its process dies, so a stale file from a dead process
    is simply taken over.
    """

    def __init__(self, out: str | os.PathLike[str]) -> None:
        out = Path(out)
        self.path = out.parent / lock_name(out.name)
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
                raise OutputError(
                    f"cannot lock {str(self.out)!r}: {exc.strerror} creating {self.path}"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise OutputError(
                    f"{str(self.out)!r} is being written by another esn-fmu process (pid "
                    f"{holder}); "
                    "wait for it to finish, or choose another --out"
                ) from None
            try:  # the file may have been unlinked by its last holder between our open and our lock
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, str(os.getpid()).encode(), 0)
        except OSError as exc:  # a full disk: no lock file left behind, and a message
            os.close(fd)
            self.path.unlink(missing_ok=True)
            raise OutputError(
                f"cannot lock {str(self.out)!r}: {exc.strerror} writing {self.path}"
            ) from None
        self._fd = fd
        return self

    def check(self) -> None:
        """Nothing to check: the kernel holds the lock until this process ends."""

    def holder(self) -> str | None:
        """The pid of the process writing the run now, or ``None`` (nobody holds the lock);
        asked without taking the lock or creating its file."""
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDONLY)
        except OSError:
            return None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)  # refused while a writer holds it
        except BlockingIOError:
            return os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
        except OSError:
            return None
        finally:
            os.close(fd)  # closing drops the shared lock it may have taken
        return None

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

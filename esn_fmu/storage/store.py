"""Runs in an object store (:class:`StoreLocation`): a prefix in an fsspec filesystem, each part
put whole, the manifest one PUT, the run lock an object created by a conditional write and kept
alive by a lease."""

from __future__ import annotations


import contextlib
import getpass
import hashlib
import inspect
import json
import logging
import os
import socket
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

from ..errors import OutputError, RunError
from ..tempfiles import owned_prefix
from .location import LOCKING_PROTOCOLS, NO_LOCK, _BUCKETS, _URI, Location, lock_name

logger = logging.getLogger("esn_fmu.storage")


_LISTING_CACHES = frozenset({"s3", "s3a", "gs", "gcs"})
"""fsspec filesystems that cache directory listings unless told not to (``use_listings_cache``)."""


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

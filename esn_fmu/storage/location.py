"""Where a run lives, and a local directory as one (:class:`LocalLocation`): every file operation
a run directory needs, behind :class:`Location`; parts renamed into place, the manifest replaced
atomically, the lock an advisory ``flock``."""

from __future__ import annotations


import contextlib
import hashlib
import logging
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Iterable

from ..digest import file_sha256
from ..errors import OutputError

logger = logging.getLogger("esn_fmu.storage")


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
        if self.path.is_dir():  # and the folders left empty (a table a failed chunk began)
            folders.update(p for p in self.path.rglob("*") if p.is_dir() and not p.is_symlink())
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


ROOM_INSIDE = 48
"""Bytes a run directory's path must leave for the names written inside it (``/`` and the longest
name :mod:`esn_fmu.logs` stages there; a test holds that one to it)."""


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

"""What a chunk's task carries to a worker that shares no disk with the coordinator: the FMU as
bytes.

A task sent to an executor (a Dask cluster) must not name a file on the coordinator.
:class:`ShippedFmu` holds the ``.fmu`` file's bytes and sha256; the coordinator sends it once per
worker (Dask: scattered to every worker, :func:`esn_fmu.executors.execute`), and
:meth:`ShippedFmu.into` writes it, once per worker process, into a temporary directory of that
process's own, after checking the hash, and points the task's plant at that copy.  The directory is
removed when the worker process exits.
"""

from __future__ import annotations

import atexit
import hashlib
import shutil
import tempfile
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import FmuConfigError
from .tempfiles import owned_prefix

if TYPE_CHECKING:
    from .chunk import ChunkTask

__all__ = ["ShippedFmu"]

_EXTRACTED: dict[str, Path] = {}
"""This process's copies of shipped FMUs, by sha256."""
_LOCK = threading.Lock()


@dataclass(frozen=True, eq=False)
class ShippedFmu:
    """An FMU file as bytes, with its name and sha256 (what identifies it in the run's
    provenance)."""

    name: str
    data: bytes
    sha256: str

    @classmethod
    def read(cls, path: str | Path) -> "ShippedFmu":
        path = Path(path)
        data = path.read_bytes()
        return cls(path.name, data, hashlib.sha256(data).hexdigest())

    def __repr__(self) -> str:
        return f"ShippedFmu({self.name!r}, {len(self.data)} bytes, sha256 {self.sha256[:12]}...)"

    def local_copy(self) -> Path:
        """This process's copy of the file (written on first use), after the bytes received are
        checked against their hash (every time: a few milliseconds for a few MB)."""
        got = hashlib.sha256(self.data).hexdigest()
        if got != self.sha256:
            raise FmuConfigError(
                f"FMU {self.name}: the bytes this worker received have sha256 {got[:12]}..., "
                f"not {self.sha256[:12]}... as sent: damaged in transit"
            )
        with _LOCK:
            found = _EXTRACTED.get(self.sha256)
            if found is not None and found.is_file():
                return found
            folder = Path(tempfile.mkdtemp(prefix=owned_prefix("shipped")))
            atexit.register(shutil.rmtree, folder, True)
            path = folder / self.name
            path.write_bytes(self.data)
            _EXTRACTED[self.sha256] = path
            return path

    def into(self, task: "ChunkTask") -> "ChunkTask":
        """``task`` with its FMU plant opened from this process's copy."""
        return _with_fmu_path(task, self.local_copy())

    def strip(self, task: "ChunkTask") -> "ChunkTask":
        """``task`` naming the FMU by its file name only (the worker puts its own copy there:
        :meth:`into`)."""
        return _with_fmu_path(task, Path(self.name))


def _with_fmu_path(task: "ChunkTask", path: Path) -> "ChunkTask":
    fmu = task.config.fmu
    if fmu is None:  # pragma: no cover - only FMU tasks are shipped with one
        return task
    return replace(task, config=replace(task.config, plant=replace(fmu, path=path)))

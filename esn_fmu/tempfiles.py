"""Temporary files and folders of esn-fmu, each named after the process that owns it.

Every temporary name esn-fmu makes outside a run directory (a worker's scratch folder, an extracted
FMU, a part staged for an object store, a report staged before upload) starts with
:func:`owned_prefix`, which holds the owner's pid.  A process killed by SIGKILL removes nothing; the
next run sweeps what such a process left (:func:`sweep_orphans`): a name of this host (its tag, so
machines or containers sharing a temporary directory never sweep each other's) whose pid is no live
process.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import shutil
import socket
import tempfile
from pathlib import Path

__all__ = ["owned_prefix", "sweep_orphans"]

logger = logging.getLogger(__name__)

_OWNED = re.compile(r"\.?esn-fmu-pid(\d+)-([0-9a-f]{8})-")


def _host() -> str:
    """This host's tag in temporary names: 8 hex digits of its name's hash."""
    return hashlib.sha256(socket.gethostname().encode()).hexdigest()[:8]


def owned_prefix(kind: str, *, hidden: bool = False) -> str:
    """The prefix of a temporary name of ``kind`` owned by this process on this host (for
    ``mkdtemp``/``mkstemp``)."""
    return f"{'.' if hidden else ''}esn-fmu-pid{os.getpid()}-{_host()}-{kind}-"


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):  # another user's process; a number no pid can be
        return True
    return True


def sweep_orphans(directory: str | os.PathLike[str] | None = None) -> int:
    """Remove the temporary files and folders in ``directory`` (the temporary directory) whose
    owner process is gone; returns how many.  Best effort: what cannot be removed stays,
    silently."""
    where = Path(directory if directory is not None else tempfile.gettempdir())
    removed, host = 0, _host()
    try:
        entries = list(where.iterdir())
    except OSError:
        return 0
    for entry in entries:
        match = _OWNED.match(entry.name)
        if match is None or match.group(2) != host or _alive(int(match.group(1))):
            continue
        try:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
            removed += 1
        except OSError:
            continue
    if removed:
        logger.info(
            "removed %d temporary file(s) left in %s by esn-fmu processes that were killed",
            removed,
            where,
        )
    return removed

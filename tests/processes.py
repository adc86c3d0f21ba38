"""Helpers of the tests that start, signal and watch processes (Linux /proc)."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import time
from pathlib import Path


def wait_for(predicate, timeout: float = 60.0) -> bool:
    """Whether ``predicate()`` became true within ``timeout`` seconds (polled)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return False


def children(pid: int) -> set[int]:
    """The pids whose parent is ``pid``."""
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(entry.name))
    return out


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie does not)."""
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def refused(result, *says: str) -> None:
    """An ``esn-fmu`` command that refused its input: exit 2, each of ``says`` in what it wrote to
    stderr, and no traceback."""
    assert result.returncode == 2, result.stderr
    for text in says:
        assert text in result.stderr, result.stderr
    assert "Traceback" not in result.stderr, result.stderr


def esn_fmu(line: str, cwd: Path, *, env: dict | None = None, **popen) -> subprocess.Popen:
    """Start ``esn-fmu`` with the command line ``line`` (split as a shell splits it) in ``cwd``,
    its output piped as text; ``env`` is added to this process's environment (with Python's
    warnings off), ``popen`` goes to :class:`subprocess.Popen`
    (``start_new_session=True``...)."""
    return subprocess.Popen(
        [sys.executable, "-m", "esn_fmu", *shlex.split(line)],
        cwd=cwd,
        env={**os.environ, "PYTHONWARNINGS": "ignore", **(env or {})},
        stdout=popen.pop("stdout", subprocess.PIPE),
        stderr=popen.pop("stderr", subprocess.PIPE),
        text=True,
        **popen,
    )

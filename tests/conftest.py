"""Shared fixtures: small runs reused across tests, and a CLI runner in a subprocess."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

# the helpers beside this file (processes.py) are importable from every folder of tests
sys.path.insert(0, str(Path(__file__).resolve().parent))


@pytest.fixture
def run_cli(tmp_path: Path):
    """Run ``esn-fmu ARGS`` in a fresh Python process; returns the CompletedProcess.  A first
    argument with spaces is a command line, split as a shell splits it
    (``run_cli("run --steps 20 --out r")``); the arguments after it are passed as they are."""

    def _run(*args: str, timeout: float = 600) -> subprocess.CompletedProcess[str]:
        if args and " " in args[0]:
            args = (*shlex.split(args[0]), *args[1:])
        env = {**os.environ, "PYTHONWARNINGS": "ignore"}
        return subprocess.run(
            [sys.executable, "-m", "esn_fmu", *args],
            capture_output=True,
            text=True,
            cwd=tmp_path,
            env=env,
            timeout=timeout,
        )

    return _run


def pytest_collection_modifyitems(items):
    """Markers per resource: a test of the session's reproduction (``esn-fmu reproduce``, half
    a minute) is slow, whatever its own body costs."""
    for item in items:
        if "reproduction" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def reproduction(tmp_path_factory):
    """``esn-fmu reproduce --seeds 3`` once per test session: (results directory,
    CompletedProcess)."""
    out = tmp_path_factory.mktemp("reproduce") / "results"
    result = subprocess.run(
        [sys.executable, *"-m esn_fmu reproduce --seeds 3 --out".split(), str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    return out, result


@pytest.fixture
def esn_logs(caplog, monkeypatch):
    """``caplog`` with every ``esn_fmu`` logger enabled (a Dask test's logging.config may have
    disabled them)."""
    import logging

    for name, logger in list(logging.Logger.manager.loggerDict.items()):
        if name.startswith("esn_fmu") and isinstance(logger, logging.Logger):
            monkeypatch.setattr(logger, "disabled", False)
    return caplog

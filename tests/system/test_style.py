"""The formatter decides the layout and the linter finds unused names and other slips.

ruff, line length 100, configured in pyproject.toml; both run here, so the README's test command
checks them (ruff comes with the test extra).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _ruff(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ruff", *args], capture_output=True, text=True, cwd=ROOT
    )


def test_every_python_file_is_formatted_by_ruff():
    result = _ruff("format", "--check", ".")
    assert result.returncode == 0, f"run 'ruff format .':\n{result.stdout}{result.stderr}"


def test_ruff_finds_nothing_to_fix():
    result = _ruff("check", ".")
    assert result.returncode == 0, f"run 'ruff check .':\n{result.stdout}{result.stderr}"

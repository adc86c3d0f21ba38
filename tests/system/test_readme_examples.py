"""The README's examples run as written (with fewer seeds): a newcomer's first commands must not
have rotted."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
FENCE = re.compile(r"```(bash|python)\n(.*?)```", re.S)


def _examples(kind: str) -> list[str]:
    return [body for lang, body in FENCE.findall((ROOT / "README.md").read_text()) if lang == kind]


def _fewer_seeds(code: str) -> str:
    return re.sub(r"range\((100|1000|20)\)", "range(3)", code).replace("--seeds 100", "--seeds 3")


def test_the_readme_fmu_and_api_examples_run_as_written(tmp_path):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    bash = [b for b in _examples("bash") if "build-fmus" in b]
    assert len(bash) == 1
    commands = _fewer_seeds(bash[0]).replace("\\\n", " ")
    for line in commands.splitlines():
        command = line.split("#")[0].strip()
        if command:
            result = subprocess.run(
                command,
                shell=True,
                cwd=tmp_path,
                env=env,
                capture_output=True,
                text=True,
                timeout=600,
            )
            assert result.returncode == 0, (command, result.stderr[-2000:])
    python = [p for p in _examples("python") if "from esn_fmu import" in p]
    assert len(python) >= 2
    for i, code in enumerate(python):
        if "PlantBase" in code:
            continue  # docs/usage.md's example, not the README's
        script = tmp_path / f"example{i}.py"
        script.write_text(_fewer_seeds(code).replace('out="runs/tank"', 'out="runs/tank-py"'))
        result = subprocess.run(
            [sys.executable, str(script)],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert result.returncode == 0, (code, result.stderr[-2000:])

"""Every shell and Python block of README.md and docs/*.md runs as written (with fewer seeds, steps
and trials), and every flag the docs name exists: a newcomer's first commands must not have rotted.

A page is read top to bottom: its blocks run in order in a fresh directory of its own, with only
the files the page itself says the reader has (:data:`READER_FILES`).  What cannot run here (an
install, a cluster, an object store with credentials) is named in :data:`NOT_HERE` with where
the same calls are tested instead; each entry must still match the docs, so none outlives its
block.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = ["README.md", *sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^ *```(bash|python|toml)\n(.*?)^ *```", re.S | re.M)

NOT_HERE = {
    # (page, what the block says): why the block does not run here, and where it is tested
    ("README.md", "esn-fmu reproduce --seeds 1000"): "the main job and its install: .ci/run "
    "installs, tests/analysis/test_report.py reproduces the paper at 3 seeds",
    ("README.md", "python -m pytest"): "the test command itself",
    ("docs/scale-out.md", 'pip install "esn-fmu[cloud]"'): "an object store with credentials; "
    "tests/esn_fmu/test_storage.py runs these commands against a moto S3 server",
    ("docs/scale-out.md", 'options = {"endpoint_url": "http://minio.local:9000"}'): "an object "
    "store; tests/esn_fmu/test_storage.py runs run and read_log on s3:// against moto",
    ("docs/scale-out.md", "from dask_kubernetes.operator import KubeCluster"): "Kubernetes, "
    "Coiled and SLURM clusters are not on this machine",
}
NOT_HERE_LINES = {
    # (page, what the line says): why that one command of its block does not run here
    ("docs/scale-out.md", "--scheduler tcp://host:8786"): "an existing Dask cluster; "
    "tests/esn_fmu/test_executors.py runs the same calls on a LocalCluster",
}

READER_FILES = {
    # page -> files its text says the reader has (their own reference, their own study file)
    "docs/usage.md": {
        "my_reference.csv": "target\n" + "".join(f"{1 + 0.5 * (k >= 100)}\n" for k in range(300)),
        "levels.csv": "h1,h2\n" + "14.0,11.0\n" * 300,
        "study.toml": "the page's own study file",
    },
    "docs/export.md": {"study.toml": "docs/usage.md's study file"},
}

SMALLER = [  # (pattern, replacement): the same commands on fewer seeds, steps and trials
    (r"--seeds \d+", "--seeds 4"),  # the docs export seed 3
    (r"--steps \d+", "--steps 200"),
    (r"--trials \d+", "--trials 2"),
    (r"--timeout \d+", "--timeout 1"),
    (r"range\((\d+), \d+\)", r"range(\1, \1 + 2)"),
    (r"range\(\d+\)", "range(4)"),
    (r"\bsteps=\d+", "steps=200"),
    (r"\btrials=\d+", "trials=2"),
    (r"^seeds = \d+", "seeds = 4"),
    (r"^steps = \d+", "steps = 200"),
    (r"for k in range\(4\)", "for k in range(500)"),  # the FMPy loop's steps are not seeds
]


def _smaller(text: str) -> str:
    for pattern, replacement in SMALLER:
        text = re.sub(pattern, replacement, text, flags=re.M)
    if re.match(r"esn-fmu (run|tune) ", text) and "--help" not in text:  # the defaults, smaller
        for flag, value in (("--seeds", "4"), ("--steps", "200")):
            if flag not in text and "--config" not in text:
                text += f" {flag} {value}"
        if text.startswith("esn-fmu tune") and "--trials" not in text and "--timeout" not in text:
            text += " --trials 2"
    return text


def _blocks(page: str) -> list[tuple[str, str]]:
    return [(lang, body) for lang, body in FENCE.findall((ROOT / page).read_text())]


def _not_here(page: str, text: str, table: dict = NOT_HERE) -> str | None:
    for (where, what), why in table.items():
        if where == page and what in text:
            return why
    return None


def _commands(body: str) -> list[str]:
    """A shell block's commands: continuation lines joined, comments and blank lines left out."""
    joined = re.sub(r"\\\n\s*", " ", body)
    return [c for c in (line.split(" #")[0].strip() for line in joined.splitlines()) if c]


def _study_file() -> str:
    return next(body for lang, body in _blocks("docs/usage.md") if lang == "toml")


def test_every_entry_of_not_here_still_names_a_block_of_its_page():
    for (page, what), why in {**NOT_HERE, **NOT_HERE_LINES}.items():
        assert any(what in body for _, body in _blocks(page)), (page, what, why)


@pytest.mark.slow
@pytest.mark.parametrize("page", [p for p in PAGES if any(k != "toml" for k, _ in _blocks(p))])
def test_every_block_of_the_page_runs_as_written(page, tmp_path):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    for name, text in READER_FILES.get(page, {}).items():
        (tmp_path / name).write_text(_smaller(_study_file()) if name == "study.toml" else text)
    ran = 0
    for i, (lang, body) in enumerate(_blocks(page)):
        if lang == "toml" or _not_here(page, body):
            continue
        if lang == "python":
            script = tmp_path / f"block{i}.py"
            script.write_text(_smaller(body))
            commands = [f"{sys.executable} {script.name}"]
        else:
            commands = [
                _smaller(c) for c in _commands(body) if not _not_here(page, c, NOT_HERE_LINES)
            ]
        for command in commands:
            result = subprocess.run(
                command,
                shell=True,
                cwd=tmp_path,
                env=env,
                capture_output=True,
                text=True,
                timeout=600,
            )
            assert result.returncode == 0, (page, command, result.stderr[-3000:])
            ran += 1
    assert ran, f"{page}: no block ran"


def _esn_fmu_flags() -> dict[str, set[str]]:
    """Every subcommand's option strings (``""``: the top-level parser's)."""
    from esn_fmu.cli import make_parser

    parser = make_parser()
    out = {"": {s for a in parser._actions for s in a.option_strings}}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out[name] = {s for a in sub._actions for s in a.option_strings}
    return out


def _code_of(page: str) -> list[str]:
    """The page's code: every block and every inline `code` span."""
    text = (ROOT / page).read_text()
    return [body for _, body in _blocks(page)] + re.findall(r"`([^`\n]+)`", text)


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES)
def test_every_flag_the_docs_give_a_command_exists(page):
    """``esn-fmu CMD ... --flag`` and ``python benchmarks/X.py ... --flag``: each flag is one that
    command takes (the docs named ``--save-every``, which never existed)."""
    flags = _esn_fmu_flags()
    every = set().union(*flags.values())
    wrong = []
    for code in _code_of(page):
        for line in re.sub(r"\\\n\s*", " ", code).splitlines():
            line = line.split(" #")[0]
            if "esn-fmu" not in line and "benchmarks/" not in line:  # a flag named on its own
                for flag in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", line):
                    if flag not in every and flag not in OTHER_TOOLS:
                        wrong.append(flag)
            for match in re.finditer(r"esn-fmu(?: (?P<cmd>[a-z][a-z-]*))?(?P<rest>[^|;&`]*)", line):
                known = flags.get(match["cmd"] or "", flags[""])
                for flag in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", match["rest"]):
                    if flag not in known | flags[""]:
                        wrong.append(f"esn-fmu {match['cmd']} {flag}")
            for match in re.finditer(r"python (benchmarks/\w+\.py)(?P<rest>[^|;&`]*)", line):
                helped = _help_of(match[1])
                for flag in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", match["rest"]):
                    if flag not in helped:
                        wrong.append(f"{match[1]} {flag}")
    assert not wrong, f"{page} names flags its commands do not take: {sorted(set(wrong))}"


OTHER_TOOLS = {"--sync": "jupytext", "--mount": "unshare", "--nthreads": "dask worker"}
"""Flags the docs name of tools that are not esn-fmu's."""

_HELP: dict[str, str] = {}


def _help_of(script: str) -> str:
    if script not in _HELP:
        result = subprocess.run(
            [sys.executable, str(ROOT / script), "--help"],
            capture_output=True,
            text=True,
            timeout=120,
            cwd=ROOT,
        )
        assert result.returncode == 0, (script, result.stderr[-2000:])
        _HELP[script] = result.stdout
    return _HELP[script]

"""Temporary files are named after their owner process, and what a killed process left is swept
by the next run."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

from esn_fmu import RunConfig, run
from esn_fmu.tempfiles import owned_prefix, sweep_orphans


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_a_temporary_name_holds_its_owners_pid():
    assert owned_prefix("chunk-3") == f"esn-fmu-pid{os.getpid()}-chunk-3-"
    assert owned_prefix("log-part", hidden=True).startswith(f".esn-fmu-pid{os.getpid()}-")


def test_what_a_killed_process_left_is_swept_and_nothing_else(tmp_path):
    dead, alive = _dead_pid(), os.getppid()
    orphan = tmp_path / f"esn-fmu-pid{dead}-chunk-0-abc"
    (orphan / "fmu").mkdir(parents=True)
    (orphan / "fmu" / "model.so").write_bytes(b"x")
    staged = tmp_path / f".esn-fmu-pid{dead}-log-part-00000.parquet.xyz.tmp"
    staged.write_bytes(b"x")
    kept = [
        tmp_path / f"esn-fmu-pid{alive}-chunk-1-def",
        tmp_path / f"esn-fmu-pid{os.getpid()}-tank-ghi",
        tmp_path / "esn-fmu-chunk-2-old",
        tmp_path / "someone-elses",
    ]
    for path in kept:
        path.mkdir()
    assert sweep_orphans(tmp_path) == 2
    assert not orphan.exists() and not staged.exists()
    assert all(path.exists() for path in kept)


def test_a_run_sweeps_the_temporary_directory_first(tmp_path, monkeypatch):
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    orphan = scratch / f"esn-fmu-pid{_dead_pid()}-chunk-0-abc"
    orphan.mkdir()
    (orphan / "task.pickle").write_bytes(b"x")
    run(RunConfig(method="fb", steps=10), [0], tmp_path / "r")
    assert not orphan.exists()

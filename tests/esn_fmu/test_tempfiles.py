"""Temporary files are named after their owner process and host, and what a killed process of this
host left is swept by the next run."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

from esn_fmu import RunConfig, run
from esn_fmu.tempfiles import _host, owned_prefix, sweep_orphans


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


def test_a_temporary_name_holds_its_owners_pid_and_host():
    assert owned_prefix("chunk-3") == f"esn-fmu-pid{os.getpid()}-{_host()}-chunk-3-"
    assert owned_prefix("log-part", hidden=True).startswith(f".esn-fmu-pid{os.getpid()}-{_host()}-")


def test_what_a_killed_process_of_this_host_left_is_swept_and_nothing_else(tmp_path):
    dead, alive, host = _dead_pid(), os.getppid(), _host()
    orphan = tmp_path / f"esn-fmu-pid{dead}-{host}-chunk-0-abc"
    (orphan / "fmu").mkdir(parents=True)
    (orphan / "fmu" / "model.so").write_bytes(b"x")
    staged = tmp_path / f".esn-fmu-pid{dead}-{host}-log-part-00000.parquet.xyz.tmp"
    staged.write_bytes(b"x")
    other_host = "0" * 8 if host != "0" * 8 else "1" * 8
    kept = [
        tmp_path / f"esn-fmu-pid{alive}-{host}-chunk-1-def",
        tmp_path / f"esn-fmu-pid{os.getpid()}-{host}-tank-ghi",
        tmp_path / f"esn-fmu-pid{dead}-{other_host}-chunk-0-jkl",  # another machine's, same pid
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
    orphan = scratch / f"esn-fmu-pid{_dead_pid()}-{_host()}-chunk-0-abc"
    orphan.mkdir()
    (orphan / "task.pickle").write_bytes(b"x")
    run(RunConfig(method="fb", steps=10), [0], tmp_path / "r")
    assert not orphan.exists()

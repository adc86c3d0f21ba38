"""Reliability, third round: the failures an adversarial probe found (issue 21), each a case that failed before
its fix. The earlier rounds' cases stay in tests/test_reliability.py."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from esn_fmu import read_log, read_manifest
from plant_models.fmus import build_fmu


def test_a_worker_whose_result_is_larger_than_a_pipe_buffer_does_not_hang_its_run(run_cli, tmp_path):
    """Case 1: an isolated FMU chunk of 12,000 seeds; its record (every seed) is far above a pipe's 64 kB."""
    fmu = build_fmu("tank", 2)
    result = run_cli("run", "--fmu", str(fmu), "--step-size", "1", "--seeds", "12000", "--seed-start",
                     "1000000000000", "--chunk-size", "12000", "--steps", "7", "--out", "b", "--quiet", timeout=300)
    assert result.returncode == 0, result.stderr
    assert read_manifest(tmp_path / "b")["status"] == "complete"
    assert len(read_log(tmp_path / "b", seeds=[1000000000000, 1000000011999])) == 14


def _wait_for(condition, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.1)
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_ends_a_run_whose_worker_is_stopped_and_leaves_nothing_behind(tmp_path):
    """Case 2: a SIGSTOPped worker no longer keeps an interrupted coordinator waiting."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "TMPDIR": str(tmp_path / "tmp")}
    (tmp_path / "tmp").mkdir()
    coordinator = subprocess.Popen([sys.executable, "-m", "esn_fmu", "run", "--executor", "processes", "--workers",
                                    "2", "--seeds", "400", "--chunk-size", "100", "--steps", "20000", "--out", "r",
                                    "--quiet"], cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True)
    try:
        def workers():
            out = []
            for entry in Path("/proc").iterdir():
                if entry.name.isdigit():
                    try:
                        stat = (entry / "stat").read_text()
                    except OSError:
                        continue
                    if int(stat.rsplit(")", 1)[1].split()[1]) == coordinator.pid:
                        out.append(int(entry.name))
            return out

        assert _wait_for(lambda: len(workers()) >= 2, timeout=120)
        stopped = workers()
        for pid in stopped:
            os.kill(pid, signal.SIGSTOP)
        coordinator.send_signal(signal.SIGINT)
        coordinator.wait(timeout=30)
        assert coordinator.returncode == 1 and "interrupted" in coordinator.stderr.read()
        assert _wait_for(lambda: not any(Path(f"/proc/{pid}").exists() and
                                         (Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z")
                                         for pid in stopped), timeout=10)
        assert list((tmp_path / "tmp").iterdir()) == []  # the workers' scratch directories are gone
        assert not list((tmp_path / "r").rglob("*.tmp"))
        assert read_manifest(tmp_path / "r")["status"] == "incomplete"
    finally:
        if coordinator.poll() is None:
            coordinator.kill()

"""Scale-out and reliability: executors give the same rows, killed runs resume, crashes stay in
their chunk."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import tempfile
import time
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from esn_fmu import ControllerConfig, RunConfig, RunError
from esn_fmu.fmu import ARCHIVE_LIMITS, FmuConfigError, FmuPlantConfig, open_fmu
from esn_fmu.logs import read_log, read_manifest, read_seeds
from esn_fmu.runner import run
from plant_models.fmus import build_fmu
from fmu_files import failing
from processes import esn_fmu

CFG = RunConfig(method="esn+fb", steps=400)


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    out = tmp_path_factory.mktemp("scale") / "in-process"
    run(CFG, range(64), out, chunk_size=16)
    return read_log(out), read_seeds(out)


@pytest.mark.slow
def test_a_real_dask_local_cluster_gives_the_same_parquet_row_for_row(in_process, tmp_path):
    from distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        run(CFG, range(64), tmp_path / "dask", chunk_size=16, executor=client.get_executor())
    pd.testing.assert_frame_equal(read_log(tmp_path / "dask"), in_process[0])
    pd.testing.assert_frame_equal(read_seeds(tmp_path / "dask"), in_process[1])


@pytest.mark.slow
def test_local_processes_give_the_same_parquet_row_for_row(in_process, tmp_path):
    run(CFG, range(64), tmp_path / "pool", chunk_size=8, executor="processes", workers=2)
    pd.testing.assert_frame_equal(read_log(tmp_path / "pool"), in_process[0])


@pytest.mark.slow
def test_the_cli_runs_on_a_local_dask_cluster(run_cli, tmp_path):
    result = run_cli("run --seeds 8 --steps 100 --chunk-size 4 --dask-local 2 --out dask --quiet")
    assert result.returncode == 0, result.stderr
    assert read_manifest(tmp_path / "dask")["status"] == "complete"


def _kill_midway(args: list[str], out: Path, cwd: Path) -> None:
    """Start ``esn-fmu ARGS`` and SIGKILL it once some but not all chunks are recorded."""
    proc = esn_fmu(shlex.join(args), cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline:
            try:
                parts = json.loads((out / "run.json").read_text())["parts"]
            except (OSError, ValueError):
                parts = {}
            if len(parts) >= 2:
                break
            if proc.poll() is not None:
                pytest.fail("the run finished before it could be killed")
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=60)


@pytest.mark.slow
def test_a_run_killed_with_sigkill_reads_back_cleanly_and_resume_completes_it(run_cli, tmp_path):
    args = [
        *(
            "run --method esn+fb --seeds 48 --steps 3000 --chunk-size 4 --quiet "
            "--executor inprocess"
        ).split(),
    ]
    out = tmp_path / "killed"
    _kill_midway([*args, "--out", str(out)], out, tmp_path)
    manifest = read_manifest(out)
    assert manifest["status"] == "running" and 2 <= len(manifest["parts"]) < 12
    partial = read_log(out)  # only complete chunks, never a temporary file
    done = sorted(int(c) for c in manifest["parts"])
    assert sorted(partial["seed"].unique()) == [s for c in done for s in range(4 * c, 4 * c + 4)]
    assert len(partial) == 4 * len(done) * 3000
    resumed = run_cli(*args, "--out", str(out), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert read_manifest(out)["status"] == "complete"
    full = run_cli(*args, "--out", str(tmp_path / "full"))
    assert full.returncode == 0
    pd.testing.assert_frame_equal(read_log(out), read_log(tmp_path / "full"))
    pd.testing.assert_frame_equal(read_seeds(out), read_seeds(tmp_path / "full"))


@pytest.mark.slow
def test_resume_refuses_different_settings(run_cli, tmp_path):
    assert run_cli("run --seeds 4 --steps 50 --out r --quiet").returncode == 0
    result = run_cli("run --seeds 4 --steps 60 --out r --resume")
    assert result.returncode == 2 and "different config" in result.stderr


@pytest.mark.slow
def test_a_segfaulting_fmu_under_isolation_fails_only_its_chunk(tmp_path, monkeypatch):
    # every temporary directory, this process's and the workers', goes here: none may be left behind
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    monkeypatch.setenv("TMPDIR", str(scratch))
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    # the instance of seed 3 (chunk 1 of 3) dereferences a null pointer at step 25
    config = RunConfig(method="fb", steps=60, plant=failing(fail_step=25, fail_mode=4, fail_seed=3))
    with pytest.raises(RunError) as info:
        run(config, range(6), tmp_path / "iso", chunk_size=2, isolate=True, workers=2)
    message = str(info.value)
    assert "1 of 3 chunks failed" in message
    assert (
        "chunk 1 (seeds 2..3): the process running FMU faulty-fmi2.fmu died from signal SIGSEGV "
        "at step 25, t = 25"
    ) in message
    manifest = read_manifest(tmp_path / "iso")
    assert manifest["status"] == "incomplete"
    assert {c: r["status"] for c, r in manifest["parts"].items()} == {
        "00000": "complete",
        "00001": "crashed",
        "00002": "complete",
    }
    log = read_log(tmp_path / "iso")  # this process survived and reads the chunks that finished
    assert sorted(log["seed"].unique()) == [0, 1, 4, 5] and len(log) == 4 * 60
    assert not list((tmp_path / "iso").rglob("*.tmp"))
    assert not list(scratch.iterdir())  # the crashed worker's extracted FMU is gone too


@pytest.mark.slow
def test_isolated_chunks_give_the_same_rows_as_in_process(tmp_path):
    config = RunConfig(
        method="esn+fb", steps=80, plant=FmuPlantConfig(path=build_fmu("nonlinear_plant", 3))
    )
    for out, isolate in (("iso", True), ("in", False)):
        run(config, range(6), tmp_path / out, chunk_size=2, isolate=isolate)
    pd.testing.assert_frame_equal(read_log(tmp_path / "iso"), read_log(tmp_path / "in"))


@pytest.mark.slow
def test_fmu_runs_are_isolated_by_default_and_built_in_runs_are_not(tmp_path):
    """Every chunk of an FMU run, one chunk or several, runs in a process of its own (its record
    says which)."""
    fmu = FmuPlantConfig(path=build_fmu("nonlinear_plant", 2))
    run(RunConfig(method="fb", steps=20, plant=fmu), range(4), tmp_path / "a", chunk_size=2)
    run(RunConfig(method="fb", steps=20, plant=fmu), range(2), tmp_path / "b", chunk_size=2)
    run(RunConfig(method="fb", steps=20), range(4), tmp_path / "c", chunk_size=2)
    pids = {
        name: {p["pid"] for p in read_manifest(tmp_path / name)["parts"].values()} for name in "abc"
    }
    assert os.getpid() not in pids["a"] | pids["b"] and len(pids["a"]) == 2
    assert pids["c"] == {os.getpid()}


_COUNT_PARSES = """
import os
import fmpy
import fmpy.model_description

_read = fmpy.model_description.read_model_description


def _counted(*args, **kwargs):
    with open(os.environ["ESN_FMU_TEST_PARSES"], "a") as log:
        log.write(f"{os.getpid()}\\n")
    return _read(*args, **kwargs)


fmpy.read_model_description = fmpy.model_description.read_model_description = _counted
"""


@pytest.mark.slow
def test_the_coordinator_parses_the_model_description_once_and_its_workers_never(tmp_path):
    """A 47 MB modelDescription.xml (a large Modelica export) was parsed again in every worker
    process, 20 s and 1 GB each; the workers now get the coordinator's, cut to what they use.
    Every process that reads one is logged (fmpy's reader wrapped at interpreter start)."""
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(_COUNT_PARSES)
    parses = tmp_path / "parses.txt"
    env = {
        "PYTHONPATH": os.pathsep.join([str(hook), os.environ.get("PYTHONPATH", "")]),
        "ESN_FMU_TEST_PARSES": str(parses),
    }
    process = esn_fmu(
        f"run --fmu {build_fmu('room_heater', 2)} --step-level 298.15 --seeds 6 --chunk-size 2 "
        "--steps 30 --executor processes --workers 2 --out r --quiet",
        tmp_path,
        env=env,
    )
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    pids = {int(line) for line in parses.read_text().split()}
    workers = {p["pid"] for p in read_manifest(tmp_path / "r")["parts"].values()}
    assert len(workers) == 3 and not (pids & workers)  # three chunks, three worker processes
    assert len(pids) == 1  # the coordinator's


def test_divergent_seeds_under_random_rls_are_flagged_and_counted_not_fatal(tmp_path):
    cfg = RunConfig(
        method="esn", steps=2000, controller=ControllerConfig(alpha=1e-8, forgetting_factor=0.5)
    )
    summary = run(cfg, range(8), tmp_path / "div", chunk_size=3)
    seeds = read_seeds(tmp_path / "div")
    assert summary.n_diverged == int(seeds["diverged_at"].notna().sum()) > 0
    assert read_manifest(tmp_path / "div")["status"] == "complete"


# ---- untrusted FMU archives ---------------------------------------------------------------------


def _copy_with(src: Path, dst: Path, extra: dict[str, bytes] | None = None, xml=None) -> Path:
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml" and xml is not None:
                data = xml(data.decode()).encode()
            zout.writestr(info, data)
        for name, data in (extra or {}).items():
            zout.writestr(name, data)
    return dst


def test_a_zip_bomb_is_refused(tmp_path):
    bomb = _copy_with(
        build_fmu("nonlinear_plant", 2),
        tmp_path / "bomb.fmu",
        extra={"resources/zeros.bin": b"\0" * (40 * 1024**2)},
    )
    with pytest.raises(FmuConfigError, match="compression ratio .* possible zip bomb"):
        open_fmu(bomb)


def test_a_zip_bomb_of_many_entries_each_under_the_entry_check_is_refused(tmp_path, monkeypatch):
    monkeypatch.setitem(
        ARCHIVE_LIMITS, "checked", 1024**2
    )  # as the default 10 MiB, at a tenth of the size
    zeros = {
        f"resources/zeros-{i:03d}.bin": b"\0" * 1024**2 for i in range(19)
    }  # each exactly at the check
    bomb = _copy_with(build_fmu("nonlinear_plant", 2), tmp_path / "bomb.fmu", extra=zeros)
    with pytest.raises(
        FmuConfigError, match="ratio of .* for the whole archive, above 200:1 .*zip bomb"
    ):
        open_fmu(bomb)


def test_too_many_files_or_bytes_are_refused(tmp_path, monkeypatch):
    src = build_fmu("nonlinear_plant", 2)
    monkeypatch.setitem(ARCHIVE_LIMITS, "files", 5)
    with pytest.raises(FmuConfigError, match="entries, more than the limit of 5"):
        open_fmu(src)
    monkeypatch.setitem(ARCHIVE_LIMITS, "files", 10_000)
    monkeypatch.setitem(ARCHIVE_LIMITS, "bytes", 1000)
    with pytest.raises(FmuConfigError, match="bytes uncompressed, more than the limit"):
        open_fmu(src)


@pytest.mark.parametrize("entry", ["../evil.txt", "/etc/evil.txt", "resources/../../evil.txt"])
def test_an_archive_entry_escaping_the_extraction_directory_is_refused(tmp_path, entry):
    bad = _copy_with(
        build_fmu("nonlinear_plant", 2), tmp_path / "traversal.fmu", extra={entry: b"x"}
    )
    with pytest.raises(FmuConfigError, match="outside the FMU directory"):
        open_fmu(bad)
    assert not (tmp_path / "evil.txt").exists()


def test_a_model_description_with_entities_is_refused(tmp_path):
    def add_entity(xml: str) -> str:
        head, rest = xml.split("\n", 1)
        return (
            head
            + '\n<!DOCTYPE lolz [<!ENTITY lol "lol">]>\n'
            + rest.replace('description="', 'description="&lol;', 1)
        )

    bad = _copy_with(build_fmu("nonlinear_plant", 2), tmp_path / "entities.fmu", xml=add_entity)
    with pytest.raises(FmuConfigError, match="DOCTYPE or entities"):
        open_fmu(bad)


@pytest.mark.slow
def test_a_task_in_a_worker_of_its_own_gives_its_result_its_error_or_how_it_died():
    """run_isolated: native code that crashes ends the worker, not the caller."""
    from functools import partial

    from esn_fmu.errors import ConfigError
    from esn_fmu.executors import run_isolated
    from esn_fmu.hyper import parse_hyper

    assert run_isolated(partial(sum, [1, 2, 3]), "adding") == 6
    with pytest.raises(ConfigError, match="k_p='N\\(0,1\\)'"):  # an esn-fmu error, as raised
        run_isolated(partial(parse_hyper, "N(0,1)", name="k_p"), "refusing")
    with pytest.raises(FmuConfigError, match="exiting.*exit code 3"):
        run_isolated(partial(os._exit, 3), "exiting")


def test_a_workers_death_is_said_by_its_signal_or_exit_code():
    from esn_fmu.executors import _death_cause

    assert _death_cause(-signal.SIGSEGV) == "signal SIGSEGV"
    assert _death_cause(3) == "exit code 3"

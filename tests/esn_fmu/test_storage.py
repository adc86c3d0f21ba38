"""Runs written to and read from object storage, and a Dask cluster whose workers share no disk with
the coordinator (esn_fmu.storage).

An S3-compatible server (moto's server mode, its own process on a free port) stands in for S3; the
cluster is a real ``dask scheduler`` and ``dask worker`` processes, one of them in its own mount
namespace with the coordinator's temporary directory hidden under an empty tmpfs.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pandas as pd
import pytest

from esn_fmu import RunConfig, read_log, read_manifest, read_seeds
from esn_fmu.errors import DataError, OutputError
from esn_fmu.runner import run
from esn_fmu.storage import LOCK_LEASE, locate
from plant_models.fmus import build_fmu

from processes import wait_for

pytest.importorskip("s3fs", reason="object storage tests need s3fs (pip install -e '.[test]')")
pytest.importorskip(
    "moto", reason="object storage tests need moto's server (pip install -e '.[test]')"
)

CFG = RunConfig(method="esn+fb", steps=300)
CREDENTIALS = {
    "AWS_ACCESS_KEY_ID": "testing",
    "AWS_SECRET_ACCESS_KEY": "testing",
    "AWS_DEFAULT_REGION": "us-east-1",
}


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _listening(port: int) -> bool:
    with socket.socket() as sock:
        return sock.connect_ex(("127.0.0.1", port)) == 0


@contextlib.contextmanager
def _server(command: list[str], port: int, what: str):
    """A server process of its own, until it answers on ``port``; ended afterwards."""
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert wait_for(lambda: _listening(port), timeout=60), f"{what} did not start"
        yield
    finally:
        process.terminate()
        process.wait(timeout=30)


@pytest.fixture(scope="module")
def s3_endpoint():
    """moto's S3 server in a process of its own, on a free port."""
    port = _free_port()
    with _server(
        [sys.executable, *"-m moto.server -H 127.0.0.1 -p".split(), str(port)],
        port,
        "moto's server",
    ):
        yield f"http://127.0.0.1:{port}"


@pytest.fixture
def bucket(s3_endpoint, monkeypatch):
    """A fresh bucket; the environment says where the store is and its credentials (what a user's
    shell has)."""
    import s3fs

    monkeypatch.setenv("AWS_ENDPOINT_URL", s3_endpoint)
    for key, value in CREDENTIALS.items():
        monkeypatch.setenv(key, value)
    name = f"runs-{uuid.uuid4().hex[:12]}"
    s3fs.S3FileSystem(skip_instance_cache=True).mkdir(name)
    return name


def _store():
    """The store as a user's own s3fs sees it (no caches: another process writes it)."""
    import s3fs

    return s3fs.S3FileSystem(skip_instance_cache=True, use_listings_cache=False)


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("local") / "r"
    run(CFG, range(8), out, chunk_size=2)
    return out


@pytest.mark.slow
def test_a_run_to_s3_equals_the_same_run_written_locally_read_back_by_esn_fmu_and_by_plain_pandas(
    run_cli, bucket, local_run, s3_endpoint, tmp_path
):
    result = run_cli(
        *"run --method esn+fb --steps 300 --seeds 8 --chunk-size 2 --out".split(),
        f"s3://{bucket}/runs/r1",
        "--quiet",
    )
    assert result.returncode == 0, result.stderr
    assert f"-> s3://{bucket}/runs/r1" in result.stdout
    uri = f"s3://{bucket}/runs/r1"
    pd.testing.assert_frame_equal(read_log(uri), read_log(local_run))
    pd.testing.assert_frame_equal(read_seeds(uri), read_seeds(local_run))
    options = {"endpoint_url": s3_endpoint, "key": "testing", "secret": "testing"}
    plain = pd.read_parquet(f"{uri}/log", storage_options=options).sort_values(
        ["seed", "k"], ignore_index=True
    )
    pd.testing.assert_frame_equal(plain, read_log(local_run))
    manifest = read_manifest(uri)
    assert manifest["status"] == "complete" and len(manifest["parts"]) == 4
    # what is in the store: the parts, the manifest, nothing temporary, and no lock once the run is
    # over
    keys = sorted(k.split(f"{bucket}/", 1)[1] for k in _store().find(bucket))
    assert keys == sorted(
        ["runs/r1/run.json"]
        + [
            f"runs/r1/{t}/part-{c:05d}.parquet"
            for t in ("log", "seeds", "controller")
            for c in range(4)
        ]
    )
    assert (
        list(tmp_path.iterdir()) == []
    )  # and no local folder named "s3:" in the working directory


@pytest.mark.slow
def test_storage_options_in_the_api_reach_the_store_without_any_environment(
    bucket, s3_endpoint, monkeypatch, local_run
):
    for key in ("AWS_ENDPOINT_URL", *CREDENTIALS):
        monkeypatch.delenv(key)
    options = {"endpoint_url": s3_endpoint, "key": "testing", "secret": "testing"}
    uri = f"s3://{bucket}/api"
    summary = run(CFG, range(8), uri, chunk_size=2, storage_options=options)
    assert summary.out == uri
    pd.testing.assert_frame_equal(read_log(uri, storage_options=options), read_log(local_run))


@pytest.mark.slow
def test_a_study_file_gives_storage_options_and_a_flag_overrides_one(
    run_cli, bucket, s3_endpoint, tmp_path, monkeypatch
):
    monkeypatch.delenv("AWS_ENDPOINT_URL")
    (tmp_path / "study.toml").write_text(
        'method = "fb"\nsteps = 20\n[storage_options]\nendpoint_url = "http://127.0.0.1:1"\n'
    )
    line = f"run --config study.toml --seeds 2 --out s3://{bucket}/toml --quiet"
    result = run_cli(line, "--storage-option", f"endpoint_url={s3_endpoint}")
    assert result.returncode == 0, result.stderr
    assert (
        read_manifest(f"s3://{bucket}/toml", storage_options={"endpoint_url": s3_endpoint})[
            "status"
        ]
        == "complete"
    )


@pytest.mark.slow
def test_an_existing_run_on_s3_is_refused_then_replaced_with_overwrite(run_cli, bucket):
    line = f"run --method fb --steps 20 --seeds 2 --out s3://{bucket}/r --quiet"
    assert run_cli(line).returncode == 0
    again = run_cli(line)
    assert again.returncode == 2 and "already exists; pass --overwrite" in again.stderr
    first = read_manifest(f"s3://{bucket}/r")["run_id"]
    assert run_cli(line, "--overwrite").returncode == 0
    assert read_manifest(f"s3://{bucket}/r")["run_id"] != first


@pytest.mark.slow
def test_overwrite_on_s3_refuses_a_prefix_holding_objects_esn_fmu_did_not_write(run_cli, bucket):
    import s3fs

    line = f"run --method fb --steps 20 --seeds 2 --out s3://{bucket}/r --quiet"
    assert run_cli(line).returncode == 0
    fs = s3fs.S3FileSystem(skip_instance_cache=True)
    fs.pipe_file(f"{bucket}/r/notes/thesis.tex", b"mine")
    result = run_cli(line, "--overwrite")
    assert result.returncode == 2 and "did not write (notes/thesis.tex)" in result.stderr
    assert fs.cat_file(f"{bucket}/r/notes/thesis.tex") == b"mine"
    assert read_manifest(f"s3://{bucket}/r")["status"] == "complete"


@pytest.mark.slow
def test_a_missing_bucket_is_exit_2_before_anything_is_written(run_cli, bucket):
    result = run_cli("run --method fb --steps 20 --seeds 2 --out s3://no-such-bucket/r")
    assert (
        result.returncode == 2 and "the bucket 'no-such-bucket' does not exist" in result.stderr
    ), result.stderr


@pytest.mark.slow
def test_a_deleted_part_object_is_a_clean_error_and_resume_restores_the_run(
    run_cli, bucket, local_run
):
    uri = f"s3://{bucket}/damaged"
    line = f"run --method esn+fb --steps 300 --seeds 8 --chunk-size 2 --out {uri} --quiet"
    assert run_cli(line).returncode == 0
    _store().rm_file(f"{bucket}/damaged/log/part-00001.parquet")
    with pytest.raises(DataError, match="log/part-00001.parquet is missing"):
        read_log(uri)
    resumed = run_cli(line, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert "chunk 1: log/part-00001.parquet is missing; running it again" in resumed.stderr
    pd.testing.assert_frame_equal(read_log(uri), read_log(local_run))


@pytest.mark.slow
def test_a_replaced_part_object_is_found_by_its_hash_on_resume(run_cli, bucket, local_run):
    uri = f"s3://{bucket}/changed"
    line = f"run --method esn+fb --steps 300 --seeds 8 --chunk-size 2 --out {uri} --quiet"
    assert run_cli(line).returncode == 0
    store = _store()
    key = f"{bucket}/changed/seeds/part-00002.parquet"
    data = bytearray(store.cat_file(key))
    data[len(data) // 2] ^= 0xFF  # one flipped byte: same size, another hash
    store.pipe_file(key, bytes(data))
    resumed = run_cli(line, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert (
        "chunk 2: seeds/part-00002.parquet does not have the content that was written"
        in resumed.stderr
    )
    pd.testing.assert_frame_equal(read_seeds(uri), read_seeds(local_run))


@pytest.mark.slow
def test_one_writer_per_run_on_s3_a_lock_object_refuses_a_second_and_break_lock_clears_a_stale_one(
    run_cli, bucket
):
    uri = f"s3://{bucket}/locked"
    line = f"run --method fb --steps 20 --seeds 2 --out {uri} --quiet"
    with locate(uri).lock():  # another writer holds the run
        refused = run_cli(line)
        assert refused.returncode == 2, refused.stderr
        assert "is being written by another esn-fmu process" in refused.stderr
        assert (
            f"pid {os.getpid()}" in refused.stderr
            and f"s3://{bucket}/.locked.lock" in refused.stderr
        )
        assert not _store().exists(f"{bucket}/locked")  # nothing was written
    # a killed writer's lock stays (an object store has no process to drop it): --break-lock
    # removes it once its
    # lease has lapsed (a writer on another host, not renewed for longer than the lease)
    stale = {"host": "gone", "pid": 1, "token": "t", "renewed": time.time() - LOCK_LEASE - 5}
    _store().pipe_file(f"{bucket}/.locked.lock", json.dumps(stale).encode())
    assert run_cli(line).returncode == 2
    assert run_cli(line, "--break-lock").returncode == 0
    assert read_manifest(uri)["status"] == "complete"


def _dead_pid() -> int:
    process = subprocess.Popen([sys.executable, "-c", "pass"])
    process.wait()
    return process.pid


@pytest.mark.slow
@pytest.mark.parametrize(
    "holder", ["a live process on this host", "a writer elsewhere that renewed its lease"]
)
def test_break_lock_refuses_the_lock_of_a_live_writer(run_cli, bucket, holder):
    uri = f"s3://{bucket}/live"
    live = (
        {
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "token": "t",
            "renewed": time.time() - 3600,
        }
        if holder.startswith("a live")
        else {"host": "elsewhere", "pid": 1, "token": "t", "renewed": time.time()}
    )
    _store().pipe_file(f"{bucket}/.live.lock", json.dumps(live).encode())
    result = run_cli(*"run --method fb --steps 20 --seeds 2 --out".split(), uri, "--break-lock")
    assert result.returncode == 2 and "--break-lock: the lock on" in result.stderr
    assert "is held by a live writer" in result.stderr and "Traceback" not in result.stderr
    assert json.loads(_store().cat_file(f"{bucket}/.live.lock")) == live  # untouched
    assert not _store().exists(f"{bucket}/live")


@pytest.mark.slow
def test_break_lock_takes_the_lock_of_a_dead_process_on_this_host_at_once(run_cli, bucket):
    uri = f"s3://{bucket}/dead"
    dead = {"host": socket.gethostname(), "pid": _dead_pid(), "token": "t", "renewed": time.time()}
    _store().pipe_file(f"{bucket}/.dead.lock", json.dumps(dead).encode())
    result = run_cli(
        *"run --method fb --steps 20 --seeds 2 --out".split(),
        uri,
        "--break-lock",
        "--quiet",
    )
    assert result.returncode == 0, result.stderr
    assert read_manifest(uri)["status"] == "complete"


def test_a_writer_whose_lock_was_taken_does_not_mark_the_run_complete(bucket, monkeypatch):
    import esn_fmu.chunk
    from esn_fmu import RunError

    uri = f"s3://{bucket}/taken"
    real = esn_fmu.chunk.run_task

    def run_task_then_lose_the_lock(task, **kwargs):
        record = real(task, **kwargs)
        _store().pipe_file(
            f"{bucket}/.taken.lock", json.dumps({"host": "other", "pid": 7, "token": "x"}).encode()
        )
        return record

    monkeypatch.setattr("esn_fmu.executors.run_task", run_task_then_lose_the_lock)
    with pytest.raises(RunError, match="is no longer this run's \\(taken by other, pid 7\\)"):
        run(RunConfig(method="fb", steps=20), range(2), uri)
    assert read_manifest(uri)["status"] != "complete"
    assert (
        json.loads(_store().cat_file(f"{bucket}/.taken.lock"))["token"] == "x"
    )  # the other writer's, kept


def test_a_store_esn_fmu_cannot_lock_is_refused_unless_the_user_takes_the_single_writer_on_them(
    tmp_path,
):
    import fsspec
    from fsspec.implementations.memory import MemoryFileSystem

    class NoConditionalWrites(
        MemoryFileSystem
    ):  # a store of which esn-fmu knows no conditional write
        protocol = "nolock"

        @classmethod
        def _strip_protocol(cls, path):
            return MemoryFileSystem._strip_protocol(str(path).replace("nolock://", "memory://", 1))

    fsspec.register_implementation("nolock", NoConditionalWrites, clobber=True)
    with pytest.raises(OutputError, match="cannot lock 'nolock://b/r'.*pass --no-lock"):
        run(RunConfig(method="fb", steps=20), range(2), "nolock://b/r")
    summary = run(RunConfig(method="fb", steps=20), range(2), "nolock://b/r", lock=False)
    assert read_log(summary.out).shape == (40, 10)


# ------------------------------------------------------------------------------------------------
# a Dask cluster whose worker cannot see the coordinator's files


def _can_hide_directories() -> str | None:
    if shutil.which("unshare") is None:
        return "no unshare(1)"
    probe = subprocess.run(
        [*"unshare --mount --propagation private true".split()], capture_output=True
    )
    if probe.returncode != 0:
        return f"unshare --mount is not permitted here ({probe.stderr.decode().strip()[:100]})"
    return None


@pytest.fixture
def scheduler():
    port = _free_port()
    with _server(
        [*"dask scheduler --host 127.0.0.1 --port".split(), str(port), "--no-dashboard"],
        port,
        "the dask scheduler",
    ):
        yield f"tcp://127.0.0.1:{port}"


def _start_worker(
    address: str, env: dict, hide: Path | None = None, name: str = "w"
) -> subprocess.Popen:
    """``dask worker`` (no nanny: a killed worker stays dead), with ``hide`` covered by an empty
    tmpfs."""
    command = [
        "dask",
        "worker",
        address,
        *"--nthreads 1 --no-nanny --no-dashboard --name".split(),
        name,
    ]
    if hide is not None:
        script = f"mount -t tmpfs tmpfs {hide} && exec {' '.join(command)}"
        command = [*"unshare --mount --propagation private sh -c".split(), script]
    return subprocess.Popen(
        command,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd="/",
        start_new_session=True,
    )


def _wait_workers(address: str, n: int) -> None:
    from distributed import Client

    with Client(address, timeout=30) as client:
        client.wait_for_workers(n, timeout=120)


def _env(s3_endpoint: str) -> dict:
    return {
        **os.environ,
        "AWS_ENDPOINT_URL": s3_endpoint,
        **CREDENTIALS,
        "PYTHONWARNINGS": "ignore",
    }


@pytest.mark.slow
@pytest.mark.skipif(_can_hide_directories() is not None, reason=str(_can_hide_directories()))
def test_a_cluster_whose_worker_cannot_see_the_coordinator_runs_an_fmu_to_s3_equal_to_a_local_run(
    tmp_path, bucket, scheduler, s3_endpoint
):
    from distributed import Client

    fmu = tmp_path / "plant.fmu"  # the FMU lives only in the coordinator's temporary directory
    shutil.copy(build_fmu("nonlinear_plant", 2), fmu)
    env = _env(s3_endpoint)
    worker = _start_worker(scheduler, env, hide=tmp_path)
    try:
        _wait_workers(scheduler, 1)
        with Client(scheduler, timeout=30) as client:
            assert list(client.run(os.path.exists, str(fmu)).values()) == [
                False
            ]  # the worker does not see it
        args = [
            "--fmu",
            str(fmu),
            *"--method esn+fb --steps 300 --seeds 12 --chunk-size 3 --quiet".split(),
        ]
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "esn_fmu",
                "run",
                *args,
                "--scheduler",
                scheduler,
                "--out",
                f"s3://{bucket}/cluster",
            ],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp_path,
            timeout=600,
        )
        assert result.returncode == 0, result.stderr
        with Client(
            scheduler, timeout=30
        ) as client:  # the FMU went to the worker once, not once per chunk
            copies = client.run(lambda: sorted(__import__("esn_fmu.payload").payload._EXTRACTED))
            assert [len(c) for c in copies.values()] == [1]
        local = subprocess.run(
            [sys.executable, "-m", "esn_fmu", "run", *args, "--out", "local"],
            capture_output=True,
            text=True,
            env=env,
            cwd=tmp_path,
            timeout=600,
        )
        assert local.returncode == 0, local.stderr
    finally:
        os.killpg(worker.pid, signal.SIGTERM)
        worker.wait(timeout=30)
    pd.testing.assert_frame_equal(read_log(f"s3://{bucket}/cluster"), read_log(tmp_path / "local"))
    pd.testing.assert_frame_equal(
        read_seeds(f"s3://{bucket}/cluster"), read_seeds(tmp_path / "local")
    )
    assert (
        read_manifest(f"s3://{bucket}/cluster")["fmu_provenance"]
        == read_manifest(tmp_path / "local")["fmu_provenance"]
    )


STEPS_KILLED = 20_000
"""Long enough chunks that the run is still going when its first chunk is recorded (24 chunks on
2 workers)."""


@pytest.mark.slow
def test_a_worker_killed_mid_run_loses_no_chunk_and_duplicates_none(
    tmp_path, bucket, scheduler, s3_endpoint
):
    env = _env(s3_endpoint)
    workers = [_start_worker(scheduler, env, name=f"w{i}") for i in range(2)]
    uri = f"s3://{bucket}/killed"
    try:
        _wait_workers(scheduler, 2)
        coordinator = subprocess.Popen(
            [
                sys.executable,
                *"-m esn_fmu run --method esn+fb --steps".split(),
                str(STEPS_KILLED),
                *"--seeds 24 --chunk-size 1 --scheduler".split(),
                scheduler,
                "--out",
                uri,
                "--quiet",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            cwd=tmp_path,
        )
        try:
            # the first record is saved at once (later ones at most 5 % of the coordinator's time)
            assert wait_for(lambda: _recorded(uri, s3_endpoint) >= 1, timeout=300), (
                "no chunk was recorded"
            )
            os.killpg(
                workers[0].pid, signal.SIGKILL
            )  # mid-run: the scheduler gives its chunks to the other
            at_kill = _recorded(uri, s3_endpoint)
            out, err = coordinator.communicate(timeout=600)
        finally:
            if coordinator.poll() is None:
                coordinator.kill()
        assert coordinator.returncode == 0, err
        assert at_kill < 24, "the run was over before the worker was killed"
    finally:
        for worker in workers:
            try:
                os.killpg(worker.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            worker.wait(timeout=30)
    manifest = read_manifest(uri)
    assert manifest["status"] == "complete" and len(manifest["parts"]) == 24
    log = read_log(uri)
    assert not log.duplicated(["seed", "k"]).any()
    assert sorted(log["seed"].unique()) == list(range(24))
    long = tmp_path / "long"
    run(RunConfig(method="esn+fb", steps=STEPS_KILLED), range(24), long, chunk_size=1)
    pd.testing.assert_frame_equal(log, read_log(long))


def _recorded(uri: str, endpoint: str) -> int:
    try:
        return len(read_manifest(uri, storage_options={"endpoint_url": endpoint})["parts"])
    except (OutputError, DataError, OSError):
        return 0


@pytest.mark.slow
def test_report_reads_a_reproduction_on_s3_and_writes_its_figures_and_claims_there(
    reproduction, run_cli, bucket
):
    """``esn-fmu report --out s3://...``: the same claims as the local report of the same runs,
    every product in the store (figures, statistics, claims, report.md), nothing left locally."""
    results, done = reproduction
    assert done.returncode == 0, done.stderr
    store = _store()
    store.put(str(results / "runs"), f"{bucket}/results/runs", recursive=True)
    result = run_cli("report", "--out", f"s3://{bucket}/results")
    assert result.returncode == 0, result.stderr
    assert f"-> s3://{bucket}/results/report.md" in result.stdout
    ours = json.loads(store.cat_file(f"{bucket}/results/claims.json"))
    assert ours == json.loads((results / "claims.json").read_text())
    names = {
        k.split("/results/", 1)[1] for k in store.find(f"{bucket}/results") if "/runs/" not in k
    }
    local = {
        p.relative_to(results).as_posix()
        for p in results.rglob("*")
        if p.is_file() and p.relative_to(results).parts[0] in ("figures", "stats")
    }
    assert local and local <= names and {"report.md", "claims.json"} <= names


def test_a_shipped_fmu_is_written_once_per_process_and_its_hash_is_checked(tmp_path):
    from esn_fmu.errors import FmuConfigError
    from esn_fmu.payload import ShippedFmu

    shipped = ShippedFmu.read(build_fmu("nonlinear_plant", 2))
    first, again = shipped.local_copy(), shipped.local_copy()
    assert (
        first == again and first.read_bytes() == shipped.data
    )  # one copy per process, reused by every chunk
    assert first.parent != Path(build_fmu("nonlinear_plant", 2)).parent
    damaged = ShippedFmu(shipped.name, shipped.data[:-1] + b"x", shipped.sha256)
    with pytest.raises(FmuConfigError, match="damaged in transit"):
        damaged.local_copy()


def test_a_task_sent_to_an_executor_names_no_path_on_the_coordinator(tmp_path):
    """What a generic executor receives (here a thread pool that records the tasks): the FMU by
    its bytes, the plant's path only as the file's name; the run equals the in-process one."""
    from concurrent.futures import ThreadPoolExecutor

    from esn_fmu.fmu import FmuPlantConfig

    fmu = tmp_path / "coordinator-only" / "plant.fmu"
    fmu.parent.mkdir()
    shutil.copy(build_fmu("nonlinear_plant", 2), fmu)
    sent = []

    class Recording(ThreadPoolExecutor):
        def submit(self, fn, *args, **kwargs):
            sent.append(args)
            return super().submit(fn, *args, **kwargs)

    config = RunConfig(method="esn+fb", steps=100, plant=FmuPlantConfig(path=fmu))
    with Recording(max_workers=1) as pool:
        run(config, range(4), tmp_path / "pool", chunk_size=2, executor=pool)
    run(config, range(4), tmp_path / "here", chunk_size=2, isolate=False)
    assert len(sent) == 2
    for task, shipped in sent:
        assert task.config.fmu.path == Path("plant.fmu") and shipped.data == fmu.read_bytes()
        assert str(fmu.parent) not in repr(task.config)
    pd.testing.assert_frame_equal(read_log(tmp_path / "pool"), read_log(tmp_path / "here"))


@pytest.mark.slow
def test_a_command_that_writes_only_local_directories_refuses_a_uri_before_touching_it(
    run_cli, tmp_path
):
    result = run_cli("sweep-priors --out s3://bucket/sweep --seeds 2")
    assert result.returncode == 2 and "this command writes a local directory" in result.stderr, (
        result.stderr
    )
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_stalled_store_fails_within_the_store_timeout_naming_it(run_cli, tmp_path, monkeypatch):
    """The endpoint stopped (SIGSTOP) before the run: each call waits ESN_FMU_STORE_TIMEOUT,
    never for ever."""
    import s3fs

    port = _free_port()
    for key, value in CREDENTIALS.items():
        monkeypatch.setenv(key, value)
    monkeypatch.setenv("AWS_ENDPOINT_URL", f"http://127.0.0.1:{port}")
    monkeypatch.setenv("ESN_FMU_STORE_TIMEOUT", "3")
    process = subprocess.Popen(
        [sys.executable, *"-m moto.server -H 127.0.0.1 -p".split(), str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        assert wait_for(lambda: _listening(port), timeout=60)
        s3fs.S3FileSystem(skip_instance_cache=True).mkdir("stalled")
        os.kill(process.pid, signal.SIGSTOP)
        started = time.monotonic()
        result = run_cli(
            *"run --method fb --steps 20 --seeds 2 --out s3://stalled/r".split(),
            timeout=300,
        )
        assert time.monotonic() - started < 120
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert (
            "the store did not answer within 3 s" in result.stderr
            and "does not exist" not in result.stderr
        )
    finally:
        os.kill(process.pid, signal.SIGCONT)
        process.terminate()
        process.wait(timeout=30)


@pytest.mark.slow
def test_a_bad_storage_option_is_reported_as_itself_not_as_a_missing_bucket(run_cli, bucket):
    result = run_cli(
        *"run --method fb --steps 20 --seeds 2 --out".split(),
        f"s3://{bucket}/r",
        "--storage-option",
        "nonsense_option=1",
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "nonsense_option" in result.stderr and "does not exist" not in result.stderr


@pytest.mark.slow
@pytest.mark.parametrize("option", ["client_kwargs=5", "config_kwargs='x'"])
def test_a_nested_storage_option_that_is_not_a_table_is_exit_2_not_a_traceback(run_cli, option):
    """--storage-option client_kwargs=5 reached s3fs and ended in an AttributeError."""
    result = run_cli(*"run --steps 20 --seeds 1 --out s3://bkt/r --storage-option".split(), option)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"the storage option {option.split('=')[0]}=" in result.stderr
    assert "must be a table" in result.stderr


def test_a_store_lost_mid_run_is_a_failed_run_not_bad_input(bucket, monkeypatch):
    import esn_fmu.executors
    from esn_fmu import RunError

    real = esn_fmu.executors.run_task
    calls = []

    def first_chunk_then_the_bucket_goes(task, **kwargs):
        if calls:
            store = _store()
            store.rm(f"{bucket}", recursive=True)
        calls.append(task.chunk)
        return real(task, **kwargs)

    monkeypatch.setattr(esn_fmu.executors, "run_task", first_chunk_then_the_bucket_goes)
    with pytest.raises(RunError, match="the run had started: what it wrote is kept"):
        run(RunConfig(method="fb", steps=20), range(4), f"s3://{bucket}/lost", chunk_size=2)


def test_a_full_disk_when_locking_is_an_output_error_and_leaves_no_lock_file(tmp_path, monkeypatch):
    """A disk already 100 % full ended in a traceback from RunLock.acquire and left an empty lock
    file beside the run."""
    import errno

    from esn_fmu.errors import OutputError
    from esn_fmu.storage import RunLock

    def full(fd, data, offset):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr("esn_fmu.storage.location.os.pwrite", full)
    lock = RunLock(tmp_path / "r")
    with pytest.raises(OutputError, match="No space left on device"):
        lock.acquire()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("uri", ["s3://bkt/runs/a?versionId=3", "s3://bkt/runs/a#frag"])
def test_a_store_uri_with_a_query_or_fragment_is_refused_before_anything_is_written(uri):
    """A ?versionId= in the prefix wrote the lock JSON to the object runs/a, outside the run."""
    from esn_fmu.errors import OutputError
    from esn_fmu.storage import locate

    with pytest.raises(OutputError, match="takes no query"):
        locate(uri, write=True)


# ---- a store that fails: a fault-injecting proxy in front of moto ---------------------------


class _FaultyStore:
    """An HTTP proxy in front of moto's server that fails the requests ``rule`` picks: with a 403
    AccessDenied (a permission-limited key), a 500 InternalError (a failing store) or by not
    answering at all (a stalled one)."""

    DENIED = (
        b'<?xml version="1.0" encoding="UTF-8"?><Error><Code>AccessDenied</Code>'
        b"<Message>Access Denied by the fault injector</Message></Error>"
    )
    FAILED = (
        b'<?xml version="1.0" encoding="UTF-8"?><Error><Code>InternalError</Code>'
        b"<Message>We encountered an internal error (the fault injector)</Message></Error>"
    )

    def __init__(self, upstream: str) -> None:
        import http.client
        import http.server
        import threading

        self.rule = lambda method, path: None  # None: pass on; "deny", "fail", "stall"
        self.seen: list[tuple[str, str]] = []
        self.release = threading.Event()
        host, port = upstream.split("//")[1].split(":")
        store = self

        class Handler(http.server.BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args):  # quiet
                pass

            def _body(self) -> bytes:
                if self.headers.get("Transfer-Encoding", "").lower() == "chunked":
                    data = b""
                    while True:
                        size = int(self.rfile.readline().split(b";")[0], 16)
                        chunk = self.rfile.read(size + 2)[:size]
                        if size == 0:
                            return data
                        data += chunk
                return self.rfile.read(int(self.headers.get("Content-Length") or 0))

            def _answer(self, status: int, body: bytes, headers=()) -> None:
                self.send_response(status)
                for key, value in headers:
                    if key.lower() not in ("transfer-encoding", "connection", "content-length"):
                        self.send_header(key, value)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def _any(self) -> None:
                body = self._body()
                store.seen.append((self.command, self.path))
                fault = store.rule(self.command, self.path)
                if fault == "stall":
                    store.release.wait(120)
                    return self._answer(503, b"")
                if fault == "deny":
                    return self._answer(403, store.DENIED, [("Content-Type", "application/xml")])
                if fault == "fail":
                    return self._answer(500, store.FAILED, [("Content-Type", "application/xml")])
                connection = http.client.HTTPConnection(host, int(port), timeout=60)
                headers = {
                    k: v for k, v in self.headers.items() if k.lower() != "transfer-encoding"
                }
                headers["Content-Length"] = str(len(body))
                connection.request(self.command, self.path, body=body, headers=headers)
                response = connection.getresponse()
                data = response.read()
                connection.close()
                self._answer(response.status, data, response.getheaders())

            do_GET = do_PUT = do_POST = do_DELETE = do_HEAD = _any

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self) -> None:
        self.release.set()
        self.server.shutdown()


@pytest.fixture
def faulty_store(s3_endpoint, bucket, monkeypatch):
    """The proxy, and the environment pointing at it (the bucket exists behind it)."""
    store = _FaultyStore(s3_endpoint)
    monkeypatch.setenv("AWS_ENDPOINT_URL", store.url)
    monkeypatch.setenv("AWS_MAX_ATTEMPTS", "2")  # botocore retries a 500 this often
    try:
        yield store, bucket
    finally:
        store.close()


def _is_part_write(method: str, path: str) -> bool:
    return method in ("PUT", "POST") and "/log/" in path and "part-" in path


def _short_run_to(run_cli, bucket: str):
    """``esn-fmu run`` of FB, 2 seeds x 50 steps, to ``s3://BUCKET/r``."""
    return run_cli(*"run --method fb --steps 50 --seeds 2 --out".split(), f"s3://{bucket}/r")


@pytest.mark.slow
def test_a_key_that_may_not_write_the_parts_fails_the_run_with_the_stores_own_words(
    faulty_store, run_cli
):
    """A permission-limited key (AccessDenied on the parts' uploads): exit 1, the store's error
    named, the run incomplete; never 'the bucket does not exist'."""
    store, bucket = faulty_store
    store.rule = lambda method, path: "deny" if _is_part_write(method, path) else None
    result = _short_run_to(run_cli, bucket)
    assert result.returncode == 1, result.stderr
    assert "PermissionError: Access Denied by the fault injector" in result.stderr, result.stderr
    assert "part-00000.parquet" in result.stderr and "--resume" in result.stderr
    assert "does not exist" not in result.stderr and "Traceback" not in result.stderr
    assert any(_is_part_write(m, p) for m, p in store.seen)
    store.rule = lambda method, path: None
    assert read_manifest(f"s3://{bucket}/r")["status"] != "complete"


@pytest.mark.slow
def test_a_store_that_fails_every_request_is_reported_as_failing_not_as_a_missing_bucket(
    faulty_store, run_cli
):
    store, bucket = faulty_store
    store.rule = lambda method, path: "fail"
    result = _short_run_to(run_cli, bucket)
    assert result.returncode in (1, 2), result.stderr
    said = ("InternalError", "500", "Internal Server Error")  # botocore words it per request
    assert any(words in result.stderr for words in said), result.stderr
    assert "does not exist" not in result.stderr and "Traceback" not in result.stderr


@pytest.mark.slow
def test_a_store_that_stalls_mid_run_ends_the_run_within_its_timeout(
    faulty_store, run_cli, monkeypatch
):
    """The first part's upload never answers: the run ends within ESN_FMU_STORE_TIMEOUT and
    says so, instead of hanging."""
    store, bucket = faulty_store
    monkeypatch.setenv("ESN_FMU_STORE_TIMEOUT", "5")
    store.rule = lambda method, path: "stall" if _is_part_write(method, path) else None
    started = time.monotonic()
    result = _short_run_to(run_cli, bucket)
    assert time.monotonic() - started < 90
    assert result.returncode == 1, result.stderr
    assert "did not answer within 5 s" in result.stderr, result.stderr

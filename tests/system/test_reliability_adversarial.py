"""Reliability against an adversarial user: the failures a probe found, each a case that failed
before its fix (signals, links, races, odd FMU declarations). More:
tests/system/test_reliability.py."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from esn_fmu import read_log, read_manifest
from plant_models.fmus import build_fmu
from processes import alive, children, esn_fmu, refused, wait_for


@pytest.mark.slow
def test_a_worker_whose_result_is_larger_than_a_pipe_buffer_does_not_hang_its_run(
    run_cli, tmp_path
):
    """An isolated FMU chunk of 12,000 seeds; its record (every seed) is far above a
    pipe's 64 kB."""
    fmu = build_fmu("tank", 2)
    result = run_cli(
        "run",
        "--fmu",
        str(fmu),
        *(
            "--step-size 1 --seeds 12000 --seed-start 1000000000000 --chunk-size 12000 --steps 7 "
            "--out b --quiet"
        ).split(),
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert read_manifest(tmp_path / "b")["status"] == "complete"
    assert len(read_log(tmp_path / "b", seeds=[1000000000000, 1000000011999])) == 14


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_ends_a_run_whose_worker_is_stopped_and_leaves_nothing_behind(tmp_path):
    """A SIGSTOPped worker no longer keeps an interrupted coordinator waiting."""
    (tmp_path / "tmp").mkdir()
    coordinator = esn_fmu(
        "run --executor processes --workers 2 --seeds 400 --chunk-size 100 --steps 20000 --out r "
        "--quiet",
        tmp_path,
        env={"TMPDIR": str(tmp_path / "tmp")},
    )
    try:
        assert wait_for(lambda: len(children(coordinator.pid)) >= 2, timeout=120)
        stopped = children(coordinator.pid)
        for pid in stopped:
            os.kill(pid, signal.SIGSTOP)
        coordinator.send_signal(signal.SIGINT)
        coordinator.wait(timeout=30)
        assert coordinator.returncode == 1 and "interrupted" in coordinator.stderr.read()
        assert wait_for(lambda: not any(alive(pid) for pid in stopped), timeout=10)
        assert list((tmp_path / "tmp").iterdir()) == []  # the workers' scratch directories are gone
        assert not list((tmp_path / "r").rglob("*.tmp"))
        assert read_manifest(tmp_path / "r")["status"] == "incomplete"
    finally:
        if coordinator.poll() is None:
            coordinator.kill()


# -- a report over incomplete or mixed runs: tests/analysis/test_report.py
# --------------------------------


def _small_run(tmp_path, name, seeds):
    from esn_fmu import RunConfig, run

    out = tmp_path / name
    run(RunConfig(method="fb", steps=30), seeds, out, chunk_size=2)
    return out


def test_a_part_copied_from_another_run_is_an_error_naming_it_not_other_data(tmp_path):
    """The part of run B in run A is caught by its run id and its seeds, on every read."""
    import shutil

    from esn_fmu.errors import DataError

    a, b = _small_run(tmp_path, "rA", range(4)), _small_run(tmp_path, "rB", range(100, 104))
    shutil.copy2(b / "log" / "part-00000.parquet", a / "log" / "part-00000.parquet")
    with pytest.raises(DataError, match="part-00000.parquet belongs to another run"):
        read_log(a)
    with pytest.raises(DataError, match="belongs to another run"):
        read_log(a, seeds=[0, 1])


def test_a_part_with_the_run_id_but_other_seeds_is_caught_by_its_seeds(tmp_path):
    import shutil

    from esn_fmu.errors import DataError

    a = _small_run(tmp_path, "rA", range(4))
    shutil.copy2(
        a / "log" / "part-00001.parquet", a / "log" / "part-00000.parquet"
    )  # seeds 2, 3 as chunk 0
    with pytest.raises(DataError, match="holds seeds 2..3, its chunk has seeds 0..1"):
        read_log(a)


def _rewrite_model_description(tmp_path, source, name, edit):
    import zipfile

    with zipfile.ZipFile(source) as z:
        items = {n: z.read(n) for n in z.namelist()}
    items["modelDescription.xml"] = edit(items["modelDescription.xml"].decode())
    out = tmp_path / name
    with zipfile.ZipFile(out, "w") as z:
        for n, data in items.items():
            z.writestr(n, data)
    return out


@pytest.mark.slow
def test_a_variable_name_declared_twice_is_refused(run_cli, tmp_path):
    """Two variables named y (the output and a parameter): exit 2, not a run of the other
    one."""
    fmu = _rewrite_model_description(
        tmp_path,
        build_fmu("tank", 2),
        "dup.fmu",
        lambda md: md.replace('name="k_in"', 'name="y"', 1).encode(),
    )
    result = run_cli(f"run --fmu {fmu} --steps 10 --seeds 1 --out r")
    assert result.returncode == 2, result.stderr
    assert "declares the variable name(s) 'y' more than once" in result.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_a_recorded_variable_named_like_a_log_column_is_refused(run_cli, tmp_path):
    """--record y u would write duplicate columns."""
    result = run_cli(f"run --fmu {build_fmu('tank', 2)} --record y --steps 10 --seeds 1 --out r")
    refused(result, "recorded variable 'y': the log has a column of that name")
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_publish_into_its_own_source_is_refused_and_deletes_nothing(run_cli, tmp_path):
    results = tmp_path / "X"
    (results / "figures").mkdir(parents=True)
    (results / "claims.json").write_text("{}")
    (results / "figures" / "fig_step.png").write_bytes(b"\x89PNG")
    result = run_cli("publish --from X --to X")
    refused(result, "the same directory")
    assert (results / "figures" / "fig_step.png").is_file()


def test_the_lock_is_taken_on_the_resolved_path(tmp_path):
    """A writer of lk/y and a resume through a link to it are one writer."""
    from esn_fmu.errors import OutputError
    from esn_fmu.logs import RunLock, resolve_output

    (tmp_path / "lk").mkdir()
    (tmp_path / "alias").symlink_to(tmp_path / "lk" / "y")
    with RunLock(resolve_output(tmp_path / "lk" / "y")):
        with pytest.raises(OutputError, match="being written by another esn-fmu process"):
            RunLock(resolve_output(tmp_path / "alias")).acquire()


def test_uint64_seeds_beyond_int64_are_refused_before_anything_is_written(tmp_path):
    import numpy as np

    from esn_fmu import ConfigError, RunConfig, run, simulate

    with pytest.raises(ConfigError, match="out of range"):
        run(RunConfig(method="fb", steps=20), np.array([2**64 - 1], np.uint64), tmp_path / "r")
    assert not (tmp_path / "r").exists()
    with pytest.raises(ConfigError, match="out of range"):
        simulate(RunConfig(method="fb", steps=20), np.array([2**63], np.uint64))


@pytest.mark.slow
def test_a_utf16_model_description_with_an_entity_is_refused(run_cli, tmp_path):
    """The DOCTYPE check decides on the parsed document, in any encoding."""

    def evil(md: str) -> bytes:
        body = md.split("?>", 1)[1].replace('description="', 'description="&e; ', 1)
        return (
            '<?xml version="1.0" encoding="UTF-16"?>\n<!DOCTYPE x [<!ENTITY e "EXPANDED">]>' + body
        ).encode("utf-16")

    fmu = _rewrite_model_description(tmp_path, build_fmu("tank", 2), "evil.fmu", evil)
    result = run_cli(f"inspect {fmu}")
    assert (
        result.returncode == 2
        and "DOCTYPE or entities" in result.stderr
        and "EXPANDED" not in result.stdout
    )


@pytest.mark.parametrize("start", [2.5, float("nan"), float("inf"), "3", True])
def test_a_step_start_that_is_not_a_step_index_is_refused(start):
    """Step(start=2.5) used to fail later with a TypeError."""
    from esn_fmu import ConfigError, Step

    with pytest.raises(ConfigError, match="step start"):
        Step(start=start)


@pytest.mark.slow
def test_a_toml_step_start_of_2_5_is_exit_2(run_cli, tmp_path):
    (tmp_path / "s.toml").write_text('[reference]\nkind = "step"\nstart = 2.5\n')
    result = run_cli("run --config s.toml --out r")
    refused(result, "step start=2.5")


@pytest.mark.slow
def test_overwrite_through_a_symlink_replaces_the_run_it_points_to(run_cli, tmp_path):
    """--overwrite on a linked --out used to be 'Cannot call rmtree on a symbolic link'."""
    assert run_cli("run --method fb --steps 20 --seeds 2 --out real").returncode == 0
    (tmp_path / "alias").symlink_to(tmp_path / "real")
    result = run_cli("run --method fb --steps 30 --seeds 2 --out alias --overwrite")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "alias").is_symlink() and read_manifest(tmp_path / "real")["config"][
        "steps"
    ] == 30


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["loop", "through a loop", "too long"])
def test_an_output_path_that_cannot_be_a_directory_is_exit_2(run_cli, tmp_path, kind):
    if kind in ("loop", "through a loop"):
        (tmp_path / "a").symlink_to(tmp_path / "b")
        (tmp_path / "b").symlink_to(tmp_path / "a")
        out = "a" if kind == "loop" else "a/run"
    else:
        out = "/".join(["d" * 200] * 25)
    result = run_cli(*"run --method fb --steps 20 --seeds 2 --out".split(), out)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr and "output directory" in result.stderr


@pytest.mark.slow
def test_a_dangling_link_as_out_runs_into_the_directory_it_names(run_cli, tmp_path):
    (tmp_path / "link").symlink_to(tmp_path / "target")
    result = run_cli("run --method fb --steps 20 --seeds 2 --out link")
    assert result.returncode == 0, result.stderr
    assert read_manifest(tmp_path / "target")["status"] == "complete"


def test_a_relative_out_is_the_directory_it_named_when_the_run_started(tmp_path, monkeypatch):
    """Run(out="rel") and a chdir while it runs (here: between the call and its
    progress)."""
    from esn_fmu import RunConfig, run

    monkeypatch.chdir(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    moved = []

    def progress(_n):
        if not moved:
            os.chdir(tmp_path / "elsewhere")
            moved.append(True)

    summary = run(RunConfig(method="fb", steps=2500), range(3), "rel", progress=progress)
    assert (
        summary.out == tmp_path / "rel" and read_manifest(tmp_path / "rel")["status"] == "complete"
    )
    assert not list((tmp_path / "elsewhere").iterdir()) and not list(tmp_path.glob(".*.lock"))


@pytest.mark.slow
def test_a_bare_name_of_an_fmi3_array_input_is_refused_naming_its_elements(run_cli, tmp_path):
    """--input u on an array meant u[0] silently."""
    result = run_cli(
        f"run --fmu {build_fmu('faulty', 3)} --input u --step-size 1 --steps 10 --seeds 1 --out r"
    )
    refused(result, "is an array of 2; name its element, u[0] ... u[1]")


def test_a_run_directory_name_of_255_bytes_can_be_locked(tmp_path):
    """The lock file's name would have been longer than the directory's."""
    from esn_fmu import RunConfig, run

    out = tmp_path / ("r" * 255)
    run(RunConfig(method="fb", steps=20), range(2), out)
    assert read_manifest(out)["status"] == "complete"


def test_a_manifest_from_a_newer_version_is_read_with_a_warning(tmp_path, esn_logs):
    import json

    out = _small_run(tmp_path, "r", range(2))
    manifest = json.loads((out / "run.json").read_text())
    manifest["version"] = "99.0.0"
    (out / "run.json").write_text(json.dumps(manifest))
    read_manifest(out)
    assert "written by esn-fmu 99.0.0, newer than this esn-fmu" in esn_logs.text


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals and /proc")
@pytest.mark.parametrize(
    "how", [["--executor", "inprocess"], [*"--executor processes --workers 2".split()]]
)
def test_sigterm_ends_a_run_cleanly_and_leaves_no_temporary_file(tmp_path, how):
    """SIGTERM used to leave the chunks' scratch directories and
    log/.part-*.parquet.tmp."""
    args = [*"--seeds 400 --chunk-size 100 --steps 20000".split(), *how]
    returncode, stderr = _sigterm_mid_run(tmp_path, args)
    assert returncode == 143, stderr
    assert "terminated (SIGTERM)" in stderr
    assert not list((tmp_path / "r").rglob("*.tmp"))
    assert list((tmp_path / "tmp").iterdir()) == []
    assert read_manifest(tmp_path / "r")["status"] == "incomplete"


def _sigterm_mid_run(tmp_path, args: list[str]) -> tuple[int, str]:
    """``esn-fmu run --out r --quiet ARGS`` in ``tmp_path`` (its own ``TMPDIR``), sent SIGTERM
    once its first part is being written; returns its exit code and stderr.

    The same run, 20 steps long, goes first: a kernel's first use compiles it, and numba's
    compiler cannot be interrupted (a SIGTERM then waits for it: 12 s here, more than 30 s on a
    loaded machine), which is not what these tests are about."""
    env = {
        **os.environ,
        "PYTHONWARNINGS": "ignore",
        "TMPDIR": str(tmp_path / "tmp"),
        "PYTHONFAULTHANDLER": "1",  # a run that does not end: its threads' stacks, below
    }
    (tmp_path / "tmp").mkdir()
    command = [sys.executable, "-m", "esn_fmu", "run", *args, "--quiet"]
    steps = args.index("--steps") + 1
    short = [*args[:steps], "20", *args[steps + 1 :]]
    warm = subprocess.run(
        [sys.executable, "-m", "esn_fmu", "run", *short, "--quiet", "--out", "warm"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
    )
    assert warm.returncode == 0, warm.stderr
    coordinator = subprocess.Popen(
        [*command, "--out", "r"],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert wait_for(
            lambda: (
                (tmp_path / "r" / "log").is_dir() and any((tmp_path / "r" / "log").glob(".*.tmp"))
            ),
            timeout=120,
        )
        coordinator.send_signal(signal.SIGTERM)
        try:  # reading its pipes meanwhile: a full pipe must not be what keeps it running
            _, stderr = coordinator.communicate(timeout=120)
        except subprocess.TimeoutExpired:
            coordinator.send_signal(signal.SIGABRT)  # faulthandler prints every thread's stack
            _, stderr = coordinator.communicate(timeout=30)
            pytest.fail(
                f"the run had not ended 120 s after SIGTERM; its threads:\n{stderr[-6000:]}"
            )
        return coordinator.returncode, stderr
    finally:
        if coordinator.poll() is None:
            coordinator.kill()


@pytest.mark.slow
def test_a_second_reproduction_or_report_of_a_results_directory_is_refused_while_one_runs(
    tmp_path, run_cli
):
    """A second 'reproduce --overwrite' started while the first built its report killed
    it (IndexError)."""
    first = esn_fmu("reproduce --seeds 300 --only step --out res --quiet", tmp_path)
    try:
        assert wait_for(lambda: (tmp_path / "res" / "runs").is_dir(), timeout=120)
        for command in ([*"reproduce --seeds 2 --only step --overwrite".split()], ["report"]):
            result = run_cli(*command, "--out", "res")
            assert result.returncode == 2, result.stderr
            assert f"being written by another esn-fmu process (pid {first.pid})" in result.stderr
        assert first.wait(timeout=600) == 0, first.stderr.read()
    finally:
        if first.poll() is None:
            first.kill()


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals and /proc")
@pytest.mark.parametrize(
    "to_group", [False, True], ids=["to the coordinator", "to the process group"]
)
def test_ctrl_c_ends_a_processes_run_whose_fmu_hangs_in_do_step(tmp_path, to_group):
    """An FMU stuck in doStep kept '--executor processes --no-isolate' running after
    SIGINT."""
    (tmp_path / "tmp").mkdir()
    coordinator = esn_fmu(
        f"run --fmu {build_fmu('faulty', 2)} --input u[0] --step-size 1 --param fail_step=3 "
        "--param fail_mode=5 --executor processes --no-isolate --workers 2 --seeds 4 "
        "--chunk-size 2 --steps 50 --out r --quiet",
        tmp_path,
        env={"TMPDIR": str(tmp_path / "tmp")},
        start_new_session=True,
    )
    try:
        assert wait_for(lambda: len(children(coordinator.pid)) >= 2, timeout=120)
        workers = children(coordinator.pid)
        time.sleep(3.0)  # the workers are spinning in doStep by now
        if to_group:
            os.killpg(coordinator.pid, signal.SIGINT)
        else:
            coordinator.send_signal(signal.SIGINT)
        coordinator.wait(timeout=20)
        assert coordinator.returncode == 1 and "interrupted" in coordinator.stderr.read()
        assert wait_for(lambda: not any(alive(pid) for pid in workers), timeout=10)
        assert list((tmp_path / "tmp").iterdir()) == []
        assert not list((tmp_path / "r").rglob("*.tmp"))
    finally:
        if coordinator.poll() is None:
            os.killpg(coordinator.pid, signal.SIGKILL)


@pytest.mark.slow
def test_a_scheduler_address_answered_by_something_else_is_exit_2(run_cli, tmp_path):
    """A non-Dask TCP service at --scheduler made distributed try to allocate 3.07 EiB
    (a traceback)."""
    pytest.importorskip("distributed")
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    stop = threading.Event()

    def answer():
        server.settimeout(0.5)
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            with conn:
                conn.sendall(b"HTTP/1.1 200 OK\r\nServer: not-dask\r\n\r\n" + b"\xff" * 64)

    thread = threading.Thread(target=answer, daemon=True)
    thread.start()
    try:
        port = server.getsockname()[1]
        result = run_cli(
            *"run --seeds 2 --steps 20 --scheduler".split(),
            f"tcp://127.0.0.1:{port}",
            "--out",
            "r",
            timeout=120,
        )
    finally:
        stop.set()
        thread.join()
        server.close()
    assert result.returncode == 2, result.stderr
    assert "not a Dask scheduler" in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals")
@pytest.mark.parametrize("isolation", ["--isolate", "--no-isolate"])
def test_sigterm_during_an_fmu_run_leaves_no_extracted_fmu(tmp_path, isolation):
    """SIGTERM left /tmp/esn-fmu-<fmu>-* (the extracted FMU) and the chunks' scratch
    directories."""
    fmu = str(build_fmu("tank", 2))
    args = ["--fmu", fmu, *"--seeds 40 --chunk-size 10 --steps 20000".split(), isolation]
    returncode, stderr = _sigterm_mid_run(tmp_path, args)
    assert returncode == 143, stderr
    assert list((tmp_path / "tmp").iterdir()) == []
    assert not list((tmp_path / "r").rglob("*.tmp"))


@pytest.mark.slow
@pytest.mark.parametrize(
    "uri", [*"foo://runs/r1 http://host/r file://otherhost/tmp/r gs://bucket/r".split()]
)
def test_an_output_uri_esn_fmu_cannot_honour_is_exit_2_and_never_a_local_folder(
    run_cli, tmp_path, uri
):
    """The brief's lesson: --out s3://... used to become a folder
    named 's3:'."""
    result = run_cli(*"run --method fb --steps 20 --seeds 2 --out".split(), uri)
    assert result.returncode == 2 and "cannot " in result.stderr, result.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_file_uri_is_the_local_path_it_names(run_cli, tmp_path):
    result = run_cli(*"run --method fb --steps 20 --seeds 2 --out".split(), f"file://{tmp_path}/r")
    assert result.returncode == 0, result.stderr
    assert read_manifest(tmp_path / "r")["status"] == "complete"


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="signals and /proc")
def test_ctrl_c_to_the_process_group_while_workers_import_is_no_traceback(tmp_path):
    """A Ctrl-C to the terminal's process group reached every worker: one still importing printed
    a KeyboardInterrupt traceback."""
    fmu = build_fmu("nonlinear_plant", 2)
    coordinator = esn_fmu(
        f"run --fmu {fmu} --seeds 4 --chunk-size 1 --steps 2000 --out r --quiet",
        tmp_path,
        start_new_session=True,
    )
    try:
        assert wait_for(lambda: len(children(coordinator.pid)) >= 1, timeout=120)
        os.killpg(coordinator.pid, signal.SIGINT)
        coordinator.wait(timeout=60)
        stderr = coordinator.stderr.read()
        assert coordinator.returncode == 1 and "interrupted" in stderr
        assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    finally:
        if coordinator.poll() is None:
            os.killpg(coordinator.pid, signal.SIGKILL)

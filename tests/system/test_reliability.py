"""Reliability: no traceback for any input, no silent data loss, one writer per run, no orphaned
workers."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from esn_fmu import ConfigError, RunConfig, read_log, read_manifest, read_seeds, run
from esn_fmu.errors import DataError, RunError
from esn_fmu.logs import part_path
from fmu_files import failing
from processes import alive, children, esn_fmu, wait_for

# -- sizes: refused before anything is written or deleted ----------------------------------------

HUGE = {
    "steps": ["--steps", "1000000000000"],
    "seeds": ["--seeds", "100000000000000"],
    "overflowing distribution": ["--alpha", "10**U(-1,400)"],
    "reservoir": [*"--reservoir-size 1000000 --seeds 1".split()],
    "prior": [*"--method tesn --prior-steps 100000000000".split()],
    "seed start": ["--seed-start", "99999999999999999999999"],
}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(HUGE))
def test_a_run_too_large_for_the_machine_is_refused_with_exit_2_and_the_previous_run_kept(
    run_cli, tmp_path, case
):
    previous = run_cli("run --steps 20 --seeds 2 --out r --quiet")
    assert previous.returncode == 0
    before = read_log(tmp_path / "r")
    result = run_cli("run", *HUGE[case], *"--out r --overwrite --quiet".split())
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("esn-fmu: error:") and "Traceback" not in result.stderr
    pd.testing.assert_frame_equal(read_log(tmp_path / "r"), before)  # --overwrite deleted nothing


@pytest.mark.slow
def test_the_memory_message_says_what_to_change(run_cli):
    result = run_cli("run --reservoir-size 1000000 --seeds 1 --out r")
    assert "GB of memory" in result.stderr and "--reservoir-size" in result.stderr


def test_a_long_run_says_so_before_it_starts(esn_logs):
    caplog = esn_logs
    from esn_fmu.preflight import check_resources

    from esn_fmu import ControllerConfig

    with caplog.at_level("WARNING", logger="esn_fmu.preflight"):
        check_resources(RunConfig(steps=50, controller=ControllerConfig(reservoir_size=2000)), 100)
    assert any("minutes of computation" in r.getMessage() for r in caplog.records)


# -- TOML values of the wrong kind ---------------------------------------------------------------

TOML_CASES = {
    'plant = "nonlinear1"': "plant: expected a table, got 'nonlinear1'",
    'reference = "step"': "reference: expected a table, got 'step'",
    "controller = 5": "controller: expected a table, got 5",
    "[controller]\nprior = 3": "controller.prior: expected a table, got 3",
    '[plant]\nname = "switching"\nswitch_step = "x"': "plant.switch_step: expected an integer, got "
    "'x'",
    "seeds = [1.5, 2]": "seeds: expected a non-empty list of integers, got [1.5, 2]",
    "steps = 100000000000000000000": "GB of memory",
    "sedes = 3": "sedes: unknown setting; allowed are controller, fmu, method, plant, reference, "
    "seed_start, seeds",
    "[controller]\nalpha = true": "controller.alpha: expected a number or a string, got True",
    "[plant]\nswitch_step = 5": "plant: expected 'name' (nonlinear1, nonlinear2 or "
    "switching)",  # found by the fuzzer
}


@pytest.mark.slow
@pytest.mark.parametrize("text", list(TOML_CASES))
def test_a_toml_value_of_the_wrong_kind_is_named_by_its_key_path(run_cli, tmp_path, text):
    (tmp_path / "s.toml").write_text(text + "\n")
    result = run_cli("run --config s.toml --out r")
    assert result.returncode == 2 and TOML_CASES[text] in result.stderr, result.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_a_directory_given_as_config_is_called_a_directory(run_cli, tmp_path):
    (tmp_path / "d").mkdir()
    result = run_cli("run --config d --out r")
    assert result.returncode == 2 and "is a directory" in result.stderr


# -- a damaged manifest ----------------------------------------------------------------------------


def _small(out: Path, **options):
    """The small run (6 seeds, 60 steps, 3 chunks of 2) into ``out``; ``resume=True`` continues
    it."""
    return run(
        RunConfig(method="esn+fb", steps=60), range(6), out, chunk_size=2, block_steps=20, **options
    )


@pytest.fixture
def small_run(tmp_path) -> Path:
    out = tmp_path / "run"
    _small(out)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncated", "empty", "a list", "parts is a string"])
def test_a_damaged_manifest_is_a_clean_error_that_says_how_to_recover(small_run, run_cli, damage):
    manifest = small_run / "run.json"
    text = manifest.read_text()
    manifest.write_text(
        {
            "truncated": text[: len(text) // 2],
            "empty": "",
            "a list": "[1, 2]",
            "parts is a string": json.dumps({**json.loads(text), "parts": "x"}),
        }[damage]
    )
    for read in (read_log, read_manifest, read_seeds):
        with pytest.raises(DataError, match="run.json is damaged .*run again with --overwrite"):
            read(small_run)
    result = run_cli(
        f"run --method esn+fb --steps 60 --seeds 6 --chunk-size 2 --out {small_run} --resume"
    )
    assert (
        result.returncode in (1, 2)
        and "damaged" in result.stderr
        and "Traceback" not in result.stderr
    )


# -- integrity: missing, truncated and corrupt parts --------------------------------------------


def test_a_missing_part_is_an_error_naming_it_and_resume_runs_its_chunk_again(small_run):
    reference = read_log(small_run)
    part_path(small_run, "log", 1).unlink()
    with pytest.raises(DataError, match=r"log/part-00001.parquet is missing"):
        read_log(small_run, seeds=[2])
    summary = _small(small_run, resume=True)
    assert read_manifest(small_run)["status"] == "complete" and summary.n_seeds == 6
    pd.testing.assert_frame_equal(
        read_log(small_run), reference
    )  # the same rows as the uninterrupted run


def test_resume_says_which_chunk_it_runs_again(small_run, esn_logs):
    caplog = esn_logs
    part_path(small_run, "seeds", 2).unlink()
    with caplog.at_level("WARNING", logger="esn_fmu.runner"):
        _small(small_run, resume=True)
    assert any(
        "chunk 2: seeds/part-00002.parquet is missing; running it again" in r.getMessage()
        for r in caplog.records
    )
    assert len(read_seeds(small_run)) == 6


def test_a_truncated_part_is_detected(small_run):
    file = part_path(small_run, "log", 0)
    file.write_bytes(file.read_bytes()[: file.stat().st_size // 2])
    with pytest.raises(DataError, match=r"log/part-00000.parquet cannot be read"):
        read_log(small_run)


def test_flipped_bytes_inside_a_part_are_an_error_not_wrong_values(small_run):
    reference = read_log(small_run)
    file = part_path(small_run, "log", 0)
    data = bytearray(file.read_bytes())
    middle = len(data) // 3
    for i in range(middle, middle + 100):  # inside the data pages, away from the footer
        data[i] ^= 0xFF
    file.write_bytes(bytes(data))
    try:
        frame = read_log(small_run)
    except DataError as exc:
        assert "corrupt" in str(exc) or "cannot be read" in str(exc)
    else:  # the flipped bytes hit only padding or dictionary-free metadata: then nothing may differ
        pd.testing.assert_frame_equal(frame, reference)
    _small(small_run, resume=True)
    pd.testing.assert_frame_equal(
        read_log(small_run), reference
    )  # --resume found it by hash and redid it


def test_the_manifest_records_every_part_with_its_rows_and_hash(small_run):
    record = read_manifest(small_run)["parts"]["00001"]
    assert record["files"]["log"]["rows"] == 2 * 60 and len(record["files"]["log"]["sha256"]) == 64
    assert record["files"]["seeds"]["rows"] == 2


# -- disk full
# ---------------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_full_disk_is_exit_1_naming_the_part_and_resume_finishes_after(tmp_path):
    out = tmp_path / "r"
    args = [
        sys.executable,
        *"-m esn_fmu run --seeds 300 --steps 3000 --chunk-size 100 --out".split(),
        str(out),
        "--quiet",
    ]
    limited = subprocess.run(
        ["bash", "-c", 'ulimit -f 2000; exec "$@"', "limit", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert limited.returncode == 1, limited.stderr
    assert "no space left on device writing log/part-00000.parquet" in limited.stderr
    assert "Traceback" not in limited.stderr
    assert read_manifest(out)["status"] == "incomplete"
    assert not list(out.glob("*/.part-*.tmp"))  # nothing half-written is left
    resumed = subprocess.run(args + ["--resume"], capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    assert len(read_seeds(out)) == 300


# -- one writer per run directory -----------------------------------------------------------------


def _start(tmp_path, line: str):
    return esn_fmu(f"run {line} --quiet", tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("second", [["--overwrite"], ["--resume"]])
def test_a_second_writer_is_refused_with_the_holders_pid(tmp_path, run_cli, second):
    first = _start(tmp_path, "--seeds 400 --steps 20000 --chunk-size 100 --out r")
    try:
        assert wait_for(lambda: (tmp_path / "r" / "run.json").is_file())
        result = run_cli(
            *"run --seeds 400 --steps 20000 --chunk-size 100 --out r".split(),
            *second,
        )
        assert result.returncode == 2, result.stderr
        assert f"being written by another esn-fmu process (pid {first.pid})" in result.stderr
    finally:
        first.kill()
        first.wait()


@pytest.mark.slow
def test_a_lock_left_by_a_dead_process_is_taken_over(tmp_path, run_cli):
    (tmp_path / ".r.lock").write_text("999999")  # a file, but no process holds its lock
    result = run_cli("run --steps 20 --seeds 1 --out r --quiet")
    assert result.returncode == 0, result.stderr
    assert not (tmp_path / ".r.lock").exists()


# -- no orphans ------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("how", ["--executor processes --workers 2", "--isolate"])
def test_workers_die_with_their_coordinator_and_write_nothing_after(tmp_path, how):
    coordinator = _start(tmp_path, f"--seeds 800 --steps 20000 --chunk-size 100 --out r {how}")
    try:
        assert wait_for(lambda: len(children(coordinator.pid)) >= 2, timeout=120)
        workers = children(coordinator.pid)
        time.sleep(1.0)
        os.kill(coordinator.pid, signal.SIGKILL)
        coordinator.wait()
        assert wait_for(lambda: not any(alive(w) for w in workers), timeout=10), (
            "a worker outlived its coordinator"
        )
        parts = sorted(p.name for p in (tmp_path / "r").rglob("*.parquet*"))
        time.sleep(2.0)
        assert (
            sorted(p.name for p in (tmp_path / "r").rglob("*.parquet*")) == parts
        )  # nothing written after
    finally:
        if coordinator.poll() is None:
            coordinator.kill()


# -- smaller promises ------------------------------------------------------------------------------


@pytest.mark.slow
def test_sweep_priors_checks_its_grid_before_writing(run_cli, tmp_path):
    for grid in (
        [*"--means 0.1 -1 --stds 0.1 -0.2".split()],
        [*"--means nan 0.3 --stds 0.1 0.2".split()],
        [*"--means 0.1 0.1 0.3 --stds 0.1 0.2".split()],
    ):
        result = run_cli("sweep-priors", *grid, *"--seeds 2 --out sw".split())
        assert result.returncode == 2 and "Traceback" not in result.stderr, result.stderr
        assert not (tmp_path / "sw").exists()


@pytest.mark.slow
def test_build_fmus_into_a_file_is_exit_2(run_cli, tmp_path):
    (tmp_path / "f").write_text("")
    result = run_cli("build-fmus --out f")
    assert result.returncode == 2 and "is a file, not a directory" in result.stderr
    env_result = subprocess.run(
        [sys.executable, "-m", "esn_fmu", "build-fmus"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "ESN_FMU_CACHE": str(tmp_path / "f")},
    )
    assert env_result.returncode == 2 and "ESN_FMU_CACHE" in env_result.stderr


def test_run_json_is_as_readable_as_the_parts(small_run):
    mode = lambda p: p.stat().st_mode & 0o777  # noqa: E731
    assert mode(small_run / "run.json") == mode(part_path(small_run, "log", 0))


@pytest.mark.slow
def test_a_single_chunk_fmu_crash_is_a_message_and_an_incomplete_manifest(run_cli, tmp_path):
    from plant_models.fmus import build_fmu

    result = run_cli(
        f"run --fmu {build_fmu('faulty', 2)} --input u[0] --step-size 1 --param fail_step=10 "
        "--param fail_mode=4 --method fb --steps 30 --seeds 2 --out r"
    )
    assert result.returncode == 1, result.stderr
    assert "died from signal SIGSEGV at step 10" in result.stderr
    assert read_manifest(tmp_path / "r")["status"] == "incomplete"


@pytest.mark.slow
@pytest.mark.parametrize("isolation, exit_code", [([], 2), (["--no-isolate"], -11)])
def test_an_fmu_that_crashes_while_its_scaling_is_identified_ends_a_worker_not_the_run(
    run_cli, tmp_path, isolation, exit_code
):
    """The probe that scales an FMU (here its identification, which steps it 400 times) runs in
    a worker process of its own in an isolated run: a segfault there is exit 2 naming the FMU,
    with nothing written.  --no-isolate keeps it in the coordinator, which the crash ends (the
    documented cost of --no-isolate)."""
    from plant_models.fmus import build_fmu

    result = run_cli(
        f"run --fmu {build_fmu('faulty', 2)} --input u[0] --step-size 1 --scaling identify "
        "--input-min 0 --input-max 1 --param fail_step=10 --param fail_mode=4 --method fb "
        "--steps 30 --seeds 2 --out r",
        *isolation,
    )
    assert result.returncode == exit_code, result.stderr
    if exit_code == 2:
        assert (
            "FMU faulty-fmi2.fmu: opening, initialising and scaling it: the worker process doing "
            "it died from signal SIGSEGV" in result.stderr
        )
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_reference_mistakes_are_said(run_cli, tmp_path):
    result = run_cli("run --reference step --reference-column y --out r")
    assert result.returncode == 2 and "--reference-column applies to a CSV" in result.stderr
    (tmp_path / "ref.csv").write_text("y\n1.0\n\n2.0\n")
    result = run_cli("run --reference ref.csv --steps 20 --seeds 1 --out r")
    assert (
        result.returncode == 2 and "sample 1 is nan" in result.stderr
    )  # the blank line, not dropped
    (tmp_path / "short.csv").write_text("y\n" + "\n".join(["1.0"] * 10) + "\n")
    result = run_cli("run --reference short.csv --steps 20 --seeds 1 --out s --quiet")
    assert result.returncode == 0 and "has 10 samples and the run needs 25" in result.stderr
    (tmp_path / "levels.csv").write_text("h1,h2\n" + "14.0,11.0\n" * 10)  # counted per output
    result = run_cli(
        "run --plant quadruple_tank --reference levels.csv --steps 20 --seeds 1 --out t"
    )
    assert result.returncode == 0 and "has 10 samples and the run needs 25" in result.stderr


@pytest.mark.slow
def test_a_switch_after_the_last_step_is_said(run_cli):
    result = run_cli(
        "run --plant switching --switch-step 500 --steps 100 --seeds 1 --out r --quiet"
    )
    assert result.returncode == 0 and "it never switches" in result.stderr


def test_reading_an_unknown_column_and_running_without_out_are_config_errors(small_run):
    with pytest.raises(ConfigError, match=r"columns \['nope'\] are not in the log table"):
        read_log(small_run, columns=["nope"])
    with pytest.raises(ConfigError, match="out=None"):
        run(RunConfig(steps=20), [0], None)


@pytest.mark.slow
def test_an_unknown_toml_key_lists_the_seed_keys_too(run_cli, tmp_path):
    (tmp_path / "s.toml").write_text("seed = 3\n")
    result = run_cli("run --config s.toml --out r")
    assert "seed_start, seeds" in result.stderr


def test_overwrite_replaces_a_run_whose_chunk_failed_leaving_a_table_folder_empty(tmp_path):
    # the failed chunk began its controller table and wrote no part of it: --overwrite removes
    # the empty folder with the rest (it used to stay, and creating the run died on it)
    out = tmp_path / "r"
    with pytest.raises(RunError, match="1 of 1 chunks failed"):
        run(RunConfig(method="fb", steps=60, plant=failing(fail_step=25, fail_mode=1)), [0, 1], out)
    assert (out / "controller").is_dir() and not any((out / "controller").iterdir())
    run(RunConfig(method="fb", steps=60, plant=failing()), [0, 1], out, overwrite=True)
    assert read_manifest(out)["status"] == "complete"
    assert len(read_log(out)) == 2 * 60

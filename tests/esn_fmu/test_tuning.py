"""esn-fmu tune (esn_fmu.tuning): the study searches the controller's hyperparameters with Optuna's
seeded TPE, scores trials on the run's own log, resumes to the study it would have been, and
leaves a study file that reproduces its best score."""

from __future__ import annotations

import json
import re
from dataclasses import replace

import pytest

from esn_fmu import ConfigError, RunConfig, Step
from esn_fmu.tuning import (
    open_study,
    read_study,
    search_space,
    trial_run,
    tune,
)


SMALL = RunConfig(method="esn+fb", reference=Step(level=1.0), steps=300)
"""A trial of the paper's plant small enough for many in a test."""
FAST = {"executor": "inprocess"}


def _trials(out) -> list[tuple[float, dict[str, float]]]:
    return [
        (t["value"], t["params"]) for t in read_study(out)["trials"] if t["state"] == "COMPLETE"
    ]


# -- what is searched ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "method, name, message",
    [
        ("esn", "k_p", "a gain of the P-D feedback, which ESN does not have"),
        ("tesn", "k_d", "a gain of the P-D feedback, which TESN does not have"),
        ("fb", "alpha", "a hyperparameter of the ESN, which FB does not have"),
    ],
)
def test_a_hyperparameter_the_method_does_not_have_is_not_searched(tmp_path, method, name, message):
    config = replace(SMALL, method=method)
    with pytest.raises(ConfigError, match=re.escape(message)):
        tune(config, tmp_path / "s", trials=2, search={name: None}, run_options=FAST)
    assert not (tmp_path / "s").exists()
    default = set(search_space(config))  # and left out of the default space
    assert name not in default and default


@pytest.mark.parametrize(
    "search, message",
    [
        ({"gain": None}, "unknown parameter 'gain'"),
        ({"k_p": (0.1, 0.1)}, "empty range"),
        ({"k_p": (1.0, 0.1)}, "empty range"),
        ({"k_p": (-1.0, 0.1)}, "log scale"),
        ({"forgetting_factor": (0.9, 1.5)}, "[0, 1)"),
        ({"step_factor": None}, "built-in plants have a fixed one"),
        ({}, "nothing to search"),
        # a range that leaves out the configuration as given (trial 0): refused, never clamped
        ({"forgetting_factor": (0.1, 0.5)}, "does not hold the configuration as given"),
        ({"k_p": (0.01, 0.1)}, "(k_p=0.001), the study's first trial"),
        # a range whose ends the controller refuses: up front, not at a sampled trial
        ({"leak_rate": (0.0, 5.0)}, "leak_rate=0:5"),
        ({"spectral_radius": (-5.0, -1.0)}, "spectral_radius=-5:-1"),
    ],
)
def test_a_bad_search_is_refused_naming_what_is_wrong(tmp_path, search, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        tune(SMALL, tmp_path / "s", trials=2, search=search, run_options=FAST)
    assert not (tmp_path / "s").exists()  # nothing half-written


@pytest.mark.parametrize(
    "budget, message",
    [
        ({"trials": 0}, "budget of 0 trials"),
        ({"trials": None, "timeout": None}, "give a budget"),
        ({"trials": None, "timeout": -1.0}, "seconds > 0"),
    ],
)
def test_a_budget_that_runs_nothing_is_refused(tmp_path, budget, message):
    with pytest.raises(ConfigError, match=message):
        tune(SMALL, tmp_path / "s", run_options=FAST, **budget)
    assert not (tmp_path / "s").exists()


# -- the study -------------------------------------------------------------------------------------


def test_the_first_trial_is_the_configuration_as_given_and_the_best_is_no_worse(tmp_path):
    result = tune(SMALL, tmp_path / "s", trials=6, seeds=range(3), run_options=FAST)
    study = read_study(tmp_path / "s")
    given = study["given"]
    assert given["number"] == 0
    c = SMALL.controller
    assert given["params"] == pytest.approx(
        {
            "k_p": c.k_p,
            "k_d": c.k_d,
            "alpha": c.alpha,
            "forgetting_factor": c.forgetting_factor,
            "leak_rate": c.leak_rate,
            "spectral_radius": c.spectral_radius,
        },
        rel=1e-12,
    )
    assert result.best_value <= result.default_value
    assert result.n_trials == 6 and len(study["trials"]) == 6
    assert (trial_run(tmp_path / "s", 5) / "run.json").is_file()  # each trial is a run


def test_the_same_command_gives_the_same_study(tmp_path):
    tune(SMALL, tmp_path / "a", trials=12, seeds=range(2), run_options=FAST)
    tune(SMALL, tmp_path / "b", trials=12, seeds=range(2), run_options=FAST)
    assert _trials(tmp_path / "a") == _trials(tmp_path / "b")
    tune(SMALL, tmp_path / "c", trials=12, seeds=range(2), study_seed=1, run_options=FAST)
    assert _trials(tmp_path / "c") != _trials(tmp_path / "a")


def test_a_resumed_study_is_the_study_run_without_a_break(tmp_path):
    """Resumed after 5 of 12 trials, and resumed after an interruption inside a trial (its run
    stopped mid-way): the same 12 trials as one uninterrupted call."""
    tune(SMALL, tmp_path / "whole", trials=12, seeds=range(2), run_options=FAST)
    tune(SMALL, tmp_path / "split", trials=5, seeds=range(2), run_options=FAST)
    tune(SMALL, tmp_path / "split", trials=12, seeds=range(2), resume=True, run_options=FAST)
    assert _trials(tmp_path / "split") == _trials(tmp_path / "whole")

    calls = {"n": 0}

    def interrupt(_steps: int) -> None:
        calls["n"] += 1
        if calls["n"] == 9:  # inside a trial's run (two chunks of one seed each per trial)
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune(
            SMALL,
            tmp_path / "cut",
            trials=12,
            seeds=range(2),
            run_options={**FAST, "progress": interrupt},
        )
    tune(SMALL, tmp_path / "cut", trials=12, seeds=range(2), resume=True, run_options=FAST)
    assert _trials(tmp_path / "cut") == _trials(tmp_path / "whole")
    states = [t["state"] for t in read_study(tmp_path / "cut")["trials"]]
    assert states.count("FAIL") == 1  # the interrupted trial, run again after


def test_resume_refuses_a_study_of_another_task_or_another_space(tmp_path):
    tune(SMALL, tmp_path / "s", trials=2, seeds=range(2), run_options=FAST)
    other = RunConfig(method="esn+fb", reference=Step(level=2.0), steps=300)
    with pytest.raises(
        ConfigError, match="is of something else: config.reference.level: 1.0 in the study, 2.0 now"
    ):
        tune(other, tmp_path / "s", trials=3, seeds=range(2), resume=True, run_options=FAST)
    with pytest.raises(ConfigError, match="is of something else: seeds"):
        tune(SMALL, tmp_path / "s", trials=3, seeds=range(3), resume=True, run_options=FAST)
    with pytest.raises(ConfigError, match="is of something else: space"):
        search = {"k_p": None}
        tune(SMALL, tmp_path / "s", trials=3, seeds=range(2), search=search, resume=True)
    assert len(read_study(tmp_path / "s")["trials"]) == 2
    with pytest.raises(ConfigError, match="holds no study"):
        tune(SMALL, tmp_path / "none", trials=3, resume=True, run_options=FAST)


def test_an_existing_directory_is_kept_unless_overwritten_and_never_a_foreign_file(tmp_path):
    from esn_fmu import OutputError

    tune(SMALL, tmp_path / "s", trials=2, seeds=range(2), run_options=FAST)
    with pytest.raises(OutputError, match="--resume to continue its study, or --overwrite"):
        tune(SMALL, tmp_path / "s", trials=2, seeds=range(2), run_options=FAST)
    (tmp_path / "s" / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match=r"did not write \(notes.txt\)"):
        tune(SMALL, tmp_path / "s", trials=2, seeds=range(2), overwrite=True, run_options=FAST)
    assert (tmp_path / "s" / "notes.txt").read_text() == "mine"
    (tmp_path / "s" / "notes.txt").unlink()
    tune(SMALL, tmp_path / "s", trials=3, seeds=range(2), overwrite=True, run_options=FAST)
    assert len(read_study(tmp_path / "s")["trials"]) == 3


@pytest.mark.slow
def test_the_study_file_reproduces_the_best_score_through_run(tmp_path, run_cli):
    """best.toml, run by `esn-fmu run --config`, scores exactly what the study reported."""
    from esn_fmu.tuning import score_run

    result = tune(SMALL, tmp_path / "s", trials=8, seeds=range(3), run_options=FAST)
    text = (tmp_path / "s" / "best.toml").read_text()
    assert text.startswith("# esn-fmu tune's best configuration")
    done = run_cli(f"run --config {tmp_path / 's' / 'best.toml'} --out again --quiet")
    assert done.returncode == 0, done.stderr
    value, metrics = score_run(tmp_path / "again", SMALL.steps)
    assert value == result.best_value
    assert metrics["final_mae_pct"] == result.best_metrics["final_mae_pct"]


def test_a_wall_time_budget_stops_after_the_trial_that_crosses_it(tmp_path):
    result = tune(
        SMALL, tmp_path / "s", trials=None, timeout=1e-9, seeds=range(2), run_options=FAST
    )
    assert result.n_trials == 1


def test_a_trial_whose_run_fails_is_recorded_and_the_study_goes_on(tmp_path, monkeypatch):
    """A trial's run that fails (a plant error in a chunk: RunError) is a failed trial with its
    message; the study goes on and the budget counts it."""
    import esn_fmu.runner
    from esn_fmu import RunError

    real = esn_fmu.runner.run
    calls = {"n": 0}

    def sometimes_failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] in (2, 4):
            raise RunError("chunk 0 failed: FMU error at step 7")
        return real(*args, **kwargs)

    monkeypatch.setattr(esn_fmu.runner, "run", sometimes_failing)
    result = tune(SMALL, tmp_path / "s", trials=5, seeds=range(2), run_options=FAST)
    states = [t["state"] for t in read_study(tmp_path / "s")["trials"]]
    assert states == [*"COMPLETE FAIL COMPLETE FAIL COMPLETE".split()]
    assert read_study(tmp_path / "s")["trials"][1]["error"] == "chunk 0 failed: FMU error at step 7"
    assert result.n_failed == 2 and result.n_trials == 5


def test_the_configuration_as_given_that_cannot_run_is_refused(tmp_path, monkeypatch):
    import esn_fmu.runner

    def refusing(*args, **kwargs):
        raise ConfigError("FMU plant.fmu: no such variable 'speed'")

    monkeypatch.setattr(esn_fmu.runner, "run", refusing)
    with pytest.raises(ConfigError, match="the configuration as given cannot run: FMU"):
        tune(SMALL, tmp_path / "new" / "s", trials=3, seeds=range(2), run_options=FAST)
    assert not (tmp_path / "new").exists()  # a refusal writes nothing: no journal, no folder
    monkeypatch.undo()  # the corrected command needs no --overwrite
    tune(SMALL, tmp_path / "new" / "s", trials=1, seeds=range(2), run_options=FAST)


def test_a_study_has_one_writer_and_a_second_one_deletes_nothing(tmp_path):
    from esn_fmu import OutputError
    from esn_fmu.storage import RunLock

    tune(SMALL, tmp_path / "s", trials=1, seeds=range(2), run_options=FAST)
    before = {p: p.read_bytes() for p in (tmp_path / "s").rglob("*") if p.is_file()}
    with RunLock(tmp_path / "s"):  # another process's study in progress
        for how in ({"overwrite": True}, {"resume": True}):
            with pytest.raises(OutputError, match="being written by another esn-fmu process"):
                tune(SMALL, tmp_path / "s", trials=2, seeds=range(2), run_options=FAST, **how)
    after = {p: p.read_bytes() for p in (tmp_path / "s").rglob("*") if p.is_file()}
    assert after == before


@pytest.mark.slow
def test_a_second_tune_process_on_a_live_study_is_refused_and_the_first_finishes(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    command = [
        sys.executable, *(
                            "-m esn_fmu tune --steps 300 --seeds 2 --executor inprocess "
                            "--search k_p --out s --quiet"
                        ).split(),
    ]  # fmt: skip
    first = subprocess.Popen([*command, "--trials", "100000"], cwd=tmp_path)
    try:
        deadline = time.monotonic() + 300
        while not (tmp_path / "s" / "tune.json").is_file() and time.monotonic() < deadline:
            time.sleep(0.2)
        for extra in (["--overwrite"], ["--resume"]):
            second = subprocess.run(
                [*command, "--trials", "6", *extra], cwd=tmp_path, capture_output=True, text=True
            )
            assert second.returncode == 2, second.stderr
            assert "being written by another esn-fmu process" in second.stderr
        assert first.poll() is None  # the first goes on, its study untouched
        first.send_signal(signal.SIGTERM)
        assert first.wait(timeout=120) == 143
    finally:
        first.kill()
    study = read_study(tmp_path / "s")
    assert study["trials"] and all(t["state"] != "RUNNING" for t in study["trials"])
    assert {t.state.name for t in open_study(tmp_path / "s").trials} <= {"COMPLETE", "RUNNING"}


def test_a_damaged_journal_is_refused_on_resume_and_a_refused_resume_writes_nothing(tmp_path):
    tune(SMALL, tmp_path / "s", trials=1, seeds=range(2), run_options=FAST)
    journal = tmp_path / "s" / "study.journal"
    kept = journal.read_bytes()
    with pytest.raises(ConfigError, match="is of something else"):
        tune(SMALL, tmp_path / "s", trials=2, seeds=range(3), run_options=FAST, resume=True)
    assert journal.read_bytes() == kept  # no create-study line appended
    for damage in (b'{"op_code": 0, "worker_id": "x", "study_name": ', b"\xff\xfe\x00"):
        journal.write_bytes(kept + damage + b"\n")
        with pytest.raises(ConfigError, match="study.journal' is damaged"):
            tune(SMALL, tmp_path / "s", trials=2, seeds=range(2), run_options=FAST, resume=True)


def test_a_study_seed_is_a_non_negative_integer(tmp_path):
    with pytest.raises(ConfigError, match="study_seed=-1 must be an integer >= 0"):
        tune(SMALL, tmp_path / "s", trials=1, study_seed=-1, run_options=FAST)
    assert not (tmp_path / "s").exists()


def test_a_file_uri_names_a_local_study_as_it_names_a_run(tmp_path):
    result = tune(SMALL, (tmp_path / "s").as_uri(), trials=1, seeds=range(2), run_options=FAST)
    assert result.out == tmp_path / "s" and (tmp_path / "s" / "tune.json").is_file()


def test_the_summary_lists_every_trial_as_it_goes_and_the_metrics_add_up(tmp_path):
    seen = []
    tune(
        SMALL, tmp_path / "s", trials=4, seeds=range(2), run_options=FAST,
        on_trial=lambda record: seen.append(len(read_study(tmp_path / "s")["trials"])),
    )  # fmt: skip
    assert seen == [1, 2, 3, 4]  # tune.json written after each trial, not only on a new best
    for t in read_study(tmp_path / "s")["trials"]:
        if t["state"] == "COMPLETE" and t["diverged"] == 0 and t["value"] < 1000:
            assert t["transient_mae_pct"] + t["final_mae_pct"] == pytest.approx(t["value"])


@pytest.mark.slow
def test_the_command_line_writes_the_study_the_report_and_says_what_it_found(tmp_path, run_cli):
    done = run_cli(
        "tune --steps 300 --seeds 2 --trials 5 --out s --search k_p --search alpha=0.1:10 "
        "--executor inprocess"
    )
    assert done.returncode == 0, done.stderr
    assert "5 trials (0 failed)" in done.stdout and "report: s/report/report.md" in done.stdout
    assert done.stderr.count("INFO esn_fmu.progress: trial") == 5  # a line per trial on a pipe
    out = tmp_path / "s"
    for name in ("best.toml", "tune.json", "study.journal", "report/report.md"):
        assert (out / name).is_file(), name
    for figure in ("history", "importances", "best_vs_given"):
        assert (out / "report" / f"{figure}.png").stat().st_size > 5000, figure
    study = json.loads((out / "tune.json").read_text())
    assert set(study["space"]) == {"k_p", "alpha"}
    assert study["space"]["alpha"]["low"] == 0.1 and study["space"]["alpha"]["high"] == 10.0
    assert all(0.1 <= t["params"]["alpha"] <= 10 for t in study["trials"][1:])
    assert 0 < study["overhead"] < 10 and study["runs_s"] > 0
    report = (out / "report" / "report.md").read_text()
    assert "| k_p |" in report and "The study's own cost" in report


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, message",
    [
        (["--search", "gain"], "unknown parameter 'gain'"),
        (["--search", "k_p=1"], "give NAME or NAME=LOW:HIGH"),
        ([*"--search k_p --search k_p".split()], "given twice"),
        (["--trials", "0"], "budget of 0 trials"),
        ([*"--trials 2 --trials 3".split()], "--trials"),
        (["--init-from", "r"], "unrecognized arguments: --init-from"),
        (["--storage-option", "anon=true"], "unrecognized arguments: --storage-option"),
        (["--out", "s3://bucket/x"], "local disk"),
        (["--study-seed", "-1"], "study_seed=-1 must be an integer >= 0"),
        ([*"--fmu missing.fmu --input u --output y".split()], "missing.fmu"),
    ],
)
def test_a_bad_tune_command_is_exit_2_with_nothing_written(tmp_path, run_cli, args, message):
    base = [*"tune --steps 300 --seeds 2 --executor inprocess".split()]
    if "--out" not in args:
        args = [*args, "--out", "s"]
    done = run_cli(*base, *args)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr
    assert not (tmp_path / "s").exists()


@pytest.mark.slow
def test_tune_without_optuna_says_what_to_install(tmp_path):
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['optuna'] = None\n"
        "from esn_fmu.cli import main\n"
        "sys.exit(main(['tune', '--steps', '300', '--out', 's']))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=300
    )
    assert done.returncode == 2, done.stderr
    assert "pip install 'esn-fmu[tune]'" in done.stderr
    assert not (tmp_path / "s").exists()


def test_an_fmu_study_searches_the_sample_period_and_refuses_another_fmu_on_resume(tmp_path):
    """The room heater (60 s DefaultExperiment step): each trial runs at its factor times 60 s;
    the same path holding another FMU is another plant, and --resume says so."""
    import shutil

    from esn_fmu import FmuPlantConfig, read_manifest
    from plant_models.fmus import build_fmu

    fmu = tmp_path / "plant.fmu"
    shutil.copy(build_fmu("room_heater", 2), fmu)
    plant = FmuPlantConfig(path=fmu, commissioning="off")  # the DefaultExperiment's step: 60 s
    config = RunConfig(plant=plant, reference=Step(level=298.15), steps=300)
    search = {"step_factor": None, "k_p": None}
    in_process = {"executor": "inprocess", "isolate": False}
    tune(config, tmp_path / "s", trials=4, seeds=range(2), search=search, run_options=in_process)
    study = read_study(tmp_path / "s")
    assert study["own_step_size"] == 60.0
    for t in study["trials"]:
        ran = read_manifest(trial_run(tmp_path / "s", t["number"]))["step_size"]
        assert ran == 60.0 * t["params"]["step_factor"]
    shutil.copy(build_fmu("dc_motor", 2), fmu)
    with pytest.raises(ConfigError, match="is of something else: fmu_sha256"):
        tune(config, tmp_path / "s", trials=5, seeds=range(2), search=search, resume=True)


@pytest.mark.slow
def test_tune_runs_its_trials_on_a_dask_cluster(tmp_path, run_cli):
    done = run_cli("tune --steps 300 --seeds 2 --trials 2 --out s --dask-local 2 --search k_p")
    assert done.returncode == 0, done.stderr
    assert "2 trials (0 failed)" in done.stdout
    assert len(read_study(tmp_path / "s")["trials"]) == 2


@pytest.mark.slow
def test_trials_at_once_give_the_same_study_for_the_same_number_and_differ_within_a_batch(
    tmp_path,
):
    for name in ("a", "b"):
        tune(SMALL, tmp_path / name, trials=6, seeds=range(2), parallel_trials=3)
    assert _trials(tmp_path / "a") == _trials(tmp_path / "b")
    params = [tuple(p.values()) for _, p in _trials(tmp_path / "a")]
    assert len(set(params)) == 6  # the constant liar keeps trials asked together apart
    assert all((trial_run(tmp_path / "a", n) / "run.json").is_file() for n in range(6))


@pytest.mark.slow
def test_a_trial_that_crashes_its_worker_fails_alone_when_trials_run_at_once(tmp_path):
    """The faulty FMU segfaults at its 20th step when k_p > 0.01 (its fail_step parameter set
    by the gain): with two trials at once, a crashing trial is failed with how it died, and
    the others are scored."""
    import esn_fmu.tuning as tuning

    real = tuning.apply_point

    def crash_when_large(config, values, space, step):
        config = real(config, values, space, step)
        if values["k_p"] > 0.01:  # a plant that segfaults for this trial
            from esn_fmu import FmuPlantConfig
            from plant_models.fmus import build_fmu

            plant = FmuPlantConfig(
                path=build_fmu("faulty", 2),
                inputs="u[0]",
                step_size=1.0,
                parameters={"fail_step": 20.0, "fail_mode": 4.0},
            )
            config = replace(config, plant=plant)
        return config

    tuning.apply_point = crash_when_large
    try:
        tune(
            SMALL, tmp_path / "s", trials=8, seeds=range(2), parallel_trials=2, search={"k_p": None}
        )
    finally:
        tuning.apply_point = real
    trials = read_study(tmp_path / "s")["trials"]
    crashed = [t for t in trials if t["state"] == "FAIL"]
    assert crashed and all(t["params"]["k_p"] > 0.01 for t in crashed)
    assert all("died from signal SIGSEGV" in t["error"] for t in crashed)
    assert all(t["state"] == "COMPLETE" for t in trials if t["params"]["k_p"] <= 0.01)


@pytest.mark.slow
def test_trials_at_once_on_a_dask_cluster_bring_back_their_scores(tmp_path, run_cli):
    """On Dask a trial's run stays where it ran; the given and the best are run again in the
    study directory, so the report draws them."""
    done = run_cli(
        "tune --steps 300 --seeds 2 --trials 4 --out s --dask-local 2 --parallel-trials 2 "
        "--search k_p"
    )
    assert done.returncode == 0, done.stderr
    study = read_study(tmp_path / "s")
    assert [t["state"] for t in study["trials"]] == ["COMPLETE"] * 4
    for record in (study["given"], study["best"]):
        assert (trial_run(tmp_path / "s", record["number"]) / "run.json").is_file()
    assert (tmp_path / "s" / "report" / "best_vs_given.png").is_file()


@pytest.mark.slow
def test_tune_with_a_study_file_runs_its_own_trial_seeds_and_says_so(tmp_path, run_cli):
    (tmp_path / "study.toml").write_text('method = "esn+fb"\nsteps = 300\nseeds = 1000\n')
    done = run_cli("tune --config study.toml --trials 1 --search k_p --out s --executor inprocess")
    assert done.returncode == 0, done.stderr
    assert "its seeds (1000) are a run's; each trial runs --seeds (8 unless given)" in done.stderr
    assert len(read_study(tmp_path / "s")["seeds"]) == 8


def test_a_resumed_study_reports_the_best_and_the_count_of_the_whole_study(tmp_path):
    tune(SMALL, tmp_path / "s", trials=3, seeds=range(2), run_options=FAST)
    before = min(t["value"] for t in read_study(tmp_path / "s")["trials"])
    seen = []
    tune(
        SMALL, tmp_path / "s", trials=5, seeds=range(2), resume=True, run_options=FAST,
        on_trial=seen.append,
    )  # fmt: skip
    assert [r["trials_done"] for r in seen] == [4, 5]  # of the budget of 5, not 1 and 2
    assert seen[0]["best_so_far"] == min(before, seen[0]["value"])  # not restarted on resume

"""The ``esn-fmu`` command end to end, in a subprocess, as a user runs it."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest

from esn_fmu.logs import read_log, read_manifest, read_seeds


@pytest.mark.slow
def test_help_lists_the_commands(run_cli):
    result = run_cli("--help")
    assert result.returncode == 0
    assert "run" in result.stdout
    assert "--method" in run_cli("run --help").stdout


@pytest.mark.slow
def test_a_run_writes_parquet_logs_and_prints_a_one_line_summary(run_cli, tmp_path):
    result = run_cli(
        "run --method esn+fb --reference tracking --seeds 3 --steps 400 --out runs/demo"
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1
    assert "3 seeds x 400 steps, 0 diverged, final mean |e| =" in lines[0]
    frame = read_log(tmp_path / "runs/demo")
    assert len(frame) == 3 * 400
    assert read_seeds(tmp_path / "runs/demo")["seed"].tolist() == [0, 1, 2]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--alpha", "0"], "alpha=0.0 is not allowed: must be > 0"),
        (["--forgetting-factor", "1.2"], "forgetting_factor=1.2"),
        (["--reservoir-size", "0"], "reservoir_size r=0"),
        (["--tap-size", "0"], "tap_size delta=0"),
        (["--kp", "-1"], "k_p=-1.0"),
        (["--kd", "-1"], "k_d=-1.0"),
        (["--spectral-radius", "0"], "spectral_radius=0.0"),
        (["--steps", "3"], "steps=3"),
        (["--method", "pid"], "unknown method 'pid'"),
        (["--reference", "sawtooth"], "unknown reference 'sawtooth'"),
        (["--plant", "tank"], "unknown plant 'tank'"),
        (
            [*"--plant nonlinear2 --switch-step 100".split()],
            "switch_step applies to the switching plant only",
        ),
        (["--reference", "missing.csv"], "does not exist"),
        (["--seeds", "0"], "seeds=0"),
    ],
)
def test_bad_input_exits_2_with_a_clear_message_and_writes_nothing(
    run_cli, tmp_path, args, message
):
    short = [] if "--steps" in args else ["--steps", "50"]
    result = run_cli("run", *args, *short, "--out", "runs/bad")
    assert result.returncode == 2
    assert message in result.stderr
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "runs").exists()


def test_a_nan_in_a_reference_file_exits_2(run_cli, tmp_path):
    (tmp_path / "ref.csv").write_text("y\n1.0\nnan\n1.0\n")
    result = run_cli("run --reference ref.csv --steps 50 --out runs/nan")
    assert result.returncode == 2 and "sample 1" in result.stderr
    assert not (tmp_path / "runs").exists()


@pytest.mark.slow
def test_an_existing_output_needs_overwrite(run_cli, tmp_path):
    args = ("run", "--method", "fb", "--seeds", "1", "--steps", "20", "--out", "runs/x", "--quiet")
    assert run_cli(*args).returncode == 0
    again = run_cli(*args)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert run_cli(*args, "--overwrite").returncode == 0


def test_an_unwritable_output_exits_2(run_cli, tmp_path):
    (tmp_path / "file").write_text("")
    result = run_cli("run --steps 20 --out file/run")
    assert result.returncode == 2 and "not writable" in result.stderr


@pytest.mark.slow
def test_without_a_terminal_reproduce_logs_a_line_per_finished_run(run_cli):
    result = run_cli("reproduce --seeds 2 --only decomposition --out res")
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if "esn_fmu.progress" in line]
    assert (
        len(lines) == 2
        and "run 1/2 done (step-esnfb)" in lines[0]
        and "run 2/2 done (tracking-esnfb)" in lines[1]
    )


def test_an_object_store_uri_without_a_bucket_is_exit_2(run_cli, tmp_path):
    result = run_cli("run --out s3:// --steps 10 --seeds 1")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "name a bucket (and a prefix) after s3://" in result.stderr


@pytest.mark.slow
def test_a_bad_storage_option_is_named_as_one(run_cli, tmp_path):
    result = run_cli("run --out r --storage-option =1")
    assert result.returncode == 2 and "--storage-option '=1': expected KEY=VALUE" in result.stderr


@pytest.mark.slow
def test_a_mimo_plant_runs_from_the_command_line_with_a_level_per_output(run_cli, tmp_path):
    """``--plant quadruple_tank --step-level 14,11``: both levels logged by name, the plant and
    its signals in run.json; a study file says the same with a level list and a pairing."""
    from esn_fmu.logs import read_log, read_manifest

    result = run_cli(
        "run --plant quadruple_tank --reference step --step-level 14,11 --steps 300 --seeds 2 "
        "--out tank --quiet"
    )
    assert result.returncode == 0, result.stderr
    manifest = read_manifest(tmp_path / "tank")
    assert manifest["config"]["plant"] == {"name": "quadruple_tank"}
    assert manifest["signals"] == {"inputs": ["v1", "v2"], "outputs": ["h1", "h2"]}
    frame = read_log(tmp_path / "tank", columns=["y_ref", "y"])
    assert list(frame.columns) == [*"seed k y_ref[h1] y_ref[h2] y[h1] y[h2]".split()]
    assert set(frame["y_ref[h2]"]) == {11.0}

    (tmp_path / "zones.toml").write_text(
        'method = "fb"\nsteps = 100\nseeds = 1\n[plant]\nname = "two_zone"\n'
        '[reference]\nkind = "step"\nlevel = [300.0, 296.0]\n[controller]\npairing = [1, 0]\n'
    )
    result = run_cli("run --config zones.toml --out zones --quiet")
    assert result.returncode == 0, result.stderr
    assert read_manifest(tmp_path / "zones")["config"]["controller"]["pairing"] == [1, 0]


@pytest.mark.slow
@pytest.mark.parametrize(
    "flags, message",
    [
        ([*"--plant mixing_tank --step-level 1.2".split()], "the reference gives 1 output"),
        ([*"--plant nonlinear1 --step-level 1,2".split()], "the reference gives 2 output"),
        (
            [*"--plant two_zone --step-level 300,296 --pairing 0,5".split()],
            r"pairing=\(0, 5\): give each of the 2 inputs \(P1, P2\)",
        ),
        ([*"--plant two_zone --step-level 300,x".split()], "one per output separated by commas"),
        (["--plant", "triple_tank"], "triple_tank"),
        (
            [*"--plant two_zone --step-level 300,296 --gain-p 1,x".split()],
            "a row of gains per input, the rows separated by ';'",
        ),
        (
            [*"--plant two_zone --step-level 300,296 --gain-p 1,1".split()],
            r"gain_p is 1 x 2: the plant has 2 input\(s\) \(P1, P2\)",
        ),
        (
            [*"--plant two_zone --step-level 300,296 --gain-p 0,1;1,0".split()]
            + ["--pairing", "1,0"],
            "left out when gain_p is given",
        ),
        (
            [*"--plant two_zone --step-level 300,296 --gain-p 1,0;0,1".split()]
            + ["--gain-p", "0,1;1,0"],
            "--gain-p was given twice",
        ),
        ([*"--plant nonlinear1 --gain-p 1".split()], "a gain matrix is for a plant with several"),
    ],
)
def test_a_mimo_loop_that_cannot_be_closed_is_exit_2_and_nothing_written(
    run_cli, tmp_path, flags, message
):
    result = run_cli(
        "run", *flags, *"--reference step --steps 50 --seeds 1 --out r".split()
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert re.search(message, result.stderr), result.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_a_gain_matrix_closes_a_plant_of_two_inputs_and_one_output(run_cli, tmp_path):
    """``--input v1,v2 --output h1 --gain-p '1;1'``: both pumps act on the one level the run
    controls; each is logged, run.json records the matrix, and the level ends near its step
    (from rest, 12.4 cm, to 14 cm)."""
    from plant_models.fmus import build_fmu

    result = run_cli(
        f"run --fmu {build_fmu('quadruple_tank', 2)} --input v1,v2 --output h1 --gain-p 1;1 "
        "--reference step --step-level 14 --steps 1000 --seeds 1 --out r --quiet"
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    manifest = read_manifest(tmp_path / "r")
    assert manifest["signals"] == {"inputs": ["v1", "v2"], "outputs": ["h1"]}
    assert manifest["config"]["controller"]["gain_p"] == [[1.0], [1.0]]
    log = read_log(tmp_path / "r", columns=["y", "u_bar"])
    assert list(log.columns) == [*"seed k y[h1] u_bar[v1] u_bar[v2]".split()]
    assert (log["y[h1]"].iloc[-100:] - 14.0).abs().mean() < 0.5


@pytest.mark.slow
def test_a_study_file_gives_the_gain_matrix_as_a_list_of_rows(run_cli, tmp_path):
    (tmp_path / "mix.toml").write_text(
        'method = "fb"\nsteps = 50\nseeds = 1\n[plant]\nname = "mixing_tank"\n'
        '[reference]\nkind = "step"\nlevel = [1.2, 55.0]\n'
        "[controller]\ngain_p = [[1, 1], [1, -1]]\ngain_d = [[0, 0], [0, 0]]\n"
    )
    result = run_cli("run --config mix.toml --out mix --quiet")
    assert result.returncode == 0, result.stderr
    saved = read_manifest(tmp_path / "mix")["config"]["controller"]
    assert (saved["gain_p"], saved["gain_d"]) == ([[1.0, 1.0], [1.0, -1.0]], [[0.0, 0.0]] * 2)


@pytest.mark.slow
def test_tune_tunes_a_mimo_plant_on_the_mean_of_its_outputs_errors(run_cli, tmp_path):
    """A trial's score on the two-zone plant is the objective of each seed's errors averaged over
    T1 and T2 (each in % of its own step); the best study file reproduces it through run; the
    report draws each output and each heater."""
    import json

    from esn_fmu.tuning import objective, seed_errors

    result = run_cli(
        "tune --plant two_zone --reference step --step-level 300,296 --trials 2 --seeds 2 "
        "--steps 200 --out study"
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "study" / "tune.json").read_text())
    given = summary["given"]
    log = read_log(tmp_path / "study" / "trials" / f"{given['number']:05d}")
    per_output = [
        seed_errors(
            log[["seed", "k", f"y_ref[{t}]", f"y[{t}]"]].set_axis(
                [*"seed k y_ref y".split()], axis=1
            ),
            200,
        )
        for t in ("T1", "T2")
    ]
    mean = per_output[0].copy()
    for column in ("transient", "final"):
        mean[column] = (per_output[0][column] + per_output[1][column]) / 2
    assert given["value"] == pytest.approx(objective(mean), rel=1e-12)
    assert np.isfinite(summary["best"]["value"])
    best = run_cli("run --config study/best.toml --out again --quiet")
    assert best.returncode == 0, best.stderr
    assert (tmp_path / "study" / "report" / "best_vs_given.png").is_file()


@pytest.mark.slow
def test_a_mimo_fmu_runs_from_the_command_line_as_the_built_in_plant(run_cli, tmp_path):
    """``--input v1 --input v2 --output h1,h2``: two inputs and two outputs (a repeated flag or a
    comma list), the loop closed on the FMU in worker processes, every element logged by its
    variable; the zoo FMU's log equals the built-in plant's, bit for bit; run.json names the
    variables, and a study file says the same with lists."""
    from plant_models.fmus import build_fmu

    from esn_fmu.logs import read_log, read_manifest

    fmu = build_fmu("quadruple_tank", 3)
    common = ("--reference", "step", "--step-level", "14,11", "--steps", "200", "--seeds", "2")
    result = run_cli(  # the paper's settings, as the built-in plant runs them
        f"run --fmu {fmu} --input v1 --input v2 --output h1,h2 --commissioning off",
        *common, "--out", "fmu", "--quiet",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert run_cli("run", "--plant", "quadruple_tank", *common, "--out", "model").returncode == 0
    manifest = read_manifest(tmp_path / "fmu")
    assert manifest["signals"] == {"inputs": ["v1", "v2"], "outputs": ["h1", "h2"]}
    assert manifest["config"]["plant"]["fmu"]["inputs"] == ["v1", "v2"]
    got, want = read_log(tmp_path / "fmu"), read_log(tmp_path / "model")
    columns = [*"y[h1] y[h2] u[v1] u[v2] u_b[v2] y_ref[h1]".split()]
    pd.testing.assert_frame_equal(got[columns], want[columns])

    (tmp_path / "tank.toml").write_text(
        f'method = "esn+fb"\nsteps = 200\nseeds = 2\n[fmu]\npath = "{fmu}"\n'
        'inputs = ["v1", "v2"]\noutputs = ["h1", "h2"]\ncommissioning = "off"\n'
        '[reference]\nkind = "step"\nlevel = [14.0, 11.0]\n'
    )
    assert run_cli("run --config tank.toml --out toml --quiet").returncode == 0
    pd.testing.assert_frame_equal(read_log(tmp_path / "toml"), got)


@pytest.mark.slow
@pytest.mark.parametrize(
    "flags, message",
    [
        ([*"--input v1 --input v2 --output h1".split()], "give a gain matrix of 2 x 1"),
        ([*"--input v1,v1 --output h1,h2".split()], "v1 are named twice"),
        ([*"--input v1,v2 --output h1,h2 --scaling identify".split()], "excites one input"),
        ([*"--input v1,v2 --output h1,h2 --step-level 14".split()], "gives 1 output"),
    ],
)
def test_a_mimo_fmu_loop_that_cannot_run_is_exit_2_and_nothing_written(
    run_cli, tmp_path, flags, message
):
    from plant_models.fmus import build_fmu

    result = run_cli(
        "run", "--fmu", str(build_fmu("quadruple_tank", 2)), *flags, "--reference", "step",
        *([] if "--step-level" in flags else ["--step-level", "14,11"]),
        *"--steps 50 --seeds 1 --out r".split(),
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert message in result.stderr, result.stderr
    assert not (tmp_path / "r").exists()


def test_the_commands_are_the_cores_and_those_registered_from_above():
    from esn_fmu.cli import COMMANDS, make_parser

    commands = set(make_parser()._subparsers._group_actions[0].choices)
    assert {"run", "inspect", "export-controller", "build-fmus"} <= commands
    assert {"tune", "reproduce", "report"} <= commands  # analysis', by its entry point
    assert len(COMMANDS) == 4


def test_the_command_in_process_says_its_version(capsys):
    from esn_fmu import __version__
    from esn_fmu.cli import main

    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and __version__ in capsys.readouterr().out

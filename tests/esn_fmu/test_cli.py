"""The ``esn-fmu`` command end to end, in a subprocess, as a user runs it."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from esn_fmu.logs import read_log, read_manifest, read_seeds


@pytest.mark.slow
def test_help_lists_the_commands(run_cli):
    result = run_cli("--help")
    assert result.returncode == 0
    assert "run" in result.stdout
    assert "--method" in run_cli("run", "--help").stdout


@pytest.mark.slow
def test_a_run_writes_parquet_logs_and_prints_a_one_line_summary(run_cli, tmp_path):
    result = run_cli(
        "run",
        "--method",
        "esn+fb",
        "--reference",
        "tracking",
        "--seeds",
        "3",
        "--steps",
        "400",
        "--out",
        "runs/demo",
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert len(lines) == 1
    assert "3 seeds x 400 steps, 0 diverged, final mean |e| =" in lines[0]
    frame = read_log(tmp_path / "runs/demo")
    assert len(frame) == 3 * 400
    assert read_seeds(tmp_path / "runs/demo")["seed"].tolist() == [0, 1, 2]


@pytest.mark.slow
def test_a_toml_config_file_sets_the_run_and_flags_override_it(run_cli, tmp_path):
    (tmp_path / "study.toml").write_text(
        'method = "fb"\nsteps = 200\nseeds = 2\n[reference]\nkind = "step"\nlevel = 2.0\n'
        '[controller]\nk_p = "U(0,0.01)"\n'
    )
    result = run_cli(
        "run", "--config", "study.toml", "--steps", "150", "--out", "runs/toml", "--quiet"
    )
    assert result.returncode == 0, result.stderr
    manifest = read_manifest(tmp_path / "runs/toml")
    assert manifest["config"]["method"] == "fb" and manifest["config"]["steps"] == 150
    assert manifest["config"]["reference"] == {"kind": "step", "level": 2.0, "start": 0}
    assert read_seeds(tmp_path / "runs/toml")["k_p"].nunique() == 2


@pytest.mark.slow
def test_a_reference_from_a_csv_column(run_cli, tmp_path):
    pd.DataFrame({"time": range(100), "target": [1.0 + 0.01 * k for k in range(100)]}).to_csv(
        tmp_path / "ref.csv", index=False
    )
    result = run_cli(
        "run",
        "--method",
        "fb",
        "--reference",
        "ref.csv",
        "--reference-column",
        "target",
        "--steps",
        "120",
        "--seeds",
        "1",
        "--out",
        "runs/csv",
        "--quiet",
    )
    assert result.returncode == 0, result.stderr
    y_ref = read_log(tmp_path / "runs/csv", columns=["y_ref"])["y_ref"]
    assert y_ref.iloc[99] == pytest.approx(1.99) and y_ref.iloc[119] == pytest.approx(1.99)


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
            ["--plant", "nonlinear2", "--switch-step", "100"],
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
    result = run_cli("run", "--reference", "ref.csv", "--steps", "50", "--out", "runs/nan")
    assert result.returncode == 2 and "sample 1" in result.stderr
    assert not (tmp_path / "runs").exists()


@pytest.mark.slow
def test_an_existing_output_needs_overwrite(run_cli, tmp_path):
    args = ("run", "--method", "fb", "--seeds", "1", "--steps", "20", "--out", "runs/x", "--quiet")
    assert run_cli(*args).returncode == 0
    again = run_cli(*args)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert run_cli(*args, "--overwrite").returncode == 0


@pytest.mark.slow
@pytest.mark.parametrize(
    "twice",
    [
        ["--scaling", "declared", "--scaling", "none"],
        ["--steps", "10", "--steps", "20"],
        ["--step-level", "298", "--step-level", "296"],
        ["--out", "a", "--out", "b"],
    ],
)
def test_a_flag_that_takes_one_value_refuses_a_second(run_cli, tmp_path, twice):
    result = run_cli("run", "--out", "r", *twice)
    assert result.returncode == 2
    assert f"{twice[0]} was given twice" in result.stderr and "it takes one value" in result.stderr
    assert not (tmp_path / "r").exists() and not (tmp_path / "a").exists()


@pytest.mark.slow
def test_a_repeatable_flag_still_repeats(run_cli, tmp_path):
    result = run_cli(
        "run",
        "--method",
        "fb",
        "--steps",
        "10",
        "--seeds",
        "1",
        "--out",
        "r",
        "--quiet",
        "--set",
        "controller.k_p=0.1",
        "--set",
        "controller.k_d=0.0",
    )
    assert result.returncode == 0, result.stderr


def test_an_unwritable_output_exits_2(run_cli, tmp_path):
    (tmp_path / "file").write_text("")
    result = run_cli("run", "--steps", "20", "--out", "file/run")
    assert result.returncode == 2 and "not writable" in result.stderr


@pytest.mark.slow
def test_the_python_api_reads_the_study_file_the_cli_reads(run_cli, tmp_path):
    from esn_fmu import RunConfig
    from esn_fmu.config import seeds_from_toml
    from esn_fmu.logs import read_manifest

    (tmp_path / "study.toml").write_text(
        'method = "fb"\nsteps = 40\nseeds = 3\nseed_start = 5\n'
        '[controller]\nk_p = "U(0,0.01)"\n[plant]\nname = "nonlinear2"\n'
    )
    result = run_cli("run", "--config", "study.toml", "--out", "r", "--quiet")
    assert result.returncode == 0, result.stderr
    manifest = read_manifest(tmp_path / "r")
    assert manifest["config"] == RunConfig.from_toml(tmp_path / "study.toml").to_dict()
    assert manifest["seeds"] == seeds_from_toml(tmp_path / "study.toml") == [5, 6, 7]


@pytest.mark.slow
def test_without_a_terminal_run_logs_a_line_per_finished_chunk_and_quiet_silences_it(run_cli):
    result = run_cli(
        "run", "--method", "fb", "--seeds", "5", "--chunk-size", "2", "--steps", "40", "--out", "r"
    )
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if "esn_fmu.progress" in line]
    assert [line.split(": ", 1)[1].split(" done")[0] for line in lines] == [
        "chunk 1/3",
        "chunk 2/3",
        "chunk 3/3",
    ]
    assert "200 of 200 seed-steps (100 %)" in lines[-1] and "elapsed, ETA" in lines[-1]
    quiet = run_cli(
        "run",
        "--method",
        "fb",
        "--seeds",
        "5",
        "--chunk-size",
        "2",
        "--steps",
        "40",
        "--out",
        "q",
        "--quiet",
    )
    assert quiet.returncode == 0 and "esn_fmu.progress" not in quiet.stderr


@pytest.mark.slow
def test_without_a_terminal_reproduce_logs_a_line_per_finished_run(run_cli):
    result = run_cli("reproduce", "--seeds", "2", "--only", "decomposition", "--out", "res")
    assert result.returncode == 0, result.stderr
    lines = [line for line in result.stderr.splitlines() if "esn_fmu.progress" in line]
    assert (
        len(lines) == 2
        and "run 1/2 done (step-esnfb)" in lines[0]
        and "run 2/2 done (tracking-esnfb)" in lines[1]
    )


def test_a_study_file_nested_too_deeply_is_exit_2(run_cli, tmp_path):
    (tmp_path / "deep.toml").write_text("a = " + "{b = " * 500 + "1" + "}" * 500 + "\n")
    result = run_cli("run", "--config", "deep.toml", "--out", "r")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "nests its tables or arrays too deeply" in result.stderr


def test_an_object_store_uri_without_a_bucket_is_exit_2(run_cli, tmp_path):
    result = run_cli("run", "--out", "s3://", "--steps", "10", "--seeds", "1")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "name a bucket (and a prefix) after s3://" in result.stderr


@pytest.mark.slow
def test_a_bad_storage_option_is_named_as_one(run_cli, tmp_path):
    result = run_cli("run", "--out", "r", "--storage-option", "=1")
    assert result.returncode == 2 and "--storage-option '=1': expected KEY=VALUE" in result.stderr


@pytest.mark.slow
def test_a_full_standard_output_is_exit_1_with_the_run_kept(tmp_path):
    with open("/dev/full", "w") as full:
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "esn_fmu",
                "run",
                "--method",
                "fb",
                "--steps",
                "10",
                "--seeds",
                "1",
                "--out",
                "r",
                "--quiet",
            ],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            cwd=tmp_path,
            timeout=300,
        )
    assert (
        result.returncode == 1
        and "Traceback" not in result.stderr
        and "Exception ignored" not in result.stderr
    )
    assert "cannot write to standard output (No space left on device)" in result.stderr
    assert read_manifest(tmp_path / "r")["status"] == "complete"


@pytest.mark.slow
@pytest.mark.parametrize("closed", ["1>&-", "2>&-"])
def test_a_closed_standard_stream_does_not_stop_the_run(tmp_path, closed):
    command = f"'{sys.executable}' -m esn_fmu run --method fb --steps 10 --seeds 1 --out r {closed}"
    result = subprocess.run(
        ["sh", "-c", command], cwd=tmp_path, timeout=300, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    assert read_manifest(tmp_path / "r")["status"] == "complete"


def test_the_help_states_the_configs_own_defaults():
    import dataclasses

    from esn_fmu import ControllerConfig, FmuPlantConfig, RunConfig
    from esn_fmu.cli import make_parser

    run_parser = make_parser()._subparsers._group_actions[0].choices["run"]
    helps = {a.dest: a.help or "" for a in run_parser._actions}
    c = ControllerConfig()
    assert f"(default {c.reservoir_size})" in helps["reservoir_size"]
    assert f"(default {c.prior.steps})" in helps["prior_steps"]
    assert f"(default {RunConfig().steps})" in helps["steps"]
    fmu_default = {f.name: f.default for f in dataclasses.fields(FmuPlantConfig)}
    assert f"(default {fmu_default['identify_steps']})" in helps["identify_steps"]


def test_each_config_flag_is_declared_by_its_field_and_sets_that_field(tmp_path):
    """No hand-written flag table: a config field declares its flag and help (its metadata); the
    run command has exactly those flags, and each sets the field at its path."""
    from esn_fmu.cli import _FLAG_PATHS, build_run_config, make_parser
    from esn_fmu.config import PER_ELEMENT, config_flags
    from plant_models.fmus import build_fmu

    parser = make_parser()
    run_parser = parser._subparsers._group_actions[0].choices["run"]
    declared = config_flags()
    assert _FLAG_PATHS == {spec.name[2:].replace("-", "_"): path for path, spec, _ in declared}
    given = {"int": "7", "float": "0.25", "text": "0.5"}
    fmu = str(build_fmu("tank", 2))
    for path, spec, default in declared:
        assert run_parser._option_string_actions[spec.name].help.startswith(spec.help), spec.name
        if spec.kind not in given:
            continue
        args = parser.parse_args(
            ["run", "--out", str(tmp_path / "r"), spec.name, given[spec.kind]]
            + (["--fmu", fmu] if path.startswith("fmu.") else [])
        )
        config, _ = build_run_config(args)
        value: object = config
        for part in path.replace("fmu.", "plant.").split("."):
            value = getattr(value, part)
        if path.removeprefix("fmu.") in PER_ELEMENT:  # one value per element: the tank has one
            (value,) = value
        assert value == float(given[spec.kind]) != default, (spec.name, value)


def test_every_config_field_a_flag_sets_names_a_flag_the_run_command_has():
    """flag_of (what the zoo benchmark prints tuned settings with) inverts the CLI's one table of
    flags; each flag it names is one esn-fmu run takes."""
    from esn_fmu.cli import _FLAG_PATHS, flag_of, make_parser

    run_parser = make_parser()._subparsers._group_actions[0].choices["run"]
    for dest, path in _FLAG_PATHS.items():
        flag = flag_of(path)
        assert flag == "--" + dest.replace("_", "-")
        assert flag in run_parser._option_string_actions, flag
    assert flag_of("k_p") == "--kp" and flag_of("step_size") == "--step-size"
    with pytest.raises(KeyError):
        flag_of("no_such_field")


@pytest.mark.slow
def test_a_mimo_plant_runs_from_the_command_line_with_a_level_per_output(run_cli, tmp_path):
    """``--plant quadruple_tank --step-level 14,11``: both levels logged by name, the plant and
    its signals in run.json; a study file says the same with a level list and a pairing."""
    from esn_fmu.logs import read_log, read_manifest

    result = run_cli(
        "run", "--plant", "quadruple_tank", "--reference", "step", "--step-level", "14,11",
        "--steps", "300", "--seeds", "2", "--out", "tank", "--quiet",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    manifest = read_manifest(tmp_path / "tank")
    assert manifest["config"]["plant"] == {"name": "quadruple_tank"}
    assert manifest["signals"] == {"inputs": ["v1", "v2"], "outputs": ["h1", "h2"]}
    frame = read_log(tmp_path / "tank", columns=["y_ref", "y"])
    assert list(frame.columns) == ["seed", "k", "y_ref[h1]", "y_ref[h2]", "y[h1]", "y[h2]"]
    assert set(frame["y_ref[h2]"]) == {11.0}

    (tmp_path / "zones.toml").write_text(
        'method = "fb"\nsteps = 100\nseeds = 1\n[plant]\nname = "two_zone"\n'
        '[reference]\nkind = "step"\nlevel = [300.0, 296.0]\n[controller]\npairing = [1, 0]\n'
    )
    result = run_cli("run", "--config", "zones.toml", "--out", "zones", "--quiet")
    assert result.returncode == 0, result.stderr
    assert read_manifest(tmp_path / "zones")["config"]["controller"]["pairing"] == [1, 0]


@pytest.mark.slow
@pytest.mark.parametrize(
    "flags, message",
    [
        (["--plant", "mixing_tank", "--step-level", "1.2"], "the reference gives 1 output"),
        (["--plant", "nonlinear1", "--step-level", "1,2"], "the reference gives 2 output"),
        (
            ["--plant", "two_zone", "--step-level", "300,296", "--pairing", "0,5"],
            r"pairing=\(0, 5\): give each of the 2 inputs \(P1, P2\)",
        ),
        (["--plant", "two_zone", "--step-level", "300,x"], "one per output separated by commas"),
        (["--plant", "triple_tank"], "triple_tank"),
        (
            ["--plant", "two_zone", "--step-level", "300,296", "--gain-p", "1,x"],
            "a row of gains per input, the rows separated by ';'",
        ),
        (
            ["--plant", "two_zone", "--step-level", "300,296", "--gain-p", "1,1"],
            r"gain_p is 1 x 2: the plant has 2 input\(s\) \(P1, P2\)",
        ),
        (
            ["--plant", "two_zone", "--step-level", "300,296", "--gain-p", "0,1;1,0"]
            + ["--pairing", "1,0"],
            "left out when gain_p is given",
        ),
        (
            ["--plant", "two_zone", "--step-level", "300,296", "--gain-p", "1,0;0,1"]
            + ["--gain-p", "0,1;1,0"],
            "--gain-p was given twice",
        ),
        (["--plant", "nonlinear1", "--gain-p", "1"], "a gain matrix is for a plant with several"),
    ],
)
def test_a_mimo_loop_that_cannot_be_closed_is_exit_2_and_nothing_written(
    run_cli, tmp_path, flags, message
):
    result = run_cli(
        "run", *flags, "--reference", "step", "--steps", "50", "--seeds", "1", "--out", "r"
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
        "run", "--fmu", str(build_fmu("quadruple_tank", 2)), "--input", "v1,v2",
        "--output", "h1", "--gain-p", "1;1", "--reference", "step", "--step-level", "14",
        "--steps", "1000", "--seeds", "1", "--out", "r", "--quiet",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    manifest = read_manifest(tmp_path / "r")
    assert manifest["signals"] == {"inputs": ["v1", "v2"], "outputs": ["h1"]}
    assert manifest["config"]["controller"]["gain_p"] == [[1.0], [1.0]]
    log = read_log(tmp_path / "r", columns=["y", "u_bar"])
    assert list(log.columns) == ["seed", "k", "y[h1]", "u_bar[v1]", "u_bar[v2]"]
    assert (log["y[h1]"].iloc[-100:] - 14.0).abs().mean() < 0.5


@pytest.mark.slow
def test_a_study_file_gives_the_gain_matrix_as_a_list_of_rows(run_cli, tmp_path):
    (tmp_path / "mix.toml").write_text(
        'method = "fb"\nsteps = 50\nseeds = 1\n[plant]\nname = "mixing_tank"\n'
        '[reference]\nkind = "step"\nlevel = [1.2, 55.0]\n'
        "[controller]\ngain_p = [[1, 1], [1, -1]]\ngain_d = [[0, 0], [0, 0]]\n"
    )
    result = run_cli("run", "--config", "mix.toml", "--out", "mix", "--quiet")
    assert result.returncode == 0, result.stderr
    saved = read_manifest(tmp_path / "mix")["config"]["controller"]
    assert (saved["gain_p"], saved["gain_d"]) == ([[1.0, 1.0], [1.0, -1.0]], [[0.0, 0.0]] * 2)


@pytest.mark.slow
def test_a_reference_file_gives_each_output_its_column_from_flags_and_study_files(
    run_cli, tmp_path
):
    """A CSV with a column per level: by default the columns named by the outputs, or those
    ``--reference-column`` names in the outputs' order; each logged as that output's y_ref (the
    last sample held), and the same from a study file."""
    k = np.arange(80)
    pd.DataFrame({"h2": 12.0 + 0.01 * k, "h1": 13.0 + 0.02 * k, "other": 0.0}).to_csv(
        tmp_path / "levels.csv", index=False
    )
    common = ("--plant", "quadruple_tank", "--method", "fb", "--steps", "100", "--seeds", "1")
    assert (
        run_cli("run", *common, "--reference", "levels.csv", "--out", "a", "--quiet").returncode
        == 0
    )
    log = read_log(tmp_path / "a", columns=["y_ref"])
    np.testing.assert_allclose(log["y_ref[h1]"], np.r_[13.0 + 0.02 * k, [13.0 + 0.02 * 79] * 20])
    np.testing.assert_allclose(log["y_ref[h2]"], np.r_[12.0 + 0.01 * k, [12.0 + 0.01 * 79] * 20])

    swapped = ("--reference", "levels.csv", "--reference-column", "h2", "--reference-column", "h1")
    assert run_cli("run", *common, *swapped, "--out", "b", "--quiet").returncode == 0
    np.testing.assert_array_equal(
        read_log(tmp_path / "b")["y_ref[h1]"], read_log(tmp_path / "a")["y_ref[h2]"]
    )
    (tmp_path / "levels.toml").write_text(
        'method = "fb"\nsteps = 100\nseeds = 1\n[plant]\nname = "quadruple_tank"\n'
        '[reference]\nkind = "file"\npath = "levels.csv"\n'
    )
    assert run_cli("run", "--config", "levels.toml", "--out", "c", "--quiet").returncode == 0
    pd.testing.assert_frame_equal(read_log(tmp_path / "c"), read_log(tmp_path / "a"))

    one = run_cli("run", *common, *swapped[:4], "--out", "d")  # one column for two outputs
    assert one.returncode == 2 and "the reference gives 1 output(s)" in one.stderr, one.stderr
    assert not (tmp_path / "d").exists()


@pytest.mark.slow
def test_tune_tunes_a_mimo_plant_on_the_mean_of_its_outputs_errors(run_cli, tmp_path):
    """A trial's score on the two-zone plant is the objective of each seed's errors averaged over
    T1 and T2 (each in % of its own step); the best study file reproduces it through run; the
    report draws each output and each heater."""
    import json

    import numpy as np

    from esn_fmu.tuning import objective, seed_errors

    result = run_cli(
        "tune", "--plant", "two_zone", "--reference", "step", "--step-level", "300,296",
        "--trials", "2", "--seeds", "2", "--steps", "200", "--out", "study",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    summary = json.loads((tmp_path / "study" / "tune.json").read_text())
    given = summary["given"]
    log = read_log(tmp_path / "study" / "trials" / f"{given['number']:05d}")
    per_output = [
        seed_errors(
            log[["seed", "k", f"y_ref[{t}]", f"y[{t}]"]].set_axis(
                ["seed", "k", "y_ref", "y"], axis=1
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
    best = run_cli("run", "--config", "study/best.toml", "--out", "again", "--quiet")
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
    result = run_cli(
        "run", "--fmu", str(fmu), "--input", "v1", "--input", "v2", "--output", "h1,h2",
        *common, "--out", "fmu", "--quiet",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert run_cli("run", "--plant", "quadruple_tank", *common, "--out", "model").returncode == 0
    manifest = read_manifest(tmp_path / "fmu")
    assert manifest["signals"] == {"inputs": ["v1", "v2"], "outputs": ["h1", "h2"]}
    assert manifest["config"]["plant"]["fmu"]["inputs"] == ["v1", "v2"]
    got, want = read_log(tmp_path / "fmu"), read_log(tmp_path / "model")
    columns = ["y[h1]", "y[h2]", "u[v1]", "u[v2]", "u_b[v2]", "y_ref[h1]"]
    pd.testing.assert_frame_equal(got[columns], want[columns])

    (tmp_path / "tank.toml").write_text(
        f'method = "esn+fb"\nsteps = 200\nseeds = 2\n[fmu]\npath = "{fmu}"\n'
        'inputs = ["v1", "v2"]\noutputs = ["h1", "h2"]\n'
        '[reference]\nkind = "step"\nlevel = [14.0, 11.0]\n'
    )
    assert run_cli("run", "--config", "tank.toml", "--out", "toml", "--quiet").returncode == 0
    pd.testing.assert_frame_equal(read_log(tmp_path / "toml"), got)


@pytest.mark.slow
@pytest.mark.parametrize(
    "flags, message",
    [
        (["--input", "v1", "--input", "v2", "--output", "h1"], "give a gain matrix of 2 x 1"),
        (["--input", "v1,v1", "--output", "h1,h2"], "v1 are named twice"),
        (["--input", "v1,v2", "--output", "h1,h2", "--scaling", "identify"], "excites one input"),
        (["--input", "v1,v2", "--output", "h1,h2", "--step-level", "14"], "gives 1 output"),
    ],
)
def test_a_mimo_fmu_loop_that_cannot_run_is_exit_2_and_nothing_written(
    run_cli, tmp_path, flags, message
):
    from plant_models.fmus import build_fmu

    result = run_cli(
        "run", "--fmu", str(build_fmu("quadruple_tank", 2)), *flags, "--reference", "step",
        *([] if "--step-level" in flags else ["--step-level", "14,11"]),
        "--steps", "50", "--seeds", "1", "--out", "r",
    )  # fmt: skip
    assert result.returncode == 2, result.stderr
    assert message in result.stderr, result.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_inspect_shows_what_a_mimo_run_would_use_per_element(run_cli):
    from plant_models.fmus import build_fmu

    result = run_cli(
        "inspect", str(build_fmu("two_zone", 3)), "--input", "P1,P2", "--output", "T1",
        "--output", "T2", "--reference", "step", "--step-level", "300,296",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "a run (--input P1 --input P2 --output T1 --output T2 --scaling visited)" in out
    assert "actuator limits: P2 in [0, 2000] W (u_bar[P2] in [0, 1])" in out
    assert "y[T2] = " in out and "widened to" in out


@pytest.mark.slow
def test_relative_paths_are_taken_from_the_file_that_names_them(run_cli, tmp_path):
    """A study file's FMU and reference file relative to the study file; run.json's FMU found
    from any directory (export-controller --from ../proj/r)."""
    import shutil

    from plant_models.fmus import build_fmu

    project = tmp_path / "proj"
    (project / "studies").mkdir(parents=True)
    shutil.copy(build_fmu("tank", 2), project / "tank.fmu")
    (project / "levels.csv").write_text("y\n" + "1.0\n" * 60)
    (project / "studies" / "tank.toml").write_text(
        'method = "esn+fb"\nsteps = 50\nseeds = 1\n[fmu]\npath = "../tank.fmu"\n'
        '[reference]\nkind = "file"\npath = "../levels.csv"\ncolumn = "y"\n'
    )
    done = run_cli("run", "--config", "proj/studies/tank.toml", "--out", "proj/r", "--quiet")
    assert done.returncode == 0, done.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    exported = subprocess.run(
        [sys.executable, "-m", "esn_fmu", "export-controller", "--from", "../proj/r", "--seed",
         "0", "--out", "c.fmu"],
        cwd=elsewhere, capture_output=True, text=True,
    )  # fmt: skip
    assert exported.returncode == 0, exported.stderr
    assert (elsewhere / "c.fmu").is_file()


def test_the_eta_is_measured_after_the_first_unit_not_over_the_compile(monkeypatch, esn_logs):
    """The first unit of work carries the kernels' compile (or a resumed run's chunks done
    before): the rate, and the ETA, are measured from its end."""
    import logging

    import esn_fmu.cli.output as cli

    clock = iter([0.0, 60.0, 60.0, 62.0, 62.0])  # start; the compile-heavy chunk; a 2 s chunk
    monkeypatch.setattr(cli.time, "monotonic", lambda: next(clock))
    esn_logs.set_level(logging.INFO, logger="esn_fmu.progress")
    display = cli.ProgressDisplay(400, desc="run", quiet=False, unit="chunk", marks=[100, 200, 400])
    display.terminal = False
    display.update(100)
    display.update(100)
    lines = [r.getMessage() for r in esn_logs.records if r.name == "esn_fmu.progress"]
    assert "ETA unknown yet" in lines[0]
    assert lines[1].endswith("ETA 4 s")  # 200 left at 100 per 2 s, not at 200 per 62 s

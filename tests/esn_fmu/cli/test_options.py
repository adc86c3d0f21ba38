"""From flags and study files to a config (esn_fmu.cli.options): the file's tables, the flags over
them, --set, the reference, paths taken from the file that names them."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from esn_fmu.logs import read_log, read_manifest, read_seeds
from plant_models.fmus import build_fmu


def _run_study(run_cli, tmp_path, study: str, flags: str, out: str) -> dict:
    """``esn-fmu run --config study.toml FLAGS --out OUT`` with ``study`` as the study file; the
    manifest it wrote."""
    (tmp_path / "study.toml").write_text(study)
    result = run_cli(f"run --config study.toml {flags} --out {out} --quiet")
    assert result.returncode == 0, result.stderr
    return read_manifest(tmp_path / out)


@pytest.mark.slow
def test_a_toml_config_file_sets_the_run_and_flags_override_it(run_cli, tmp_path):
    study = (
        'method = "fb"\nsteps = 200\nseeds = 2\n[reference]\nkind = "step"\nlevel = 2.0\n'
        '[controller]\nk_p = "U(0,0.01)"\n'
    )
    manifest = _run_study(run_cli, tmp_path, study, "--steps 150", "runs/toml")
    assert manifest["config"]["method"] == "fb" and manifest["config"]["steps"] == 150
    assert manifest["config"]["reference"] == {"kind": "step", "level": 2.0, "start": 0}
    assert read_seeds(tmp_path / "runs/toml")["k_p"].nunique() == 2


@pytest.mark.slow
def test_a_reference_from_a_csv_column(run_cli, tmp_path):
    pd.DataFrame({"time": range(100), "target": [1.0 + 0.01 * k for k in range(100)]}).to_csv(
        tmp_path / "ref.csv", index=False
    )
    result = run_cli(
        "run --method fb --reference ref.csv --reference-column target --steps 120 --seeds 1 "
        "--out runs/csv --quiet"
    )
    assert result.returncode == 0, result.stderr
    y_ref = read_log(tmp_path / "runs/csv", columns=["y_ref"])["y_ref"]
    assert y_ref.iloc[99] == pytest.approx(1.99) and y_ref.iloc[119] == pytest.approx(1.99)


@pytest.mark.slow
def test_the_python_api_reads_the_study_file_the_cli_reads(run_cli, tmp_path):
    from esn_fmu import RunConfig
    from esn_fmu.config import seeds_from_toml

    study = (
        'method = "fb"\nsteps = 40\nseeds = 3\nseed_start = 5\n'
        '[controller]\nk_p = "U(0,0.01)"\n[plant]\nname = "nonlinear2"\n'
    )
    manifest = _run_study(run_cli, tmp_path, study, "", "r")
    assert manifest["config"] == RunConfig.from_toml(tmp_path / "study.toml").to_dict()
    assert manifest["seeds"] == seeds_from_toml(tmp_path / "study.toml") == [5, 6, 7]


def test_a_study_file_nested_too_deeply_is_exit_2(run_cli, tmp_path):
    (tmp_path / "deep.toml").write_text("a = " + "{b = " * 500 + "1" + "}" * 500 + "\n")
    result = run_cli("run --config deep.toml --out r")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert "nests its tables or arrays too deeply" in result.stderr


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
        run_cli("run", *common, *"--reference levels.csv --out a --quiet".split()).returncode == 0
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
    assert run_cli("run --config levels.toml --out c --quiet").returncode == 0
    pd.testing.assert_frame_equal(read_log(tmp_path / "c"), read_log(tmp_path / "a"))

    one = run_cli("run", *common, *swapped[:4], "--out", "d")  # one column for two outputs
    assert one.returncode == 2 and "the reference gives 1 output(s)" in one.stderr, one.stderr
    assert not (tmp_path / "d").exists()


@pytest.mark.slow
def test_relative_paths_are_taken_from_the_file_that_names_them(run_cli, tmp_path):
    """A study file's FMU and reference file relative to the study file; run.json's FMU found
    from any directory (export-controller --from ../proj/r)."""
    import shutil

    project = tmp_path / "proj"
    (project / "studies").mkdir(parents=True)
    shutil.copy(build_fmu("tank", 2), project / "tank.fmu")
    (project / "levels.csv").write_text("y\n" + "1.0\n" * 60)
    (project / "studies" / "tank.toml").write_text(
        'method = "esn+fb"\nsteps = 50\nseeds = 1\n[fmu]\npath = "../tank.fmu"\n'
        '[reference]\nkind = "file"\npath = "../levels.csv"\ncolumn = "y"\n'
    )
    done = run_cli("run --config proj/studies/tank.toml --out proj/r --quiet")
    assert done.returncode == 0, done.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    exported = subprocess.run(
        [sys.executable, *(
                             "-m esn_fmu export-controller --from ../proj/r --seed 0 --out c.fmu"
                         ).split()],
        cwd=elsewhere, capture_output=True, text=True,
    )  # fmt: skip
    assert exported.returncode == 0, exported.stderr
    assert (elsewhere / "c.fmu").is_file()


def test_variable_names_are_each_flag_and_each_comma_separated_name():
    from esn_fmu.cli.options import variable_names
    from esn_fmu.errors import ConfigError

    assert variable_names(["v1,v2", " v3 "]) == ["v1", "v2", "v3"]
    with pytest.raises(ConfigError, match="v1 are named twice"):
        variable_names(["v1", "v1"])
    with pytest.raises(ConfigError, match="an empty variable name"):
        variable_names(["v1,"])


@pytest.mark.parametrize(
    "item, expected",
    [
        ("controller.alpha=0.5", ("controller.alpha", 0.5)),
        ("method=fb", ("method", "fb")),
        ("fmu.inputs=['a', 'b']", ("fmu.inputs", ["a", "b"])),
    ],
)
def test_set_takes_a_dotted_path_and_a_toml_value(item, expected):
    from esn_fmu.cli.options import parse_set

    assert parse_set(item) == expected


def test_set_without_a_path_is_refused_with_an_example():
    from esn_fmu.cli.options import parse_set
    from esn_fmu.errors import ConfigError

    with pytest.raises(ConfigError, match="expected PATH=VALUE, e.g. controller.alpha=0.5"):
        parse_set("=3")


def test_a_param_is_a_name_and_a_value_or_an_array():
    from esn_fmu.cli.options import parse_params

    assert parse_params(["gain=2", "before=1,8,7"]) == {"gain": "2", "before": ("1", "8", "7")}

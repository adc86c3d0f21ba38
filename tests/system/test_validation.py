"""Bad input gets a clear error naming the value and what is allowed, and nothing is written."""

from __future__ import annotations

import math

import pandas as pd
import pytest

from esn_fmu import (
    ArrayReference,
    ConfigError,
    ControllerConfig,
    OutputError,
    PriorConfig,
    RunConfig,
    Step,
    read_log,
    read_manifest,
)
from esn_fmu.hyper import parse_hyper
from esn_fmu.runner import run


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [
        ("alpha", 0.0, "> 0"),
        ("alpha", -1.0, "> 0"),
        ("forgetting_factor", 0.0, "(0, 1]"),
        ("forgetting_factor", 1.5, "(0, 1]"),
        ("reservoir_size", 0, ">= 1"),
        ("tap_size", 0, ">= 1"),
        ("k_p", -1e-3, ">= 0"),
        ("k_d", -1e-5, ">= 0"),
        ("spectral_radius", 0.0, "> 0"),
        ("spectral_radius", -0.8, "> 0"),
        ("leak_rate", 0.0, "(0, 1]"),
        ("noise_std", math.nan, ">= 0"),
    ],
)
def test_a_bad_controller_value_is_refused_with_its_name_value_and_range(field, value, allowed):
    with pytest.raises(ConfigError) as info:
        ControllerConfig(**{field: value})
    message = str(info.value)
    assert field.split("_")[0] in message and repr(value) in message and allowed in message


def test_a_distribution_reaching_outside_the_allowed_range_is_refused():
    with pytest.raises(ConfigError, match="k_p"):
        ControllerConfig(k_p="U(-0.01,0.01)")
    with pytest.raises(ConfigError, match="forgetting_factor"):
        ControllerConfig(forgetting_factor="1-10**U(-4,1)")


def test_an_unparseable_hyperparameter_says_which_forms_are_allowed():
    with pytest.raises(ConfigError, match=r"'10\*\*U\(a,b\)'"):
        parse_hyper("lognormal(0,1)", name="alpha")


def test_steps_must_exceed_the_tap_size():
    with pytest.raises(ConfigError, match=r"steps=5 .*tap_size delta=5"):
        RunConfig(steps=5)


def test_an_unknown_method_lists_the_methods():
    with pytest.raises(ConfigError, match="esn\\+fb, esn, tesn, fb"):
        RunConfig(method="pid")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_reference_sample_is_refused(bad):
    with pytest.raises(ConfigError, match="sample 2"):
        ArrayReference.from_array([1.0, 1.0, bad, 1.0])
    with pytest.raises(ConfigError, match="level"):
        Step(level=bad)


def test_a_bad_prior_is_refused():
    with pytest.raises(ConfigError, match="prior std"):
        PriorConfig(std=-0.1)
    with pytest.raises(ConfigError, match="prior steps"):
        PriorConfig(steps=0)


def test_an_existing_output_directory_is_not_touched_without_overwrite(tmp_path):
    out = tmp_path / "run"
    run(RunConfig(method="fb", steps=20), [0], out)
    before = sorted(p.name for p in out.rglob("*"))
    with pytest.raises(OutputError, match="--overwrite"):
        run(RunConfig(method="fb", steps=20), [0], out)
    assert sorted(p.name for p in out.rglob("*")) == before
    run(RunConfig(method="fb", steps=30), [0], out, overwrite=True)


def test_overwrite_refuses_a_directory_that_is_not_a_run(tmp_path):
    (tmp_path / "precious").mkdir()
    (tmp_path / "precious" / "thesis.tex").write_text("x")
    with pytest.raises(OutputError, match="not an esn-fmu run"):
        run(RunConfig(method="fb", steps=20), [0], tmp_path / "precious", overwrite=True)
    assert (tmp_path / "precious" / "thesis.tex").exists()


@pytest.mark.parametrize("foreign", ["thesis.tex", "notes/", "log/mine.csv"])
def test_overwrite_refuses_a_run_directory_holding_what_esn_fmu_did_not_write(tmp_path, foreign):
    out = tmp_path / "run"
    run(RunConfig(method="fb", steps=20), [0], out)
    target = out / foreign.rstrip("/")
    target.mkdir() if foreign.endswith("/") else target.write_text("mine")
    before = read_log(out)
    with pytest.raises(OutputError, match=f"did not write \\({foreign}\\)"):
        run(RunConfig(method="fb", steps=30), [0], out, overwrite=True)
    assert target.exists()
    pd.testing.assert_frame_equal(read_log(out), before)


def test_overwrite_refuses_a_folder_that_merely_holds_a_run_json(tmp_path):
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "run.json").write_text("{}")
    (tmp_path / "d" / "precious.txt").write_text("x")
    with pytest.raises(OutputError, match="precious.txt"):
        run(RunConfig(method="fb", steps=20), [0], tmp_path / "d", overwrite=True)
    assert (tmp_path / "d" / "precious.txt").read_text() == "x"


def test_overwrite_deletes_the_earlier_runs_own_files_only(tmp_path):
    out = tmp_path / "run"
    run(RunConfig(method="tesn", steps=20), [0, 1], out, chunk_size=1)
    run(RunConfig(method="fb", steps=30), [0], out, overwrite=True)
    assert sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) == [
        *(
            "controller controller/part-00000.parquet log log/part-00000.parquet run.json seeds "
            "seeds/part-00000.parquet"
        ).split(),
    ]
    assert read_log(out)["k"].max() == 29


@pytest.mark.parametrize("level", [1e308, -1e101])
def test_a_reference_too_large_for_its_errors_to_stay_finite_is_refused(tmp_path, level):
    with pytest.raises(ConfigError, match="a reference stays within"):
        run(RunConfig(method="esn+fb", reference=Step(level=level), steps=20), [0], tmp_path / "r")
    assert not (tmp_path / "r").exists()


def test_a_reference_of_dates_is_refused_not_read_as_nanoseconds(tmp_path):
    pd.DataFrame({"t": pd.date_range("2020-01-01", periods=10, freq="s")}).to_parquet(
        tmp_path / "dates.parquet"
    )
    with pytest.raises(ConfigError, match="column 't' holds datetime64.* values, not numbers"):
        ArrayReference.from_file(tmp_path / "dates.parquet")


def test_a_long_reference_is_recorded_only_as_far_as_the_run_uses_it(tmp_path):
    reference = ArrayReference.from_array(1.0 + 0.001 * (pd.RangeIndex(200_000) % 7).to_numpy())
    run(RunConfig(method="fb", reference=reference, steps=300), [0, 1], tmp_path / "r")
    recorded = read_manifest(tmp_path / "r")["config"]["reference"]["samples"]
    assert recorded == list(reference.samples[: 300 + ControllerConfig().tap_size])
    whole = run(
        RunConfig(method="fb", reference=reference.first(305), steps=300), [0, 1], tmp_path / "cut"
    )
    assert whole.n_seeds == 2
    pd.testing.assert_frame_equal(read_log(tmp_path / "r"), read_log(tmp_path / "cut"))


def test_an_identification_longer_than_a_million_steps_is_refused(tmp_path):
    from esn_fmu import FmuPlantConfig

    with pytest.raises(
        ConfigError, match="identify_steps=100000000: must be an integer from 4 to 1,000,000"
    ):
        FmuPlantConfig(path=tmp_path / "plant.fmu", scaling="identify", identify_steps=10**8)


def test_an_unwritable_output_path_is_refused_before_anything_is_written(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    with pytest.raises(OutputError, match="not writable"):
        run(RunConfig(method="fb", steps=20), [0], blocker / "run")


@pytest.mark.parametrize("seeds", [[], [-1], [1, 1], [0.5]])
def test_bad_seed_lists_are_refused(tmp_path, seeds):
    with pytest.raises(ConfigError, match="seeds"):
        run(RunConfig(method="fb", steps=20), seeds, tmp_path / "run")
    assert not (tmp_path / "run").exists()

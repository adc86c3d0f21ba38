"""Any FMU a user brings: FMI 1.0 / 2.0 / 3.0, every variable type, recorded variables, the FMU's
own experiment, and a manifest that identifies the FMU that was run."""

from __future__ import annotations

import hashlib
import json
import math
import zipfile
from dataclasses import replace

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from esn_fmu import ConfigError, RunConfig, Step, read_log, read_manifest, run, simulate
from esn_fmu.fmu import FmuConfigError, FmuPlant, FmuPlantConfig, open_fmu
from plant_models.fmus import build_fmu
from processes import refused

VERSIONS = (1, 2, 3)


def typed(version: int, **options) -> FmuPlantConfig:
    """The typed test plant (a variable of every type); FMI 1.0 has no default step size."""
    options.setdefault("step_size", 1.0 if version == 1 else None)
    return FmuPlantConfig(path=build_fmu("typed_plant", version), **options)


def one_step(config: FmuPlantConfig, u: float = 1.0) -> tuple[float, dict]:
    plant = FmuPlant(config)
    try:
        plant.reset(seeds=np.arange(1))
        y = float(plant.step(np.array([[u]]))[0, 0])
        return y, {k: v[0] for k, v in plant.recorded().items()}
    finally:
        plant.close()


# -- every variable type ---------------------------------------------------------------------------


@pytest.mark.parametrize("version", VERSIONS)
def test_parameters_of_every_type_are_set_from_text_as_the_model_description_types_them(version):
    # y1 = a y0 + gain f(u), applied `repeat` times: a = 0.5, gain = 2, u = 1, repeat 2 -> 2, then 3
    params = {"gain": "2", "repeat": "2", "enabled": "true", "mode": "linear", "label": "tank,one"}
    y, rec = one_step(
        typed(version, parameters=params, record=("count", "label_length", "positive", "label"))
    )
    assert y == pytest.approx(3.0, rel=1e-6)  # Float32 in FMI 3
    assert rec == {"count": 2, "label_length": 8, "positive": True, "label": "tank,one"}


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("spelling", ["saturating", 2, "2"])
def test_an_enumeration_is_set_by_item_name_or_value(version, spelling):
    y, _ = one_step(typed(version, parameters={"mode": spelling}))
    assert y == pytest.approx(math.tanh(1.0), rel=1e-6)  # gain 1, one update of tanh(u)


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("value", [False, "false", "0", 0])
def test_a_boolean_takes_true_false_1_0(version, value):
    y, _ = one_step(typed(version, parameters={"enabled": value}))
    assert y == 0.0


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize(
    "name, value, message",
    [
        ("repeat", "2.5", r"'repeat' \(Int32\): '2.5' is not an integer"),
        ("repeat", 11, r"'repeat' \(Int32\): 11 is outside \[1, 10\]"),
        ("repeat", 2**40, r"outside the type's range"),
        ("gain", -1.0, r"'gain' \(Float64\): -1.0 is outside \[0.0, 100.0\]"),
        ("gain", "fast", r"'gain' \(Float64\): 'fast' is not a number"),
        ("enabled", "maybe", r"'enabled' \(Boolean\): 'maybe' is not a Boolean"),
        (
            "mode",
            "cubic",
            r"'mode' \(Enumeration\): 'cubic' is not one of its items: linear \(1\), saturating "
            r"\(2\)",
        ),
        ("mode", 3, r"is not one of its items"),
        ("label", 3, r"'label' \(String\): 3 is not a string"),
    ],
)
def test_a_value_that_does_not_fit_its_variable_is_refused_naming_it(version, name, value, message):
    expected = message.replace("Int32", "Int32|Integer").replace("Float64", "Float64|Real")
    with pytest.raises(FmuConfigError, match=expected):
        FmuPlant(typed(version, parameters={name: value}))


def test_float32_inputs_and_outputs_are_float64_for_the_controller():
    archive = open_fmu(build_fmu("typed_plant", 3))
    assert archive.variables["u"].type == "Float32" and archive.variables["y"].type == "Float32"
    archive.close()
    config = RunConfig(method="esn+fb", steps=1000, reference=Step(level=1.0))
    single = simulate(replace(config, plant=typed(3, parameters={"mode": "saturating"})), [0, 1])
    double = simulate(
        replace(config, plant=typed(2, parameters={"mode": "saturating"})), [0, 1]
    )  # the same plant in Real
    assert single.signals["y"].dtype == np.float64
    assert (
        np.abs(single.error[:, -100:]).mean() < 0.03
    )  # ESN+FB controls it through the Float32 boundary
    # the same loop, rounded to float32 at the plant's boundary: close to the float64 plant's, not
    # equal
    assert 0 < np.abs(single.signals["y"] - double.signals["y"]).max() < 1e-5


@pytest.mark.slow
@pytest.mark.parametrize(
    "model, flags, says",
    [
        ("typed_plant", "--param repeat=11", ("'repeat'", "outside [1, 10]")),
        ("overflow_tank", "--record overflw", ("no variable 'overflw'", "close matches: overflow")),
    ],
    ids=["a typed parameter out of its range", "an unknown recorded variable"],
)
def test_a_bad_fmu_option_on_the_command_line_is_exit_2_and_nothing_written(
    run_cli, tmp_path, model, flags, says
):
    result = run_cli(f"run --fmu {build_fmu(model, 2)} {flags} --steps 10 --seeds 1 --out x")
    refused(result, *says)  # an unknown name gets its close matches
    assert not (tmp_path / "x").exists()


# -- recorded variables ----------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("version", VERSIONS)
def test_recorded_variables_are_typed_parquet_columns_listed_in_the_manifest(tmp_path, version):
    out = tmp_path / "run"
    record = ("count", "positive", "label", "mode", "gain")
    run(RunConfig(method="fb", steps=30, plant=typed(version, record=record)), [0, 1], out)
    log = read_log(out)
    assert list(log.columns[-len(record) :]) == list(record)
    assert log["count"].dtype == np.int32 and log["positive"].dtype == bool
    assert pd.api.types.is_string_dtype(log["label"])
    assert log["gain"].dtype == np.float64
    # row k holds the values at t_k, like y_k: the count of updates done before step k
    assert (log["count"].to_numpy() == np.tile(np.arange(30), 2)).all()
    assert set(log["label"]) == {"plant"}
    manifest = read_manifest(out)
    assert [c["name"] for c in manifest["record"]] == list(record)
    assert [c["type"] for c in manifest["record"]] == [
        *"int32 bool string int64 double".split(),
    ]
    assert manifest["config"]["plant"]["fmu"]["record"] == list(record)
    schema = pq.read_schema(next((out / "log").glob("part-*.parquet")))
    assert (
        str(schema.field("count").type) == "int32" and str(schema.field("label").type) == "string"
    )


@pytest.mark.slow
def test_fmi3_array_elements_are_recorded_by_name(tmp_path):
    out = tmp_path / "run"
    run(
        RunConfig(
            method="fb",
            steps=10,
            plant=FmuPlantConfig(
                path=build_fmu("nonlinear_plant", 3), record=("before[0]", "before[4]", "after[1]")
            ),
        ),
        [0],
        out,
    )
    log = read_log(out)
    assert (
        (log["before[0]"] == 2.0).all()
        and (log["before[4]"] == 8.0).all()
        and (log["after[1]"] == 8.0).all()
    )


@pytest.mark.slow
def test_recorded_variables_through_the_command_line(run_cli, tmp_path):
    fmu = build_fmu("overflow_tank", 2)
    result = run_cli(
        f"run --fmu {fmu} --interface me --record overflowing overflow --reference step "
        "--steps 100 --seeds 2 --out r"
    )
    assert result.returncode == 0, result.stderr
    log = read_log(tmp_path / "r", columns=["overflowing", "overflow"])
    assert log["overflowing"].max() == 1.0 and log["overflow"].max() > 0.0


# -- the FMU's own experiment ----------------------------------------------------------------------


@pytest.mark.slow
def test_without_step_size_the_fmus_default_experiment_is_used(tmp_path):
    out = tmp_path / "run"
    run(RunConfig(method="fb", steps=20, plant=FmuPlantConfig(path=build_fmu("tank", 2))), [0], out)
    manifest = read_manifest(out)
    assert manifest["step_size"] == 0.1 and manifest["config"]["plant"]["fmu"]["step_size"] == 0.1
    log = read_log(out)
    np.testing.assert_array_equal(log["t"], log["k"] * 0.1)


@pytest.mark.slow
def test_an_fmu_with_no_default_step_size_needs_step_size(run_cli, tmp_path):
    result = run_cli(
        f"run --fmu {build_fmu('tank', 1, interface='cs')} --steps 10 --seeds 1 "
        f"--out {tmp_path / 'r'}"
    )
    assert result.returncode == 2
    assert (
        "no usable DefaultExperiment step size" in result.stderr and "--step-size" in result.stderr
    )
    assert not (tmp_path / "r").exists()


# -- provenance ------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("version, interface", [(1, "me"), (2, "cs"), (3, "me")])
def test_the_manifest_identifies_the_fmu_that_was_run_and_never_names_a_built_in_plant(
    tmp_path, version, interface
):
    path = build_fmu("tank", version, interface=interface if version == 1 else None)
    out = tmp_path / "run"
    run(
        RunConfig(
            method="fb",
            steps=10,
            plant=FmuPlantConfig(path=path, interface=interface, step_size=0.1),
        ),
        [0],
        out,
    )
    manifest = read_manifest(out)
    prov = manifest["fmu_provenance"]
    assert prov["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert prov["file"] == path.name and prov["fmi_version"] == f"{version}.0"
    assert prov["model_name"] == "tank" and prov["generation_tool"] == "esn-fmu"
    assert prov["interface"] == {"cs": "co-simulation", "me": "model exchange"}[interface]
    assert prov["token"] == open_fmu(path).token
    assert manifest["config"]["plant"]["fmu"]["path"] == str(path)
    assert "nonlinear" not in json.dumps(manifest)
    metadata = pq.read_schema(next((out / "log").glob("part-*.parquet"))).metadata
    assert json.loads(metadata[b"esn_fmu.fmu"])["sha256"] == prov["sha256"]
    assert json.loads(metadata[b"esn_fmu.config"])["plant"]["fmu"]["path"] == str(path)
    assert RunConfig.from_dict(manifest["config"]).plant == FmuPlantConfig.from_dict(
        manifest["config"]["plant"]["fmu"]
    )


@pytest.mark.slow
def test_resume_refuses_a_different_fmu_file_under_the_same_name(tmp_path):
    fmu_file = tmp_path / "plant.fmu"
    fmu_file.write_bytes(build_fmu("tank", 2).read_bytes())
    config = RunConfig(method="fb", steps=10)
    run(replace(config, plant=FmuPlantConfig(path=fmu_file)), [0], tmp_path / "run")
    with zipfile.ZipFile(fmu_file, "a") as zf:  # a rebuilt FMU: same name, other bytes
        zf.writestr("documentation/notes.txt", "rebuilt")
    with pytest.raises(
        ConfigError, match=r"--resume: the FMU plant.fmu is not the file this run used \(sha256"
    ):
        run(
            replace(config, plant=FmuPlantConfig(path=fmu_file)), [0], tmp_path / "run", resume=True
        )


def test_inspect_prints_the_sha256_and_the_model_exchange_sizes(run_cli):
    path = build_fmu("overflow_tank", 3)
    result = run_cli(f"inspect {path}")
    assert result.returncode == 0
    assert f"sha256: {hashlib.sha256(path.read_bytes()).hexdigest()}" in result.stdout
    assert "1 continuous states, 1 event indicators" in result.stdout


def test_an_empty_binaries_folder_is_not_listed_as_a_binary(tmp_path):
    src, dst = build_fmu("tank", 2), tmp_path / "empty.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename.startswith("binaries/"):
                continue
            zout.writestr(info, zin.read(info))
        zout.writestr("binaries/linux64/", b"")  # an empty folder
        zout.writestr("binaries/win64/tank.dll", b"MZ")
    with pytest.raises(FmuConfigError, match=r"it has binaries for \['win64'\]"):
        open_fmu(dst)


@pytest.mark.slow
def test_a_toml_fmu_table_takes_records_and_typed_parameters(run_cli, tmp_path):
    (tmp_path / "study.toml").write_text(
        'method = "fb"\nsteps = 20\nseeds = 2\n'
        f'[fmu]\npath = "{build_fmu("typed_plant", 3)}"\nrecord = ["count", "label"]\n'
        '[fmu.parameters]\nmode = "saturating"\nenabled = true\nlabel = "from toml"\n'
    )
    result = run_cli("run --config study.toml --out r --quiet")
    assert result.returncode == 0, result.stderr
    log = read_log(tmp_path / "r")
    assert set(log["label"]) == {"from toml"} and log["count"].max() == 19
    fmu = read_manifest(tmp_path / "r")["config"]["plant"]["fmu"]
    assert fmu["parameters"] == {"mode": "saturating", "enabled": True, "label": "from toml"}


def test_an_unknown_key_in_the_toml_fmu_table_is_named(run_cli, tmp_path):
    (tmp_path / "study.toml").write_text(
        f'steps = 20\n[fmu]\npath = "{build_fmu("tank", 2)}"\nrecrd = ["h"]\n'
    )
    result = run_cli("run --config study.toml --out r")
    assert result.returncode == 2 and "unknown FMU setting(s) ['recrd']" in result.stderr

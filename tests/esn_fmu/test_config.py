"""Configs serialise from their fields: a new field reaches run.json, TOML study files and the
command line without a hand-written list to update."""

from __future__ import annotations

import json
from dataclasses import dataclass

import pytest

import esn_fmu.config
from esn_fmu import ControllerConfig, FmuPlantConfig, RunConfig, read_manifest, run
from esn_fmu.cli import main
from esn_fmu.config import study_config


@dataclass(frozen=True, slots=True, kw_only=True)
class DummyController(ControllerConfig):
    """The controller config with one field more, as a maintainer would add one."""

    dummy_gain: float = 0.25


@pytest.fixture
def dummy_field(monkeypatch):
    monkeypatch.setattr(esn_fmu.config, "ControllerConfig", DummyController)
    return DummyController


def test_a_new_field_reaches_run_json_from_the_python_api(tmp_path, dummy_field):
    config = RunConfig(method="fb", steps=20, controller=DummyController(dummy_gain=0.1))
    run(config, range(2), tmp_path / "r")
    manifest = read_manifest(tmp_path / "r")
    assert manifest["config"]["controller"]["dummy_gain"] == 0.1
    assert RunConfig.from_dict(manifest["config"]) == config  # and reads back
    run(config, range(2), tmp_path / "r", resume=True)  # the same config resumes


def test_a_new_field_is_overridden_from_the_command_line_with_set(tmp_path, dummy_field):
    out = tmp_path / "r"
    code = main(
        [
            *(
                "run --method fb --steps 20 --seeds 2 --quiet --set controller.dummy_gain=0.5 --out"
            ).split(),
            str(out),
        ]
    )
    assert code == 0
    assert read_manifest(out)["config"]["controller"]["dummy_gain"] == 0.5


def test_a_new_field_is_read_from_a_toml_study_file_and_the_command_line_overrides_it(
    tmp_path, dummy_field
):
    study = tmp_path / "study.toml"
    study.write_text('method = "fb"\nsteps = 20\nseeds = 2\n[controller]\ndummy_gain = 0.75\n')
    assert main(["run", "--config", str(study), "--quiet", "--out", str(tmp_path / "a")]) == 0
    assert read_manifest(tmp_path / "a")["config"]["controller"]["dummy_gain"] == 0.75
    assert (
        main(
            [
                "run",
                "--config",
                str(study),
                *"--quiet --set controller.dummy_gain=2 --out".split(),
                str(tmp_path / "b"),
            ]
        )
        == 0
    )
    assert read_manifest(tmp_path / "b")["config"]["controller"]["dummy_gain"] == 2


def test_a_new_field_of_the_wrong_kind_is_named_by_its_key_path(tmp_path, dummy_field, capsys):
    assert main(["run", "--set", 'controller.dummy_gain="high"', "--out", str(tmp_path / "r")]) == 2
    assert "controller.dummy_gain: expected a number, got 'high'" in capsys.readouterr().err


@pytest.mark.parametrize(
    "config",
    [
        RunConfig(),
        RunConfig(method="tesn+fb", controller=ControllerConfig(alpha="10**U(-1,1)", k_p=2e-3)),
        RunConfig(
            plant=FmuPlantConfig(
                path="plant.fmu",
                parameters={"k": 2, "v": [1, 2]},
                record=("a", "b"),
                step_size=0.1,
                interface="me",
                max_step=0.01,
            )
        ),
    ],
    ids=["default", "tesn+fb", "fmu"],
)
def test_every_config_reads_back_from_its_dict_and_json(config):
    data = json.loads(json.dumps(config.to_dict()))
    assert RunConfig.from_dict(data) == config


def test_a_study_file_has_one_plant():
    with pytest.raises(esn_fmu.ConfigError, match="plant and fmu exclude each other"):
        study_config({"plant": {"name": "nonlinear2"}, "fmu": {"path": "x.fmu"}})


def test_a_study_file_reads_the_same_through_the_api_and_the_command_line(tmp_path):
    """RunConfig.from_toml refused a study file's [storage_options] (where a run is written, not
    what it runs) that esn-fmu run --config takes; both split the file the same way now."""
    import argparse

    from esn_fmu.cli import build_run_config, make_parser

    study = tmp_path / "study.toml"
    study.write_text(
        'method = "fb"\nsteps = 120\nseeds = 3\nseed_start = 4\n[controller]\nk_p = 0.3\n'
        "[storage_options]\nanon = true\n"
    )
    args = make_parser().parse_args(["run", "--config", str(study), "--out", "x"])
    assert isinstance(args, argparse.Namespace)
    config, seeds = build_run_config(args)
    assert RunConfig.from_toml(study) == config
    assert seeds == [4, 5, 6]


def test_a_gain_matrix_reads_from_toml_lists_and_back_from_json():
    config = study_config(
        {"plant": {"name": "mixing_tank"}, "controller": {"gain_p": [[1, 1], [1, -1]]}}
    )
    assert config.controller.gain_p == ((1.0, 1.0), (1.0, -1.0))
    assert config.controller.gain_d is None
    assert "gain_d" not in config.controller.to_dict()  # left out of run.json when not given
    assert RunConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert "gain_p" not in ControllerConfig().to_dict()  # the paper's SISO run.json unchanged


@pytest.mark.parametrize(
    "options, message",
    [
        ({"gain_p": [[1, 1], [1]]}, "gain_p=.*a matrix of finite numbers"),
        ({"gain_p": [[1, float("nan")]]}, "gain_p=.*a matrix of finite numbers"),
        ({"gain_p": [[True, 1]]}, "gain_p=.*a matrix of finite numbers"),
        ({"gain_p": []}, "gain_p=.*a matrix of finite numbers"),
        ({"gain_p": "1,1;1,-1"}, "gain_p=.*a matrix of finite numbers"),
        ({"gain_d": [[1, 1]]}, "gain_d=.*given with gain_p"),
        ({"gain_p": [[0, 1], [1, 0]], "pairing": (1, 0)}, "pairing=.*left out when gain_p"),
        ({"gain_p": [[1, 1]], "gain_d": [[1], [1]]}, "gain_d=.*gain_p's shape, 1 x 2"),
    ],
)
def test_a_bad_gain_matrix_is_refused_naming_it(options, message):
    with pytest.raises(esn_fmu.ConfigError, match=message):
        ControllerConfig(**options)

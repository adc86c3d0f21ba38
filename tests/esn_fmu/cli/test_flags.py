"""The command line's flags (esn_fmu.cli.flags): each declared by its config field, its help stating
the field's default; a flag that takes one value refuses a second, a repeatable one repeats."""

from __future__ import annotations


import pytest

from plant_models.fmus import build_fmu


@pytest.mark.slow
@pytest.mark.parametrize(
    "twice",
    [
        [*"--scaling declared --scaling none".split()],
        [*"--steps 10 --steps 20".split()],
        [*"--step-level 298 --step-level 296".split()],
        [*"--out a --out b".split()],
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
        "run --method fb --steps 10 --seeds 1 --out r --quiet --set controller.k_p=0.1 --set "
        "controller.k_d=0.0"
    )
    assert result.returncode == 0, result.stderr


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


def test_the_flags_defaults_and_names_are_read_from_the_configs():
    from esn_fmu.cli.flags import default_of, flag_of, option_of

    assert default_of("fmu.inputs") == ("u",) and default_of("fmu.scaling") == "visited"
    assert default_of("controller.k_p") == 1e-3  # the paper's K_P (section 3)
    assert flag_of("controller.k_p") == "--kp" and flag_of("fmu.inputs") == "--input"
    assert option_of("chunk_size") == 250

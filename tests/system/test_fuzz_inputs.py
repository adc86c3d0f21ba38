"""Property tests: any invalid configuration or command line gives a clear error (exit 2), never
a traceback."""

from __future__ import annotations

import copy
import json
import math
import shutil

import pandas as pd
import pytest

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from esn_fmu import ConfigError, ControllerConfig, PriorConfig, RunConfig
from esn_fmu.cli import main

ANY_VALUE = st.one_of(
    st.integers(-10, 10**6),
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.none(),
    st.text(max_size=12),
    st.sampled_from([*"U(0,1) 10**U(-1,1) 1-10**U(-4,-2) U(1,0) 10**U(a,b)".split()]),
)
FIELDS = [
    *(
        "reservoir_size leak_rate spectral_radius input_scaling tap_size washout_steps "
        "readout_init_scale alpha forgetting_factor k_p k_d noise_std"
    ).split(),
]


@settings(max_examples=300, deadline=None)
@given(st.dictionaries(st.sampled_from(FIELDS), ANY_VALUE, max_size=4))
def test_a_controller_config_is_either_valid_or_refused_with_a_config_error(kwargs):
    try:
        cfg = ControllerConfig(**kwargs)
    except ConfigError as exc:
        assert "=" in str(exc)  # names the value
        return
    for name in ("leak_rate", "spectral_radius", "noise_std"):
        assert math.isfinite(getattr(cfg, name))
    assert cfg.reservoir_size >= 1 and cfg.tap_size >= 1


@settings(max_examples=100, deadline=None)
@given(mean=ANY_VALUE, std=ANY_VALUE, steps=ANY_VALUE, run_steps=ANY_VALUE)
def test_prior_and_run_configs_are_either_valid_or_refused_with_a_config_error(
    mean, std, steps, run_steps
):
    try:
        prior = PriorConfig(mean=mean, std=std, steps=steps)
    except ConfigError as exc:
        assert "=" in str(exc)  # names the value
    else:  # what was accepted is what the paper's prior needs
        assert math.isfinite(prior.mean) and math.isfinite(prior.std) and prior.std >= 0
        assert isinstance(prior.steps, int) and prior.steps >= 1
    try:
        run = RunConfig(steps=run_steps)
    except ConfigError as exc:
        assert "steps=" in str(exc)
    else:
        assert isinstance(run.steps, int) and run.steps > run.controller.tap_size


def _number(low: float, high: float):
    return st.one_of(st.floats(low, high), st.sampled_from([math.nan, math.inf, -math.inf])).map(
        str
    )


def assert_ran_or_refused(code, err: str, out, what) -> None:
    """The promise: a finished run (exit 0, a manifest), or exit 2 with a message and nothing
    written."""
    assert "Traceback" not in err
    assert code in (0, 2), (what, err)
    if code == 2:
        assert "error:" in err, (what, err)
        assert not out.exists(), what
    else:
        assert (out / "run.json").is_file(), (what, err)


FLAG_VALUES = {
    "--method": st.sampled_from([*"esn+fb esn tesn fb pid".split(), "", "ESN+FB"]),
    "--plant": st.sampled_from([*"nonlinear1 nonlinear2 switching tank".split(), ""]),
    "--switch-step": st.one_of(st.integers(-5, 50).map(str), st.text(max_size=4)),
    "--reference": st.sampled_from([*"step tracking missing.csv sine".split(), ""]),
    "--step-level": st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).map(str), st.text(max_size=4)
    ),
    "--steps": st.one_of(st.integers(-5, 40).map(str), st.text(max_size=4)),
    "--seeds": st.one_of(st.integers(-2, 2).map(str), st.text(max_size=3)),
    "--seed-start": st.integers(-3, 5).map(str),
    "--alpha": st.one_of(
        st.floats(allow_nan=True, allow_infinity=True).map(str),
        st.sampled_from([*"10**U(-1,1) U(0,1) U(-1,1) x".split()]),
    ),
    "--forgetting-factor": st.one_of(
        st.floats(-1, 2).map(str), st.sampled_from(["1-10**U(-4,-2)", "nan"])
    ),
    "--kp": st.one_of(st.floats(-1, 1).map(str), st.sampled_from(["U(0,0.01)", "U(0.01,0)"])),
    "--kd": st.floats(allow_nan=True).map(str),
    "--reservoir-size": st.integers(-2, 8).map(str),
    "--tap-size": st.integers(-1, 6).map(str),
    "--spectral-radius": _number(-1, 2),
    "--leak-rate": _number(-1, 2),
    "--noise-std": _number(-1, 1),
    "--prior-mean": st.floats(allow_nan=True, allow_infinity=True).map(str),
    "--prior-std": st.floats(-1, 1).map(str),
    "--prior-steps": st.integers(-1, 5).map(str),
    "--chunk-size": st.integers(-1, 3).map(str),
    "--param": st.text(max_size=6),
    "--step-size": st.floats(allow_nan=True).map(str),
    "--workers": st.integers(-1, 2).map(str),
    "--executor": st.sampled_from([*"auto inprocess processes threads".split()]),
    "--resume": st.just("--quiet"),
}


@pytest.mark.slow
@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    flags=st.dictionaries(st.sampled_from(sorted(FLAG_VALUES)), st.just(None), max_size=5),
    data=st.data(),
)
def test_any_command_line_either_runs_or_exits_2_with_a_message_and_writes_nothing(
    flags, data, tmp_path, capsys
):
    import uuid

    out = tmp_path / f"fuzz-{uuid.uuid4().hex}"  # the fixture's folder is shared by every example
    argv = ["run", "--out", str(out), *"--quiet --steps 12 --seeds 1".split()]
    for flag in flags:
        argv += [flag, data.draw(FLAG_VALUES[flag], label=flag)]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code
    assert_ran_or_refused(code, capsys.readouterr().err, out, argv)


# -- TOML study files: kinds, tables and sizes --------------------------------------------------


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return (
            "nan"
            if math.isnan(value)
            else ("inf" if value > 0 else "-inf")
            if math.isinf(value)
            else repr(value)
        )
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    return str(value)


def to_toml(doc: dict) -> str:
    """A minimal TOML writer: scalars first, then one [table] (and [table.sub]) per dict."""
    lines, tables = [], []
    for key, value in doc.items():
        (tables if isinstance(value, dict) else lines).append((key, value))
    out = [f"{k} = {_toml_value(v)}" for k, v in lines]
    for name, table in tables:
        out.append(f"[{name}]")
        subs = []
        for k, v in table.items():
            if isinstance(v, dict):
                subs.append((k, v))
            else:
                out.append(f"{k} = {_toml_value(v)}")
        for k, v in subs:
            out.append(f"[{name}.{k}]")
            out += [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items() if not isinstance(vv, dict)]
    return "\n".join(out) + "\n"


SCALARS = st.one_of(
    st.integers(-3, 30),
    st.sampled_from([10**12, 10**20, 2**63 + 5]),
    st.floats(-2, 2),
    st.booleans(),
    st.sampled_from([*"nonlinear1 step x U(0,1) 10**U(-1,400)".split()]),
)
TOML_VALUES = {
    "method": st.sampled_from([*"esn+fb fb tesn pid".split(), 3]),
    "steps": st.sampled_from([12, 20, -1, 10**12, 10**20, "x", 1.5]),
    "seeds": st.sampled_from([1, 2, [0, 1], [1.5, 2], [], 10**14, -1, "3"]),
    "seed_start": st.sampled_from([0, 4, -1, 10**25, "x"]),
    "plant": st.one_of(
        SCALARS,
        st.fixed_dictionaries(
            {},
            optional={
                "name": st.sampled_from(["nonlinear1", "switching", "tank", 5]),
                "switch_step": st.sampled_from([5, 10**9, "x", -1]),
            },
        ),
    ),
    "reference": st.one_of(
        SCALARS,
        st.fixed_dictionaries(
            {},
            optional={
                "kind": st.sampled_from(["step", "multisine", "x"]),
                "level": st.sampled_from([1.0, "x", math.nan]),
            },
        ),
    ),
    "controller": st.one_of(
        SCALARS,
        st.fixed_dictionaries(
            {},
            optional={
                "reservoir_size": st.sampled_from([5, 10**6, "x", 0]),
                "alpha": st.sampled_from([1.0, "10**U(-1,1)", "10**U(-1,400)", True]),
                "prior": st.one_of(
                    SCALARS,
                    st.fixed_dictionaries(
                        {},
                        optional={
                            "mean": st.sampled_from([0.2, "x"]),
                            "steps": st.sampled_from([10, 10**11, -3]),
                        },
                    ),
                ),
            },
        ),
    ),
    "unknown": SCALARS,
}


@pytest.mark.slow
@settings(
    max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    doc=st.dictionaries(st.sampled_from(sorted(TOML_VALUES)), st.just(None), max_size=5),
    data=st.data(),
)
def test_any_toml_study_file_either_runs_or_exits_2_with_a_message_and_writes_nothing(
    doc, data, tmp_path, capsys
):
    import uuid

    document = {key: data.draw(TOML_VALUES[key], label=key) for key in doc}
    if isinstance(document.get("controller"), dict):
        document["controller"].setdefault("reservoir_size", 5)  # valid studies stay small and fast
    document.setdefault("steps", 12)
    document.setdefault("seeds", 1)
    config = tmp_path / f"{uuid.uuid4().hex}.toml"
    config.write_text(to_toml(document))
    out = tmp_path / f"fuzz-{uuid.uuid4().hex}"
    code = main(["run", "--config", str(config), "--out", str(out), "--quiet"])
    assert_ran_or_refused(code, capsys.readouterr().err, out, document)


# -- manifests edited at random: the same rows, or a DataError naming run.json; nothing else
# ---------------------


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    from esn_fmu import run

    out = tmp_path_factory.mktemp("fuzz-manifest") / "run"
    run(RunConfig(method="tesn", steps=30), range(4), out, chunk_size=2)
    return out


def _paths(node, prefix=()):
    """Every path into a JSON document (keys of tables, indices of arrays)."""
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for i, value in enumerate(node[:6]):
            yield from _paths(value, (*prefix, i))


def _edit(document, path, how, value):
    if not path:
        return value if how == "replace" else document
    parent = document
    for step in path[:-1]:
        parent = parent[step]
    last = path[-1]
    if how == "delete":
        del parent[last]
    elif how == "replace":
        parent[last] = value
    elif how == "copy" and isinstance(parent, dict):
        parent[str(value)[:8]] = copy.deepcopy(parent[last])
    return document


JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-3, 10**6)
    | st.floats(allow_nan=False)
    | st.text(max_size=8),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3)
    ),
    max_leaves=6,
)


@pytest.mark.slow
@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data())
def test_a_manifest_edited_anywhere_reads_the_same_rows_or_is_a_data_error(
    small_run, tmp_path_factory, data
):
    from esn_fmu import read_log, read_seeds
    from esn_fmu.errors import DataError

    original = json.loads((small_run / "run.json").read_text())
    paths = list(_paths(original))
    edits = data.draw(
        st.lists(
            st.tuples(
                st.sampled_from(paths), st.sampled_from(["replace", "delete", "copy"]), JSON_VALUES
            ),
            min_size=1,
            max_size=3,
        )
    )
    manifest = copy.deepcopy(original)
    for path, how, value in edits:
        try:
            manifest = _edit(manifest, path, how, value)
        except (KeyError, IndexError, TypeError):
            continue  # the path went away with an earlier edit
    out = tmp_path_factory.mktemp("edited") / "run"
    shutil.copytree(small_run, out)
    (out / "run.json").write_text(json.dumps(manifest))
    for reader in (read_log, read_seeds):
        try:
            frame = reader(out)
        except DataError as exc:
            assert "run.json" in str(exc) or "part" in str(exc)
            continue
        pd.testing.assert_frame_equal(frame, reader(small_run))

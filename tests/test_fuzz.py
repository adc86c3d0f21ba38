"""Property tests: any invalid configuration or command line gives a clear error (exit 2), never a traceback."""

from __future__ import annotations

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from esn_fmu import ConfigError, ControllerConfig, PriorConfig, RunConfig
from esn_fmu.cli import main

ANY_VALUE = st.one_of(
    st.integers(-10, 10**6), st.floats(allow_nan=True, allow_infinity=True), st.booleans(), st.none(),
    st.text(max_size=12), st.sampled_from(["U(0,1)", "10**U(-1,1)", "1-10**U(-4,-2)", "U(1,0)", "10**U(a,b)"]),
)
FIELDS = ["reservoir_size", "leak_rate", "spectral_radius", "input_scaling", "tap_size", "washout_steps",
          "readout_init_scale", "alpha", "forgetting_factor", "k_p", "k_d", "noise_std"]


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
def test_prior_and_run_configs_are_either_valid_or_refused_with_a_config_error(mean, std, steps, run_steps):
    try:
        PriorConfig(mean=mean, std=std, steps=steps)
    except ConfigError:
        pass
    try:
        RunConfig(steps=run_steps)
    except ConfigError:
        pass


def _number(low: float, high: float):
    return st.one_of(st.floats(low, high), st.sampled_from([math.nan, math.inf, -math.inf])).map(str)


FLAG_VALUES = {
    "--method": st.sampled_from(["esn+fb", "esn", "tesn", "fb", "pid", "", "ESN+FB"]),
    "--plant": st.sampled_from(["nonlinear1", "nonlinear2", "switching", "tank", ""]),
    "--switch-step": st.one_of(st.integers(-5, 50).map(str), st.text(max_size=4)),
    "--reference": st.sampled_from(["step", "tracking", "missing.csv", "sine", ""]),
    "--step-level": st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(str), st.text(max_size=4)),
    "--steps": st.one_of(st.integers(-5, 40).map(str), st.text(max_size=4)),
    "--seeds": st.one_of(st.integers(-2, 2).map(str), st.text(max_size=3)),
    "--seed-start": st.integers(-3, 5).map(str),
    "--alpha": st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(str),
                         st.sampled_from(["10**U(-1,1)", "U(0,1)", "U(-1,1)", "x"])),
    "--forgetting-factor": st.one_of(st.floats(-1, 2).map(str), st.sampled_from(["1-10**U(-4,-2)", "nan"])),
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
    "--executor": st.sampled_from(["auto", "inprocess", "processes", "threads"]),
    "--resume": st.just("--quiet"),
}


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flags=st.dictionaries(st.sampled_from(sorted(FLAG_VALUES)), st.just(None), max_size=5), data=st.data())
def test_any_command_line_either_runs_or_exits_2_with_a_message_and_writes_nothing(flags, data, tmp_path, capsys):
    import uuid

    out = tmp_path / f"fuzz-{uuid.uuid4().hex}"  # the fixture's folder is shared by every example
    argv = ["run", "--out", str(out), "--quiet", "--steps", "12", "--seeds", "1"]
    for flag in flags:
        argv += [flag, data.draw(FLAG_VALUES[flag], label=flag)]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert code in (0, 2), (argv, err)
    if code == 2:
        assert "error:" in err, (argv, err)
        assert not out.exists(), argv
    else:
        assert (out / "run.json").is_file(), (argv, err)

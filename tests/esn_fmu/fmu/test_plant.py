"""FMU plants: the paper's plants as FMI 1.0 / 2.0 / 3.0 FMUs behave like the built-in ones, and
bad FMUs are refused."""

from __future__ import annotations

import logging
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from esn_fmu import ConfigError, FMUError, RunConfig, Step, check_plant, simulate
from esn_fmu.fmu import FmuConfigError, FmuPlant, FmuPlantConfig
from esn_fmu.signals import SISO
from esn_fmu.logs import read_log, read_manifest
from esn_fmu.runner import run
from plant_models import builtin_plant_spec
from plant_models.fmus import MODELS, build_fmu
from fmu_files import failing

VERSIONS = (1, 2, 3)
METHODS = ("esn+fb", "esn", "tesn", "fb")


@pytest.fixture(scope="session")
def fmus() -> dict[tuple[str, int] | tuple[str, int, str], Path]:
    """Every model for every version: ``(name, v)``; FMI 1.0 is one interface per file, ``(name,
    1)`` the co-simulation one and ``(name, 1, "me")`` the model-exchange one."""
    out: dict = {
        (name, v): build_fmu(name, v, interface="cs" if v == 1 else None)
        for name in MODELS
        for v in VERSIONS
    }
    out.update(
        {
            (name, 1, "me"): build_fmu(name, 1, interface="me")
            for name, m in MODELS.items()
            if m.model_exchange
        }
    )
    return out


def fmu_config(fmus, name: str, version: int, interface: str = "cs", **options) -> FmuPlantConfig:
    """The config of model ``name`` as an FMI ``version`` FMU for ``interface``.

    FMI 1.0 has no default step size, so its step size is the model's (what FMI 2 and 3 default to).
    """
    path = fmus[name, 1, "me"] if version == 1 and interface == "me" else fmus[name, version]
    if version == 1:
        options.setdefault("step_size", MODELS[name].step_size)
    return FmuPlantConfig(path=path, interface=interface, **options)


def rewrite(src: Path, dst: Path, *, xml=None, drop=lambda name: False) -> Path:
    """A copy of the FMU ``src`` with its model description edited and some entries dropped."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if drop(info.filename):
                continue
            data = zin.read(info)
            if info.filename == "modelDescription.xml" and xml is not None:
                data = xml(data.decode()).encode()
            zout.writestr(info, data)
    return dst


@pytest.mark.parametrize(
    "key",
    [(n, v) for n in MODELS for v in VERSIONS]
    + [(n, 1, "me") for n, m in MODELS.items() if m.model_exchange],
)
def test_every_built_fmu_validates(fmus, key):
    assert validate_fmu(str(fmus[key])) == []


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("method", METHODS)
def test_the_paper_plant_as_an_fmu_gives_the_built_in_trajectories(fmus, method, version):
    cfg = RunConfig(method=method, steps=2000)
    builtin = simulate(cfg, range(3))
    fmu = simulate(replace(cfg, plant=fmu_config(fmus, "nonlinear_plant", version)), range(3))
    for name in SISO.logged:
        np.testing.assert_allclose(
            fmu.signals[name], builtin.signals[name], rtol=0, atol=1e-9, err_msg=name
        )


@pytest.mark.parametrize("version", VERSIONS)
def test_the_switching_plant_is_the_fmu_with_a_switch_step(fmus, version):
    cfg = RunConfig(
        method="esn+fb", steps=1200, plant=builtin_plant_spec("switching", switch_step=600)
    )
    builtin = simulate(cfg, range(2))
    fmu = simulate(
        replace(
            cfg, plant=fmu_config(fmus, "nonlinear_plant", version, parameters={"switch_step": 600})
        ),
        range(2),
    )
    np.testing.assert_allclose(fmu.signals["y"], builtin.signals["y"], rtol=0, atol=1e-9)


def test_fmi3_array_parameters_are_set_whole_or_by_element(fmus):
    nonlinear_2 = (1.0, 8.0, 7.0, 9.0, 3.0)
    cfg = RunConfig(method="fb", steps=300, plant=builtin_plant_spec("nonlinear2"))
    builtin = simulate(cfg, [0])
    whole = simulate(
        replace(
            cfg,
            plant=FmuPlantConfig(
                path=fmus["nonlinear_plant", 3], parameters={"before": nonlinear_2}
            ),
        ),
        [0],
    )
    np.testing.assert_allclose(whole.signals["y"], builtin.signals["y"], atol=1e-9)
    by_element = {f"before[{i}]": v for i, v in enumerate(nonlinear_2)}
    for version in VERSIONS:  # FMI 1 and 2 name the elements before[0] ... (structured naming)
        one = simulate(
            replace(cfg, plant=fmu_config(fmus, "nonlinear_plant", version, parameters=by_element)),
            [0],
        )
        np.testing.assert_allclose(one.signals["y"], builtin.signals["y"], atol=1e-9)


def test_an_fmi3_array_element_can_be_the_input(fmus):
    for element in ("u[0]", "u[1]"):
        plant = FmuPlant(FmuPlantConfig(path=fmus["faulty", 3], inputs=element))
        plant.reset(seeds=np.arange(1))
        assert plant.step(np.array([[2.0]]))[0, 0] == 2.0  # y = 0.5 * 0 + u[0] + u[1]
        plant.close()


@pytest.mark.parametrize("interface", ["cs", "me"])
@pytest.mark.parametrize("version", VERSIONS)
def test_check_plant_passes_for_every_fmu_plant(fmus, version, interface):
    for name in ("tank", "overflow_tank", "flush_tank", "scheduled_tank"):
        check_plant(FmuPlant(fmu_config(fmus, name, version, interface)))
    if interface == "cs":
        check_plant(FmuPlant(fmu_config(fmus, "nonlinear_plant", version)))
        check_plant(FmuPlant(fmu_config(fmus, "faulty", version, inputs="u[0]")))
        check_plant(FmuPlant(fmu_config(fmus, "typed_plant", version)))


@pytest.mark.parametrize("interface", ["cs", "me"])
@pytest.mark.parametrize("version", VERSIONS)
def test_esn_fb_controls_the_continuous_tank_to_a_step(fmus, version, interface):
    cfg = RunConfig(method="esn+fb", reference=Step(level=1.0), steps=3000)
    traj = simulate(replace(cfg, plant=fmu_config(fmus, "tank", version, interface)), range(2))
    assert np.abs(traj.error[:, -300:]).mean() < 0.02
    assert traj.signals["u_bar"][:, -300:].mean() == pytest.approx(
        0.5, abs=0.02
    )  # k_in u = k_out sqrt(1)


def test_model_exchange_and_co_simulation_agree_on_the_tank(fmus):
    u = np.full((2, 1), 0.3)
    ys = {}
    for interface in ("cs", "me"):
        plant = FmuPlant(FmuPlantConfig(path=fmus["tank", 2], step_size=0.1, interface=interface))
        plant.reset(seeds=np.arange(2))
        for _ in range(50):
            y = plant.step(u)
        ys[interface] = y
        plant.close()
    np.testing.assert_allclose(ys["cs"], ys["me"], rtol=1e-5)


def test_a_solver_failure_in_model_exchange_is_raised_not_swallowed(fmus):
    plant = FmuPlant(
        FmuPlantConfig(
            path=fmus["tank", 2], step_size=0.1, interface="me", parameters={"area": 0.0}
        )
    )
    plant.reset(seeds=np.arange(1))
    with pytest.raises(
        FMUError, match=r"tank-fmi2.fmu: the model-exchange solver failed at step 0, t = 0"
    ):
        plant.step(np.array([[0.5]]))
    plant.close()


def test_fmu_log_messages_go_to_python_logging(fmus, esn_logs):
    caplog = esn_logs
    plant = FmuPlant(
        FmuPlantConfig(path=fmus["faulty", 2], inputs="u[0]", parameters={"fail_step": 1})
    )
    plant.reset(seeds=np.arange(1))
    with caplog.at_level(logging.DEBUG, logger="esn_fmu.fmu"):
        plant.step(np.array([[1.0]]))
        with pytest.raises(FMUError):
            plant.step(np.array([[1.0]]))
    plant.close()
    records = [r for r in caplog.records if r.name == "esn_fmu.fmu"]
    assert any("faulty plant: step done" in r.getMessage() for r in records)
    assert any(
        "failing on purpose" in r.getMessage() and r.levelno == logging.ERROR for r in records
    )


def test_communication_times_are_k_times_h_not_accumulated(fmus):
    h = 0.1  # 0.1 is not exact in binary: accumulating it drifts, k * h does not
    plant = FmuPlant(FmuPlantConfig(path=fmus["tank", 3], step_size=h, record=("time",)))
    plant.reset(seeds=np.arange(1))
    for _ in range(1000):
        plant.step(np.array([[0.1]]))
    assert plant.recorded()["time"][0] == 1000 * h
    plant.close()


# ---- bad FMUs: a clear error before any step, and nothing written ----------------------------


def bad_fmus(fmus, tmp: Path) -> dict[str, tuple[Path, dict, str]]:
    nl2 = fmus["nonlinear_plant", 2]
    (tmp / "not-a-zip.fmu").write_text("hello")
    return {
        "missing file": (tmp / "missing.fmu", {}, "does not exist"),
        "not a zip": (tmp / "not-a-zip.fmu", {}, "not a zip archive"),
        "no model description": (
            rewrite(nl2, tmp / "nomd.fmu", drop=lambda n: n == "modelDescription.xml"),
            {},
            "no modelDescription.xml",
        ),
        "no binary": (
            rewrite(nl2, tmp / "nobin.fmu", drop=lambda n: n.startswith("binaries/")),
            {},
            "no binary for this platform",
        ),
        "no interface": (
            rewrite(
                nl2,
                tmp / "noif.fmu",
                xml=lambda s: "\n".join(x for x in s.splitlines() if "<CoSimulation" not in x),
            ),
            {},
            "neither co-simulation nor model exchange",
        ),
        "unknown input": (
            nl2,
            {"inputs": "uu"},
            "no variable 'uu' for the input; close matches: u",
        ),
        "unknown output": (
            nl2,
            {"outputs": "Y"},
            "no variable 'Y' for the output; close matches: y",
        ),
        "input of wrong causality": (
            nl2,
            {"inputs": "y_prev"},
            "input 'y_prev' has causality 'local'",
        ),
        "output of wrong causality": (nl2, {"outputs": "u"}, "output 'u' has causality 'input'"),
        "output of wrong type": (
            rewrite(
                nl2,
                tmp / "inttype.fmu",
                xml=lambda s: s.replace(
                    '<ScalarVariable name="y" valueReference="1" causality="output" '
                    'variability="continuous" '
                    'initial="exact" description="plant output y[k]"><Real start="0.0"/>',
                    '<ScalarVariable name="y" valueReference="1" causality="output" '
                    'variability="discrete" '
                    'initial="exact" description="plant output y[k]"><Integer start="0"/>',
                ),
            ),
            {},
            "has type Integer",
        ),
        "parameter that cannot be set": (
            fmus["tank", 2],
            {"parameters": {"y": 1.0}},
            "'y' (causality output, variability continuous, initial calculated) cannot be set",
        ),
        "unknown parameter": (
            nl2,
            {"parameters": {"swich_step": 3.0}},
            "close matches: switch_step",
        ),
        "array of the wrong length": (
            fmus["nonlinear_plant", 3],
            {"parameters": {"before": (1.0, 2.0)}},
            "takes 5 value(s), got 2",
        ),
        "element out of range": (fmus["faulty", 3], {"inputs": "u[2]"}, "index 2 is out of range"),
        "once per process": (
            rewrite(
                nl2,
                tmp / "once.fmu",
                xml=lambda s: s.replace(
                    'canBeInstantiatedOnlyOncePerProcess="false"',
                    'canBeInstantiatedOnlyOncePerProcess="true"',
                ),
            ),
            {},
            "only once per process",
        ),
        "a start time where time stands still": (
            rewrite(
                nl2, tmp / "t0.fmu", xml=lambda s: s.replace('startTime="0.0"', 'startTime="1e300"')
            ),
            {},
            "time would not advance",
        ),
    }


CASES = [
    "missing file",
    "not a zip",
    "no model description",
    "no binary",
    "no interface",
    "unknown input",
    "unknown output",
    "input of wrong causality",
    "output of wrong causality",
    "output of wrong type",
    "parameter that cannot be set",
    "unknown parameter",
    "array of the wrong length",
    "element out of range",
    "once per process",
    "a start time where time stands still",
]


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES)
def test_a_bad_fmu_is_refused_before_any_step_and_nothing_is_written(fmus, tmp_path, case):
    path, kwargs, message = bad_fmus(fmus, tmp_path)[case]
    with pytest.raises(FmuConfigError) as info:
        run(
            RunConfig(method="fb", steps=20, plant=FmuPlantConfig(path=path, **kwargs)),
            range(3),
            tmp_path / "out",
        )
    assert message in str(info.value)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("case", ["no binary", "unknown input", "parameter that cannot be set"])
def test_the_cli_exits_2_for_a_bad_fmu(fmus, tmp_path, run_cli, case):
    path, kwargs, message = bad_fmus(fmus, tmp_path)[case]
    args = ["run", "--fmu", str(path), *"--steps 20 --seeds 2 --out out".split()]
    if "inputs" in kwargs:
        args += ["--input", kwargs["inputs"]]
    for name, value in kwargs.get("parameters", {}).items():
        args += ["--param", f"{name}={value}"]
    result = run_cli(*args)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr
    assert not (tmp_path / "out").exists()


# ---- an FMU that fails mid-run ----------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(
    ("mode", "what"),
    [
        (1, "doStep returned error"),
        (2, "doStep returned discard"),
        (3, "the output 'y' is nan"),
        (
            6,
            "the output 'y' is 1e+308, beyond +-1e+100 (errors, their squares and sums must stay "
            "finite)",
        ),
    ],
)
@pytest.mark.parametrize("version", VERSIONS)
def test_an_fmu_failing_mid_run_stops_the_run_and_keeps_the_rows_so_far(
    fmus, tmp_path, version, mode, what
):
    from esn_fmu import RunError

    fmu = failing(version, step_size=0.5, fail_step=70, fail_mode=mode)
    with pytest.raises(RunError) as info:
        run(
            RunConfig(method="fb", steps=200, plant=fmu), range(3), tmp_path / "out", block_steps=64
        )
    message = str(info.value)
    assert f"FMU {fmu.path.name}: {what} at step {70 if mode < 3 else 71}" in message
    # error and discard come from doStep at step 70 (t = 70 h); a NaN is seen when reading y_71 (t
    # = 71 h)
    assert f"t = {(70 if mode < 3 else 71) * 0.5:g} (seed 0)" in message
    manifest = read_manifest(tmp_path / "out")
    assert manifest["status"] == "incomplete"
    assert manifest["parts"]["00000"]["status"] == "failed"
    log = read_log(tmp_path / "out")
    last = (
        70  # every mode keeps the rows up to and including the step whose input the FMU failed on
    )
    assert sorted(log["seed"].unique()) == [0, 1, 2]
    assert log["k"].max() == last and len(log) == 3 * (last + 1)
    assert (log["t"] == log["k"] * 0.5).all()


def test_a_failure_in_this_process_says_which_chunks_did_not_run(fmus, tmp_path):
    from esn_fmu import RunError

    config = RunConfig(method="fb", steps=60, plant=failing(fail_step=30, fail_mode=1, fail_seed=2))
    with pytest.raises(RunError) as info:
        run(config, range(8), tmp_path / "out", chunk_size=2, isolate=False)
    assert (
        "1 of 4 chunks failed and 2 did not run (in this process, a failing plant stops the run) "
        "(1 complete are kept; --resume runs the rest)" in str(info.value)
    )
    assert sorted(read_manifest(tmp_path / "out")["parts"]) == ["00000", "00001"]


@pytest.mark.slow
def test_the_cli_exits_1_when_the_fmu_fails_mid_run(fmus, tmp_path, run_cli):
    result = run_cli(
        f"run --fmu {fmus['faulty', 2]} --input u[0] --param fail_step=30 --method fb --steps 100 "
        "--seeds 2 --out out --quiet"
    )
    assert result.returncode == 1
    assert "run failed:" in result.stderr  # the command that failed, named
    assert "FMU faulty-fmi2.fmu: doStep returned error at step 30, t = 30" in result.stderr
    assert len(read_log(tmp_path / "out")) == 2 * 31


@pytest.mark.slow
def test_a_run_through_the_cli_with_an_fmu_writes_the_same_parquet_logs(fmus, tmp_path, run_cli):
    result = run_cli(
        f"run --fmu {fmus['nonlinear_plant', 3]} --input u --output y --method esn+fb "
        "--reference step --seeds 2 --steps 300 --out fmu --quiet"
    )
    assert result.returncode == 0, result.stderr
    assert "on nonlinear_plant-fmi3.fmu" in result.stdout
    builtin = run_cli(
        "run --method esn+fb --reference step --seeds 2 --steps 300 --out builtin --quiet"
    )
    assert builtin.returncode == 0
    a, b = read_log(tmp_path / "fmu"), read_log(tmp_path / "builtin")
    np.testing.assert_allclose(a["y"], b["y"], atol=1e-9)
    assert read_manifest(tmp_path / "fmu")["config"]["plant"]["fmu"]["inputs"] == ["u"]


@pytest.mark.slow
def test_archives_are_extracted_once_per_run(fmus, tmp_path, monkeypatch):
    import esn_fmu.fmu
    import esn_fmu.fmu.plant

    calls = []
    original = esn_fmu.fmu.open_fmu
    for module in (esn_fmu.fmu, esn_fmu.fmu.plant):  # every name it is imported under
        monkeypatch.setattr(
            module, "open_fmu", lambda p, *more: calls.append(p) or original(p, *more)
        )
    run(
        RunConfig(method="fb", steps=20, plant=FmuPlantConfig(path=fmus["nonlinear_plant", 2])),
        range(6),
        tmp_path / "out",
        chunk_size=2,
    )
    assert len(calls) == 1


@pytest.mark.parametrize("version", VERSIONS)
def test_open_plant_builds_the_plant_a_spec_describes(fmus, version):
    from esn_fmu.config import MimoPlantConfig
    from esn_fmu.plants import BuiltinPlant, MimoPlant, open_plant

    assert isinstance(open_plant(builtin_plant_spec("nonlinear1")), BuiltinPlant)
    mimo = open_plant(MimoPlantConfig("two_zone"), region=((300.0, 300.0), (296.0, 296.0)))
    assert isinstance(mimo, MimoPlant) and mimo.region == ((300.0, 300.0), (296.0, 296.0))
    config = fmu_config(fmus, "nonlinear_plant", version)
    plant = open_plant(config)
    try:
        assert isinstance(plant, FmuPlant) and plant.config.path == config.path
    finally:
        plant.close()
    with pytest.raises(ConfigError, match="a MimoPlantConfig or an FmuPlantConfig, not str"):
        open_plant("nonlinear1")  # type: ignore[call-overload]


# -- an FMU with several inputs and outputs -----------------------------------------------------


def _tank_fmu(version: int, interface: str = "cs", **options) -> FmuPlantConfig:
    """The zoo's quadruple tank as a user names its signals (FMI 1 ships model exchange only, and
    no step size)."""
    options.setdefault("step_size", 1.0 if version == 1 else None)
    return FmuPlantConfig(
        path=build_fmu("quadruple_tank", version),
        inputs=("v1", "v2"),
        outputs=("h1", "h2"),
        interface=interface,
        **options,
    )


LEVELS = (14.0, 11.0)


def _closed_loop(plant, method: str = "esn+fb", steps: int = 300):
    config = RunConfig(method=method, reference=Step(level=LEVELS), steps=steps)
    return simulate(config, range(3), plant=plant)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["esn+fb", "tesn"])
@pytest.mark.parametrize("version", [2, 3])
def test_a_mimo_fmu_in_co_simulation_closes_the_loop_as_the_built_in_plant_bit_for_bit(
    version, method
):
    """The zoo's C model and the Python model take the same operations (FMPy's co-simulation gives
    the model's outputs to the last bit), and the FMU's visited scaling is the built-in plant's: so
    the compiled co-simulation loop must give every logged signal of every element exactly."""
    from esn_fmu.references import reference_region
    from esn_fmu.plants import MimoPlant

    fmu = _tank_fmu(version)
    plant = FmuPlant(fmu, region=reference_region(RunConfig(reference=Step(level=LEVELS))))
    built_in = _closed_loop(MimoPlant("quadruple_tank", reference=LEVELS), method)
    try:
        assert plant.scaling() == MimoPlant("quadruple_tank", reference=LEVELS).scaling()
        got = _closed_loop(plant, method)
    finally:
        plant.close()
    assert sorted(got.signals) == sorted(built_in.signals) and "y[h2]" in got.signals
    for name, values in built_in.signals.items():
        np.testing.assert_array_equal(got.signals[name], values, err_msg=name)


@pytest.mark.parametrize("version, interface", [(1, "me"), (2, "cs"), (2, "me"), (3, "me")])
def test_a_mimo_fmu_steps_each_element_from_python_as_the_model(version, interface):
    """The plant's own step (the Python path; model exchange is compiled per step): both inputs
    set with one call, both outputs read, each in the controller's units; against the model."""
    from plant_models.mimo import mimo_model

    model = mimo_model("quadruple_tank")
    params = model.parameter_values()
    plant = FmuPlant(_tank_fmu(version, interface, scaling="none"))
    rng = np.random.default_rng(5)
    u = rng.uniform(0.0, 10.0, size=(20, 2, 2))  # steps, seeds, inputs
    try:
        y0 = plant.reset(seeds=np.arange(2))
        x = model.start_states(2)
        np.testing.assert_array_equal(y0, model.output(x, params))
        for k in range(len(u)):
            y = plant.step(u[k])
            x = model.advance(x, u[k], params)
            assert y.shape == (2, 2)
            np.testing.assert_allclose(y, model.output(x, params), rtol=0, atol=1e-6)
            if interface == "cs":
                np.testing.assert_array_equal(y, model.output(x, params))
    finally:
        plant.close()


def test_a_mimo_fmu_in_model_exchange_follows_co_simulation_closely():
    """Model exchange (CVode, relative tolerance 1e-8) against the co-simulation loop: 300
    closed-loop steps of three seeds stay within 1e-4 cm of each other on every element."""
    from esn_fmu.references import reference_region

    region = reference_region(RunConfig(reference=Step(level=LEVELS)))
    runs = {}
    for interface in ("cs", "me"):
        plant = FmuPlant(_tank_fmu(3, interface), region=region)
        try:
            runs[interface] = _closed_loop(plant)
        finally:
            plant.close()
    for name in ("y[h1]", "y[h2]"):
        gap = np.abs(runs["me"].signals[name] - runs["cs"].signals[name]).max()
        assert gap < 1e-4, (name, gap)


def test_a_mimo_fmu_scales_each_element_by_its_own_range_and_says_how():
    from esn_fmu.references import reference_region

    plant = FmuPlant(
        _tank_fmu(2), region=reference_region(RunConfig(reference=Step(level=(14.0, 12.7))))
    )
    try:
        basis = plant.resolution.basis["outputs"]
        assert basis["h1"]["source"] == "visited" and basis["h1"]["region"] == [12.4, 14.0]
        assert basis["h2"]["source"].startswith("from the declared ranges (the reference stays")
        summary = "\n".join(plant.resolution.summary(0.01))
    finally:
        plant.close()
    assert "--input v1 --input v2 --output h1 --output h2" in summary
    assert "v2 = 10 * u_bar[v2] + 0" in summary and "y[h2] = 0.35 * h2 + 0" in summary


@pytest.mark.parametrize(
    "options, message",
    [
        ({"scaling": "identify"}, "--scaling identify excites one input and reads one output"),
        ({"outputs": ("h1", "nope")}, "nope"),
        ({"inputs": ("v1", "h1")}, "h1"),
    ],
)
def test_a_mimo_fmu_it_cannot_drive_is_refused_naming_why(options, message):
    config = FmuPlantConfig(
        **{**dict(path=build_fmu("quadruple_tank", 2), inputs=("v1", "v2"), outputs=("h1", "h2")),
           **options}
    )  # fmt: skip
    with pytest.raises(FmuConfigError, match=message):
        FmuPlant(config)


def test_an_fmu_plant_refuses_an_input_that_is_not_a_column_per_input(fmus):
    plant = FmuPlant(FmuPlantConfig(path=fmus["tank", 2]))
    try:
        plant.reset(seeds=np.arange(2))
        with pytest.raises(ConfigError, match=r"tank-fmi2.fmu: step\(\) was given u_bar of shape"):
            plant.step(np.array([0.5, 0.5]))  # (n_seeds,): the shape of no signal
        assert plant.step(np.full((2, 1), 0.5)).shape == (2, 1)
    finally:
        plant.close()

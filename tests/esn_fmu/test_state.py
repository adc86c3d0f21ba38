"""The controller's learned state: saved at the end of every run, read back by name, and enough
to continue a run exactly (a run of 2n steps equals one of n continued for n, bit for bit) or to
start new seeds from a trained one."""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from esn_fmu import (
    ConfigError,
    FmuPlantConfig,
    RunConfig,
    Step,
    read_controller,
    read_log,
    read_manifest,
    run,
)
from esn_fmu.simulation import Simulation
from esn_fmu.state import ControllerState
from plant_models.fmus import build_fmu
from plant_models.ssp import build_ssp

METHODS = [*"esn+fb esn tesn fb tesn+fb".split()]


@pytest.mark.parametrize("engine", ["fused", "stepper"])
@pytest.mark.parametrize("method", METHODS)
def test_a_run_continued_from_its_saved_state_equals_the_run_that_never_stopped(
    tmp_path, method, engine
):
    whole = RunConfig(method=method, steps=3000)
    run(whole, range(5), tmp_path / "whole", chunk_size=3, engine=engine)
    run(
        RunConfig(method=method, steps=1500),
        range(5),
        tmp_path / "half",
        chunk_size=2,
        engine=engine,
    )
    run(
        RunConfig(method=method, steps=1500),
        range(5),
        tmp_path / "rest",
        chunk_size=4,
        engine=engine,
        init_from=tmp_path / "half",
    )
    second_half = read_log(tmp_path / "whole", steps=(1500, 3000)).reset_index(drop=True)
    pd.testing.assert_frame_equal(read_log(tmp_path / "rest"), second_half)
    for seed in range(5):  # and the state each ends in
        a, b = read_controller(tmp_path / "whole", seed), read_controller(tmp_path / "rest", seed)
        for name in ControllerState.SAVED_NAMES:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    manifest = read_manifest(tmp_path / "rest")
    assert manifest["init_from"]["step"] == 1500 and manifest["end_step"] == 3000
    assert manifest["warm_start"] is False


def test_the_saved_state_is_the_simulations_own_at_its_last_step(tmp_path):
    config = RunConfig(method="esn+fb", steps=200)
    run(config, [3, 4], tmp_path / "r")
    sim = Simulation(config, [3, 4])
    for _ in sim.blocks(64):
        pass
    saved = read_controller(tmp_path / "r", seed=4)
    assert int(saved["step"]) == 200
    state = sim.state.arrays()
    for name in ControllerState.SAVED_NAMES:
        np.testing.assert_array_equal(saved[name], state[name][1], err_msg=name)
    np.testing.assert_array_equal(saved["plant_state"], sim.end_state["plant"][1])
    assert (
        saved["w_out"].shape == (50,)
        and saved["P"].shape == (50, 50)
        and saved["W_inT"].shape == (5, 50)
    )
    assert saved["noise_state"] == sim.end_state["noise"][1]


def test_a_trained_controller_starts_new_seeds_with_their_own_noise(tmp_path):
    run(RunConfig(method="esn+fb", steps=1500), range(3), tmp_path / "trained")
    config = RunConfig(method="esn+fb", steps=300)
    run(config, [10, 11, 12], tmp_path / "deployed", init_from=tmp_path / "trained", init_seed=2)
    run(config, [10, 11, 12], tmp_path / "fresh")
    deployed, fresh = read_log(tmp_path / "deployed"), read_log(tmp_path / "fresh")
    first = deployed[deployed.k == 0]
    assert (
        first["u_f"].nunique() == 1
    )  # one controller, restarted at rest: the same first feedforward
    assert first["y_meas"].nunique() == 3  # each seed's own noise
    error = lambda log: (log.y_ref - log.y).abs()[log.k < 200].mean()  # noqa: E731
    assert error(deployed) < 0.5 * error(fresh)  # trained: a much smaller initial transient
    manifest = read_manifest(tmp_path / "deployed")
    assert manifest["init_from"]["init_seed"] == 2 and manifest["warm_start"] is True
    assert deployed["k"].min() == 0


FMU_CONTINUATIONS = {
    "FMI 2 co-simulation": ("tank", 2, "cs", 0.6),
    "FMI 3 co-simulation": ("tank", 3, "cs", 0.6),
    "FMI 2 model exchange": ("tank", 2, "me", 0.6),
    "FMI 3 model exchange": ("tank", 3, "me", 0.6),
    "state events": ("overflow_tank", 2, "me", 0.9),
    "time events": ("scheduled_tank", 3, "me", 0.6),
    "two inputs, two outputs": ("quadruple_tank", 2, "me", (0.5, 0.4)),
    "an SSP system of two tanks (FMI 2 and 3)": ("tanks", "ssp", "auto", 0.3),
}
MIMO_SIGNALS = {"quadruple_tank": {"inputs": ("v1", "v2"), "outputs": ("h1", "h2")}}


@pytest.mark.slow
@pytest.mark.parametrize("case", list(FMU_CONTINUATIONS))
def test_an_fmu_that_serializes_its_state_continues_exactly(tmp_path, case):
    """An FMU declaring ``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` (as Modelica tools'
    exports do) hands its state over: the continued run equals the one that never stopped, events
    and solver included, bit for bit."""
    from esn_fmu import read_seeds

    name, version, interface, level = FMU_CONTINUATIONS[case]
    path = build_ssp(name) if version == "ssp" else build_fmu(name, version)
    step = {"step_size": 0.1} if version == "ssp" else {}
    fmu = FmuPlantConfig(path=path, interface=interface, **step, **MIMO_SIGNALS.get(name, {}))
    config = lambda steps: RunConfig(  # noqa: E731
        method="esn+fb", plant=fmu, reference=Step(level=level), steps=steps
    )
    run(config(400), range(3), tmp_path / "whole", chunk_size=2)
    run(config(200), range(3), tmp_path / "half")
    run(config(200), range(3), tmp_path / "rest", init_from=tmp_path / "half", chunk_size=3)
    pd.testing.assert_frame_equal(
        read_log(tmp_path / "rest"),
        read_log(tmp_path / "whole", steps=(200, 400)).reset_index(drop=True),
    )
    assert read_manifest(tmp_path / "rest")["warm_start"] is False
    for seed in range(3):
        a, b = read_controller(tmp_path / "whole", seed), read_controller(tmp_path / "rest", seed)
        np.testing.assert_array_equal(a["plant_state"], b["plant_state"])
    if interface == "me":  # the events counted on from where the first run stopped
        whole, rest = read_seeds(tmp_path / "whole"), read_seeds(tmp_path / "rest")
        np.testing.assert_array_equal(rest["events"], whole["events"])
        if name in ("overflow_tank", "scheduled_tank"):  # events happened before the stop
            assert (read_seeds(tmp_path / "half")["events"] > 0).all()


@pytest.mark.slow
def test_a_continuation_on_another_plant_restarts_it_from_rest_and_says_so(tmp_path, esn_logs):
    """The saved FMU state holds the FMU's parameters: put back into a plant the user changed, it
    would undo the change in silence."""
    tank = FmuPlantConfig(path=build_fmu("tank", 2))
    config = RunConfig(method="fb", plant=tank, reference=Step(level=0.6), steps=50)
    run(config, range(2), tmp_path / "tank")
    changed = replace(config, plant=replace(tank, parameters={"area": 2.0}))
    run(changed, range(2), tmp_path / "wider", init_from=tmp_path / "tank")
    assert read_manifest(tmp_path / "wider")["warm_start"] is True
    assert "this run's plant is not the saved run's" in esn_logs.text
    assert (read_log(tmp_path / "wider").query("k == 50")["y"] == 0.0).all()  # at rest


@pytest.mark.slow
def test_a_continuation_on_a_changed_fmu_file_restarts_the_plant_from_rest(tmp_path, esn_logs):
    """The same path holding another FMU (a new version of it): its state is not the saved one's."""
    import shutil

    path = tmp_path / "plant.fmu"
    shutil.copy(build_fmu("tank", 2), path)
    config = RunConfig(
        method="fb", plant=FmuPlantConfig(path=path), reference=Step(level=0.6), steps=50
    )
    run(config, range(2), tmp_path / "first")
    shutil.copy(build_fmu("scheduled_tank", 2), path)
    run(config, range(2), tmp_path / "then", init_from=tmp_path / "first")
    assert read_manifest(tmp_path / "then")["warm_start"] is True
    assert "(the FMU file changed)" in esn_logs.text


def test_a_saved_fmu_state_the_fmu_refuses_is_an_error_naming_it():
    from esn_fmu import FMUError
    from esn_fmu.plants import open_plant

    plant = open_plant(FmuPlantConfig(path=build_fmu("tank", 3)))
    try:
        plant.reset(seeds=np.arange(2))
        state = plant.state()
        assert state.shape[0] == 2 and (state[:, 1] > 0).all()  # y, then the length in bytes
        state[1, 2] += 1.0  # seed 1's first four bytes (the framework's magic) damaged
        plant.reset(seeds=np.arange(2))
        with pytest.raises(FMUError, match=r"restoring the saved state returned error .*seed 1"):
            plant.restore(state, 10)
    finally:
        plant.close()


@pytest.mark.slow
def test_a_continued_run_whose_fmu_refuses_its_state_fails_saying_no_step_was_logged(
    tmp_path, monkeypatch
):
    from esn_fmu import RunError
    from esn_fmu.fmu._binding import Binding

    config = RunConfig(
        method="fb",
        plant=FmuPlantConfig(path=build_fmu("tank", 2)),
        reference=Step(level=0.6),
        steps=50,
    )
    run(config, range(2), tmp_path / "first")
    monkeypatch.setattr(Binding, "deserialize_state", lambda self, comp, data: 3)
    with pytest.raises(RunError, match="the log keeps no step of seeds 0..1"):
        run(
            config,
            range(2),
            tmp_path / "then",
            init_from=tmp_path / "first",
            executor="inprocess",
            isolate=False,
        )


@pytest.mark.slow
def test_an_fmu_plant_that_cannot_hand_its_state_over_restarts_from_rest_and_says_so(tmp_path):
    fmu = FmuPlantConfig(path=build_fmu("nonlinear_plant", 2))
    config = RunConfig(method="esn+fb", plant=fmu, reference=Step(level=1.0), steps=200)
    run(config, range(2), tmp_path / "first")
    run(config, range(2), tmp_path / "then", init_from=tmp_path / "first")
    log = read_log(tmp_path / "then")
    assert (log["k"].min(), log["k"].max()) == (200, 399)
    assert read_manifest(tmp_path / "then")["warm_start"] is True
    assert (log[log.k == 200]["y"] == 0.0).all()  # the plant at rest again
    assert read_controller(tmp_path / "first", 0)["plant_state"] is None


BAD = {
    "init_seed without init_from": ({"init_seed": 0}, "give the run with init_from"),
    "a seed the run does not have": (
        {"init_from": "saved", "seeds": [7]},
        "seed(s) [7] are not in the saved run",
    ),
    "an init seed the run does not have": (
        {"init_from": "saved", "init_seed": 9},
        "seed(s) [9] are not in",
    ),
    "another reservoir size": (
        {"init_from": "saved", "reservoir_size": 20},
        "reservoir_size=50, this config has 20",
    ),
    "no run there": ({"init_from": "nowhere"}, "not an esn-fmu run directory"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_start_that_cannot_be_honoured_is_refused_before_anything_is_written(tmp_path, case):
    from esn_fmu import ControllerConfig, OutputError

    run(RunConfig(method="fb", steps=20), [0, 1], tmp_path / "saved")
    kwargs, message = BAD[case]
    kwargs = dict(kwargs)
    seeds = kwargs.pop("seeds", [0, 1])
    controller = ControllerConfig(reservoir_size=kwargs.pop("reservoir_size", 50))
    if "init_from" in kwargs:
        kwargs["init_from"] = tmp_path / kwargs["init_from"]
    with pytest.raises((ConfigError, OutputError), match=re.escape(message)):
        run(
            RunConfig(method="fb", steps=20, controller=controller),
            seeds,
            tmp_path / "new",
            **kwargs,
        )
    assert not (tmp_path / "new").exists()


def test_reading_a_seed_or_step_that_was_not_saved_names_what_was(tmp_path):
    run(RunConfig(method="fb", steps=20), [0, 1], tmp_path / "r")
    with pytest.raises(ConfigError, match=r"saved no controller of seed\(s\) \[5\]"):
        read_controller(tmp_path / "r", seed=5)
    with pytest.raises(ConfigError, match="at step 10; it saved steps \\[20\\]"):
        read_controller(tmp_path / "r", seed=0, step=10)


@pytest.mark.slow
def test_the_cli_continues_a_run(run_cli, tmp_path):
    assert run_cli("run --method esn+fb --steps 100 --seeds 2 --out a --quiet").returncode == 0
    result = run_cli("run --method esn+fb --steps 100 --seeds 2 --out b --init-from a --quiet")
    assert result.returncode == 0, result.stderr
    assert read_log(tmp_path / "b")["k"].min() == 100
    refused = run_cli("run --steps 100 --seeds 2 --out c --init-seed 0")
    assert refused.returncode == 2 and "give the run with init_from (--init-from)" in refused.stderr


def test_snapshots_save_the_state_every_k_steps_as_it_was_then(tmp_path):
    run(
        RunConfig(method="esn+fb", steps=1000),
        range(3),
        tmp_path / "snap",
        snapshot_every=300,
        block_steps=128,
    )
    run(RunConfig(method="esn+fb", steps=600), range(3), tmp_path / "short")
    at_600, end = (
        read_controller(tmp_path / "snap", 1, step=600),
        read_controller(tmp_path / "short", 1),
    )
    for name in ControllerState.SAVED_NAMES:
        np.testing.assert_array_equal(at_600[name], end[name], err_msg=name)
    assert int(read_controller(tmp_path / "snap", 1)["step"]) == 1000
    with pytest.raises(ConfigError, match=re.escape("it saved steps [300, 600, 900, 1000]")):
        read_controller(tmp_path / "snap", 1, step=500)
    pd.testing.assert_frame_equal(
        read_log(tmp_path / "snap", steps=(0, 600)), read_log(tmp_path / "short")
    )


def test_a_snapshot_interval_that_is_not_a_positive_integer_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="snapshot_every=0: must be an integer >= 1"):
        run(RunConfig(method="fb", steps=20), [0], tmp_path / "r", snapshot_every=0)
    assert not (tmp_path / "r").exists()


def test_a_continued_run_checks_the_reference_samples_it_goes_on_to_before_writing(tmp_path):
    """A run continued from step 100 for 100 more steps uses samples up to 205: a user's
    reference that is not finite from sample 150 on is refused before anything is written
    (the first 100 steps never reached it)."""

    class Fading:
        name = "fading"

        def values(self, n: int) -> np.ndarray:
            y = np.ones(n)
            y[150:] = np.nan
            return y

        def to_dict(self) -> dict:
            return {"kind": "fading"}

    config = RunConfig(method="fb", reference=Fading(), steps=100)
    run(config, range(2), tmp_path / "first")
    with pytest.raises(ConfigError, match="reference sample 150 is nan"):
        run(config, range(2), tmp_path / "more", init_from=tmp_path / "first")
    assert not (tmp_path / "more").exists()


@pytest.mark.parametrize("options", [{"overwrite": True}, {"resume": True}, {}])
def test_a_continuation_never_writes_over_the_run_it_reads(tmp_path, options):
    run(RunConfig(method="esn+fb", steps=30), [0, 1], tmp_path / "s1")
    before = {p: p.read_bytes() for p in (tmp_path / "s1").rglob("*") if p.is_file()}
    with pytest.raises(ConfigError, match="a run never writes over what it reads"):
        run(
            RunConfig(method="esn+fb", steps=30),
            [0, 1],
            tmp_path / "s1",
            init_from=tmp_path / "s1",
            **options,
        )
    after = {p: p.read_bytes() for p in (tmp_path / "s1").rglob("*") if p.is_file()}
    assert after == before  # nothing deleted, nothing written
    read_controller(tmp_path / "s1", seed=1)


@pytest.mark.slow
def test_the_cli_refuses_to_overwrite_the_run_it_continues(run_cli, tmp_path):
    assert run_cli("run --steps 30 --seeds 2 --out s1 --quiet").returncode == 0
    refused = run_cli("run --steps 30 --seeds 2 --out s1 --init-from s1 --overwrite")
    assert refused.returncode == 2, refused.stderr
    assert "never writes over what it reads" in refused.stderr
    assert "Traceback" not in refused.stderr
    assert read_controller(tmp_path / "s1", seed=0) is not None


def _tamper(run_dir, column=None, value=None, version=None):
    """Change one column of the saved controllers (every row), or the table's version, as a
    user's script or a damaged copy would; the footer stays a valid Parquet file."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    for part in sorted((run_dir / "controller").glob("part-*.parquet")):
        table = pq.read_table(part)
        if column is not None:
            kind = table.schema.field(column).type
            table = table.set_column(
                table.schema.get_field_index(column),
                pa.field(column, kind),
                pa.array([value] * table.num_rows, kind),
            )
        metadata = dict(table.schema.metadata or {})
        if version is not None:
            metadata[b"esn_fmu.controller_version"] = version.encode()
        pq.write_table(table.replace_schema_metadata(metadata), part)


TAMPERED = {
    "forgetting factor 5": ({"column": "forgetting_factor", "value": 5.0}, "forgetting_factor=5.0"),
    "negative P gain": ({"column": "k_p", "value": -1.0}, "k_p=-1.0"),
    "empty actuator range": (
        {"column": "u_max", "value": -1.0},
        "an actuator range u_min=[0.0], u_max=[-1.0]",
    ),
    "another version": ({"version": "99"}, "version '99'; this esn-fmu reads version 1"),
    "damaged noise": ({"column": "noise_state", "value": "{not json"}, "noise stream's state"),
    "foreign noise": (
        {"column": "noise_state", "value": '{"bit_generator": "MT19937"}'},
        "noise stream's state",
    ),
}


@pytest.mark.parametrize("case", list(TAMPERED))
def test_a_tampered_saved_controller_is_refused_before_anything_is_written(tmp_path, case):
    from esn_fmu import EsnFmuError

    config = RunConfig(method="esn+fb", reference=Step(level=1.0), steps=30)
    run(config, [0, 1], tmp_path / "saved")
    change, message = TAMPERED[case]
    _tamper(tmp_path / "saved", **change)
    with pytest.raises(EsnFmuError, match=re.escape(message)):
        read_controller(tmp_path / "saved", seed=0)
    with pytest.raises(ConfigError, match=re.escape(message)):
        run(config, [0, 1], tmp_path / "next", init_from=tmp_path / "saved")
    assert not (tmp_path / "next").exists()


@pytest.mark.parametrize("width", [1, 3])
def test_a_saved_plant_state_of_the_wrong_length_is_refused(tmp_path, width):
    from esn_fmu import EsnFmuError

    config = RunConfig(method="esn+fb", reference=Step(level=1.0), steps=30)
    run(config, [0, 1], tmp_path / "saved")
    _tamper(tmp_path / "saved", column="plant_state", value=[0.5] * width)
    with pytest.raises(EsnFmuError, match=f"has {width} values per seed, this plant's has 2"):
        run(config, [0, 1], tmp_path / "next", init_from=tmp_path / "saved", executor="inprocess")


def test_a_new_run_refused_once_its_directory_is_made_leaves_nothing(tmp_path, monkeypatch):
    import esn_fmu.runner

    def refusing(*args, **kwargs):
        raise ConfigError("refused at planning the chunks")

    monkeypatch.setattr(esn_fmu.runner, "_run_chunks", refusing)
    with pytest.raises(ConfigError, match="refused at planning"):
        run(RunConfig(method="fb", steps=20), [0, 1], tmp_path / "r")
    assert list(tmp_path.iterdir()) == []  # no run.json, no lock file


def test_a_damaged_or_running_source_is_refused_with_advice_for_the_source(tmp_path):
    import os

    from esn_fmu.storage import RunLock

    config = RunConfig(method="fb", steps=20)
    run(config, [0, 1], tmp_path / "s1")
    with RunLock(tmp_path / "s1"):  # a run still writing it
        with pytest.raises(ConfigError, match=f"is in use by pid {os.getpid()}"):
            run(config, [0, 1], tmp_path / "next", init_from=tmp_path / "s1")
    part = sorted((tmp_path / "s1" / "controller").glob("part-*.parquet"))[0]
    data = bytearray(part.read_bytes())
    data[len(data) // 3] ^= 0xFF
    part.write_bytes(bytes(data))
    with pytest.raises(ConfigError, match="its saved controllers cannot be read .* run it again"):
        run(config, [0, 1], tmp_path / "next", init_from=tmp_path / "s1")
    (tmp_path / "s1" / "run.json").write_text("{")
    with pytest.raises(ConfigError, match="is damaged .*: it cannot be continued; run that run"):
        run(config, [0, 1], tmp_path / "next", init_from=tmp_path / "s1")
    assert not (tmp_path / "next").exists()

"""Plants exported by another tool (PythonFMU, plant_models.exports): they build with that tool's
own builder, esn-fmu steps them exactly as FMPy's simulate_fmu does, and commissioning finds
what a user could not read from their declarations (none: no units, no ranges)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pythonfmu")

from fmpy import read_model_description, simulate_fmu  # noqa: E402

from esn_fmu import FmuPlant, FmuPlantConfig, RunConfig, Step, read_manifest, run  # noqa: E402
from esn_fmu.commissioning import commission_run  # noqa: E402
from esn_fmu.errors import FmuConfigError  # noqa: E402
from esn_fmu.scoring import seed_errors  # noqa: E402
from esn_fmu.logs import read_log  # noqa: E402
from plant_models.exports import PYTHONFMU, build_pythonfmu  # noqa: E402

DRIVE = dict(inputs="tau", outputs="w[2]", input_min=-10, input_max=10)


@pytest.mark.parametrize("name", list(PYTHONFMU))
def test_each_is_a_pythonfmu_export_declaring_no_unit_and_no_range(name):
    md = read_model_description(str(build_pythonfmu(name)))
    assert md.generationTool.startswith("PythonFMU") and md.coSimulation is not None
    for v in md.modelVariables:
        if v.causality in ("input", "output"):
            assert (v.unit, v.min, v.max, v.nominal) == (None, None, None, None), v.name


def test_the_drive_steps_as_fmpys_simulate_fmu_steps_it():
    path = build_pythonfmu("coupled_inertias")
    h = 0.01
    u = np.concatenate([np.full(40, 5.0), np.full(40, -3.0), np.zeros(40)])
    plant = FmuPlant(FmuPlantConfig(path=path, scaling="none", **DRIVE))
    try:
        ours = [plant.reset(seeds=np.array([0]))[0, 0]]
        ours += [plant.step(np.array([[x]]))[0, 0] for x in u]
    finally:
        plant.close()
    signal = np.array(
        [(k * h, x) for k, x in enumerate(u)], dtype=[("time", float), ("tau", float)]
    )
    theirs = simulate_fmu(
        str(path), input=signal, stop_time=len(u) * h, step_size=h, output_interval=h,
        output=["w[2]"],
    )["w[2]"]  # fmt: skip
    assert np.allclose(ours, theirs[: len(ours)], rtol=1e-12, atol=1e-12)
    assert max(ours) > 0.01 and min(np.diff(ours[80:])) < 0  # it moved, and came back


@pytest.mark.slow
def test_commissioning_keeps_the_drive_below_its_shafts_resonance_and_reaches_the_step(tmp_path):
    config = RunConfig(
        method="esn+fb", reference=Step(level=20.0), steps=3000,
        plant=FmuPlantConfig(path=build_pythonfmu("coupled_inertias"), **DRIVE),
    )  # fmt: skip
    found = commission_run(config, log=False).found
    assert found.models[0][0].ringing == pytest.approx(0.72, abs=0.03)
    assert found.settings.rules["gains"].endswith("slowed below a resonance")
    run(config, range(4), tmp_path / "r")
    errors = seed_errors(read_log(tmp_path / "r", columns=["seed", "k", "y_ref", "y"]), 3000)
    assert errors["final"].median() < 1.0  # % of the step (14 % when it rang against the limits)
    assert read_manifest(tmp_path / "r")["commissioning"]["models"]["w[2]<-tau"]["ringing"] > 0


@pytest.mark.slow
def test_the_state_space_with_its_default_a_is_refused_as_unstable_and_runs_once_stabilised():
    def config(**more):
        plant = FmuPlantConfig(
            path=build_pythonfmu("state_space"), input_min=-1, input_max=1, commissioning="on",
            **more,
        )  # fmt: skip
        return RunConfig(method="esn+fb", reference=Step(level=0.5), steps=600, plant=plant)

    with pytest.raises(FmuConfigError, match="unstable in open loop"):
        commission_run(config(), log=False)
    stable = commission_run(config(parameters={"A": -1.0}), log=False).found.models[0][0]
    assert stable.gain == pytest.approx(1.0, rel=1e-3) and not stable.unstable


@pytest.mark.slow
def test_the_noisy_late_room_is_identified_through_its_noise_and_its_start_off_rest():
    plant = FmuPlantConfig(
        path=build_pythonfmu("noisy_room"), inputs="P", outputs="T", input_min=0, input_max=2000
    )
    config = RunConfig(method="esn+fb", reference=Step(level=293.15), steps=3000, plant=plant)
    model = commission_run(config, log=False).found.models[0][0]
    # as written: 10 mK/W, 600 s, a thermometer 30 s late (one 10 s step more: it reads after)
    assert model.gain == pytest.approx(0.01, rel=0.03) and model.ringing == 0.0
    assert model.time_constant == pytest.approx(600.0, rel=0.1)
    assert model.dead_time == pytest.approx(30.0, abs=15.0)

"""Co-simulation FMUs stepped from compiled code (esn_fmu.fmu.compiled): the same bits as the
Python path, the same errors."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from esn_fmu import FmuPlantConfig, RunConfig, Step, TRACKING, simulate
from esn_fmu.errors import FMUError
from esn_fmu.fmu import FmuPlant
from esn_fmu.references import reference_region
from plant_models.fmus import build_fmu


class PythonStepped(FmuPlant):
    """The same FMU plant, stepped from Python (the path a plant without a compiled step takes)."""

    def compiled_step(self):
        return None


def _fmu(name, version, **kwargs):
    path = build_fmu(name, version, interface="cs") if version == 1 else build_fmu(name, version)
    # the paper's settings: the plant object of the Python path is not commissioned either
    return FmuPlantConfig(path=path, interface="cs", commissioning="off", **kwargs)


CASES = [
    ("nonlinear_plant", 1, {"step_size": 1.0}, TRACKING),
    ("nonlinear_plant", 2, {}, TRACKING),
    ("nonlinear_plant", 3, {}, TRACKING),
    ("typed_plant", 3, {}, Step(level=0.5)),  # Float32 in and out
    ("faulty", 3, {"inputs": "u[0]"}, Step(level=0.5)),  # one element of an FMI 3 array input
    ("room_heater", 2, {}, Step(level=298.15)),  # scaled, engineering units
    ("tank", 1, {"step_size": 0.1}, Step(level=1.0)),
]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("name", "version", "kwargs", "reference"), CASES, ids=[f"{c[0]}-fmi{c[1]}" for c in CASES]
)
@pytest.mark.parametrize("method", ["esn+fb", "tesn"])
def test_the_compiled_loop_gives_the_python_paths_bits(name, version, kwargs, reference, method):
    fmu = _fmu(name, version, **kwargs)
    config = RunConfig(method=method, reference=reference, steps=300)
    plant = FmuPlant(fmu)
    try:
        plant.reset(seeds=np.arange(2))
        assert plant.compiled_step() is not None  # this run does take the compiled loop
    finally:
        plant.close()
    compiled = simulate(replace(config, plant=fmu), range(3), block_steps=128)
    # the plant object scaled as simulate scales a config's FMU: by the region its reference visits
    region = reference_region(replace(config, plant=fmu))
    python = simulate(config, range(3), plant=PythonStepped(fmu, region=region), block_steps=128)
    for signal in compiled.signals:
        assert np.array_equal(compiled.signals[signal], python.signals[signal], equal_nan=True), (
            signal
        )


def test_model_exchange_and_recorded_strings_are_not_the_compiled_co_simulation_loop():
    for config in (
        FmuPlantConfig(path=build_fmu("tank", 2), interface="me"),  # its own compiled step
        _fmu("typed_plant", 3, record=("label", "count")),
    ):  # a string is read from Python
        plant = FmuPlant(config)
        try:
            plant.reset(seeds=np.arange(2))
            assert plant.compiled_step() is None
        finally:
            plant.close()


@pytest.mark.parametrize("version", [1, 2, 3])
def test_recorded_variables_of_every_numeric_type_come_out_of_the_compiled_loop_as_from_python(
    version,
):
    """Integer, Boolean and Real locals and the output, recorded every step (before each step,
    like y): the same values and dtypes from the compiled loop as from Python, blocks and threads
    included."""
    fmu = _fmu(
        "typed_plant",
        version,
        record=("count", "positive", "label_length", "y"),
        parameters={"repeat": 2},
        step_size=1.0,
    )
    config = RunConfig(method="esn+fb", reference=Step(level=0.5), steps=300)
    plant = FmuPlant(fmu)
    try:
        plant.reset(seeds=np.arange(2))
        assert plant.compiled_step() is not None
    finally:
        plant.close()
    compiled = simulate(replace(config, plant=fmu), range(5), block_steps=128)
    python = simulate(config, range(5), plant=PythonStepped(fmu), block_steps=128)
    for name in ("count", "positive", "label_length", "y", "u_bar"):
        ours, theirs = compiled.signals[name], python.signals[name]
        assert ours.dtype == theirs.dtype and np.array_equal(ours, theirs, equal_nan=True), name
    assert compiled.signals["count"][:, -1].min() > 0 and compiled.signals["positive"].any()


@pytest.mark.parametrize("mode", [1, 2, 3, 6])
@pytest.mark.parametrize("version", [1, 2, 3])
def test_a_failing_fmu_gives_the_same_error_and_rows_on_both_paths(version, mode):
    """fail_mode 1 error, 2 discard, 3 a NaN output, 6 an output of 1e308 (finite, but no number
    errors can be squared and summed over), at step 70 of seed 1 only: the same message, the same
    step named, and the same rows kept."""
    fmu = _fmu(
        "faulty",
        version,
        inputs="u[0]",
        step_size=0.5,
        parameters={"fail_step": 70, "fail_mode": mode, "fail_seed": 1},
    )
    config = RunConfig(method="fb", reference=Step(level=0.5), steps=200)
    errors, rows = [], []
    for plant in (FmuPlant(fmu), PythonStepped(fmu)):
        from esn_fmu.simulation import Simulation

        sim = Simulation(config, range(3), plant=plant)
        kept = []
        with pytest.raises(FMUError) as info:
            for block in sim.blocks(64):
                kept.append(block.signals)
        errors.append(str(info.value))
        rows.append(np.concatenate(kept, axis=2))
    assert errors[0] == errors[1] and "(seed 1)" in errors[0]
    assert np.array_equal(rows[0], rows[1], equal_nan=True)
    from esn_fmu.fmu.compiled import FMU_LOCK

    assert FMU_LOCK[0] == 0  # the failing slice let go of the FMU calls' lock


@pytest.mark.slow
def test_the_compiled_loop_is_compiled_once_per_machine_not_once_per_process(tmp_path):
    """A second process takes the loop from numba's cache (every FMU and FMI version share one
    compilation)."""
    script = (
        "from esn_fmu import FmuPlantConfig, RunConfig, Step, simulate\n"
        "from esn_fmu.fmu.compiled import co_simulation_block\n"
        "from plant_models.fmus import build_fmu\n"
        "for v in (2, 3):\n"
        "    plant = FmuPlantConfig(path=build_fmu('nonlinear_plant', v))\n"
        "    config = RunConfig(method='fb', reference=Step(level=1.0), steps=20, plant=plant)\n"
        "    simulate(config, [0])\n"
        "print(sum(co_simulation_block.stats.cache_hits.values()), "
        "sum(co_simulation_block.stats.cache_misses.values()))\n"
    )
    for _ in range(2):
        result = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path
        )
        assert result.returncode == 0, result.stderr
    hits, misses = map(int, result.stdout.split()[-2:])
    assert (hits, misses) == (1, 0)


def test_the_fmu_calls_lock_lets_one_thread_in_at_a_time():
    """Two threads add to one counter, each addition (a read, a pause, a write) inside the lock
    the compiled loop holds around its FMU calls: no addition is lost, so no two were inside at
    once."""
    import threading

    from numba import njit

    from esn_fmu.fmu.compiled import _acquire, _release

    @njit(nogil=True)
    def add(lock, counter, times):
        for _ in range(times):
            _acquire(lock)
            seen = counter[0]
            for _ in range(50):  # a read-modify-write wide enough for the other thread to step in
                seen += 1e-300
            counter[0] = seen + 1.0
            _release(lock)

    lock, counter = np.zeros(1, dtype=np.int64), np.zeros(1)
    add(lock, counter, 1)
    counter[0] = 0.0
    threads = [threading.Thread(target=add, args=(lock, counter, 200_000)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert counter[0] == 400_000 and lock[0] == 0

"""Co-simulation stepping (esn_fmu.fmu.co_simulation): each instance set and stepped from Python,
the compiled block's arguments for a slice of the seeds, a block's failure named as the Python
path names it."""

from __future__ import annotations

import numpy as np

from esn_fmu.errors import FMUError
from esn_fmu.fmu import FmuPlant, FmuPlantConfig
from esn_fmu.fmu.co_simulation import CompiledBlocks
from plant_models.fmus import build_fmu


def _plant(n=3, **options):
    plant = FmuPlant(FmuPlantConfig(path=build_fmu("typed_plant", 2), **options))
    plant.reset(seeds=np.arange(10, 10 + n))
    return plant


def _blocks(plant):
    return CompiledBlocks(
        plant.binding,
        (plant._input, plant._output),
        (plant._maps["input"], plant._maps["output"]),
        np.array([i.comp for i in plant._instances], dtype=np.int64),
        plant._records.numeric,
        (0.0, plant.config.step_size),
    )


def test_a_slice_of_the_seeds_gets_its_own_buffers_and_its_instances():
    plant = _plant(record=("count",))
    try:
        blocks = _blocks(plant)
        blocks.start(4, plant._records.raw)
        calls, inputs, outputs, records, raw, clock = blocks.args(slice(1, 3))
        assert calls.comps.tolist() == [i.comp for i in plant._instances[1:3]]
        assert raw.shape == (2, plant._records.numeric.nbytes, 5)
        other = blocks.args(slice(0, 1))
        assert other[1].buf is not inputs.buf and other[3].buf is not records.buf
        assert inputs.scale.shape == (1,) and clock.h == plant.config.step_size
    finally:
        plant.close()


def test_a_blocks_failure_is_named_as_a_python_step_names_it():
    plant = _plant()
    try:
        blocks = _blocks(plant)
        said = []

        def fail_at(k, what, seed):
            said.append((k, what, seed))
            return FMUError(what)

        blocks.error(7, 2, 3, 0.0, 11, fail_at)  # doStep failed at step 7
        blocks.error(7, 3, 4, 0.0, 11, fail_at)  # the output read after it: step 8
        blocks.error(7, 4, 0, 1e200, 12, fail_at)  # an output beyond the largest value
    finally:
        plant.close()
    assert said[0] == (7, "doStep returned error", 11)
    assert said[1] == (8, "reading the output 'y' returned fatal", 11)
    assert said[2][0] == 8 and "the output 'y' is 1e+200, beyond" in said[2][1]


def test_the_python_step_sets_every_instance_and_advances_it():
    plant = _plant(n=2)
    try:
        y1 = plant.step(np.array([[0.2], [0.4]]))  # (n_seeds, m)
        assert y1.shape == (2, 1) and y1[1, 0] > y1[0, 0]  # each instance got its own input
    finally:
        plant.close()

"""A run planned once (esn_fmu.plan): the options checked on construction, the seeds in chunks,
where the chunks run."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from esn_fmu import RunConfig
from esn_fmu.errors import ConfigError
from esn_fmu.plan import RunOptions, RunPlan, split_chunks


def test_the_seeds_are_cut_into_chunks_of_the_size_asked_the_last_shorter():
    chunks = split_chunks(np.arange(10), 4)
    assert [c.tolist() for c in chunks] == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9]]
    with pytest.raises(ConfigError, match="chunk_size=0: must be >= 1"):
        split_chunks(np.arange(3), 0)


@pytest.mark.parametrize(
    "options, message",
    [
        ({"resume": True, "overwrite": True}, "exclude each other"),
        ({"snapshot_every": 0}, "snapshot_every=0"),
        ({"executor": "threads"}, "choose one of auto, inprocess, processes"),
        ({"executor": 3}, "a name"),
        ({"workers": 0}, "workers=0"),
    ],
)
def test_options_that_cannot_be_honoured_are_refused_on_construction(options, message):
    with pytest.raises(ConfigError, match=message):
        RunOptions(**options)


def test_an_fmu_run_left_to_auto_runs_its_chunks_in_workers_a_built_in_one_does_not():
    assert RunOptions().in_workers(True) and not RunOptions().in_workers(False)
    assert not RunOptions(isolate=False).in_workers(True)
    assert RunOptions(executor="processes").in_workers(False)
    with ThreadPoolExecutor(1) as pool:
        assert not RunOptions(executor=pool).in_workers(True)


def test_a_plan_holds_the_seeds_their_chunks_and_the_reference_it_uses(tmp_path):
    config = RunConfig(steps=100)
    plan = RunPlan.make(config, range(5), tmp_path / "r", RunOptions(chunk_size=2))
    assert plan.seeds.tolist() == [0, 1, 2, 3, 4] and plan.largest_chunk == 2
    assert [c.tolist() for c in plan.chunks] == [[0, 1], [2, 3], [4]]
    assert plan.reference.shape[-1] == 100 + config.controller.tap_size and plan.k_start == 0
    assert not (tmp_path / "r").exists()  # planning writes nothing

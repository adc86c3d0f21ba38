"""What a run is checked for before it starts (esn_fmu.preflight): the memory a chunk needs
against what the machine has, a long run's estimate, settings that will not do what they say."""

from __future__ import annotations

import pytest

import esn_fmu.preflight as preflight
from esn_fmu import ControllerConfig, RunConfig
from esn_fmu.errors import ConfigError
from esn_fmu.preflight import (
    check_resources,
    check_seed_count,
    estimate_chunk_bytes,
    estimate_seconds,
)
from plant_models import builtin_plant_spec


def test_a_chunks_memory_grows_with_its_seeds_not_with_the_runs():
    config = RunConfig(steps=3000)
    one = estimate_chunk_bytes(config, 1000, 250, 1000)
    assert estimate_chunk_bytes(config, 2000, 250, 1000) - one == 64 * 1000  # bookkeeping only
    assert estimate_chunk_bytes(config, 1000, 500, 1000) > 1.9 * one - 64 * 1000
    in_memory = estimate_chunk_bytes(config, 1000, 250, 1000, in_memory=True)
    assert in_memory > 8 * config.signals().n_rows * 3000 * 1000  # the whole trajectory


def test_the_time_estimate_is_the_flops_of_the_method_over_the_rate():
    r = ControllerConfig().reservoir_size
    esn_fb = estimate_seconds(RunConfig(method="esn+fb", steps=1000), 10)
    assert esn_fb == pytest.approx(10 * (10 * r**3 + 1000 * 8.7 * r * r) / preflight.FLOP_RATE)
    assert estimate_seconds(RunConfig(method="fb", steps=1000), 10) < esn_fb


def test_a_run_that_cannot_fit_is_refused_saying_what_to_lower(monkeypatch):
    monkeypatch.setattr(preflight, "available_memory", lambda: 10**6)
    with pytest.raises(ConfigError, match="lower --chunk-size, --steps"):
        check_resources(RunConfig(steps=3000), 250)
    with pytest.raises(ConfigError, match="use esn_fmu.run \\(it streams to Parquet\\)"):
        check_resources(RunConfig(steps=3000), 250, in_memory=True)
    with pytest.raises(ConfigError, match="10000 seeds: their bookkeeping alone"):
        check_seed_count(10_000)


def test_a_switch_that_never_happens_and_a_long_run_are_warned_about(esn_logs):
    config = RunConfig(steps=100, plant=builtin_plant_spec("switching", switch_step=500))
    check_resources(config, 2)
    assert "it never switches" in esn_logs.text
    check_resources(RunConfig(steps=3_000_000), 1000, chunk_size=1)
    assert "estimated at about" in esn_logs.text

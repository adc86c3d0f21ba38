"""Before anything is written or deleted: will this run fit in memory, and how long will it take?

:func:`check_resources` estimates the peak memory of one chunk (the controller
state of its seeds, the blocks of log in flight, the reference, TESN's prior phase)
and refuses a run that cannot fit in the memory this machine has available, with
the numbers and what to change.  It also estimates the computation and logs a
warning when a run will take long, so a large reservoir does not run for minutes
without a word.  FMU plants add their own memory, which no estimate here can know.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

from .config import RunConfig
from .errors import ConfigError

__all__ = [
    "check_resources",
    "check_seed_count",
    "available_memory",
    "estimate_chunk_bytes",
    "estimate_seconds",
]

logger = logging.getLogger(__name__)

FLOP_RATE = 5e9
"""A conservative rate (flop/s) for the time estimate; the fused kernel runs at about 30 GFLOP/s
on the 2-core machine (``docs/benchmarks/bench.md``)."""
SLOW_RUN_S = 600.0
"""Runs estimated above this many seconds get a warning with the estimate."""
MEMORY_SHARE = 0.9
"""A run may plan to use at most this share of the memory available when it starts."""


def available_memory() -> int | None:
    """Bytes of memory available now (``MemAvailable``; else the physical memory), or ``None``."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def estimate_chunk_bytes(
    config: RunConfig, n_seeds: int, chunk_size: int, block_steps: int, *, in_memory: bool = False
) -> int:
    """Peak bytes of one chunk: controller state, its initialisation, log blocks, reference, prior
    phase.

    ``in_memory`` (:func:`esn_fmu.simulate`): the whole trajectory is kept, not streamed.
    """
    ctrl = config.controller
    r, delta = ctrl.reservoir_size, ctrl.tap_size
    seeds = min(chunk_size, n_seeds) if not in_memory else n_seeds
    state = 8 * (
        2 * r * r + delta * r + 12 * r + 4 * delta + 8
    )  # W_r^T, P, W_in^T, vectors, scalars
    init = 8 * 4 * r * r  # one seed's spectral-radius computation at a time
    steps = config.steps
    rows = config.signals().n_rows
    blocks = (
        8 * rows * min(block_steps, steps) * seeds * 4
    )  # the block, its table, the writer's copy
    trajectory = 8 * rows * steps * seeds if in_memory else 0
    reference = 8 * 2 * (steps + delta)
    prior = 8 * (rows + 3) * ctrl.prior.steps * seeds if config.method.spec.prior_phase else 0
    bookkeeping = 64 * n_seeds  # seed lists and the manifest
    return seeds * state + init + blocks + trajectory + reference + prior + bookkeeping


def estimate_seconds(config: RunConfig, n_seeds: int) -> float:
    """Rough computation time: reservoir set-up (eigenvalues, ~10 r^3) and ~8.7 r^2 flops per
    seed-step of a method that learns (a prior phase included), ~20 for one that does not (FB)."""
    r = config.controller.reservoir_size
    spec = config.method.spec
    prior = config.controller.prior.steps if spec.prior_phase else 0
    per_step = 8.7 * r * r if spec.learns else 20.0
    flops = n_seeds * (10.0 * r**3 + (config.steps + prior) * per_step)
    return flops / FLOP_RATE


def warn_about(config: RunConfig) -> None:
    """Say what a run will do that its settings may not mean: a switch that never happens, a held
    reference."""
    from .references import ArrayReference

    from plant_models import PlantSpec

    switch = config.plant.switch_step if isinstance(config.plant, PlantSpec) else None
    if switch is not None and switch >= config.steps:
        logger.warning(
            "the plant switches at step %d, at or after the run's last step %d: it never switches",
            switch,
            config.steps - 1,
        )
    if isinstance(config.reference, ArrayReference):
        need = config.steps + config.controller.tap_size
        have = config.reference.steps  # of each output
        if have < need:
            logger.warning(
                "the reference %s has %d samples and the run needs %d (steps + tap size): its last "
                "sample is held for the remaining %d",
                config.reference.source,
                have,
                need,
                need - have,
            )


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def check_resources(
    config: RunConfig,
    n_seeds: int,
    *,
    chunk_size: int = 250,
    block_steps: int = 1000,
    in_memory: bool = False,
) -> None:
    """Refuse a run that cannot fit in memory (:class:`ConfigError`); warn about a long one."""
    need = estimate_chunk_bytes(config, n_seeds, chunk_size, block_steps, in_memory=in_memory)
    have = available_memory()
    if have is not None and need > MEMORY_SHARE * have:
        what = (
            "the whole trajectory in memory"
            if in_memory
            else f"one chunk of {min(chunk_size, n_seeds)} seeds"
        )
        raise ConfigError(
            f"this run needs about {_gb(need)} of memory for {what} (reservoir "
            f"{config.controller.reservoir_size}, "
            f"{config.steps} steps), more than the {_gb(have)} this machine has available: "
            + (
                "use esn_fmu.run (it streams to Parquet), fewer seeds or steps"
                if in_memory
                else "lower --chunk-size, --steps, --reservoir-size or --prior-steps"
            )
        )
    warn_about(config)
    seconds = estimate_seconds(config, n_seeds)
    if seconds > SLOW_RUN_S:
        logger.warning(
            "this run is estimated at about %.0f minutes of computation (%d seeds x %d steps, "
            "reservoir "
            "%d); it has started",
            seconds / 60,
            n_seeds,
            config.steps,
            config.controller.reservoir_size,
        )


BYTES_PER_SEED = 200
"""What a seed costs before any simulation: seed lists, the manifest's JSON, the seed table."""


def check_seed_count(n: int) -> None:
    """Refuse a number of seeds whose bookkeeping alone cannot fit in memory, before any list is
    made."""
    have = available_memory()
    if have is not None and n * BYTES_PER_SEED > MEMORY_SHARE * have:
        raise ConfigError(
            f"{n} seeds: their bookkeeping alone needs about {_gb(n * BYTES_PER_SEED)}, more than "
            "the "
            f"{_gb(have)} available; run them as several runs with --seed-start"
        )

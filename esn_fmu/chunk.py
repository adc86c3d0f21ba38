"""One chunk of seeds: simulate it and commit its Parquet parts (what every executor runs).

A chunk is a pure function of (config, its seeds), so the result for a seed does
not depend on the chunking; :mod:`esn_fmu.executors` decides where chunks run and
:mod:`esn_fmu.runner` coordinates a whole run.
"""

from __future__ import annotations

import json
import logging
import os
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from .config import FmuPlantConfig, RunConfig
from .errors import ConfigError, DataError, EsnFmuError
from .interrupts import raise_pending
from .logs import (
    RunDirectory,
    block_table,
    controller_schema,
    controller_table,
    read_controllers,
    seed_table_arrow,
)
from .plants import Plant, open_plant
from .simulation import Block, Engine, Simulation, Start
from .state import ControllerState
from .storage import Location

if TYPE_CHECKING:
    from .fmu.archive import ParsedDescription

__all__ = ["ChunkTask", "InitFrom", "run_task", "run_chunk", "summary_window", "Progress"]

logger = logging.getLogger(__name__)

RUNAWAY = 1e3
"""A seed ran away if its |error| in the final window exceeds this many times the reference's
size (its largest |y^d| plus its range): finite, but no controlled loop (an unstable plant's
1e85)."""

Progress = Callable[[int], None]
"""Called with the number of seed-steps just completed."""


@dataclass(frozen=True)
class InitFrom:
    """Where a run's controllers start: the saved run ``location`` after ``step`` steps, each
    seed continuing its own saved controller, or (``seed``) every seed starting from that one
    seed's at step 0."""

    location: Location
    step: int
    seed: int | None = None
    run_id: str | None = None
    """The saved run's ``run_id`` (what ``run.json`` records of where it started)."""
    saved_plant: tuple[Any, str | None] | None = None
    """The saved run's plant as ``run.json`` records it, and its FMU file's sha256 (if any)."""
    same_plant: bool = True
    """Whether this run's plant is the saved run's (:meth:`on_plant`): only then are the plants'
    saved states put back; otherwise each plant restarts from rest."""

    def on_plant(self, plant: Any, sha256: str | None) -> "InitFrom":
        """This start for a run whose plant ``run.json`` records as ``plant`` (its FMU file's
        ``sha256``): a continued seed's plant state is put back only into the saved run's own
        plant (an FMU's state holds its parameters: put back into a plant the user changed, it
        would undo the change in silence); otherwise the plant restarts from rest, said here."""
        if self.saved_plant is None:
            return self
        saved, saved_sha = self.saved_plant
        same = saved == plant and (saved_sha is None or sha256 is None or saved_sha == sha256)
        if self.seed is None and not same:
            logger.warning(
                "--init-from %r: this run's plant is not the saved run's (%s): each seed's "
                "plant restarts from rest (run.json says warm_start)",
                self.location.display(),
                "the FMU file changed" if saved == plant else json.dumps(saved)[:200],
            )
        return replace(self, same_plant=same)

    def record(self) -> dict[str, Any]:
        """What ``run.json``'s ``init_from`` records."""
        return {
            "run": self.location.uri,
            "run_id": self.run_id,
            "step": self.step,
            "init_seed": self.seed,
        }

    def start(self, seeds: np.ndarray) -> Start:
        """The :class:`~esn_fmu.simulation.Start` of ``seeds``."""
        own = self.seed is None
        saved = read_controllers(
            self.location, list(seeds) if own else [self.seed] * len(seeds), step=self.step
        )
        arrays = {name: saved[name] for name in ControllerState.SAVED_NAMES}
        return Start(
            k=self.step if own else 0,
            controller=arrays,
            plant=saved["plant_state"] if own and self.same_plant else None,
            noise=saved["noise_state"] if own else None,
        )


@dataclass(frozen=True)
class ChunkTask:
    """Everything a worker needs to simulate and write one chunk (picklable)."""

    config: RunConfig
    seeds: np.ndarray
    chunk: int
    path: Location
    """The run directory (a local directory, or an object-store prefix the worker writes to
    straight)."""
    manifest: dict
    """What the parts' writer needs of the run's manifest
    (:meth:`~esn_fmu.logs.RunDirectory.for_parts`)."""
    block_steps: int
    engine: str
    step_size: float
    init: "InitFrom | None" = None
    """The saved run this chunk's controllers start from (``init_from=``), or None."""
    snapshot_every: int | None = None
    """Save the controllers every this many steps too (their state at the run's end is always
    saved)."""
    description: "ParsedDescription | None" = None
    """The coordinator's model description of the FMU plant, cut to what the chunk uses: a
    worker opening the FMU does not parse it again
    (:func:`esn_fmu.fmu.archive.parsed_description`)."""

    @property
    def fmu(self) -> FmuPlantConfig | None:
        """The FMU plant this chunk opens, or ``None``."""
        return self.config.fmu

    def describe(self) -> str:
        return f"chunk {self.chunk} (seeds {int(self.seeds[0])}..{int(self.seeds[-1])})"


def run_task(
    task: ChunkTask,
    *,
    threads: int | None = None,
    plant: Plant | None = None,
    progress: Progress | None = None,
    step_counter: np.ndarray | None = None,
) -> dict[str, object]:
    """Simulate ``task``'s chunk and commit its parts; returns the chunk's manifest record.

    ``step_counter`` (a one-element int64 array) is given to the FMU plant this opens, so a
    coordinating process can name the step a crash happened at.
    """
    if threads is not None:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    if plant is None and task.fmu is not None:
        plant = open_plant(task.fmu, parsed=task.description)
        plant.step_counter = step_counter
    return run_chunk(
        task.config,
        task.seeds,
        task.chunk,
        RunDirectory(task.path, task.manifest),
        block_steps=task.block_steps,
        plant=plant,
        engine=task.engine,  # type: ignore[arg-type]
        step_size=task.step_size,
        progress=progress,
        init=task.init,
        snapshot_every=task.snapshot_every,
    )


def summary_window(steps: int) -> int:
    """Steps the run summary's "final mean |e|" averages over: the last 10 % (the report's
    final window, :func:`analysis.metrics.final_window`, is the last 20 %)."""
    return max(1, steps // 10)


def run_chunk(
    config: RunConfig,
    seeds: np.ndarray,
    chunk: int,
    run_dir: RunDirectory,
    *,
    block_steps: int = 1000,
    plant: Plant | None = None,
    engine: Engine = "auto",
    step_size: float = 1.0,
    progress: Progress | None = None,
    init: InitFrom | None = None,
    snapshot_every: int | None = None,
) -> dict[str, object]:
    """Simulate one chunk of seeds, commit its log, seed, prior and controller parts, and return its
    manifest record (``init``: the saved run its controllers start from).

    A plant failure mid-run does not raise: the rows so far are committed and the
    record says ``status: failed`` with the error.  The caller records the part in
    the manifest (one writer of ``run.json`` per run).
    """
    sim = Simulation(
        config,
        seeds,
        plant=plant,
        engine=engine,
        start=None if init is None else init.start(np.asarray(seeds)),
    )
    prior = sim.prior_phase()
    files: dict[str, dict] = {}
    if prior is not None:
        layout = sim.layout
        signals = np.stack([prior[name] for name in layout.row_columns], axis=1)
        zeros = np.zeros((layout.p, signals.shape[2]))
        files["prior"] = run_dir.write_whole(
            "prior", chunk, block_table(sim.seeds, 0, zeros, signals, layout, step_size)
        )
    window_start = sim.k_start + config.steps - summary_window(config.steps)
    abs_sums, counts, write_s = np.zeros(sim.layout.p), np.zeros(sim.layout.p, np.int64), 0.0
    worst = np.zeros(sim.n_seeds)  # each seed's largest |e| of the final window, any output
    size = 0.0  # the reference's size: its largest |y^d| and its range (what a runaway exceeds)
    writer = run_dir.part("log", chunk)
    saved = run_dir.part("controller", chunk)
    schema = controller_schema(
        config.controller.reservoir_size, config.controller.tap_size, sim.layout.m, sim.layout.p
    )
    saved_steps: set[int] = set()

    def save(step: int, state: dict) -> None:
        if step not in saved_steps:
            saved.write(controller_table(sim.seeds, step, state, schema))
            saved_steps.add(step)

    def write(block: Block) -> float:
        t = time.perf_counter()
        writer.write(
            block_table(
                sim.seeds,
                block.k0,
                block.y_ref,
                block.signals,
                sim.layout,
                step_size,
                block.recorded,
            )
        )
        if block.snapshot is not None:
            save(block.k0 + block.n_steps, block.snapshot)
        return time.perf_counter() - t

    # the log is written in a background thread while the (GIL-free) kernel computes the next block;
    # at most one block waits, so memory stays at two blocks of one chunk
    pending: Future[float] | None = None
    failure: EsnFmuError | None = None
    try:
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="esn-fmu-writer") as pool:
            try:
                for block in sim.blocks(block_steps, snapshot_every=snapshot_every):
                    raise_pending()  # a Ctrl-C or SIGTERM that native code swallowed
                    if pending is not None:
                        write_s += pending.result()
                    pending = pool.submit(write, block)
                    lo = max(window_start - block.k0, 0)
                    if lo < block.n_steps:
                        y = block.signals[:, sim.layout.rows("y"), lo:]  # every output's
                        y_ref = block.y_ref[None, :, lo:]
                        err = np.abs(y_ref - y)
                        finite = np.isfinite(err)
                        abs_sums += np.where(finite, err, 0.0).sum(axis=(0, 2))  # per output
                        counts += finite.sum(axis=(0, 2))
                        worst = np.maximum(worst, np.where(finite, err, 0.0).max(axis=(1, 2)))
                    size = max(size, float(np.ptp(block.y_ref) + np.abs(block.y_ref).max()))
                    if progress is not None:
                        progress(sim.n_seeds * block.n_steps)
            except EsnFmuError as exc:  # the plant failed mid-run: keep the rows logged so far
                if isinstance(
                    exc, (ConfigError, DataError)
                ):  # bad input, or the disk: not the plant
                    raise
                failure = exc
            if pending is not None:
                write_s += pending.result()
    except BaseException:
        writer.abort()
        saved.abort()
        raise
    files["log"] = writer.commit()
    if sim.end_state is not None:  # every step ran: the state a continued run starts from
        save(sim.k, sim.end_state)
    if saved_steps:
        files["controller"] = saved.commit()
    else:
        saved.abort()
    table = sim.seed_table()
    files["seeds"] = run_dir.write_whole("seeds", chunk, seed_table_arrow(table))
    n_div = int(table["diverged_at"].notna().sum())
    ran_away = int(np.sum(worst > RUNAWAY * max(size, np.finfo(float).tiny)))
    record: dict[str, object] = {
        "seeds": [int(s) for s in sim.seeds],
        "status": "complete",
        "diverged": n_div,
        "ran_away": ran_away,
        "files": files,
        "pid": os.getpid(),
        "final_abs_error_sum": float(abs_sums.sum()),
        "final_count": int(counts.sum()),
        "write_s": write_s,
    }
    if sim.layout.p > 1:  # outputs in units of their own: summed apart
        record["final_abs_error_sums"] = [float(v) for v in abs_sums]
        record["final_counts"] = [int(v) for v in counts]
    if init is not None:
        record["warm_start"] = sim.warm_start
    if failure is not None:
        kept = f"steps {sim.k_start} to {sim.k - 1}" if sim.steps_done else "no step"
        record.update(
            status="failed",
            steps_logged=sim.steps_done,
            error=f"{failure}; the log keeps {kept} of seeds "
            f"{int(sim.seeds[0])}..{int(sim.seeds[-1])}",
        )
    return record

"""A run planned once: what it simulates and how it executes, checked before anything is locked,
deleted or written.

:class:`RunOptions` is how a run executes and where it writes (chunking, executor, workers,
isolation, storage, lock, snapshots, progress), validated on construction; :class:`RunPlan` is a
run resolved once from a config, its seeds, its output and its options: the reference cut to what
the run uses and its samples checked once, the seeds validated and split into chunks, the saved run
it continues (``init_from``), the output located.  :func:`esn_fmu.run` executes a plan
(:mod:`esn_fmu.runner`).
"""

from __future__ import annotations

import os
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import numpy as np

from .chunk import InitFrom, Progress
from .config import RunConfig
from .errors import ConfigError, DataError
from .logs import read_controllers, read_manifest, resolve_output
from .preflight import check_resources
from .randomness import validate_seeds
from .references import checked_values, reference_region, used_part
from .storage import Location, RunLock, locate

if TYPE_CHECKING:
    from .plants import Plant
    from .simulation import Engine

__all__ = ["EXECUTORS", "RunOptions", "RunPlan", "split_chunks"]

EXECUTORS = ("auto", "inprocess", "processes")
"""Where chunks run, by name (:mod:`esn_fmu.executors`); or any
:class:`concurrent.futures.Executor`."""


def split_chunks(seeds: np.ndarray, chunk_size: int) -> list[np.ndarray]:
    """``seeds`` in chunks of ``chunk_size`` (the last one shorter)."""
    if chunk_size < 1:
        raise ConfigError(f"chunk_size={chunk_size!r}: must be >= 1")
    return [seeds[i : i + chunk_size] for i in range(0, len(seeds), chunk_size)]


@dataclass(frozen=True, slots=True, kw_only=True)
class RunOptions:
    """How a run executes and where it writes, not what it simulates (:func:`esn_fmu.run`'s
    keywords of the same names); validated on construction."""

    overwrite: bool = False
    resume: bool = False
    chunk_size: int = 250
    block_steps: int = 1000
    engine: "Engine" = "auto"
    executor: "str | Executor" = "auto"
    workers: int | None = None
    isolate: bool | None = None
    storage_options: Mapping[str, Any] | None = None
    lock: bool = True
    snapshot_every: int | None = None
    progress: Progress | None = None

    def __post_init__(self) -> None:
        if self.resume and self.overwrite:
            raise ConfigError("--resume and --overwrite exclude each other")
        if self.snapshot_every is not None and (
            isinstance(self.snapshot_every, bool)
            or not isinstance(self.snapshot_every, int)
            or self.snapshot_every < 1
        ):
            raise ConfigError(
                f"snapshot_every={self.snapshot_every!r}: must be an integer >= 1 (steps between "
                "saved states)"
            )
        if isinstance(self.executor, str) and self.executor not in EXECUTORS:
            raise ConfigError(
                f"executor={self.executor!r}: choose one of {', '.join(EXECUTORS)} (or pass an "
                "Executor)"
            )
        if not isinstance(self.executor, (str, Executor)):
            raise ConfigError(
                f"executor={self.executor!r}: a name ({', '.join(EXECUTORS)}) or a "
                "concurrent.futures.Executor"
            )
        if self.workers is not None and (
            isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1
        ):
            raise ConfigError(f"workers={self.workers!r}: must be an integer >= 1")

    def in_workers(self, is_fmu: bool) -> bool:
        """Whether the chunks run in worker processes of their own: ``"processes"``,
        ``isolate=True``, or an FMU run left to ``auto`` (``isolate=False`` keeps an ``auto`` FMU
        run in this process)."""
        if self.executor == "processes":
            return True
        if self.isolate is not None:
            return self.isolate
        return self.executor == "auto" and is_fmu


@dataclass(frozen=True, slots=True)
class RunPlan:
    """A run resolved once (:meth:`make`), before anything is locked or written."""

    config: RunConfig
    """The run's config, its reference cut to the samples the run uses."""
    seeds: np.ndarray
    chunks: list[np.ndarray]
    out: Location
    options: RunOptions
    init: InitFrom | None
    """The saved run the controllers start from, if any."""
    k_start: int
    """The first step (a continued run goes on from the saved run's end)."""
    reference: np.ndarray
    """The reference's samples the run uses, checked finite."""
    step_size: float
    plant_factory: "Callable[[], Plant] | None" = None

    @classmethod
    def make(
        cls,
        config: RunConfig,
        seeds: Sequence[int] | np.ndarray | range,
        out: "str | os.PathLike[str] | Location",
        options: RunOptions,
        *,
        plant_factory: "Callable[[], Plant] | None" = None,
        init_from: "str | os.PathLike[str] | Location | None" = None,
        init_seed: int | None = None,
        step_size: float = 1.0,
    ) -> "RunPlan":
        """Check and resolve a run (a :class:`ConfigError` or :class:`OutputError` naming what
        is wrong): nothing is locked, deleted or written."""
        if plant_factory is not None and config.fmu is not None:
            raise ConfigError("give either plant_factory= or an FMU plant, not both")
        if plant_factory is not None and (
            options.isolate or options.executor not in ("auto", "inprocess")
        ):
            raise ConfigError(
                "plant_factory= runs in this process only; use executor='inprocess' without "
                "isolation"
            )
        seed_array = validate_seeds(seeds)
        config = config.with_absolute_paths()  # run.json names the FMU wherever it is read
        init = _resolve_init(init_from, init_seed, config, seed_array, options.storage_options)
        k_start = 0 if init is None or init.seed is not None else init.step
        used = k_start + config.steps + config.controller.tap_size
        config = replace(config, reference=used_part(config.reference, used))
        check_resources(
            config,
            len(seed_array),
            chunk_size=options.chunk_size,
            block_steps=options.block_steps,
        )
        reference = checked_values(config.reference, used)
        if plant_factory is None:  # a plant object's own signals are checked when it is made
            layout = config.signals()
            layout.check_loop(reference, config.controller)
        chunks = split_chunks(seed_array, options.chunk_size)
        if out is None or not isinstance(out, (str, os.PathLike, Location)):
            raise ConfigError(f"out={out!r}: give the run directory to write, a path or a URI")
        # links resolved and the path made absolute (or the store opened), before anything is
        # locked or deleted
        location = resolve_output(out, options.storage_options)
        if init is not None and location.holds(init.location):
            raise ConfigError(
                f"--out {location.display()!r}: this run reads its controllers from "
                f"{init.location.display()!r} (--init-from), and a run never writes over what it "
                "reads: choose another --out"
            )
        return cls(
            config,
            seed_array,
            chunks,
            location,
            options,
            init,
            k_start,
            reference,
            step_size,
            plant_factory,
        )

    @property
    def region(self) -> tuple[float, float] | None:
        """:func:`reference_region` of the run."""
        return reference_region(self.config, self.reference)

    @property
    def largest_chunk(self) -> int:
        return max(len(c) for c in self.chunks)


_CHECK_BATCH = 250
"""Seeds whose saved controllers are read at once to check them before a run is written."""


def _resolve_init(
    init_from: Any,
    init_seed: int | None,
    config: RunConfig,
    seeds: np.ndarray,
    storage_options: Mapping[str, Any] | None,
) -> InitFrom | None:
    """Check a run's ``init_from`` / ``init_seed`` before anything is written: a saved run with
    controllers of this config's dimensions and the seeds asked for (a :class:`ConfigError`
    naming what is wrong)."""
    if init_from is None:
        if init_seed is not None:
            raise ConfigError(
                "init_seed (--init-seed) starts from a saved run's seed: give the run with "
                "init_from (--init-from)"
            )
        return None
    if init_seed is not None and (isinstance(init_seed, bool) or not isinstance(init_seed, int)):
        raise ConfigError(f"init_seed={init_seed!r}: must be a seed (an integer) of the saved run")
    location = locate(init_from, storage_options)
    try:  # the advice is for the saved run, not for this one's --out
        manifest = read_manifest(location, recover="it cannot be continued; run that run again")
    except DataError as exc:
        raise ConfigError(f"--init-from: {exc}") from None
    writer = RunLock(location.path).holder() if location.is_local else None
    if writer is not None:
        raise ConfigError(
            f"--init-from {location.display()!r} is in use by pid {writer} (a run still writing "
            "it): continue it once that run has finished"
        )
    if manifest.get("status") != "complete":
        raise ConfigError(
            f"--init-from {location.display()!r}: the run is {manifest.get('status')}, not "
            "complete; finish it with --resume first"
        )
    if not any("controller" in (r.get("files") or {}) for r in manifest["parts"].values()):
        raise ConfigError(
            f"--init-from {location.display()!r}: the run saved no controller state (written by an "
            "esn-fmu that did not save it): run it again"
        )
    saved, ours = manifest["config"].get("controller") or {}, config.controller
    for name in ("reservoir_size", "tap_size"):
        if saved.get(name) != getattr(ours, name):
            raise ConfigError(
                f"--init-from: the saved controllers have {name}={saved.get(name)}, this config "
                f"has {getattr(ours, name)}: continue them with the same {name}"
            )
    have = set(manifest["seeds"])
    wanted = [init_seed] if init_seed is not None else [int(s) for s in seeds]
    missing = [s for s in wanted if s not in have]
    if missing:
        raise ConfigError(
            f"--init-from {location.display()!r}: seed(s) {missing[:5]} are not in the saved run "
            f"(it has {len(have)} seeds, {min(have)}..{max(have)})"
            + ("" if init_seed is not None else "; --init-seed S starts every seed from seed S")
        )
    step = int(manifest.get("end_step", manifest["config"].get("steps", 0)))
    for at in range(0, len(wanted), _CHECK_BATCH):  # read as the chunks will, checked now
        read_controllers(location, wanted[at : at + _CHECK_BATCH], step=step)
    return InitFrom(
        location,
        step,
        init_seed,
        run_id=manifest.get("run_id"),
        saved_plant=(
            manifest["config"].get("plant"),
            (manifest.get("fmu_provenance") or {}).get("sha256"),
        ),
    )

"""Batch runs to Parquet: seeds split into chunks, each chunk simulated and written as it goes.

Memory is bounded by the chunk size and the block length, never by the number
of seeds or steps.  A chunk is a pure function of (config, its seeds), so the
result for a seed does not depend on the chunking.
"""

from __future__ import annotations

import json
import math
import logging
import time
from concurrent.futures import Executor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, NamedTuple, Sequence

import numpy as np

from ._version import __version__
from .chunk import RUNAWAY, Progress, summary_window
from .commissioning import Commissioned, actuator_spans, commissioned
from .config import RunConfig
from .errors import ConfigError, EsnFmuError, OutputError, RunError
from .logs import (
    TABLES,
    RunDirectory,
    arrow_type,
    check_part,
    identification_table,
    log_schema,
    prepare_output,
    own_names,
    read_manifest,
    remove_temporaries,
)
from .plan import RunOptions, RunPlan
from .plants import Plant, describe, open_plant, require_plant
from .references import checked_values, is_normalised, reference_region
from .tempfiles import sweep_orphans
from .scaling import Scaling, declaration_warnings
from .signals import SignalLayout
from .simulation import Engine
from .storage import Location

if TYPE_CHECKING:
    from .fmu import FmuPlant, FmuPlantConfig

__all__ = ["RunSummary", "run", "declaration_problems"]

logger = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class RunSummary:
    """What a finished run reports: sizes, divergences and the final mean absolute tracking
    error."""

    out: Path | str
    """The run directory: a local path, or the object store's URI."""
    n_seeds: int
    steps: int
    n_diverged: int
    final_mean_abs_error: float
    elapsed_s: float
    write_s: float = 0.0
    """Seconds spent building and writing Parquet tables (a part of ``elapsed_s``)."""
    n_ran_away: int = 0
    """Seeds whose final error stayed finite but beyond :data:`esn_fmu.chunk.RUNAWAY` times the
    reference's size: never a controlled loop."""
    final_by_output: dict[str, float] | None = None
    """Several outputs: each output's final mean absolute error, in its own unit (the
    ``final_mean_abs_error`` over all of them mixes units)."""

    def line(self, config: RunConfig, plant: str | None = None) -> str:
        """The one-line summary the CLI prints (``plant`` names the plant instead of
        ``config.plant``)."""
        ran_away = (
            f"{self.n_ran_away} ran away (|e| beyond {RUNAWAY:g}x the reference), "
            if self.n_ran_away
            else ""
        )
        if self.final_by_output is None:
            final = f"final mean |e| = {self.final_mean_abs_error:.4g}"
        else:
            final = "final mean |e| " + ", ".join(
                f"{name} {value:.4g}" for name, value in self.final_by_output.items()
            )
        return (
            f"{config.method.value} on {plant or config.plant.name} / {config.reference.name}: "
            f"{self.n_seeds} seeds x {self.steps} steps, {self.n_diverged} diverged, "
            f"{ran_away}{final} (last {summary_window(self.steps)} steps) -> {self.out} "
            f"({self.elapsed_s:.1f} s)"
        )


class _Found(NamedTuple):
    """What probing an FMU tells the coordinator, before anything is written."""

    config: "FmuPlantConfig"
    """With the FMU's default experiment, declared limits and scaling filled in."""
    provenance: dict
    """File name, sha256, version, token, tool, interface."""
    record: list[dict[str, str]]
    problems: list[str]
    """What misleads in the FMU's declared output range (:func:`declaration_problems`)."""
    scaling: Scaling
    basis: dict[str, Any]
    """How the output's map was chosen (:attr:`esn_fmu.fmu.resolution.Resolution.basis`)."""
    identification: dict[str, np.ndarray] | None
    commissioned: "Commissioned | None" = None
    """The run's config as commissioning left it and what it found (:mod:`.commissioning`)."""


@dataclass(frozen=True)
class _ProbeTask:
    """What probing a run's FMU needs (and no more: it travels to a worker process): the config,
    a seed, the largest chunk, the reference's samples."""

    config: RunConfig
    seeds: np.ndarray
    largest_chunk: int
    reference: np.ndarray
    parsed: Any = None
    """The coordinator's model description (:func:`_worker_description`): a worker probing the
    FMU does not parse it again."""

    @classmethod
    def of(cls, plan: RunPlan, parsed: Any = None) -> "_ProbeTask":
        return cls(plan.config, plan.seeds[:1], plan.largest_chunk, plan.reference, parsed)

    def probe(self, archive: Any) -> _Found:
        """Make one instance of the run's FMU: map its variables, load its binary, scale its
        signals (``--scaling identify``/``visited`` run their excitation here, once), instantiate
        and initialise it."""
        config = self.config
        region = reference_region(config, self.reference)
        probe = open_plant(config.fmu, archive, region=region)
        try:
            probe.check_batch_size(self.largest_chunk)
            basis, identification = probe.resolution.basis, probe.resolution.identification
            done = commissioned(config, probe, region)
            if done.found is not None:  # the plant as the commissioned config has it
                probe.close()
                probe = open_plant(done.config.fmu, archive, region=region)
            probe.reset(seeds=self.seeds)
            return _Found(
                probe.config,
                archive.provenance(probe.interface_name),
                _record_columns(probe),
                declaration_problems(
                    replace(config, plant=probe.config),
                    probe,
                    self.reference,
                    width=probe.config.scaling == "declared",  # else the map is not the range
                ),
                probe.scaling(),
                basis,
                identification,
                done,
            )
        finally:
            probe.close()

    def __call__(self) -> _Found:
        """The probe in a worker process of its own, on its own copy of the FMU."""
        from .fmu import open_archive

        with open_archive(self.config.fmu.path, self.parsed) as archive:
            return self.probe(archive)


def _probe_excites(plan: RunPlan, archive: Any) -> bool:
    """Whether probing the run's FMU steps it (commissioning's experiment; an open-loop
    excitation: ``identify``, and ``visited`` for a reference on the normalised range), so an
    isolated run probes it in a worker process (one process start, about a second; making and
    initialising one instance alone is left in this process, as before)."""
    fmu = plan.config.fmu
    if fmu.commissioning == "on" or (fmu.commissioning == "auto" and _ranged(fmu, archive)):
        return True
    if fmu.is_scaled:
        return False
    return fmu.scaling == "identify" or (fmu.scaling == "visited" and plan.region is None)


def _ranged(fmu: "FmuPlantConfig", archive: Any) -> bool:
    """Whether every input of ``fmu`` has a range, given or declared (what ``auto``
    commissions); an input it cannot name is left to the probe to refuse."""
    from .fmu.resolution import signal_variables, with_declared_range

    try:
        ranged = with_declared_range(
            fmu, archive.name, signal_variables(archive, fmu.inputs, "input")
        )
    except ConfigError:
        return True  # the probe says what is wrong, in a worker process of its own
    return None not in actuator_spans(ranged)


def _probe_fmu(plan: RunPlan) -> tuple[Any, _Found]:
    """Open the run's FMU and probe it (:meth:`_ProbeTask.probe`), so a bad FMU is refused
    before anything is written; in a worker process when the probe steps it and the run is
    isolated, so an FMU that crashes there ends the worker, not this coordinator.  The opened
    archive (what the chunks are given) and what the probe found."""
    from .executors import run_isolated
    from .fmu import open_archive

    options = plan.options
    archive = open_archive(plan.config.fmu.path)
    try:
        isolated = _probe_excites(plan, archive) and (
            options.in_workers(True) or not isinstance(options.executor, str)
        )
        if isolated:
            task = _ProbeTask.of(plan, _worker_description(archive, plan.config.fmu))
            found = run_isolated(task, f"FMU {archive.name}: opening, initialising and scaling it")
        else:
            found = _ProbeTask.of(plan).probe(archive)
    except BaseException:
        archive.close()
        raise
    return archive, found


def _worker_description(archive: Any, fmu: "FmuPlantConfig") -> Any:
    """What a worker process needs of ``archive``'s model description for a run of ``fmu``
    (:func:`esn_fmu.fmu.archive.parsed_description`), parsed here once; ``None`` if ``fmu``
    names a variable the FMU lacks (the worker then reads the whole description, to refuse the
    name with its close matches)."""
    from .fmu.archive import parsed_description

    if not hasattr(archive, "model_description"):  # an SSP system: each worker reads its own
        return None
    names = [*fmu.inputs, *fmu.outputs, *(n for n, _ in fmu.parameters), *fmu.record]
    known = {v.name for v in archive.model_description.modelVariables}
    if any(name not in known and name.split("[", 1)[0] not in known for name in names):
        return None
    return parsed_description(archive, names)


def declaration_problems(
    config: RunConfig, plant: "FmuPlant", values: np.ndarray | None = None, *, width: bool = True
) -> list[str]:
    """What misleads in the FMU's declared output range for this run's reference: the reference
    leaves it, or (``width``) it is far wider than the region the reference visits from the
    output the plant rests at (:func:`esn_fmu.scaling.declaration_warnings`); ``run`` logs each
    as a warning (the width only when it scales by the declaration, ``--scaling declared``),
    ``inspect`` prints them.  ``values``: the reference's samples, when already checked."""
    names = config.fmu.outputs
    signals = plant.resolution
    ranges = [signals.output_range(j) for j in range(len(names))]
    if all(r is None for r in ranges):
        return []
    if values is None:
        values = checked_values(config.reference, config.steps + config.controller.tap_size)
    if is_normalised(config.reference):
        values = plant.scaling().reference_to_plant(values)
    problems = []
    for j, (name, output_range) in enumerate(zip(names, ranges)):
        if output_range is None:
            continue
        low, high = (None if math.isinf(x) else x for x in output_range)
        problems += declaration_warnings(
            name,
            (low, high),
            values[j],
            signals.rest_output(j),
            signals.output_unit(j),
            width=width,
        )
    return problems


def _damaged_chunks(run_dir: RunDirectory) -> set[int]:
    """Chunks recorded complete whose parts are missing, truncated or changed (``--resume``
    re-runs them)."""
    bad = set()
    for chunk, record in sorted(run_dir.manifest["parts"].items()):
        if record.get("status") != "complete":
            continue
        for table in TABLES:
            problem = check_part(
                run_dir.location, table, chunk, record, content=True, manifest=run_dir.manifest
            )
            if problem is not None:
                logger.warning("--resume: chunk %d: %s; running it again", int(chunk), problem)
                bad.add(int(chunk))
                break
    return bad


def _record_columns(plant: Plant) -> list[dict[str, str]]:
    """The recorded variables' columns of the log, as ``run.json`` lists them."""
    return [
        {"name": name, "type": str(arrow_type(dtype))}
        for name, dtype in plant.record_schema.items()
    ]


def _describe_factory(
    plant_factory: Callable[[], Plant],
) -> tuple[dict, list[dict[str, str]], SignalLayout]:
    """What a ``plant_factory`` makes, by its own ``describe()``, its recorded columns and its
    signals (one plant is made and closed for it)."""
    plant = require_plant(plant_factory())
    try:
        return describe(plant), _record_columns(plant), plant.signals()
    finally:
        plant.close()


def config_record(config: RunConfig, plant_description: dict | None = None) -> dict:
    """The config as ``run.json`` (and every part's metadata) records it: a ``plant_factory``
    run's plant is the plant that ran (``{"object": its describe()}``), never the config's
    default."""
    record = config.to_dict()
    if plant_description is not None:
        record["plant"] = {"object": plant_description}
    return record


def _as_written_now(record: dict) -> dict:
    """A run.json config as this version writes it (an earlier version's spellings, such as an
    FMU's ``input``, renamed); as it is if it is not a config this version reads."""
    try:
        return RunConfig.from_dict(record).to_dict()
    except (ConfigError, TypeError, ValueError):
        return record


def _check_resumable(
    manifest: dict, config: dict, seeds: np.ndarray, chunk_size: int, provenance: dict | None
) -> None:
    before = (manifest.get("fmu_provenance") or {}).get("sha256")
    if provenance is not None and before is not None and before != provenance["sha256"]:
        raise ConfigError(
            f"--resume: the FMU {provenance['file']} is not the file this run used "
            f"(sha256 {provenance['sha256'][:12]}... now, {before[:12]}... then); resume with the "
            "same FMU file, or start a new run"
        )
    manifest = {**manifest, "config": _as_written_now(manifest.get("config", {}))}
    if manifest.get("config", {}).get("plant") != config["plant"]:
        raise ConfigError(
            "--resume: the run in this directory ran another plant "
            f"({json.dumps(manifest.get('config', {}).get('plant'))[:200]}); resume with the same "
            "plant, "
            "or start a new run"
        )
    expected = {"config": config, "seeds": [int(s) for s in seeds], "chunk_size": chunk_size}
    for key, value in expected.items():
        if manifest.get(key) != value:
            raise ConfigError(
                f"--resume: the run in this directory has a different {key}; "
                "resume with the same settings, or start a new run"
            )


def run(
    config: RunConfig,
    seeds: Sequence[int] | np.ndarray | range,
    out: "str | Path | Location",
    *,
    overwrite: bool = False,
    resume: bool = False,
    chunk_size: int = 250,
    block_steps: int = 1000,
    plant_factory: Callable[[], Plant] | None = None,
    engine: Engine = "auto",
    step_size: float = 1.0,
    progress: Progress | None = None,
    executor: "str | Executor" = "auto",
    workers: int | None = None,
    isolate: bool | None = None,
    storage_options: Mapping[str, Any] | None = None,
    lock: bool = True,
    init_from: "str | Path | Location | None" = None,
    init_seed: int | None = None,
    snapshot_every: int | None = None,
) -> RunSummary:
    """Run ``config`` for every seed and write the Parquet dataset at ``out``.

    Parameters
    ----------
    config
        What to simulate.
    seeds
        Distinct integers >= 0 (the paper uses 1,000).
    out
        A new directory (or an existing run with ``overwrite=True`` or ``resume=True``): a local
        path, ``file://``, or an object store's URI (``s3://bucket/runs/r1``, ``gs://...``, any
        fsspec filesystem, :mod:`esn_fmu.storage`), where every worker writes its parts straight.
    resume
        Finish an interrupted run in ``out``: only chunks not recorded as complete
        are run again (the settings must be the same).
    chunk_size
        Seeds per chunk (one Parquet part each, written atomically).
    block_steps
        Steps per row group; bounds memory with ``chunk_size``.
    plant_factory
        Makes a fresh plant object per chunk (in-process only), instead of ``config.plant``.  The
        plant must follow the whole plant protocol (:mod:`esn_fmu.protocol`; subclass
        :class:`esn_fmu.PlantBase`); ``run.json`` records its ``describe()`` as the plant that
        ran, and ``resume`` refuses a factory whose plant describes itself otherwise.
        An FMU plant is checked (a first instance is made) before anything is
        written, and its step size is ``step_size``.
    step_size
        Communication step ``h``; the log's ``t`` column is ``k * h``.
    progress
        Called with the number of seed-steps completed (per block in-process, per chunk otherwise).
    executor, workers, isolate
        Where chunks run (:mod:`esn_fmu.executors`): ``"inprocess"``, ``"processes"`` (``workers``
        local processes), any ``concurrent.futures.Executor`` (for example a Dask client's), or
        ``"auto"``.  ``"processes"`` and ``isolate=True`` run every chunk in a fresh worker process
        of its own (:mod:`esn_fmu.worker`), so a crashing FMU fails only its chunk; that is the
        default of every FMU run (``isolate=False`` turns it off).  Results do not depend on any of
        these.  On an executor the FMU travels as bytes (once per Dask worker), so its workers need
        not see this machine's files; their parts go to ``out``, which they must reach (an object
        store, or a shared filesystem).
    storage_options
        For an object store ``out``: what fsspec opens it with (pandas' convention, e.g.
        ``{"endpoint_url": ...}``); credentials also come from the standard environment.
    lock
        Take the run's lock (one writer per run).  On a store without a conditional write esn-fmu
        uses (:data:`esn_fmu.storage.LOCKING_PROTOCOLS`) a run is refused unless ``lock=False``.
    init_from
        A saved run (every run saves each seed's controller at its end,
        :func:`esn_fmu.read_controller`) to continue: each seed goes on from where it stopped for
        ``config.steps`` more steps, with its controller, step index, reference, noise stream and (a
        built-in plant's) plant state, so a run of ``2 n`` steps equals one of ``n`` continued for
        ``n``, bit for bit.  A plant that cannot hand its state over (an FMU) restarts from rest,
        and the controller's histories with it (``run.json`` says ``warm_start``).
    init_seed
        With ``init_from``: start every seed of this run from seed ``init_seed``'s saved controller
        at step 0 (a trained controller given to new seeds, which keep their own noise; the plant
        starts from rest).
    snapshot_every
        Also save every seed's controller after each multiple of this many steps
        (``read_controller(run, seed, step=K)``; a run can be continued from any of them only at its
        end, where the plant's state is saved too).

    Examples
    --------
    >>> import tempfile, esn_fmu
    >>> from esn_fmu.logs import read_log
    >>> out = Path(tempfile.mkdtemp()) / "demo"
    >>> summary = run(RunConfig(method="fb", steps=100), range(3), out)
    >>> read_log(out, seeds=[1], steps=(0, 5)).shape
    (5, 10)
    """
    started = time.perf_counter()
    sweep_orphans()  # what killed runs left in the temporary directory
    options = RunOptions(
        overwrite=overwrite,
        resume=resume,
        chunk_size=chunk_size,
        block_steps=block_steps,
        engine=engine,
        executor=executor,
        workers=workers,
        isolate=isolate,
        storage_options=storage_options,
        lock=lock,
        snapshot_every=snapshot_every,
        progress=progress,
    )
    plan = RunPlan.make(
        config,
        seeds,
        out,
        options,
        plant_factory=plant_factory,
        init_from=init_from,
        init_seed=init_seed,
        step_size=step_size,
    )
    return _execute(plan, started)


class _Described(NamedTuple):
    """What a run's plant says of itself before anything is written: a ``plant_factory``
    plant's ``describe()`` (``None`` for the config's plant), its recorded columns and its
    signal layout."""

    description: dict | None
    record: list[dict[str, str]]
    layout: SignalLayout


def _execute(plan: RunPlan, started: float) -> RunSummary:
    """Run a planned run: lock its output (one writer, from before --overwrite deletes), probe
    its plant, open its directory, run its chunks and sum them up."""
    described = (
        _Described(*_describe_factory(plan.plant_factory))
        if plan.plant_factory is not None
        else _Described(None, [], plan.config.signals())
    )
    options = plan.options
    with plan.out.lock(enabled=options.lock) as held:
        path = prepare_output(plan.out, overwrite=options.overwrite, resume=options.resume)
        existing = read_manifest(path) if options.resume else None
        plan, archive, probe, record = _with_plant(plan, described.record, described.layout)
        run_dir = None
        try:
            run_dir = _open_run(
                plan, path, existing, probe, record, described.description, described.layout
            )
            failures = _run_chunks(plan, path, run_dir, existing, archive)
        except BaseException as exc:
            _fail(run_dir, path, exc, new=existing is None)
            raise
        finally:
            if archive is not None:
                archive.close()
        return _finish(plan, run_dir, failures, held, started, described.description)


def _with_plant(
    plan: RunPlan, factory_record: list[dict[str, str]], layout: SignalLayout
) -> tuple[RunPlan, Any, _Found | None, list[dict[str, str]]]:
    """The plan with its FMU probed (its default experiment and scaling filled in), the opened
    archive, what the probe found and the recorded columns; the columns checked against the
    log's own before anything is written."""
    archive = probe = None
    record = factory_record
    if plan.config.fmu is not None:
        archive, probe = _probe_fmu(plan)
        fmu = probe.config
        config = replace(plan.config, plant=fmu)
        if probe.commissioned is not None:
            config = replace(probe.commissioned.config, plant=fmu)
            probe.commissioned.log()
        plan = replace(plan, config=config, step_size=fmu.step_size)
        record = probe.record
        for problem in probe.problems:
            logger.warning("%s", problem)
    if plan.init is not None and plan.plant_factory is None:  # a plant object is the user's
        sha256 = None if probe is None or probe.provenance is None else probe.provenance["sha256"]
        plan = replace(plan, init=plan.init.on_plant(config_record(plan.config)["plant"], sha256))
    try:
        log_schema(record, layout)  # recorded columns must not shadow the log's own
    except BaseException:
        if archive is not None:
            archive.close()
        raise
    return plan, archive, probe, record


def _open_run(
    plan: RunPlan,
    path: Location,
    existing: dict | None,
    probe: _Found | None,
    record: list[dict[str, str]],
    plant_description: dict | None,
    layout: SignalLayout,
) -> RunDirectory:
    """The run directory: a new one with its manifest (and the identification's part), or the
    run to resume, checked to be this run."""
    config = plan.config
    recorded_config = config_record(config, plant_description)
    provenance = None if probe is None else probe.provenance
    if existing is not None:
        _check_resumable(existing, recorded_config, plan.seeds, plan.options.chunk_size, provenance)
        if existing.get("init_from") != (None if plan.init is None else plan.init.record()):
            raise ConfigError(
                "--resume: the run in this directory started from another saved run "
                "(init_from); resume with the same --init-from / --init-seed"
            )
        run_dir = RunDirectory.open(path)
        run_dir.manifest["status"] = "running"
        run_dir.save()
        return run_dir
    manifest = {
        "version": __version__,
        "config": recorded_config,
        "seeds": [int(s) for s in plan.seeds],
        "chunk_size": plan.options.chunk_size,
        "n_chunks": len(plan.chunks),
        "step_size": plan.step_size,
        "fmu_provenance": provenance,
        "record": record,
        "signals": layout.record(),
        "end_step": plan.k_start + config.steps,
    }
    if plan.init is not None:
        manifest["init_from"] = plan.init.record()
    done = None if probe is None else probe.commissioned
    if done is not None and done.found is not None:
        manifest["commissioning"] = done.found.record()
    elif done is not None and done.skipped is not None:
        manifest["commissioning"] = {"skipped": done.skipped}
    if probe is not None:
        manifest["scaling"] = {
            "mode": config.fmu.scaling,
            **probe.scaling.record(config.controller.noise_std),
            "basis": probe.basis,
        }
    run_dir = RunDirectory.create(path, manifest, overwrite=plan.options.overwrite)
    if probe is not None and probe.identification is not None:
        table = identification_table(probe.identification, config.fmu.start_time, plan.step_size)
        run_dir.manifest["identify"] = run_dir.write_whole("identify", 0, table)
        run_dir.save()
    return run_dir


def _run_chunks(
    plan: RunPlan, path: Location, run_dir: RunDirectory, existing: dict | None, archive: Any
) -> list[str]:
    """Run the chunks not yet complete (on resume, those damaged too); the failures' messages."""
    from .executors import ChunkTask, execute

    parts = run_dir.manifest["parts"]
    done = {int(c) for c, rec in parts.items() if rec.get("status") == "complete"}
    if existing is not None:
        done -= _damaged_chunks(run_dir)
    for_parts = run_dir.for_parts()
    options = plan.options
    if done and options.progress is not None:  # a resumed run's progress starts where it stopped
        options.progress(sum(len(plan.chunks[c]) for c in done) * plan.config.steps)
    description = None
    if archive is not None:  # parsed here once; the workers open the FMU without parsing it
        description = _worker_description(archive, plan.config.fmu)
    tasks = [
        ChunkTask(
            config=plan.config,
            seeds=chunk_seeds,
            chunk=i,
            path=path,
            manifest=for_parts,
            block_steps=options.block_steps,
            engine=options.engine,
            step_size=plan.step_size,
            init=plan.init,
            snapshot_every=options.snapshot_every,
            description=description,
        )
        for i, chunk_seeds in enumerate(plan.chunks)
        if i not in done
    ]
    return execute(
        tasks,
        run_dir,
        options,
        plant_factory=plan.plant_factory,
        archive=archive,
    )


def _fail(run_dir: RunDirectory | None, path: Location, exc: BaseException, *, new: bool) -> None:
    """A run that stopped once it had written: its manifest marked incomplete and its temporary
    files removed; an output failure then is not bad input (:class:`RunError`).  A new run
    refused (a :class:`ConfigError`) before any chunk completed leaves nothing behind."""
    if run_dir is None:  # stopped while the run directory was being made: no half-written file
        if not isinstance(exc, ConfigError) and path.is_local and path.exists():
            remove_temporaries(path)
        return
    parts = run_dir.manifest["parts"].values()
    if new and isinstance(exc, ConfigError) and not any(r.get("status") for r in parts):
        path.remove(own_names(path))  # a refusal writes nothing
        return
    try:
        run_dir.finish("incomplete", error=f"{type(exc).__name__}: {exc}")
    except EsnFmuError as also:  # the store that failed the run may not take the manifest either
        logger.warning("the run's manifest could not be marked incomplete: %s", also)
    finally:  # however the run ended (an error, Ctrl-C, SIGTERM): no half-written file
        remove_temporaries(path)
    if isinstance(exc, OutputError):
        raise RunError(
            f"{exc} (the run had started: what it wrote is kept; 'esn-fmu run --resume' with the "
            "same settings finishes it)"
        ) from exc


def _finish(
    plan: RunPlan,
    run_dir: RunDirectory,
    failures: list[str],
    held: Any,
    started: float,
    plant_description: dict | None,
) -> RunSummary:
    """Sum the chunks up, mark the run complete (or incomplete, with a :class:`RunError`)."""
    records = list(run_dir.manifest["parts"].values())
    count = sum(r.get("final_count", 0) for r in records)
    outputs = plan.config.signals().outputs if plant_description is None else ()
    by_output = None
    if len(outputs) > 1:
        sums = np.sum([r.get("final_abs_error_sums", [0.0] * len(outputs)) for r in records], 0)
        counts = np.sum([r.get("final_counts", [0] * len(outputs)) for r in records], 0)
        by_output = {
            name: float(s / c) if c else float("nan") for name, s, c in zip(outputs, sums, counts)
        }
    summary = RunSummary(
        out=run_dir.path,
        n_seeds=len(plan.seeds),
        steps=plan.config.steps,
        n_diverged=sum(r.get("diverged", 0) for r in records),
        n_ran_away=sum(r.get("ran_away", 0) for r in records),
        final_mean_abs_error=(sum(r.get("final_abs_error_sum", 0.0) for r in records) / count)
        if count
        else float("nan"),
        elapsed_s=time.perf_counter() - started,
        write_s=sum(r.get("write_s", 0.0) for r in records),
        final_by_output=by_output,
    )
    if failures:
        run_dir.finish("incomplete", error="; ".join(failures), n_diverged=summary.n_diverged)
        n_chunks = len(plan.chunks)
        not_run = n_chunks - len(run_dir.manifest["parts"])
        kept = len(run_dir.manifest["parts"]) - len(failures)
        raise RunError(
            f"{len(failures)} of {n_chunks} chunks failed"
            + (
                f" and {not_run} did not run (in this process, a failing plant stops the run)"
                if not_run
                else ""
            )
            + f" ({kept} complete are kept; --resume runs the rest): "
            + "; ".join(failures)
        )
    held.check()  # the lock is still this run's: no other writer took the run over meanwhile
    if plan.init is not None:
        run_dir.manifest["warm_start"] = any(r.get("warm_start") for r in records)
    run_dir.manifest.pop("error", None)  # what stopped it before a --resume finished it
    if by_output is not None:
        run_dir.manifest["final_mean_abs_error_by_output"] = by_output
    run_dir.finish(
        "complete",
        n_diverged=summary.n_diverged,
        n_ran_away=summary.n_ran_away,
        final_mean_abs_error=summary.final_mean_abs_error,
        elapsed_s=summary.elapsed_s,
        write_s=summary.write_s,
    )
    name = None
    if plant_description is not None:
        name = str(plant_description.get("name") or plant_description.get("class") or "a plant")
    logger.info(summary.line(plan.config, plant=name))
    return summary

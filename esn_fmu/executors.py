"""Where the chunks of a run execute: in-process, local processes, any executor (Dask), or isolated.

A chunk is a pure function of (config, its seeds) that writes its own Parquet
parts atomically; the coordinating process alone records finished chunks in the
manifest.  So results are the same whatever runs them, a killed run loses only
the chunks that were running, and ``--resume`` runs only the missing ones.

* ``"inprocess"``: one chunk after the other in this process (the compiled
  kernel already uses every core); a plant failure stops the run.
* ``"processes"``: a :class:`concurrent.futures.ProcessPoolExecutor` (spawned
  workers, one numba thread each).
* any :class:`concurrent.futures.Executor`, e.g. ``distributed.Client(...).get_executor()``.
* isolated: every chunk in a fresh process of its own, so native code that
  crashes (a segfaulting FMU) ends only its chunk; the error names the FMU, the
  signal and the step it was in.  The default for FMU runs of several chunks.
"""

from __future__ import annotations

import ctypes
import logging
import multiprocessing
import multiprocessing.connection
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from .config import RunConfig
from .errors import ConfigError
from .chunk import run_chunk
from .logs import RunDirectory, remove_temporaries
from .plants import open_plant

if TYPE_CHECKING:
    from .fmu import FmuArchive, FmuPlantConfig
    from .plants import Plant

__all__ = ["ChunkTask", "check_execution", "execute", "run_task", "EXECUTORS"]

logger = logging.getLogger(__name__)

EXECUTORS = ("auto", "inprocess", "processes")


@dataclass(frozen=True)
class ChunkTask:
    """Everything a worker needs to simulate and write one chunk (picklable)."""

    config: RunConfig
    seeds: np.ndarray
    chunk: int
    path: Path
    manifest: dict
    block_steps: int
    engine: str
    step_size: float
    fmu: "FmuPlantConfig | None"

    def describe(self) -> str:
        return f"chunk {self.chunk} (seeds {int(self.seeds[0])}..{int(self.seeds[-1])})"


def run_task(task: ChunkTask, *, threads: int | None = None, plant: "Plant | None" = None,
             progress: Callable[[int], None] | None = None, step_counter: Any = None) -> dict[str, object]:
    """Simulate ``task``'s chunk and commit its parts; returns the chunk's manifest record."""
    if threads is not None:
        import numba

        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    if plant is None and task.fmu is not None:
        plant = open_plant(task.fmu)
        plant.step_counter = step_counter  # type: ignore[attr-defined]
    return run_chunk(task.config, task.seeds, task.chunk, RunDirectory(task.path, task.manifest),
                     block_steps=task.block_steps, plant=plant, engine=task.engine,  # type: ignore[arg-type]
                     step_size=task.step_size, progress=progress)


def _pool_task(task: ChunkTask) -> dict[str, object]:
    return run_task(task, threads=1)


def check_execution(executor: "str | Executor", workers: int | None, isolate: bool | None,
                    plant_factory: Callable[[], "Plant"] | None) -> None:
    """Refuse an unknown executor, a bad worker count or a combination that cannot work (before any writing)."""
    if isinstance(executor, str) and executor not in EXECUTORS:
        raise ConfigError(f"executor={executor!r}: choose one of {', '.join(EXECUTORS)} (or pass an Executor)")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers={workers!r}: must be an integer >= 1")
    if plant_factory is not None and (isolate or executor not in ("auto", "inprocess")):
        raise ConfigError("plant_factory= runs in this process only; use executor='inprocess' without isolation")


def execute(tasks: list[ChunkTask], run_dir: RunDirectory, *, executor: "str | Executor" = "auto",
            workers: int | None = None, isolate: bool | None = None,
            progress: Callable[[int], None] | None = None, plant_factory: Callable[[], "Plant"] | None = None,
            archive: "FmuArchive | None" = None) -> list[str]:
    """Run ``tasks``, record each finished chunk in the manifest, and return the failures' messages."""
    check_execution(executor, workers, isolate, plant_factory)
    if not tasks:
        return []
    if isolate is None:  # an FMU may crash its process: then only its chunk fails, with a message
        isolate = tasks[0].fmu is not None and executor in ("auto",)
    if isolate:
        return _run_isolated(tasks, run_dir, workers or os.cpu_count() or 1, progress)
    if executor in ("auto", "inprocess"):
        return _run_in_process(tasks, run_dir, progress, plant_factory, archive)
    own = isinstance(executor, str)
    pool: Executor = ProcessPoolExecutor(max_workers=workers or os.cpu_count(),
                                         mp_context=multiprocessing.get_context("spawn"),
                                         initializer=die_with_parent, initargs=(os.getpid(),)) if own else executor
    failures: list[str] = []
    try:
        futures = {pool.submit(_pool_task, task): task for task in tasks}
        for future in as_completed(futures):
            task = futures[future]
            try:
                record = future.result()
            except Exception as exc:  # the worker died or raised: this chunk failed, the others go on
                failures.append(f"{task.describe()}: {type(exc).__name__}: {exc}")
                run_dir.mark_part(task.chunk, {"seeds": task.seeds.tolist(), "status": "crashed",
                                               "error": failures[-1]})
                continue
            _record(run_dir, task, record, failures)
            if progress is not None:
                progress(len(task.seeds) * task.config.steps)
    finally:
        if own:
            pool.shutdown(wait=True, cancel_futures=True)
    return failures


def _record(run_dir: RunDirectory, task: ChunkTask, record: dict[str, object], failures: list[str]) -> None:
    run_dir.mark_part(task.chunk, record)
    if record["status"] != "complete":
        failures.append(str(record["error"]))


def _run_in_process(tasks, run_dir, progress, plant_factory, archive) -> list[str]:
    failures: list[str] = []
    for task in tasks:
        if plant_factory is not None:
            plant = plant_factory()
        elif task.fmu is not None:
            plant = open_plant(task.fmu, archive)
        else:
            plant = None
        _record(run_dir, task, run_task(task, plant=plant, progress=progress), failures)
        if failures:  # in-process, a failing plant stops the run (the rows so far are kept)
            break
    return failures


PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> None:
    """Make this worker process end when its coordinator (``parent``) dies, so it never writes after it.

    Linux: the kernel sends SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``); a parent
    already gone by then is caught by comparing ``getppid``.  Elsewhere: a watcher thread polls it.
    """
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError) as exc:  # pragma: no cover - no prctl
            logger.debug("prctl failed: %s", exc)
            _watch_parent(parent)
    else:  # pragma: no cover
        _watch_parent(parent)
    if os.getppid() != parent:
        os._exit(1)


def _watch_parent(parent: int) -> None:
    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watch, daemon=True, name="esn-fmu-parent-watch").start()


def _isolated_entry(task: ChunkTask, conn: Any, counter: Any, parent: int, scratch: str) -> None:
    die_with_parent(parent)
    tempfile.tempdir = scratch  # the FMU is extracted here: the coordinator removes it, whatever ends this process
    try:
        conn.send(("ok", run_task(task, threads=1, step_counter=counter)))
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the parent as a message
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _crash_message(task: ChunkTask, exitcode: int, step: int) -> str:
    what = f"FMU {task.fmu.path.name}" if task.fmu is not None else "the simulation"
    cause = f"signal {signal.Signals(-exitcode).name}" if exitcode < 0 else f"exit code {exitcode}"
    where = ""
    if step >= 0:
        where = f" at step {step}, t = {step * task.step_size:g}"
    return f"{task.describe()}: the process running {what} died from {cause}{where}"


def _run_isolated(tasks: list[ChunkTask], run_dir: RunDirectory, workers: int,
                  progress: Callable[[int], None] | None) -> list[str]:
    ctx = multiprocessing.get_context("spawn")
    pending = list(tasks)
    running: dict[int, tuple[Any, ChunkTask, Any, Any, str]] = {}
    failures: list[str] = []
    try:
        while pending or running:
            while pending and len(running) < workers:
                task = pending.pop(0)
                parent, child = ctx.Pipe(duplex=False)
                counter = ctx.Value("q", -1)
                # the child's temporary files (the extracted FMU) live here, so a crash leaves none behind
                scratch = tempfile.mkdtemp(prefix=f"esn-fmu-chunk-{task.chunk}-")
                process = ctx.Process(target=_isolated_entry, args=(task, child, counter, os.getpid(), scratch),
                                      daemon=True, name=f"esn-fmu-chunk-{task.chunk}")
                process.start()
                child.close()
                running[process.sentinel] = (process, task, parent, counter, scratch)
            for sentinel in multiprocessing.connection.wait(list(running)):
                process, task, conn, counter, scratch = running.pop(sentinel)
                _finish_isolated(run_dir, process, task, conn, counter, failures, progress)
                shutil.rmtree(scratch, ignore_errors=True)
    finally:  # interrupted: the daemonic children go with this process, their scratch with them
        for process, *_, scratch in running.values():
            process.kill()
            process.join()
            shutil.rmtree(scratch, ignore_errors=True)
    return failures


def _finish_isolated(run_dir: RunDirectory, process: Any, task: ChunkTask, conn: Any, counter: Any,
                     failures: list[str], progress: Callable[[int], None] | None) -> None:
    """Record what one isolated chunk's process sent, or how it died."""
    try:
        message = conn.recv() if conn.poll() else None
    except (EOFError, OSError):  # the child died before it could answer
        message = None
    process.join()
    if message is not None and message[0] == "ok":
        _record(run_dir, task, message[1], failures)
    else:
        error = message[1] if message is not None else _crash_message(task, process.exitcode, counter.value)
        failures.append(error)
        run_dir.mark_part(task.chunk, {"seeds": task.seeds.tolist(), "status": "crashed", "error": error})
        remove_temporaries(task.path, task.chunk)
        logger.error(error)
    if progress is not None:
        progress(len(task.seeds) * task.config.steps)

"""Where the chunks of a run execute: in-process, in worker processes of their own, or on any
executor (Dask).

A chunk is a pure function of (config, its seeds) that writes its own Parquet
parts atomically; the coordinating process alone records finished chunks in the
manifest.  So results are the same whatever runs them, a killed run loses only
the chunks that were running, and ``--resume`` runs only the missing ones.

* ``"inprocess"``: one chunk after the other in this process (the compiled
  kernel already uses every core); a plant failure stops the run.
* ``"processes"`` (or ``isolate=True``): every chunk in a fresh worker process of its own,
  ``workers`` at a time (one numba thread each).  Native code that crashes (a segfaulting
  FMU) ends only its chunk, and the error names the FMU, the signal and the step it was in.
  The default for every FMU run.  Workers are new interpreters running :mod:`esn_fmu.worker`
  (never multiprocessing's spawn, which re-runs the user's script), and task and result
  travel through files, so no message size can block a worker.
* any :class:`concurrent.futures.Executor`, e.g. ``distributed.Client(...).get_executor()``.
"""

from __future__ import annotations

import logging
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from concurrent.futures import Executor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable, TypeVar

import numpy as np

from .chunk import ChunkTask, run_task
from .errors import FmuConfigError
from .logs import RunDirectory, remove_temporaries
from .payload import ShippedFmu
from .plan import EXECUTORS, RunOptions
from .plants import open_plant, require_plant
from .tempfiles import owned_prefix
from .worker import read_result

if TYPE_CHECKING:
    from .fmu import FmuArchive
    from .plants import Plant

__all__ = [
    "ChunkTask",
    "execute",
    "run_isolated",
    "run_all_isolated",
    "run_task",
    "EXECUTORS",
]

T = TypeVar("T")

logger = logging.getLogger(__name__)


POLL_S = 0.02
"""How often the coordinator looks at its workers (a finished chunk waits at most this long)."""


def _pool_task(task: ChunkTask, fmu: ShippedFmu | None = None) -> dict[str, object]:
    """One chunk on an executor's worker (``fmu``: the FMU's bytes, written to this worker's own
    copy)."""
    return run_task(task if fmu is None else fmu.into(task), threads=1)


def execute(
    tasks: list[ChunkTask],
    run_dir: RunDirectory,
    options: RunOptions,
    *,
    plant_factory: Callable[[], "Plant"] | None = None,
    archive: "FmuArchive | None" = None,
) -> list[str]:
    """Run ``tasks`` where ``options`` say (checked by :class:`~esn_fmu.plan.RunOptions`), record
    each finished chunk in the manifest, and return the failures' messages."""
    if not tasks:
        return []
    progress = options.progress
    if options.in_workers(tasks[0].fmu is not None):
        workers = options.workers or os.cpu_count() or 1
        return _run_in_workers(tasks, run_dir, workers, progress)
    if isinstance(options.executor, str):
        return _run_in_process(tasks, run_dir, progress, plant_factory, archive)
    return _run_on_executor(tasks, run_dir, options.executor, progress)


def _ship(tasks: list[ChunkTask], executor: Executor) -> tuple[list[ChunkTask], object]:
    """An executor's workers may share no disk with this process: an FMU travels as bytes, once
    per worker on Dask (scattered to every worker), inside each task on any other executor; the
    tasks name no path here."""
    fmu = tasks[0].fmu
    if fmu is None:
        return tasks, None
    shipped = ShippedFmu.read(fmu.path)
    tasks = [shipped.strip(task) for task in tasks]
    client = getattr(executor, "_client", None)  # distributed's ClientExecutor
    if client is not None and hasattr(client, "scatter"):
        [future] = client.scatter([shipped], broadcast=True, hash=False)
        return tasks, future
    return tasks, shipped


def _run_on_executor(
    tasks: list[ChunkTask],
    run_dir: RunDirectory,
    executor: Executor,
    progress: Callable[[int], None] | None,
) -> list[str]:
    failures: list[str] = []
    tasks, fmu = _ship(tasks, executor)
    extra = () if fmu is None else (fmu,)
    futures = {executor.submit(_pool_task, task, *extra): task for task in tasks}
    try:
        for future in as_completed(futures):
            task = futures[future]
            try:
                record = future.result()
            except (
                Exception
            ) as exc:  # the worker died or raised: this chunk failed, the others go on
                failures.append(f"{task.describe()}: {type(exc).__name__}: {exc}")
                run_dir.mark_part(
                    task.chunk,
                    {"seeds": task.seeds.tolist(), "status": "crashed", "error": failures[-1]},
                )
                continue
            _record(run_dir, task, record, failures)
            if progress is not None:
                progress(len(task.seeds) * task.config.steps)
    finally:
        for future in futures:
            future.cancel()
    return failures


def _record(
    run_dir: RunDirectory, task: ChunkTask, record: dict[str, object], failures: list[str]
) -> None:
    run_dir.mark_part(task.chunk, record)
    if record["status"] != "complete":
        failures.append(str(record["error"]))


def _run_in_process(tasks, run_dir, progress, plant_factory, archive) -> list[str]:
    failures: list[str] = []
    for task in tasks:
        if plant_factory is not None:
            plant = require_plant(plant_factory())
        elif task.fmu is not None:
            plant = open_plant(task.fmu, archive)
        else:
            plant = None
        _record(run_dir, task, run_task(task, plant=plant, progress=progress), failures)
        if failures:  # in-process, a failing plant stops the run (the rows so far are kept)
            break
    return failures


@dataclass(eq=False)
class _Worker:
    """One chunk's worker process and its scratch directory (task, result, step counter,
    temporary files)."""

    task: ChunkTask
    process: subprocess.Popen
    scratch: Path

    @property
    def result_file(self) -> Path:
        return self.scratch / "result.pickle"

    def step(self) -> int:
        """The step the worker's plant was about to take (-1 before the first)."""
        try:
            return int(np.fromfile(self.scratch / "counter", dtype=np.int64, count=1)[0])
        except (OSError, IndexError, ValueError):
            return -1


WORKER_START = (
    "import sys; cwd = sys.path.pop(0); import esn_fmu.worker as w; sys.path.append(cwd); "
    "sys.exit(w.main(sys.argv[1:]))"
)
"""How a worker starts: :mod:`esn_fmu.worker` imported with the working directory off
``sys.path``, which then comes last, not first (as ``python -m`` puts it), so a ``numpy.py``,
``random.py`` or ``esn_fmu.py`` where the user runs esn-fmu shadows nothing, while a module of
the user's that a task needs (a plant class) is still found there.  Each worker runs in a session
of its own: a Ctrl-C to the terminal's process group reaches only the coordinator, which ends its
workers (one still starting printed a traceback each)."""


def run_isolated(task: Callable[[], T], what: str) -> T:
    """``task()`` in a worker process of its own (``task`` and its result pickled), so native
    code that crashes ends the worker, not this process: an :class:`FmuConfigError` naming
    ``what`` and how it died.  An esn-fmu error it raises is raised here."""
    (outcome,) = run_all_isolated([task], [what], workers=1)
    if isinstance(outcome, BaseException):
        raise outcome
    return outcome


def run_all_isolated(
    tasks: list[Callable[[], T]], what: list[str], *, workers: int
) -> list["T | BaseException"]:
    """Each ``task()`` in a worker process of its own, ``workers`` at a time: each one's result,
    or the error it raised or died of (an :class:`FmuConfigError` naming its ``what`` and how it
    died), in the order given."""
    pending = list(enumerate(tasks))
    running: list[tuple[int, _Worker]] = []
    outcomes: list[T | BaseException | None] = [None] * len(tasks)
    try:
        while pending or running:
            while pending and len(running) < workers:
                i, task = pending.pop(0)
                running.append((i, _start_worker(task, "isolated")))
            done = [(i, w) for i, w in running if w.process.poll() is not None]
            if not done:
                time.sleep(POLL_S)
                continue
            for i, worker in done:
                running.remove((i, worker))
                outcomes[i] = _outcome(worker, what[i])
                shutil.rmtree(worker.scratch, ignore_errors=True)
    finally:
        for _, worker in running:
            _end(worker.process)
            shutil.rmtree(worker.scratch, ignore_errors=True)
    return outcomes  # type: ignore[return-value]


def _outcome(worker: _Worker, what: str) -> object:
    message = read_result(worker.result_file)
    if message is None:
        cause = _death_cause(worker.process.returncode)
        return FmuConfigError(f"{what}: the worker process doing it died from {cause}")
    kind, value = message
    if kind == "raised":
        return value
    if kind == "error":
        return FmuConfigError(f"{what}: {value}")
    return value


def _start_worker(task: "ChunkTask | Callable[[], object]", label: str | None = None) -> _Worker:
    # the worker's temporary files (the extracted FMU) live here too, so a crash leaves none behind
    label = label or f"chunk-{task.chunk}"  # type: ignore[union-attr]
    scratch = Path(tempfile.mkdtemp(prefix=owned_prefix(label)))
    process = None
    try:
        with open(scratch / "task.pickle", "wb") as fh:
            pickle.dump(task, fh, protocol=pickle.HIGHEST_PROTOCOL)
        np.full(1, -1, dtype=np.int64).tofile(scratch / "counter")
        env = {**os.environ, "TMPDIR": str(scratch)}
        command = [
            sys.executable,
            "-c",
            WORKER_START,
            str(scratch / "task.pickle"),
            str(scratch / "result.pickle"),
            str(scratch / "counter"),
            str(os.getpid()),
        ]
        process = subprocess.Popen(
            command, env=env, stdin=subprocess.DEVNULL, cwd=os.getcwd(), start_new_session=True
        )
        return _Worker(task, process, scratch)
    except BaseException:  # interrupted while starting it: the worker must not run on unrecorded
        if process is not None:
            _end(process)
        shutil.rmtree(scratch, ignore_errors=True)
        raise


def _run_in_workers(
    tasks: list[ChunkTask],
    run_dir: RunDirectory,
    workers: int,
    progress: Callable[[int], None] | None,
) -> list[str]:
    pending = list(tasks)
    running: list[_Worker] = []
    failures: list[str] = []
    try:
        while pending or running:
            while pending and len(running) < workers:
                running.append(_start_worker(pending.pop(0)))
            finished = [w for w in running if w.process.poll() is not None]
            if not finished:
                time.sleep(POLL_S)
                continue
            for worker in finished:
                running.remove(worker)
                try:
                    _finish_worker(run_dir, worker, failures, progress)
                finally:
                    shutil.rmtree(worker.scratch, ignore_errors=True)
    finally:  # interrupted (Ctrl-C, SIGTERM, an error): end the workers, remove what they left
        for worker in running:
            _end(worker.process)
            shutil.rmtree(worker.scratch, ignore_errors=True)
            remove_temporaries(worker.task.path, worker.task.chunk)
    return failures


def _end(process: subprocess.Popen) -> None:
    """Kill a worker and reap it (SIGKILL: a stopped or hung worker cannot ignore it)."""
    try:
        process.kill()
    except OSError:  # pragma: no cover - already reaped
        pass
    process.wait()


def _death_cause(exitcode: int) -> str:
    """How a worker process ended, from its exit code: ``signal SIGSEGV``, ``exit code 3``."""
    try:
        return (
            f"signal {signal.Signals(-exitcode).name}" if exitcode < 0 else f"exit code {exitcode}"
        )
    except ValueError:  # pragma: no cover - a signal number Python does not name
        return f"signal {-exitcode}"


def _crash_message(task: ChunkTask, exitcode: int, step: int) -> str:
    what = f"FMU {task.fmu.path.name}" if task.fmu is not None else "the simulation"
    cause = _death_cause(exitcode)
    where = ""
    if step >= 0:
        where = f" at step {step}, t = {step * task.step_size:g}"
    return f"{task.describe()}: the process running {what} died from {cause}{where}"


def _finish_worker(
    run_dir: RunDirectory,
    worker: _Worker,
    failures: list[str],
    progress: Callable[[int], None] | None,
) -> None:
    """Record what one worker left, or how it died."""
    task = worker.task
    message = read_result(worker.result_file)
    if message is not None and message[0] == "ok":
        _record(run_dir, task, message[1], failures)  # type: ignore[arg-type]
    else:
        error = (
            str(message[1])
            if message is not None
            else _crash_message(task, worker.process.returncode, worker.step())
        )
        if message is not None:
            error = f"{task.describe()}: {error}"
        failures.append(error)
        run_dir.mark_part(
            task.chunk, {"seeds": task.seeds.tolist(), "status": "crashed", "error": error}
        )
        remove_temporaries(task.path, task.chunk)
        logger.error(error)
    if progress is not None:
        progress(len(task.seeds) * task.config.steps)

"""One chunk in a fresh interpreter: ``python -c WORKER_START TASK RESULT COUNTER PARENT``.

(:data:`esn_fmu.executors.WORKER_START` runs :func:`main` with the working directory last on
``sys.path``.)

The coordinator (:mod:`esn_fmu.executors`) starts this module as a new Python process, so
the user's script is never imported again in a worker (multiprocessing's spawn re-runs the
``__main__`` module: a script without a main guard, code piped to ``python -`` or a notebook
broke).  Everything travels through files in the worker's own scratch directory, never
through a pipe that a large message could fill:

* ``TASK``: the pickled :class:`~esn_fmu.executors.ChunkTask` (or a callable without
  arguments: other work the coordinator isolates, :func:`esn_fmu.executors.run_isolated`);
* ``RESULT``: written atomically when the chunk ends, the pickled ``("ok", record)``,
  ``("raised", error)`` (an :class:`~esn_fmu.errors.EsnFmuError`, raised again by the
  coordinator) or ``("error", message)``; no file means the process died (a segfaulting FMU);
* ``COUNTER``: eight bytes, the step the plant is about to take, so the coordinator can name
  the step of a crash;
* ``PARENT``: the coordinator's pid: the worker ends when it does.

The scratch directory is also the worker's temporary directory (the extracted FMU lives
there), and the coordinator removes it however the worker ends.
"""

from __future__ import annotations

import ctypes
import logging
import os
import pickle
import signal
import sys
import threading
import time
from pathlib import Path

__all__ = ["main", "write_result", "read_result", "die_with_parent"]

logger = logging.getLogger(__name__)

PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int) -> None:
    """Make this worker process end when its coordinator (``parent``) dies, so it never writes after
    it.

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


def write_result(path: Path, message: tuple[str, object]) -> None:
    """Write ``message`` to ``path`` atomically (a reader sees the whole file or none)."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(message, fh, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)


def read_result(path: Path) -> tuple[str, object] | None:
    """The message a worker left, or ``None`` if it left none (it died, or was killed)."""
    try:
        with open(path, "rb") as fh:
            return pickle.load(fh)
    except (OSError, EOFError, pickle.UnpicklingError):
        return None


def main(argv: list[str]) -> int:
    task_file, result_file, counter_file, parent = (
        Path(argv[0]),
        Path(argv[1]),
        Path(argv[2]),
        int(argv[3]),
    )
    signal.signal(
        signal.SIGINT, signal.SIG_IGN
    )  # the coordinator handles Ctrl-C, and ends this process
    die_with_parent(parent)
    import numpy as np

    from .chunk import run_task

    from .chunk import ChunkTask
    from .errors import EsnFmuError

    counter = np.memmap(counter_file, dtype=np.int64, mode="r+", shape=(1,))
    try:
        with open(task_file, "rb") as fh:
            task = pickle.load(fh)
        result = (
            run_task(task, threads=1, step_counter=counter)
            if isinstance(task, ChunkTask)
            else task()  # other isolated work: a callable (the coordinator's FMU probe)
        )
        message: tuple[str, object] = ("ok", result)
    except EsnFmuError as exc:  # ours: raised again in the coordinator, as what it is
        message = ("raised", exc)
    except BaseException as exc:  # noqa: BLE001 - everything goes back to the coordinator as a message
        message = ("error", f"{type(exc).__name__}: {exc}")
    try:
        write_result(result_file, message)
    except (pickle.PicklingError, TypeError, AttributeError):  # an error that does not pickle
        write_result(result_file, ("error", f"{type(message[1]).__name__}: {message[1]}"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""What the command line says: its loggers, exit codes, progress display and results on standard
output (an error writing them is a message, never a traceback)."""

from __future__ import annotations

import contextlib
import logging
import math
import sys
import time
from typing import Sequence

from tqdm.auto import tqdm

from ..interrupts import raise_pending

logger = logging.getLogger("esn_fmu")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
"""0 success, 1 the command failed, 2 bad input (nothing is written)."""

progress_logger = logging.getLogger("esn_fmu.progress")
"""Where there is no terminal: one INFO line per finished chunk or run (``--quiet`` silences it)."""


def duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "unknown yet"
    seconds = max(0.0, seconds)
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


class ProgressDisplay:
    """Progress on stderr: a bar on a terminal; elsewhere (a file, a pipe, a CI log) an INFO line
    each time a unit of work finishes (a chunk of ``run``, a run of ``reproduce``) with done/total,
    elapsed time and ETA.

    ``marks`` are the cumulative seed-steps at which each unit ends, ``names`` their labels.
    """

    def __init__(
        self,
        total: int,
        *,
        desc: str,
        quiet: bool,
        unit: str,
        marks: Sequence[int],
        names: Sequence[str] | None = None,
    ) -> None:
        self.total, self.unit, self.marks, self.names = total, unit, list(marks), list(names or [])
        self.terminal = sys.stderr.isatty()
        self.quiet = quiet
        self.done, self._next = 0, 0
        self.started = time.monotonic()
        self._base: tuple[int, float] | None = None
        """Work done and the time at the first update: the rate is measured from there, so
        neither the kernels' first compile nor a resumed run's chunks done before count."""
        self.bar = tqdm(
            total=total,
            unit="seed-step",
            unit_scale=True,
            disable=quiet or not self.terminal,
            desc=desc,
            file=sys.stderr,
        )

    def update(self, n: int) -> None:
        raise_pending()  # a Ctrl-C or SIGTERM native code swallowed
        self.bar.update(n)
        self.done += n
        if self._base is None:
            self._base = (self.done, time.monotonic())
        while self._next < len(self.marks) and self.done >= self.marks[self._next]:
            self._next += 1
            if not (self.quiet or self.terminal):
                self._line()

    def _line(self) -> None:
        now = time.monotonic()
        elapsed = now - self.started
        base_done, base_time = self._base or (self.done, now)
        rate = (self.done - base_done) / (now - base_time) if now > base_time else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        name = f" ({self.names[self._next - 1]})" if self._next <= len(self.names) else ""
        progress_logger.info(
            "%s %d/%d done%s: %s of %s seed-steps (%.0f %%), %s elapsed, ETA %s",
            self.unit,
            self._next,
            len(self.marks),
            name,
            f"{self.done:,}",
            f"{self.total:,}",
            100.0 * self.done / max(self.total, 1),
            duration(elapsed),
            duration(eta),
        )

    def set_description(self, text: str) -> None:
        self.bar.set_description(text)

    def __enter__(self) -> "ProgressDisplay":
        return self

    def __exit__(self, *exc: object) -> None:
        self.bar.close()


class StdoutFailed(Exception):
    """Standard output could not be written (a full disk, a closed descriptor): said on stderr,
    exit 1."""

    def __init__(self, cause: OSError) -> None:
        super().__init__(str(cause))
        self.cause = cause


def say(text: object) -> None:
    """A command's result on standard output (an error writing it is :class:`StdoutFailed`, not
    a traceback)."""
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except (OSError, ValueError) as exc:  # ValueError: stdout closed
        raise StdoutFailed(exc if isinstance(exc, OSError) else OSError(str(exc))) from exc


def stdout_to_devnull() -> None:
    import os

    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


def closed_streams_to_devnull() -> None:
    """A standard stream the caller closed (``2>&-``) is ``None`` in Python: the command runs all
    the same, and what it would have said there is dropped."""
    import os

    for name in ("stdout", "stderr"):
        if getattr(sys, name) is None:
            setattr(sys, name, open(os.devnull, "w"))  # noqa: SIM115 - for the rest of the process

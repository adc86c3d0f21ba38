"""Interruptions a signal asked for that native code swallowed.

The command line's signal handler (``esn_fmu.cli``) raises ``KeyboardInterrupt`` or ``Terminated``
at once; raised inside a callback of native code (numba's compiler and cache loader, an FMU's
logger called through ctypes) it is only printed as unraisable and lost.  The handler also
records it here, and the places a run passes often (every block of every chunk, every progress
report) raise it again, so a Ctrl-C or SIGTERM at any moment ends the run within a block.
"""

from __future__ import annotations

__all__ = ["PENDING", "raise_pending"]

PENDING: list[type[BaseException]] = []
"""The interruptions signals asked for in this process (cleared when a command starts)."""


def raise_pending() -> None:
    """Raise the latest interruption a signal asked for, if any."""
    if PENDING:
        raise PENDING[-1]()

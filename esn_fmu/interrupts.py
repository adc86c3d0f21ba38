"""Interruptions a signal asked for: raised at once, or as soon as it is safe.

The command line's signal handler (``esn_fmu.cli.main``) calls :func:`interrupt`, which raises
``KeyboardInterrupt`` or ``Terminated`` in the main thread at once, so every ``finally`` runs.
Two cases need more:

- Raised inside a callback of native code (numba's compiler and cache loader, an FMU's logger
  called through ctypes), the interruption is only printed as unraisable and lost.  So it is also
  recorded in :data:`PENDING`, and the places a run passes often (every block of every chunk,
  every progress report) raise it again through :func:`raise_pending`.
- Raised while this thread holds numba's compiler lock or llvmlite's lock, it can land between
  the lock's ``acquire`` and the ``with`` block that would release it (both locks are entered by
  Python code that does more after acquiring): the lock then stays held for ever, and the
  threads computing the other seeds, waiting for it to load the same kernel, are waited for in
  turn by this one: a run that never ends.  So while this thread holds either lock the
  interruption is deferred: it is recorded, and the signal is delivered to this thread again
  every :data:`REDELIVERY_S` until it holds neither (or a :func:`raise_pending` raised it first).
"""

from __future__ import annotations

import signal
import sys
import threading
import time

__all__ = ["PENDING", "REDELIVERY_S", "holds_native_lock", "interrupt", "raise_pending"]

PENDING: list[type[BaseException]] = []
"""The interruptions signals asked for in this process (cleared when a command starts)."""

REDELIVERY_S = 0.02
"""How often a deferred interruption's signal is delivered again."""

_deferred: list[int] = []  # the signal whose interruption waits for the native locks, if any
_redelivered = threading.Event()  # set just before the re-delivery thread sends it again


def holds_native_lock() -> bool:
    """Whether the calling thread holds numba's compiler lock or llvmlite's lock (either only if
    its module is imported; ``False`` if their private layout is not the one we know)."""
    compiler = sys.modules.get("numba.core.compiler_lock")
    ffi = sys.modules.get("llvmlite.binding.ffi")
    try:
        locks = [
            *([compiler.global_compiler_lock._lock] if compiler is not None else []),
            *([ffi.lib._lock._lock] if ffi is not None else []),
        ]
        return any(lock._is_owned() for lock in locks)
    except AttributeError:
        return False


def interrupt(signum: int, interruption: type[BaseException]) -> None:
    """What a signal handler does for ``signum``: raise ``interruption`` in this thread now, or,
    while it holds a native lock, record it and raise it as soon as it holds none."""
    redelivery = _redelivered.is_set()
    _redelivered.clear()
    if redelivery and not _deferred:
        return  # a re-delivery that crossed a raise_pending which raised it already
    if not redelivery:
        PENDING.append(interruption)
    if holds_native_lock():
        if not _deferred:
            _deferred.append(signum)
            threading.Thread(
                target=_redeliver,
                args=(signum, threading.get_ident()),
                name="esn-fmu-interrupt",
                daemon=True,
            ).start()
        return
    _deferred.clear()
    raise interruption()


def _redeliver(signum: int, thread_id: int) -> None:
    while _deferred:
        time.sleep(REDELIVERY_S)
        if _deferred:
            _redelivered.set()
            try:
                signal.pthread_kill(thread_id, signum)
            except ProcessLookupError:  # the thread has ended
                return


def raise_pending() -> None:
    """Raise the latest interruption a signal asked for, if any."""
    if PENDING:
        _deferred.clear()
        raise PENDING[-1]()

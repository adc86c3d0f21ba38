"""A Ctrl-C or SIGTERM raises in the main thread at once, except while that thread holds numba's
compiler lock or llvmlite's lock: raised between such a lock's ``acquire`` and the ``with`` block
that releases it, it left the lock held for ever, and a run whose other threads waited for it
never ended.  Then it is deferred and raised as soon as the thread holds neither."""

from __future__ import annotations

import signal
import threading
import time

import pytest
from llvmlite.binding import ffi
from numba.core.compiler_lock import global_compiler_lock

from esn_fmu import interrupts


class Interrupted(BaseException):
    """What the test's handler raises (a stand-in for ``Terminated``)."""


@pytest.fixture
def handler():
    """SIGUSR1 handled as the command line handles SIGTERM: through :func:`interrupts.interrupt`;
    yields a function that delivers it to this (the main) thread."""
    previous = signal.signal(
        signal.SIGUSR1, lambda signum, frame: interrupts.interrupt(signum, Interrupted)
    )
    interrupts.PENDING.clear()
    try:
        yield lambda: signal.raise_signal(signal.SIGUSR1)
    finally:
        signal.signal(signal.SIGUSR1, previous)
        interrupts.PENDING.clear()
        interrupts._deferred.clear()


def _raised_within(seconds: float) -> bool:
    """Whether :class:`Interrupted` is raised in this thread within ``seconds``."""
    try:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            time.sleep(0.005)
    except Interrupted:
        return True
    return False


def _free_for_another_thread(lock) -> bool:
    taken: list[bool] = []

    def take() -> None:
        taken.append(lock.acquire(timeout=2))
        if taken[-1]:
            lock.release()

    thread = threading.Thread(target=take)
    thread.start()
    thread.join()
    return taken == [True]


def test_a_signal_raises_at_once_when_no_native_lock_is_held(handler):
    assert not interrupts.holds_native_lock()
    with pytest.raises(Interrupted):
        handler()
    assert interrupts.PENDING == [Interrupted]


@pytest.mark.parametrize(
    "lock", [ffi.lib._lock, global_compiler_lock], ids=["llvmlite", "numba-compiler"]
)
def test_a_signal_inside_a_native_lock_waits_for_its_release_then_raises(handler, lock):
    with lock:
        assert interrupts.holds_native_lock()
        handler()  # deferred: nothing raised inside the lock
        assert not _raised_within(0.2)
        assert interrupts.PENDING == [Interrupted]
    assert _raised_within(2.0)
    assert not interrupts.holds_native_lock()
    assert not _raised_within(0.2)  # raised once: re-deliveries stopped


def test_a_signal_landing_between_llvmlites_acquire_and_its_with_block_leaves_the_lock_free(
    handler,
):
    """The hang's mechanism: llvmlite's lock runs numba's callbacks after acquiring, in Python;
    an interruption raised there escapes ``__enter__``, so ``__exit__`` never releases."""
    fired: list[bool] = []

    def on_acquire() -> None:
        if not fired:
            fired.append(True)
            handler()

    def on_release() -> None:
        pass

    lock = ffi.lib._lock._lock
    ffi.lib._lock.register(on_acquire, on_release)
    try:
        try:
            ffi.lib.LLVMPY_GetVersionInfo()  # acquires the lock, calls on_acquire, releases
            raised = _raised_within(2.0)
        except Interrupted:  # raised inside the lock's __enter__
            raised = True
        assert fired == [True]
        assert raised
        assert _free_for_another_thread(lock)
    finally:
        ffi.lib._lock.unregister(on_acquire, on_release)
        while lock._is_owned():  # what a failure left, so that later tests can use numba
            lock.release()


def test_raise_pending_raises_a_deferred_interruption_once(handler, monkeypatch):
    """The run's own check (every block) may raise it first; the re-delivery then stops."""
    monkeypatch.setattr(interrupts, "REDELIVERY_S", 0.3)  # raise_pending comes first
    with ffi.lib._lock:
        handler()
    with pytest.raises(Interrupted):
        interrupts.raise_pending()
    assert not _raised_within(0.8)

"""The compiled kernels' Python side: seeds in parallel through over_seeds."""

from __future__ import annotations

import threading
import time

import numba
import numpy as np
import pytest

from esn_fmu.kernel import over_seeds


def test_over_seeds_covers_every_seed_once_on_any_number_of_threads():
    seen = np.zeros(103, dtype=int)
    lock = threading.Lock()

    def run(seeds: slice) -> None:
        with lock:
            seen[seeds] += 1

    over_seeds(103, run)
    assert (seen == 1).all()


@pytest.mark.skipif(numba.get_num_threads() < 2, reason="needs a helper thread")
def test_an_interrupt_in_the_calling_thread_is_raised_not_a_helpers_error():
    """A Ctrl-C raised in the calling thread can tear numba's state under a helper, which then
    raises something else: the interrupt is what the caller sees."""
    main = threading.current_thread()

    def run(seeds: slice) -> None:
        if threading.current_thread() is main:
            time.sleep(0.05)
            raise KeyboardInterrupt
        raise RuntimeError("generator raised StopIteration")

    with pytest.raises(KeyboardInterrupt):
        over_seeds(64, run)

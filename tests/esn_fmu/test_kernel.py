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


KERNEL_DIGEST = "dfc5bb43d5f6dd0daf4dd0b0e330927d04990cc35e7d73ab7b7e15b751814e01"
"""sha256 of the run below as the kernel of 562aad2 (before the controller had dimensions) gave it:
every logged signal and the final state of four seeds, each control law, 300 steps."""


def test_the_kernels_numbers_are_those_of_the_version_before_it_had_dimensions():
    """One input and one output through the dimensioned kernel: the same bits as the SISO kernel
    it replaced, every law (the run uses nothing the machine's libm could round differently: a
    linear plant, the kernel's own tanh, IEEE fma and sqrt)."""
    import hashlib

    from esn_fmu.equations import LAW_ESN_FB, LAW_FEEDBACK, LAW_FEEDFORWARD, LAW_OPEN_LOOP
    from esn_fmu.kernel import controller_step_batch
    from esn_fmu.state import ControllerState

    n, r, delta, steps = 4, 8, 3, 300
    digest = hashlib.sha256()
    for law in (LAW_ESN_FB, LAW_FEEDBACK, LAW_FEEDFORWARD, LAW_OPEN_LOOP):
        rng = np.random.default_rng(2026)
        state = ControllerState.zeros(n, r, delta)
        f, learned, h = state.fixed, state.learned, state.histories
        f.W_rT[:] = rng.uniform(-0.3, 0.3, (n, r, r))
        f.W_inT[:] = rng.uniform(-0.1, 0.1, f.W_inT.shape)
        f.forgetting_factor[:], f.k_p[:], f.k_d[:] = 0.999, rng.uniform(1e-3, 1e-2, n), 1e-4
        f.u_min[:], f.u_max[:] = 0.0, 2.0
        learned.w_out[:] = rng.normal(0, 0.01, learned.w_out.shape)
        learned.P[:] = np.eye(r)[None] / 0.5
        h.x_c[:] = rng.uniform(-0.2, 0.2, (n, r))
        h.x_l[:] = h.x_c
        y_ref = 1.0 + 0.5 * np.sin(np.arange(steps + delta) / 17.0)
        noise, given = rng.normal(0, 0.01, (n, steps)), rng.uniform(0, 1, (n, steps))
        out, y, u = np.empty((n, 6, steps)), np.zeros(n), np.empty((n, 1))
        for k in range(steps):
            controller_step_batch(
                k,
                k,
                law,
                0.8,
                y[:, None].copy(),
                y_ref[None],
                noise[:, None],
                given[:, None],
                *state.groups(),
                out,
                u,
            )
            y = 0.9 * y + 0.5 * np.where(np.isnan(u[:, 0]), 0.0, u[:, 0])
        digest.update(out.tobytes())
        for values in state.arrays().values():
            digest.update(np.ascontiguousarray(values).tobytes())
    assert digest.hexdigest() == KERNEL_DIGEST

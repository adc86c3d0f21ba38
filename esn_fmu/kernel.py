"""Compiled loops over seeds: one closed-loop step of the controller, and the fused kernel.

:func:`controller_step` is the block diagram for one seed and one step:
sense -> RLS update (ESN-L) -> readout (ESN-C) -> P-D law -> control law ->
saturation -> reservoir updates.  It is called by

* :func:`controller_step_batch`, one step for every seed, used by the general
  stepper with any plant (FMUs included), and by
* :func:`fused_block`, many steps per seed with the built-in plant transition
  inlined, each seed's matrices staying in cache (the fast path).

Index alignment (the paper leaves it implicit; this is the one place it lives)
------------------------------------------------------------------------------
At step ``k`` the RLS pairs the ESN-L state ``x^L_k`` -- which has last been
driven by the window ``[ỹ_{k-delta}, ..., ỹ_{k-1}]`` -- with the target
``ū_{k-delta}``, exactly as the paper's equations write it: the window whose
first sample has index ``j`` is paired with the input ``ū_j`` applied at that
sample.  The ESN-C mirrors this: ``u^f_k = w_k x^C_k`` where ``x^C_k`` has last
been driven by ``[y^d_k, ..., y^d_{k+delta-1}]``.  Both reservoirs are advanced
at the end of step ``k`` (ESN-C with ``[y^d_{k+1} .. y^d_{k+delta}]``, ESN-L
with ``[ỹ_{k-delta+1} .. ỹ_k]``), ready for step ``k+1``.  Every signal before
``k = 0`` is zero (the plant is at rest and nothing has been applied).

The controller's state is passed as its four groups (:mod:`esn_fmu.state`: ``fixed``, ``learned``,
``histories``, ``scratch``), batch axis first; :func:`_fixed_of` and its three siblings give
:func:`controller_step` one seed's views of them (the same classes, one seed's arrays). ``out`` has
shape ``(n_seeds, layout.n_rows, n_block)``, in the rows of the plant's
:class:`esn_fmu.signals.SignalLayout`; every signal has its dimensions (``y`` ``(n_seeds, p)``,
``ū`` ``(n_seeds, m)``: :mod:`esn_fmu.state`).
"""

from __future__ import annotations

import contextlib
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

import numba
import numpy as np
from numba import njit

from plant_models.nonlinear import nonlinear_transition

from .equations import (
    control_law,
    inlined,
    paired,
    pd_law,
    readout,
    reservoir_update,
    reservoir_update_pair,
    rls_correct,
    rls_gain,
    saturation,
    sensor,
)
from .methods import LAWS
from .state import Fixed, Histories, Learned, Scratch

__all__ = [
    "controller_step",
    "controller_step_batch",
    "fused_block",
    "washout",
    "over_seeds",
]

# What each control law uses, indexed by its code (esn_fmu.methods.LAWS; constants to the compiler)
_FEEDFORWARD = np.array([law.feedforward for law in LAWS])
_FEEDBACK = np.array([law.feedback for law in LAWS])
_LEARNS = np.array([law.learns for law in LAWS])
_OPEN_LOOP = np.array([law.open_loop for law in LAWS])


@inlined
def controller_step(
    k, kk, law, leak, y, y_ref, noise, u_given, fixed, learned, hist, scratch, out, u_bar
):
    """Advance one seed's controller through step ``k`` (block-local index ``kk``), for ``m``
    inputs and ``p`` outputs (the paper's plant: one each).

    ``fixed``, ``learned``, ``hist`` and ``scratch`` hold this seed's own views
    (``fixed.W_rT`` is ``(r, r)``, ``fixed.k_p`` a float, ``hist.diverged_at`` a length-1 view
    that carries state); ``y`` is the plant's outputs ``y_k`` ``(p,)``; ``y_ref`` ``(p, n_ref)``
    holds the block's references from ``y^d_{k0}`` with ``delta`` samples of look-ahead; ``noise``
    is ``(p, n_block)``, ``u_given`` ``(m, n_block)``; ``out`` is ``(n_rows, n_block)`` in the
    rows of :class:`esn_fmu.signals.SignalLayout` (``y``, ``y_meas`` one per output, then ``u``,
    ``u_bar``, ``u_f``, ``u_b`` one per input).  Writes ``ū_k`` into ``u_bar`` ``(m,)`` (NaN
    once the seed has diverged).
    """
    nan = np.nan
    diverged_at, y_window, u_window, u_f_prev = (
        hist.diverged_at,
        hist.y_window,
        hist.u_window,
        hist.u_f_prev,
    )
    p, delta = y_window.shape
    m = u_window.shape[0]
    if diverged_at[0] >= 0:
        out[:, kk] = nan
        u_bar[:] = nan
        return
    feedforward, feedback, learns, open_loop = (
        _FEEDFORWARD[law],
        _FEEDBACK[law],
        _LEARNS[law],
        _OPEN_LOOP[law],
    )
    # the layout's rows (esn_fmu.signals.LOGGED)
    row_y_meas, row_u, row_u_bar, row_u_f, row_u_b = (
        p,
        2 * p,
        2 * p + m,
        2 * p + 2 * m,
        2 * p + 3 * m,
    )
    error, change = scratch.error, scratch.change

    # sense: each output's measurement, its error and its change for the P-D law
    finite = True
    for j in range(p):
        y_meas = sensor(y[j], noise[j, kk])
        error[j] = y_ref[j, kk] - y_meas
        change[j] = y_window[j, delta - 1] - y_meas
        for t in range(delta - 1):
            y_window[j, t] = y_window[j, t + 1]
        y_window[j, delta - 1] = y_meas
        out[j, kk] = y[j]
        out[row_y_meas + j, kk] = y_meas
        finite = finite and np.isfinite(y_meas)

    # RLS update on the ESN-L: pairs x^L_k with u_bar_{k-delta}, one shared P for every input's row
    s_rls = 0.0
    if learns:
        s_rls, gain = rls_gain(
            learned.P, learned.q, learned.p_scale, hist.x_l, fixed.forgetting_factor, scratch.px
        )
        for i in range(m):
            rls_correct(learned.w_out[i], hist.x_l, u_window[i, 0], scratch.px, gain)

    # feedforward (ESN-C readout with the updated w_k) and feedback (P-D law), per input
    for i in range(m):
        u_f = 0.0
        if feedforward:
            u_f = readout(learned.w_out[i], hist.x_c)
        u_b = 0.0
        if feedback:
            u_b = pd_law(
                fixed.k_p, fixed.k_d, paired(fixed.G_p, i, error), paired(fixed.G_d, i, change)
            )
        given = u_given[i, kk] if open_loop else 0.0
        u = control_law(law, u_window[i, delta - 1], u_f, u_f_prev[i], u_b, given)
        u_bar[i] = saturation(u, fixed.u_min[i], fixed.u_max[i])
        out[row_u + i, kk] = u
        out[row_u_bar + i, kk] = u_bar[i]
        out[row_u_f + i, kk] = u_f
        out[row_u_b + i, kk] = u_b
        finite = finite and np.isfinite(u)

    if not (finite and np.isfinite(s_rls)):
        diverged_at[0] = k
        out[:, kk] = nan
        u_bar[:] = nan
        return

    for i in range(m):
        for t in range(delta - 1):
            u_window[i, t] = u_window[i, t + 1]
        u_window[i, delta - 1] = u_bar[i]
        u_f_prev[i] = out[row_u_f + i, kk]

    # reservoir updates for step k+1: ESN-C with [y^d_{k+1} .. y^d_{k+delta}], ESN-L with the
    # measurements
    if feedforward and learns:
        reservoir_update_pair(
            hist.x_c,
            y_ref,
            hist.x_l,
            y_window,
            fixed.W_rT,
            fixed.W_inT,
            leak,
            scratch.h,
            scratch.h2,
            scratch.em1,
            scratch.bits,
            kk + 1,
            0,
        )
    elif learns:  # a prior phase drives the ESN-L only
        reservoir_update(
            hist.x_l,
            fixed.W_rT,
            fixed.W_inT,
            y_window,
            leak,
            scratch.h,
            scratch.em1,
            scratch.bits,
            0,
        )
    elif feedforward:  # a readout that does not learn still needs its ESN-C driven
        reservoir_update(
            hist.x_c,
            fixed.W_rT,
            fixed.W_inT,
            y_ref,
            leak,
            scratch.h,
            scratch.em1,
            scratch.bits,
            kk + 1,
        )


@njit(cache=True, forceinline=True)
def _fixed_of(i, fixed):
    """Seed ``i``'s view of :class:`Fixed` (one of the four ``_*_of`` helpers that give
    :func:`controller_step` one seed's groups, the same classes over that seed's arrays).

    Inlined by LLVM, as :func:`controller_step` is, so the compiler sees each seed's arrays directly
    (called through a function boundary with the groups, the fused kernel is half as slow again:
    docs/performance.md).  The fused kernel builds the views once per seed and block, not once per
    step: each is a reference-counted array struct.
    """
    return Fixed(
        fixed.W_rT[i],
        fixed.W_inT[i],
        fixed.forgetting_factor[i],
        fixed.k_p[i],
        fixed.k_d[i],
        fixed.u_min[i],
        fixed.u_max[i],
        fixed.G_p[i],
        fixed.G_d[i],
    )


@njit(cache=True, forceinline=True)
def _learned_of(i, learned):
    return Learned(learned.w_out[i], learned.P[i], learned.q[i], learned.p_scale[i : i + 1])


@njit(cache=True, forceinline=True)
def _histories_of(i, hist):
    return Histories(
        hist.x_c[i],
        hist.x_l[i],
        hist.y_window[i],
        hist.u_window[i],
        hist.u_f_prev[i],
        hist.diverged_at[i : i + 1],
    )


@njit(cache=True, forceinline=True)
def _scratch_of(i, scratch):
    return Scratch(
        scratch.h[i],
        scratch.h2[i],
        scratch.px[i],
        scratch.em1[i],
        scratch.bits[i],
        scratch.error[i],
        scratch.change[i],
    )


SLICES_PER_THREAD = 4
""":func:`over_seeds` cuts the seeds into this many slices per thread, so a thread whose seeds
diverged early (and stopped) takes another slice while the others finish theirs."""

_pool: ThreadPoolExecutor | None = None
_pool_lock = threading.Lock()


def _forget_pool() -> None:
    """In a forked child: the parent's pool threads do not exist there (a new pool is made on
    use)."""
    global _pool, _pool_lock
    _pool, _pool_lock = None, threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def over_seeds(n_seeds: int, run: Callable[[slice], object]) -> None:
    """Call ``run(s)`` for slices ``s`` covering ``range(n_seeds)``, on ``numba.get_num_threads()``
    threads.

    The compiled loops over seeds are plain loops (numba's parallel loop around the inlined
    controller step made a first use compile for 30 s instead of 5) that release the GIL, so
    threads running them on disjoint slices of the seeds run in parallel.  No seed's result
    depends on the slice it is in, nor on the number of threads.  The calling thread takes
    slices too; at most ``numba.get_num_threads()`` run at once (what ``threads=`` sets).
    """
    global _pool
    threads = min(numba.get_num_threads(), n_seeds)
    if threads <= 1:
        run(slice(0, n_seeds))
        return
    pieces = min(n_seeds, SLICES_PER_THREAD * threads)
    bounds = [n_seeds * j // pieces for j in range(pieces + 1)]
    todo = iter([slice(a, b) for a, b in zip(bounds, bounds[1:])])
    taking = threading.Lock()
    stop = threading.Event()

    def take_slices() -> None:
        while not stop.is_set():
            with taking:
                seeds = next(todo, None)
            if seeds is None:
                return
            run(seeds)

    with _pool_lock:
        if _pool is None:
            _pool = ThreadPoolExecutor(
                max(1, numba.config.NUMBA_NUM_THREADS - 1), thread_name_prefix="esn-fmu-seeds"
            )
    helpers = [_pool.submit(take_slices) for _ in range(threads - 1)]
    try:
        take_slices()
    except BaseException:
        # this thread's error (a Ctrl-C raised here) wins: the helpers take no more slices, are
        # waited for, and what they raised meanwhile (numba's state torn by the interrupt) is not
        # raised in its place
        stop.set()
        for helper in helpers:
            with contextlib.suppress(BaseException):
                helper.result()
        raise
    for helper in helpers:
        helper.result()


@njit(cache=True, nogil=True)
def controller_step_batch(
    k, kk, law, leak, y, y_ref, noise, u_given, fixed, learned, hist, scratch, out, u_bar
):
    """One step ``k`` of every seed's controller: ``y`` ``(n, p)``, ``noise`` ``(n, p, n_block)``,
    ``u_given`` ``(n, m, n_block)``; writes ``ū_k`` into ``u_bar`` ``(n, m)``.

    One thread: the general stepper calls it once per step, between the plant's steps, where
    handing the seeds to threads would cost more than the controller step itself.
    """
    for i in range(y.shape[0]):
        controller_step(
            k,
            kk,
            law,
            leak,
            y[i],
            y_ref,
            noise[i],
            u_given[i],
            _fixed_of(i, fixed),
            _learned_of(i, learned),
            _histories_of(i, hist),
            _scratch_of(i, scratch),
            out[i],
            u_bar[i],
        )


@njit(cache=True, nogil=True)
def fused_block(
    k0,
    n_block,
    law,
    leak,
    y,
    y_prev,
    coeffs_before,
    coeffs_after,
    switch_step,
    y_ref,
    noise,
    u_given,
    fixed,
    learned,
    hist,
    scratch,
    out,
):
    """``n_block`` closed-loop steps from ``k0`` with the built-in nonlinear plant, for the seeds it
    is given.

    ``y`` and ``y_prev`` (shape ``(n, 1)``) hold the plant state ``y_k, y_{k-1}``
    and are advanced in place.  Each seed runs all its steps before the next
    seed starts, so its matrices stay in cache.  Seeds run in parallel through
    :func:`over_seeds` (each thread is given a slice of every per-seed array).
    """
    u_bar = np.empty(1)
    for i in range(y.shape[0]):
        # this seed's views, built once per block (each is a reference-counted array struct)
        fixed_i = _fixed_of(i, fixed)
        learned_i = _learned_of(i, learned)
        hist_i = _histories_of(i, hist)
        scratch_i = _scratch_of(i, scratch)
        noise_i = noise[i]
        u_given_i = u_given[i]
        out_i = out[i]
        y_i, y_prev_i = y[i], y_prev[i]
        for kk in range(n_block):
            k = k0 + kk
            controller_step(
                k,
                kk,
                law,
                leak,
                y_i,
                y_ref,
                noise_i,
                u_given_i,
                fixed_i,
                learned_i,
                hist_i,
                scratch_i,
                out_i,
                u_bar,
            )
            if hist_i.diverged_at[0] >= 0:
                out_i[:, kk + 1 :] = np.nan
                break
            coeffs = coeffs_before if k < switch_step else coeffs_after
            y_next = nonlinear_transition(y_i[0], y_prev_i[0], u_bar[0], coeffs)
            y_prev_i[0] = y_i[0]
            y_i[0] = y_next


@njit(cache=True, nogil=True)
def washout(x, fixed, leak, steps, scratch):
    """Run the reservoir update with zero input ``steps`` times (section 3.1) on ``x`` (n, r), in
    place (seeds in parallel through :func:`over_seeds`)."""
    taps = fixed.W_inT.shape[1]
    for i in range(x.shape[0]):
        zeros = np.zeros((1, taps))
        for _ in range(steps):
            reservoir_update(
                x[i],
                fixed.W_rT[i],
                fixed.W_inT[i],
                zeros,
                leak,
                scratch.h[i],
                scratch.em1[i],
                scratch.bits[i],
                0,
            )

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

Per-seed state arrays (batch axis first) are passed in the order of
:data:`STATE_FIELDS`; ``out`` has shape ``(n_seeds, N_SIGNALS, n_block)``.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from plant_models.nonlinear import nonlinear_transition

from .equations import (
    LAW_ESN_FB,
    LAW_FEEDBACK,
    LAW_FEEDFORWARD,
    LAW_OPEN_LOOP,
    control_law,
    pd_law,
    readout,
    reservoir_update,
    rls_update,
    saturation,
    sensor,
)

__all__ = ["SIGNALS", "STATE_FIELDS", "controller_step", "controller_step_batch", "fused_block", "washout"]

SIGNALS = ("y", "y_meas", "u", "u_bar", "u_f", "u_b")
"""Logged per-step signals, in the order of ``out``'s second axis."""
N_SIGNALS = len(SIGNALS)

STATE_FIELDS = (
    "W_rT", "W_inT", "x_c", "x_l", "w_out", "P", "y_window", "u_window", "u_f_prev",
    "forgetting_factor", "k_p", "k_d", "scratch_h", "scratch_px", "scratch_em1", "scratch_bits", "diverged_at",
)
"""Order of the per-seed arrays that follow ``u_given`` in the batch kernels' arguments."""


@njit(cache=True)
def controller_step(
    k, kk, law, leak, y, y_ref, noise, u_given,
    W_rT, W_inT, x_c, x_l, w_out, P, y_window, u_window, u_f_prev,
    lam, k_p, k_d, h, px, em1, bits, diverged_at, out,
):
    """Advance one seed's controller through step ``k`` (block-local index ``kk``).

    Every array argument is this seed's own (``W_rT`` is ``(r, r)``, ``out`` is
    ``(N_SIGNALS, n_block)``, ``u_f_prev`` and ``diverged_at`` are length-1
    views that carry state).  ``y`` is the plant output ``y_k``; ``y_ref`` holds
    the block's references from ``y^d_{k0}`` with ``delta`` samples of look-ahead.
    Returns ``ū_k`` (NaN once the seed has diverged).
    """
    nan = np.nan
    if diverged_at[0] >= 0:
        for s in range(N_SIGNALS):
            out[s, kk] = nan
        return nan
    delta = y_window.shape[0]
    uses_esn = law != LAW_FEEDBACK

    # sense
    y_meas = sensor(y, noise[kk])
    y_meas_prev = y_window[delta - 1]
    for m in range(delta - 1):
        y_window[m] = y_window[m + 1]
    y_window[delta - 1] = y_meas

    # RLS update on the ESN-L: pairs x^L_k with u_bar_{k-delta}
    s_rls = 0.0
    if uses_esn:
        _, s_rls = rls_update(w_out, P, x_l, u_window[0], lam, px)

    # feedforward (ESN-C readout with the updated w_k) and feedback (P-D law)
    u_f = 0.0
    if law == LAW_ESN_FB or law == LAW_FEEDFORWARD:
        u_f = readout(w_out, x_c)
    u_b = 0.0
    if law == LAW_ESN_FB or law == LAW_FEEDBACK:
        u_b = pd_law(k_p, k_d, y_ref[kk], y_meas, y_meas_prev)
    given = u_given[kk] if law == LAW_OPEN_LOOP else 0.0
    u = control_law(law, u_window[delta - 1], u_f, u_f_prev[0], u_b, given)
    u_bar = saturation(u)

    if not (np.isfinite(y_meas) and np.isfinite(u) and np.isfinite(s_rls)):
        diverged_at[0] = k
        for s in range(N_SIGNALS):
            out[s, kk] = nan
        return nan

    for m in range(delta - 1):
        u_window[m] = u_window[m + 1]
    u_window[delta - 1] = u_bar
    u_f_prev[0] = u_f

    # reservoir updates for step k+1
    if uses_esn:
        if law != LAW_OPEN_LOOP:
            reservoir_update(x_c, W_rT, W_inT, y_ref[kk + 1 : kk + 1 + delta], leak, h, em1, bits)
        reservoir_update(x_l, W_rT, W_inT, y_window, leak, h, em1, bits)

    out[0, kk] = y
    out[1, kk] = y_meas
    out[2, kk] = u
    out[3, kk] = u_bar
    out[4, kk] = u_f
    out[5, kk] = u_b
    return u_bar


@njit(cache=True, inline="always")
def _seed_step(i, k, kk, law, leak, y, y_ref, noise, u_given,
               W_rT, W_inT, x_c, x_l, w_out, P, y_window, u_window, u_f_prev,
               forgetting_factor, k_p, k_d, scratch_h, scratch_px, scratch_em1, scratch_bits, diverged_at, out):
    """:func:`controller_step` on seed ``i`` of batch arrays."""
    return controller_step(
        k, kk, law, leak, y, y_ref, noise[i], u_given[i],
        W_rT[i], W_inT[i], x_c[i], x_l[i], w_out[i], P[i], y_window[i], u_window[i], u_f_prev[i : i + 1],
        forgetting_factor[i], k_p[i], k_d[i], scratch_h[i], scratch_px[i], scratch_em1[i], scratch_bits[i],
        diverged_at[i : i + 1], out[i],
    )


@njit(parallel=True, cache=True, nogil=True)
def controller_step_batch(
    k, kk, law, leak, y, y_ref, noise, u_given,
    W_rT, W_inT, x_c, x_l, w_out, P, y_window, u_window, u_f_prev,
    forgetting_factor, k_p, k_d, scratch_h, scratch_px, scratch_em1, scratch_bits, diverged_at, out, u_bar,
):
    """One step ``k`` of every seed's controller; writes ``ū_k`` into ``u_bar`` (shape ``(n,)``)."""
    for i in prange(y.shape[0]):
        u_bar[i] = _seed_step(
            i, k, kk, law, leak, y[i], y_ref, noise, u_given,
            W_rT, W_inT, x_c, x_l, w_out, P, y_window, u_window, u_f_prev,
            forgetting_factor, k_p, k_d, scratch_h, scratch_px, scratch_em1, scratch_bits, diverged_at, out,
        )


@njit(parallel=True, cache=True, nogil=True)
def fused_block(
    k0, n_block, law, leak, y, y_prev, coeffs_before, coeffs_after, switch_step, y_ref, noise, u_given,
    W_rT, W_inT, x_c, x_l, w_out, P, y_window, u_window, u_f_prev,
    forgetting_factor, k_p, k_d, scratch_h, scratch_px, scratch_em1, scratch_bits, diverged_at, out,
):
    """``n_block`` closed-loop steps from ``k0`` with the built-in nonlinear plant, seeds in parallel.

    ``y`` and ``y_prev`` (shape ``(n,)``) hold the plant state ``y_k, y_{k-1}``
    and are advanced in place.  Each seed runs all its steps before the next
    seed starts, so its matrices stay in cache.
    """
    for i in prange(y.shape[0]):
        for kk in range(n_block):
            k = k0 + kk
            u_bar = _seed_step(
                i, k, kk, law, leak, y[i], y_ref, noise, u_given,
                W_rT, W_inT, x_c, x_l, w_out, P, y_window, u_window, u_f_prev,
                forgetting_factor, k_p, k_d, scratch_h, scratch_px, scratch_em1, scratch_bits, diverged_at, out,
            )
            if diverged_at[i] >= 0:
                for rest in range(kk + 1, n_block):
                    for s in range(N_SIGNALS):
                        out[i, s, rest] = np.nan
                break
            coeffs = coeffs_before if k < switch_step else coeffs_after
            y_next = nonlinear_transition(y[i], y_prev[i], u_bar, coeffs)
            y_prev[i] = y[i]
            y[i] = y_next


@njit(parallel=True, cache=True, nogil=True)
def washout(x, W_rT, W_inT, leak, steps, scratch_h, scratch_em1, scratch_bits):
    """Run the reservoir update with zero input ``steps`` times (section 3.1), in place."""
    delta = W_inT.shape[1]
    for i in prange(x.shape[0]):
        zeros = np.zeros(delta)
        for _ in range(steps):
            reservoir_update(x[i], W_rT[i], W_inT[i], zeros, leak, scratch_h[i], scratch_em1[i], scratch_bits[i])

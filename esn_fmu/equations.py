"""The paper's equations, one compiled function each (sections 2 and 3.1).

These functions work on one seed's arrays and are called, unchanged, by both
the general stepper (:mod:`esn_fmu.stepper`, any plant) and the fused kernel
for built-in plants (:mod:`esn_fmu.kernel`), so the two cannot drift apart.

Storage conventions (chosen for contiguous, vectorisable inner loops):

* ``W_rT`` is the reservoir matrix transposed, ``W_rT[j, i] = W^r[i, j]``, so
  ``W^r x = sum_j W_rT[j, :] x_j`` walks rows.
* ``W_inT`` is the input layer transposed, shape ``(delta, r)``.
* ``P`` is symmetric, so ``P x = sum_j P[j, :] x_j`` also walks rows; the update
  below keeps it exactly symmetric in floating point.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "LAW_ESN_FB",
    "LAW_FEEDFORWARD",
    "LAW_FEEDBACK",
    "LAW_OPEN_LOOP",
    "reservoir_update",
    "readout",
    "rls_update",
    "pd_law",
    "control_law",
    "saturation",
    "sensor",
]

LAW_ESN_FB = 0
"""eq. (ESN+FB output): ``u_k = ū_{k-1} + u^f_k - u^f_{k-1} + u^b_k``."""
LAW_FEEDFORWARD = 1
"""eq. (TESN output), ESN and TESN: ``u_k = u^f_k``."""
LAW_FEEDBACK = 2
"""eq. (FB output): ``u_k = ū_{k-1} + u^b_k``."""
LAW_OPEN_LOOP = 3
"""TESN prior training: ``u_k`` is a given open-loop input."""


@njit(cache=True)
def reservoir_update(x, W_rT, W_inT, v, leak, h):
    """Reservoir update, eqs. (ESN-C update) and (ESN-L update), in place.

    ``x <- (1 - gamma) x + gamma tanh(W^r x + W^in v)``

    Parameters
    ----------
    x : (r,) state, overwritten with the next state.
    W_rT : (r, r) reservoir, transposed.
    W_inT : (delta, r) input layer, transposed.
    v : (delta,) input: the future references (ESN-C) or past measurements (ESN-L).
    leak : leak rate gamma.
    h : (r,) scratch space.
    """
    r = x.shape[0]
    for i in range(r):
        h[i] = 0.0
    for j in range(r):
        xj = x[j]
        for i in range(r):
            h[i] += W_rT[j, i] * xj
    for m in range(v.shape[0]):
        vm = v[m]
        for i in range(r):
            h[i] += W_inT[m, i] * vm
    keep = 1.0 - leak
    for i in range(r):
        x[i] = keep * x[i] + leak * np.tanh(h[i])


@njit(cache=True)
def readout(w, x):
    """ESN output, eq. (ESN output): ``u^f_k = w^out_k x^C_k``."""
    acc = 0.0
    for i in range(x.shape[0]):
        acc += w[i] * x[i]
    return acc


@njit(cache=True)
def rls_update(w, P, x, target, lam, Px):
    """RLS on the ESN-L (section 2.1), in place; returns ``(e, x^T P_{k-1} x)``.

    * ``e_k = w_{k-1} x^L_k - ū_{k-delta}``
    * ``P_k = P_{k-1}/lambda - P_{k-1} x x^T P_{k-1} / (lambda (lambda + x^T P_{k-1} x))``
    * ``w_k = w_{k-1} - e_k (P_k x^L_k)^T``

    ``P_k x`` is computed as ``P_{k-1} x / (lambda + x^T P_{k-1} x)``, which is
    the same vector (substitute ``P_k`` and simplify) without a second product.

    Parameters
    ----------
    w : (r,) readout ``w^out``, overwritten with ``w_k``.
    P : (r, r) symmetric inverse-correlation estimate, overwritten with ``P_k``.
    x : (r,) ESN-L state ``x^L_k``.
    target : ``ū_{k-delta}``.
    lam : forgetting factor lambda.
    Px : (r,) scratch space, left holding ``P_{k-1} x``.
    """
    r = x.shape[0]
    e = readout(w, x) - target
    for i in range(r):
        Px[i] = 0.0
    for j in range(r):
        xj = x[j]
        for i in range(r):
            Px[i] += P[j, i] * xj
    s = readout(Px, x)
    scale = 1.0 / lam
    outer = 1.0 / (lam * (lam + s))
    for i in range(r):
        pi = Px[i]
        for j in range(r):
            P[i, j] = P[i, j] * scale - (pi * Px[j]) * outer
    gain = 1.0 / (lam + s)
    for i in range(r):
        w[i] -= e * (Px[i] * gain)
    return e, s


@njit(cache=True)
def pd_law(k_p, k_d, y_ref, y_meas, y_meas_prev):
    """P-D law (section 2.2): ``u^b_k = K_P (y^d_k - ỹ_k) + K_D (ỹ_{k-1} - ỹ_k)``."""
    return k_p * (y_ref - y_meas) + k_d * (y_meas_prev - y_meas)


@njit(cache=True)
def control_law(law, u_bar_prev, u_f, u_f_prev, u_b, u_given):
    """The control law of each method, selected by a ``LAW_*`` code."""
    if law == LAW_ESN_FB:
        return u_bar_prev + u_f - u_f_prev + u_b
    if law == LAW_FEEDFORWARD:
        return u_f
    if law == LAW_FEEDBACK:
        return u_bar_prev + u_b
    return u_given


@njit(cache=True)
def saturation(u):
    """Saturation (section 3.1): ``ū_k = f_sat(u_k) = max(u_k, 0)``; NaN stays NaN."""
    if u > 0.0:
        return u
    if u <= 0.0:
        return 0.0
    return u


@njit(cache=True)
def sensor(y, noise):
    """Sensor noise (section 3.1): ``ỹ_k = y_k + N(0, sigma)``, the draw given as ``noise``."""
    return y + noise

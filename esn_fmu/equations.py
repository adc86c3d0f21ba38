"""The paper's equations, one compiled function each (sections 2 and 3.1).

These functions work on one seed's arrays and are called, unchanged, by both
the general stepper (:class:`esn_fmu.simulation.StepperLoop`, any plant) and the fused kernel
for built-in plants (:mod:`esn_fmu.kernel`), so the two cannot drift apart.

Storage conventions (chosen for contiguous, vectorisable inner loops):

* ``W_rT`` is the reservoir matrix transposed, ``W_rT[j, i] = W^r[i, j]``, so
  ``W^r x = sum_j W_rT[j, :] x_j`` walks rows.
* ``W_inT`` is the input layer transposed, shape ``(delta, r)``.
* ``P`` is symmetric, so ``P x = sum_j P[j, :] x_j`` also walks rows; the update
  below keeps it exactly symmetric in floating point.

Floating-point contraction (FMA) is allowed only in the vector loops (reservoir, ``P``,
readouts, ``tanh``).  The scalar laws (sensor, P-D, control law, saturation) are compiled
without it: where the compiler fuses ``a*b + c*d`` depends on the code around the call,
so with it the fused kernel and the general stepper differed in the last bits (1e-14);
without it they give the same bits.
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
    "tanh_inplace",
    "matvec_rows",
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


_INV_LN2 = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10


@njit(cache=True, fastmath={'contract'})
def tanh_inplace(h, em1, bits):
    """``h <- tanh(h)`` elementwise, within 3 ulp of libm, in a form the compiler vectorises.

    ``tanh|x| = E / (E + 2)`` with ``E = expm1(2|x|)``; ``expm1`` by the usual
    reduction ``2|x| = n ln2 + r``, ``|r| <= ln2 / 2``, a degree-13 Taylor
    polynomial for ``expm1(r)`` and ``2^n`` built from its exponent bits.
    ``|x| >= 20`` gives exactly ``±1``; NaN stays NaN.  ``em1`` (float64) and
    ``bits`` (int64) are scratch arrays of ``h``'s length.  Scalar libm ``tanh``
    was a third of a closed-loop step; this is about 3x faster (``benchmarks/``).
    """
    n = h.shape[0]
    for i in range(n):
        y = 2.0 * abs(h[i])
        y = 40.0 if y > 40.0 else y  # NaN stays NaN
        k = np.floor(y * _INV_LN2 + 0.5)
        r = (y - k * _LN2_HI) - k * _LN2_LO
        p = 1.0 / 6227020800.0
        p = p * r + 1.0 / 479001600.0
        p = p * r + 1.0 / 39916800.0
        p = p * r + 1.0 / 3628800.0
        p = p * r + 1.0 / 362880.0
        p = p * r + 1.0 / 40320.0
        p = p * r + 1.0 / 5040.0
        p = p * r + 1.0 / 720.0
        p = p * r + 1.0 / 120.0
        p = p * r + 1.0 / 24.0
        p = p * r + 1.0 / 6.0
        p = p * r + 0.5
        em1[i] = r + r * r * p  # expm1(r)
        bits[i] = (np.int64(k) + 1023) << 52  # the bits of 2^n
    two_n = bits.view(np.float64)
    for i in range(n):
        big = two_n[i] * em1[i] + (two_n[i] - 1.0)  # expm1(2|x|)
        h[i] = np.copysign(big / (big + 2.0), h[i])


@njit(cache=True, fastmath={'contract'})
def matvec_rows(A, x, out):
    """``out = sum_j A[j, :] x_j`` (``= A^T x``), four rows at a time.

    Walks ``A`` row by row (contiguous) and keeps ``out`` in registers across
    four rows; used for ``W^r x`` (with ``A = W_rT``), ``W^in v`` and ``P x``.
    """
    r = x.shape[0]
    m = A.shape[1]
    for i in range(m):
        out[i] = 0.0
    j = 0
    while j + 4 <= r:
        x0, x1, x2, x3 = x[j], x[j + 1], x[j + 2], x[j + 3]
        for i in range(m):
            out[i] += (A[j, i] * x0 + A[j + 1, i] * x1) + (A[j + 2, i] * x2 + A[j + 3, i] * x3)
        j += 4
    while j < r:
        xj = x[j]
        for i in range(m):
            out[i] += A[j, i] * xj
        j += 1


@njit(cache=True, fastmath={'contract'})
def reservoir_update(x, W_rT, W_inT, v, leak, h, em1, bits):
    """Reservoir update, eqs. (ESN-C update) and (ESN-L update), in place.

    ``x <- (1 - gamma) x + gamma tanh(W^r x + W^in v)``

    Parameters
    ----------
    x : (r,) state, overwritten with the next state.
    W_rT : (r, r) reservoir, transposed.
    W_inT : (delta, r) input layer, transposed.
    v : (delta,) input: the future references (ESN-C) or past measurements (ESN-L).
    leak : leak rate gamma.
    h, em1 : (r,) float64 scratch space; bits : (r,) int64 scratch space.
    """
    r = x.shape[0]
    matvec_rows(W_rT, x, h)
    delta = v.shape[0]
    for m in range(delta):
        vm = v[m]
        for i in range(r):
            h[i] += W_inT[m, i] * vm
    tanh_inplace(h, em1, bits)
    keep = 1.0 - leak
    for i in range(r):
        x[i] = keep * x[i] + leak * h[i]


@njit(cache=True, fastmath={'contract'})
def readout(w, x):
    """ESN output, eq. (ESN output): ``u^f_k = w^out_k x^C_k``."""
    acc = 0.0
    for i in range(x.shape[0]):
        acc += w[i] * x[i]
    return acc


@njit(cache=True, fastmath={'contract'})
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
    Px : (r,) scratch space.
    """
    r = x.shape[0]
    e = readout(w, x) - target
    matvec_rows(P, x, Px)  # P symmetric: sum_j P[j, :] x_j = P x
    s = readout(Px, x)
    gain = 1.0 / (lam + s)
    for i in range(r):
        w[i] -= e * (Px[i] * gain)
    # P_k = P/lambda - q q^T with q = P x / sqrt(lambda (lambda + s)): exactly symmetric,
    # two operations per element (NaN if lambda + s <= 0, i.e. P no longer positive definite)
    scale = 1.0 / lam
    root = np.sqrt(gain * scale)
    for i in range(r):
        Px[i] *= root
    for i in range(r):
        qi = Px[i]
        for j in range(r):
            P[i, j] = P[i, j] * scale - qi * Px[j]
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

"""The paper's equations, one compiled function each (sections 2 and 3.1).

These functions work on one seed's arrays and are inlined, unchanged, into both
the general stepper (:class:`esn_fmu.simulation.StepperLoop`, any plant) and the fused kernel
for built-in plants (:mod:`esn_fmu.kernel`), so the two cannot drift apart.

Storage conventions (chosen for contiguous, vectorisable inner loops):

* ``W_rT`` is the reservoir matrix transposed, ``W_rT[j, i] = W^r[i, j]``, so
  ``W^r x = sum_j W_rT[j, :] x_j`` walks rows.
* ``W_inT`` is the input layer transposed, shape ``(delta, r)``.
* ``P`` is symmetric, so ``P x = sum_j P[j, :] x_j`` also walks rows; the update
  below keeps it exactly symmetric in floating point.
* ``P`` is stored with a running scale and its latest rank-one update pending (see
  :func:`rls_update`), so each step reads and writes ``P`` once, one fused multiply-add per
  element for the update; the two reservoirs of a step share one pass over ``W_r``
  (:func:`reservoir_update_pair`).

Rounding is written out, not left to the compiler: every fused multiply-add is an explicit
:func:`fma` (IEEE ``fma``, one rounding; the compiler vectorises it), and nothing is compiled
with fast-math flags.  Where a compiler may contract ``a*b + c*d`` depends on the code around
it, so with contraction allowed the fused kernel and the general stepper differed in the last
bits (1e-14); with explicit ``fma`` they give the same bits (on a machine without FMA
instructions ``fma`` is a library call: slower, the same rounding).

The array functions (``tanh_inplace``, the mat-vecs, the reservoir updates, the readout, the RLS)
and the controller step that calls them are :func:`inlined`: LLVM inlines them into the kernels and
they keep no reference counts (they never allocate; their arrays are the caller's). As ordinary
compiled functions their calls and reference counts cost half the kernel's time again; inlined by
numba itself (``inline="always"``) they cost the same at run time but a first use waits far longer
for the fused kernel to compile, numba copying the inlined code block by block (the measurements:
docs/performance.md, "Why the kernel is built as it is").  The four scalar laws (:func:`pd_law`,
:func:`control_law`, :func:`saturation`, :func:`sensor`) are plain compiled functions, which LLVM
inlines itself.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit, types
from numba.extending import intrinsic

from . import methods as _laws

__all__ = [
    "inlined",
    "LAW_ESN_FB",
    "LAW_FEEDFORWARD",
    "LAW_FEEDBACK",
    "LAW_OPEN_LOOP",
    "fma",
    "reservoir_update",
    "reservoir_update_pair",
    "tanh_inplace",
    "add_matvec_rows",
    "add_window_rows",
    "matvec_rows",
    "matvec_rows_pair",
    "readout",
    "rls_update",
    "rls_gain",
    "rls_correct",
    "settle_rls",
    "pd_law",
    "paired",
    "control_law",
    "saturation",
    "sensor",
]

LAW_ESN_FB = _laws.LAW_ESN_FB.code
"""eq. (ESN+FB output): ``u_k = ū_{k-1} + u^f_k - u^f_{k-1} + u^b_k``."""
LAW_FEEDFORWARD = _laws.LAW_FEEDFORWARD.code
"""eq. (TESN output), ESN and TESN: ``u_k = u^f_k``."""
LAW_FEEDBACK = _laws.LAW_FEEDBACK.code
"""eq. (FB output): ``u_k = ū_{k-1} + u^b_k``."""
LAW_OPEN_LOOP = _laws.LAW_OPEN_LOOP.code
"""A prior phase's training (TESN): ``u_k`` is a given open-loop input."""


_INV_LN2 = 1.4426950408889634
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10


def inlined(fn):
    """Compile ``fn`` to be inlined by LLVM into every compiled caller, without reference counting.

    numba's ``forceinline`` marks the function ``alwaysinline`` for LLVM; ``_nrt=False`` compiles it
    without numba's reference-counted memory (the runtime's increments and decrements around every
    array it touches cost as much as the call itself).  Such a function may take views of its
    arrays but must not allocate one (numba refuses to compile an allocation there).
    """
    return njit(cache=True, forceinline=True, _nrt=False)(fn)


@intrinsic
def fma(typingctx, a, b, c):
    """``a * b + c`` with one rounding (IEEE fused multiply-add, ``llvm.fma``); vectorised in
    loops."""
    if all(isinstance(t, types.Float) for t in (a, b, c)):

        def codegen(context, builder, signature, args):
            double = llvm_ir.DoubleType()
            fn = builder.module.declare_intrinsic(
                "llvm.fma", [double], llvm_ir.FunctionType(double, [double] * 3)
            )
            return builder.call(
                fn,
                [context.cast(builder, v, t, types.float64) for v, t in zip(args, signature.args)],
            )

        return types.float64(a, b, c), codegen
    return None


@inlined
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
        k = np.floor(fma(y, _INV_LN2, 0.5))
        r = fma(-k, _LN2_LO, fma(-k, _LN2_HI, y))
        p = 1.0 / 6227020800.0
        p = fma(p, r, 1.0 / 479001600.0)
        p = fma(p, r, 1.0 / 39916800.0)
        p = fma(p, r, 1.0 / 3628800.0)
        p = fma(p, r, 1.0 / 362880.0)
        p = fma(p, r, 1.0 / 40320.0)
        p = fma(p, r, 1.0 / 5040.0)
        p = fma(p, r, 1.0 / 720.0)
        p = fma(p, r, 1.0 / 120.0)
        p = fma(p, r, 1.0 / 24.0)
        p = fma(p, r, 1.0 / 6.0)
        p = fma(p, r, 0.5)
        em1[i] = fma(r * r, p, r)  # expm1(r)
        bits[i] = (np.int64(k) + 1023) << 52  # the bits of 2^n
    two_n = bits.view(np.float64)
    for i in range(n):
        big = fma(two_n[i], em1[i], two_n[i] - 1.0)  # expm1(2|x|)
        h[i] = np.copysign(big / (big + 2.0), h[i])


@inlined
def _add_rows(A, base, x, start, n, out):
    """``out += sum_{j < n} A[base + j, :] x[start + j]``, four rows at a time, one fused
    multiply-add per element in row order (the order of every product with ``W_in`` and
    ``W_r``)."""
    m = A.shape[1]
    j = 0
    while j + 4 <= n:
        c, r = start + j, base + j
        x0, x1, x2, x3 = x[c], x[c + 1], x[c + 2], x[c + 3]
        for i in range(m):
            out[i] = fma(
                A[r + 3, i],
                x3,
                fma(A[r + 2, i], x2, fma(A[r + 1, i], x1, fma(A[r, i], x0, out[i]))),
            )
        j += 4
    while j < n:
        xj, r = x[start + j], base + j
        for i in range(m):
            out[i] = fma(A[r, i], xj, out[i])
        j += 1


@inlined
def add_matvec_rows(A, x, out):
    """``out += sum_j A[j, :] x_j`` (``+= A^T x``), four rows at a time (:func:`_add_rows`):
    used by :func:`matvec_rows`; :func:`matvec_rows_pair` keeps the same order."""
    _add_rows(A, 0, x, 0, x.shape[0], out)


@inlined
def matvec_rows(A, x, out):
    """``out = sum_j A[j, :] x_j`` (``= A^T x``) in :func:`add_matvec_rows`' order; used for
    ``W^r x`` (with ``A = W_rT``)."""
    for i in range(A.shape[1]):
        out[i] = 0.0
    add_matvec_rows(A, x, out)


@inlined
def matvec_rows_pair(A, x, y, out_x, out_y):
    """``out_x = A^T x`` and ``out_y = A^T y`` in one pass over ``A``, each sum in
    :func:`matvec_rows`' order."""
    r = x.shape[0]
    m = A.shape[1]
    for i in range(m):
        out_x[i] = 0.0
        out_y[i] = 0.0
    j = 0
    while j + 4 <= r:
        x0, x1, x2, x3 = x[j], x[j + 1], x[j + 2], x[j + 3]
        y0, y1, y2, y3 = y[j], y[j + 1], y[j + 2], y[j + 3]
        for i in range(m):
            a0, a1, a2, a3 = A[j, i], A[j + 1, i], A[j + 2, i], A[j + 3, i]
            out_x[i] = fma(a3, x3, fma(a2, x2, fma(a1, x1, fma(a0, x0, out_x[i]))))
            out_y[i] = fma(a3, y3, fma(a2, y2, fma(a1, y1, fma(a0, y0, out_y[i]))))
        j += 4
    while j < r:
        xj, yj = x[j], y[j]
        for i in range(m):
            out_x[i] = fma(A[j, i], xj, out_x[i])
            out_y[i] = fma(A[j, i], yj, out_y[i])
        j += 1


@inlined
def add_window_rows(A, v, start, out):
    """``out += sum_b sum_j A[b w + j, :] v[b, start + j]`` for each block ``b`` of ``v`` (one
    window per output) and tap ``j < w``, ``w = A.shape[0] / v.shape[0]``: ``W^in v``, block after
    block in :func:`_add_rows`' order (the window of the references read in place, from column
    ``start``)."""
    width = A.shape[0] // v.shape[0]
    for b in range(v.shape[0]):
        _add_rows(A, b * width, v[b], start, width, out)


@inlined
def _leaky_tanh(x, W_inT, v, start, leak, h, em1, bits):
    """``x <- (1 - gamma) x + gamma tanh(h + W^in v)``, with ``h = W^r x`` on entry
    (overwritten); ``v`` is ``(blocks, ...)``, the window of block ``b`` its columns ``start ..
    start + width - 1``, meeting rows ``b width .. (b + 1) width - 1`` of ``W_inT``."""
    r = x.shape[0]
    add_window_rows(W_inT, v, start, h)
    tanh_inplace(h, em1, bits)
    keep = 1.0 - leak
    for i in range(r):
        x[i] = fma(leak, h[i], keep * x[i])


@inlined
def reservoir_update(x, W_rT, W_inT, v, leak, h, em1, bits, start=0):
    """Reservoir update, eqs. (ESN-C update) and (ESN-L update), in place.

    ``x <- (1 - gamma) x + gamma tanh(W^r x + W^in v)``

    Parameters
    ----------
    x : (r,) state, overwritten with the next state.
    W_rT : (r, r) reservoir, transposed.
    W_inT : (p delta, r) input layer, transposed.
    v : (p, delta) input, a window per output: the future references (ESN-C) or past
        measurements (ESN-L); the paper's plant has one output (``p = 1``).  With ``start``, the
        windows are the columns ``start .. start + delta - 1`` of a longer ``v``.
    leak : leak rate gamma.
    h, em1 : (r,) float64 scratch space; bits : (r,) int64 scratch space.
    """
    matvec_rows(W_rT, x, h)
    _leaky_tanh(x, W_inT, v, start, leak, h, em1, bits)


@inlined
def reservoir_update_pair(
    x_c, v_c, x_l, v_l, W_rT, W_inT, leak, h_c, h_l, em1, bits, start_c=0, start_l=0
):
    """Both reservoir updates of a step (ESN-C with ``v_c``, ESN-L with ``v_l``, each from its
    column ``start_*``) with one pass over ``W_r``.

    The same numbers as ``reservoir_update(x_c, ..., v_c, ...)`` then ``reservoir_update(x_l, ...,
    v_l, ...)`` (the reservoirs share ``W_r`` and ``W_in``, section 3.1); ``h_c`` and ``h_l`` are
    (r,) scratch space.
    """
    matvec_rows_pair(W_rT, x_c, x_l, h_c, h_l)
    _leaky_tanh(x_c, W_inT, v_c, start_c, leak, h_c, em1, bits)
    _leaky_tanh(x_l, W_inT, v_l, start_l, leak, h_l, em1, bits)


@inlined
def readout(w, x):
    """ESN output, eq. (ESN output): ``u^f_k = w^out_k x^C_k``.

    Summed in four interleaved partial sums, ``((s_0 + s_1) + (s_2 + s_3))`` with ``s_m`` over
    ``i = m (mod 4)``: four independent chains instead of one, about 3x faster (``benchmarks/``),
    the same order for every seed and engine.
    """
    n = x.shape[0]
    s0 = s1 = s2 = s3 = 0.0
    i = 0
    while i + 4 <= n:
        s0 = fma(w[i], x[i], s0)
        s1 = fma(w[i + 1], x[i + 1], s1)
        s2 = fma(w[i + 2], x[i + 2], s2)
        s3 = fma(w[i + 3], x[i + 3], s3)
        i += 4
    while i < n:
        s0 = fma(w[i], x[i], s0)
        i += 1
    return (s0 + s1) + (s2 + s3)


_RESCALE_BEYOND = 2.0**32
""":func:`rls_update` folds the running scale ``c`` into ``P`` when it passes ``2^32`` (or
``2^-32``)."""


@inlined
def rls_update(w, P, q, p_scale, x, target, lam, Px):
    """RLS on the ESN-L (section 2.1), in place; returns ``(e, x^T P_{k-1} x)``.

    * ``e_k = w_{k-1} x^L_k - ū_{k-delta}``
    * ``P_k = P_{k-1}/lambda - P_{k-1} x x^T P_{k-1} / (lambda (lambda + x^T P_{k-1} x))``
    * ``w_k = w_{k-1} - e_k (P_k x^L_k)^T``

    One readout row: :func:`rls_gain` (``P``'s update, shared by every row of a readout with
    several inputs) then :func:`rls_correct` (the row's error and update).

    Parameters
    ----------
    w : (r,) readout ``w^out``, overwritten with ``w_k``. P, q, p_scale : (r, r), (r,), (1,) the
    stored RLS matrix, its pending update and its scale, advanced. x : (r,) ESN-L state ``x^L_k``.
    target : ``ū_{k-delta}``. lam : forgetting factor lambda. Px : (r,) scratch space.
    """
    s, gain = rls_gain(P, q, p_scale, x, lam, Px)
    return rls_correct(w, x, target, Px, gain), s


@inlined
def rls_gain(P, q, p_scale, x, lam, Px):
    """The part of the RLS step every readout row shares: ``P_{k-1} x`` into ``Px``, and ``P``
    advanced to ``P_k``; returns ``(s, 1 / (lambda + s))`` with ``s = x^T P_{k-1} x``.

    ``P_k x`` is ``P_{k-1} x / (lambda + s)`` (substitute ``P_k`` and simplify), so no second
    product is needed.

    Storage: the RLS matrix is ``c (P - q q^T)`` with a running scale ``c = p_scale[0]``.
    The forgetting factor then only changes ``c`` (``c_k = c_{k-1} / lambda``) instead of
    multiplying every element, and the rank-one update is ``P - q q^T`` with
    ``q = P_{k-1} x sqrt(1 / (c_{k-1} (lambda + s)))`` -- one fused multiply-add per element,
    and exactly symmetric.  The update is left *pending* in ``q`` and applied at the next call,
    in the same pass over ``P`` that forms ``P_{k-1} x``: each step reads and writes ``P``
    once.  ``q = 0``, ``c = 1`` before the first step; :func:`settle_rls` folds the pending
    update and the scale into ``P`` to read the matrix, and is applied here whenever ``c``
    passes ``2^±32`` (a few times per 100,000 steps at ``lambda = 0.999``), so ``P`` keeps
    its magnitude however long the run.  A NaN when ``lambda + s <= 0`` (``P`` no longer
    positive definite) marks the seed diverged.
    """
    r = x.shape[0]
    c = p_scale[0]
    if c > _RESCALE_BEYOND or c < 1.0 / _RESCALE_BEYOND:
        settle_rls(P, q, p_scale)
        c = 1.0
    # P <- P - q q^T (the pending update) and Px = P x, four rows at a time in matvec_rows' order
    for i in range(r):
        Px[i] = 0.0
    j = 0
    while j + 4 <= r:
        x0, x1, x2, x3 = x[j], x[j + 1], x[j + 2], x[j + 3]
        q0, q1, q2, q3 = -q[j], -q[j + 1], -q[j + 2], -q[j + 3]
        for i in range(r):
            qi = q[i]
            p0 = fma(q0, qi, P[j, i])
            p1 = fma(q1, qi, P[j + 1, i])
            p2 = fma(q2, qi, P[j + 2, i])
            p3 = fma(q3, qi, P[j + 3, i])
            P[j, i], P[j + 1, i], P[j + 2, i], P[j + 3, i] = p0, p1, p2, p3
            Px[i] = fma(p3, x3, fma(p2, x2, fma(p1, x1, fma(p0, x0, Px[i]))))
        j += 4
    while j < r:
        xj, qj = x[j], -q[j]
        for i in range(r):
            p = fma(qj, q[i], P[j, i])
            P[j, i] = p
            Px[i] = fma(p, xj, Px[i])
        j += 1
    for i in range(r):
        Px[i] *= c  # P_{k-1} x
    s = readout(Px, x)
    gain = 1.0 / (lam + s)
    root = np.sqrt(gain / c)
    for i in range(r):
        q[i] = Px[i] * root
    p_scale[0] = c / lam
    return s, gain


@inlined
def rls_correct(w, x, target, Px, gain):
    """One readout row's RLS step after :func:`rls_gain`: ``e = w x - target``,
    ``w <- w - e gain P_{k-1} x`` (``= w - e P_k x``); returns ``e``."""
    e = readout(w, x) - target
    for i in range(x.shape[0]):
        w[i] = fma(-e, Px[i] * gain, w[i])
    return e


@inlined
def settle_rls(P, q, p_scale):
    """Fold the pending update and the scale of :func:`rls_update` into ``P`` in place
    (``P <- c (P - q q^T)``, ``q <- 0``, ``c <- 1``): ``P`` is then the RLS matrix itself."""
    r = q.shape[0]
    c = p_scale[0]
    for j in range(r):
        qj = -q[j]
        for i in range(r):
            P[j, i] = c * fma(qj, q[i], P[j, i])
    q[:] = 0.0
    p_scale[0] = 1.0


@njit(cache=True)
def pd_law(k_p, k_d, error, change):
    """P-D law (section 2.2): ``u^b_k = K_P (y^d_k - ỹ_k) + K_D (ỹ_{k-1} - ỹ_k)``, given the error
    ``y^d_k - ỹ_k`` and the change ``ỹ_{k-1} - ỹ_k`` (each through :func:`paired` for a plant
    with several outputs)."""
    return k_p * error + k_d * change


@njit(cache=True)
def paired(G, i, values):
    """``sum_j G[i, j] values[j]``: what input ``i``'s P-D law sees of the outputs' ``values``
    (``G`` the pairing of inputs with outputs, or a gain matrix; for one output ``1 * v = v``
    exactly)."""
    acc = G[i, 0] * values[0]
    for j in range(1, values.shape[0]):
        acc += G[i, j] * values[j]
    return acc


@njit(cache=True)
def control_law(law, u_bar_prev, u_f, u_f_prev, u_b, u_given):
    """The control law of each method (:data:`esn_fmu.methods.LAWS`), selected by its code."""
    if law == LAW_ESN_FB:
        return u_bar_prev + u_f - u_f_prev + u_b
    if law == LAW_FEEDFORWARD:
        return u_f
    if law == LAW_FEEDBACK:
        return u_bar_prev + u_b
    return u_given


@njit(cache=True)
def saturation(u, u_min, u_max):
    """Saturation: ``ū_k`` is ``u_k`` clipped to the actuator's range ``[u_min, u_max]``; NaN stays
    NaN.

    The paper's ``f_sat(u_k) = max(u_k, 0)`` (section 3.1) is ``u_min = 0, u_max = inf``, what the
    built-in plants and an FMU input without a declared range use (the same bits: ``u >= inf`` never
    holds for a finite ``u``, and ``inf`` stays ``inf``).
    """
    if u >= u_max:
        return u_max
    if u > u_min:
        return u
    if u <= u_min:
        return u_min
    return u


@njit(cache=True)
def sensor(y, noise):
    """Sensor noise (section 3.1): ``ỹ_k = y_k + N(0, sigma)``, the draw given as ``noise``."""
    return y + noise

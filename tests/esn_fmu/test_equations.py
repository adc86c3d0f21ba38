"""Each equation of the paper, checked on one step against values worked out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from esn_fmu.equations import (
    LAW_ESN_FB,
    LAW_FEEDBACK,
    LAW_FEEDFORWARD,
    LAW_OPEN_LOOP,
    control_law,
    pd_law,
    readout,
    reservoir_update,
    reservoir_update_pair,
    rls_update,
    settle_rls,
    saturation,
    sensor,
)
from plant_models import NONLINEAR_1, NONLINEAR_2, nonlinear_transition


def test_reservoir_update_is_the_leaky_tanh_of_section_2_1():
    # W_r = [[0.1, -0.2], [0.3, 0]], W_in = [[0.5], [-0.4]], x = [0.2, -0.1], v = [1], gamma = 0.8
    # W_r x + W_in v = [0.02 + 0.02 + 0.5, 0.06 - 0.4] = [0.54, -0.34]
    # x' = 0.2 x + 0.8 tanh(.) = [0.04 + 0.8 tanh 0.54, -0.02 - 0.8 tanh 0.34]
    W_r = np.array([[0.1, -0.2], [0.3, 0.0]])
    W_in = np.array([[0.5], [-0.4]])
    x = np.array([0.2, -0.1])
    reservoir_update(
        x,
        W_r.T.copy(),
        W_in.T.copy(),
        np.array([[1.0]]),  # one output's window of one tap
        0.8,
        np.zeros(2),
        np.zeros(2),
        np.zeros(2, dtype=np.int64),
    )
    assert x == pytest.approx([0.4343903733402595, -0.2819819158469643], abs=1e-15)


def test_fma_rounds_once_in_scalar_code_and_in_vectorised_loops():
    from numba import njit

    from esn_fmu.equations import fma

    a, b = 1.0 + 2.0**-30, 1.0 - 2.0**-30  # a * b = 1 - 2^-60 exactly, which rounds to 1.0
    assert a * b - 1.0 == 0.0

    @njit
    def fused(x, y, z, out):
        for i in range(x.shape[0]):
            out[i] = fma(x[i], y[i], z[i])

    n = 37  # a vector loop and its remainder
    out = np.empty(n)
    fused(np.full(n, a), np.full(n, b), np.full(n, -1.0), out)
    assert (out == -(2.0**-60)).all()


def test_readout_is_the_dot_product_of_w_out_and_the_state():
    assert readout(np.array([0.5, -2.0, 1.0]), np.array([2.0, 0.25, 3.0])) == 1.0 - 0.5 + 3.0
    # nine terms: partial sums over i = 0, 1, 2, 3 (mod 4), then (s0 + s1) + (s2 + s3)
    w, x = np.arange(1.0, 10.0), np.full(9, 0.5)
    assert readout(w, x) == ((0.5 * (1 + 5 + 9) + 0.5 * (2 + 6)) + (0.5 * (3 + 7) + 0.5 * (4 + 8)))


def _pending(r: int) -> tuple[np.ndarray, np.ndarray]:
    """Nothing pending: ``q = 0``, ``p_scale = 1``."""
    return np.zeros(r), np.ones(1)


def test_rls_update_follows_the_papers_error_p_and_w_equations():
    # P_{k-1} = I/2 (alpha = 2), w = [0.1, -0.2], x = [1, 2], target u_bar_{k-delta} = 0.3, lambda
    # = 0.5
    # e = 0.1 - 0.4 - 0.3 = -0.6;  P x = [0.5, 1];  x^T P x = 2.5
    # P_k = I - [[.25, .5], [.5, 1]] / (0.5 * 3) = [[5/6, -1/3], [-1/3, 1/3]]
    # P_k x = [1/6, 1/3];  w_k = w + 0.6 P_k x = [0.2, 0.0]
    w = np.array([0.1, -0.2])
    P = np.eye(2) / 2.0
    q, p_scale = _pending(2)
    e, s = rls_update(w, P, q, p_scale, np.array([1.0, 2.0]), 0.3, 0.5, np.zeros(2))
    assert e == pytest.approx(-0.6, abs=1e-15)
    assert s == pytest.approx(2.5, abs=1e-15)
    assert w == pytest.approx([0.2, 0.0], abs=1e-15)
    # P_k is pending: stored as c (P - q q^T) with c = 1 / lambda = 2 and q = P_{k-1} x /
    # sqrt(c_{k-1} (lambda + s))
    assert P == pytest.approx(np.eye(2) / 2.0, abs=0)
    assert p_scale[0] == 2.0 and q == pytest.approx(np.array([0.5, 1.0]) / np.sqrt(3.0), abs=1e-15)
    settle_rls(P, q, p_scale)
    assert P == pytest.approx(np.array([[5 / 6, -1 / 3], [-1 / 3, 1 / 3]]), abs=1e-15)
    assert not q.any() and p_scale[0] == 1.0


def test_the_pending_rank_one_update_gives_the_papers_rls_step_after_step():
    """Forty steps of the stored form against the paper's equations written out in numpy."""
    rng = np.random.default_rng(1)
    r, lam = 7, 0.97
    w, P = rng.standard_normal(r) * 0.1, np.eye(r) / 2.0
    w_ref, P_ref = w.copy(), P.copy()
    q, p_scale = _pending(r)
    for _ in range(40):
        x, target = rng.uniform(-1, 1, r), rng.standard_normal()
        e_ref = w_ref @ x - target
        P_ref = P_ref / lam - (P_ref @ np.outer(x, x) @ P_ref) / (lam * (lam + x @ P_ref @ x))
        w_ref = w_ref - e_ref * (P_ref @ x)
        e, _ = rls_update(w, P, q, p_scale, x, target, lam, np.zeros(r))
        assert e == pytest.approx(e_ref, abs=1e-12)
    np.testing.assert_allclose(w, w_ref, rtol=0, atol=1e-11)
    settle_rls(P, q, p_scale)
    np.testing.assert_allclose(P, P_ref, rtol=1e-10, atol=1e-12)


def test_rls_folds_its_running_scale_into_p_before_it_leaves_2_to_the_32():
    """lambda = 0.5 doubles the scale each step: past 2^32 it is folded into P (same matrix, to
    rounding)."""
    rng = np.random.default_rng(3)
    r, lam = 5, 0.5
    w, P = rng.standard_normal(r) * 0.1, np.eye(r)
    w_ref, P_ref = w.copy(), P.copy()
    q, p_scale = _pending(r)
    scales = []
    for _ in range(40):
        x, target = rng.uniform(-1, 1, r) * 1e-3, rng.standard_normal() * 1e-3
        e_ref = w_ref @ x - target
        P_ref = P_ref / lam - (P_ref @ np.outer(x, x) @ P_ref) / (lam * (lam + x @ P_ref @ x))
        w_ref = w_ref - e_ref * (P_ref @ x)
        rls_update(w, P, q, p_scale, x, target, lam, np.zeros(r))
        scales.append(p_scale[0])
    assert max(scales) == 2.0**33 and min(scales) == 2.0  # folded once the scale passed 2^32
    np.testing.assert_allclose(w, w_ref, rtol=1e-9)
    settle_rls(P, q, p_scale)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9)


def test_rls_keeps_p_exactly_symmetric():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((6, 6))
    P = A @ A.T + np.eye(6)
    w = rng.standard_normal(6)
    q, p_scale = _pending(6)
    for _ in range(50):
        rls_update(
            w, P, q, p_scale, rng.standard_normal(6), rng.standard_normal(), 0.97, np.zeros(6)
        )
        assert np.array_equal(P, P.T)
    settle_rls(P, q, p_scale)
    assert np.array_equal(P, P.T)


def test_both_reservoir_updates_in_one_pass_equal_two_separate_updates_bit_for_bit():
    rng = np.random.default_rng(2)
    r, delta = 9, 3  # r not a multiple of 4: the remainder rows too
    W_rT, W_inT = rng.uniform(-0.3, 0.3, (r, r)), rng.uniform(-1, 1, (delta, r))
    x_c, x_l, v_c, v_l = (
        rng.uniform(-1, 1, r),
        rng.uniform(-1, 1, r),
        rng.uniform(0, 2, (1, delta)),
        rng.uniform(0, 2, (1, delta)),
    )
    scratch = lambda: (np.zeros(r), np.zeros(r), np.zeros(r, dtype=np.int64))  # noqa: E731
    a_c, a_l = x_c.copy(), x_l.copy()
    reservoir_update(a_c, W_rT, W_inT, v_c, 0.8, *scratch())
    reservoir_update(a_l, W_rT, W_inT, v_l, 0.8, *scratch())
    h_c, em1, bits = scratch()
    reservoir_update_pair(x_c, v_c, x_l, v_l, W_rT, W_inT, 0.8, h_c, np.zeros(r), em1, bits)
    assert np.array_equal(x_c, a_c) and np.array_equal(x_l, a_l)


def test_pd_law_is_proportional_on_error_and_derivative_on_measurement():
    # y^d = 1, y_meas = 0.8, y_meas_prev = 0.7: K_P (1 - 0.8) + K_D (0.7 - 0.8) = 2e-4 - 1e-6
    assert pd_law(1e-3, 1e-5, 1.0 - 0.8, 0.7 - 0.8) == pytest.approx(1.99e-4, abs=1e-18)


def test_a_windows_blocks_meet_their_own_rows_of_the_input_layer():
    """Two outputs' windows (p = 2, delta = 2): W^in v is the sum of each block against its rows,
    as one window of all four taps gives it."""
    rng = np.random.default_rng(3)
    r = 5
    W_rT, W_inT = rng.uniform(-0.3, 0.3, (r, r)), rng.uniform(-1, 1, (4, r))
    x, v = rng.uniform(-1, 1, r), rng.uniform(0, 2, (2, 2))
    scratch = lambda: (np.zeros(r), np.zeros(r), np.zeros(r, dtype=np.int64))  # noqa: E731
    blocks, whole = x.copy(), x.copy()
    reservoir_update(blocks, W_rT, W_inT, v, 0.8, *scratch())
    reservoir_update(whole, W_rT, W_inT, v.reshape(1, 4), 0.8, *scratch())
    expected = 0.2 * x + 0.8 * np.tanh(W_rT.T @ x + W_inT.T @ v.ravel())
    assert np.allclose(blocks, expected, rtol=0, atol=1e-14)
    assert np.allclose(blocks, whole, rtol=0, atol=1e-15)


def test_paired_is_the_pairing_matrix_times_the_outputs_values():
    from esn_fmu.equations import paired

    G = np.array([[0.0, 1.0], [2.0, -1.0]])  # input 0 sees output 1; input 1 sees 2 e_0 - e_1
    e = np.array([0.5, -0.25])
    assert paired(G, 0, e) == -0.25 and paired(G, 1, e) == 1.25
    assert paired(np.ones((1, 1)), 0, np.array([-0.0])) == 0.0  # one output: the value itself
    assert np.signbit(paired(np.ones((1, 1)), 0, np.array([-0.0])))


def test_several_readout_rows_share_one_rls_gain_each_with_its_own_error():
    """A readout of two rows: one rls_gain (P's update) then rls_correct per row equals each row's
    own single-row RLS step from the same P."""
    from esn_fmu.equations import rls_correct, rls_gain

    rng = np.random.default_rng(5)
    r = 6
    x = rng.uniform(-1, 1, r)
    W = rng.standard_normal((2, r))
    targets = (0.3, -0.7)
    P0 = np.eye(r) / 0.1
    shared_P, q, p_scale, Px = P0.copy(), np.zeros(r), np.ones(1), np.zeros(r)
    W_shared = W.copy()
    s, gain = rls_gain(shared_P, q, p_scale, x, 0.999, Px)
    errors = [rls_correct(W_shared[i], x, targets[i], Px, gain) for i in range(2)]
    for i in range(2):
        w = W[i].copy()
        P, q_i, c_i = P0.copy(), np.zeros(r), np.ones(1)
        e_i, s_i = rls_update(w, P, q_i, c_i, x, targets[i], 0.999, np.zeros(r))
        assert (e_i, s_i) == (errors[i], s)
        np.testing.assert_array_equal(w, W_shared[i])
        np.testing.assert_array_equal(q_i, q)


@pytest.mark.parametrize(
    ("law", "expected"),
    [
        (LAW_ESN_FB, 0.2 + 0.5 - 0.45 + 0.01),  # u = u_bar_{k-1} + u^f_k - u^f_{k-1} + u^b_k
        (LAW_FEEDFORWARD, 0.5),  # ESN and TESN: u = u^f_k
        (LAW_FEEDBACK, 0.2 + 0.01),  # FB: u = u_bar_{k-1} + u^b_k
        (LAW_OPEN_LOOP, 0.77),  # TESN prior: the given input
    ],
)
def test_control_law_of_each_method(law, expected):
    assert control_law(law, 0.2, 0.5, 0.45, 0.01, 0.77) == pytest.approx(expected, abs=1e-15)


@pytest.mark.parametrize(("u", "expected"), [(0.3, 0.3), (-0.3, 0.0), (0.0, 0.0), (1e300, 1e300)])
def test_the_paper_s_saturation_is_0_5_u_1_plus_sign_u(u, expected):
    """f_sat, section 3.1: the actuator range [0, inf)."""
    assert saturation(u, 0.0, np.inf) == 0.5 * u * (1 + np.sign(u)) == expected


@pytest.mark.parametrize(
    ("u", "expected"),
    [
        (-30.0, -24.0),
        (-24.0, -24.0),
        (3.5, 3.5),
        (24.0, 24.0),
        (99.0, 24.0),
        (np.inf, 24.0),
        (-np.inf, -24.0),
    ],
)
def test_saturation_clips_to_a_bipolar_actuator_range(u, expected):
    assert saturation(u, -24.0, 24.0) == expected


@pytest.mark.parametrize("limits", [(0.0, np.inf), (-24.0, 24.0)])
def test_saturation_keeps_nan_so_divergence_is_seen(limits):
    assert math.isnan(saturation(float("nan"), *limits))


def test_sensor_adds_the_noise_draw():
    assert sensor(1.25, -0.01) == 1.24


def test_nonlinear_1_transition():
    # 2 y^3 = 1/(5 + 1) + (7 tanh(atanh(1/7)))^8 = 7/6  ->  y = (7/12)^(1/3)
    y = nonlinear_transition(1.0, 1.0, math.atanh(1 / 7), NONLINEAR_1.as_array())
    assert y == pytest.approx(0.8355496558274308, rel=1e-14)
    # from rest: 2 y^3 = 2^8  ->  y = 128^(1/3)
    assert nonlinear_transition(
        0.0, 0.0, math.atanh(2 / 7), NONLINEAR_1.as_array()
    ) == pytest.approx(5.039684199579492, rel=1e-14)


def test_nonlinear_2_transition():
    # y^3 = 1/(7 + 1) + (9 tanh(atanh(1/9)))^3 = 9/8
    y = nonlinear_transition(1.0, 1.0, math.atanh(1 / 9), NONLINEAR_2.as_array())
    assert y == pytest.approx(1.040041911525952, rel=1e-14)


def test_a_unit_step_needs_a_steady_input_near_0_155_on_nonlinear_1():
    # at y = 1 steady: (7 tanh u)^8 = 2 - 1/6
    u = math.atanh((2 - 1 / 6) ** (1 / 8) / 7)
    assert u == pytest.approx(0.155, abs=5e-4)
    assert nonlinear_transition(1.0, 1.0, u, NONLINEAR_1.as_array()) == pytest.approx(
        1.0, rel=1e-12
    )


def test_the_vectorised_tanh_is_within_3_ulp_of_libm():
    from esn_fmu.equations import tanh_inplace

    x = np.concatenate(
        [
            np.linspace(-25, 25, 100_001),
            np.logspace(-300, 1, 2000),
            -np.logspace(-300, 1, 2000),
            [0.0, 19.0, 20.0, 1e300],
        ]
    )
    h = x.copy()
    tanh_inplace(h, np.empty_like(h), np.empty(h.size, dtype=np.int64))
    ref = np.tanh(x)
    assert (np.abs(h - ref) <= 3 * np.spacing(np.abs(ref))).all()
    assert h[-1] == 1.0 and h[-2] == 1.0


def test_the_vectorised_tanh_keeps_nan():
    from esn_fmu.equations import tanh_inplace

    h = np.array([np.nan, 0.5])
    tanh_inplace(h, np.empty(2), np.empty(2, dtype=np.int64))
    assert np.isnan(h[0]) and h[1] == pytest.approx(math.tanh(0.5), rel=1e-15)


def _host_has_fma() -> bool:
    from llvmlite import binding as llvm

    features = llvm.get_host_cpu_features()
    return bool(features.get("fma")) and bool(features.get("avx2"))


@pytest.mark.skipif(not _host_has_fma(), reason="packed FMA needs AVX2 and FMA")
@pytest.mark.parametrize(
    ("name", "at_least"),
    [
        ("rls_update", 8),  # the P pass: 4 rows x (update + P x) per vector of columns
        ("matvec_rows_pair", 8),  # W_r [x_c x_l]: 4 rows x 2 states
        ("tanh_inplace", 12),  # the polynomial
    ],
)
def test_the_hot_loops_compile_to_packed_fused_multiply_adds(name, at_least):
    """The speed rests on these loops vectorising; a change that stops it fails here, not only in
    a benchmark."""
    import re

    from numba import njit

    from esn_fmu import equations

    r = 50
    args = {
        "rls_update": (
            np.zeros(r),
            np.eye(r),
            np.zeros(r),
            np.ones(1),
            np.ones(r),
            0.1,
            0.999,
            np.zeros(r),
        ),
        "matvec_rows_pair": (np.eye(r), np.ones(r), np.ones(r), np.zeros(r), np.zeros(r)),
        "tanh_inplace": (np.ones(r), np.zeros(r), np.zeros(r, dtype=np.int64)),
    }[name]
    fresh = njit(
        getattr(equations, name).py_func
    )  # compiled here: numba shows no assembly of cached code
    fresh(*args)
    asm = "\n".join(fresh.inspect_asm().values())
    packed = re.findall(r"\bvfn?m(?:add|sub)\d{3}pd\s+[^\n]*%[yz]mm", asm)
    assert len(packed) >= at_least, f"{name}: {len(packed)} packed FMAs"

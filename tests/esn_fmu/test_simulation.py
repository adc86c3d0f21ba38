"""One closed-loop step of each method, against the paper's equations written out by hand."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from esn_fmu.state import ControllerState, Fixed, Histories, Learned, Scratch
from esn_fmu.equations import LAW_ESN_FB, LAW_FEEDBACK, LAW_FEEDFORWARD
from esn_fmu.kernel import controller_step_batch
from esn_fmu.signals import SISO

W_R = np.array([[0.1, -0.2], [0.3, 0.0]])
W_IN = np.array([[0.5, 0.1], [-0.4, 0.2]])  # r x delta
X_C = np.array([0.2, -0.1])
X_L = np.array([0.05, 0.3])
W_OUT = np.array([0.1, -0.2])
LAM, KP, KD, GAMMA = 0.5, 1e-3, 1e-5, 0.8
Y, NOISE = 0.79, 0.01  # y_k and its noise draw: y_meas = 0.8
Y_WINDOW = [0.6, 0.7]  # [y_meas_{k-2}, y_meas_{k-1}]
U_WINDOW = [0.3, 0.2]  # [u_bar_{k-2}, u_bar_{k-1}]
U_F_PREV = 0.45
Y_REF = np.array([1.0, 1.1, 1.2])  # y^d_k and the look-ahead y^d_{k+1}, y^d_{k+2}


def tiny_state() -> ControllerState:
    one = lambda v: np.array([v], dtype=float)  # noqa: E731
    return ControllerState(
        fixed=Fixed(
            W_rT=W_R.T.copy()[None],
            W_inT=W_IN.T.copy()[None],
            forgetting_factor=one(LAM),
            k_p=one(KP),
            k_d=one(KD),
            u_min=one(0.0),
            u_max=one(np.inf),
        ),
        learned=Learned.start(w_out=W_OUT.copy()[None], P=(np.eye(2) / 2.0)[None]),
        histories=Histories(
            x_c=X_C.copy()[None],
            x_l=X_L.copy()[None],
            y_window=np.array([Y_WINDOW]),
            u_window=np.array([U_WINDOW]),
            u_f_prev=one(U_F_PREV),
            diverged_at=np.array([-1], dtype=np.int64),
        ),
        scratch=Scratch.zeros(1, 2),
        x_washed=X_C.copy()[None],
    )


def by_hand(method: str) -> dict[str, object]:
    """The paper's equations for one step, in the order of its block diagram."""
    y_meas = Y + NOISE
    x_l, P, w = X_L, np.eye(2) / 2.0, W_OUT
    learns = method != "fb"
    if learns:  # RLS on ESN-L: e_k = w_{k-1} x^L_k - u_bar_{k-delta}
        e = w @ x_l - U_WINDOW[0]
        P = P / LAM - (P @ np.outer(x_l, x_l) @ P) / (LAM * (LAM + x_l @ P @ x_l))
        w = w - e * (P @ x_l)
    u_f = w @ X_C if method in ("esn+fb", "esn") else 0.0
    u_b = (
        KP * (Y_REF[0] - y_meas) + KD * (Y_WINDOW[1] - y_meas)
        if method in ("esn+fb", "fb")
        else 0.0
    )
    u = {"esn+fb": U_WINDOW[1] + u_f - U_F_PREV + u_b, "esn": u_f, "fb": U_WINDOW[1] + u_b}[method]
    u_bar = max(u, 0.0)
    x_c_next, x_l_next = X_C, X_L
    if learns:
        x_c_next = (1 - GAMMA) * X_C + GAMMA * np.tanh(W_R @ X_C + W_IN @ Y_REF[1:])
        x_l_next = (1 - GAMMA) * X_L + GAMMA * np.tanh(
            W_R @ X_L + W_IN @ np.array([Y_WINDOW[1], y_meas])
        )
    return dict(
        y=Y, y_meas=y_meas, u=u, u_bar=u_bar, u_f=u_f, u_b=u_b, w=w, P=P, x_c=x_c_next, x_l=x_l_next
    )


@pytest.mark.parametrize(
    ("method", "law"), [("esn+fb", LAW_ESN_FB), ("esn", LAW_FEEDFORWARD), ("fb", LAW_FEEDBACK)]
)
def test_one_closed_loop_step_matches_the_hand_calculation(method, law):
    state = tiny_state()
    out = np.empty((1, SISO.n_rows, 1))
    u_bar = np.empty(1)
    controller_step_batch(
        7,
        0,
        law,
        GAMMA,
        np.array([Y]),
        Y_REF,
        np.array([[NOISE]]),
        np.empty((1, 0)),
        *state.groups(),
        out,
        u_bar,
    )
    expected = by_hand(method)
    for j, name in enumerate(SISO.logged):
        assert out[0, j, 0] == pytest.approx(expected[name], abs=1e-14), name
    assert u_bar[0] == pytest.approx(expected["u_bar"], abs=1e-14)
    assert state.learned.w_out[0] == pytest.approx(expected["w"], abs=1e-14)
    assert state.learned.rls_matrix()[0] == pytest.approx(expected["P"], abs=1e-14)
    assert state.histories.x_c[0] == pytest.approx(expected["x_c"], abs=1e-14)
    assert state.histories.x_l[0] == pytest.approx(expected["x_l"], abs=1e-14)
    # the histories shift: the newest measurement and applied input enter the windows
    assert state.histories.y_window[0] == pytest.approx([Y_WINDOW[1], Y + NOISE])
    assert state.histories.u_window[0] == pytest.approx([U_WINDOW[1], expected["u_bar"]])


def test_a_non_finite_measurement_marks_the_seed_diverged_and_freezes_it():
    state = tiny_state()
    out = np.empty((1, SISO.n_rows, 1))
    u_bar = np.empty(1)
    controller_step_batch(
        42,
        0,
        LAW_ESN_FB,
        GAMMA,
        np.array([np.inf]),
        Y_REF,
        np.array([[0.0]]),
        np.empty((1, 0)),
        *state.groups(),
        out,
        u_bar,
    )
    assert state.diverged_at[0] == 42
    assert np.isnan(out).all() and np.isnan(u_bar).all()
    frozen = (
        state.learned.w_out.copy(),
        state.learned.P.copy(),
        state.histories.x_c.copy(),
        state.histories.x_l.copy(),
    )
    controller_step_batch(
        43,
        0,
        LAW_ESN_FB,
        GAMMA,
        np.array([1.0]),
        Y_REF,
        np.array([[0.0]]),
        np.empty((1, 0)),
        *state.groups(),
        out,
        u_bar,
    )
    assert state.diverged_at[0] == 42
    assert np.isnan(out).all()
    for before, after in zip(
        frozen, (state.learned.w_out, state.learned.P, state.histories.x_c, state.histories.x_l)
    ):
        assert np.array_equal(before, after)


def test_a_first_call_that_compiles_says_so_while_it_runs_and_after(monkeypatch):
    from types import SimpleNamespace

    from esn_fmu import simulation

    said, noticed = [], threading.Event()

    def info(message, *args):
        said.append(message % args)
        if "compiling for this machine" in said[-1]:
            noticed.set()

    monkeypatch.setattr(simulation, "compile_logger", SimpleNamespace(info=info, debug=info))
    monkeypatch.setattr(simulation, "COMPILE_NOTICE_AFTER", 0.05)

    def call():  # a compile that takes a while
        assert noticed.wait(10), "no notice while compiling"
        kernel.signatures.append("compiled")
        return 42

    kernel = SimpleNamespace(
        signatures=[], stats=SimpleNamespace(cache_misses={"sig": 1}), __name__="fused_block"
    )
    assert simulation._timed_first_call(kernel, call) == 42
    assert simulation._timed_first_call(kernel, lambda: 7) == 7  # later calls: nothing more to say
    assert said[0].startswith("fused_block: compiling for this machine")
    assert said[1].startswith("fused_block: compiled in") and len(said) == 2

    said.clear()
    quick = SimpleNamespace(
        signatures=[], stats=SimpleNamespace(cache_misses={}), __name__="washout"
    )
    simulation._timed_first_call(quick, lambda: None)  # loaded from the cache at once: no notice
    assert len(said) == 1 and "loaded from numba's cache" in said[0]

    said.clear()
    loaded = SimpleNamespace(
        signatures=[], stats=SimpleNamespace(cache_misses={}), __name__="fused_block"
    )

    def long_block():  # loaded from the cache, then a first block that computes for a while
        loaded.signatures.append("loaded")
        time.sleep(0.3)

    simulation._timed_first_call(loaded, long_block)
    assert len(said) == 1 and "loaded from numba's cache" in said[0]  # not called a compile


def test_over_seeds_gives_every_seed_to_exactly_one_call_on_at_most_the_threads_set():
    import numba

    from esn_fmu.kernel import over_seeds

    for threads, n_seeds in ((1, 5), (2, 1), (2, 2), (2, 37), (2, 1000)):
        seen, running, most = [], [0], [0]
        guard = threading.Lock()

        def run(seeds: slice) -> None:
            with guard:
                running[0] += 1
                most[0] = max(most[0], running[0])
            time.sleep(0.002)
            seen.extend(range(seeds.start, seeds.stop))
            with guard:
                running[0] -= 1

        previous = numba.get_num_threads()
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
        try:
            over_seeds(n_seeds, run)
        finally:
            numba.set_num_threads(previous)
        assert sorted(seen) == list(range(n_seeds)), (threads, n_seeds)
        assert most[0] <= threads


def test_over_seeds_raises_what_a_slice_raised():
    from esn_fmu.kernel import over_seeds

    def run(seeds: slice) -> None:
        if seeds.start <= 3 < seeds.stop:
            raise ValueError("seed 3")

    with pytest.raises(ValueError, match="seed 3"):
        over_seeds(10, run)


def test_a_run_gives_the_same_bits_on_one_thread_as_on_all():
    import numba

    from esn_fmu import RunConfig, simulate

    config = RunConfig(method="tesn", steps=300)  # a prior phase, the washout and the closed loop
    previous = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = simulate(config, range(11))
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        every = simulate(config, range(11))
    finally:
        numba.set_num_threads(previous)
    for name in SISO.logged:
        np.testing.assert_array_equal(one.signals[name], every.signals[name])
        np.testing.assert_array_equal(one.prior[name], every.prior[name])


def test_a_forked_child_runs_seeds_in_threads_too():
    """The seeds' thread pool of a parent is not inherited by a forked child (its threads do not
    exist there): a child that simulates after its parent did must finish, with the parent's
    numbers."""
    import multiprocessing

    import numba

    from esn_fmu import RunConfig, simulate

    if numba.config.NUMBA_NUM_THREADS < 2 or "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("needs two threads and fork")
    config = RunConfig(method="esn+fb", steps=50)
    parent = simulate(config, range(6)).signals["y"]  # the parent's pool now has its threads
    with multiprocessing.get_context("fork").Pool(1) as pool:
        child = pool.apply_async(_simulate_in_child, (config,)).get(timeout=120)
    np.testing.assert_array_equal(child, parent)


def _simulate_in_child(config):
    from esn_fmu import simulate

    return simulate(config, range(6)).signals["y"]

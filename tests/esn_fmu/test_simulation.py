"""One closed-loop step of each method, against the paper's equations written out by hand."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from esn_fmu.state import ControllerState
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
    """One seed's controller of reservoir size 2, tap size 2, one input and one output."""
    state = ControllerState.zeros(1, 2, 2)
    f, learned, h = state.fixed, state.learned, state.histories
    f.W_rT[0], f.W_inT[0] = W_R.T, W_IN.T
    f.forgetting_factor[0], f.k_p[0], f.k_d[0] = LAM, KP, KD
    f.u_min[0], f.u_max[0] = 0.0, np.inf
    learned.w_out[0, 0], learned.P[0] = W_OUT, np.eye(2) / 2.0
    h.x_c[0], h.x_l[0] = X_C, X_L
    h.y_window[0, 0], h.u_window[0, 0], h.u_f_prev[0] = Y_WINDOW, U_WINDOW, U_F_PREV
    state.x_washed[0] = X_C
    return state


def step(state, k, law, y, noise, y_ref=Y_REF):
    """``controller_step_batch`` for one seed: ``(out, u_bar)``."""
    m, p = state.dimensions
    out = np.empty((1, 2 * p + 4 * m, 1))
    u_bar = np.empty((1, m))
    controller_step_batch(
        k,
        0,
        law,
        GAMMA,
        np.array([y], dtype=float).reshape(1, p),
        np.asarray(y_ref, dtype=float).reshape(p, -1),
        np.array([noise], dtype=float).reshape(1, p, 1),
        np.empty((1, m, 0)),
        *state.groups(),
        out,
        u_bar,
    )
    return out, u_bar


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
    out, u_bar = step(state, 7, law, Y, NOISE)
    expected = by_hand(method)
    for j, name in enumerate(SISO.logged):
        assert out[0, j, 0] == pytest.approx(expected[name], abs=1e-14), name
    assert u_bar[0, 0] == pytest.approx(expected["u_bar"], abs=1e-14)
    assert state.learned.w_out[0, 0] == pytest.approx(expected["w"], abs=1e-14)
    assert state.learned.rls_matrix()[0] == pytest.approx(expected["P"], abs=1e-14)
    assert state.histories.x_c[0] == pytest.approx(expected["x_c"], abs=1e-14)
    assert state.histories.x_l[0] == pytest.approx(expected["x_l"], abs=1e-14)
    # the histories shift: the newest measurement and applied input enter the windows
    assert state.histories.y_window[0, 0] == pytest.approx([Y_WINDOW[1], Y + NOISE])
    assert state.histories.u_window[0, 0] == pytest.approx([U_WINDOW[1], expected["u_bar"]])


@pytest.mark.parametrize(
    "G_p, G_d",
    [
        pytest.param([[0.0, 1.0], [1.0, 0.0]], None, id="2x2-crosswise-pairing"),
        pytest.param([[1.0], [0.5]], [[2.0], [-1.0]], id="2x1-gain-matrices"),
        pytest.param([[1.0, -0.5]], None, id="1x2-gain-matrix"),
    ],
)
def test_a_mimo_step_shares_p_weighs_the_feedback_and_windows_each_output(G_p, G_d):
    """ESN+FB with m inputs and p outputs: one shared P, each readout row's error from its own
    input, each input's P term ``K_P G_P e`` and D term ``K_D G_D (y_{k-1} - y_k)`` (a pairing is
    the permutation matrix; a gain matrix may be m x p with m != p), the ESN's input the outputs'
    windows one after the other."""
    G_p = np.array(G_p)
    G_d = G_p if G_d is None else np.array(G_d)
    m, p = G_p.shape
    rng = np.random.default_rng(11)
    r, delta = 3, 2
    W_r, W_in = rng.uniform(-0.3, 0.3, (r, r)), rng.uniform(-1, 1, (r, p * delta))
    x_c, x_l = rng.uniform(-0.5, 0.5, r), rng.uniform(-0.5, 0.5, r)
    w = rng.uniform(-0.2, 0.2, (m, r))
    y, noise = np.array([0.79, 1.5])[:p], np.array([0.01, -0.02])[:p]
    y_window = np.array([[0.6, 0.7], [1.4, 1.45]])[:p]
    u_window = np.array([[0.3, 0.2], [0.5, 0.6]])[:m]
    u_f_prev = np.array([0.45, 0.1])[:m]
    y_ref = np.array([[1.0, 1.1, 1.2], [1.6, 1.7, 1.8]])[:p]

    state = ControllerState.zeros(1, r, delta, m=m, p=p)
    f, learned, h = state.fixed, state.learned, state.histories
    f.W_rT[0], f.W_inT[0] = W_r.T, W_in.T
    f.forgetting_factor[0], f.k_p[0], f.k_d[0] = LAM, KP, KD
    f.u_min[0], f.u_max[0] = 0.0, np.inf
    f.G_p[0], f.G_d[0] = G_p, G_d
    learned.w_out[0], learned.P[0] = w, np.eye(r) / 2.0
    h.x_c[0], h.x_l[0], h.y_window[0], h.u_window[0], h.u_f_prev[0] = (
        x_c,
        x_l,
        y_window,
        u_window,
        u_f_prev,
    )
    out, u_bar = step(state, 3, LAW_ESN_FB, y, noise, y_ref)

    y_meas = y + noise
    P = np.eye(r) / 2.0
    P = P / LAM - (P @ np.outer(x_l, x_l) @ P) / (LAM * (LAM + x_l @ P @ x_l))
    e = w @ x_l - u_window[:, 0]  # each row's own target
    w_new = w - np.outer(e, P @ x_l)
    u_f = w_new @ x_c
    u_b = KP * G_p @ (y_ref[:, 0] - y_meas) + KD * G_d @ (y_window[:, -1] - y_meas)
    u = u_window[:, -1] + u_f - u_f_prev + u_b
    u_bar_hand = np.maximum(u, 0.0)
    windows = np.concatenate([y_window[:, 1:], y_meas[:, None]], axis=1)
    x_c_next = (1 - GAMMA) * x_c + GAMMA * np.tanh(W_r @ x_c + W_in @ y_ref[:, 1:].ravel())
    x_l_next = (1 - GAMMA) * x_l + GAMMA * np.tanh(W_r @ x_l + W_in @ windows.ravel())

    rows = np.concatenate([y, y_meas, u, u_bar_hand, u_f, u_b])
    assert out[0, :, 0] == pytest.approx(rows, abs=1e-14)
    assert u_bar[0] == pytest.approx(u_bar_hand, abs=1e-14)
    assert learned.w_out[0] == pytest.approx(w_new, abs=1e-14)
    assert learned.rls_matrix()[0] == pytest.approx(P, abs=1e-13)
    assert h.x_c[0] == pytest.approx(x_c_next, abs=1e-14)
    assert h.x_l[0] == pytest.approx(x_l_next, abs=1e-14)
    assert h.y_window[0] == pytest.approx(windows)
    assert h.u_window[0] == pytest.approx(np.concatenate([u_window[:, 1:], u_bar_hand[:, None]], 1))
    assert h.u_f_prev[0] == pytest.approx(u_f, abs=1e-14)


def test_a_controller_of_one_input_and_one_output_as_a_layout_of_many_is_todays_bits():
    """The same SISO step through the general path: every number as the paper's SISO equations
    give it (the kernels have one form for every m and p)."""
    state = tiny_state()
    out, u_bar = step(state, 7, LAW_ESN_FB, Y, NOISE)
    again = tiny_state()
    out2, u_bar2 = step(again, 7, LAW_ESN_FB, Y, NOISE)
    np.testing.assert_array_equal(out, out2)
    assert state.dimensions == (1, 1)
    saved = state.arrays()
    assert saved["w_out"].shape == (1, 2) and saved["u_min"].shape == (1,)
    assert saved["y_window"].shape == (1, 2) and saved["u_rest"].shape == (1,)


def test_a_non_finite_measurement_marks_the_seed_diverged_and_freezes_it():
    state = tiny_state()
    out, u_bar = step(state, 42, LAW_ESN_FB, np.inf, 0.0)
    assert state.diverged_at[0] == 42
    assert np.isnan(out).all() and np.isnan(u_bar).all()
    frozen = (
        state.learned.w_out.copy(),
        state.learned.P.copy(),
        state.histories.x_c.copy(),
        state.histories.x_l.copy(),
    )
    out, u_bar = step(state, 43, LAW_ESN_FB, 1.0, 0.0)
    assert state.diverged_at[0] == 42
    assert np.isnan(out).all()
    for before, after in zip(
        frozen, (state.learned.w_out, state.learned.P, state.histories.x_c, state.histories.x_l)
    ):
        assert np.array_equal(before, after)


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


@pytest.mark.slow
def test_esn_fb_takes_the_quadruple_tanks_two_levels_to_their_steps():
    """The minimum-phase quadruple tank (Johansson 2000), ESN+FB with the paper's defaults, each
    pump paired with the level below it: both levels reach their steps (final window within 3 %
    of each step, docs/mimo.md's target), and the log holds one column per level and pump."""
    from esn_fmu import MimoPlant, RunConfig, Step, simulate

    levels = (14.0, 11.0)
    traj = simulate(
        RunConfig(method="esn+fb", reference=Step(level=levels), steps=2000),
        range(2),
        plant=MimoPlant("quadruple_tank", reference=levels),
    )
    assert traj.error.shape == (2, 2, 2000)
    final = np.abs(traj.error[:, :, -400:]).mean(axis=(0, 2))
    steps = np.abs(np.array(levels) - [12.4, 12.7])
    assert (final < 0.03 * steps).all(), final / steps
    frame = traj.to_pandas()
    assert {"y_ref[h1]", "y[h2]", "u_bar[v1]", "u_b[v2]"} <= set(frame.columns)
    assert frame["y_ref[h2]"].iloc[0] == 11.0


@pytest.mark.slow
def test_a_mimo_loop_refuses_what_it_cannot_close():
    from esn_fmu import MimoPlant, RunConfig, Step, simulate
    from esn_fmu.config import ControllerConfig
    from esn_fmu.errors import ConfigError

    plant = lambda: MimoPlant("two_zone")  # noqa: E731
    with pytest.raises(ConfigError, match=r"the reference gives 1 output\(s\), the plant has 2"):
        simulate(RunConfig(method="fb", steps=10), [0], plant=plant())
    with pytest.raises(ConfigError, match="the reference gives 3 output"):
        simulate(
            RunConfig(method="fb", reference=Step(level=(1, 2, 3)), steps=10), [0], plant=plant()
        )
    with pytest.raises(ConfigError, match="pairing=\\(0, 5\\): give each of the 2 inputs"):
        simulate(
            RunConfig(
                method="fb",
                reference=Step(level=(300.0, 300.0)),
                steps=10,
                controller=ControllerConfig(pairing=(0, 5)),
            ),
            [0],
            plant=plant(),
        )

    class ThreeInputs(MimoPlant):
        def signals(self):
            layout = super().signals()
            return type(layout)((*layout.inputs, "P3"), layout.outputs)

    with pytest.raises(
        ConfigError, match=r"3 input\(s\) \(P1, P2, P3\) and 2 output\(s\).*gain matrix of 3 x 2"
    ):
        simulate(
            RunConfig(method="fb", reference=Step(level=(300.0, 300.0)), steps=10),
            [0],
            plant=ThreeInputs("two_zone"),
        )
    # a gain matrix of the wrong shape, and one for a plant of one input and one output
    for make, gains, message in [
        (plant, ((1.0, 2.0),), r"gain_p is 1 x 2: the plant has 2 input\(s\) \(P1, P2\)"),
        (None, ((1.0,),), "a gain matrix is for a plant with several inputs or outputs"),
    ]:
        levels = (300.0, 300.0) if make else 1.0
        with pytest.raises(ConfigError, match=message):
            simulate(
                RunConfig(
                    method="fb",
                    reference=Step(level=levels),
                    steps=10,
                    controller=ControllerConfig(gain_p=gains),
                ),
                [0],
                plant=make() if make else None,
            )


def test_a_mimo_pairing_moves_each_inputs_feedback_to_its_output():
    """Crosswise pairing on the two-zone plant: FB's first feedback of heater 1 is the error of
    zone 2 (in the controller's units), and of heater 2 zone 1's."""
    from esn_fmu import MimoPlant, RunConfig, Step, simulate
    from esn_fmu.config import ControllerConfig

    levels = (300.0, 296.0)
    plant = MimoPlant("two_zone", reference=levels)
    config = RunConfig(
        method="fb",
        reference=Step(level=levels),
        steps=10,
        controller=ControllerConfig(pairing=(1, 0), noise_std=0.0),
    )
    traj = simulate(config, [0], plant=plant)
    maps = plant.scaling()
    (sy1, oy1), (sy2, oy2) = maps.output_maps(2)
    (su1, _), (su2, _) = maps.input_maps(2)
    e1, e2 = (
        sy1 * levels[0] + oy1 - (sy1 * 293.15 + oy1),
        sy2 * levels[1] + oy2 - (sy2 * 293.15 + oy2),
    )
    k_p = 1e-3
    assert traj.signals["u_b[P1]"][0, 0] == pytest.approx(su1 * k_p * e2, rel=1e-9)
    assert traj.signals["u_b[P2]"][0, 0] == pytest.approx(su2 * k_p * e1, rel=1e-9)


def test_a_gain_matrix_weighs_every_outputs_error_into_each_inputs_feedback():
    """``gain_p = G``: FB's first feedback of heater i is ``k_p sum_j G[i, j] e_j`` (the errors in
    the controller's units; the D term is 0 at the first step)."""
    from esn_fmu import MimoPlant, RunConfig, Step, simulate
    from esn_fmu.config import ControllerConfig

    levels, G = (300.0, 296.0), ((1.0, 2.0), (0.5, -1.0))
    plant = MimoPlant("two_zone", reference=levels)
    config = RunConfig(
        method="fb",
        reference=Step(level=levels),
        steps=10,
        controller=ControllerConfig(gain_p=G, noise_std=0.0),
    )
    traj = simulate(config, [0], plant=plant)
    maps = plant.scaling()
    (sy1, oy1), (sy2, oy2) = maps.output_maps(2)
    (su1, _), (su2, _) = maps.input_maps(2)
    e = np.array([sy1 * (levels[0] - 293.15), sy2 * (levels[1] - 293.15)])
    k_p = 1e-3
    assert traj.signals["u_b[P1]"][0, 0] == pytest.approx(su1 * k_p * (G[0] @ e), rel=1e-9)
    assert traj.signals["u_b[P2]"][0, 0] == pytest.approx(su2 * k_p * (G[1] @ e), rel=1e-9)


def test_a_permutation_gain_matrix_is_the_pairing_bit_for_bit():
    from esn_fmu import MimoPlant, RunConfig, Step, simulate
    from esn_fmu.config import ControllerConfig

    levels = (14.0, 11.0)

    def signals(controller):
        config = RunConfig(
            method="esn+fb", reference=Step(level=levels), steps=60, controller=controller
        )
        return simulate(config, [0, 1], plant=MimoPlant("quadruple_tank", reference=levels))

    paired = signals(ControllerConfig(pairing=(1, 0)))
    matrix = signals(ControllerConfig(gain_p=((0, 1), (1, 0))))
    assert paired.signals.keys() == matrix.signals.keys()
    for name, values in paired.signals.items():
        np.testing.assert_array_equal(values, matrix.signals[name], err_msg=name)


@pytest.mark.slow
def test_a_decoupling_gain_matrix_takes_the_mixing_tank_to_both_steps():
    """The mixing tank's valves both move the level and the temperature: paired input by input,
    ESN+FB leaves the temperature far from its step; with ``G_P = [[1, 1], [1, -1]]`` (the hot
    valve acts on the sum of the errors, the cold one on their difference) both outputs end
    within 3 % of their steps (docs/mimo.md)."""
    from esn_fmu import MimoPlant, RunConfig, Step, simulate
    from esn_fmu.config import ControllerConfig

    levels, steps = (1.2, 55.0), 3000
    step_sizes = np.array([0.2, 10.0])  # from rest: h = 1 m, T = 45 degC

    def final_error(controller):
        config = RunConfig(
            method="esn+fb", reference=Step(level=levels), steps=steps, controller=controller
        )
        traj = simulate(config, range(3), plant=MimoPlant("mixing_tank", reference=levels))
        return 100 * np.abs(traj.error[:, :, -steps // 5 :]).mean(axis=(0, 2)) / step_sizes

    decoupled = final_error(ControllerConfig(gain_p=((1, 1), (1, -1)), k_p=1e-2, k_d=1e-4))
    assert (decoupled < 3.0).all(), decoupled
    paired = final_error(ControllerConfig(k_p=1e-2, k_d=1e-4))
    assert paired[1] > 30.0, paired


@pytest.mark.parametrize("reference", ["step", "tracking"])
def test_simulate_of_an_fmu_config_is_run_bit_for_bit(tmp_path, reference):
    """simulate(config) scales the FMU's output by the region the reference visits as run(config)
    does (it opened the FMU without it, and the room heater's step differed by 6 K)."""
    from esn_fmu import TRACKING, FmuPlantConfig, RunConfig, Step, read_log, run, simulate
    from plant_models.fmus import build_fmu

    config = RunConfig(
        method="esn+fb",
        plant=FmuPlantConfig(path=build_fmu("room_heater", 2)),
        reference=Step(level=298.15) if reference == "step" else TRACKING,
        steps=200,
    )
    traj = simulate(config, [0, 1])
    run(config, [0, 1], tmp_path / "r", isolate=False)
    log = read_log(tmp_path / "r")
    for i, seed in enumerate((0, 1)):
        mine = log[log["seed"] == seed]
        np.testing.assert_array_equal(traj.y_ref, mine["y_ref"].to_numpy())
        for name in ("y", "u_bar", "u_f"):
            np.testing.assert_array_equal(traj.signals[name][i], mine[name].to_numpy(), name)

"""The control methods are declared once (esn_fmu.methods), and everything derives from the
registry."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu import METHODS, Method, RunConfig, Step, simulate
from esn_fmu.cli import make_parser
from esn_fmu.config import ControllerConfig
from esn_fmu.methods import LAWS, MethodError
from esn_fmu.randomness import stream
from esn_fmu.references import checked_values
from esn_fmu.simulation import Simulation
from plant_models import NONLINEAR_1, nonlinear_transition


def test_every_method_has_a_spec_and_every_law_its_code_as_its_index():
    assert set(METHODS) == set(Method)
    assert [law.code for law in LAWS] == list(range(len(LAWS)))
    for method, spec in METHODS.items():
        assert spec.feedforward == spec.law.feedforward and spec.feedback == spec.law.feedback
        assert Method.parse(spec.label) is method  # the figures' label reads back as the method


@pytest.mark.parametrize(
    ("text", "method"),
    [
        ("ESN+FB", Method.ESN_FB),
        ("esnfb", Method.ESN_FB),
        ("Tesn+Fb", Method.TESN_FB),
        ("tesn_fb", Method.TESN_FB),
        (" fb ", Method.FB),
    ],
)
def test_a_method_is_found_by_its_name_or_an_alias_in_any_case(text, method):
    assert Method.parse(text) is method


def test_an_unknown_method_names_every_method():
    with pytest.raises(MethodError, match="esn\\+fb, esn, tesn, fb, tesn\\+fb"):
        Method.parse("pid")


def test_the_command_line_offers_exactly_the_registry_with_its_summaries():
    run = make_parser()._subparsers._group_actions[0].choices["run"]
    action = next(a for a in run._actions if a.dest == "method")
    assert list(action.choices) == [m.value for m in Method]
    for spec in METHODS.values():
        assert spec.summary in action.help


def test_the_paper_has_four_methods_and_tesn_fb_is_ours():
    assert [m for m in Method if m.spec.in_paper] == [
        Method.ESN_FB,
        Method.ESN,
        Method.TESN,
        Method.FB,
    ]
    spec = Method.TESN_FB.spec
    assert (spec.prior_phase, spec.feedforward, spec.feedback, spec.learns, spec.in_paper) == (
        True,
        True,
        True,
        True,
        False,
    )


CONTROLLER = ControllerConfig(reservoir_size=12, tap_size=3, washout_steps=20)


def test_tesn_fb_trains_on_exactly_tesn_s_prior_data():
    seeds = [3, 4]
    tesn = simulate(
        RunConfig(method="tesn", reference=Step(level=1.0), steps=30, controller=CONTROLLER), seeds
    )
    tesn_fb = simulate(
        RunConfig(method="tesn+fb", reference=Step(level=1.0), steps=30, controller=CONTROLLER),
        seeds,
    )
    for name in tesn.prior:
        assert np.array_equal(tesn.prior[name], tesn_fb.prior[name], equal_nan=True), name


def _esn_fb_by_hand(sim: Simulation, seed_index: int, steps: int) -> dict[str, list[float]]:
    """ESN+FB's equations (section 2), step by step in numpy, from the state the prior phase
    left."""
    cfg = sim.config.controller
    st = sim.state
    W_r, W_in = st.fixed.W_rT[seed_index].T, st.fixed.W_inT[seed_index].T
    lam, kp, kd = (
        st.fixed.forgetting_factor[seed_index],
        st.fixed.k_p[seed_index],
        st.fixed.k_d[seed_index],
    )
    w, P = st.learned.w_out[seed_index, 0].copy(), st.learned.rls_matrix()[seed_index]  # one row
    x_c = st.x_washed[seed_index].copy()
    x_l = x_c.copy()
    delta, gamma = cfg.tap_size, cfg.leak_rate
    y_window, u_window, u_f_prev = np.zeros(delta), np.zeros(delta), 0.0
    (y_ref,) = checked_values(sim.config.reference, steps + delta)  # one output: one row
    noise = stream(int(sim.seeds[seed_index]), "noise").standard_normal(steps) * cfg.noise_std
    y, y_prev = 0.0, 0.0
    out: dict[str, list[float]] = {"y": [], "u": [], "u_bar": [], "u_f": [], "u_b": []}
    for k in range(steps):
        y_meas = y + noise[k]
        y_meas_prev = y_window[-1]
        y_window = np.append(y_window[1:], y_meas)
        e = w @ x_l - u_window[0]  # RLS: pairs x^L_k with u_bar_{k-delta}
        P = P / lam - (P @ np.outer(x_l, x_l) @ P) / (lam * (lam + x_l @ P @ x_l))
        w = w - e * (P @ x_l)
        u_f = w @ x_c
        u_b = kp * (y_ref[k] - y_meas) + kd * (y_meas_prev - y_meas)
        u = u_window[-1] + u_f - u_f_prev + u_b  # eq. (ESN+FB output)
        u_bar = max(u, 0.0)
        for name, value in (("y", y), ("u", u), ("u_bar", u_bar), ("u_f", u_f), ("u_b", u_b)):
            out[name].append(value)
        u_window = np.append(u_window[1:], u_bar)
        u_f_prev = u_f
        x_c = (1 - gamma) * x_c + gamma * np.tanh(W_r @ x_c + W_in @ y_ref[k + 1 : k + 1 + delta])
        x_l = (1 - gamma) * x_l + gamma * np.tanh(W_r @ x_l + W_in @ y_window)
        y, y_prev = nonlinear_transition(y, y_prev, u_bar, NONLINEAR_1.as_array()), y
    return out


@pytest.mark.parametrize("engine", ["fused", "stepper"])
def test_tesn_fb_closes_the_loop_with_the_esn_fb_law_from_the_pre_trained_readout(engine):
    steps = 40
    config = RunConfig(
        method="tesn+fb", reference=Step(level=1.0), steps=steps, controller=CONTROLLER
    )
    sim = Simulation(config, [11, 12], engine=engine)
    sim.prior_phase()
    expected = [_esn_fb_by_hand(sim, i, steps) for i in range(2)]
    (block,) = list(sim.blocks(block_steps=steps))
    signals = {"y": 0, "u": 2, "u_bar": 3, "u_f": 4, "u_b": 5}
    for i in range(2):
        for name, j in signals.items():
            np.testing.assert_allclose(
                block.signals[i, j], expected[i][name], rtol=1e-9, atol=1e-12, err_msg=name
            )
    # the pre-trained readout is used from the first step: u^f_0 is not the untrained one's
    untrained = simulate(
        RunConfig(method="esn+fb", reference=Step(level=1.0), steps=steps, controller=CONTROLLER),
        [11, 12],
        engine=engine,
    )
    assert not np.allclose(untrained.signals["u_f"][:, 0], block.signals[:, 4, 0])

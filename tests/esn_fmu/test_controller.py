"""The controller's initialisation (esn_fmu.controller), as section 3 of the paper sets it: a
reservoir of U(-0.5, 0.5) scaled to spectral radius 0.8, an input layer of U(-1, 1) scaled by
0.1, a readout of N(0, 1) scaled by 0.01, P_0 = I / alpha; every draw from the seed's own
stream."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu import ControllerConfig, LogUniform
from esn_fmu.controller import draw_hyperparameters, draw_reservoir, init_controller
from esn_fmu.randomness import stream

PAPER = ControllerConfig()


def test_the_reservoir_is_scaled_to_the_papers_spectral_radius():
    W_r, W_in, x0 = draw_reservoir(PAPER, 7)
    r, delta = PAPER.reservoir_size, PAPER.tap_size
    assert (r, delta) == (50, 5)
    assert W_r.shape == (r, r) and W_in.shape == (r, delta) and x0.shape == (r,)
    assert np.max(np.abs(np.linalg.eigvals(W_r))) == pytest.approx(0.8, rel=1e-12)
    assert np.abs(W_in).max() <= 0.1 and np.abs(W_in).max() > 0.09
    raw = stream(7, "reservoir").uniform(-0.5, 0.5, size=(r, r))
    np.testing.assert_allclose(W_r / raw, W_r[0, 0] / raw[0, 0])  # one scale for all of it


def test_a_seeds_draws_are_its_own_whatever_else_is_drawn():
    alone = draw_reservoir(PAPER, 3)
    draw_reservoir(PAPER, 4)
    again = draw_reservoir(PAPER, 3)
    for a, b in zip(alone, again):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(alone[0], draw_reservoir(PAPER, 4)[0])


def test_the_learned_state_starts_at_the_papers_values():
    state, hyper = init_controller(PAPER, np.array([0, 1]))
    r = PAPER.reservoir_size
    np.testing.assert_array_equal(state.learned.P[0], np.eye(r) / PAPER.alpha)
    w = state.learned.w_out
    assert w.shape == (2, 1, r) and 0.003 < np.abs(w).mean() < 0.02  # N(0, 1) x 0.01
    assert hyper.k_p.tolist() == [1e-3, 1e-3] and hyper.forgetting_factor.tolist() == [0.999] * 2


def test_a_drawn_hyperparameter_differs_per_seed_and_is_the_seeds_own():
    config = ControllerConfig(k_p=LogUniform(-4.0, -2.0))
    draws = draw_hyperparameters(config, np.array([0, 1, 2]))
    assert len(set(draws.k_p.tolist())) == 3 and ((1e-4 <= draws.k_p) & (draws.k_p <= 1e-2)).all()
    np.testing.assert_array_equal(draw_hyperparameters(config, np.array([1])).k_p, draws.k_p[1:2])

"""Step responses fitted to the models process control tunes from (esn_fmu.identification):
golden values for the shapes tool exports bring, and a property over random first-order plants."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from esn_fmu.identification import PairModel, fit_step

H = 0.5
T = H * np.arange(1, 401)  # y[k] is the output after k + 1 steps


def first_order(k, tau, theta, du=1.0):
    return k * du * (1.0 - np.exp(-np.maximum(T - theta, 0.0) / tau))


def test_a_first_order_plus_dead_time_response_gives_its_gain_lag_and_delay():
    m = fit_step(first_order(2.0, 10.0, 3.0, du=0.5), 0.5, H)
    assert m.gain == pytest.approx(2.0, rel=1e-3)
    assert m.time_constant == pytest.approx(10.0, rel=0.02)
    assert m.dead_time == pytest.approx(3.0, abs=0.15)
    assert not (m.integrating or m.inverse_response or m.overshoot) and m.responds


def test_a_negative_gain_keeps_its_sign():
    m = fit_step(first_order(-4.0, 5.0, 0.0), 1.0, H)
    assert m.gain == pytest.approx(-4.0, rel=1e-3) and m.time_constant == pytest.approx(
        5.0, rel=0.03
    )


def test_a_ramp_is_integrating_with_the_rate_gain_and_the_delay_where_it_starts():
    dy = 0.3 * 2.0 * np.maximum(T - 4.0, 0.0)  # k' = 0.3 per second, du = 2, delay 4 s
    m = fit_step(dy, 2.0, H)
    assert m.integrating and m.time_constant == 0.0
    assert m.gain == pytest.approx(0.3, rel=1e-6) and m.dead_time == pytest.approx(4.0, abs=1e-6)


def test_a_level_that_rises_then_stops_at_the_brim_is_integrating_not_a_slow_lag():
    """The pump-fed tank: a ramp at 1e-4 m/s per % until the brim, 1 m above."""
    dy = np.minimum(1e-4 * 20.0 * T, 1.0) * 100.0  # 20 % more pump speed; in cm
    m = fit_step(dy / 100.0, 20.0, H)
    assert m.integrating and m.gain == pytest.approx(1e-4, rel=0.02) and m.dead_time < 2 * H


def test_an_inverse_response_is_flagged_and_its_turn_counted_as_delay():
    """k (1 - T_z s) / ((1 + T_1 s)(1 + T_2 s)), the drum level: first down, then up."""
    k, t1, t2, tz = 1.0, 20.0, 5.0, 6.0
    a = (t1 + tz) / (t1 - t2)
    b = (t2 + tz) / (t1 - t2)
    dy = k * (1 - a * np.exp(-T / t1) + b * np.exp(-T / t2))
    m = fit_step(dy, 1.0, H)
    turn = T[np.flatnonzero(dy < 0)[-1]]
    assert m.inverse_response and m.dead_time >= turn and m.gain == pytest.approx(1.0, rel=1e-3)


def test_a_lightly_damped_response_is_flagged_as_overshooting():
    wn, zeta = 0.5, 0.2
    wd = wn * np.sqrt(1 - zeta**2)
    dy = 1 - np.exp(-zeta * wn * T) * (
        np.cos(wd * T) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * T)
    )
    m = fit_step(dy, 1.0, H)
    assert m.overshoot and not m.integrating and m.gain == pytest.approx(1.0, rel=0.01)


def test_an_output_that_does_not_move_does_not_respond():
    m = fit_step(np.zeros(len(T)), 1.0, H)
    assert m == PairModel(0.0, 0.0, 0.0, responds=False)
    assert not m.response(T, 1.0).any()


def test_the_model_draws_its_own_response():
    m = PairModel(gain=2.0, time_constant=10.0, dead_time=3.0)
    np.testing.assert_allclose(m.response(T, 0.5), first_order(2.0, 10.0, 3.0, du=0.5))
    ramp = PairModel(gain=0.3, time_constant=0.0, dead_time=4.0, integrating=True)
    np.testing.assert_allclose(ramp.response(T, 2.0), 0.6 * np.maximum(T - 4.0, 0.0))


def test_a_step_of_zero_or_too_few_samples_is_refused():
    with pytest.raises(ValueError):
        fit_step(np.ones(10), 0.0, H)
    with pytest.raises(ValueError):
        fit_step(np.ones(5), 1.0, H)


@settings(max_examples=60, deadline=None)
@given(
    k=st.floats(-50, 50).filter(lambda v: abs(v) > 1e-3),
    tau=st.floats(2 * H, 40.0),
    theta=st.floats(0.0, 20.0),
)
def test_any_first_order_plant_settled_within_the_hold_is_recovered(k, tau, theta):
    """Whenever the hold lasts seven time constants past the delay (the last tenth then within
    0.1 % of the final value), the fit finds the gain to 0.2 % with its sign, and the lag
    τ + θ to two samples."""
    if theta + 7 * tau > T[-1]:
        return
    m = fit_step(first_order(k, tau, theta), 1.0, H)
    assert m.gain == pytest.approx(k, rel=2e-3) and not m.integrating
    assert m.lag == pytest.approx(tau + theta, abs=2 * H)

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


def _drive(torque: float, n: int, h: float = 0.01) -> np.ndarray:
    """w2 of two inertias (1 and 2 kg m^2) on a shaft (50 N m/rad, 0.5 N m s/rad), the second
    with friction 0.2 N m s/rad to ground, after a torque step: a ramp with a 0.72 s ripple of
    half a percent (the shaft's mode, sqrt(50 (1 + 1/2)) = 8.66 rad/s)."""
    w1 = w2 = phi = 0.0
    out = []
    for _ in range(n):
        for _ in range(10):
            shaft = 50.0 * phi + 0.5 * (w1 - w2)
            w1 += h / 10 * (torque - shaft) / 1.0
            w2 += h / 10 * (shaft - 0.2 * w2) / 2.0
            phi += h / 10 * (w1 - w2)
        out.append(w2)
    return np.array(out)


def test_a_drive_whose_shaft_rings_under_the_ramp_is_found_with_its_period():
    m = fit_step(_drive(4.0, 750), 4.0, 0.01)
    assert m.integrating and m.ringing == pytest.approx(2 * np.pi / np.sqrt(75.0), abs=0.02)


def test_a_ringing_mass_is_found_with_its_damped_period():
    wn, zeta = 1.0, 0.1
    t = 0.1 * np.arange(1, 2001)
    wd = wn * np.sqrt(1 - zeta**2)
    dy = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / np.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    m = fit_step(dy, 1.0, 0.1)
    assert m.overshoot and m.ringing == pytest.approx(2 * np.pi / wd, rel=0.1)


@settings(max_examples=60, deadline=None)
@given(
    tau=st.floats(2 * H, 40.0),
    noise=st.sampled_from([0.0, 0.003, 0.01, 0.05, 0.2]),
    coloured=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_sensor_noise_and_a_second_lag_do_not_ring(tau, noise, coloured, seed):
    """White or filtered measurement noise up to a fifth of the change, on a first-order or a
    two-lag response, is no resonance: its autocorrelation does not come back at a period."""
    e = noise * np.random.default_rng(seed).standard_normal(len(T))
    if coloured:
        e = np.convolve(e, np.ones(5) / 5, "same")
    two_lags = 1 - (2 * np.exp(-T / (2 * tau)) - np.exp(-T / tau))
    for dy in (first_order(1.0, tau, 3.0), two_lags):
        assert fit_step(dy + e, 1.0, H).ringing == 0.0


def test_an_output_that_runs_away_ever_faster_is_unstable_not_integrating_alone():
    exponential = fit_step(np.exp(T / 20.0) - 1.0, 1.0, H)  # x' = x / 20 + u
    assert exponential.integrating and exponential.unstable
    for stable in (0.3 * np.maximum(T - 4.0, 0.0), first_order(1.0, 400.0, 0.0)):
        assert not fit_step(stable, 1.0, H).unstable  # a ramp; a lag far longer than the hold

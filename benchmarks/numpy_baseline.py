"""The baseline of the benchmark: the paper's closed loop as a plain per-seed numpy loop.

One seed at a time, small numpy calls each step, written straight from the
paper's equations (with the same random streams and index alignment as
esn-fmu, so the benchmark can check that both compute the same numbers before
it compares their speed).  Not used by the package itself.
"""

from __future__ import annotations

import numpy as np

from esn_fmu.config import Method, RunConfig
from esn_fmu.controller import draw_hyperparameters, draw_reservoir
from esn_fmu.randomness import stream


def run_one_seed(config: RunConfig, seed: int, steps: int) -> dict[str, np.ndarray]:
    """ESN+FB, ESN or FB for one seed on the configured built-in plant; returns ``y`` and
    ``u_bar``."""
    if config.method not in (
        Method.ESN_FB,
        Method.ESN,
        Method.FB,
    ):  # written from the paper, not the registry
        raise NotImplementedError(
            f"the baseline covers ESN+FB, ESN and FB, not {config.method.value}"
        )
    ctrl = config.controller
    r, delta, leak = ctrl.reservoir_size, ctrl.tap_size, ctrl.leak_rate
    W_r, W_in, x0 = draw_reservoir(ctrl, seed)
    w = stream(seed, "readout").standard_normal(r) * ctrl.readout_init_scale
    hyper = draw_hyperparameters(ctrl, np.array([seed]))
    lam, k_p, k_d = hyper.forgetting_factor[0], hyper.k_p[0], hyper.k_d[0]
    P = np.eye(r) / hyper.alpha[0]
    for _ in range(ctrl.washout_steps):
        x0 = (1 - leak) * x0 + leak * np.tanh(W_r @ x0)
    x_c, x_l = x0.copy(), x0.copy()
    y_ref = config.reference.values(steps + delta)
    noise = stream(seed, "noise").standard_normal(steps) * ctrl.noise_std
    before, after, switch = config.plant.coefficient_table()
    y = y_prev = 0.0
    y_win = np.zeros(delta)
    u_win = np.zeros(delta)
    u_f_prev = 0.0
    ys, us = np.empty(steps), np.empty(steps)
    for k in range(steps):
        y_meas = y + noise[k]
        y_meas_prev = y_win[-1]
        y_win[:-1] = y_win[1:]
        y_win[-1] = y_meas
        u_f = u_b = 0.0
        if config.method is not Method.FB:
            e = w @ x_l - u_win[0]
            Px = P @ x_l
            s = x_l @ Px
            P = P / lam - np.outer(Px, Px) / (lam * (lam + s))
            w = w - e * (Px / (lam + s))  # = e * P_k x_l
            u_f = w @ x_c
        if config.method is not Method.ESN:
            u_b = k_p * (y_ref[k] - y_meas) + k_d * (y_meas_prev - y_meas)
        if config.method is Method.ESN_FB:
            u = u_win[-1] + u_f - u_f_prev + u_b
        elif config.method is Method.ESN:
            u = u_f
        else:
            u = u_win[-1] + u_b
        u_bar = max(u, 0.0)
        u_win[:-1] = u_win[1:]
        u_win[-1] = u_bar
        u_f_prev = u_f
        if config.method is not Method.FB:
            x_c = (1 - leak) * x_c + leak * np.tanh(W_r @ x_c + W_in @ y_ref[k + 1 : k + 1 + delta])
            x_l = (1 - leak) * x_l + leak * np.tanh(W_r @ x_l + W_in @ y_win)
        c, a, b, g, q = before if k < switch else after
        y, y_prev = float(np.cbrt((y**a / (b + y_prev**6) + (g * np.tanh(u_bar)) ** q) / c)), y
        ys[k], us[k] = y_meas - noise[k], u_bar
    return {"y": ys, "u_bar": us}

"""The metrics over per-step seed statistics (analysis.metrics), each against its definition on
a made-up run whose answer is known by hand."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.loading import SeedStats
from analysis.metrics import (
    band_width,
    feedback_share,
    final_window,
    overshoot,
    recovery_steps,
    settling_step,
    signal_mean,
    window_mae,
    window_rmse,
)


def _stats(**mean: np.ndarray) -> SeedStats:
    steps = len(next(iter(mean.values())))
    zeros = np.zeros(steps)
    full = {
        name: mean.get(name, zeros) for name in ("e", "abs_e", "y", "y_ref", "abs_u_bar", "abs_fb")
    }
    std = {name: np.full(steps, 0.5) for name in full}
    return SeedStats("r", {}, 4, 0, np.full(steps, 4), full, std)


def test_the_mae_rmse_and_band_are_the_means_over_the_window():
    e = np.r_[np.full(10, 2.0), np.full(10, -1.0)]
    stats = _stats(e=e, abs_e=np.abs(e))
    assert window_mae(stats) == pytest.approx(1.5)
    assert window_mae(stats, (10, 20)) == 1.0
    assert window_rmse(stats, (0, 10)) == pytest.approx(np.sqrt(4.0 + 0.25))  # mean² + std²
    assert band_width(stats, "e", (5, 15)) == 0.5
    assert window_mae(stats, (15, 99)) == 1.0  # a window past the end is cut to the run


def test_the_final_window_is_the_last_fifth():
    stats = _stats(e=np.zeros(1000))
    assert final_window(stats) == (800, 1000) and final_window(stats, 0.1) == (900, 1000)


def test_settling_is_the_first_step_after_which_the_error_stays_below():
    abs_e = np.r_[np.full(50, 1.0), np.full(50, 0.01), [1.0], np.full(49, 0.01)]
    stats = _stats(abs_e=abs_e)
    assert settling_step(stats, 0.1, smoothing=1) == 101  # the spike at 100 counts
    assert settling_step(stats, 0.1, start=120, smoothing=1) == 120
    assert settling_step(_stats(abs_e=np.ones(10)), 0.1, smoothing=1) is None
    assert recovery_steps(stats, 90, 0.1, smoothing=1) == 11


def test_feedback_share_overshoot_and_a_signals_mean():
    stats = _stats(
        abs_u_bar=np.full(4, 2.0),
        abs_fb=np.full(4, 0.5),
        y=np.array([0.0, 1.2, 1.05, 1.0]),
        y_ref=np.ones(4),
    )
    assert feedback_share(stats) == 0.25
    assert overshoot(stats) == pytest.approx(0.2)
    assert signal_mean(stats, "abs_fb", (0, 2)) == 0.5
    assert np.isnan(feedback_share(_stats(abs_u_bar=np.zeros(3))))

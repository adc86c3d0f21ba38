"""The paper's figures hide nothing: every seed-mean line lies inside its panel, clipped bands
are marked."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

from analysis.figures import draw_scenario, fit_limits, plot_band
from analysis.scenarios import SCENARIOS

from test_claims import PAPER_WORLD, synthetic


def spiky_world():
    """The paper-shaped world, with TESN's early spike to 20 and a band of 1e4 on one run."""
    stats = {run_id: synthetic(run_id, **p) for run_id, p in PAPER_WORLD.items()}
    for run_id in ("tracking-tesn", "disturbance-tesn"):
        stats[run_id].mean["y"][5:15] = 20.0
        stats[run_id].mean["e"][5:15] = -19.0
    stats["random-rls-esn"].std["y"][100:200] = 1e4
    stats["random-rls-esn"].mean["y"][300:310] = (
        np.nan
    )  # every seed diverged there: a gap, not a crash
    return stats


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_seed_mean_line_lies_inside_its_panel(scenario):
    fig = draw_scenario(SCENARIOS[scenario], spiky_world())
    checked = 0
    for ax in fig.axes:
        lo, hi = ax.get_ylim()
        for _, mean, _, _ in getattr(ax, "_esn_bands", []):
            finite = mean[np.isfinite(mean)]
            assert lo <= finite.min() and finite.max() <= hi, (scenario, ax.get_title(), lo, hi)
            checked += 1
    plt.close(fig)
    assert checked >= 2


def test_a_spike_far_above_the_bands_gets_a_symlog_axis_and_stays_visible():
    fig, ax = plt.subplots()
    mean = np.full(1000, 1.0)
    mean[10] = 500.0
    plot_band(ax, mean, np.full(1000, 0.1), label="y", color="tab:blue")
    lo, hi = fit_limits(ax)
    assert ax.get_yscale() == "symlog" and hi >= 500.0 and lo <= 0.9
    plt.close(fig)


def test_a_plant_resting_far_from_zero_keeps_a_linear_axis_that_holds_every_mean():
    """A room heater's step from 293.15 K with a start far from the settled band: no symmetric
    log around 0 (its ticks would all lie outside the panel), every mean inside the limits."""
    from analysis.figures import plot_tracking
    from analysis.loading import SeedStats

    k = np.arange(3000)
    y = np.full(3000, 298.15)
    y[:3] = [293.15, 300.0, 296.0]
    stats = SeedStats(
        run="room",
        config={},
        n_seeds=8,
        n_diverged=0,
        count=np.full(k.size, 8),
        mean={"y": y, "y_ref": np.full(k.size, 298.15)},
        std={"y": np.full(k.size, 0.01), "y_ref": np.zeros(k.size)},
    )
    fig, ax = plt.subplots()
    plot_tracking(ax, stats, from_zero=False)
    lo, hi = ax.get_ylim()
    assert ax.get_yscale() == "linear"
    assert lo <= 293.15 and 300.0 <= hi and lo > 250.0
    plt.close(fig)


def test_a_band_clipped_by_the_limits_is_marked_and_said():
    fig, ax = plt.subplots()
    std = np.full(1000, 0.1)
    std[:3] = 50.0  # three steps with a huge spread: beyond the 99.5 % quantile of the band
    plot_band(ax, np.ones(1000), std, label="y", color="tab:blue")
    lo, hi = fit_limits(ax)
    assert hi < 51.0
    assert any("band clipped at 3 steps" in t.get_text() for t in ax.texts)
    plt.close(fig)


def test_limits_without_clipping_say_nothing():
    fig, ax = plt.subplots()
    plot_band(ax, np.linspace(0, 1, 100), np.full(100, 0.05), label="y", color="tab:blue")
    fit_limits(ax)
    assert not ax.texts and ax.get_yscale() == "linear"
    plt.close(fig)

"""The analysis toolkit: distances agree with scipy and closed forms, training data is what the
RLS saw."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis.discussion import discussion_distances, ordering_verdicts
from analysis.distributions import (
    bootstrap_distances,
    distances_1d,
    distances_2d,
    plot_input_distribution,
)
from analysis.sweep import spearman_with_ci
from analysis.training import applied_inputs, load_runs, training_pairs
from esn_fmu import RunConfig, Step
from esn_fmu.logs import read_log
from esn_fmu.runner import run


def test_wasserstein_between_two_normals_is_the_distance_of_their_means():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0.0, 1.0, 200_000), rng.normal(2.0, 1.0, 200_000)
    assert distances_1d(a, b)["wasserstein"] == pytest.approx(2.0, abs=0.01)


def test_the_1d_distances_are_scipys():
    """One pass over the pooled CDFs gives scipy's three distances (to rounding; KS exactly),
    also on ties, saturated samples and single points, and on the Discussion's sizes."""
    rng = np.random.default_rng(1)
    a, b = rng.normal(0.24, 0.08, 5000), np.maximum(rng.normal(1.0, 0.3, 3000), 0)
    samples = [(a, b)]
    for t in range(120):
        n, m = rng.integers(1, 300, 2)
        a, b = rng.normal(size=n), rng.normal(0.3, 1.4, size=m)
        if t % 3 == 0:
            a, b = np.round(a, 1), np.round(b, 1)  # ties
        if t % 5 == 0:
            a, b = np.maximum(a, 0.0), np.maximum(b, 0.0)  # saturated, like f_sat
        samples.append((a, b))
    for a, b in samples:
        d = distances_1d(a, b)
        assert d["wasserstein"] == pytest.approx(
            stats.wasserstein_distance(a, b), rel=1e-12, abs=1e-15
        )
        assert d["ks"] == stats.ks_2samp(a, b, method="asymp").statistic
        assert d["energy"] == pytest.approx(stats.energy_distance(a, b), rel=1e-12, abs=1e-15)


def test_distances_are_symmetric_and_zero_between_a_sample_and_itself():
    rng = np.random.default_rng(2)
    a, b = rng.normal(0, 1, 800), rng.exponential(1.0, 600)
    ab, ba = distances_1d(a, b), distances_1d(b, a)
    for name in ab:
        assert ab[name] == pytest.approx(ba[name], rel=1e-12)
        assert distances_1d(a, a)[name] == pytest.approx(0.0, abs=1e-12)
    a2, b2 = rng.normal(0, 1, (200, 2)), rng.normal(1, 1, (150, 2))
    d_ab, d_ba = distances_2d(a2, b2), distances_2d(b2, a2)
    for name in d_ab:
        assert d_ab[name] == pytest.approx(d_ba[name], rel=1e-9)


def test_the_2d_wasserstein_of_a_translated_cloud_is_the_length_of_the_translation():
    cloud = np.random.default_rng(3).normal(0, 1, (150, 2))
    shift = np.array([0.3, 0.4])
    assert distances_2d(cloud, cloud + shift)["wasserstein"] == pytest.approx(0.5, rel=1e-9)
    assert distances_2d(cloud, cloud)["energy"] == pytest.approx(0.0, abs=1e-12)


def _seeded(sample: np.ndarray, n_seeds: int) -> pd.DataFrame:
    return pd.DataFrame(
        {"seed": np.repeat(np.arange(n_seeds), sample.size // n_seeds), "u_bar": sample}
    )


def test_the_seed_bootstrap_interval_brackets_its_estimate_and_is_reproducible():
    rng = np.random.default_rng(4)
    a = _seeded(rng.normal(0.0, 1.0, 4000), 40)
    b = _seeded(rng.normal(0.5, 1.0, 4000), 40)
    first = bootstrap_distances(a, b, "u_bar", n_boot=200, rng=np.random.default_rng(9))
    again = bootstrap_distances(a, b, "u_bar", n_boot=200, rng=np.random.default_rng(9))
    for name, interval in first.items():
        assert interval.low <= interval.value <= interval.high
        assert interval.value == again[name].value
        np.testing.assert_array_equal(interval.replicates, again[name].replicates)
    assert first["wasserstein"].low < 0.5 < first["wasserstein"].high


def test_spearman_interval_and_the_undefined_case():
    x = np.arange(20.0)
    rho, p, lo, hi = spearman_with_ci(x, x**2, rng=np.random.default_rng(0))
    assert (
        rho == pytest.approx(1.0)
        and lo == pytest.approx(1.0)
        and hi == pytest.approx(1.0)
        and p < 1e-10
    )
    assert all(np.isnan(v) for v in spearman_with_ci(x, np.zeros(20), rng=np.random.default_rng(0)))


@pytest.fixture(scope="module")
def tesn_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("analysis") / "tesn"
    run(RunConfig(method="tesn", reference=Step(), steps=200), range(3), out)
    return out


@pytest.mark.slow
def test_training_pairs_are_the_rls_targets_and_windows(tesn_run):
    pairs = training_pairs(tesn_run, seeds=[1])
    log = read_log(tesn_run, seeds=[1]).set_index("k")
    closed = pairs[pairs["phase"] == "closed_loop"].set_index("k")
    delta = 5
    for k in (5, 50, 199):
        assert closed.loc[k, "target"] == log.loc[k - delta, "u_bar"]  # target u_bar_{k-delta}
        for j in range(delta):  # window [y_meas_{k-delta} .. y_meas_{k-1}]
            assert closed.loc[k, f"y_window_{j}"] == log.loc[k - delta + j, "y_meas"]
    assert set(pairs["phase"]) == {"prior", "closed_loop"}


def test_applied_inputs_include_tesns_prior_phase(tesn_run):
    data = applied_inputs(tesn_run)
    prior = data[data["phase"] == "prior"]
    assert len(prior) == 3 * 100 and prior["u_bar"].mean() == pytest.approx(1.0, abs=0.1)
    only = applied_inputs(tesn_run, steps=(50, 60), phases=("closed_loop",))
    assert only["k"].between(50, 59).all() and len(only) == 30


@pytest.mark.slow
def test_load_runs_filters_by_scenario_method_seed_and_steps(reproduction):
    out, _ = reproduction
    frame = load_runs(out, scenario="step", methods=["esn+fb", "fb"], seeds=[1], steps=(10, 20))
    assert set(frame["run"]) == {"step-esnfb", "step-fb"} and set(frame["method"]) == {
        "esn+fb",
        "fb",
    }
    assert (frame["seed"] == 1).all() and frame["k"].between(10, 19).all() and len(frame) == 20


@pytest.mark.slow
def test_on_the_reproduction_the_discussions_close_priors_are_measured_closest(reproduction):
    out, _ = reproduction
    table = discussion_distances(out, rng=np.random.default_rng(0), n_boot=50)
    assert set(table["task"]) == {"step", "tracking"}
    for task, text, holds in ordering_verdicts(table):
        assert holds, (task, text)
    tracking = table[table["task"] == "tracking"].set_index("prior")["wasserstein"]
    assert tracking["N(0.24, 0.08)"] < tracking["N(1, 0.3)"] < tracking["N(1.5, 0.5)"]


def test_plot_input_distribution_takes_an_ax_and_returns_it():
    fig, ax = plt.subplots()
    sample = np.random.default_rng(0).normal(0.24, 0.05, 1000)
    assert plot_input_distribution(ax, sample, priors={"N(0.24, 0.08)": (0.24, 0.08)}) is ax
    assert len(ax.patches) > 0
    plt.close(fig)


@pytest.mark.slow
def test_sweep_priors_end_to_end(run_cli, tmp_path):
    result = run_cli(
        "sweep-priors --task step --seeds 2 --means 0.15 1.0 --stds 0.05 0.3 --steps 1200 --out "
        "sweep --quiet"
    )
    assert result.returncode == 0, result.stderr
    assert "4 priors x 2 seeds: Spearman rho" in result.stdout
    table = pd.read_parquet(tmp_path / "sweep" / "sweep.parquet")
    assert len(table) == 4 and {
        "distance_wasserstein",
        "initial_mae",
        "steady_mae",
        "diverged",
    } <= set(table)
    for figure in ("sweep_heatmap.png", "sweep_scatter.png"):
        assert (tmp_path / "sweep" / "figures" / figure).stat().st_size > 10_000
    assert "Spearman" in (tmp_path / "sweep" / "sweep.md").read_text()


def test_the_2d_wasserstein_is_scipys_on_equal_size_samples():
    from analysis.distributions import wasserstein_equal_size

    rng = np.random.default_rng(5)
    for shift in (0.0, 0.3, 2.0):
        a, b = rng.normal(size=(80, 2)), rng.normal(size=(80, 2)) + [shift, -shift]
        assert wasserstein_equal_size(a, b) == pytest.approx(
            stats.wasserstein_distance_nd(a, b), rel=1e-9
        )


def test_a_seed_bootstrap_with_unit_weights_is_the_seed_mean_itself(tmp_path):
    from analysis.loading import seed_stats

    out = tmp_path / "run"
    run(RunConfig(method="esn+fb", steps=300), range(9), out, chunk_size=4, block_steps=70)
    stats_, replicates = seed_stats(out, weights=np.ones((2, 9)))
    point = seed_stats(out)
    for name in ("abs_e", "y", "u_f", "abs_fb"):
        np.testing.assert_allclose(replicates[1].mean[name], point.mean[name], rtol=1e-12)
    for name in ("e", "u_f"):
        np.testing.assert_allclose(replicates[0].std[name], point.std[name], rtol=1e-9, atol=1e-12)


def test_replicate_sums_skip_the_mask_only_when_every_value_is_finite():
    from analysis.loading import _accumulate_replicates

    rng = np.random.default_rng(4)
    n_s, n_k, n_boot = 6, 7, 3
    w = rng.integers(0, 3, (n_boot, n_s)).astype(float)
    values = {"y": rng.normal(size=(n_s, n_k)), "e": rng.normal(size=(n_s, n_k))}
    squared = {"e": values["e"] ** 2}

    def fresh():
        return {
            "count": np.zeros((n_boot, n_k)),
            "sums": {n: np.zeros((n_boot, n_k)) for n in values},
            "squares": {"e": np.zeros((n_boot, n_k))},
        }

    masked, unmasked = fresh(), fresh()
    _accumulate_replicates(masked, slice(0, n_k), np.ones((n_s, n_k), bool), values, squared, w)
    _accumulate_replicates(unmasked, slice(0, n_k), None, values, squared, w)
    assert np.array_equal(masked["count"], unmasked["count"])  # whole numbers: the same bits
    np.testing.assert_array_equal(masked["count"], np.repeat(w.sum(axis=1)[:, None], n_k, axis=1))
    for name in values:
        np.testing.assert_allclose(unmasked["sums"][name], w @ values[name], rtol=1e-13)
    # a diverged seed (row 2 from step 3 on): its steps count for no replicate
    finite = np.ones((n_s, n_k), bool)
    finite[2, 3:] = False
    zeroed = {n: np.where(finite, v, 0.0) for n, v in values.items()}
    partial = fresh()
    _accumulate_replicates(partial, slice(0, n_k), finite, zeroed, {"e": zeroed["e"] ** 2}, w)
    np.testing.assert_array_equal(partial["count"], w @ finite)


def test_a_replicate_that_takes_one_seed_twice_weights_it_twice(tmp_path):
    from analysis.loading import seed_stats

    out = tmp_path / "run"
    run(RunConfig(method="fb", steps=50), [3, 7], out)
    _, (replicate,) = seed_stats(out, weights=np.array([[2.0, 0.0]]))  # seed 3 twice, seed 7 never
    log = read_log(out, seeds=[3])
    np.testing.assert_allclose(replicate.mean["y"], log["y"].to_numpy(), rtol=1e-12)
    np.testing.assert_allclose(replicate.std["e"], 0.0, atol=1e-12)


def test_paired_bootstrap_intervals_bracket_the_estimate_and_are_reproducible(tmp_path):
    from analysis.claims import metric_values
    from analysis.loading import bootstrap_weights, seed_stats

    out = tmp_path / "run"
    run(RunConfig(method="esn+fb", steps=200), range(12), out)
    intervals = []
    for _ in range(2):
        weights = bootstrap_weights(12, 100, np.random.default_rng(3))
        stats_, reps = seed_stats(out, weights=weights)
        est = metric_values("run", stats_, [("mae", "final"), ("band", "e", "all")], reps)
        intervals.append({k: est[k].interval() for k in est})
        for key, e in est.items():
            lo, hi = e.interval()
            assert lo <= e.value <= hi and lo < hi, key
    assert intervals[0] == intervals[1]


def test_the_mechanism_distances_order_early_feedback_pairs_closest(tmp_path):
    from analysis.claims import discussion_source
    from analysis.discussion import mechanism_distances
    from analysis.scenarios import DISCUSSION, RUNS

    for run_id in DISCUSSION["tracking"].run_ids:
        config = RUNS[run_id]
        run(
            type(config)(
                method=config.method,
                reference=config.reference,
                controller=config.controller,
                steps=1500,
            ),
            range(4),
            tmp_path / "runs" / run_id,
        )
    values, table = mechanism_distances(
        tmp_path, rng=np.random.default_rng(0), n_boot=20, points=60
    )
    assert set(table["task"]) == {"tracking"} and len(table) == 2 * 5
    wasserstein = table[table["metric"] == "wasserstein"].set_index("sample")["distance"]
    assert wasserstein["esnfb-early"] < wasserstein["esn-early"]
    assert (discussion_source("tracking"), ("energy", "prior N(1, 0.3)")) in values


def test_input_output_pairs_are_each_input_with_the_output_it_produced(tmp_path):
    from analysis.training import input_output_pairs

    out = tmp_path / "run"
    run(RunConfig(method="esn+fb", steps=120), range(5), out, chunk_size=2)
    log = read_log(out)
    pairs = input_output_pairs(out, steps=(10, 100))
    assert len(pairs) == 5 * 90
    for seed, group in log.groupby("seed"):
        mine = pairs[pairs["seed"] == seed]
        np.testing.assert_array_equal(mine["u_bar"], group["u_bar"].to_numpy()[10:100])
        np.testing.assert_array_equal(mine["y_next"], group["y_meas"].to_numpy()[11:101])
    thinned = input_output_pairs(out, steps=(10, 100), per_seed=7, rng=np.random.default_rng(0))
    assert (thinned.groupby("seed").size() == 7).all()
    assert (
        thinned.merge(pairs, on=["seed", "j"], suffixes=("", "_all"))
        .eval("u_bar == u_bar_all")
        .all()
    )


def test_row_groups_are_read_as_seed_by_step_grids_and_anything_else_is_refused():
    from analysis.loading import as_grid
    from esn_fmu.errors import DataError

    seeds, k = np.repeat([4, 7, 9], 5), np.tile(np.arange(10, 15), 3)
    y = np.arange(15.0)
    got_seeds, k0, grid = as_grid({"seed": seeds, "k": k, "y": y})
    assert got_seeds.tolist() == [4, 7, 9] and k0 == 10
    np.testing.assert_array_equal(grid["y"], y.reshape(3, 5))
    assert np.shares_memory(grid["y"], y)  # a view, not a copy
    shuffled = np.random.default_rng(0).permutation(15)
    with pytest.raises(DataError, match="not a seed x step grid"):
        as_grid({"seed": seeds[shuffled], "k": k[shuffled], "y": y})
    with pytest.raises(DataError, match="not a seed x step grid"):
        as_grid({"seed": seeds[:-1], "k": k[:-1], "y": y[:-1]})

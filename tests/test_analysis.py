"""The analysis toolkit: distances agree with scipy and closed forms, training data is what the RLS saw."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from scipy import stats

from analysis.discussion import discussion_distances, ordering_verdicts
from analysis.distributions import bootstrap_distances, distances_1d, distances_2d, plot_input_distribution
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
    rng = np.random.default_rng(1)
    a, b = rng.normal(0.24, 0.08, 5000), np.maximum(rng.normal(1.0, 0.3, 3000), 0)
    d = distances_1d(a, b)
    assert d["wasserstein"] == stats.wasserstein_distance(a, b)
    assert d["ks"] == stats.ks_2samp(a, b).statistic
    assert d["energy"] == stats.energy_distance(a, b)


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
    return pd.DataFrame({"seed": np.repeat(np.arange(n_seeds), sample.size // n_seeds), "u_bar": sample})


def test_the_seed_bootstrap_interval_brackets_its_estimate_and_is_reproducible():
    rng = np.random.default_rng(4)
    a = _seeded(rng.normal(0.0, 1.0, 4000), 40)
    b = _seeded(rng.normal(0.5, 1.0, 4000), 40)
    first = bootstrap_distances(a, b, "u_bar", n_boot=200, rng=np.random.default_rng(9))
    again = bootstrap_distances(a, b, "u_bar", n_boot=200, rng=np.random.default_rng(9))
    for name, interval in first.items():
        assert interval.low <= interval.estimate <= interval.high
        assert interval == again[name]
    assert first["wasserstein"].low < 0.5 < first["wasserstein"].high


def test_spearman_interval_and_the_undefined_case():
    x = np.arange(20.0)
    rho, p, lo, hi = spearman_with_ci(x, x**2, rng=np.random.default_rng(0))
    assert rho == pytest.approx(1.0) and lo == pytest.approx(1.0) and hi == pytest.approx(1.0) and p < 1e-10
    assert all(np.isnan(v) for v in spearman_with_ci(x, np.zeros(20), rng=np.random.default_rng(0)))


@pytest.fixture(scope="module")
def tesn_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("analysis") / "tesn"
    run(RunConfig(method="tesn", reference=Step(), steps=200), range(3), out)
    return out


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


def test_load_runs_filters_by_scenario_method_seed_and_steps(reproduction):
    out, _ = reproduction
    frame = load_runs(out, scenario="step", methods=["esn+fb", "fb"], seeds=[1], steps=(10, 20))
    assert set(frame["run"]) == {"step-esnfb", "step-fb"} and set(frame["method"]) == {"esn+fb", "fb"}
    assert (frame["seed"] == 1).all() and frame["k"].between(10, 19).all() and len(frame) == 20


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


def test_sweep_priors_end_to_end(run_cli, tmp_path):
    result = run_cli("sweep-priors", "--task", "step", "--seeds", "2", "--means", "0.15", "1.0", "--stds", "0.05",
                     "0.3", "--steps", "1200", "--out", "sweep", "--quiet")
    assert result.returncode == 0, result.stderr
    assert "4 priors x 2 seeds: Spearman rho" in result.stdout
    table = pd.read_parquet(tmp_path / "sweep" / "sweep.parquet")
    assert len(table) == 4 and {"distance_wasserstein", "initial_mae", "steady_mae", "diverged"} <= set(table)
    for figure in ("sweep_heatmap.png", "sweep_scatter.png"):
        assert (tmp_path / "sweep" / "figures" / figure).stat().st_size > 10_000
    assert "Spearman" in (tmp_path / "sweep" / "sweep.md").read_text()

"""Compare training-data distributions: summary statistics, distances, seed-level bootstrap, plots.

Distances come from :mod:`scipy.stats`:

* 1-D: Wasserstein-1 (:func:`scipy.stats.wasserstein_distance`), the
  Kolmogorov-Smirnov statistic (:func:`scipy.stats.ks_2samp`) and the energy
  distance (:func:`scipy.stats.energy_distance`);
* 2-D, on ``(ū, ỹ)``: Wasserstein-1 between two samples of the same size is the
  cost of the optimal assignment (:func:`scipy.optimize.linear_sum_assignment` on
  the Euclidean :func:`~scipy.spatial.distance.cdist` matrix; equal to
  :func:`scipy.stats.wasserstein_distance_nd` on such samples, which the tests check,
  and a thousand times faster), so both samples are thinned to the same size, at
  most ``max_points``; the energy distance is written with ``cdist`` (scipy.stats
  has no N-D energy distance): ``sqrt(2 E|X-Y| - E|X-X'| - E|Y-Y'|)``, the same
  normalisation as scipy's 1-D one.

Bootstrap intervals resample *seeds* with replacement (rows of one seed are not
independent), with a :class:`numpy.random.Generator` passed in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist

__all__ = [
    "summary",
    "distances_1d",
    "distances_2d",
    "wasserstein_equal_size",
    "energy_nd",
    "SeedSample",
    "bootstrap_distances_2d",
    "bootstrap_distances",
    "Estimate",
    "LEVEL",
    "plot_input_distribution",
    "prior_sample",
    "DISTANCES_1D",
]


def summary(sample: np.ndarray) -> dict[str, float]:
    """Mean, std, quantiles and size of a 1-D sample."""
    x = np.asarray(sample, dtype=float)
    q = np.quantile(x, [0.05, 0.25, 0.5, 0.75, 0.95])
    return {
        "n": float(x.size),
        "mean": float(x.mean()),
        "std": float(x.std()),
        "q05": q[0],
        "q25": q[1],
        "median": q[2],
        "q75": q[3],
        "q95": q[4],
    }


def _cdf_gaps(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``|F_a - F_b|`` between consecutive pooled sample points and the gaps' widths: what
    Wasserstein-1, the KS statistic and the energy distance are all made of (the same
    computation as scipy's ``_cdf_distance``, done once for the three)."""
    a, b = np.sort(a), np.sort(b)
    pooled = np.sort(np.concatenate([a, b]))
    widths = np.diff(pooled)
    f_a = np.searchsorted(a, pooled[:-1], "right") / a.size
    f_b = np.searchsorted(b, pooled[:-1], "right") / b.size
    return np.abs(f_a - f_b), widths


def _from_gaps(gaps: np.ndarray, widths: np.ndarray) -> dict[str, float]:
    return {
        "wasserstein": float(np.sum(np.multiply(gaps, widths))),
        "ks": float(gaps.max()) if gaps.size else 0.0,
        "energy": float(np.sqrt(2) * np.sqrt(np.sum(np.multiply(np.square(gaps), widths)))),
    }


DISTANCES_1D = ("wasserstein", "ks", "energy")
"""The 1-D distances :func:`distances_1d` gives, by name (equal to scipy's ``wasserstein_distance``,
``ks_2samp(...).statistic`` and ``energy_distance`` to rounding; a test checks it)."""


def distances_1d(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Wasserstein-1, KS statistic and energy distance between two 1-D samples, from one pass over
    their pooled empirical CDFs."""
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    return _from_gaps(*_cdf_gaps(a, b))


def _thin(x: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    return x if len(x) <= n else x[rng.choice(len(x), n, replace=False)]


def wasserstein_equal_size(a: np.ndarray, b: np.ndarray) -> float:
    """Wasserstein-1 between two equally sized point clouds ``(n, d)``: the optimal assignment's
    mean cost."""
    cost = cdist(a, b)
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].mean())


def energy_nd(a: np.ndarray, b: np.ndarray) -> float:
    """Energy distance ``sqrt(2 E|X-Y| - E|X-X'| - E|Y-Y'|)`` between two point clouds ``(n,
    d)``."""
    e2 = 2 * cdist(a, b).mean() - cdist(a, a).mean() - cdist(b, b).mean()
    return float(np.sqrt(max(e2, 0.0)))


def distances_2d(
    a: np.ndarray, b: np.ndarray, *, max_points: int = 400, rng: np.random.Generator | None = None
) -> dict[str, float]:
    """Wasserstein-1 and energy distance between two samples of shape ``(n, 2)`` (thinned to one
    size)."""
    rng = np.random.default_rng(0) if rng is None else rng
    n = min(len(a), len(b), max_points)
    a = _thin(np.asarray(a, dtype=float), n, rng)
    b = _thin(np.asarray(b, dtype=float), n, rng)
    return {"wasserstein": wasserstein_equal_size(a, b), "energy": energy_nd(a, b)}


LEVEL = 0.95
"""Coverage of every bootstrap interval the toolkit reports."""


@dataclass(frozen=True)
class Estimate:
    """A statistic on the sample itself (``value``) and on each bootstrap replicate (may be empty).

    The interval is the replicates' percentile interval (``inverted_cdf``: actual replicate
    values, so an infinite replicate, a run that never settles, stays infinite); without
    replicates it is the value itself.
    """

    value: float
    replicates: np.ndarray

    def interval(self, level: float = LEVEL) -> tuple[float, float]:
        reps = (
            self.replicates[~np.isnan(self.replicates)] if self.replicates.size else self.replicates
        )
        if reps.size == 0:
            return self.value, self.value
        lo, hi = np.quantile(reps, [(1 - level) / 2, (1 + level) / 2], method="inverted_cdf")
        return float(lo), float(hi)

    @property
    def low(self) -> float:
        return self.interval()[0]

    @property
    def high(self) -> float:
        return self.interval()[1]

    def __str__(self) -> str:
        lo, hi = self.interval()
        return f"{self.value:.4g} [{lo:.4g}, {hi:.4g}]"


def bootstrap_distances(
    a: pd.DataFrame,
    b: pd.DataFrame,
    column: str,
    *,
    rng: np.random.Generator,
    metrics: tuple[str, ...] = DISTANCES_1D,
    n_boot: int = 200,
    max_rows: int = 10_000,
) -> dict[str, Estimate]:
    """Distances between ``a[column]`` and ``b[column]`` with seed-level bootstrap intervals.

    ``a`` and ``b`` have a ``seed`` column.  Each sample is first reduced to the
    same number of rows per seed (about ``max_rows`` in all, drawn at random);
    the estimate is the distance between the reduced samples, and each bootstrap
    replicate resamples their seeds with replacement.  A replicate so costs the
    same for 1,000 seeds x 10,000 steps as for a small run.
    """
    unknown = [m for m in metrics if m not in DISTANCES_1D]
    if unknown:
        raise ValueError(f"unknown distance(s) {unknown}: choose from {', '.join(DISTANCES_1D)}")

    def per_seed(frame: pd.DataFrame) -> list[np.ndarray]:
        groups = [g[column].to_numpy(dtype=float) for _, g in frame.groupby("seed")]
        keep = max(1, max_rows // max(len(groups), 1))
        return [_thin(g, keep, rng) for g in groups]

    groups_a, groups_b = per_seed(a), per_seed(b)
    pooled_a, pooled_b = np.concatenate(groups_a), np.concatenate(groups_b)
    reps = {m: np.empty(n_boot) for m in metrics}
    for i in range(n_boot):
        xa = np.concatenate([groups_a[j] for j in rng.integers(0, len(groups_a), len(groups_a))])
        xb = np.concatenate([groups_b[j] for j in rng.integers(0, len(groups_b), len(groups_b))])
        d = distances_1d(xa, xb)  # the three from one pass
        for m in metrics:
            reps[m][i] = d[m]
    point = distances_1d(pooled_a, pooled_b)
    return {m: Estimate(point[m], reps[m]) for m in metrics}


def prior_sample(mean: float, std: float, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` draws of ``f_sat(N(mean, std))``, the TESN prior input distribution."""
    return np.maximum(rng.normal(mean, std, n), 0.0)


def plot_input_distribution(
    ax,
    sample: np.ndarray,
    *,
    priors: Mapping[str, tuple[float, float]] = {},
    label: str = "ESN+FB applied input $\\bar u$",
    bins: int = 80,
    rng: np.random.Generator | None = None,
    xlim: tuple[float, float] | None = None,
):
    """Histogram of an applied-input sample with the densities of TESN priors ``f_sat(N(m, s))``
    overlaid.

    Without ``xlim`` the axis holds the sample (to its 99.9 % quantile) and every prior to mean + 4
    std, so no distribution is cut off.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    x = np.asarray(sample, dtype=float)
    hi = max([float(np.quantile(x, 0.999))] + [m + 4 * s for m, s in priors.values()])
    lo, hi = xlim if xlim is not None else (0.0, hi)
    edges = np.linspace(lo, hi, bins + 1)
    ax.hist(x, bins=edges, density=True, color="tab:blue", alpha=0.45, label=label)
    colors = ["tab:green", "tab:red", "tab:gray", "tab:purple", "tab:brown", "tab:olive"]
    for (name, (m, s)), color in zip(priors.items(), colors * (len(priors) // len(colors) + 1)):
        draws = prior_sample(m, s, 200_000, rng)
        ax.hist(draws, bins=edges, density=True, histtype="step", lw=1.4, color=color, label=name)
    ax.set_xlabel("$\\bar u$")
    ax.set_ylabel("density")
    ax.legend(fontsize=7)
    return ax


class SeedSample:
    """Rows of a sample grouped by seed, for two-stage (seed, then row) resampling.

    ``points`` is ``(n, d)``; ``seeds`` gives each row's seed.
    """

    def __init__(self, points: np.ndarray, seeds: np.ndarray) -> None:
        order = np.argsort(seeds, kind="stable")
        self.points = np.asarray(points, dtype=float)[order]
        seeds = np.asarray(seeds)[order]
        self.unique, self.starts, self.counts = np.unique(
            seeds, return_index=True, return_counts=True
        )

    def draw(self, n: int, rng: np.random.Generator, *, resample_seeds: bool) -> np.ndarray:
        """``n`` rows: each from a seed drawn uniformly (a bootstrap of seeds if
        ``resample_seeds``, else a stratified thinning of the sample itself), a random row of
        that seed."""
        if resample_seeds:
            chosen = rng.integers(0, self.unique.size, n)
        else:
            chosen = np.resize(rng.permutation(self.unique.size), n)
        rows = self.starts[chosen] + (rng.random(n) * self.counts[chosen]).astype(np.int64)
        return self.points[rows]


def bootstrap_distances_2d(
    a: SeedSample,
    b: SeedSample,
    *,
    rng: np.random.Generator,
    n_boot: int = 100,
    points: int = 300,
    n_estimate: int = 10,
) -> dict[str, Estimate]:
    """2-D Wasserstein-1 and energy distance between two samples, each an :class:`Estimate`.

    The estimate averages ``n_estimate`` thinnings of the samples themselves to ``points`` rows
    (each seed equally represented); each of the ``n_boot`` replicates resamples the seeds of
    both samples with replacement and then a row per drawn seed.
    """
    fs = {"wasserstein": wasserstein_equal_size, "energy": energy_nd}
    estimate = {m: [] for m in fs}
    for _ in range(n_estimate):
        xa, xb = (
            a.draw(points, rng, resample_seeds=False),
            b.draw(points, rng, resample_seeds=False),
        )
        for m, f in fs.items():
            estimate[m].append(f(xa, xb))
    reps = {m: np.empty(n_boot) for m in fs}
    for i in range(n_boot):
        xa, xb = a.draw(points, rng, resample_seeds=True), b.draw(points, rng, resample_seeds=True)
        for m, f in fs.items():
            reps[m][i] = f(xa, xb)
    return {m: Estimate(float(np.mean(estimate[m])), reps[m]) for m in fs}

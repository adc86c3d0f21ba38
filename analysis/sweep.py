"""Beyond the paper: sweep TESN's prior over a grid and relate its distance to ESN+FB's inputs to
performance.

For each prior ``f_sat(N(mean, std))`` of the grid, TESN runs the task; the
prior's distance to the reference sample (ESN+FB's applied inputs ``ū`` on the
same task from step :data:`CONVERGED_FROM` on, the Discussion's "optimal"
distribution) is measured with Wasserstein-1, KS and energy distance on the
prior inputs TESN actually applied; performance is the initial-phase MAE
(``k < 1000``), the steady MAE (last 20 % of the run) and the number of
diverged seeds.  The Spearman rank correlation between distance and each
performance measure is reported with a bootstrap interval over the grid points.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from scipy import stats

from esn_fmu.config import Method, PriorConfig, RunConfig
from esn_fmu.errors import ConfigError
from analysis.scenarios import RUNS, TASK_RUNS

from .distributions import distances_1d
from .loading import seed_stats
from .results import check_replaceable, figures_dir, simulate_into
from .metrics import CONVERGED_FROM, INITIAL, final_window, window_mae
from .training import applied_inputs

__all__ = ["sweep_priors", "SweepResult", "DEFAULT_MEANS", "DEFAULT_STDS", "spearman_with_ci"]

DEFAULT_MEANS = (0.1, 0.2, 0.4, 0.8, 1.5, 2.5)
DEFAULT_STDS = (0.05, 0.1, 0.2, 0.4, 0.8)


@dataclass
class SweepResult:
    table: pd.DataFrame
    correlations: pd.DataFrame
    out: Path


def spearman_with_ci(
    x: np.ndarray,
    y: np.ndarray,
    *,
    rng: np.random.Generator,
    n_boot: int = 2000,
    level: float = 0.95,
) -> tuple[float, float, float, float]:
    """Spearman's rho, its p-value, and a bootstrap percentile interval over the (x, y) pairs.

    All NaN when either variable is constant (for example no seed diverged anywhere).
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if len(x) < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return (float("nan"),) * 4
    result = stats.spearmanr(x, y)
    reps = []
    for _ in range(n_boot):
        pick = rng.integers(0, len(x), len(x))
        if np.ptp(x[pick]) > 0 and np.ptp(y[pick]) > 0:
            reps.append(stats.spearmanr(x[pick], y[pick]).statistic)
    lo, hi = np.quantile(reps, [(1 - level) / 2, (1 + level) / 2])
    return float(result.statistic), float(result.pvalue), float(lo), float(hi)


def sweep_priors(
    out: str | Path,
    *,
    task: str = "tracking",
    seeds: int = 100,
    means: Sequence[float] = DEFAULT_MEANS,
    stds: Sequence[float] = DEFAULT_STDS,
    steps: int | None = None,
    overwrite: bool = False,
    rng_seed: int = 0,
    progress: Callable[[int], None] | None = None,
    on_run: Callable[[str, int], None] | None = None,
) -> SweepResult:
    """Run the prior sweep and write ``sweep.parquet``, ``correlations.csv``, ``sweep.md`` and
    figures."""
    if task not in TASK_RUNS:
        raise ConfigError(f"task={task!r}: choose one of {', '.join(TASK_RUNS)}")
    if seeds < 2:
        raise ConfigError(f"seeds={seeds}: the sweep needs at least 2 seeds")
    if len(means) * len(stds) < 4:
        raise ConfigError("the prior grid needs at least 4 points (2 means x 2 stds)")
    for name, values in (("means", means), ("stds", stds)):
        duplicates = sorted({v for v in values if list(values).count(v) > 1})
        if duplicates:
            raise ConfigError(f"--{name}: {duplicates} given more than once; every grid point once")
    # every prior of the grid is checked (finite mean, std > 0) before anything is written
    for mean in means:
        for std in stds:
            PriorConfig(mean=float(mean), std=float(std))
    out = check_replaceable(out, overwrite)
    base = RUNS[TASK_RUNS[task]]
    if steps is not None:
        base = replace(base, steps=steps)
    if base.steps <= CONVERGED_FROM:
        raise ConfigError(f"steps={base.steps}: the sweep needs more than {CONVERGED_FROM} steps")
    started = time.perf_counter()
    seed_list = list(range(seeds))
    figures_dir(out).mkdir(parents=True, exist_ok=True)

    def simulate(run_id: str, config: RunConfig) -> Path:
        return simulate_into(out, run_id, config, seed_list, progress=progress, on_run=on_run)

    ref_path = simulate("reference-esnfb", base)
    reference = applied_inputs(
        ref_path, steps=(CONVERGED_FROM, base.steps), phases=("closed_loop",)
    )["u_bar"].to_numpy()
    rows = []
    for mean in means:
        for std in stds:
            run_id = f"tesn-prior-{mean:g}-{std:g}"
            controller = replace(
                base.controller,
                prior=PriorConfig(
                    mean=float(mean), std=float(std), steps=base.controller.prior.steps
                ),
            )
            path = simulate(run_id, replace(base, method=Method.TESN, controller=controller))
            prior_inputs = applied_inputs(path, phases=("prior",))["u_bar"].to_numpy()
            s = seed_stats(
                path,
                ["abs_e", "e", "y", "u_bar", "u_f", "abs_fb", "abs_u_bar", "fb", "y_ref", "u_b"],
            )
            rows.append(
                {
                    "run": run_id,
                    "prior_mean": float(mean),
                    "prior_std": float(std),
                    **{
                        f"distance_{k}": v for k, v in distances_1d(prior_inputs, reference).items()
                    },
                    "initial_mae": window_mae(s, INITIAL),
                    "steady_mae": window_mae(s, final_window(s)),
                    "diverged": s.n_diverged,
                }
            )
    table = pd.DataFrame(rows)
    rng = np.random.default_rng(rng_seed)
    corr = []
    for distance in ("distance_wasserstein", "distance_ks", "distance_energy"):
        for perf in ("initial_mae", "steady_mae", "diverged"):
            rho, p, lo, hi = spearman_with_ci(table[distance], table[perf], rng=rng)
            corr.append(
                {
                    "distance": distance.removeprefix("distance_"),
                    "performance": perf,
                    "rho": rho,
                    "p_value": p,
                    "ci_low": lo,
                    "ci_high": hi,
                }
            )
    correlations = pd.DataFrame(corr)
    table.to_parquet(out / "sweep.parquet", index=False)
    correlations.to_csv(out / "correlations.csv", index=False)
    _figures(table, correlations, figures_dir(out), task)
    _report(
        table, correlations, out, task, seeds, base.steps, time.perf_counter() - started, reference
    )
    return SweepResult(table=table, correlations=correlations, out=out)


def _figures(table: pd.DataFrame, correlations: pd.DataFrame, folder: Path, task: str) -> None:
    means = sorted(table["prior_mean"].unique())
    stds = sorted(table["prior_std"].unique())

    def grid(column: str) -> np.ndarray:
        pivot = table.pivot(index="prior_std", columns="prior_mean", values=column)
        return pivot.loc[stds, means].to_numpy()

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    for ax, (column, title) in zip(
        axes,
        [
            ("distance_wasserstein", "(a) Wasserstein-1 to ESN+FB inputs"),
            ("initial_mae", "(b) TESN initial-phase MAE (k < 1000)"),
        ],
    ):
        values = grid(column)
        im = ax.imshow(
            np.log10(np.maximum(values, 1e-12)), origin="lower", aspect="auto", cmap="viridis"
        )
        ax.set_xticks(range(len(means)), [f"{m:g}" for m in means])
        ax.set_yticks(range(len(stds)), [f"{s:g}" for s in stds])
        ax.set_xlabel("prior mean")
        ax.set_ylabel("prior std")
        ax.set_title(title, fontsize=9)
        for i in range(len(stds)):
            for j in range(len(means)):
                ax.text(
                    j, i, f"{values[i, j]:.2g}", ha="center", va="center", fontsize=6, color="w"
                )
        fig.colorbar(im, ax=ax, label="log10")
    fig.suptitle(f"TESN prior sweep, {task} task", fontsize=9)
    fig.tight_layout()
    fig.savefig(folder / "sweep_heatmap.png", dpi=130)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, perf, title in zip(
        axes, ("initial_mae", "steady_mae"), ("initial-phase MAE", "steady MAE")
    ):
        row = correlations.query("distance == 'wasserstein' and performance == @perf").iloc[0]
        sc = ax.scatter(
            table["distance_wasserstein"], table[perf], c=table["prior_std"], cmap="plasma", s=25
        )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("Wasserstein-1 distance of the prior to ESN+FB's inputs")
        ax.set_ylabel(f"TESN {title}")
        ax.set_title(
            f"Spearman rho = {row.rho:.2f} [{row.ci_low:.2f}, {row.ci_high:.2f}]", fontsize=9
        )
        fig.colorbar(sc, ax=ax, label="prior std")
    fig.tight_layout()
    fig.savefig(folder / "sweep_scatter.png", dpi=130)
    plt.close(fig)


def _report(
    table,
    correlations,
    out: Path,
    task: str,
    seeds: int,
    steps: int,
    elapsed: float,
    reference: np.ndarray,
) -> None:
    lines = [
        f"# TESN prior sweep ({task} task)",
        "",
        f"{len(table)} priors x {seeds} seeds x {steps} steps, {elapsed:.0f} s. Reference: "
        "ESN+FB's applied "
        f"inputs from step {CONVERGED_FROM} on (mean {reference.mean():.3f}, std "
        f"{reference.std():.3f}).",
        "",
        "![heat map](figures/sweep_heatmap.png)",
        "",
        "![scatter](figures/sweep_scatter.png)",
        "",
        "## Rank correlation of distance and performance",
        "",
        "| distance | performance | Spearman rho | 95 % interval | p |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in correlations.itertuples():
        if np.isnan(r.rho):
            lines.append(
                f"| {r.distance} | {r.performance} | undefined ({r.performance} is the same for "
                "every prior) | | |"
            )
            continue
        lines.append(
            f"| {r.distance} | {r.performance} | {r.rho:.3f} | [{r.ci_low:.3f}, {r.ci_high:.3f}] | "
            f"{r.p_value:.2g} |"
        )
    lines += [
        "",
        "## Every prior",
        "",
        "| prior | W1 | KS | energy | initial MAE | steady MAE | diverged |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in table.itertuples():
        lines.append(
            f"| N({r.prior_mean:g}, {r.prior_std:g}) | {r.distance_wasserstein:.3g} | "
            f"{r.distance_ks:.3g} | "
            f"{r.distance_energy:.3g} | {r.initial_mae:.3g} | {r.steady_mae:.3g} | {r.diverged} |"
        )
    (out / "sweep.md").write_text("\n".join(lines) + "\n")
    (out / "sweep.json").write_text(json.dumps({"task": task, "seeds": seeds, "steps": steps}))

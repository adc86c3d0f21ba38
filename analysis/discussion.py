"""The paper's Discussion (section 4), measured.

The Discussion calls ESN+FB's applied input ``ū`` the "optimal" input for a task
and argues (1) that a TESN prior closer to it performs better and (2) that the
feedback controller works by giving the RLS training data closer to that optimal
distribution early on.

1. :func:`discussion_distances`: the distance between each prior's applied inputs
   (logged in the TESN runs' prior phase) and ESN+FB's applied inputs from step
   :data:`analysis.metrics.CONVERGED_FROM` on (Wasserstein-1, KS, energy distance,
   seed-level bootstrap intervals).
2. :func:`mechanism_distances`: the mechanism itself.  The RLS trains on the
   plant's input-output pairs ``(ū_j, ỹ_{j+1})``
   (:func:`analysis.training.input_output_pairs`); the "optimal" sample is ESN+FB's
   pairs from ``j = CONVERGED_FROM`` on.  Compared with it: ESN+FB's own early pairs
   (``j < CONVERGED_FROM``), ESN's early pairs (no feedback) and each TESN prior's
   pairs (its prior phase).  Distances are 2-D Wasserstein-1 and energy distance
   (:func:`analysis.distributions.bootstrap_distances_2d`) with each coordinate
   divided by its standard deviation over all the samples compared, pooled (``ū``
   and ``ỹ`` differ in scale by an order of magnitude, so unscaled ``ỹ`` alone would
   decide; the optimal sample alone is no scale, since on the step task it is
   nearly a point).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from esn_fmu.logs import read_manifest

from .claims import discussion_source
from .metrics import CONVERGED_FROM
from .results import has_runs, run_path
from .scenarios import DISCUSSION
from .distributions import (
    DISTANCES_1D,
    SeedSample,
    bootstrap_distances,
    bootstrap_distances_2d,
    plot_input_distribution,
)
from .training import applied_inputs, input_output_pairs

__all__ = [
    "discussion_distances",
    "draw_discussion_inputs",
    "ordering_verdicts",
    "mechanism_samples",
    "mechanism_distances",
    "draw_mechanism",
]


def _available(results: str | Path, task: str, run_ids: "tuple[str, ...] | None" = None) -> bool:
    return has_runs(results, run_ids or DISCUSSION[task].run_ids)


def discussion_distances(
    results: str | Path, *, rng: np.random.Generator, n_boot: int = 200
) -> pd.DataFrame:
    """One row per task and prior: every distance to ESN+FB's inputs with its bootstrap interval."""
    rows = []
    for task, d in DISCUSSION.items():
        ref_run, priors = d.esnfb, d.priors
        if not _available(results, task, (ref_run, *d.prior_runs)):
            continue
        steps = int(read_manifest(run_path(results, ref_run))["config"]["steps"])
        reference = _pairs(run_path(results, ref_run), steps=(CONVERGED_FROM, steps))
        for label, run_id in priors.items():
            prior = applied_inputs(run_path(results, run_id), phases=("prior",))
            row = {
                "task": task,
                "prior": label,
                "run": run_id,
                "prior_mean": prior["u_bar"].mean(),
                "reference_mean": reference["u_bar"].mean(),
                "reference_std": reference["u_bar"].std(),
            }
            intervals = bootstrap_distances(prior, reference, "u_bar", n_boot=n_boot, rng=rng)
            for metric, estimate in intervals.items():
                lo, hi = estimate.interval()
                row.update({metric: estimate.value, f"{metric}_low": lo, f"{metric}_high": hi})
            rows.append(row)
    return pd.DataFrame(rows)


def ordering_verdicts(table: pd.DataFrame) -> list[tuple[str, str, bool]]:
    """The Discussion's orderings: the "close" prior is nearer than the original and the "far"
    one."""
    out = []
    for task, d in DISCUSSION.items():
        sub = table[table["task"] == task].set_index("prior")
        if sub.empty:
            continue
        close, original, far = list(d.priors)
        for metric in DISTANCES_1D:
            holds = (
                sub.loc[close, metric] < sub.loc[original, metric]
                and sub.loc[close, metric] < sub.loc[far, metric]
            )
            out.append((task, f"{close} closer than {original} and {far} ({metric})", bool(holds)))
    return out


def draw_discussion_inputs(results: str | Path):
    """The input distributions of Fig. output (a)/(b) with each task's three TESN priors overlaid
    (whole)."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, (letter, task) in zip(axes, (("(a)", "step"), ("(b)", "tracking"))):
        d = DISCUSSION[task]
        path = run_path(results, d.esnfb)
        steps = int(read_manifest(path)["config"]["steps"])
        sample = _pairs(path, steps=(CONVERGED_FROM, steps))["u_bar"].to_numpy()
        plot_input_distribution(
            ax, sample, priors=d.prior_distributions, rng=np.random.default_rng(0)
        )
        ax.set_title(
            f"{letter} {task} task: ESN+FB inputs (k >= {CONVERGED_FROM}) and TESN priors",
            fontsize=9,
        )
        ax.set_yscale("log")
        ax.set_ylim(1e-3, None)
    fig.tight_layout()
    return fig


EARLY = (0, CONVERGED_FROM)
"""The early training pairs: ``j < CONVERGED_FROM``."""


PER_SEED = 100
"""Pairs kept per seed and sample (a seeded draw): the distances draw 200 points a replicate, one
per seed."""


def _pairs(
    path: Path, *, steps: tuple[int, int] | None = None, phase: str = "closed_loop"
) -> pd.DataFrame:
    """``PER_SEED`` pairs of each seed (a seeded draw, so the same for every caller): read once
    per run and window while the run's parts are unchanged (the report's distances and figures
    share them)."""
    parts = read_manifest(path)["parts"]
    version = tuple(
        sorted(
            (chunk, f["sha256"])
            for chunk, rec in parts.items()
            for f in rec.get("files", {}).values()
        )
    )
    return _cached_pairs(str(path), version, steps, phase).copy()


@lru_cache(maxsize=32)
def _cached_pairs(
    path: str, _version: tuple, steps: tuple[int, int] | None, phase: str
) -> pd.DataFrame:
    return input_output_pairs(
        path, steps=steps, phase=phase, per_seed=PER_SEED, rng=np.random.default_rng(0)
    )


def _esn_frames(results: str | Path, task: str) -> dict[str, pd.DataFrame]:
    """ESN+FB's pairs from ``j = CONVERGED_FROM`` on (the optimal sample), and its and ESN's
    early pairs."""
    d = DISCUSSION[task]
    steps = int(read_manifest(run_path(results, d.esnfb))["config"]["steps"])
    return {
        "optimal": _pairs(run_path(results, d.esnfb), steps=(CONVERGED_FROM, steps)),
        "esnfb-early": _pairs(run_path(results, d.esnfb), steps=EARLY),
        "esn-early": _pairs(run_path(results, d.esn), steps=EARLY),
    }


def mechanism_samples(results: str | Path, task: str) -> dict[str, SeedSample]:
    """The samples the mechanism compares, each coordinate divided by its pooled standard deviation:
    ``optimal``, ``esnfb-early``, ``esn-early`` and ``prior <label>`` for each TESN prior."""
    frames = _esn_frames(results, task)
    for label, run_id in DISCUSSION[task].priors.items():
        frames[f"prior {label}"] = _pairs(run_path(results, run_id), phase="prior")
    scale = pd.concat([f[["u_bar", "y_next"]] for f in frames.values()]).std().to_numpy()
    return {
        name: SeedSample(frame[["u_bar", "y_next"]].to_numpy() / scale, frame["seed"].to_numpy())
        for name, frame in frames.items()
    }


def mechanism_distances(
    results: str | Path, *, rng: np.random.Generator, n_boot: int = 100, points: int = 200
) -> tuple[dict, pd.DataFrame]:
    """Distances of each sample to the optimal one, per task.

    ``points`` rows per sample and replicate (the exact 2-D Wasserstein-1 is an assignment
    problem, cubic in ``points``: 200 points take about 5 ms, so the 2,000 distances of the two
    tasks take seconds).

    Returns the estimates keyed as the claims read them
    (``("@discussion-<task>", (metric, sample))``) and a table (one row per task, sample and metric,
    with the 95 % interval).
    """
    values, rows = {}, []
    for task in DISCUSSION:
        if not _available(results, task):
            continue
        samples = mechanism_samples(results, task)
        optimal = samples.pop("optimal")
        for name, sample in samples.items():
            for metric, estimate in bootstrap_distances_2d(
                sample, optimal, rng=rng, n_boot=n_boot, points=points
            ).items():
                values[(discussion_source(task), (metric, name))] = estimate
                lo, hi = estimate.interval()
                rows.append(
                    {
                        "task": task,
                        "sample": name,
                        "metric": metric,
                        "distance": estimate.value,
                        "low": lo,
                        "high": hi,
                    }
                )
    return values, pd.DataFrame(rows)


def draw_mechanism(
    results: str | Path, *, rng: np.random.Generator | None = None, points: int = 3000
):
    """Early vs late training data of ESN and ESN+FB: ``ū`` histograms (top) and ``(ū, ỹ_{j+1})``
    (bottom)."""
    rng = np.random.default_rng(0) if rng is None else rng
    tasks = [t for t in DISCUSSION if _available(results, t)]
    fig, axes = plt.subplots(2, len(tasks), figsize=(5 * len(tasks), 6.4), squeeze=False)
    style = {
        "optimal": ("ESN+FB, j >= 1000 (optimal)", "tab:blue"),
        "esnfb-early": ("ESN+FB, j < 1000", "tab:orange"),
        "esn-early": ("ESN, j < 1000", "tab:red"),
    }
    for col, (letter, task) in enumerate(zip("ab", tasks)):
        frames = _esn_frames(results, task)
        pooled = np.concatenate([f["u_bar"].to_numpy() for f in frames.values()])
        hi = float(np.quantile(pooled, 0.995))
        edges = np.linspace(0.0, max(hi, 1e-3), 80)
        top, bottom = axes[0, col], axes[1, col]
        for name in (
            "esn-early",
            "esnfb-early",
            "optimal",
        ):  # the optimal sample drawn last, on top
            frame = frames[name]
            label, color = style[name]
            u = frame["u_bar"].to_numpy()
            top.hist(u, bins=edges, density=True, histtype="step", lw=1.4, color=color, label=label)
            take = rng.choice(len(frame), min(points, len(frame)), replace=False)
            bottom.scatter(
                u[take],
                frame["y_next"].to_numpy()[take],
                s=3 if name != "optimal" else 8,
                alpha=0.35,
                color=color,
                label=label,
            )
        clipped = float(np.mean(pooled > hi))
        top.set_title(
            f"({letter}) {task} task: inputs the RLS trains on"
            + (f" ({clipped:.1%} above {hi:.2g} not shown)" if clipped > 0 else ""),
            fontsize=9,
        )
        top.set_xlabel("$\\bar u_j$")
        top.set_ylabel("density")
        top.set_yscale("log")
        top.legend(fontsize=7)
        bottom.set_xlabel("$\\bar u_j$")
        bottom.set_ylabel("$\\tilde y_{j+1}$")
        bottom.set_title(
            f"({letter}) {task} task: input-output pairs ({points} per sample)", fontsize=9
        )
        bottom.legend(fontsize=7, markerscale=4)
    fig.tight_layout()
    return fig

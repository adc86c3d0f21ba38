"""The paper's Discussion (section 4), measured: how far each TESN prior is from ESN+FB's inputs.

The Discussion calls ESN+FB's applied input ``ū`` the "optimal" input for a task
and argues that a TESN prior closer to it performs better.  Here the distance
between each prior's applied inputs (logged in the TESN runs' prior phase) and
ESN+FB's applied inputs from step :data:`analysis.sweep.CONVERGED_FROM` on is
measured with Wasserstein-1, KS and energy distance, with seed-level bootstrap
intervals.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .distributions import DISTANCES_1D, bootstrap_distances, plot_input_distribution
from .sweep import CONVERGED_FROM
from .training import applied_inputs

__all__ = ["DISCUSSION_PRIORS", "discussion_distances", "draw_discussion_inputs", "ordering_verdicts"]

DISCUSSION_PRIORS = {
    "step": ("step-esnfb", {"N(0.15, 0.05)": "step-tesn-prior-0.15", "N(1, 0.3)": "step-tesn",
                            "N(2.4, 0.8)": "step-tesn-prior-2.4"}),
    "tracking": ("tracking-esnfb", {"N(0.24, 0.08)": "tracking-tesn-prior-0.24", "N(1, 0.3)": "tracking-tesn",
                                    "N(1.5, 0.5)": "tracking-tesn-prior-1.5"}),
}
"""Per task: the ESN+FB run and the TESN runs of each prior (closest first, as the paper orders them)."""

PRIOR_PARAMETERS = {"N(0.15, 0.05)": (0.15, 0.05), "N(2.4, 0.8)": (2.4, 0.8), "N(0.24, 0.08)": (0.24, 0.08),
                    "N(1.5, 0.5)": (1.5, 0.5), "N(1, 0.3)": (1.0, 0.3)}


def _available(results: Path, task: str) -> bool:
    ref, priors = DISCUSSION_PRIORS[task]
    return all((results / "runs" / r / "run.json").is_file() for r in (ref, *priors.values()))


def discussion_distances(results: str | Path, *, rng: np.random.Generator, n_boot: int = 200) -> pd.DataFrame:
    """One row per task and prior: every distance to ESN+FB's inputs with its bootstrap interval."""
    results = Path(results)
    rows = []
    for task, (ref_run, priors) in DISCUSSION_PRIORS.items():
        if not _available(results, task):
            continue
        steps = int(pd.read_json(results / "runs" / ref_run / "run.json", typ="series")["config"]["steps"])
        reference = applied_inputs(results / "runs" / ref_run, steps=(CONVERGED_FROM, steps), phases=("closed_loop",))
        for label, run_id in priors.items():
            prior = applied_inputs(results / "runs" / run_id, phases=("prior",))
            row = {"task": task, "prior": label, "run": run_id, "prior_mean": prior["u_bar"].mean(),
                   "reference_mean": reference["u_bar"].mean(), "reference_std": reference["u_bar"].std()}
            intervals = bootstrap_distances(prior, reference, "u_bar", n_boot=n_boot, rng=rng)
            for metric, interval in intervals.items():
                row.update({metric: interval.estimate, f"{metric}_low": interval.low, f"{metric}_high": interval.high})
            rows.append(row)
    return pd.DataFrame(rows)


def ordering_verdicts(table: pd.DataFrame) -> list[tuple[str, str, bool]]:
    """The Discussion's orderings: the "close" prior is nearer than the original and the "far" one."""
    out = []
    for task, (_, priors) in DISCUSSION_PRIORS.items():
        sub = table[table["task"] == task].set_index("prior")
        if sub.empty:
            continue
        close, original, far = list(priors)
        for metric in DISTANCES_1D:
            holds = sub.loc[close, metric] < sub.loc[original, metric] and sub.loc[close, metric] < sub.loc[far, metric]
            out.append((task, f"{close} closer than {original} and {far} ({metric})", bool(holds)))
    return out


def draw_discussion_inputs(results: str | Path):
    """The input distributions of Fig. output (a)/(b) with the four priors of the Discussion overlaid."""
    results = Path(results)
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, (letter, task) in zip(axes, (("(a)", "step"), ("(b)", "tracking"))):
        ref_run, _ = DISCUSSION_PRIORS[task]
        path = results / "runs" / ref_run
        steps = int(pd.read_json(path / "run.json", typ="series")["config"]["steps"])
        sample = applied_inputs(path, steps=(CONVERGED_FROM, steps), phases=("closed_loop",))["u_bar"].to_numpy()
        plot_input_distribution(ax, sample, priors={k: v for k, v in PRIOR_PARAMETERS.items()},
                                rng=np.random.default_rng(0), xlim=(0.0, 1.2))
        ax.set_title(f"{letter} {task} task: ESN+FB inputs (k >= {CONVERGED_FROM}) and TESN priors", fontsize=9)
        ax.set_yscale("log")
        ax.set_ylim(1e-2, None)
    fig.tight_layout()
    return fig

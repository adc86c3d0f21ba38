# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 — Training-data distributions: the paper's Discussion, step by step
#
# The Discussion argues that the P-D feedback steers the plant's input-output data close to
# the "optimal" distribution (ESN+FB's applied inputs), and that a TESN prior trained closer
# to it performs better. Here we measure that, then go beyond the four hand-picked priors
# with a sweep over a grid of priors.

# %% tags=["parameters"]
SEEDS = 20
SWEEP_SEEDS = 10
SWEEP_STEPS = None  # None: the task's reproduction length
OUT = "notebook-results/discussion"

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from analysis.discussion import discussion_distances, draw_discussion_inputs, ordering_verdicts
from analysis.distributions import (
    bootstrap_distances,
    distances_1d,
    distances_2d,
    summary,
)
from analysis.report import reproduce
from analysis.sweep import sweep_priors
from analysis.training import applied_inputs, training_pairs

scenarios = ["step", "tracking", "step_distribution", "tracking_distribution"]
result = reproduce(OUT, seeds=SEEDS, only=scenarios, overwrite=True)
runs = Path(OUT) / "runs"

# %% [markdown]
# ## 0. The committed 1,000-seed result
# The Discussion's distances between each TESN prior's inputs and ESN+FB's (k ≥ 1,000), and the
# mechanism (early training pairs against the optimal ones), from `esn-fmu reproduce --seeds 1000`
# (`docs/results`). Below, the toolkit computes the same on this notebook's own `SEEDS`-seed runs.

# %%
import pandas as pd
from IPython.display import Image, display

from analysis.publish import committed_results

committed = committed_results()
display(
    pd.read_csv(committed / "discussion_distances.csv")[
        ["task", "prior", "wasserstein", "wasserstein_low", "wasserstein_high", "ks", "energy"]
    ]
)
display(pd.read_csv(committed / "discussion_mechanism.csv"))
display(Image(str(committed / "figures" / "fig_discussion_inputs.png")))
display(Image(str(committed / "figures" / "fig_discussion_mechanism.png")))

# %% [markdown]
# ## 1. The data the RLS learned from
# ESN+FB's applied inputs and measured outputs, and TESN's prior-phase data (`phase == "prior"`).

# %%
esnfb = applied_inputs(runs / "tracking-esnfb", steps=(1000, 5000))
tesn = applied_inputs(runs / "tracking-tesn")
print("ESN+FB, k >= 1000:", summary(esnfb["u_bar"]))
print("TESN prior N(1, 0.3):", summary(tesn.query("phase == 'prior'")["u_bar"]))
training_pairs(runs / "tracking-esnfb", seeds=[0], steps=(1000, 1010))

# %% [markdown]
# ## 2. Distances, 1-D on ū and 2-D on (ū, ỹ), with seed-level bootstrap intervals

# %%
rng = np.random.default_rng(0)
prior = tesn.query("phase == 'prior'")
print(distances_1d(prior["u_bar"], esnfb["u_bar"]))
print(
    distances_2d(
        prior[["u_bar", "y_meas"]].to_numpy(), esnfb[["u_bar", "y_meas"]].to_numpy(), rng=rng
    )
)
{m: str(i) for m, i in bootstrap_distances(prior, esnfb, "u_bar", n_boot=100, rng=rng).items()}

# %% [markdown]
# ## 3. The four priors of the Discussion against ESN+FB's inputs

# %%
table = discussion_distances(OUT, rng=np.random.default_rng(1), n_boot=100)
table[["task", "prior", "wasserstein", "wasserstein_low", "wasserstein_high", "ks", "energy"]]

# %%
ordering_verdicts(table)

# %%
fig = draw_discussion_inputs(OUT)
plt.show()

# %% [markdown]
# ## 4. Beyond the paper: a sweep over priors
# TESN with priors f_sat(N(mean, std)) over a grid; Spearman's rank correlation between the
# prior's distance to ESN+FB's inputs and TESN's error.

# %%
sweep = sweep_priors(
    Path(OUT) / "sweep",
    task="tracking",
    seeds=SWEEP_SEEDS,
    means=(0.1, 0.24, 0.6, 1.2, 2.5),
    stds=(0.05, 0.1, 0.2, 0.4, 0.8),
    steps=SWEEP_STEPS,
    overwrite=True,
)
sweep.correlations

# %%
from IPython.display import Image, display

display(Image(str(Path(OUT) / "sweep" / "figures" / "sweep_heatmap.png")))
display(Image(str(Path(OUT) / "sweep" / "figures" / "sweep_scatter.png")))

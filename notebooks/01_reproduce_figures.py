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
# # 01 — Reproduce the paper's figures from Parquet logs
#
# First the committed 1,000-seed reproduction (`docs/results`, made by `esn-fmu reproduce
# --seeds 1000`): its claims table and its figures, the paper-strength result. Then the same
# pipeline run here with `SEEDS` seeds per run: every scenario of sections 3 and 4 simulated to
# Parquet, every figure and the claims table drawn **from the Parquet logs**, the same code as
# `esn-fmu reproduce`. With `SEEDS = 1000` this is the paper's setting (a few minutes).

# %% tags=["parameters"]
SEEDS = 20
OUT = "notebook-results/reproduce"

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd
from IPython.display import Image, display

from analysis.figures import draw_scenario
from analysis.publish import claims_table, committed_results
from analysis.report import reproduce
from analysis.scenarios import SCENARIOS

pd.set_option("display.max_colwidth", 120)
committed = committed_results()

# %% [markdown]
# ## The committed 1,000-seed reproduction: every claim, with 95 % seed-bootstrap intervals

# %%
claims_table(committed / "claims.json")

# %% [markdown]
# ## Its figures (1,000 seeds: seed mean as a line, mean ± std shaded)

# %%
for scenario in SCENARIOS.values():
    display(Image(str(committed / "figures" / f"{scenario.figure}.png")))

# %% [markdown]
# ## The same pipeline here, with `SEEDS` seeds per run

# %%
result = reproduce(OUT, seeds=SEEDS, overwrite=True)
print(
    f"{len(result.stats)} runs, {sum(v.verdict == 'holds' for v in result.verdicts)} of "
    f"{len(result.verdicts)} claims hold"
)

# %% [markdown]
# ## The claims table at `SEEDS` seeds (intervals are wider than at 1,000)

# %%
pd.DataFrame(
    [
        {
            "id": v.claim.id,
            "claim": v.claim.text,
            "measured [95 % interval]": v.measured,
            "criterion": v.criterion,
            "verdict": v.verdict,
        }
        for v in result.verdicts
    ]
)

# %% [markdown]
# ## Every figure, redrawn from the per-step seed statistics of the logs

# %%
for name, scenario in SCENARIOS.items():
    fig = draw_scenario(scenario, result.stats)
    plt.show()
    plt.close(fig)

# %% [markdown]
# ## One run, from its raw log
# The long table has one row per seed and step; `read_log` filters by seed and step window on disk.

# %%
from esn_fmu.logs import read_log

log = read_log(
    Path(OUT) / "runs" / "tracking-esnfb",
    seeds=[0, 1],
    steps=(0, 500),
    columns=["y_ref", "y", "u_bar"],
)
log.head()

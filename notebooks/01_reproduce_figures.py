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
# Runs the paper's scenarios (section 3 and 4) with `SEEDS` seeds each, then draws every
# figure and the claims table **from the Parquet logs** — the same code as
# `esn-fmu reproduce`. With `SEEDS = 1000` this is the paper's setting (about 5 minutes).

# %% tags=["parameters"]
SEEDS = 20
OUT = "notebook-results/reproduce"

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from analysis.figures import draw_scenario
from analysis.report import reproduce
from analysis.scenarios import SCENARIOS

result = reproduce(OUT, seeds=SEEDS, overwrite=True)
print(f"{len(result.stats)} runs, {sum(v.verdict == 'holds' for v in result.verdicts)} of {len(result.verdicts)} claims hold")

# %% [markdown]
# ## The claims table

# %%
pd.DataFrame([{"id": v.claim.id, "claim": v.claim.text, "measured [95 % interval]": v.measured,
               "criterion": v.criterion, "verdict": v.verdict} for v in result.verdicts])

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

log = read_log(Path(OUT) / "runs" / "tracking-esnfb", seeds=[0, 1], steps=(0, 500), columns=["y_ref", "y", "u_bar"])
log.head()

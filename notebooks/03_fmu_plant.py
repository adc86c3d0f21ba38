# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 03 — Control an FMU plant and analyse its logs
#
# The same ESN+FB controller drives an FMU (here the project's continuous-time tank, built
# from C source; any FMI 2.0 / 3.0 FMU works the same way), through co-simulation and model
# exchange, and writes the same Parquet logs as the built-in plants.

# %% tags=["parameters"]
SEEDS = 4
STEPS = 3000
OUT = "notebook-results/fmu"

# %%
from pathlib import Path

import matplotlib.pyplot as plt

from analysis.figures import plot_decomposition, plot_tracking
from analysis.loading import seed_stats
from esn_fmu import RunConfig, Step
from esn_fmu.fmu import FmuPlantConfig, describe_fmu
from esn_fmu.logs import read_log
from esn_fmu.runner import run
from plant_models.fmus import build_fmu

fmu_path = build_fmu("tank", fmi_version=3)
print(describe_fmu(fmu_path))

# %%
results = {}
for interface in ("cs", "me"):
    tank = FmuPlantConfig(
        path=fmu_path, inputs="u", outputs="y", step_size=0.1, interface=interface
    )
    config = RunConfig(method="esn+fb", reference=Step(level=1.0), steps=STEPS, plant=tank)
    summary = run(config, range(SEEDS), Path(OUT) / interface, overwrite=True)
    print(summary.line(config, plant=f"tank ({interface})"))
    results[interface] = seed_stats(Path(OUT) / interface)

# %%
fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
for row, (interface, stats) in enumerate(results.items()):
    plot_tracking(axes[row, 0], stats, title=f"tank ({interface}): output")
    plot_decomposition(axes[row, 1], stats, title=f"tank ({interface}): controller outputs")
fig.tight_layout()
plt.show()

# %%
log = read_log(Path(OUT) / "me", seeds=[0], steps=(STEPS - 5, STEPS))
log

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
# # 04 — Two levels from two pumps: ESN+FB on the quadruple tank
#
# Johansson's quadruple tank (2000), in its minimum-phase setting P−: pump 1 feeds tank 1 and,
# through the upper tank 4, tank 2; pump 2 feeds tank 2 and, through tank 3, tank 1. The two
# lower levels `h1`, `h2` [cm] are the outputs, the pump voltages `v1`, `v2` [V] the inputs.
# One ESN controls both (a readout row per pump, one shared RLS matrix), each pump's P-D law
# acting on the level of its index (`docs/mimo.md` has the equations).
#
# First the coupling, open loop; then ESN+FB, FB and TESN on a step of both levels, per output
# and aggregated.

# %% tags=["parameters"]
SEEDS = 20
STEPS = 3000
OUT = "notebook-results/mimo"

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from analysis.figures import plot_decomposition, plot_tracking
from analysis.loading import output_stats
from analysis.metrics import final_window, window_mae
from esn_fmu import MimoPlantConfig, RunConfig, Step, run
from plant_models.mimo import mimo_model

model = mimo_model("quadruple_tank")
print(model.description)
pd.DataFrame(
    [(s.name, "input", s.unit, s.min, s.max, s.start) for s in model.inputs]
    + [(s.name, "output", s.unit, s.min, s.max, s.start) for s in model.outputs],
    columns=["variable", "role", "unit", "min", "max", "rest"],
)

# %% [markdown]
# ## The coupling
#
# Each pump raised by 0.5 V from rest, the other held: both levels move. Pump 1 raises `h1`
# more than `h2` (γ1 = 0.70 of its flow goes to tank 1), pump 2 raises `h2` more than `h1`
# (γ2 = 0.60): the pairing by index puts each pump on the level it moves most.

# %%
params = model.parameter_values()
seconds = np.arange(600) * model.step_size
fig, axes = plt.subplots(1, 2, figsize=(10, 3.2), sharey=True)
for ax, pump in zip(axes, range(model.m)):
    u = model.rest_inputs().copy()
    u[pump] += 0.5
    x = model.start_states(1)
    levels = []
    for _ in seconds:
        x = model.advance(x, u[None, :], params)
        levels.append(model.output(x, params)[0])
    levels = np.array(levels)
    for j, out in enumerate(model.outputs):
        ax.plot(seconds, levels[:, j] - out.start, label=f"{out.name} − rest")
    ax.set_title(f"{model.inputs[pump].name} + 0.5 V")
    ax.set_xlabel("time [s]")
    ax.legend()
axes[0].set_ylabel("level change [cm]")
fig.tight_layout()
plt.show()

# %% [markdown]
# ## ESN+FB, FB and TESN on a step of both levels
#
# `h1` from 12.4 to 14 cm and `h2` from 12.7 to 11 cm at once: the pumps must move apart, which
# the coupling resists. The same as
# `esn-fmu run --plant quadruple_tank --method METHOD --reference step --step-level 14,11`.

# %%
levels = (14.0, 11.0)
runs = {}
for method in ("esn+fb", "fb", "tesn"):
    config = RunConfig(
        method=method,
        plant=MimoPlantConfig("quadruple_tank"),
        reference=Step(level=levels),
        steps=STEPS,
    )
    summary = run(config, range(SEEDS), Path(OUT) / method, overwrite=True)
    print(summary.line(config, plant="quadruple_tank"))
    runs[method] = output_stats(Path(OUT) / method)  # {"h1": SeedStats, "h2": SeedStats}

# %%
fig, axes = plt.subplots(2, len(runs), figsize=(4.2 * len(runs), 6), sharex=True)
for col, (method, per_output) in enumerate(runs.items()):
    for row, (output, stats) in enumerate(per_output.items()):
        plot_tracking(axes[row, col], stats, title=f"{method.upper()}: {output}", from_zero=False)
        axes[row, col].set_ylabel(f"{output} [cm]")
fig.tight_layout()
plt.show()

# %% [markdown]
# Per output, in % of its step from rest: the mean |error| of the seed mean over the first
# 20 % of the steps (the initial transient) and the last 20 % (the final window); the last
# column of each is the mean of the two outputs.

# %%
rest = {s.name: s.start for s in model.outputs}
step = {name: abs(level - rest[name]) for name, level in zip(rest, levels)}
rows = []
for method, per_output in runs.items():
    row = {"method": method.upper()}
    for window_name in ("transient", "final"):
        values = []
        for output, stats in per_output.items():
            window = (0, stats.steps // 5) if window_name == "transient" else final_window(stats)
            values.append(100 * window_mae(stats, window) / step[output])
            row[f"{window_name} {output} %"] = values[-1]
        row[f"{window_name} mean %"] = float(np.mean(values))
    rows.append(row)
table = pd.DataFrame(rows).set_index("method")
table.round(3)

# %% [markdown]
# ## What the controller does on each pump
#
# ESN+FB's feedforward element `u^f` (the ESN's inverse model) and its feedback element
# `ū − u^f`, per pump: as in the paper, the feedback carries the loop while the ESN learns,
# then hands over to it.

# %%
fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), sharex=True)
for ax, (output, stats) in zip(axes, runs["esn+fb"].items()):
    plot_decomposition(ax, stats, title=f"ESN+FB: pump {stats.input} (on {output})")
    ax.set_ylabel("[V]")
fig.tight_layout()
plt.show()

# %% [markdown]
# TESN's prior phase drives each pump with draws of N(1.0, 0.3) on its normalised range (the
# paper's prior for Nonlinear 1), here most of the way to full voltage while the operating
# point is 3 V of 10: trained on inputs far from those the loop applies, its inverse model
# starts wrong, which is the Discussion's point about prior data, on a plant with two outputs.
#
# On the non-minimum-phase setting P+ (`quadruple_tank_nmp`) neither pairing closes the loop
# with the paper's gains, and ESN+FB does not settle at any gain we tried; FB with the
# crosswise pairing at a low gain does. `docs/mimo.md` and `docs/zoo_mimo.md` have the numbers.

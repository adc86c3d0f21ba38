"""What commissioning found, drawn and written out (``esn-fmu identify``): the experiment with
the fitted models over it, the model as JSON, the settings as a study file."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from esn_fmu.commissioning import Commissioned

if TYPE_CHECKING:  # pragma: no cover
    from esn_fmu.commissioning import Commissioning

__all__ = ["plot_experiment", "write_identification", "MODEL", "STUDY", "FIGURE"]

MODEL, STUDY, FIGURE = "model.json", "study.toml", "experiment.png"
"""What ``esn-fmu identify --out DIR`` writes into DIR."""


def plot_experiment(found: "Commissioning", path: Path) -> None:
    """The experiment: one row per output, one column per input's run, the change the input's
    steps caused (its run less the baseline) with each fitted model's response drawn over it, and
    the input below; an operating-point run in a column of its own.  Every sample is drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = found.data
    m, p = data.u.shape[2], data.y.shape[2]
    runs = m + (data.operating is not None)
    t = data.step_size * np.arange(1, data.u.shape[1] + 1)
    fig, axes = plt.subplots(
        p + 1, runs, figsize=(4.5 * runs, 2.4 * (p + 1)), sharex="col", squeeze=False
    )
    hold = data.hold
    for i in range(m):
        u0, first, second = data.levels[i]
        for j in range(p):
            ax = axes[j, i]
            ax.plot(t, data.change(i)[:, j], color="C0", lw=1.2, label="measured")
            model = found.models[j][i] if data.operating is None else None
            if model is not None and model.responds:
                step1 = model.response(t[:hold] - t[0] + data.step_size, first - u0)
                ax.plot(t[:hold], step1, "--", color="C3", lw=1.0, label="fitted")
            ax.set_ylabel(f"Δ{found.outputs[j]}")
            ax.set_title(f"{found.outputs[j]} ← {found.inputs[i]}", fontsize=9)
            ax.grid(alpha=0.3)
        axes[p, i].step(t, data.u[1 + i, :, i], where="post", color="C2", lw=1.0)
        axes[p, i].set_ylabel(found.inputs[i])
        axes[p, i].set_xlabel("t (s) since the experiment started")
        axes[p, i].grid(alpha=0.3)
    if data.operating is not None:
        u, y = data.operating
        to = data.step_size * np.arange(1, len(u) + 1)
        ax = axes[0, m]
        ax.plot(to, y, color="C0", lw=1.2, label="measured")
        model = found.models[0][0]
        base = float(np.mean(y[2 * hold - max(hold // 10, 1) : 2 * hold]))
        fitted = base + model.response(
            to[2 * hold : 3 * hold] - to[2 * hold - 1], u[2 * hold] - u[0]
        )
        ax.plot(to[2 * hold : 3 * hold], fitted, "--", color="C3", lw=1.0, label="fitted")
        ax.set_title(f"at the operating input {u[0]:g}", fontsize=9)
        ax.set_ylabel(found.outputs[0])
        ax.grid(alpha=0.3)
        axes[1, m].step(to, u, where="post", color="C2", lw=1.0)
        axes[1, m].set_xlabel("t (s)")
        axes[1, m].grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(found.line(), fontsize=8, wrap=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_identification(
    done: Commissioned, seeds: Sequence[int], out: Path, command: str
) -> list[Path]:
    """Write ``done`` into ``out`` (a new directory): :data:`MODEL` (the experiment's shape, each
    pair's model, the settings and their rules, the command), :data:`STUDY` (the commissioned
    settings as a study file for ``esn-fmu run --config``, commissioning off: its settings are
    already there) and :data:`FIGURE`; the files written."""
    from esn_fmu.tuning import study_file

    import tomli_w

    found = done.found
    assert found is not None
    out.mkdir(parents=True)
    config = done.config.with_absolute_paths()
    config = replace(config, plant=replace(config.fmu, commissioning="off"))
    model = {"command": command, **found.record()}
    (out / MODEL).write_text(json.dumps(model, indent=2) + "\n")
    study = study_file(config, seeds)
    header = (
        f"# esn-fmu identify's settings ({command}): esn-fmu run --config {STUDY} --out RUN\n"
        "# commissioning is off: the settings below are what it chose\n"
    )
    (out / STUDY).write_text(header + tomli_w.dumps(study))
    plot_experiment(found, out / FIGURE)
    return [out / MODEL, out / STUDY, out / FIGURE]

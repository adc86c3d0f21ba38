"""The paper's figures, drawn from per-step seed statistics.

Each result is drawn as in the paper: the seed mean as a solid line and the
mean ± the across-seed standard deviation as a shaded band.  The building
blocks take an ``ax`` and return it, so they compose in notebooks; the
:func:`draw_scenario` function lays out a whole figure of the paper.

Nothing is hidden (:func:`fit_limits`): the y-limits come from the data, always
holding every seed-mean line whole and the bands up to their 0.5 / 99.5 %
quantiles; where a band runs beyond the axes, the panel says so (a mark on the
edge and a note); a panel whose seed mean spans more than a decade beyond the
bands' bulk gets a symlog axis.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np

from analysis.scenarios import Scenario

from .loading import SeedStats, seed_stats  # noqa: E402

__all__ = [
    "plot_band",
    "plot_tracking",
    "plot_decomposition",
    "plot_errors",
    "mark_switch",
    "draw_scenario",
    "fit_limits",
]

COLORS = {
    "y": "tab:blue",
    "u_f": "tab:orange",
    "fb": "tab:green",
    "e": "tab:red",
    "alt": "tab:purple",
}


def plot_band(
    ax, mean: np.ndarray, std: np.ndarray, *, label: str, color: str, k: np.ndarray | None = None
):
    """Seed mean as a line and mean ± std as a band (recorded on ``ax`` for :func:`fit_limits`)."""
    k = np.arange(mean.size) if k is None else k
    ax.plot(k, mean, color=color, lw=1.0, label=label, zorder=3)
    ax.fill_between(k, mean - std, mean + std, color=color, alpha=0.25, lw=0)
    ax._esn_bands = getattr(ax, "_esn_bands", []) + [(k, np.asarray(mean), np.asarray(std), color)]
    return ax


BAND_QUANTILES = (0.005, 0.995)
"""The part of the bands the y-limits always hold (the seed means are always held whole)."""
DECADES = 10.0
"""A seed mean reaching this many times beyond the bands' bulk gets a symlog axis."""


def fit_limits(ax, lines: Sequence[np.ndarray] = ()) -> tuple[float, float]:
    """Set ``ax``'s y-limits from what was drawn on it; mark and note the bands it clips.

    Held whole: every band's seed mean and the extra ``lines`` (a reference).  Held up to
    :data:`BAND_QUANTILES`: the bands.  Returns the limits.
    """
    bands = getattr(ax, "_esn_bands", [])
    whole = [m[np.isfinite(m)] for _, m, _, _ in bands] + [
        np.asarray(x)[np.isfinite(x)] for x in lines
    ]
    whole = np.concatenate([w for w in whole if w.size] or [np.zeros(1)])
    edges = [np.concatenate([m - s, m + s]) for _, m, s, _ in bands]
    edges = np.concatenate(edges) if edges else whole
    edges = edges[np.isfinite(edges)]
    q_lo, q_hi = np.quantile(edges, BAND_QUANTILES) if edges.size else (whole.min(), whole.max())
    lo, hi = min(float(whole.min()), float(q_lo)), max(float(whole.max()), float(q_hi))
    bulk = max(float(q_hi - q_lo), 1e-12)
    pad = 0.05 * max(hi - lo, 1e-9)
    lo, hi = lo - pad, hi + pad
    far = (float(whole.max()) - float(q_hi)) > DECADES * bulk or (
        float(q_lo) - float(whole.min())
    ) > DECADES * bulk
    if far and lo <= 0.0 <= hi:  # a symmetric log scale around 0 (none for a room at 293 K)
        ax.set_yscale("symlog", linthresh=bulk)
    ax.set_ylim(lo, hi)
    clipped = 0
    for k, m, s, color in bands:
        above, below = (m + s) > hi, (m - s) < lo
        for mask, edge, marker in ((above, hi, "^"), (below, lo, "v")):
            if mask.any():
                ax.plot(
                    k[mask],
                    np.full(int(mask.sum()), edge),
                    marker,
                    ms=2.5,
                    color=color,
                    clip_on=False,
                    zorder=4,
                    ls="none",
                )
        clipped = max(clipped, int((above | below).sum()))
    if clipped:
        ax.text(
            0.01,
            0.02,
            f"band clipped at {clipped} step{'s' if clipped > 1 else ''} (marks on the edge)",
            transform=ax.transAxes,
            fontsize=6,
            color="0.3",
            va="bottom",
        )
    return lo, hi


def _finish(ax, ylabel: str, title: str | None):
    ax.set_xlabel("step $k$")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    return ax


def plot_tracking(ax, stats: SeedStats, *, title: str | None = None, from_zero: bool = True):
    """Reference (dashed) and output ``y`` (mean ± std).  ``from_zero``: the y-axis holds 0, as
    the paper's figures do (its plants rest at 0); ``False`` for a plant in engineering units,
    whose output rests far from 0 (a room at 293 K), so the axis holds what was drawn."""
    ax.plot(stats.k, stats.mean["y_ref"], "k--", lw=0.8, label="$y^d$")
    plot_band(ax, stats.mean["y"], stats.std["y"], label="$y$", color=COLORS["y"], k=stats.k)
    fit_limits(ax, [stats.mean["y_ref"], *([np.zeros(1)] if from_zero else [])])
    return _finish(ax, "output", title)


def plot_decomposition(
    ax, stats: SeedStats, *, title: str | None = None, prefix: str = "", fit: bool = True
):
    """Feedforward element ``u^f`` and feedback element ``ū - u^f`` (mean ± std); ``fit=False``
    leaves the limits to the caller (who adds more bands, then calls :func:`fit_limits`)."""
    plot_band(
        ax,
        stats.mean["u_f"],
        stats.std["u_f"],
        label=f"{prefix}$u^f$",
        color=COLORS["u_f"],
        k=stats.k,
    )
    plot_band(
        ax,
        stats.mean["fb"],
        stats.std["fb"],
        label=f"{prefix}$\\bar u - u^f$",
        color=COLORS["fb"],
        k=stats.k,
    )
    if fit:
        fit_limits(ax)
    return _finish(ax, "controller output", title)


def plot_errors(ax, stats: Mapping[str, SeedStats], *, title: str | None = None):
    """Tracking errors ``e = y^d - y`` of several runs (mean ± std)."""
    colors = [COLORS["e"], COLORS["alt"], COLORS["y"]]
    for color, (label, s) in zip(colors, stats.items()):
        plot_band(ax, s.mean["e"], s.std["e"], label=label, color=color, k=s.k)
    ax.axhline(0.0, color="k", lw=0.5)
    fit_limits(ax, [np.zeros(1)])
    return _finish(ax, "error $y^d - y$", title)


def mark_switch(ax, switch_step: int, steps: int):
    """Green zone before the plant switch, grey zone after (as in the paper's disturbance
    figure)."""
    ax.axvspan(0, switch_step, color="tab:green", alpha=0.08, lw=0)
    ax.axvspan(switch_step, steps, color="0.5", alpha=0.12, lw=0)
    return ax


def _letter(i: int) -> str:
    return f"({'abcdefgh'[i]})"


def draw_scenario(scenario: Scenario, stats: Mapping[str, SeedStats]):
    """The paper's figure for ``scenario`` from the statistics of its runs (keyed by run id)."""
    panels: Sequence[tuple[str, str]] = scenario.runs
    layout = scenario.layout
    if layout == "tracking" and len(panels) == 4:
        same_length = len({stats[run].steps for _, run in panels}) == 1
        fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=same_length)
        for i, (ax, (label, run)) in enumerate(zip(axes.flat, panels)):
            plot_tracking(ax, stats[run], title=f"{_letter(i)} {label}")
    elif layout == "decomposition":
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
        for i, (ax, (label, run)) in enumerate(zip(axes, panels)):
            plot_decomposition(ax, stats[run], title=f"{_letter(i)} {label} task")
    elif layout == "disturbance":
        (label_a, run_a), (label_b, run_b) = panels
        a, b = stats[run_a], stats[run_b]
        switch = int(a.config["plant"]["switch_step"])
        fig, axes = plt.subplots(2, 2, figsize=(9, 6), sharex=True)
        plot_tracking(axes[0, 0], a, title=f"(a) {label_a}")
        plot_tracking(axes[0, 1], b, title=f"(b) {label_b}")
        plot_errors(axes[1, 0], {label_a: a, label_b: b}, title="(c) Control errors")
        plot_decomposition(
            axes[1, 1], a, title="(d) Controller outputs", prefix=f"{label_a} ", fit=False
        )
        plot_band(
            axes[1, 1],
            b.mean["u_f"],
            b.std["u_f"],
            label=f"{label_b} $u^f$",
            color=COLORS["alt"],
            k=b.k,
        )
        fit_limits(axes[1, 1])
        axes[1, 1].legend(fontsize=7, loc="upper right")
        for ax in axes.flat:
            mark_switch(ax, switch, a.steps)
    elif layout == "tracking+outputs":
        ((label, run),) = panels
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
        plot_tracking(axes[0], stats[run], title="(a) Tracking result")
        plot_decomposition(axes[1], stats[run], title="(b) Controller outputs")
    else:  # tracking panels side by side (marking the plant switch where there is one)
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
        for i, (ax, (label, run)) in enumerate(zip(axes, panels)):
            s = stats[run]
            plot_tracking(ax, s, title=f"{_letter(i)} {label}")
            switch = s.config["plant"].get("switch_step")
            if switch is not None:
                mark_switch(ax, int(switch), s.steps)
    n_seeds = max(stats[r].n_seeds for _, r in panels)
    fig.suptitle(f"{scenario.figure}: {n_seeds} seeds, mean ± std", fontsize=9)
    fig.tight_layout()
    return fig


def _plant_name(config: Mapping) -> str:
    """The plant a run's recorded config names: its FMU's file, or the built-in plant's name."""
    plant = config.get("plant")
    if isinstance(plant, Mapping):
        if isinstance(plant.get("fmu"), Mapping):
            return Path(plant["fmu"]["path"]).name
        return str(plant.get("name") or plant.get("object", {}).get("name") or "its plant")
    return "its plant"


def plot_run(path: "str | os.PathLike[str]", out: "str | os.PathLike[str]") -> Path:
    """Any run's figure (``esn-fmu plot RUN``): a row per output, its seeds' mean and band
    (± std) against the reference, then a row per input, its applied ``ū`` the same way; every
    step of every seed, in the plant's units, written to ``out``."""
    from esn_fmu.logs import layout_of, read_manifest

    manifest = read_manifest(path)
    layout = layout_of(manifest)
    siso = layout.is_siso
    rows = len(layout.outputs) + len(layout.inputs)
    fig, axes = plt.subplots(rows, 1, figsize=(8, 2.4 * rows), sharex=True, squeeze=False)
    n = len(manifest["seeds"])
    config = manifest["config"]
    for j, name in enumerate(layout.outputs):
        stats = seed_stats(path, ("y", "y_ref"), output=None if siso else name)
        plot_tracking(axes[j, 0], stats, title=f"{name}: {n} seeds, mean ± std", from_zero=False)
    for i, name in enumerate(layout.inputs):
        ax = axes[len(layout.outputs) + i, 0]
        stats = seed_stats(path, ("u_bar",), input=None if siso else name)
        plot_band(
            ax, stats.mean["u_bar"], stats.std["u_bar"], label="ū", color=COLORS["fb"], k=stats.k
        )
        fit_limits(ax)
        _finish(ax, name, None)
    fig.suptitle(f"{config['method']} on {_plant_name(config)} ({path})", fontsize=9)
    fig.tight_layout()
    out = Path(out)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out

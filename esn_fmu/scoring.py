"""A trial's score (what esn-fmu tune minimises, and the zoo benchmark reports): each seed's
transient and final error in percent of the region the reference visits from rest, a diverged
seed the penalty."""

from __future__ import annotations


import logging
import math
import os
from typing import TYPE_CHECKING

import numpy as np


if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "DIVERGED_PENALTY",
    "FINAL_FRACTION",
    "TRANSIENT_FRACTION",
    "objective",
    "region_span",
    "run_errors",
    "score_run",
    "seed_errors",
]

logger = logging.getLogger(__name__)

JOURNAL, TRIALS, BEST, SUMMARY = "study.journal", "trials", "best.toml", "tune.json"
"""The study directory's names."""


TRANSIENT_FRACTION = 0.2
"""The transient window: the first fifth of the steps."""


FINAL_FRACTION = 0.2
"""The final window: the last fifth of the steps."""


DIVERGED_PENALTY = 1000.0
"""What a diverged seed scores (% of the reference's region): ten times a miss of the whole
step, far above any seed that stays finite."""


def seed_errors(log: "pd.DataFrame", steps: int) -> "pd.DataFrame":
    """One row per seed of a run's log (columns ``seed``, ``k``, ``y_ref``, ``y``): the mean
    absolute error over the transient window (the first :data:`TRANSIENT_FRACTION` of the steps)
    and the final window (the last :data:`FINAL_FRACTION`), in % of the region the reference
    visits (its range with the output the plant rests at: a step's height), and whether the seed
    diverged (a non-finite output).

    >>> import pandas as pd
    >>> log = pd.DataFrame({"seed": 0, "k": range(10), "y_ref": 2.0, "y": [0.0] + [1.9] * 9})
    >>> seed_errors(log, 10).round(3).to_dict("records")
    [{'seed': 0, 'transient': 52.5, 'final': 5.0, 'diverged': False}]
    """
    import pandas as pd

    fifth_t = max(1, int(round(steps * TRANSIENT_FRACTION)))
    fifth_f = max(1, int(round(steps * FINAL_FRACTION)))
    seed = log["seed"].to_numpy()
    k = log["k"].to_numpy()
    order = np.lexsort((k, seed))
    seed, k = seed[order], k[order]
    ref = log["y_ref"].to_numpy(dtype=float)[order]
    y = log["y"].to_numpy(dtype=float)[order]
    e = np.abs(ref - y) * (100.0 / region_span(ref, float(np.nanmedian(y[k == k.min()]))))
    names, starts, counts = np.unique(seed, return_index=True, return_counts=True)
    rows = []
    for name, at, n in zip(names, starts, counts):
        seed_e = e[at : at + n]
        diverged = bool(n < steps or not np.isfinite(seed_e).all())
        rows.append(
            {
                "seed": int(name),
                "transient": np.nan if diverged else float(np.mean(seed_e[:fifth_t])),
                "final": np.nan if diverged else float(np.mean(seed_e[-fifth_f:])),
                "diverged": diverged,
            }
        )
    return pd.DataFrame(rows)


def region_span(reference: np.ndarray, rest: float) -> float:
    """What errors are a percentage of: the span of the region the run visits, the reference's
    range with the output the plant rests at (a step's height from rest; a tracking signal's
    range).  ``max(|rest|, 1)`` if the reference stays at rest."""
    span = max(float(np.max(reference)), rest) - min(float(np.min(reference)), rest)
    return span if span > 0 else max(abs(rest), 1.0)


def objective(errors: "pd.DataFrame") -> float:
    """A trial's score (lower is better): the mean over seeds of transient plus final error (%),
    a diverged seed counting :data:`DIVERGED_PENALTY`, and no seed more (a seed that stays finite
    but wild is as bad as one that diverges, not worse)."""
    per_seed = np.where(
        errors["diverged"].to_numpy(),
        DIVERGED_PENALTY,
        np.minimum(errors["transient"] + errors["final"], DIVERGED_PENALTY),
    )
    return float(np.mean(per_seed))


def run_errors(run_dir: str | os.PathLike[str], steps: int) -> "pd.DataFrame":
    """:func:`seed_errors` of a run's log; for a plant with several outputs each seed's errors
    are the mean over its outputs of each output's (in % of that output's region), and a seed
    diverged if any output did."""
    from .logs import layout_of, read_log, read_manifest

    layout = layout_of(read_manifest(run_dir))
    log = read_log(run_dir, columns=["y_ref", "y"])
    if layout.is_siso:
        return seed_errors(log, steps)
    per_output = [
        seed_errors(
            log[["seed", "k", layout.column("y_ref", name), layout.column("y", name)]].set_axis(
                ["seed", "k", "y_ref", "y"], axis=1
            ),
            steps,
        ).set_index("seed")
        for name in layout.outputs
    ]
    combined = sum(e[["transient", "final"]] for e in per_output) / len(per_output)
    combined["diverged"] = np.logical_or.reduce([e["diverged"] for e in per_output])
    return combined.reset_index()


def score_run(run_dir: str | os.PathLike[str], steps: int) -> tuple[float, dict[str, float]]:
    """A run's score (:func:`objective`) and the mean over its seeds that stayed finite of their
    transient and final MAE (%; the two add up to the score when no seed diverged or was capped)
    and the diverged seeds, from its log (``steps``: the run's closed-loop steps; several
    outputs: :func:`run_errors`)."""
    errors = run_errors(run_dir, steps)
    finite = ~errors["diverged"].to_numpy()
    return objective(errors), {
        "transient_mae_pct": float(np.mean(errors["transient"][finite]))
        if finite.any()
        else math.nan,
        "final_mae_pct": float(np.mean(errors["final"][finite])) if finite.any() else math.nan,
        "diverged": int((~finite).sum()),
    }

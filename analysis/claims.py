"""The paper's claims, each as criteria worded from the paper's own adjectives, with intervals and
verdicts.

Every criterion is a statistic of one or more runs (a metric, or a ratio of two
runs' metrics), an operator and a threshold.  The thresholds encode the paper's
words and were fixed, in :data:`PHRASES`, before the 1,000-seed rerun; none is
tuned to make a claim pass.

Certainty: each statistic is computed on the seed mean and on seed-bootstrap
replicates (seeds resampled with replacement, the same resampling for every run,
so ratios of two runs are paired).  A criterion **holds** when its whole 95 %
interval is on the claimed side of the threshold, **fails** when it is wholly on
the other side, and is **inconclusive** when the interval straddles the
threshold.  A claim holds when all its criteria hold, fails when any fails, and
is inconclusive otherwise.

The claims themselves are declared with the runs they are about, in the registry
(:mod:`analysis.scenarios`); this module is what they are made of and how they are judged.

Units: the step task is a unit step, so errors are fractions of the step height;
the tracking reference varies around 3.3 (between 0.26 and 6.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from .distributions import Estimate
from .loading import SeedStats
from .metrics import (
    INITIAL,
    band_width,
    feedback_share,
    final_window,
    overshoot,
    recovery_steps,
    settling_step,
    signal_mean,
    window_mae,
)

__all__ = [
    "Claim",
    "Criterion",
    "Verdict",
    "CriterionResult",
    "PHRASES",
    "SETTLE",
    "evaluate_claims",
    "metric_values",
    "required_metrics",
    "one",
    "ratio",
    "difference",
    "share_ratio",
    "similar",
    "switch_errors",
    "closer",
    "discussion_source",
    "FINAL",
    "MAE_INITIAL",
    "BAND_ALL",
    "BAND_INITIAL",
]

PHRASES: dict[str, tuple[str, float | tuple[float, float]]] = {
    # key: (the paper's words and how they are read, the threshold)
    "step_tracks": ("'successfully followed the step': final MAE below 5 % of the step", 0.05),
    "step_fails": ("'failed to track': final MAE above 10 % of the step", 0.10),
    "tracking_tracks": (
        "'closely followed' / 'succeeded': final MAE below 0.1 (3 % of the mean reference)",
        0.10,
    ),
    "tracking_fails": ("'failed': final MAE above 0.3 (10 % of the mean reference)", 0.30),
    "not_converged": (
        "'control errors not fully converging to 0': final MAE above 1 % of the step",
        0.01,
    ),
    "no_overshoot": (
        "'no overshooting': the seed-mean output never more than 2 % of the step above it",
        0.02,
    ),
    "significant_overshoot_step": (
        "'significant overshooting': the seed-mean output more than 10 % of the step "
        "above it in the first 1,000 steps",
        0.10,
    ),
    "significant_overshoot_tracking": (
        "'significant overshooting': the seed-mean output more than 0.3 (10 % of "
        "the mean reference) above the reference in the first 1,000 steps",
        0.30,
    ),
    "faster": ("'faster convergence': an earlier settling step (difference < 0)", 0.0),
    "broad": (
        "'broad' / 'greatly broader' / 'significantly broader': at least twice the band",
        2.0,
    ),
    "notably": ("'notably broader': at least 1.5 times the band", 1.5),
    "wider": (
        "'slightly wider' / 'performs better or worse' / 'fewer errors': a ratio beyond 1",
        1.0,
    ),
    "negligible_band": (
        "'negligible shadow regions compared to': at most a fifth of the other's band",
        0.2,
    ),
    "negligible_share": ("'a negligible portion': feedback share of |u_bar| below 5 %", 0.05),
    "important_share": (
        "'a relatively important role': feedback share of |u_bar| at least 10 %",
        0.10,
    ),
    "transient_ratio": (
        "'merely during the initial transient': the early share at least 5 times the final",
        5.0,
    ),
    "similar": ("'similar performance': MAE ratio within a factor 1.5 either way", (1 / 1.5, 1.5)),
    "significant_errors": (
        "'significant control errors following the change': MAE over the 500 steps after "
        "the switch at least twice the MAE over the 1,000 steps before",
        2.0,
    ),
    "sharp_increase": (
        "'a sharp increase' of the feedback element: mean |u_bar - u^f| over the 200 steps after "
        "the switch at least twice its mean over the 500 steps before",
        2.0,
    ),
    "steady_low": ("'returned to a steady low level': feedback share below 5 % at the end", 0.05),
    "about_2000": ("'around 2,000 steps': recovery within [1,000, 3,000] steps", (1000.0, 3000.0)),
    "about_4000": ("'roughly 4,000 steps': recovery within [2,000, 6,000] steps", (2000.0, 6000.0)),
    "closer": ("'closer to the optimal distribution': a distance ratio below 1", 1.0),
}
"""The paper's words and the threshold fixed for each, before the 1,000-seed rerun."""

SETTLE = {"step": 0.05, "tracking": 0.10}
"""Settling / recovery thresholds on the 100-step moving average of the seed-mean ``|e|``, per
task."""


# ---------------------------------------------------------------------------------------------
# metrics of one run, by key

Metric = tuple
"""A metric of one run: ``("mae", window)``, ``("band", signal, window)``, ``("settle", task)``,
``("recovery", task)``, ``("overshoot", window)``, ``("share", window)``, ``("mean", signal,
window)``; a window is ``(lo, hi)``, ``"final"`` (the last 20 %) or ``"all"``."""


def _window(stats: SeedStats, window) -> tuple[int, int] | None:
    if window == "final":
        return final_window(stats)
    return None if window == "all" else window


def _settle(stats: SeedStats, task: str) -> float:
    k = settling_step(stats, SETTLE[task])
    return math.inf if k is None else float(k)


def _recovery(stats: SeedStats, task: str) -> float:
    switch = int(stats.config["plant"]["switch_step"])
    k = recovery_steps(stats, switch, SETTLE[task])
    return math.inf if k is None else float(k)


_METRICS: dict[str, Callable[..., float]] = {
    "mae": lambda s, w: window_mae(s, _window(s, w)),
    "band": lambda s, signal, w: band_width(s, signal, _window(s, w)),
    "settle": _settle,
    "recovery": _recovery,
    "overshoot": lambda s, w: overshoot(s, _window(s, w)),
    "share": lambda s, w: feedback_share(s, _window(s, w)),
    "mean": lambda s, signal, w: signal_mean(s, signal, _window(s, w)),
}


def compute_metric(stats: SeedStats, metric: Metric) -> float:
    """The value of ``metric`` (see :data:`Metric`) for one run's statistics."""
    name, *args = metric
    return float(_METRICS[name](stats, *args))


# ---------------------------------------------------------------------------------------------
# criteria and claims


@dataclass(frozen=True)
class Criterion:
    """``combine(*terms) op threshold``: ``terms`` are ``(run id, metric)`` or ``(source, key)``
    values."""

    name: str
    terms: tuple[tuple[str, Metric], ...]
    op: str  # "<", ">" or "in"
    phrase: str  # a key of PHRASES
    combine: Callable[..., float] | None = None  # default: the single term

    @property
    def threshold(self):
        return PHRASES[self.phrase][1]

    def statistic(self, values: Mapping[tuple[str, Metric], Estimate]) -> Estimate:
        terms = [values[t] for t in self.terms]
        combine = self.combine or (lambda x: x)
        with np.errstate(divide="ignore", invalid="ignore"):
            value = float(combine(*[t.value for t in terms]))
            n = min((t.replicates.size for t in terms), default=0)
            reps = (
                np.asarray(combine(*[t.replicates[:n] for t in terms]), dtype=float)
                if n
                else np.empty(0)
            )
        return Estimate(value, reps)

    def judge(self, estimate: Estimate) -> str:
        lo, hi = estimate.interval()
        t = self.threshold
        if self.op == "<":
            return "holds" if hi < t else "fails" if lo >= t else "inconclusive"
        if self.op == ">":
            return "holds" if lo > t else "fails" if hi <= t else "inconclusive"
        a, b = t
        if lo >= a and hi <= b:
            return "holds"
        return "fails" if hi < a or lo > b else "inconclusive"

    def criterion_text(self) -> str:
        t = self.threshold
        bound = f"in [{_fmt(t[0])}, {_fmt(t[1])}]" if self.op == "in" else f"{self.op} {_fmt(t)}"
        return f"{self.name} {bound}"


@dataclass(frozen=True)
class CriterionResult:
    criterion: Criterion
    estimate: Estimate
    verdict: str

    def measured(self) -> str:
        lo, hi = self.estimate.interval()
        return f"{self.criterion.name} = {_fmt(self.estimate.value)} [{_fmt(lo)}, {_fmt(hi)}]"


@dataclass(frozen=True)
class Verdict:
    claim: "Claim"
    results: tuple[CriterionResult, ...]
    verdict: str  # holds, fails, inconclusive, not run

    @property
    def holds(self) -> bool | None:
        """True / False for a conclusive verdict, None for inconclusive or not run."""
        return {"holds": True, "fails": False}.get(self.verdict)

    @property
    def measured(self) -> str:
        return "; ".join(r.measured() for r in self.results) if self.results else "not run"

    @property
    def criterion(self) -> str:
        return " and ".join(r.criterion.criterion_text() for r in self.results)

    @property
    def phrases(self) -> list[str]:
        return list(dict.fromkeys(PHRASES[r.criterion.phrase][0] for r in self.results))


@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    text: str
    criteria: tuple[Criterion, ...]

    @property
    def runs(self) -> tuple[str, ...]:
        return tuple(
            dict.fromkeys(
                run for c in self.criteria for run, _ in c.terms if not run.startswith("@")
            )
        )

    def evaluate(self, values: Mapping[tuple[str, Metric], Estimate]) -> Verdict:
        if any(t not in values for c in self.criteria for t in c.terms):
            return Verdict(self, (), "not run")
        results = tuple(
            CriterionResult(c, est := c.statistic(values), c.judge(est)) for c in self.criteria
        )
        verdicts = {r.verdict for r in results}
        verdict = (
            "fails"
            if "fails" in verdicts
            else "inconclusive"
            if "inconclusive" in verdicts
            else "holds"
        )
        return Verdict(self, results, verdict)


def _fmt(x: float) -> str:
    if isinstance(x, float) and math.isinf(x):
        return "never" if x > 0 else "-inf"
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return f"{x:.4g}"


# -- building blocks ---------------------------------------------------------------------------


def one(run: str, metric: Metric, op: str, phrase: str, name: str) -> Criterion:
    return Criterion(name, ((run, metric),), op, phrase)


def ratio(
    a: str, b: str, metric: Metric, op: str, phrase: str, name: str, metric_b: Metric | None = None
):
    return Criterion(name, ((a, metric), (b, metric_b or metric)), op, phrase, lambda x, y: x / y)


def difference(a: str, b: str, metric: Metric, op: str, phrase: str, name: str):
    return Criterion(name, ((a, metric), (b, metric)), op, phrase, lambda x, y: x - y)


def share_ratio(run: str, early, late, name: str):
    return Criterion(
        name,
        ((run, ("share", early)), (run, ("share", late))),
        ">",
        "transient_ratio",
        lambda x, y: x / y,
    )


FINAL = ("mae", "final")
MAE_INITIAL = ("mae", INITIAL)
BAND_ALL = ("band", "e", "all")
BAND_INITIAL = ("band", "e", INITIAL)


def similar(random_run: str, fixed_run: str) -> tuple[Criterion, ...]:
    return (
        ratio(random_run, fixed_run, MAE_INITIAL, "in", "similar", "MAE k<1000 random/fixed"),
        ratio(random_run, fixed_run, FINAL, "in", "similar", "final MAE random/fixed"),
    )


def switch_errors(
    run: str, label: str, before: tuple[int, int], after: tuple[int, int]
) -> tuple[Criterion, ...]:
    """The MAE in the window ``after`` a plant switch over the MAE in the window ``before`` it."""
    return (
        ratio(
            run,
            run,
            ("mae", after),
            ">",
            "significant_errors",
            f"{label} MAE after/before the switch",
            ("mae", before),
        ),
    )


def discussion_source(task: str) -> str:
    """The name the Discussion's distances of ``task`` are filed under among the claims' values."""
    return f"@discussion-{task}"


def closer(task: str, early: str, other: str, label: str) -> tuple[Criterion, ...]:
    """Distances of the early training pairs to the optimal ones: ESN+FB's over ``other``'s,
    below 1."""
    source = discussion_source(task)
    return tuple(
        Criterion(
            f"{metric} ESN+FB/{label}",
            ((source, (metric, early)), (source, (metric, other))),
            "<",
            "closer",
            lambda x, y: x / y,
        )
        for metric in ("wasserstein", "energy")
    )


def required_metrics(claims: Iterable[Claim]) -> dict[str, set[Metric]]:
    """Per run id, the metrics the claims need (sources starting with ``@`` are not runs)."""
    out: dict[str, set[Metric]] = {}
    for claim in claims:
        for c in claim.criteria:
            for run, metric in c.terms:
                if not run.startswith("@"):
                    out.setdefault(run, set()).add(metric)
    return out


def metric_values(
    run: str, stats: SeedStats, metrics: Iterable[Metric], replicates: Sequence[SeedStats] = ()
) -> dict[tuple[str, Metric], Estimate]:
    """``metrics`` of one run on its seed statistics and on each bootstrap replicate."""
    return {
        (run, m): Estimate(
            compute_metric(stats, m), np.array([compute_metric(r, m) for r in replicates])
        )
        for m in metrics
    }


def evaluate_claims(
    values: Mapping[tuple[str, Metric], Estimate], claims: Iterable[Claim]
) -> list[Verdict]:
    """Evaluate every claim from the metric estimates (:func:`metric_values` of each run, and the
    Discussion's)."""
    return [claim.evaluate(values) for claim in claims]

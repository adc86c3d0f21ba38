"""The paper's claims, each as criteria worded from the paper's own adjectives, with intervals and verdicts.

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

Units: the step task is a unit step, so errors are fractions of the step height;
the tracking reference varies around 3.3 (between 0.26 and 6.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from analysis.scenarios import SWITCH_STEP

from .distributions import Estimate
from .loading import SeedStats
from .metrics import (band_width, feedback_share, final_window, overshoot, recovery_steps, settling_step,
                      signal_mean, window_mae)

__all__ = ["Claim", "Criterion", "Verdict", "CriterionResult", "CLAIMS", "PHRASES", "evaluate_claims",
           "metric_values", "required_metrics", "INITIAL", "TRANSIENT", "BEFORE_SWITCH"]

PHRASES: dict[str, tuple[str, float | tuple[float, float]]] = {
    # key: (the paper's words and how they are read, the threshold)
    "step_tracks": ("'successfully followed the step': final MAE below 5 % of the step", 0.05),
    "step_fails": ("'failed to track': final MAE above 10 % of the step", 0.10),
    "tracking_tracks": ("'closely followed' / 'succeeded': final MAE below 0.1 (3 % of the mean reference)", 0.10),
    "tracking_fails": ("'failed': final MAE above 0.3 (10 % of the mean reference)", 0.30),
    "not_converged": ("'control errors not fully converging to 0': final MAE above 1 % of the step", 0.01),
    "no_overshoot": ("'no overshooting': the seed-mean output never more than 2 % of the step above it", 0.02),
    "significant_overshoot_step": ("'significant overshooting': the seed-mean output more than 10 % of the step "
                                   "above it in the first 1,000 steps", 0.10),
    "significant_overshoot_tracking": ("'significant overshooting': the seed-mean output more than 0.3 (10 % of "
                                       "the mean reference) above the reference in the first 1,000 steps", 0.30),
    "faster": ("'faster convergence': an earlier settling step (difference < 0)", 0.0),
    "broad": ("'broad' / 'greatly broader' / 'significantly broader': at least twice the band", 2.0),
    "notably": ("'notably broader': at least 1.5 times the band", 1.5),
    "wider": ("'slightly wider' / 'performs better or worse' / 'fewer errors': a ratio beyond 1", 1.0),
    "negligible_band": ("'negligible shadow regions compared to': at most a fifth of the other's band", 0.2),
    "negligible_share": ("'a negligible portion': feedback share of |u_bar| below 5 %", 0.05),
    "important_share": ("'a relatively important role': feedback share of |u_bar| at least 10 %", 0.10),
    "transient_ratio": ("'merely during the initial transient': the early share at least 5 times the final", 5.0),
    "similar": ("'similar performance': MAE ratio within a factor 1.5 either way", (1 / 1.5, 1.5)),
    "significant_errors": ("'significant control errors following the change': MAE over the 500 steps after "
                           "the switch at least twice the MAE over the 1,000 steps before", 2.0),
    "sharp_increase": ("'a sharp increase' of the feedback element: mean |u_bar - u^f| over the 200 steps after "
                       "the switch at least twice its mean over the 500 steps before", 2.0),
    "steady_low": ("'returned to a steady low level': feedback share below 5 % at the end", 0.05),
    "about_2000": ("'around 2,000 steps': recovery within [1,000, 3,000] steps", (1000.0, 3000.0)),
    "about_4000": ("'roughly 4,000 steps': recovery within [2,000, 6,000] steps", (2000.0, 6000.0)),
    "closer": ("'closer to the optimal distribution': a distance ratio below 1", 1.0),
}
"""The paper's words and the threshold fixed for each, before the 1,000-seed rerun."""

SETTLE = {"step": 0.05, "tracking": 0.10}
"""Settling / recovery thresholds on the 100-step moving average of the seed-mean ``|e|``, per task."""

INITIAL = (0, 1000)
"""The initial phase of a run (the paper's "initial transient", "first ~1,000 steps")."""
TRANSIENT = (0, 500)
"""Window for "the feedback element matters in the initial transient"."""
BEFORE_SWITCH = (SWITCH_STEP - 1000, SWITCH_STEP)
"""Window for "before the system change" (after the first 1,000 steps of learning)."""
AFTER_SWITCH = (SWITCH_STEP, SWITCH_STEP + 500)
"""Window for "significant control errors following the sudden change"."""
JUST_BEFORE = (SWITCH_STEP - 500, SWITCH_STEP)
"""Window for the feedback element's level before the change."""
JUST_AFTER = (SWITCH_STEP, SWITCH_STEP + 200)
"""Window for the feedback element's "sharp increase" after the change."""
ADAPTED = (SWITCH_STEP + 1000, SWITCH_STEP + 3000)
"""Window for the feedforward element's level once adapted to the new plant."""

# ---------------------------------------------------------------------------------------------
# metrics of one run, by key

Metric = tuple
"""A metric of one run: ``("mae", window)``, ``("band", signal, window)``, ``("settle", task)``,
``("recovery", task)``, ``("overshoot", window)``, ``("share", window)``, ``("mean", signal, window)``;
a window is ``(lo, hi)``, ``"final"`` (the last 20 %) or ``"all"``."""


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
    """``combine(*terms) op threshold``: ``terms`` are ``(run id, metric)`` or ``(source, key)`` values."""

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
            reps = np.asarray(combine(*[t.replicates[:n] for t in terms]), dtype=float) if n else np.empty(0)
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
        return tuple(dict.fromkeys(run for c in self.criteria for run, _ in c.terms if not run.startswith("@")))

    def evaluate(self, values: Mapping[tuple[str, Metric], Estimate]) -> Verdict:
        if any(t not in values for c in self.criteria for t in c.terms):
            return Verdict(self, (), "not run")
        results = tuple(CriterionResult(c, est := c.statistic(values), c.judge(est)) for c in self.criteria)
        verdicts = {r.verdict for r in results}
        verdict = "fails" if "fails" in verdicts else "inconclusive" if "inconclusive" in verdicts else "holds"
        return Verdict(self, results, verdict)


def _fmt(x: float) -> str:
    if isinstance(x, float) and math.isinf(x):
        return "never" if x > 0 else "-inf"
    if isinstance(x, float) and math.isnan(x):
        return "nan"
    return f"{x:.4g}"


# -- building blocks ---------------------------------------------------------------------------

def _one(run: str, metric: Metric, op: str, phrase: str, name: str) -> Criterion:
    return Criterion(name, ((run, metric),), op, phrase)


def _ratio(a: str, b: str, metric: Metric, op: str, phrase: str, name: str, metric_b: Metric | None = None):
    return Criterion(name, ((a, metric), (b, metric_b or metric)), op, phrase, lambda x, y: x / y)


def _difference(a: str, b: str, metric: Metric, op: str, phrase: str, name: str):
    return Criterion(name, ((a, metric), (b, metric)), op, phrase, lambda x, y: x - y)


def _share_ratio(run: str, early, late, name: str):
    return Criterion(name, ((run, ("share", early)), (run, ("share", late))), ">", "transient_ratio",
                     lambda x, y: x / y)


FINAL = ("mae", "final")
MAE_INITIAL = ("mae", INITIAL)
BAND_ALL = ("band", "e", "all")
BAND_INITIAL = ("band", "e", INITIAL)


def _similar(random_run: str, fixed_run: str) -> tuple[Criterion, ...]:
    return (_ratio(random_run, fixed_run, MAE_INITIAL, "in", "similar", "MAE k<1000 random/fixed"),
            _ratio(random_run, fixed_run, FINAL, "in", "similar", "final MAE random/fixed"))


def _switch_errors(run: str, label: str) -> tuple[Criterion, ...]:
    return (_ratio(run, run, ("mae", AFTER_SWITCH), ">", "significant_errors",
                   f"{label} MAE after/before the switch", ("mae", BEFORE_SWITCH)),)


def _closer(task: str, early: str, other: str, label: str) -> tuple[Criterion, ...]:
    """Distances of the early training pairs to the optimal ones: ESN+FB's over ``other``'s, below 1."""
    source = f"@discussion-{task}"
    return tuple(Criterion(f"{metric} ESN+FB/{label}", ((source, (metric, early)), (source, (metric, other))),
                           "<", "closer", lambda x, y: x / y) for metric in ("wasserstein", "energy"))


CLAIMS: tuple[Claim, ...] = (
    Claim("1a", "3.2 step", "ESN+FB tracks the step",
          (_one("step-esnfb", FINAL, "<", "step_tracks", "final MAE"),)),
    Claim("1b", "3.2 step", "FB tracks the step", (_one("step-fb", FINAL, "<", "step_tracks", "final MAE"),)),
    Claim("1c", "3.2 step", "FB converges faster than ESN+FB",
          (_difference("step-fb", "step-esnfb", ("settle", "step"), "<", "faster", "settling step FB - ESN+FB"),)),
    Claim("1d", "3.2 step", "FB does not overshoot",
          (_one("step-fb", ("overshoot", "all"), "<", "no_overshoot", "overshoot"),)),
    Claim("1e", "3.2 step", "ESN alone fails to track the step",
          (_one("step-esn", FINAL, ">", "step_fails", "final MAE"),)),
    Claim("1f", "3.2 step", "TESN's control error does not fully converge to 0",
          (_one("step-tesn", FINAL, ">", "not_converged", "final MAE"),)),
    Claim("1g", "3.2 step", "TESN has broad uncertainty regions (compared with ESN+FB)",
          (_ratio("step-tesn", "step-esnfb", BAND_ALL, ">", "broad", "band TESN/ESN+FB"),)),
    Claim("1h", "5 conclusion", "The untrained ESN+FB overshoots significantly in the initial phase (step)",
          (_one("step-esnfb", ("overshoot", INITIAL), ">", "significant_overshoot_step", "overshoot k<1000"),)),
    Claim("2a", "3.2 tracking", "ESN+FB follows the complex signal closely",
          (_one("tracking-esnfb", FINAL, "<", "tracking_tracks", "final MAE"),)),
    Claim("2b", "3.2 tracking", "FB alone fails", (_one("tracking-fb", FINAL, ">", "tracking_fails", "final MAE"),)),
    Claim("2c", "3.2 tracking", "ESN alone fails",
          (_one("tracking-esn", FINAL, ">", "tracking_fails", "final MAE"),)),
    Claim("2d", "3.2 tracking", "TESN succeeds",
          (_one("tracking-tesn", FINAL, "<", "tracking_tracks", "final MAE"),)),
    Claim("2e", "3.2 tracking", "TESN has a poorer transient than ESN+FB, with notably broader regions at the start",
          (_ratio("tracking-tesn", "tracking-esnfb", MAE_INITIAL, ">", "wider", "MAE k<1000 TESN/ESN+FB"),
           _ratio("tracking-tesn", "tracking-esnfb", BAND_INITIAL, ">", "notably", "band k<1000 TESN/ESN+FB"))),
    Claim("2f", "5 conclusion", "The untrained ESN+FB overshoots significantly in the initial phase (tracking)",
          (_one("tracking-esnfb", ("overshoot", INITIAL), ">", "significant_overshoot_tracking",
                "overshoot above y^d, k<1000"),)),
    Claim("3a", "3.2 decomposition", "Step task: the feedback element matters in the transient, then is negligible",
          (_one("step-esnfb", ("share", TRANSIENT), ">", "important_share", "feedback share k<500"),
           _one("step-esnfb", ("share", "final"), "<", "negligible_share", "final feedback share"),
           _share_ratio("step-esnfb", TRANSIENT, "final", "share k<500 / final share"))),
    Claim("3b", "3.2 decomposition",
          "Tracking task: the feedback element matters in the transient, then is negligible",
          (_one("tracking-esnfb", ("share", TRANSIENT), ">", "important_share", "feedback share k<500"),
           _one("tracking-esnfb", ("share", "final"), "<", "negligible_share", "final feedback share"),
           _share_ratio("tracking-esnfb", TRANSIENT, "final", "share k<500 / final share"))),
    Claim("4a", "3.2 disturbance", "After the switch ESN+FB recovers faster than TESN",
          (_difference("disturbance-esnfb", "disturbance-tesn", ("recovery", "tracking"), "<", "faster",
                       "recovery steps ESN+FB - TESN"),)),
    Claim("4b", "3.2 disturbance", "ESN+FB recovers in around 2,000 steps",
          (_one("disturbance-esnfb", ("recovery", "tracking"), "in", "about_2000", "recovery steps"),)),
    Claim("4c", "3.2 disturbance", "TESN needs roughly 4,000 steps to recover",
          (_one("disturbance-tesn", ("recovery", "tracking"), "in", "about_4000", "recovery steps"),)),
    Claim("4d", "3.2 disturbance", "Before the switch ESN+FB has fewer errors and negligible regions compared to TESN",
          (_ratio("disturbance-tesn", "disturbance-esnfb", ("mae", BEFORE_SWITCH), ">", "wider",
                  "MAE 1000<=k<2000 TESN/ESN+FB"),
           _ratio("disturbance-esnfb", "disturbance-tesn", ("band", "e", BEFORE_SWITCH), "<", "negligible_band",
                  "band 1000<=k<2000 ESN+FB/TESN"))),
    Claim("4e", "3.2 disturbance", "Both methods have significant control errors following the sudden change",
          _switch_errors("disturbance-esnfb", "ESN+FB") + _switch_errors("disturbance-tesn", "TESN")),
    Claim("4f", "3.2 disturbance", "After the switch ESN+FB's feedback element increases sharply, and u^f with it",
          (_ratio("disturbance-esnfb", "disturbance-esnfb", ("mean", "abs_fb", JUST_AFTER), ">", "sharp_increase",
                  "|u_bar - u^f| 200 after / 500 before", ("mean", "abs_fb", JUST_BEFORE)),
           _ratio("disturbance-esnfb", "disturbance-esnfb", ("mean", "u_f", ADAPTED), ">", "wider",
                  "u^f 3000<=k<5000 / 1500<=k<2000", ("mean", "u_f", JUST_BEFORE)))),
    Claim("4g", "3.2 disturbance", "Then ESN+FB's feedback element returns to a steady low level",
          (_one("disturbance-esnfb", ("share", "final"), "<", "steady_low", "final feedback share"),)),
    Claim("5a", "3.2 random RLS", "ESN+FB keeps a performance similar to the fixed setting (transient and final)",
          _similar("random-rls-esnfb", "tracking-esnfb")),
    Claim("5b", "3.2 random RLS", "ESN becomes unstable: greatly broader regions than with the fixed setting",
          (_ratio("random-rls-esn", "tracking-esn", BAND_ALL, ">", "broad", "band random/fixed"),)),
    Claim("5c", "3.2 random RLS", "TESN becomes unstable: greatly broader regions than with the fixed setting",
          (_ratio("random-rls-tesn", "tracking-tesn", BAND_ALL, ">", "broad", "band random/fixed"),)),
    Claim("6a", "3.2 random P-D", "ESN+FB keeps a performance similar to the fixed gains (transient and final)",
          _similar("random-pd-esnfb", "tracking-esnfb")),
    Claim("6b", "3.2 random P-D", "u^f has slightly wider regions, mainly in the first ~1,000 steps",
          (_ratio("random-pd-esnfb", "tracking-esnfb", ("band", "u_f", INITIAL), ">", "wider",
                  "u^f band k<1000 random/fixed"),
           Criterion("u^f band ratio k<1000 / final", (("random-pd-esnfb", ("band", "u_f", INITIAL)),
                                                       ("tracking-esnfb", ("band", "u_f", INITIAL)),
                                                       ("random-pd-esnfb", ("band", "u_f", "final")),
                                                       ("tracking-esnfb", ("band", "u_f", "final"))),
                     ">", "wider", lambda a, b, c, d: (a / b) / (c / d)))),
    Claim("7a", "4 step", "TESN with the closer prior N(0.15, 0.05) performs better than with N(1, 0.3)",
          (_ratio("step-tesn", "step-tesn-prior-0.15", ("mae", "all"), ">", "wider", "MAE N(1,0.3)/N(0.15,0.05)"),)),
    Claim("7b", "4 step", "TESN with the further prior N(2.4, 0.8) performs worse than with N(1, 0.3)",
          (_ratio("step-tesn-prior-2.4", "step-tesn", ("mae", "all"), ">", "wider", "MAE N(2.4,0.8)/N(1,0.3)"),)),
    Claim("7c", "4 tracking", "TESN with N(0.24, 0.08) converges faster with smaller regions than with N(1, 0.3)",
          (_ratio("tracking-tesn", "tracking-tesn-prior-0.24", ("mae", "all"), ">", "wider",
                  "MAE N(1,0.3)/N(0.24,0.08)"),
           _ratio("tracking-tesn", "tracking-tesn-prior-0.24", BAND_ALL, ">", "wider",
                  "band N(1,0.3)/N(0.24,0.08)"))),
    Claim("7d", "4 tracking", "TESN with N(1.5, 0.5) has significantly broader regions than with N(1, 0.3)",
          (_ratio("tracking-tesn-prior-1.5", "tracking-tesn", BAND_ALL, ">", "broad", "band N(1.5,0.5)/N(1,0.3)"),)),
    Claim("7e", "4 robustness", "With N(0.24, 0.08) TESN is more robust to random RLS than with N(1, 0.3)",
          (_ratio("random-rls-tesn", "random-rls-tesn-prior-0.24", BAND_ALL, ">", "wider",
                  "band under random RLS N(1,0.3)/N(0.24,0.08)"),)),
    Claim("7f", "4 robustness", "With N(0.24, 0.08) TESN follows closely before the switch",
          (_one("disturbance-tesn-prior-0.24", ("mae", BEFORE_SWITCH), "<", "tracking_tracks", "MAE 1000<=k<2000"),)),
    Claim("7g", "4 robustness", "With N(0.24, 0.08) TESN still recovers more slowly than ESN+FB",
          (_difference("disturbance-esnfb", "disturbance-tesn-prior-0.24", ("recovery", "tracking"), "<", "faster",
                       "recovery steps ESN+FB - TESN N(0.24)"),)),
    Claim("8a", "4 mechanism", "Step task: the feedback makes ESN+FB's early training pairs closer to the optimal "
          "distribution than ESN's and than each TESN prior's",
          _closer("step", "esnfb-early", "esn-early", "ESN")
          + _closer("step", "esnfb-early", "prior N(1, 0.3)", "TESN N(1,0.3)")
          + _closer("step", "esnfb-early", "prior N(0.15, 0.05)", "TESN N(0.15,0.05)")
          + _closer("step", "esnfb-early", "prior N(2.4, 0.8)", "TESN N(2.4,0.8)")),
    Claim("8b", "4 mechanism", "Tracking task: the feedback makes ESN+FB's early training pairs closer to the optimal "
          "distribution than ESN's and than each TESN prior's",
          _closer("tracking", "esnfb-early", "esn-early", "ESN")
          + _closer("tracking", "esnfb-early", "prior N(1, 0.3)", "TESN N(1,0.3)")
          + _closer("tracking", "esnfb-early", "prior N(0.24, 0.08)", "TESN N(0.24,0.08)")
          + _closer("tracking", "esnfb-early", "prior N(1.5, 0.5)", "TESN N(1.5,0.5)")),
)
"""Every claim checked by the reproduction, in the order of the paper."""


def required_metrics(claims: Iterable[Claim] = CLAIMS) -> dict[str, set[Metric]]:
    """Per run id, the metrics the claims need (sources starting with ``@`` are not runs)."""
    out: dict[str, set[Metric]] = {}
    for claim in claims:
        for c in claim.criteria:
            for run, metric in c.terms:
                if not run.startswith("@"):
                    out.setdefault(run, set()).add(metric)
    return out


def metric_values(run: str, stats: SeedStats, replicates: Sequence[SeedStats] = (),
                  metrics: Iterable[Metric] | None = None) -> dict[tuple[str, Metric], Estimate]:
    """The metrics of one run on its seed statistics and on each bootstrap replicate."""
    metrics = required_metrics().get(run, set()) if metrics is None else metrics
    return {(run, m): Estimate(compute_metric(stats, m), np.array([compute_metric(r, m) for r in replicates]))
            for m in metrics}


def evaluate_claims(values: Mapping[tuple[str, Metric], Estimate], claims: Iterable[Claim] = CLAIMS) -> list[Verdict]:
    """Evaluate every claim from the metric estimates (:func:`metric_values` of each run, and the Discussion's)."""
    return [claim.evaluate(values) for claim in claims]

"""The paper's claims, each with its metric, a threshold fixed in advance, and a verdict.

The thresholds below were fixed before any result was looked at and are not
tuned to make a claim pass; where a claim does not reproduce, the report says
so with the numbers.  Every threshold is in the units of the task:

* the step task is a unit step, so errors are fractions of the step height;
* the tracking reference varies around 3.3 (between 0.26 and 6.4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping

from .loading import SeedStats
from .metrics import band_width, feedback_share, final_window, overshoot, recovery_steps, settling_step, window_mae

__all__ = ["Claim", "Verdict", "CLAIMS", "evaluate_claims", "THRESHOLDS"]

THRESHOLDS = {
    "step_tracks": 0.05,  # final-window MAE below 5 % of the step: the method tracks the step
    "step_fails": 0.10,  # final-window MAE above 10 % of the step: the method fails
    "tracking_tracks": 0.10,  # final-window MAE below 0.1 (3 % of the mean reference)
    "tracking_fails": 0.30,  # final-window MAE above 0.3 (10 % of the mean reference)
    "settle_step": 0.05,  # settling / recovery threshold on the smoothed seed-mean |e|, step task
    "settle_tracking": 0.10,  # the same, tracking task
    "no_overshoot": 0.02,  # seed-mean output never more than 2 % above the step
    "broad": 2.0,  # "broad" / "much broader" band: at least twice the width
    "similar": 1.5,  # "similar performance": final MAE within a factor of 1.5
    "negligible": 0.05,  # feedback share below 5 % of |u_bar|
    "transient_ratio": 5.0,  # feedback share at least 5x larger in the initial transient
    "about_2000": (1000, 3000),  # "about 2,000 steps"
    "about_4000": (2000, 6000),  # "about 4,000 steps"
}
INITIAL = (0, 1000)
"""The initial phase of a run (the paper's "initial transient", "first ~1,000 steps")."""
TRANSIENT = (0, 500)
"""Window for "the feedback element matters in the initial transient"."""
BEFORE_SWITCH = (1000, 2000)
"""Window for "before the system change" (after the first 1,000 steps of learning)."""


@dataclass(frozen=True)
class Verdict:
    claim: "Claim"
    measured: str
    criterion: str
    holds: bool | None  # None: a run it needs was not part of this reproduction


@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    text: str
    runs: tuple[str, ...]
    check: Callable[[Mapping[str, SeedStats]], tuple[str, str, bool]]

    def evaluate(self, stats: Mapping[str, SeedStats]) -> Verdict:
        if any(r not in stats for r in self.runs):
            return Verdict(self, "not run", "", None)
        measured, criterion, holds = self.check(stats)
        return Verdict(self, measured, criterion, bool(holds))


def _final(s: SeedStats) -> float:
    return window_mae(s, final_window(s))


def _fmt(x: float | None) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "never" if x is None else "nan"
    return f"{x:.4g}"


def _below(run: str, threshold: str, metric=_final, name="final MAE"):
    t = THRESHOLDS[threshold]
    return lambda st: (f"{name} = {_fmt(metric(st[run]))}", f"< {t}", metric(st[run]) < t)


def _above(run: str, threshold: str, metric=_final, name="final MAE"):
    t = THRESHOLDS[threshold]
    return lambda st: (f"{name} = {_fmt(metric(st[run]))}", f"> {t}", metric(st[run]) > t)


def _settling_step(s: SeedStats) -> float:
    k = settling_step(s, THRESHOLDS["settle_step"])
    return math.inf if k is None else float(k)


def _recovery(s: SeedStats) -> float:
    switch = int(s.config["plant"]["switch_step"])
    k = recovery_steps(s, switch, THRESHOLDS["settle_tracking"])
    return math.inf if k is None else float(k)


def _ratio_at_least(num: str, den: str, factor: str, metric: Callable[[SeedStats], float], name: str):
    t = THRESHOLDS[factor]

    def check(st):
        a, b = metric(st[num]), metric(st[den])
        return f"{name}: {_fmt(a)} vs {_fmt(b)} (x{_fmt(a / b if b else math.inf)})", f">= x{t}", a >= t * b
    return check


def _less(a_run: str, b_run: str, metric: Callable[[SeedStats], float], name: str):
    def check(st):
        a, b = metric(st[a_run]), metric(st[b_run])
        return f"{name}: {_fmt(a)} vs {_fmt(b)}", "first < second", a < b
    return check


def _all_of(*checks):
    def check(st):
        parts = [c(st) for c in checks]
        return "; ".join(p[0] for p in parts), " and ".join(p[1] for p in parts), all(p[2] for p in parts)
    return check


def _similar(random_run: str, fixed_run: str):
    t = THRESHOLDS["similar"]

    def check(st):
        a, b = _final(st[random_run]), _final(st[fixed_run])
        return f"final MAE random {_fmt(a)} vs fixed {_fmt(b)}", f"random <= x{t} fixed", a <= t * b
    return check


def _feedback_transient(run: str):
    neg, ratio = THRESHOLDS["negligible"], THRESHOLDS["transient_ratio"]

    def check(st):
        s = st[run]
        early, late = feedback_share(s, TRANSIENT), feedback_share(s, final_window(s))
        return (f"feedback share k<500: {_fmt(early)}, final: {_fmt(late)}",
                f"final < {neg} and early >= x{ratio} final", late < neg and early >= ratio * late)
    return check


def _recovery_about(run: str, key: str):
    lo, hi = THRESHOLDS[key]

    def check(st):
        r = _recovery(st[run])
        return f"recovery = {_fmt(r)} steps", f"in [{lo}, {hi}]", lo <= r <= hi
    return check


def _pd_band_initial(random_run: str, fixed_run: str):
    def check(st):
        r, f = st[random_run], st[fixed_run]
        early = band_width(r, "u_f", INITIAL) / band_width(f, "u_f", INITIAL)
        late = band_width(r, "u_f", final_window(r)) / band_width(f, "u_f", final_window(f))
        return (f"u_f band ratio random/fixed k<1000: {_fmt(early)}, final: {_fmt(late)}",
                "early > 1 and early > final", early > 1 and early > late)
    return check


def _mae_all(s: SeedStats) -> float:
    return window_mae(s)


def _band_all(s: SeedStats) -> float:
    return band_width(s, "e")


def _mae_initial(s: SeedStats) -> float:
    return window_mae(s, INITIAL)


def _band_initial(s: SeedStats) -> float:
    return band_width(s, "e", INITIAL)


def _mae_before(s: SeedStats) -> float:
    return window_mae(s, BEFORE_SWITCH)


def _band_before(s: SeedStats) -> float:
    return band_width(s, "e", BEFORE_SWITCH)


def _overshoot(s: SeedStats) -> float:
    return overshoot(s, 1.0)


CLAIMS: tuple[Claim, ...] = (
    Claim("1a", "3.2 step", "ESN+FB tracks the step", ("step-esnfb",), _below("step-esnfb", "step_tracks")),
    Claim("1b", "3.2 step", "FB tracks the step", ("step-fb",), _below("step-fb", "step_tracks")),
    Claim("1c", "3.2 step", "FB converges faster than ESN+FB", ("step-fb", "step-esnfb"),
          _less("step-fb", "step-esnfb", _settling_step, "settling step FB vs ESN+FB")),
    Claim("1d", "3.2 step", "FB does not overshoot", ("step-fb",),
          _below("step-fb", "no_overshoot", _overshoot, "overshoot")),
    Claim("1e", "3.2 step", "ESN alone fails to track the step", ("step-esn",), _above("step-esn", "step_fails")),
    Claim("1f", "3.2 step", "TESN's error does not fully converge (final MAE at least twice ESN+FB's)",
          ("step-tesn", "step-esnfb"), _ratio_at_least("step-tesn", "step-esnfb", "broad", _final, "final MAE")),
    Claim("1g", "3.2 step", "TESN has a broad uncertainty band (at least twice ESN+FB's)",
          ("step-tesn", "step-esnfb"), _ratio_at_least("step-tesn", "step-esnfb", "broad", _band_all, "band of e")),
    Claim("2a", "3.2 tracking", "ESN+FB follows the complex signal closely", ("tracking-esnfb",),
          _below("tracking-esnfb", "tracking_tracks")),
    Claim("2b", "3.2 tracking", "FB alone fails", ("tracking-fb",), _above("tracking-fb", "tracking_fails")),
    Claim("2c", "3.2 tracking", "ESN alone fails", ("tracking-esn",), _above("tracking-esn", "tracking_fails")),
    Claim("2d", "3.2 tracking", "TESN succeeds", ("tracking-tesn",), _below("tracking-tesn", "tracking_tracks")),
    Claim("2e", "3.2 tracking", "TESN has a worse initial transient than ESN+FB (error and band, k < 1000)",
          ("tracking-tesn", "tracking-esnfb"),
          _all_of(_less("tracking-esnfb", "tracking-tesn", _mae_initial, "MAE k<1000 ESN+FB vs TESN"),
                  _less("tracking-esnfb", "tracking-tesn", _band_initial, "band k<1000 ESN+FB vs TESN"))),
    Claim("3a", "3.2 decomposition", "Step task: the feedback element matters only in the initial transient",
          ("step-esnfb",), _feedback_transient("step-esnfb")),
    Claim("3b", "3.2 decomposition", "Tracking task: the feedback element matters only in the initial transient",
          ("tracking-esnfb",), _feedback_transient("tracking-esnfb")),
    Claim("4a", "3.2 disturbance", "After the switch ESN+FB recovers faster than TESN",
          ("disturbance-esnfb", "disturbance-tesn"),
          _less("disturbance-esnfb", "disturbance-tesn", _recovery, "recovery steps ESN+FB vs TESN")),
    Claim("4b", "3.2 disturbance", "ESN+FB recovers in about 2,000 steps", ("disturbance-esnfb",),
          _recovery_about("disturbance-esnfb", "about_2000")),
    Claim("4c", "3.2 disturbance", "TESN recovers in about 4,000 steps", ("disturbance-tesn",),
          _recovery_about("disturbance-tesn", "about_4000")),
    Claim("4d", "3.2 disturbance", "Before the switch ESN+FB has a smaller error and band than TESN",
          ("disturbance-esnfb", "disturbance-tesn"),
          _all_of(_less("disturbance-esnfb", "disturbance-tesn", _mae_before, "MAE 1000<=k<2000"),
                  _less("disturbance-esnfb", "disturbance-tesn", _band_before, "band 1000<=k<2000"))),
    Claim("5a", "3.2 random RLS", "ESN+FB keeps a performance similar to the fixed setting",
          ("random-rls-esnfb", "tracking-esnfb"), _similar("random-rls-esnfb", "tracking-esnfb")),
    Claim("5b", "3.2 random RLS", "ESN becomes unstable (band at least twice the fixed setting's)",
          ("random-rls-esn", "tracking-esn"), _ratio_at_least("random-rls-esn", "tracking-esn", "broad", _band_all, "band of e")),
    Claim("5c", "3.2 random RLS", "TESN becomes unstable (band at least twice the fixed setting's)",
          ("random-rls-tesn", "tracking-tesn"),
          _ratio_at_least("random-rls-tesn", "tracking-tesn", "broad", _band_all, "band of e")),
    Claim("6a", "3.2 random P-D", "ESN+FB keeps a performance similar to the fixed gains",
          ("random-pd-esnfb", "tracking-esnfb"), _similar("random-pd-esnfb", "tracking-esnfb")),
    Claim("6b", "3.2 random P-D", "u^f has a wider band, mainly in the first ~1,000 steps",
          ("random-pd-esnfb", "tracking-esnfb"), _pd_band_initial("random-pd-esnfb", "tracking-esnfb")),
    Claim("7a", "4 step", "TESN with the closer prior N(0.15, 0.05) performs better than with N(1, 0.3)",
          ("step-tesn-prior-0.15", "step-tesn"), _less("step-tesn-prior-0.15", "step-tesn", _mae_all, "MAE")),
    Claim("7b", "4 step", "TESN with the further prior N(2.4, 0.8) performs worse than with N(1, 0.3)",
          ("step-tesn-prior-2.4", "step-tesn"), _less("step-tesn", "step-tesn-prior-2.4", _mae_all, "MAE N(1,0.3) vs N(2.4,0.8)")),
    Claim("7c", "4 tracking", "TESN with N(0.24, 0.08) converges faster with a smaller band than with N(1, 0.3)",
          ("tracking-tesn-prior-0.24", "tracking-tesn"),
          _all_of(_less("tracking-tesn-prior-0.24", "tracking-tesn", _mae_all, "MAE"),
                  _less("tracking-tesn-prior-0.24", "tracking-tesn", _band_all, "band"))),
    Claim("7d", "4 tracking", "TESN with N(1.5, 0.5) has a broader band than with N(1, 0.3)",
          ("tracking-tesn-prior-1.5", "tracking-tesn"),
          _less("tracking-tesn", "tracking-tesn-prior-1.5", _band_all, "band N(1,0.3) vs N(1.5,0.5)")),
    Claim("7e", "4 robustness", "With N(0.24, 0.08) TESN is more robust to random RLS than with N(1, 0.3)",
          ("random-rls-tesn-prior-0.24", "random-rls-tesn"),
          _less("random-rls-tesn-prior-0.24", "random-rls-tesn", _band_all, "band under random RLS")),
    Claim("7f", "4 robustness", "With N(0.24, 0.08) TESN follows closely before the switch",
          ("disturbance-tesn-prior-0.24",),
          _below("disturbance-tesn-prior-0.24", "tracking_tracks", _mae_before, "MAE 1000<=k<2000")),
    Claim("7g", "4 robustness", "With N(0.24, 0.08) TESN still recovers more slowly than ESN+FB",
          ("disturbance-tesn-prior-0.24", "disturbance-esnfb"),
          _less("disturbance-esnfb", "disturbance-tesn-prior-0.24", _recovery,
                "recovery steps ESN+FB vs TESN N(0.24)")),
)
"""Every claim checked by the reproduction, in the order of the paper."""


def evaluate_claims(stats: Mapping[str, SeedStats]) -> list[Verdict]:
    """Evaluate every claim against per-run statistics keyed by run id."""
    return [claim.evaluate(stats) for claim in CLAIMS]

"""The paper's experiments (sections 3 and 4) as named runs and scenarios.

A *run* is one method / plant / reference / controller setting, identified by
a run id (for example ``tracking-tesn``); a *scenario* is one of the paper's
figures and names the runs it needs.  Scenarios share runs (the decomposition
figure reuses the ESN+FB step and tracking runs), so ``esn-fmu reproduce``
simulates each run once.

Run lengths (our choice; the paper does not give them):

* step task: 3,000 steps (every method has settled or visibly failed by then);
* tracking task and the robustness tests: 5,000 steps;
* disturbance test: 10,000 steps, the plant switching at step 2,000, leaving
  8,000 steps to see TESN's slower recovery (the paper reports roughly 4,000; the
  claim's interval [2,000, 6,000] can so fail on both sides).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from esn_fmu.config import ControllerConfig, Method, PriorConfig, RunConfig
from esn_fmu.errors import ConfigError
from esn_fmu.plants import builtin_plant_spec
from esn_fmu.references import TRACKING, Step

from .claims import (
    BAND_ALL,
    BAND_INITIAL,
    FINAL,
    MAE_INITIAL,
    Claim,
    Criterion,
    closer,
    difference,
    one,
    ratio,
    share_ratio,
    similar,
    switch_errors,
)
from .metrics import INITIAL, TRANSIENT

__all__ = [
    "Scenario",
    "SCENARIOS",
    "RUNS",
    "scenario_names",
    "runs_for",
    "DEFAULT_SEEDS",
    "SWITCH_STEP",
    "DiscussionTask",
    "DISCUSSION",
    "TASK_RUNS",
    "CLAIMS",
    "prior_label",
]

DEFAULT_SEEDS = 1000
"""The paper repeats every simulation with 1,000 seeds."""

STEP_STEPS = 3000
TRACKING_STEPS = 5000
DISTURBANCE_STEPS = 10_000
SWITCH_STEP = 2000

RANDOM_RLS = ControllerConfig(alpha="10**U(-1,1)", forgetting_factor="1-10**U(-4,-2)")
"""Eqs. (random alpha) and (random lambda)."""
RANDOM_PD = ControllerConfig(k_p="U(0,0.01)", k_d="U(0,1e-4)")
"""Section 3.2's random P-D gains."""


def _prior(mean: float, std: float, base: ControllerConfig | None = None) -> ControllerConfig:
    return replace(base or ControllerConfig(), prior=PriorConfig(mean=mean, std=std))


def _step(method: Method, controller: ControllerConfig | None = None) -> RunConfig:
    return RunConfig(
        method=method,
        reference=Step(level=1.0),
        steps=STEP_STEPS,
        controller=controller or ControllerConfig(),
    )


def _tracking(method: Method, controller: ControllerConfig | None = None) -> RunConfig:
    return RunConfig(
        method=method,
        reference=TRACKING,
        steps=TRACKING_STEPS,
        controller=controller or ControllerConfig(),
    )


def _disturbance(method: Method, controller: ControllerConfig | None = None) -> RunConfig:
    return RunConfig(
        method=method,
        reference=TRACKING,
        steps=DISTURBANCE_STEPS,
        plant=builtin_plant_spec("switching", switch_step=SWITCH_STEP),
        controller=controller or ControllerConfig(),
    )


RUNS: dict[str, RunConfig] = {
    "step-esnfb": _step(Method.ESN_FB),
    "step-esn": _step(Method.ESN),
    "step-tesn": _step(Method.TESN),
    "step-fb": _step(Method.FB),
    "tracking-esnfb": _tracking(Method.ESN_FB),
    "tracking-esn": _tracking(Method.ESN),
    "tracking-tesn": _tracking(Method.TESN),
    "tracking-fb": _tracking(Method.FB),
    "disturbance-esnfb": _disturbance(Method.ESN_FB),
    "disturbance-tesn": _disturbance(Method.TESN),
    "random-rls-esnfb": _tracking(Method.ESN_FB, RANDOM_RLS),
    "random-rls-esn": _tracking(Method.ESN, RANDOM_RLS),
    "random-rls-tesn": _tracking(Method.TESN, RANDOM_RLS),
    "random-pd-esnfb": _tracking(Method.ESN_FB, RANDOM_PD),
    "step-tesn-prior-0.15": _step(Method.TESN, _prior(0.15, 0.05)),
    "step-tesn-prior-2.4": _step(Method.TESN, _prior(2.4, 0.8)),
    "tracking-tesn-prior-0.24": _tracking(Method.TESN, _prior(0.24, 0.08)),
    "tracking-tesn-prior-1.5": _tracking(Method.TESN, _prior(1.5, 0.5)),
    "disturbance-tesn-prior-0.24": _disturbance(Method.TESN, _prior(0.24, 0.08)),
    "random-rls-tesn-prior-0.24": _tracking(Method.TESN, _prior(0.24, 0.08, RANDOM_RLS)),
    # beyond the paper
    "step-tesnfb": _step(Method.TESN_FB),
    "tracking-tesnfb": _tracking(Method.TESN_FB),
}
"""Every run of the reproduction, by run id."""


def _panel(run_id: str, label: str | None = None) -> tuple[str, str]:
    """A figure panel: its label (the run's method, as the registry labels it) and the run id."""
    return (label or RUNS[run_id].method.spec.label, run_id)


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


@dataclass(frozen=True, slots=True)
class Scenario:
    """One figure of the paper: its runs (panel label -> run id), caption, panel layout and claims.

    ``layout`` says how :func:`analysis.figures.draw_scenario` draws it: ``"tracking"``
    (one tracking panel per run), ``"decomposition"`` (u^f and ū − u^f per run),
    ``"tracking+outputs"`` (one run: tracking and controller outputs), ``"disturbance"``
    (two runs around the plant switch: tracking, errors and controller outputs).
    ``claims`` are what the paper says about the figure; they may compare its runs with
    another scenario's (``reproduce --only`` runs those too).
    """

    name: str
    figure: str
    caption: str
    runs: tuple[tuple[str, str], ...]
    layout: str = "tracking"
    claims: tuple[Claim, ...] = ()
    in_paper: bool = True
    """One of the paper's figures (ours beyond the paper carry no claims of the paper)."""

    @property
    def run_ids(self) -> tuple[str, ...]:
        return tuple(run_id for _, run_id in self.runs)


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(
            "step",
            "fig_step",
            "Step responses: (a) ESN+FB; (b) ESN; (c) TESN; (d) FB.",
            (_panel("step-esnfb"), _panel("step-esn"), _panel("step-tesn"), _panel("step-fb")),
            claims=(
                Claim(
                    "1a",
                    "3.2 step",
                    "ESN+FB tracks the step",
                    (one("step-esnfb", FINAL, "<", "step_tracks", "final MAE"),),
                ),
                Claim(
                    "1b",
                    "3.2 step",
                    "FB tracks the step",
                    (one("step-fb", FINAL, "<", "step_tracks", "final MAE"),),
                ),
                Claim(
                    "1c",
                    "3.2 step",
                    "FB converges faster than ESN+FB",
                    (
                        difference(
                            "step-fb",
                            "step-esnfb",
                            ("settle", "step"),
                            "<",
                            "faster",
                            "settling step FB - ESN+FB",
                        ),
                    ),
                ),
                Claim(
                    "1d",
                    "3.2 step",
                    "FB does not overshoot",
                    (one("step-fb", ("overshoot", "all"), "<", "no_overshoot", "overshoot"),),
                ),
                Claim(
                    "1e",
                    "3.2 step",
                    "ESN alone fails to track the step",
                    (one("step-esn", FINAL, ">", "step_fails", "final MAE"),),
                ),
                Claim(
                    "1f",
                    "3.2 step",
                    "TESN's control error does not fully converge to 0",
                    (one("step-tesn", FINAL, ">", "not_converged", "final MAE"),),
                ),
                Claim(
                    "1g",
                    "3.2 step",
                    "TESN has broad uncertainty regions (compared with ESN+FB)",
                    (ratio("step-tesn", "step-esnfb", BAND_ALL, ">", "broad", "band TESN/ESN+FB"),),
                ),
                Claim(
                    "1h",
                    "5 conclusion",
                    "The untrained ESN+FB overshoots significantly in the initial phase (step)",
                    (
                        one(
                            "step-esnfb",
                            ("overshoot", INITIAL),
                            ">",
                            "significant_overshoot_step",
                            "overshoot k<1000",
                        ),
                    ),
                ),
            ),
        ),
        Scenario(
            "tracking",
            "fig_tracking",
            "Tracking results: (a) ESN+FB; (b) ESN; (c) TESN; (d) FB.",
            (
                _panel("tracking-esnfb"),
                _panel("tracking-esn"),
                _panel("tracking-tesn"),
                _panel("tracking-fb"),
            ),
            claims=(
                Claim(
                    "2a",
                    "3.2 tracking",
                    "ESN+FB follows the complex signal closely",
                    (one("tracking-esnfb", FINAL, "<", "tracking_tracks", "final MAE"),),
                ),
                Claim(
                    "2b",
                    "3.2 tracking",
                    "FB alone fails",
                    (one("tracking-fb", FINAL, ">", "tracking_fails", "final MAE"),),
                ),
                Claim(
                    "2c",
                    "3.2 tracking",
                    "ESN alone fails",
                    (one("tracking-esn", FINAL, ">", "tracking_fails", "final MAE"),),
                ),
                Claim(
                    "2d",
                    "3.2 tracking",
                    "TESN succeeds",
                    (one("tracking-tesn", FINAL, "<", "tracking_tracks", "final MAE"),),
                ),
                Claim(
                    "2e",
                    "3.2 tracking",
                    "TESN has a poorer transient than ESN+FB, with notably broader regions at the "
                    "start",
                    (
                        ratio(
                            "tracking-tesn",
                            "tracking-esnfb",
                            MAE_INITIAL,
                            ">",
                            "wider",
                            "MAE k<1000 TESN/ESN+FB",
                        ),
                        ratio(
                            "tracking-tesn",
                            "tracking-esnfb",
                            BAND_INITIAL,
                            ">",
                            "notably",
                            "band k<1000 TESN/ESN+FB",
                        ),
                    ),
                ),
                Claim(
                    "2f",
                    "5 conclusion",
                    "The untrained ESN+FB overshoots significantly in the initial phase (tracking)",
                    (
                        one(
                            "tracking-esnfb",
                            ("overshoot", INITIAL),
                            ">",
                            "significant_overshoot_tracking",
                            "overshoot above y^d, k<1000",
                        ),
                    ),
                ),
            ),
        ),
        Scenario(
            "decomposition",
            "fig_output",
            "Feedforward and feedback control elements of the ESN+FB method: (a) Tracking the step "
            "response "
            "signal; (b) Tracking the complex signal.",
            (("step", "step-esnfb"), ("tracking", "tracking-esnfb")),
            layout="decomposition",
            claims=(
                Claim(
                    "3a",
                    "3.2 decomposition",
                    "Step task: the feedback element matters in the transient, then is negligible",
                    (
                        one(
                            "step-esnfb",
                            ("share", TRANSIENT),
                            ">",
                            "important_share",
                            "feedback share k<500",
                        ),
                        one(
                            "step-esnfb",
                            ("share", "final"),
                            "<",
                            "negligible_share",
                            "final feedback share",
                        ),
                        share_ratio("step-esnfb", TRANSIENT, "final", "share k<500 / final share"),
                    ),
                ),
                Claim(
                    "3b",
                    "3.2 decomposition",
                    "Tracking task: the feedback element matters in the transient, then is "
                    "negligible",
                    (
                        one(
                            "tracking-esnfb",
                            ("share", TRANSIENT),
                            ">",
                            "important_share",
                            "feedback share k<500",
                        ),
                        one(
                            "tracking-esnfb",
                            ("share", "final"),
                            "<",
                            "negligible_share",
                            "final feedback share",
                        ),
                        share_ratio(
                            "tracking-esnfb", TRANSIENT, "final", "share k<500 / final share"
                        ),
                    ),
                ),
            ),
        ),
        Scenario(
            "disturbance",
            "fig_disturbance",
            "Tracking a complex signal with system changes: (a) ESN+FB; (b) TESN; (c) Control "
            "errors; "
            "(d) Controller outputs. Green zones before the 2,000th step: the system follows "
            "Nonlinear 1; "
            "grey zones after: Nonlinear 2.",
            (_panel("disturbance-esnfb"), _panel("disturbance-tesn")),
            layout="disturbance",
            claims=(
                Claim(
                    "4a",
                    "3.2 disturbance",
                    "After the switch ESN+FB recovers faster than TESN",
                    (
                        difference(
                            "disturbance-esnfb",
                            "disturbance-tesn",
                            ("recovery", "tracking"),
                            "<",
                            "faster",
                            "recovery steps ESN+FB - TESN",
                        ),
                    ),
                ),
                Claim(
                    "4b",
                    "3.2 disturbance",
                    "ESN+FB recovers in around 2,000 steps",
                    (
                        one(
                            "disturbance-esnfb",
                            ("recovery", "tracking"),
                            "in",
                            "about_2000",
                            "recovery steps",
                        ),
                    ),
                ),
                Claim(
                    "4c",
                    "3.2 disturbance",
                    "TESN needs roughly 4,000 steps to recover",
                    (
                        one(
                            "disturbance-tesn",
                            ("recovery", "tracking"),
                            "in",
                            "about_4000",
                            "recovery steps",
                        ),
                    ),
                ),
                Claim(
                    "4d",
                    "3.2 disturbance",
                    "Before the switch ESN+FB has fewer errors and negligible regions compared to "
                    "TESN",
                    (
                        ratio(
                            "disturbance-tesn",
                            "disturbance-esnfb",
                            ("mae", BEFORE_SWITCH),
                            ">",
                            "wider",
                            "MAE 1000<=k<2000 TESN/ESN+FB",
                        ),
                        ratio(
                            "disturbance-esnfb",
                            "disturbance-tesn",
                            ("band", "e", BEFORE_SWITCH),
                            "<",
                            "negligible_band",
                            "band 1000<=k<2000 ESN+FB/TESN",
                        ),
                    ),
                ),
                Claim(
                    "4e",
                    "3.2 disturbance",
                    "Both methods have significant control errors following the sudden change",
                    switch_errors("disturbance-esnfb", "ESN+FB", BEFORE_SWITCH, AFTER_SWITCH)
                    + switch_errors("disturbance-tesn", "TESN", BEFORE_SWITCH, AFTER_SWITCH),
                ),
                Claim(
                    "4f",
                    "3.2 disturbance",
                    "After the switch ESN+FB's feedback element increases sharply, and u^f with it",
                    (
                        ratio(
                            "disturbance-esnfb",
                            "disturbance-esnfb",
                            ("mean", "abs_fb", JUST_AFTER),
                            ">",
                            "sharp_increase",
                            "|u_bar - u^f| 200 after / 500 before",
                            ("mean", "abs_fb", JUST_BEFORE),
                        ),
                        ratio(
                            "disturbance-esnfb",
                            "disturbance-esnfb",
                            ("mean", "u_f", ADAPTED),
                            ">",
                            "wider",
                            "u^f 3000<=k<5000 / 1500<=k<2000",
                            ("mean", "u_f", JUST_BEFORE),
                        ),
                    ),
                ),
                Claim(
                    "4g",
                    "3.2 disturbance",
                    "Then ESN+FB's feedback element returns to a steady low level",
                    (
                        one(
                            "disturbance-esnfb",
                            ("share", "final"),
                            "<",
                            "steady_low",
                            "final feedback share",
                        ),
                    ),
                ),
            ),
        ),
        Scenario(
            "random_rls",
            "fig_random_rls",
            "Tracking a complex signal using the ESN+FB method with random RLS hyperparameter "
            "settings: "
            "(a) Tracking result; (b) Controller outputs.",
            (_panel("random-rls-esnfb"),),
            layout="tracking+outputs",
            claims=(
                Claim(
                    "5a",
                    "3.2 random RLS",
                    "ESN+FB keeps a performance similar to the fixed setting (transient and final)",
                    similar("random-rls-esnfb", "tracking-esnfb"),
                ),
            ),
        ),
        Scenario(
            "random_rls_esn",
            "fig_random_rls_esn",
            "Tracking a complex signal using the ESN and the TESN methods with random RLS "
            "hyperparameter "
            "settings: (a) ESN result; (b) TESN result.",
            (_panel("random-rls-esn"), _panel("random-rls-tesn")),
            claims=(
                Claim(
                    "5b",
                    "3.2 random RLS",
                    "ESN becomes unstable: greatly broader regions than with the fixed setting",
                    (
                        ratio(
                            "random-rls-esn",
                            "tracking-esn",
                            BAND_ALL,
                            ">",
                            "broad",
                            "band random/fixed",
                        ),
                    ),
                ),
                Claim(
                    "5c",
                    "3.2 random RLS",
                    "TESN becomes unstable: greatly broader regions than with the fixed setting",
                    (
                        ratio(
                            "random-rls-tesn",
                            "tracking-tesn",
                            BAND_ALL,
                            ">",
                            "broad",
                            "band random/fixed",
                        ),
                    ),
                ),
            ),
        ),
        Scenario(
            "random_pd",
            "fig_random_pd",
            "Tracking a complex signal using the ESN+FB method with random feedback P-D controller "
            "gains: "
            "(a) Tracking result; (b) Controller outputs.",
            (_panel("random-pd-esnfb"),),
            layout="tracking+outputs",
            claims=(
                Claim(
                    "6a",
                    "3.2 random P-D",
                    "ESN+FB keeps a performance similar to the fixed gains (transient and final)",
                    similar("random-pd-esnfb", "tracking-esnfb"),
                ),
                Claim(
                    "6b",
                    "3.2 random P-D",
                    "u^f has slightly wider regions, mainly in the first ~1,000 steps",
                    (
                        ratio(
                            "random-pd-esnfb",
                            "tracking-esnfb",
                            ("band", "u_f", INITIAL),
                            ">",
                            "wider",
                            "u^f band k<1000 random/fixed",
                        ),
                        Criterion(
                            "u^f band ratio k<1000 / final",
                            (
                                ("random-pd-esnfb", ("band", "u_f", INITIAL)),
                                ("tracking-esnfb", ("band", "u_f", INITIAL)),
                                ("random-pd-esnfb", ("band", "u_f", "final")),
                                ("tracking-esnfb", ("band", "u_f", "final")),
                            ),
                            ">",
                            "wider",
                            lambda a, b, c, d: (a / b) / (c / d),
                        ),
                    ),
                ),
            ),
        ),
        Scenario(
            "step_distribution",
            "fig_step_distribution",
            "Tracking the step response signal with TESN methods: (a) prior training with "
            "f_sat(N(0.15, 0.05)); (b) prior training with f_sat(N(2.4, 0.8)).",
            (
                ("TESN, N(0.15, 0.05)", "step-tesn-prior-0.15"),
                ("TESN, N(2.4, 0.8)", "step-tesn-prior-2.4"),
            ),
            claims=(
                Claim(
                    "7a",
                    "4 step",
                    "TESN with the closer prior N(0.15, 0.05) performs better than with N(1, 0.3)",
                    (
                        ratio(
                            "step-tesn",
                            "step-tesn-prior-0.15",
                            ("mae", "all"),
                            ">",
                            "wider",
                            "MAE N(1,0.3)/N(0.15,0.05)",
                        ),
                    ),
                ),
                Claim(
                    "7b",
                    "4 step",
                    "TESN with the further prior N(2.4, 0.8) performs worse than with N(1, 0.3)",
                    (
                        ratio(
                            "step-tesn-prior-2.4",
                            "step-tesn",
                            ("mae", "all"),
                            ">",
                            "wider",
                            "MAE N(2.4,0.8)/N(1,0.3)",
                        ),
                    ),
                ),
            ),
        ),
        Scenario(
            "tracking_distribution",
            "fig_tracking_distribution",
            "Tracking the complex reference signal with TESN methods: (a) prior training with "
            "f_sat(N(0.24, 0.08)); (b) prior training with f_sat(N(1.5, 0.5)).",
            (
                ("TESN, N(0.24, 0.08)", "tracking-tesn-prior-0.24"),
                ("TESN, N(1.5, 0.5)", "tracking-tesn-prior-1.5"),
            ),
            claims=(
                Claim(
                    "7c",
                    "4 tracking",
                    "TESN with N(0.24, 0.08) converges faster with smaller regions than with N(1, "
                    "0.3)",
                    (
                        ratio(
                            "tracking-tesn",
                            "tracking-tesn-prior-0.24",
                            ("mae", "all"),
                            ">",
                            "wider",
                            "MAE N(1,0.3)/N(0.24,0.08)",
                        ),
                        ratio(
                            "tracking-tesn",
                            "tracking-tesn-prior-0.24",
                            BAND_ALL,
                            ">",
                            "wider",
                            "band N(1,0.3)/N(0.24,0.08)",
                        ),
                    ),
                ),
                Claim(
                    "7d",
                    "4 tracking",
                    "TESN with N(1.5, 0.5) has significantly broader regions than with N(1, 0.3)",
                    (
                        ratio(
                            "tracking-tesn-prior-1.5",
                            "tracking-tesn",
                            BAND_ALL,
                            ">",
                            "broad",
                            "band N(1.5,0.5)/N(1,0.3)",
                        ),
                    ),
                ),
            ),
        ),
        Scenario(
            "disturbance_distribution",
            "fig_disturbance_distribution",
            "Robustness tests of the TESN trained on f_sat(N(0.24, 0.08)): (a) the test of Fig. "
            "disturbance; "
            "(b) the test of Fig. random_rls_esn.",
            (
                ("disturbance", "disturbance-tesn-prior-0.24"),
                ("random RLS", "random-rls-tesn-prior-0.24"),
            ),
            claims=(
                Claim(
                    "7e",
                    "4 robustness",
                    "With N(0.24, 0.08) TESN is more robust to random RLS than with N(1, 0.3)",
                    (
                        ratio(
                            "random-rls-tesn",
                            "random-rls-tesn-prior-0.24",
                            BAND_ALL,
                            ">",
                            "wider",
                            "band under random RLS N(1,0.3)/N(0.24,0.08)",
                        ),
                    ),
                ),
                Claim(
                    "7f",
                    "4 robustness",
                    "With N(0.24, 0.08) TESN follows closely before the switch",
                    (
                        one(
                            "disturbance-tesn-prior-0.24",
                            ("mae", BEFORE_SWITCH),
                            "<",
                            "tracking_tracks",
                            "MAE 1000<=k<2000",
                        ),
                    ),
                ),
                Claim(
                    "7g",
                    "4 robustness",
                    "With N(0.24, 0.08) TESN still recovers more slowly than ESN+FB",
                    (
                        difference(
                            "disturbance-esnfb",
                            "disturbance-tesn-prior-0.24",
                            ("recovery", "tracking"),
                            "<",
                            "faster",
                            "recovery steps ESN+FB - TESN N(0.24)",
                        ),
                    ),
                ),
            ),
        ),
        Scenario(
            "tesn_fb",
            "fig_tesn_fb",
            "Beyond the paper: the pre-trained ESN with the P-D feedback helper (TESN+FB) beside "
            "TESN: (a) TESN, "
            "step; (b) TESN+FB, step; (c) TESN, tracking; (d) TESN+FB, tracking.",
            (
                _panel("step-tesn", "TESN, step"),
                _panel("step-tesnfb", "TESN+FB, step"),
                _panel("tracking-tesn", "TESN, tracking"),
                _panel("tracking-tesnfb", "TESN+FB, tracking"),
            ),
            in_paper=False,
        ),
    )
}
"""The paper's figures (and, last, ours beyond the paper), by scenario name, each with its
claims."""


def prior_label(run_id: str) -> str:
    """The TESN prior of a run, as the paper writes it: ``N(mean, std)``."""
    prior = RUNS[run_id].controller.prior
    return f"N({prior.mean:g}, {prior.std:g})"


@dataclass(frozen=True, slots=True)
class DiscussionTask:
    """One task of the Discussion (section 4): the ESN+FB run, whose inputs from
    :data:`~analysis.metrics.CONVERGED_FROM` on are the "optimal" distribution, the ESN run whose
    early training pairs the mechanism compares with ESN+FB's, the TESN run of each prior
    (closest to the optimal first, then the paper's original N(1, 0.3), then the furthest),
    and the claims about the mechanism."""

    task: str
    esnfb: str
    esn: str
    prior_runs: tuple[str, str, str]
    claim: tuple[str, str]  # (id, text) of the mechanism claim

    @property
    def priors(self) -> dict[str, str]:
        """Prior label (``N(mean, std)``) -> TESN run id, closest first."""
        return {prior_label(run_id): run_id for run_id in self.prior_runs}

    @property
    def prior_distributions(self) -> dict[str, tuple[float, float]]:
        """Prior label -> ``(mean, std)`` of its ``f_sat(N(mean, std))``, from the runs' configs."""
        return {
            label: (RUNS[r].controller.prior.mean, RUNS[r].controller.prior.std)
            for label, r in self.priors.items()
        }

    @property
    def run_ids(self) -> tuple[str, ...]:
        return (self.esnfb, self.esn, *self.prior_runs)

    @property
    def claims(self) -> tuple[Claim, ...]:
        """ESN+FB's early pairs closer to the optimal ones than ESN's early pairs and than every
        prior."""
        criteria = closer(self.task, "esnfb-early", "esn-early", "ESN")
        for label in self.priors:
            criteria += closer(
                self.task, "esnfb-early", f"prior {label}", f"TESN {label.replace(', ', ',')}"
            )
        claim_id, text = self.claim
        return (Claim(claim_id, "4 mechanism", text, criteria),)


_MECHANISM = (
    "the feedback makes ESN+FB's early training pairs closer to the optimal distribution than "
    "ESN's "
    "and than each TESN prior's"
)

DISCUSSION: dict[str, DiscussionTask] = {
    d.task: d
    for d in (
        DiscussionTask(
            "step",
            "step-esnfb",
            "step-esn",
            ("step-tesn-prior-0.15", "step-tesn", "step-tesn-prior-2.4"),
            ("8a", f"Step task: {_MECHANISM}"),
        ),
        DiscussionTask(
            "tracking",
            "tracking-esnfb",
            "tracking-esn",
            ("tracking-tesn-prior-0.24", "tracking-tesn", "tracking-tesn-prior-1.5"),
            ("8b", f"Tracking task: {_MECHANISM}"),
        ),
    )
}
"""The Discussion's comparisons, per task."""

TASK_RUNS = {task: d.esnfb for task, d in DISCUSSION.items()}
"""The ESN+FB run of each task, whose inputs from step 1,000 on are the Discussion's "optimal"
ones."""

CLAIMS: tuple[Claim, ...] = tuple(c for s in SCENARIOS.values() for c in s.claims) + tuple(
    c for d in DISCUSSION.values() for c in d.claims
)
"""Every claim checked by the reproduction, in the order of the paper."""


def scenario_names() -> tuple[str, ...]:
    return tuple(SCENARIOS)


def runs_for(names: "list[str] | tuple[str, ...] | None" = None) -> list[str]:
    """Run ids needed by the named scenarios (all if ``None``), each once, in a stable order.

    The claims of the paper that compare two scenarios need both; ``reproduce
    --only`` adds the runs a chosen scenario's claims compare against.
    """
    chosen = scenario_names() if not names else tuple(names)
    unknown = [n for n in chosen if n not in SCENARIOS]
    if unknown:
        raise ConfigError(
            f"unknown scenario(s) {unknown}: choose from {', '.join(scenario_names())}"
        )
    wanted = {run_id for n in chosen for run_id in SCENARIOS[n].run_ids}
    wanted |= {run_id for n in chosen for claim in SCENARIOS[n].claims for run_id in claim.runs}
    return [run_id for run_id in RUNS if run_id in wanted]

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

__all__ = ["Scenario", "SCENARIOS", "RUNS", "scenario_names", "runs_for", "DEFAULT_SEEDS", "SWITCH_STEP",
           "DISCUSSION_PRIORS", "TASK_RUNS"]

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
    return RunConfig(method=method, reference=Step(level=1.0), steps=STEP_STEPS,
                     controller=controller or ControllerConfig())


def _tracking(method: Method, controller: ControllerConfig | None = None) -> RunConfig:
    return RunConfig(method=method, reference=TRACKING, steps=TRACKING_STEPS,
                     controller=controller or ControllerConfig())


def _disturbance(method: Method, controller: ControllerConfig | None = None) -> RunConfig:
    return RunConfig(method=method, reference=TRACKING, steps=DISTURBANCE_STEPS,
                     plant=builtin_plant_spec("switching", switch_step=SWITCH_STEP),
                     controller=controller or ControllerConfig())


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
}
"""Every run of the reproduction, by run id."""


@dataclass(frozen=True, slots=True)
class Scenario:
    """One figure of the paper: its runs (panel label -> run id), caption and panel layout.

    ``layout`` says how :func:`analysis.figures.draw_scenario` draws it: ``"tracking"``
    (one tracking panel per run), ``"decomposition"`` (u^f and ū − u^f per run),
    ``"tracking+outputs"`` (one run: tracking and controller outputs), ``"disturbance"``
    (two runs around the plant switch: tracking, errors and controller outputs).
    """

    name: str
    figure: str
    caption: str
    runs: tuple[tuple[str, str], ...]
    layout: str = "tracking"

    @property
    def run_ids(self) -> tuple[str, ...]:
        return tuple(run_id for _, run_id in self.runs)


SCENARIOS: dict[str, Scenario] = {s.name: s for s in (
    Scenario("step", "fig_step", "Step responses: (a) ESN+FB; (b) ESN; (c) TESN; (d) FB.",
             (("ESN+FB", "step-esnfb"), ("ESN", "step-esn"), ("TESN", "step-tesn"), ("FB", "step-fb"))),
    Scenario("tracking", "fig_tracking", "Tracking results: (a) ESN+FB; (b) ESN; (c) TESN; (d) FB.",
             (("ESN+FB", "tracking-esnfb"), ("ESN", "tracking-esn"), ("TESN", "tracking-tesn"),
              ("FB", "tracking-fb"))),
    Scenario("decomposition", "fig_output",
             "Feedforward and feedback control elements of the ESN+FB method: (a) Tracking the step response "
             "signal; (b) Tracking the complex signal.",
             (("step", "step-esnfb"), ("tracking", "tracking-esnfb")), layout="decomposition"),
    Scenario("disturbance", "fig_disturbance",
             "Tracking a complex signal with system changes: (a) ESN+FB; (b) TESN; (c) Control errors; "
             "(d) Controller outputs. Green zones before the 2,000th step: the system follows Nonlinear 1; "
             "grey zones after: Nonlinear 2.",
             (("ESN+FB", "disturbance-esnfb"), ("TESN", "disturbance-tesn")), layout="disturbance"),
    Scenario("random_rls", "fig_random_rls",
             "Tracking a complex signal using the ESN+FB method with random RLS hyperparameter settings: "
             "(a) Tracking result; (b) Controller outputs.",
             (("ESN+FB", "random-rls-esnfb"),), layout="tracking+outputs"),
    Scenario("random_rls_esn", "fig_random_rls_esn",
             "Tracking a complex signal using the ESN and the TESN methods with random RLS hyperparameter "
             "settings: (a) ESN result; (b) TESN result.",
             (("ESN", "random-rls-esn"), ("TESN", "random-rls-tesn"))),
    Scenario("random_pd", "fig_random_pd",
             "Tracking a complex signal using the ESN+FB method with random feedback P-D controller gains: "
             "(a) Tracking result; (b) Controller outputs.",
             (("ESN+FB", "random-pd-esnfb"),), layout="tracking+outputs"),
    Scenario("step_distribution", "fig_step_distribution",
             "Tracking the step response signal with TESN methods: (a) prior training with "
             "f_sat(N(0.15, 0.05)); (b) prior training with f_sat(N(2.4, 0.8)).",
             (("TESN, N(0.15, 0.05)", "step-tesn-prior-0.15"), ("TESN, N(2.4, 0.8)", "step-tesn-prior-2.4"))),
    Scenario("tracking_distribution", "fig_tracking_distribution",
             "Tracking the complex reference signal with TESN methods: (a) prior training with "
             "f_sat(N(0.24, 0.08)); (b) prior training with f_sat(N(1.5, 0.5)).",
             (("TESN, N(0.24, 0.08)", "tracking-tesn-prior-0.24"), ("TESN, N(1.5, 0.5)", "tracking-tesn-prior-1.5"))),
    Scenario("disturbance_distribution", "fig_disturbance_distribution",
             "Robustness tests of the TESN trained on f_sat(N(0.24, 0.08)): (a) the test of Fig. disturbance; "
             "(b) the test of Fig. random_rls_esn.",
             (("disturbance", "disturbance-tesn-prior-0.24"), ("random RLS", "random-rls-tesn-prior-0.24"))),
)}
"""The paper's figures, by scenario name."""


DISCUSSION_PRIORS = {
    "step": ("step-esnfb", {"N(0.15, 0.05)": "step-tesn-prior-0.15", "N(1, 0.3)": "step-tesn",
                            "N(2.4, 0.8)": "step-tesn-prior-2.4"}),
    "tracking": ("tracking-esnfb", {"N(0.24, 0.08)": "tracking-tesn-prior-0.24", "N(1, 0.3)": "tracking-tesn",
                                    "N(1.5, 0.5)": "tracking-tesn-prior-1.5"}),
}
"""The Discussion's comparisons, per task: the ESN+FB run and the TESN run of each prior (closest first)."""

TASK_RUNS = {task: esnfb for task, (esnfb, _) in DISCUSSION_PRIORS.items()}
"""The ESN+FB run of each task, whose inputs from step 1,000 on are the Discussion's "optimal" ones."""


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
        raise ConfigError(f"unknown scenario(s) {unknown}: choose from {', '.join(scenario_names())}")
    wanted = {run_id for n in chosen for run_id in SCENARIOS[n].run_ids}
    return [run_id for run_id in RUNS if run_id in wanted]

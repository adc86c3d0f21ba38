"""The claim evaluator gives the right verdicts: holds, fails and inconclusive, on synthetic
curves."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.claims import (
    PHRASES,
    discussion_source,
    evaluate_claims,
    metric_values,
    required_metrics,
)
from analysis.distributions import Estimate
from analysis.loading import SeedStats
from analysis.scenarios import CLAIMS, DISCUSSION, RUNS, SCENARIOS, SWITCH_STEP, runs_for


def curve(steps, *, final, initial=0.0, tau=200.0, bump=0.0, bump_tau=400.0):
    """``final + initial exp(-k/tau)``, plus ``bump exp(-(k-N)/bump_tau)`` after the plant switch
    N."""
    k = np.arange(steps, dtype=float)
    out = final + initial * np.exp(-k / tau)
    if bump:
        after = k >= SWITCH_STEP
        out[after] += bump * np.exp(-(k[after] - SWITCH_STEP) / bump_tau)
    return out


def synthetic(
    run_id,
    *,
    err,
    band,
    fb=(0.001, 0.2),
    fb_bump=0.0,
    uf_band=(0.01, 0.1),
    uf_after=0.0,
    y_from_above=0.0,
):
    """Seed statistics for ``run_id`` with error ``|e|`` and band shaped by the given curve
    parameters."""
    cfg = RUNS[run_id]
    n = cfg.steps
    abs_e = curve(n, **err)
    ref = np.ones(n)
    y = (
        ref - abs_e
        if not y_from_above
        else ref + curve(n, final=0.0, initial=y_from_above, tau=100.0)
    )
    u_f = np.full(n, 0.25)
    u_f[SWITCH_STEP:] += uf_after
    mean = {
        "abs_e": abs_e,
        "e": abs_e,
        "y": y,
        "y_ref": ref,
        "abs_u_bar": np.full(n, 0.25),
        "abs_fb": curve(n, final=fb[0], initial=fb[1], bump=fb_bump, bump_tau=300.0),
        "u_f": u_f,
        "u_bar": np.full(n, 0.25),
        "fb": np.zeros(n),
        "u_b": np.zeros(n),
    }
    std = {name: np.zeros(n) for name in mean}
    std["e"] = curve(n, **band)
    std["u_f"] = curve(n, final=uf_band[0], initial=uf_band[1], tau=300.0)
    return SeedStats(
        run=run_id,
        config=cfg.to_dict(),
        n_seeds=10,
        n_diverged=0,
        count=np.full(n, 10.0),
        mean=mean,
        std=std,
    )


SMALL_BAND = {"final": 0.01, "initial": 0.1}
TRACKING_START = {"initial": 1.0, "tau": 300}

PAPER_WORLD = {
    "step-esnfb": dict(
        err={"final": 0.001, "initial": 0.5, "tau": 150}, band=SMALL_BAND, y_from_above=0.5
    ),
    "step-fb": dict(err={"final": 0.001, "initial": 0.5, "tau": 80}, band=SMALL_BAND),
    "step-esn": dict(err={"final": 0.5}, band=SMALL_BAND),
    "step-tesn": dict(err={"final": 0.03, "initial": 0.5}, band={"final": 0.2}),
    "tracking-esnfb": dict(
        err={"final": 0.05, **TRACKING_START},
        band={"final": 0.02, "initial": 0.3},
        y_from_above=1.0,
    ),
    "tracking-fb": dict(err={"final": 0.5}, band=SMALL_BAND),
    "tracking-esn": dict(err={"final": 1.5}, band={"final": 0.5}),
    "tracking-tesn": dict(
        err={"final": 0.06, "initial": 3.0, "tau": 300}, band={"final": 0.05, "initial": 1.0}
    ),
    "disturbance-esnfb": dict(
        err={"final": 0.03, "bump": 1.0, "bump_tau": 400},
        band={"final": 0.01},
        fb_bump=0.3,
        uf_after=0.1,
    ),
    "disturbance-tesn": dict(
        err={"final": 0.05, "bump": 1.0, "bump_tau": 1400}, band={"final": 0.1}
    ),
    "random-rls-esnfb": dict(err={"final": 0.055, **TRACKING_START}, band=SMALL_BAND),
    "random-rls-esn": dict(err={"final": 1.5}, band={"final": 1.5}),
    "random-rls-tesn": dict(err={"final": 0.1}, band={"final": 2.0}),
    "random-pd-esnfb": dict(
        err={"final": 0.05, **TRACKING_START}, band=SMALL_BAND, uf_band=(0.01, 0.3)
    ),
    "step-tesn-prior-0.15": dict(err={"final": 0.005, "initial": 0.2}, band=SMALL_BAND),
    "step-tesn-prior-2.4": dict(err={"final": 0.3, "initial": 0.5}, band=SMALL_BAND),
    "tracking-tesn-prior-0.24": dict(err={"final": 0.05, "initial": 1.0}, band={"final": 0.03}),
    "tracking-tesn-prior-1.5": dict(err={"final": 0.5}, band={"final": 2.0}),
    "disturbance-tesn-prior-0.24": dict(
        err={"final": 0.05, "bump": 1.0, "bump_tau": 1400}, band={"final": 0.05}
    ),
    "random-rls-tesn-prior-0.24": dict(err={"final": 0.06}, band={"final": 0.3}),
    "step-tesnfb": dict(err={"final": 0.001, "initial": 0.3, "tau": 100}, band=SMALL_BAND),
    "tracking-tesnfb": dict(err={"final": 0.05, "initial": 0.5, "tau": 200}, band={"final": 0.02}),
}

CONTRARY_WORLD = {
    "step-esnfb": dict(
        err={"final": 0.2}, band={"final": 0.2}, fb=(0.2, 0.0)
    ),  # the feedback never fades
    "step-fb": dict(err={"final": 0.2}, band=SMALL_BAND, y_from_above=0.3),
    "step-esn": dict(err={"final": 0.01}, band=SMALL_BAND),
    "step-tesn": dict(err={"final": 0.005}, band={"final": 0.2}),
    "tracking-esnfb": dict(
        err={"final": 0.3, "initial": 3.0}, band={"final": 0.05, "initial": 1.0}, fb=(0.2, 0.0)
    ),
    "tracking-fb": dict(err={"final": 0.05}, band=SMALL_BAND),
    "tracking-esn": dict(err={"final": 0.05}, band={"final": 0.5}),
    "tracking-tesn": dict(err={"final": 0.3, "initial": 1.0}, band={"final": 0.02, "initial": 0.3}),
    "disturbance-esnfb": dict(
        err={"final": 0.5, "bump": 0.1, "bump_tau": 9000},
        band={"final": 0.05},
        fb=(0.1, 0.0),
        uf_after=-0.1,
    ),
    "disturbance-tesn": dict(
        err={"final": 0.03, "bump": 0.01, "bump_tau": 100}, band={"final": 0.01}
    ),
    "random-rls-esnfb": dict(err={"final": 0.5}, band=SMALL_BAND),
    "random-rls-esn": dict(err={"final": 1.5}, band={"final": 0.5}),
    "random-rls-tesn": dict(err={"final": 0.1}, band={"final": 0.03}),
    "random-pd-esnfb": dict(err={"final": 1.0}, band=SMALL_BAND, uf_band=(0.01, 0.05)),
    "step-tesn-prior-0.15": dict(err={"final": 0.3}, band=SMALL_BAND),
    "step-tesn-prior-2.4": dict(err={"final": 0.005}, band=SMALL_BAND),
    "tracking-tesn-prior-0.24": dict(err={"final": 0.5}, band={"final": 0.5}),
    "tracking-tesn-prior-1.5": dict(err={"final": 0.05}, band={"final": 0.01}),
    # large error before the switch, then settled long before ESN+FB recovers
    "disturbance-tesn-prior-0.24": dict(
        err={"final": 0.03, "initial": 20.0, "tau": 400}, band={"final": 0.05}
    ),
    "random-rls-tesn-prior-0.24": dict(err={"final": 0.06}, band={"final": 3.0}),
}

CONTRARY_FOR = {  # claims one contrary world cannot fail together with the others
    "1c": {
        "step-fb": dict(err={"final": 0.001, "initial": 0.5, "tau": 400}, band=SMALL_BAND),
        "step-esnfb": dict(err={"final": 0.001, "initial": 0.5, "tau": 50}, band=SMALL_BAND),
    },
}


def contrary(claim_id: str) -> dict:
    return {**CONTRARY_WORLD, **CONTRARY_FOR.get(claim_id, {})}


MECHANISM_SAMPLES = (
    "esnfb-early",
    "esn-early",
    "prior N(1, 0.3)",
    "prior N(0.15, 0.05)",
    "prior N(2.4, 0.8)",
    "prior N(0.24, 0.08)",
    "prior N(1.5, 0.5)",
)


def mechanism(esnfb_early: float, others: float) -> dict:
    """The Discussion's distances: ESN+FB's early pairs at ``esnfb_early`` from the optimal, the
    rest at ``others``."""
    return {
        (discussion_source(task), (metric, sample)): Estimate(
            esnfb_early if sample == "esnfb-early" else others, np.empty(0)
        )
        for task in ("step", "tracking")
        for metric in ("wasserstein", "energy")
        for sample in MECHANISM_SAMPLES
    }


def world(params, esnfb_early=0.1, others=1.0):
    """Every metric the claims need, on the seed mean (no replicates)."""
    values, required = {}, required_metrics(CLAIMS)
    for run_id, p in params.items():
        values.update(metric_values(run_id, synthetic(run_id, **p), required.get(run_id, ())))
    values.update(mechanism(esnfb_early, others))
    return values


def mixed(a: dict, b: dict) -> dict:
    """Replicates that are half world ``a``, half world ``b``: each statistic's interval spans
    both worlds."""
    return {key: Estimate(a[key].value, np.array([a[key].value, b[key].value] * 50)) for key in a}


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.id)
def test_every_claim_holds_on_curves_shaped_like_the_paper(claim):
    verdict = claim.evaluate(world(PAPER_WORLD))
    assert verdict.verdict == "holds", (verdict.measured, verdict.criterion)


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.id)
def test_every_claim_fails_on_curves_built_against_it(claim):
    verdict = claim.evaluate(world(contrary(claim.id), esnfb_early=1.0, others=0.5))
    assert verdict.verdict == "fails", (verdict.measured, verdict.criterion)


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.id)
def test_every_claim_is_inconclusive_when_its_interval_straddles_the_threshold(claim):
    values = mixed(world(PAPER_WORLD), world(contrary(claim.id), esnfb_early=1.0, others=0.5))
    verdict = claim.evaluate(values)
    assert verdict.verdict == "inconclusive", (verdict.measured, verdict.criterion)


def test_an_interval_inside_the_claimed_side_holds_and_one_across_it_does_not():
    claim = next(c for c in CLAIMS if c.id == "1a")  # final MAE < 0.05
    key = claim.criteria[0].terms[0]
    tight = {key: Estimate(0.03, np.linspace(0.02, 0.04, 200))}
    wide = {key: Estimate(0.03, np.linspace(0.01, 0.08, 200))}
    beyond = {key: Estimate(0.07, np.linspace(0.06, 0.09, 200))}
    assert [claim.evaluate(v).verdict for v in (tight, wide, beyond)] == [
        "holds",
        "inconclusive",
        "fails",
    ]


def test_a_claim_whose_runs_were_not_run_is_reported_as_not_run():
    values = world({k: v for k, v in PAPER_WORLD.items() if not k.startswith("step")})
    verdicts = {v.claim.id: v for v in evaluate_claims(values, CLAIMS)}
    assert verdicts["1a"].verdict == "not run" and verdicts["1a"].measured == "not run"
    assert verdicts["2a"].verdict == "holds"


def test_every_claim_names_only_runs_of_the_reproduction_and_words_of_the_paper():
    for claim in CLAIMS:
        assert set(claim.runs) <= set(RUNS), claim.id
        for criterion in claim.criteria:
            assert criterion.phrase in PHRASES, claim.id
    assert set(required_metrics(CLAIMS)) <= set(RUNS)


def test_each_claim_is_declared_once_with_its_figure_and_runs_for_runs_what_it_compares():
    """The registry is the one place an experiment is declared: its runs, figure and claims
    together."""
    assert len({c.id for c in CLAIMS}) == len(CLAIMS)
    assert [c.id for c in CLAIMS] == sorted(c.id for c in CLAIMS)  # the paper's order
    for name, scenario in SCENARIOS.items():
        assert bool(scenario.claims) == scenario.in_paper, (
            name
        )  # ours beyond the paper make no claim of it
        for claim in scenario.claims:
            assert set(claim.runs) <= set(runs_for([name])), (name, claim.id)
    assert "tracking-esnfb" in runs_for(["random_rls"])  # 5a compares with the fixed setting's run
    for task, d in DISCUSSION.items():
        assert list(d.priors) == [
            f"N({RUNS[r].controller.prior.mean:g}, {RUNS[r].controller.prior.std:g})"
            for r in d.prior_runs
        ]
        (claim,) = d.claims
        samples = {sample for c in claim.criteria for _, (_, sample) in c.terms}
        assert samples == {"esnfb-early", "esn-early", *(f"prior {label}" for label in d.priors)}, (
            task
        )


def test_absolute_criteria_do_not_depend_on_another_run():
    """1f is absolute ('not fully converging to 0'): ESN+FB's error does not enter it."""
    claim = next(c for c in CLAIMS if c.id == "1f")
    assert claim.runs == ("step-tesn",)


def test_window_rmse_combines_the_seed_mean_and_spread_of_the_error():
    from analysis.metrics import window_mae, window_rmse

    s = synthetic("tracking-esnfb", err={"final": 0.3}, band={"final": 0.4})
    assert window_rmse(s) == pytest.approx(0.5)  # sqrt(0.3^2 + 0.4^2)
    assert window_mae(s) == pytest.approx(0.3)

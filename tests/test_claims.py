"""The claim evaluator gives the right verdicts on synthetic curves built to pass and to fail."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.claims import CLAIMS, evaluate_claims
from analysis.loading import SeedStats
from esn_fmu.scenarios import RUNS, SWITCH_STEP


def curve(steps, *, final, initial=0.0, tau=200.0, bump=0.0, bump_tau=400.0):
    """``final + initial exp(-k/tau)``, plus ``bump exp(-(k-N)/bump_tau)`` after the plant switch N."""
    k = np.arange(steps, dtype=float)
    out = final + initial * np.exp(-k / tau)
    if bump:
        after = k >= SWITCH_STEP
        out[after] += bump * np.exp(-(k[after] - SWITCH_STEP) / bump_tau)
    return out


def synthetic(run_id, *, err, band, fb=(0.001, 0.2), uf_band=(0.01, 0.1), y_from_above=0.0):
    """Seed statistics for ``run_id`` with error ``|e|`` and band shaped by the given curve parameters."""
    cfg = RUNS[run_id]
    n = cfg.steps
    abs_e = curve(n, **err)
    ref = np.ones(n)
    y = ref - abs_e if not y_from_above else ref + curve(n, final=0.0, initial=y_from_above, tau=100.0)
    mean = {"abs_e": abs_e, "e": abs_e, "y": y, "y_ref": ref, "abs_u_bar": np.full(n, 0.25),
            "abs_fb": curve(n, final=fb[0], initial=fb[1]), "u_f": np.full(n, 0.25), "u_bar": np.full(n, 0.25),
            "fb": np.zeros(n), "u_b": np.zeros(n)}
    std = {name: np.zeros(n) for name in mean}
    std["e"] = curve(n, **band)
    std["u_f"] = curve(n, final=uf_band[0], initial=uf_band[1], tau=300.0)
    return SeedStats(run=run_id, config=cfg.to_dict(), n_seeds=10, n_diverged=0, count=np.full(n, 10.0),
                     mean=mean, std=std)


SMALL_BAND = {"final": 0.01, "initial": 0.1}

PAPER_WORLD = {
    "step-esnfb": dict(err={"final": 0.001, "initial": 0.5, "tau": 150}, band=SMALL_BAND),
    "step-fb": dict(err={"final": 0.001, "initial": 0.5, "tau": 80}, band=SMALL_BAND),
    "step-esn": dict(err={"final": 0.5}, band=SMALL_BAND),
    "step-tesn": dict(err={"final": 0.01, "initial": 0.5}, band={"final": 0.2}),
    "tracking-esnfb": dict(err={"final": 0.05, "initial": 1.0, "tau": 300}, band={"final": 0.02, "initial": 0.3}),
    "tracking-fb": dict(err={"final": 0.5}, band=SMALL_BAND),
    "tracking-esn": dict(err={"final": 1.5}, band={"final": 0.5}),
    "tracking-tesn": dict(err={"final": 0.06, "initial": 3.0, "tau": 300}, band={"final": 0.05, "initial": 1.0}),
    "disturbance-esnfb": dict(err={"final": 0.03, "bump": 1.0, "bump_tau": 400}, band={"final": 0.01}),
    "disturbance-tesn": dict(err={"final": 0.05, "bump": 1.0, "bump_tau": 1400}, band={"final": 0.05}),
    "random-rls-esnfb": dict(err={"final": 0.055}, band=SMALL_BAND),
    "random-rls-esn": dict(err={"final": 1.5}, band={"final": 1.5}),
    "random-rls-tesn": dict(err={"final": 0.1}, band={"final": 2.0}),
    "random-pd-esnfb": dict(err={"final": 0.05}, band=SMALL_BAND, uf_band=(0.01, 0.3)),
    "step-tesn-prior-0.15": dict(err={"final": 0.005, "initial": 0.2}, band=SMALL_BAND),
    "step-tesn-prior-2.4": dict(err={"final": 0.3, "initial": 0.5}, band=SMALL_BAND),
    "tracking-tesn-prior-0.24": dict(err={"final": 0.05, "initial": 1.0}, band={"final": 0.03}),
    "tracking-tesn-prior-1.5": dict(err={"final": 0.5}, band={"final": 2.0}),
    "disturbance-tesn-prior-0.24": dict(err={"final": 0.05, "bump": 1.0, "bump_tau": 1400}, band={"final": 0.05}),
    "random-rls-tesn-prior-0.24": dict(err={"final": 0.06}, band={"final": 0.3}),
}

CONTRARY_WORLD = {
    "step-esnfb": dict(err={"final": 0.2}, band={"final": 0.2}),
    "step-fb": dict(err={"final": 0.2}, band=SMALL_BAND, y_from_above=0.3),
    "step-esn": dict(err={"final": 0.01}, band=SMALL_BAND),
    "step-tesn": dict(err={"final": 0.2}, band={"final": 0.2}),
    "tracking-esnfb": dict(err={"final": 0.3, "initial": 3.0}, band={"final": 0.05, "initial": 1.0}, fb=(0.2, 0.0)),
    "tracking-fb": dict(err={"final": 0.05}, band=SMALL_BAND),
    "tracking-esn": dict(err={"final": 0.05}, band={"final": 0.5}),
    "tracking-tesn": dict(err={"final": 0.3, "initial": 1.0}, band={"final": 0.02, "initial": 0.3}),
    "disturbance-esnfb": dict(err={"final": 0.05, "bump": 1.0, "bump_tau": 1400}, band={"final": 0.05}),
    "disturbance-tesn": dict(err={"final": 0.03, "bump": 1.0, "bump_tau": 400}, band={"final": 0.01}),
    "random-rls-esnfb": dict(err={"final": 0.5}, band=SMALL_BAND),
    "random-rls-esn": dict(err={"final": 1.5}, band={"final": 0.5}),
    "random-rls-tesn": dict(err={"final": 0.1}, band={"final": 0.03}),
    "random-pd-esnfb": dict(err={"final": 1.0}, band=SMALL_BAND, uf_band=(0.01, 0.05)),
    "step-tesn-prior-0.15": dict(err={"final": 0.3}, band=SMALL_BAND),
    "step-tesn-prior-2.4": dict(err={"final": 0.005}, band=SMALL_BAND),
    "tracking-tesn-prior-0.24": dict(err={"final": 0.5}, band={"final": 0.5}),
    "tracking-tesn-prior-1.5": dict(err={"final": 0.05}, band={"final": 0.01}),
    # large error before the switch, then settled long before ESN+FB recovers
    "disturbance-tesn-prior-0.24": dict(err={"final": 0.03, "initial": 20.0, "tau": 400}, band={"final": 0.05}),
    "random-rls-tesn-prior-0.24": dict(err={"final": 0.06}, band={"final": 3.0}),
}
CONTRARY_WORLD["step-esnfb"]["fb"] = (0.2, 0.0)  # the feedback element never fades


def world(params):
    return {run_id: synthetic(run_id, **p) for run_id, p in params.items()}


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.id)
def test_every_claim_holds_on_curves_shaped_like_the_paper(claim):
    verdict = claim.evaluate(world(PAPER_WORLD))
    assert verdict.holds is True, (verdict.measured, verdict.criterion)


@pytest.mark.parametrize("claim", CLAIMS, ids=lambda c: c.id)
def test_every_claim_fails_on_curves_built_against_it(claim):
    verdict = claim.evaluate(world(CONTRARY_WORLD))
    assert verdict.holds is False, (verdict.measured, verdict.criterion)


def test_a_claim_whose_runs_were_not_run_is_reported_as_not_run():
    stats = world({k: v for k, v in PAPER_WORLD.items() if not k.startswith("step")})
    verdicts = {v.claim.id: v for v in evaluate_claims(stats)}
    assert verdicts["1a"].holds is None and verdicts["1a"].measured == "not run"
    assert verdicts["2a"].holds is True


def test_every_claim_names_only_runs_of_the_reproduction():
    for claim in CLAIMS:
        assert set(claim.runs) <= set(RUNS), claim.id


def test_window_rmse_combines_the_seed_mean_and_spread_of_the_error():
    from analysis.metrics import window_mae, window_rmse

    s = synthetic("tracking-esnfb", err={"final": 0.3}, band={"final": 0.4})
    assert window_rmse(s) == pytest.approx(0.5)  # sqrt(0.3^2 + 0.4^2)
    assert window_mae(s) == pytest.approx(0.3)

"""Qualitative sanity against the paper's section 3 on 20 seeds (full numbers: the reproduction)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from esn_fmu import ControllerConfig, RunConfig, Step, simulate

SEEDS = range(20)


@pytest.fixture(scope="module")
def step_runs():
    return {
        m: simulate(RunConfig(method=m, reference=Step(), steps=5000), SEEDS)
        for m in ("esn+fb", "esn", "fb")
    }


@pytest.mark.parametrize("method", ["esn+fb", "fb"])
def test_esn_fb_and_fb_converge_on_the_step_task(step_runs, method):
    final = np.abs(step_runs[method].error[:, -1000:]).mean()
    assert final < 0.01


def test_esn_alone_does_not_converge_on_the_step_task(step_runs):
    final = np.abs(step_runs["esn"].error[:, -1000:]).mean()
    assert final > 0.1


def test_esn_fb_settles_near_the_input_a_unit_step_needs(step_runs):
    assert step_runs["esn+fb"].signals["u_bar"][:, -1000:].mean() == pytest.approx(0.155, abs=0.005)


def test_the_tracking_reference_drives_esn_fb_input_to_a_mean_near_0_24():
    traj = simulate(RunConfig(method="esn+fb", steps=6000), SEEDS)
    assert traj.signals["u_bar"][:, 3000:].mean() == pytest.approx(0.24, abs=0.01)


def test_a_tiny_alpha_makes_esn_diverge_and_the_run_still_finishes():
    cfg = RunConfig(
        method="esn", steps=3000, controller=ControllerConfig(alpha=1e-8, forgetting_factor=0.5)
    )
    traj = simulate(cfg, range(8))
    diverged = traj.seed_table["diverged_at"]
    assert diverged.notna().any()
    for row, k in enumerate(diverged):
        if pd.isna(k):
            assert np.isfinite(traj.signals["y"][row]).all()
        else:
            assert np.isnan(traj.signals["y"][row, int(k) :]).all()
            assert np.isfinite(traj.signals["y"][row, : int(k)]).all()

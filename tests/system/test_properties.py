"""Invariants: determinism, batch invariance, and the fast path equals the general stepper."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from esn_fmu import ControllerConfig, RunConfig, Step, simulate
from esn_fmu.signals import SISO

METHODS = ("esn+fb", "esn", "tesn", "fb")


def assert_same_run(a, b, rows_a=slice(None), rows_b=slice(None), atol=0.0):
    for name in SISO.logged:
        x, y = a.signals[name][rows_a], b.signals[name][rows_b]
        if atol == 0.0:
            np.testing.assert_array_equal(x, y, err_msg=name)
        else:
            np.testing.assert_allclose(x, y, rtol=0, atol=atol, err_msg=name)


@pytest.mark.parametrize("method", METHODS)
def test_the_same_seed_gives_the_same_numbers(method):
    cfg = RunConfig(method=method, steps=300)
    assert_same_run(simulate(cfg, [3, 4]), simulate(cfg, [3, 4]))


def test_different_seeds_give_different_runs():
    traj = simulate(RunConfig(method="esn+fb", steps=100), [0, 1])
    assert not np.array_equal(traj.signals["u"][0], traj.signals["u"][1])


@pytest.mark.parametrize("method", METHODS)
def test_seed_7_alone_equals_seed_7_inside_a_batch_of_64(method):
    cfg = RunConfig(method=method, steps=400)
    alone = simulate(cfg, [7])
    batch = simulate(cfg, range(64), block_steps=97)
    assert_same_run(alone, batch, rows_a=0, rows_b=7)
    assert alone.seed_table.iloc[0].equals(batch.seed_table.iloc[7].rename(0))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(block_steps=st.integers(1, 400), order=st.permutations(list(range(6))))
def test_results_do_not_depend_on_block_length_or_seed_order(block_steps, order):
    cfg = RunConfig(
        method="esn+fb",
        steps=250,
        controller=ControllerConfig(alpha="10**U(-1,1)", k_p="U(0,0.01)"),
    )
    reference = simulate(cfg, range(6), block_steps=1000)
    shuffled = simulate(cfg, order, block_steps=block_steps)
    assert_same_run(reference, shuffled, rows_a=order)


@pytest.mark.parametrize("method", METHODS)
def test_the_fused_kernel_equals_the_general_stepper_on_the_tracking_task(method):
    cfg = RunConfig(method=method, steps=2000)
    fused = simulate(cfg, range(4), engine="fused")
    stepper = simulate(cfg, range(4), engine="stepper")
    # <= 1e-9 would do; every rounding is explicit (esn_fmu.equations), so they are the
    # same bits
    assert_same_run(fused, stepper)


def test_the_fused_kernel_equals_the_general_stepper_across_the_plant_switch():
    from plant_models import builtin_plant_spec

    cfg = RunConfig(
        method="esn+fb", steps=600, plant=builtin_plant_spec("switching", switch_step=300)
    )
    assert_same_run(
        simulate(cfg, range(3), engine="fused"), simulate(cfg, range(3), engine="stepper")
    )


def test_random_hyperparameters_are_drawn_per_seed_within_their_ranges():
    cfg = RunConfig(
        method="esn+fb",
        steps=10,
        controller=ControllerConfig(
            alpha="10**U(-1,1)",
            forgetting_factor="1-10**U(-4,-2)",
            k_p="U(0,0.01)",
            k_d="U(0,1e-4)",
        ),
    )
    table = simulate(cfg, range(200)).seed_table
    assert table["alpha"].between(0.1, 10).all() and table["alpha"].nunique() == 200
    assert table["forgetting_factor"].between(1 - 1e-2, 1 - 1e-4).all()
    assert table["k_p"].between(0, 0.01).all() and table["k_d"].between(0, 1e-4).all()


def test_making_one_hyperparameter_random_leaves_the_others_draws_alone():
    only_alpha = ControllerConfig(alpha="10**U(-1,1)")
    both = ControllerConfig(alpha="10**U(-1,1)", k_p="U(0,0.01)")
    a = simulate(RunConfig(steps=10, controller=only_alpha), range(5)).seed_table
    b = simulate(RunConfig(steps=10, controller=both), range(5)).seed_table
    np.testing.assert_array_equal(a["alpha"], b["alpha"])


def test_every_method_sees_the_same_sensor_noise_for_a_seed():
    ref = Step()
    fb = simulate(RunConfig(method="fb", reference=ref, steps=50), [11])
    esn = simulate(RunConfig(method="esn", reference=ref, steps=50), [11])
    np.testing.assert_allclose(
        fb.signals["y_meas"] - fb.signals["y"],
        esn.signals["y_meas"] - esn.signals["y"],
        rtol=0,
        atol=1e-14,
    )

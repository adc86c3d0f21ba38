"""Commissioning (esn_fmu.commissioning): the experiment it runs, the rules it applies (golden
values by hand), and what a user sees on plants of the classes tool exports bring."""

from __future__ import annotations

import logging
from dataclasses import replace

import numpy as np
import pytest

from esn_fmu import ControllerConfig, FmuPlantConfig, RunConfig, Step, read_manifest, run, simulate
from esn_fmu.commissioning import (
    PROPORTIONAL,
    apply,
    commission,
    commissioned,
    simc_gains,
    step_factor,
)
from esn_fmu.errors import FmuConfigError
from esn_fmu.fmu import FmuPlant
from esn_fmu.identification import PairModel
from esn_fmu.references import reference_region
from esn_fmu.scoring import seed_errors
from esn_fmu.step_test import hold_steps
from plant_models.fmus import build_fmu

COOLER = Step(level=40.0)  # the cooler starts at 70 degC, settles to 50 with its valve shut


def test_simc_gains_for_a_first_order_plus_dead_time_pair_by_hand():
    """k = 2, tau = 10 s, theta = 2 s, h = 1 s: tau_c = max(theta, lag / 2, 2 h) = 6 s,
    K_c = tau / (k (tau_c + theta)) = 0.625, tau_I = min(tau, 4 (tau_c + theta)) = 10 s."""
    k_p, k_d, rule = simc_gains(PairModel(2.0, 10.0, 2.0), 2.0, 1.0)
    assert k_p == pytest.approx(0.625 / 10.0) and k_d == pytest.approx(PROPORTIONAL * 0.625)
    assert rule == "SIMC, first order plus dead time"


def test_simc_gains_for_an_integrating_pair_by_hand():
    """k' = 0.5 /s, theta = 1 s, h = 1 s: its lag theta + 1/k' = 3 s, tau_c = 2 s,
    K_c = 1 / (k' (tau_c + theta)) = 2/3, tau_I = 4 (tau_c + theta) = 12 s."""
    model = PairModel(0.5, 0.0, 1.0, integrating=True)
    k_p, k_d, rule = simc_gains(model, 0.5, 1.0)
    assert k_p == pytest.approx((2 / 3) / 12) and k_d == pytest.approx(PROPORTIONAL * 2 / 3)
    assert rule == "SIMC, integrating process"


def test_an_inverse_response_doubles_the_closed_loop_time_constant():
    plain = simc_gains(PairModel(1.0, 10.0, 4.0), 1.0, 1.0)
    inverse = simc_gains(PairModel(1.0, 10.0, 4.0, inverse_response=True), 1.0, 1.0)
    assert inverse[0] < plain[0] and inverse[2].endswith("detuned for an inverse response")


def test_a_resonance_keeps_the_closed_loop_time_constant_at_half_its_period():
    """k' = 0.5 /s, theta = 0, h = 1 s and a mode ringing every 20 s: tau_c = max(0, 1, 2, 0.5 x
    20) = 10 s, K_c = 1 / (k' tau_c) = 0.2, tau_I = 4 tau_c = 40 s."""
    model = PairModel(0.5, 0.0, 0.0, integrating=True, ringing=20.0)
    k_p, k_d, rule = simc_gains(model, 0.5, 1.0)
    assert k_p == pytest.approx(0.2 / 40) and k_d == pytest.approx(PROPORTIONAL * 0.2)
    assert rule == "SIMC, integrating process, slowed below a resonance"
    assert simc_gains(replace(model, ringing=2.0), 0.5, 1.0)[2] == "SIMC, integrating process"


def test_an_unstable_pair_is_refused_saying_why():
    from esn_fmu.commissioning import choose_settings

    models = ((PairModel(0.05, 0.0, 0.0, integrating=True, unstable=True),),)
    maps = ((np.ones(1), np.zeros(1)), (np.ones(1), np.zeros(1)))
    with pytest.raises(FmuConfigError, match="unstable in open loop.*stabilise it first"):
        choose_settings(models, maps, 1.0)


def test_inputs_are_paired_by_relative_gain_where_each_is_near_one_else_decoupled():
    """Bristol's rule: the quadruple tank's diagonal (1.4), its non-minimum-phase phase's
    off-diagonal would be 1.64 (outside [0.67, 1.5]: a static decoupler), the blend's 0.5 none."""
    from esn_fmu.commissioning import rga_pairing

    assert rga_pairing(np.array([[1.4, -0.4], [-0.4, 1.4]])) == (0, 1)
    assert rga_pairing(np.array([[0.1, 0.9], [0.9, 0.1]])) == (1, 0)
    assert rga_pairing(np.array([[-0.64, 1.64], [1.64, -0.64]])) is None
    assert rga_pairing(np.full((2, 2), 0.5)) is None


def test_the_sample_period_gives_the_slowest_lag_about_three_samples():
    assert step_factor([10.0], 1.0) == 4.0  # 2.5 samples; 2 would give 5
    assert step_factor([1.0, 0.2], 1.0) == 0.5  # the slowest pair decides
    assert step_factor([], 1.0) == 1.0


@pytest.fixture(scope="module")
def cooler():
    config = RunConfig(
        method="esn+fb",
        steps=3000,
        reference=COOLER,
        plant=FmuPlantConfig(path=build_fmu("cooler", 2), commissioning="on"),
    )
    region = reference_region(config)
    plant = FmuPlant(config.fmu, region=region)
    try:
        yield config, commissioned(config, plant, region)
    finally:
        plant.close()


def test_the_cooler_is_found_as_built_despite_its_start_away_from_rest(cooler):
    """gain -0.3 degC/%, tau 40 s, dead time 10 s: its decay from 70 degC is the baseline's, taken
    away from each stepped run."""
    _, done = cooler
    (model,) = done.found.models[0]
    assert model.gain == pytest.approx(-0.3, rel=0.01)
    assert model.time_constant == pytest.approx(40.0, rel=0.05)
    assert model.dead_time == pytest.approx(10.0, abs=2.0)
    # the baseline and the valve's run, then (40 degC needs about a third of the valve, far from
    # its rest, shut) a run at that operating input: two holds to settle and two steps
    hold = hold_steps(3000)
    assert done.found.data.operating is not None
    assert done.found.plant_steps == (1 + 1) * 2 * hold + 4 * hold


def test_a_negative_gain_flips_the_output_map_so_the_loop_closes_the_right_way(cooler):
    config, done = cooler
    settings = done.found.settings
    assert settings.output_sign == (-1.0,) and done.found.normalised_gain[0, 0] > 0
    assert done.config.fmu.output_scale[0] < 0
    assert done.config.controller.k_p == settings.k_p != ControllerConfig().k_p
    assert done.config.fmu.step_size == settings.step_factor * 2.0  # the DefaultExperiment's 2 s


def test_the_commissioned_cooler_reaches_its_step_where_the_papers_gains_never_open_the_valve():
    config = RunConfig(method="esn+fb", steps=3000, reference=COOLER)
    errors = {}
    for mode in ("off", "on"):
        fmu = FmuPlantConfig(path=build_fmu("cooler", 2), commissioning=mode)
        log = simulate(replace(config, plant=fmu), range(4)).to_pandas()
        errors[mode] = seed_errors(log, 3000)["final"].median()
    assert errors["off"] > 20 and errors["on"] < 3  # % of the step


def test_a_setting_the_user_gave_is_kept(cooler):
    config, done = cooler
    mine = replace(
        config,
        controller=replace(config.controller, k_p=0.5),
        plant=replace(config.fmu, step_size=1.0),
    )
    resolved = replace(mine, plant=replace(done.config.fmu, step_size=1.0))
    kept = apply(resolved, done.found, step_size_given=True)
    assert kept.controller.k_p == 0.5 and kept.controller.k_d == done.found.settings.k_d
    assert kept.fmu.step_size == 1.0


def test_a_run_records_and_logs_what_commissioning_chose(tmp_path, esn_logs):
    out = tmp_path / "r"
    fmu = FmuPlantConfig(path=build_fmu("cooler", 2))  # the default: auto
    with esn_logs.at_level(logging.INFO, logger="esn_fmu"):
        run(RunConfig(method="fb", steps=200, reference=COOLER, plant=fmu), [0, 1], out)
    record = read_manifest(out)["commissioning"]
    assert record["models"]["y<-u"]["gain"] < 0 and record["settings"]["output_sign"] == [-1.0]
    assert read_manifest(out)["config"]["controller"]["k_p"] == record["settings"]["k_p"]
    assert any(r.getMessage().startswith("commissioning (") for r in esn_logs.records)


def test_auto_keeps_the_papers_settings_where_an_input_has_no_range_and_says_what_it_needs(
    tmp_path, esn_logs
):
    out = tmp_path / "r"
    fmu = FmuPlantConfig(path=build_fmu("tank", 2))  # its input declares no range
    with esn_logs.at_level(logging.WARNING, logger="esn_fmu"):
        run(RunConfig(method="fb", steps=50, plant=fmu), [0], out)
    assert read_manifest(out)["config"]["controller"]["k_p"] == ControllerConfig().k_p
    assert "--input-min and --input-max" in read_manifest(out)["commissioning"]["skipped"]
    assert any(
        "--commissioning auto: the paper's settings" in r.getMessage() for r in esn_logs.records
    )


def test_on_refuses_an_input_without_a_range_before_anything_is_written(tmp_path):
    fmu = FmuPlantConfig(path=build_fmu("tank", 2), commissioning="on")
    with pytest.raises(
        FmuConfigError, match="its range is open .* give --input-min and --input-max"
    ):
        run(RunConfig(method="fb", steps=50, plant=fmu), [0], tmp_path / "r")
    assert not (tmp_path / "r").exists()


def test_an_output_that_does_not_respond_is_refused_by_name():
    fmu = FmuPlantConfig(
        path=build_fmu("typed_plant", 2),
        parameters={"enabled": False},
        input_min=0.0,
        input_max=1.0,
        commissioning="on",
    )
    plant = FmuPlant(fmu)
    try:
        with pytest.raises(FmuConfigError, match="did not respond|no output responded"):
            commission(plant, 300)
    finally:
        plant.close()


def test_a_ringing_mass_is_flagged_and_tracked_on_what_it_reaches_in_steady_state():
    """The lightly damped mass rings after each step: its lag is how long it rings, and the
    tracking signal (on the normalised range) is mapped onto the +-2.5 m its force reaches, not
    onto the overshoots the first scaling saw."""
    from esn_fmu import TRACKING

    fmu = FmuPlantConfig(path=build_fmu("mass_spring", 2), commissioning="on")
    config = RunConfig(method="esn+fb", steps=3000, reference=TRACKING, plant=fmu)
    plant = FmuPlant(fmu)
    try:
        done = commissioned(config, plant, None)
    finally:
        plant.close()
    (model,) = done.found.models[0]
    assert model.overshoot and model.time_constant > 3 * 0.343  # more than its rise
    ((scale, offset),) = done.found.settings.output_map
    assert (-2.5 * scale + offset, 2.5 * scale + offset) == pytest.approx((0.0, 7.0), abs=0.05)
    np.testing.assert_allclose(done.config.fmu.output_scale, [scale])

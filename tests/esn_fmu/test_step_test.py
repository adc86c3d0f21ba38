"""The step test commissioning runs (esn_fmu.step_test): which inputs it applies, how long it
holds them, and what it measures on a plant whose answer is known."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu.identification import PairModel
from esn_fmu.step_test import (
    ExperimentData,
    experiment_inputs,
    fit_models,
    hold_steps,
    operating_input,
)


def test_each_input_steps_both_ways_around_its_rest_the_others_resting():
    u, levels = experiment_inputs([5.0, 0.0], [(0.0, 10.0), (0.0, 100.0)], hold=3)
    assert u.shape == (3, 6, 2)  # the baseline, then one run per input: linear in the inputs
    assert (u[0] == [5.0, 0.0]).all()
    assert u[1, :, 0].tolist() == [7.0] * 3 + [3.0] * 3 and (u[1, :, 1] == 0.0).all()
    # resting at the bottom of its range: twice up, 20 % of the range each
    assert u[2, :, 1].tolist() == [20.0] * 3 + [40.0] * 3 and (u[2, :, 0] == 5.0).all()
    assert levels == ((5.0, 7.0, 3.0), (0.0, 20.0, 40.0))
    _, top = experiment_inputs([10.0], [(0.0, 10.0)], hold=1)
    assert top == ((10.0, 8.0, 6.0),)  # at the top: twice down


def test_a_hold_is_a_quarter_of_the_run_within_its_bounds():
    assert (hold_steps(20), hold_steps(3000), hold_steps(100_000)) == (100, 750, 2000)


class _FirstOrder:
    """An experiment on y' = (2 u - y) / 5 s, h = 1 s, exact per step, resting at y = 3 (its
    own drift: it starts at 3 with u = 0, so it decays)."""

    def rest(self):
        return np.array([3.0])

    def excite(self, u, what):
        y, out, a = 3.0, [], np.exp(-1.0 / 5.0)
        for value in u[:, 0]:
            y = a * y + (1 - a) * 2.0 * value
            out.append(y)
        return np.array(out)[:, None]


def test_the_models_come_from_the_change_each_input_caused_the_drift_taken_away():
    from esn_fmu.step_test import run_experiment

    data = run_experiment(_FirstOrder(), [5.0], [(0.0, 10.0)], hold=60, step_size=1.0)
    assert isinstance(data, ExperimentData) and data.plant_steps == 2 * 120
    ((model,),) = fit_models(data)
    assert model.gain == pytest.approx(2.0, rel=1e-3) and model.peak_gain == pytest.approx(
        2.0, rel=1e-3
    )
    assert model.time_constant == pytest.approx(5.0, rel=0.1) and model.dead_time < 1.0


def test_a_second_experiment_only_where_the_reference_asks_for_an_input_far_from_rest():
    model = PairModel(gain=2.0, time_constant=5.0, dead_time=0.0)
    assert operating_input(model, 0.0, 0.0, (1.0, 3.0), (0.0, 10.0)) is None  # u = 1 is near
    assert operating_input(model, 0.0, 0.0, (14.0, 16.0), (0.0, 10.0)) == 7.5
    # u = 9.5 is kept a step (20 % of the range) inside it, so both steps fit
    assert operating_input(model, 0.0, 0.0, (18.0, 20.0), (0.0, 10.0)) == 8.0
    assert operating_input(replace_integrating(model), 0.0, 0.0, (14.0, 16.0), (0.0, 10.0)) is None


def replace_integrating(model: PairModel) -> PairModel:
    from dataclasses import replace

    return replace(model, integrating=True)

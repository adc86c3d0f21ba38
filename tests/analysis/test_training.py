"""The RLS's training data (analysis.training): the inputs a run applied and the pairs the RLS
learned from, ``target = ū_{k-δ}`` against the measured window ``ỹ_{k-δ} .. ỹ_{k-1}`` (section 2
of the paper), for TESN's prior phase and the closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.training import applied_inputs, training_pairs
from esn_fmu import ControllerConfig, PriorConfig, RunConfig, read_log, run


@pytest.fixture(scope="module")
def tesn(tmp_path_factory):
    out = tmp_path_factory.mktemp("training") / "tesn"
    config = RunConfig(
        method="tesn", steps=60, controller=ControllerConfig(prior=PriorConfig(steps=40))
    )
    run(config, range(2), out)
    return out


def test_the_applied_inputs_are_the_prior_phase_and_the_closed_loop(tesn):
    data = applied_inputs(tesn)
    assert set(data["phase"]) == {"prior", "closed_loop"}
    assert (data["phase"] == "prior").sum() == 2 * 40 and (
        data["phase"] == "closed_loop"
    ).sum() == 120
    log = read_log(tesn)
    closed = data[data["phase"] == "closed_loop"].sort_values(["seed", "k"])
    np.testing.assert_array_equal(closed["u_bar"], log.sort_values(["seed", "k"])["u_bar"])


def test_each_pair_is_the_input_delta_steps_back_and_the_window_after_it(tesn):
    delta = ControllerConfig().tap_size
    pairs = training_pairs(tesn, phases=("closed_loop",))
    log = read_log(tesn).set_index(["seed", "k"])
    assert len(pairs) == 2 * (60 - delta)
    row = pairs[(pairs["seed"] == 1) & (pairs["k"] == 30)].iloc[0]
    assert row["target"] == log.loc[(1, 30 - delta), "u_bar"]
    for j in range(delta):
        assert row[f"y_window_{j}"] == log.loc[(1, 30 - delta + j), "y_meas"]
    only = training_pairs(tesn, phases=("closed_loop",), steps=(20, 30))
    assert sorted(set(only["k"])) == list(range(20, 30))

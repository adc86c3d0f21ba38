"""A trial's score (esn_fmu.scoring), by hand: each seed's transient and final error in percent of
the region the reference visits from rest, a diverged seed the penalty."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from esn_fmu.scoring import DIVERGED_PENALTY, objective, region_span, seed_errors


def test_the_region_is_what_the_reference_visits_from_rest():
    assert region_span(np.array([2.0, 2.0, 3.0]), rest=0.0) == 3.0
    assert region_span(np.array([1.0, 1.0]), rest=1.0) > 0  # a reference at rest: never 0


def test_a_seed_scores_its_transient_and_final_error_in_percent_of_the_step_from_rest():
    """By hand: rest 0, step to 2, the output at 1.9 after the first step: transient (first 2 of
    10 steps) (100 + 5) / 2 = 52.5 %, final (last 2) 5 %."""
    log = pd.DataFrame({"seed": 0, "k": range(10), "y_ref": 2.0, "y": [0.0] + [1.9] * 9})
    errors = seed_errors(log, 10)
    assert errors.loc[0, "transient"] == pytest.approx(52.5)
    assert errors.loc[0, "final"] == pytest.approx(5.0)
    assert objective(errors) == pytest.approx(57.5)


def test_a_diverged_seed_scores_the_penalty_and_a_wild_one_no_more():
    k = np.arange(10)
    log = pd.concat(
        [
            pd.DataFrame({"seed": 0, "k": k, "y_ref": 1.0, "y": 1.0}),
            pd.DataFrame({"seed": 1, "k": k, "y_ref": 1.0, "y": [0.0] * 5 + [np.nan] * 5}),
            pd.DataFrame({"seed": 2, "k": k, "y_ref": 1.0, "y": 1e6}),
        ]
    )
    errors = seed_errors(log, 10)
    assert errors["diverged"].tolist() == [False, True, False]
    assert objective(errors) == pytest.approx((0.0 + DIVERGED_PENALTY + DIVERGED_PENALTY) / 3)

"""The paper's plants (plant_models.nonlinear): eqs. (Nonlinear 1) and (Nonlinear 2), one step by
hand, and the built-in plants' names and checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant_models import PlantSpecError
from plant_models.nonlinear import (
    NONLINEAR_1,
    NONLINEAR_2,
    NonlinearCoefficients,
    builtin_plant_names,
    builtin_plant_spec,
    nonlinear_transition,
)


def test_nonlinear_1_is_the_papers_equation_one_step_by_hand():
    """2 y_{k+1}^3 = y_k^4 / (5 + y_{k-1}^6) + (7 tanh u)^8, y_k = 0.5, y_{k-1} = 0.2, u = 0.1."""
    rhs = 0.5**4 / (5 + 0.2**6) + (7 * math.tanh(0.1)) ** 8
    got = nonlinear_transition(0.5, 0.2, 0.1, NONLINEAR_1.as_array())
    assert got == pytest.approx((rhs / 2) ** (1 / 3), rel=1e-15)


def test_nonlinear_2_is_the_papers_equation_one_step_by_hand():
    """y_{k+1}^3 = y_k^8 / (7 + y_{k-1}^6) + (9 tanh u)^3."""
    rhs = 1.1**8 / (7 + 0.9**6) + (9 * math.tanh(0.3)) ** 3
    got = nonlinear_transition(1.1, 0.9, 0.3, NONLINEAR_2.as_array())
    assert got == pytest.approx(rhs ** (1 / 3), rel=1e-15)


def test_at_rest_with_no_input_the_plant_stays_at_rest():
    assert nonlinear_transition(0.0, 0.0, 0.0, NONLINEAR_1.as_array()) == 0.0


def test_the_coefficients_travel_as_c_a_b_g_q():
    np.testing.assert_array_equal(NONLINEAR_1.as_array(), [2.0, 4.0, 5.0, 7.0, 8.0])


@pytest.mark.parametrize("bad", [{"c": 0.0}, {"b": -1.0}, {"g": math.inf}])
def test_coefficients_that_make_no_plant_are_refused(bad):
    with pytest.raises(PlantSpecError):
        NonlinearCoefficients(**{**dict(c=2.0, a=4.0, b=5.0, g=7.0, q=8.0), **bad})


def test_the_built_in_plants_are_the_papers_and_the_switch_is_checked():
    names = builtin_plant_names()
    assert {"nonlinear1", "nonlinear2"} <= set(names)
    assert builtin_plant_spec("nonlinear1").before == NONLINEAR_1
    with pytest.raises(PlantSpecError):
        builtin_plant_spec("no_such_plant")

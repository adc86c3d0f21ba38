"""Hyperparameters drawn per seed (esn_fmu.hyper): the paper's random RLS and random P-D tests'
distributions, read from their text form, drawn from uniform numbers, kept in their ranges."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from esn_fmu.errors import ConfigError
from esn_fmu.hyper import (
    HYPER_NAMES,
    LogUniform,
    OneMinusLogUniform,
    Uniform,
    draw_hyper,
    hyper_bounds,
    hyper_to_json,
    parse_hyper,
)


@pytest.mark.parametrize(
    "text, expected",
    [
        ("U(0, 0.01)", Uniform(0.0, 0.01)),
        ("10**U(-1,1)", LogUniform(-1.0, 1.0)),
        ("1 - 10**U(-4,-2)", OneMinusLogUniform(-4.0, -2.0)),
        ("1e-3", 1e-3),
        (5, 5.0),
    ],
)
def test_a_hyperparameter_is_a_number_or_a_distribution_in_its_text_form(text, expected):
    value = parse_hyper(text, name="alpha")
    assert value == expected
    assert parse_hyper(hyper_to_json(value), name="alpha") == value  # the JSON form reads back


def test_the_unit_interval_maps_onto_each_distributions_range():
    q = np.array([0.0, 0.5, 1.0])
    np.testing.assert_allclose(draw_hyper(Uniform(2.0, 4.0), q), [2.0, 3.0, 4.0])
    np.testing.assert_allclose(draw_hyper(LogUniform(-1.0, 1.0), q), [0.1, 1.0, 10.0])
    np.testing.assert_allclose(draw_hyper(OneMinusLogUniform(-3.0, -1.0), q), [0.999, 0.99, 0.9])
    np.testing.assert_array_equal(draw_hyper(0.5, q), [0.5, 0.5, 0.5])


@given(st.floats(-5, 5), st.floats(0.01, 5), st.floats(0, 1))
def test_every_draw_lies_within_the_distributions_bounds(low, width, q):
    dist = LogUniform(low, low + width)
    lo, hi = hyper_bounds(dist)
    value = float(draw_hyper(dist, np.array([q]))[0])
    assert lo * (1 - 1e-12) <= value <= hi * (1 + 1e-12)


@pytest.mark.parametrize(
    "text, message",
    [
        ("U(1, 0)", "low < high"),
        ("10**U(-400, 0)", "exponents must be within"),
        ("N(0, 1)", "expected a number or one of"),
        (True, "expected a number or a distribution"),
    ],
)
def test_a_distribution_that_is_not_one_is_refused_naming_the_hyperparameter(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_hyper(text, name="k_p")


def test_the_drawn_hyperparameters_are_the_papers_four():
    assert HYPER_NAMES == ("alpha", "forgetting_factor", "k_p", "k_d")

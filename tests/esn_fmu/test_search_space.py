"""A tune study's search space (esn_fmu.search_space): what each method has and nothing it
ignores, a range narrowed or refused, a trial's point applied to a config, the given
configuration as trial 0."""

from __future__ import annotations

import pytest

from esn_fmu import ConfigError, LogUniform, RunConfig, Step
from esn_fmu.search_space import SPACE, apply_point, given_values, search_space

SMALL = RunConfig(method="esn+fb", reference=Step(level=1.0), steps=300)


def test_a_narrowed_range_is_searched_and_a_point_applied_to_the_controller():
    space = search_space(SMALL, {"k_p": (1e-4, 1e-2), "alpha": None})
    assert (space["k_p"].low, space["k_p"].high) == (1e-4, 1e-2)
    assert (space["alpha"].low, space["alpha"].high) == (SPACE["alpha"].low, SPACE["alpha"].high)
    tried = apply_point(SMALL, {"k_p": 5e-3, "alpha": 2.0}, space, 1.0)
    assert (tried.controller.k_p, tried.controller.alpha) == (5e-3, 2.0)
    assert tried.controller.k_d == SMALL.controller.k_d  # the rest as given


def test_the_configuration_as_given_is_the_first_point_and_a_distribution_is_none():
    space = search_space(SMALL, {"k_p": None})
    (value,) = given_values(SMALL, space).values()
    assert value == pytest.approx(space["k_p"].drawn(SMALL.controller.k_p))
    drawn = RunConfig(
        method="esn+fb", steps=300, controller=SMALL.controller.__class__(k_p=LogUniform(-4, -2))
    )
    assert given_values(drawn, space) is None


def test_an_unknown_or_an_empty_search_is_refused():
    with pytest.raises(ConfigError, match="unknown parameter 'gain'"):
        search_space(SMALL, {"gain": None})
    with pytest.raises(ConfigError, match="nothing to search"):
        search_space(SMALL, {})


def test_the_default_space_is_the_issues_list_and_the_sample_period_only_for_an_fmu(tmp_path):
    from esn_fmu import FmuPlantConfig
    from plant_models.fmus import build_fmu

    assert set(search_space(SMALL)) == {
        "k_p",
        "k_d",
        "alpha",
        "forgetting_factor",
        "leak_rate",
        "spectral_radius",
    }
    fmu = RunConfig(plant=FmuPlantConfig(path=build_fmu("room_heater", 2)))
    assert "step_factor" in search_space(fmu)
    assert SPACE["forgetting_factor"].low < SPACE["forgetting_factor"].high < 1

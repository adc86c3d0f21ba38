"""Every plant follows the plant protocol; the built-in plants are the paper's equations."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu import BuiltinPlant, builtin_plant_spec, check_plant
from esn_fmu.plants import PlantCheckError
from plant_models import NONLINEAR_1, NONLINEAR_2, builtin_plant_names, nonlinear_transition


@pytest.mark.parametrize("name", builtin_plant_names())
def test_check_plant_passes_for_every_built_in_plant(name):
    check_plant(BuiltinPlant(builtin_plant_spec(name, **({"switch_step": 5} if name == "switching" else {}))))


def test_the_switching_plant_is_nonlinear_1_before_the_switch_and_nonlinear_2_from_it():
    plant = BuiltinPlant(builtin_plant_spec("switching", switch_step=3))
    plant.reset(seeds=np.arange(1))
    u = np.array([0.2])
    ys, y, y_prev = [], 0.0, 0.0
    for k in range(6):
        ys.append(plant.step(u)[0])
        coeffs = NONLINEAR_1 if k < 3 else NONLINEAR_2
        y, y_prev = nonlinear_transition(y, y_prev, 0.2, coeffs.as_array()), y
        assert ys[-1] == y


class _LeakyPlant:
    """A plant whose seeds are coupled: seed 0 sees the mean input."""

    def reset(self, *, seeds):
        self.n = len(seeds)
        return np.zeros(self.n)

    def step(self, u_bar):
        return np.full(self.n, float(np.mean(u_bar)))

    def close(self):
        pass


class _WrongShapePlant(_LeakyPlant):
    def step(self, u_bar):
        return np.zeros((self.n, 1))


@pytest.mark.parametrize(("plant", "message"), [(_LeakyPlant(), "other seeds"), (_WrongShapePlant(), "shape")])
def test_check_plant_catches_plants_that_break_the_protocol(plant, message):
    with pytest.raises(PlantCheckError, match=message):
        check_plant(plant)

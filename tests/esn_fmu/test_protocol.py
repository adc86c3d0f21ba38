"""The plant protocol (esn_fmu.protocol): every member the core calls, and the defaults a plant
of one's own gets from PlantBase."""

from __future__ import annotations

import typing

import numpy as np
import pytest

from esn_fmu.protocol import F_SAT, PLANT_MEMBERS, Plant, PlantBase, missing_members
from esn_fmu.scaling import IDENTITY
from esn_fmu.signals import SISO


class Integrator(PlantBase):
    """y_{k+1} = y_k + 0.1 ū_k: reset, step and close are all a plant must write."""

    def reset(self, *, seeds):
        self.y = np.zeros((len(seeds), 1))
        return self.y.copy()

    def step(self, u_bar):
        self.y = self.y + 0.1 * np.asarray(u_bar)
        return self.y.copy()

    def close(self):
        pass


def test_the_members_list_is_the_protocols_own():
    declared = {
        name for name in dir(Plant) if not name.startswith("_") and name not in dir(typing.Protocol)
    } | set(getattr(Plant, "__annotations__", {}))
    assert set(PLANT_MEMBERS) == declared


def test_a_plant_of_ones_own_needs_reset_step_and_close_only():
    plant = Integrator()
    assert missing_members(plant) == []
    assert missing_members(object()) == list(PLANT_MEMBERS)
    assert plant.describe() == {"class": f"{__name__}.Integrator"}
    assert plant.signals() == SISO and F_SAT == (0.0, float("inf"))
    low, high = plant.actuator_range()  # f_sat for each of the m inputs
    assert low.tolist() == [0.0] and high.tolist() == [float("inf")]
    assert plant.scaling() == IDENTITY and plant.compiled_step() is None
    assert plant.record_schema == {} and plant.recorded() == {} and plant.seed_columns() == {}
    assert plant.state() is None and plant.check_batch_size(10**6) is None
    assert plant.reset(seeds=np.arange(2)).tolist() == [[0.0], [0.0]]  # (n_seeds, p)
    assert plant.step(np.array([[1.0], [2.0]])).tolist() == [[0.1], [0.2]]  # ū (n_seeds, m)


def test_batch_rows_takes_the_one_shape_and_names_any_other():
    from esn_fmu.errors import ConfigError
    from esn_fmu.protocol import batch_rows

    rows = batch_rows([[1], [2]], (2, 1), "y")
    assert rows.dtype == np.float64 and rows.tolist() == [[1.0], [2.0]]
    with pytest.raises(ConfigError, match=r"y of shape \(2,\), expected \(2, 1\): .*batch first"):
        batch_rows([1.0, 2.0], (2, 1), "y")  # one value per seed is not a column per output

"""Recorded variables (esn_fmu.fmu.records): grouped by type, read with one call per group,
instance and step, in the order the config names them; what cannot be recorded refused."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu.errors import FmuConfigError
from esn_fmu.fmu import FmuPlant, FmuPlantConfig
from esn_fmu.fmu.records import RecordedVariables
from plant_models.fmus import build_fmu
from fmu_files import opened


def test_variables_of_one_type_are_one_group_and_come_out_in_the_configs_order():
    with opened("typed_plant", 3, binding=True) as (archive, binding):
        order = ("label_length", "positive", "count", "label")
        records = RecordedVariables(archive, order, binding)
        kinds = sorted(g.kind for g in records.groups)
        assert kinds == ["Boolean", "Int32", "String"]
        assert [g.names for g in records.groups if g.kind == "Int32"] == [["label_length", "count"]]
        assert list(records.schema) == list(order)
        assert records.schema["count"] == np.int32 and records.schema["label"] is object
        assert records.strings and records.numeric.nbytes == 4 + 4 + 1


def test_a_plant_records_each_instances_values_after_every_step():
    config = FmuPlantConfig(path=build_fmu("typed_plant", 3), record=("count", "label"))
    plant = FmuPlant(config)
    try:
        plant.reset(seeds=np.arange(3))
        first = plant.recorded()
        plant.step(np.full((3, 1), 0.5))
        second = plant.recorded()
    finally:
        plant.close()
    assert list(first) == ["count", "label"] and first["count"].shape == (3,)
    assert (second["count"] == first["count"] + 1).all()  # the FMU counts its steps
    assert second["label"].tolist() == ["plant"] * 3


def test_an_array_must_be_recorded_element_by_element():
    with opened("faulty", 3, binding=True) as (archive, binding):
        with pytest.raises(FmuConfigError, match="record its elements by name \\(u\\[0\\]"):
            RecordedVariables(archive, ("u",), binding)
        records = RecordedVariables(archive, ("u[1]", "u[0]"), binding)
        (group,) = records.groups
        assert group.vrs == [archive.variables["u"].valueReference] and group.picks == [1, 0]

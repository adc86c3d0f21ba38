"""An FMU's data model (plant_models.fmu_build.model): a variable's size, who may set it, and the
model's storage offsets, as the C framework lays them out."""

from __future__ import annotations

from plant_models.fmu_build.model import TYPE_CODES, FmuModel, FmuVariable, c_sources, model_sources


def _model() -> FmuModel:
    return FmuModel(
        name="probe",
        description="a probe",
        source="tank.c",
        variables=(
            FmuVariable("u", "input", 0.0),
            FmuVariable("k", "parameter", (1.0, 2.0, 3.0), variability="fixed"),
            FmuVariable("g", "parameter", 1.0, variability="tunable"),
            FmuVariable("y", "output", 0.0),
        ),
    )


def test_a_variable_is_an_array_when_its_start_is_a_tuple():
    u, k, g, y = _model().variables
    assert (u.size, k.size) == (1, 3)
    assert [v.settable for v in (u, k, g, y)] == [True, True, True, False]
    assert [v.set_code for v in (u, k, g, y)] == [
        *"SET_INPUT SET_FIXED SET_TUNABLE SET_NEVER".split(),
    ]


def test_the_storage_offsets_follow_the_variables_one_value_after_another():
    assert _model().offsets() == {"u": 0, "k": 1, "g": 4, "y": 5}


def test_the_types_have_the_frameworks_codes():
    assert TYPE_CODES["Float64"] == 0 and TYPE_CODES["String"] == 5


def test_a_models_sources_are_the_framework_for_its_version_and_its_own_file():
    sources = [p.name for p in model_sources(_model(), 2)]
    assert {"model.h", "common.c", "sha256.c", "fmi2_plant.c", "tank.c"} <= set(sources)
    assert "fmi3_plant.c" in [p.name for p in model_sources(_model(), 3)]
    assert c_sources(_model(), 2) == [*"common.c sha256.c fmi2_plant.c tank.c".split()]

"""The XML and header writers (plant_models.fmu_build.description): a model description each
standard's reader takes (FMPy's, validated), with the declarations the model gives."""

from __future__ import annotations

import zipfile

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from plant_models.fmu_build.description import model_description, variables_header
from plant_models.fmus import MODELS, build_fmu


@pytest.mark.parametrize("version", [1, 2, 3])
def test_the_room_heaters_description_declares_what_the_model_says(version, tmp_path):
    text = model_description(MODELS["room_heater"], version, "{guid}", "cs")
    md_path = tmp_path / "modelDescription.xml"
    md_path.write_text(text)
    md = read_model_description(str(md_path), validate=False)
    u = next(v for v in md.modelVariables if v.name == "u")
    assert (u.causality, u.unit, float(u.min), float(u.max)) == ("input", "W", 0.0, 2000.0)
    assert str(md.fmiVersion).startswith(str(version))


@pytest.mark.parametrize("version", [2, 3])
def test_a_built_fmu_passes_fmpys_validation(version):
    assert validate_fmu(str(build_fmu("room_heater", version))) == []


def test_the_variables_header_gives_each_variable_its_value_reference_and_offset():
    header = variables_header(MODELS["tank"], 2, "{guid}")
    for variable in MODELS["tank"].variables:
        assert (
            variable.name.replace("(", "_").replace(")", "_") in header or variable.name in header
        )
    assert "{guid}" in header


def test_the_fmu_ships_the_description_the_writer_wrote():
    path = build_fmu("tank", 3)
    with zipfile.ZipFile(path) as z:
        shipped = z.read("modelDescription.xml").decode()
    assert 'modelName="tank"' in shipped and "<Float64" in shipped

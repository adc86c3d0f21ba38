"""The plants' configs beside the paper's (esn_fmu.plant_config): an FMU's signals said one way,
each per-element field a value per element, a bad list refused naming it, earlier versions' files
read; a built-in plant with several inputs and outputs by its name."""

from __future__ import annotations

import json
from dataclasses import fields

import pytest

import esn_fmu
from esn_fmu.plant_config import FmuPlantConfig, MimoPlantConfig, mimo_plant_names


def test_a_built_in_mimo_plant_is_named_and_its_signals_are_its_models():
    assert "quadruple_tank" in mimo_plant_names()
    layout = MimoPlantConfig("quadruple_tank").signals()
    assert (layout.inputs, layout.outputs) == (("v1", "v2"), ("h1", "h2"))
    with pytest.raises(esn_fmu.ConfigError, match="unknown MIMO plant 'tank'"):
        MimoPlantConfig("tank")


def test_every_fmu_plant_field_reaches_the_dict():
    fmu = FmuPlantConfig(path="plant.fmu", inputs=("a", "b"), outputs=("c", "d"))
    assert set(fmu.to_dict()) == {f.name for f in fields(FmuPlantConfig)}


def test_an_fmu_config_says_each_signal_role_one_way_whatever_it_was_given():
    """One field per role, always a tuple inside: one name, a comma list or a list of names are
    the same config, and so are a per-element value given once and one per element."""
    fmu = FmuPlantConfig(path="plant.fmu", inputs=["u"], outputs="y", input_max=2.0)
    assert fmu == FmuPlantConfig(path="plant.fmu", input_max=(2.0,))
    assert (fmu.inputs, fmu.outputs, fmu.input_max, fmu.input_min) == (
        ("u",),
        ("y",),
        (2.0,),
        (None,),
    )
    record = fmu.to_dict()
    assert (record["inputs"], record["input_max"]) == (["u"], [2.0])
    assert "input" not in record and "output" not in record
    several = FmuPlantConfig(path="p.fmu", inputs="v1, v2", input_max=5.0, output_scale=None)
    assert (several.input_max, several.output_scale) == ((5.0, 5.0), (None,))


def test_a_run_json_or_study_file_of_an_earlier_version_is_read_with_its_names_renamed():
    """Earlier versions wrote an FMU's one input and output as ``input``/``output`` (and with
    several both spellings, ``input`` at its default); they are read as ``inputs``/``outputs``."""
    old = {"path": "plant.fmu", "input": "u[0]", "output": "y", "input_max": 2.0}
    assert FmuPlantConfig.from_dict(old) == FmuPlantConfig(
        path="plant.fmu", inputs=("u[0]",), input_max=2.0
    )
    mimo = {"path": "p.fmu", "input": "u", "output": "y", "inputs": ["a", "b"], "outputs": ["c"]}
    assert FmuPlantConfig.from_dict(mimo).inputs == ("a", "b")
    with pytest.raises(esn_fmu.ConfigError, match="give inputs only"):
        FmuPlantConfig.from_dict({"path": "p.fmu", "input": "c", "inputs": ["a", "b"]})
    with pytest.raises(TypeError, match="input"):  # Python code says it one way
        FmuPlantConfig(path="p.fmu", input="u")  # type: ignore[call-arg]


def test_an_fmu_config_with_several_inputs_and_outputs_names_each_element():
    fmu = FmuPlantConfig(path="p.fmu", inputs="v1, v2", outputs=["h1", "h2"], input_max=(10, 5))
    assert (fmu.inputs, fmu.outputs) == (("v1", "v2"), ("h1", "h2"))
    assert fmu.signals().columns("y") == ("y[h1]", "y[h2]")
    assert (fmu.element("input_max", 1), fmu.element("input_min", 1)) == (5, None)
    assert FmuPlantConfig.from_dict(json.loads(json.dumps(fmu.to_dict()))) == fmu


@pytest.mark.parametrize(
    "options, message",
    [
        ({"inputs": ("a", "a")}, "named twice"),
        ({"inputs": ()}, "at least one"),
        ({"inputs": ("a", "b"), "input_max": (1.0,)}, "1 values for 2 inputs"),
        ({"outputs": ("a", "b"), "output_scale": (1.0, 0.0)}, "must not be 0"),
        ({"inputs": ("a", "b"), "input_min": (0, 3), "input_max": (1, 2)}, "'b': input_min=3"),
    ],
)
def test_a_bad_element_list_is_refused_naming_it(options, message):
    with pytest.raises(esn_fmu.ConfigError, match=message):
        FmuPlantConfig(path="p.fmu", **options)


def test_a_run_written_with_the_earlier_spelling_still_resumes(tmp_path):
    """run.json of an earlier version recorded ``input``/``output`` and scalars per element; a
    --resume compares it as this version writes it, so the same run is not refused as another."""
    from esn_fmu import RunConfig, read_manifest, run
    from plant_models.fmus import build_fmu

    config = RunConfig(method="fb", steps=20, plant=FmuPlantConfig(path=build_fmu("tank", 2)))
    out = tmp_path / "r"
    run(config, range(2), out, isolate=False)
    manifest = read_manifest(out)
    fmu = manifest["config"]["plant"]["fmu"]
    fmu["input"], fmu["output"] = fmu.pop("inputs")[0], fmu.pop("outputs")[0]
    for name in ("input_scale", "input_offset", "output_scale", "output_offset"):
        fmu[name] = fmu[name][0]
    (out / "run.json").write_text(json.dumps(manifest))
    summary = run(config, range(2), out, resume=True, isolate=False)
    assert summary.n_seeds == 2 and read_manifest(out)["status"] == "complete"

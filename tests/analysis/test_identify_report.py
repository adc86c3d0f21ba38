"""``esn-fmu identify`` and ``esn-fmu plot`` as a user calls them (analysis.identify_report,
analysis.figures.plot_run): what they write, and that the study file identify writes runs."""

from __future__ import annotations

import json

import pytest
from PIL import Image

from analysis.identify_report import FIGURE, MODEL, STUDY, plot_experiment, write_identification
from esn_fmu import FmuPlantConfig, RunConfig, Step, read_manifest
from esn_fmu.commissioning import commission_run
from plant_models.fmus import build_fmu
from processes import refused


@pytest.mark.slow
def test_identify_writes_the_model_the_study_file_and_the_figure(run_cli, tmp_path):
    fmu = build_fmu("cooler", 2)
    result = run_cli(f"identify --fmu {fmu} --reference step --step-level 40 --steps 400 --out id")
    assert result.returncode == 0, result.stderr
    assert "commissioning (" in result.stdout and "output map of y flipped" in result.stdout
    model = json.loads((tmp_path / "id" / MODEL).read_text())
    assert model["models"]["y<-u"]["gain"] == pytest.approx(-0.3, rel=0.03)
    assert model["command"].startswith("esn-fmu identify --fmu")
    study = (tmp_path / "id" / STUDY).read_text()
    assert 'commissioning = "off"' in study and f"k_p = {model['settings']['k_p']!r}" in study
    assert Image.open(tmp_path / "id" / FIGURE).size[0] > 400
    ran = run_cli("run --config id/study.toml --seeds 2 --out r --quiet")
    assert ran.returncode == 0, ran.stderr
    manifest = read_manifest(tmp_path / "r")
    assert manifest["config"]["controller"]["k_p"] == model["settings"]["k_p"]
    assert "commissioning" not in manifest  # the settings are in the study file: not run again


@pytest.mark.slow
def test_identify_refuses_without_an_fmu_and_an_existing_out_writing_nothing(run_cli, tmp_path):
    refused(run_cli("identify --out id"), "identify commissions an FMU plant: give --fmu")
    assert not (tmp_path / "id").exists()
    (tmp_path / "id").mkdir()
    (tmp_path / "id" / "mine.txt").write_text("mine")
    fmu = build_fmu("cooler", 2)
    refused(run_cli(f"identify --fmu {fmu} --out id"), "already exists; pass --overwrite")
    assert [p.name for p in (tmp_path / "id").iterdir()] == ["mine.txt"]


@pytest.mark.slow
def test_plot_draws_a_run_and_refuses_to_overwrite_a_file(run_cli, tmp_path):
    fmu = build_fmu("cooler", 2)
    assert (
        run_cli(f"run --fmu {fmu} --step-level 40 --steps 200 --seeds 3 --out r --quiet").returncode
        == 0
    )
    result = run_cli("plot r --out r.png")
    assert result.returncode == 0, result.stderr
    assert Image.open(tmp_path / "r.png").size[1] > 300
    refused(run_cli("plot r --out r.png"), "already exists; pass --overwrite")
    refused(run_cli("plot r --out r.pdf"), "plot writes a PNG")


def test_the_experiment_figure_draws_every_run_of_a_two_input_plant(tmp_path):
    fmu = FmuPlantConfig(
        path=build_fmu("quadruple_tank", 2), inputs=("v1", "v2"), outputs=("h1", "h2")
    )
    done = commission_run(RunConfig(reference=Step(level=(14.0, 11.0)), steps=400, plant=fmu))
    assert done.found.settings.gain_p is not None  # a static decoupler
    plot_experiment(done.found, tmp_path / "e.png")
    width, height = Image.open(tmp_path / "e.png").size
    assert width > height  # a column per input, a row per output and one for the inputs
    written = write_identification(done, [0, 1], tmp_path / "out", "esn-fmu identify ...")
    assert [p.name for p in written] == [MODEL, STUDY, FIGURE]

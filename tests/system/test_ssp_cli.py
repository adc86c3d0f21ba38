"""An SSP system through the CLI, as a user runs one: ``inspect`` shows its connectors,
components and connections; ``run --fmu SYSTEM.ssp`` controls it, records a component's
connector by its dotted name and says in run.json which files it ran; a bad system is refused
in one line with nothing written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from esn_fmu import read_log
from plant_models.ssp import build_ssp
from processes import refused

RUN = (
    "run --fmu {path} --input command --output level --reference step --step-level 1 "
    "--seeds 2 --steps 300 --out r"
)


def test_inspect_shows_the_systems_connectors_components_and_connections(run_cli):
    result = run_cli(f"inspect {build_ssp('valve_tank')} --input command --output level")
    assert result.returncode == 0, result.stderr
    for line in (
        "valve_tank.ssp: SSP 1.0 system 'valve_tank', 2 components",
        "command          start=0.0 unit=% min=0.0 max=100.0",
        "tank             resources/tank.fmu (FMI 2.0, co-simulation; esn-fmu) parameters: "
        "area=0.5",
        "valve.y -> tank.u  (x 0.277778 + 0)",
        "actuator limits: command in [0, 100] %",
    ):
        assert line in result.stdout, result.stdout


@pytest.mark.slow
def test_run_controls_a_system_records_a_components_connector_and_names_every_file(
    run_cli, tmp_path
):
    path = build_ssp("valve_tank")
    result = run_cli(RUN.format(path=path), "--record", "valve.y")
    assert result.returncode == 0, result.stderr
    manifest = json.loads((tmp_path / "r" / "run.json").read_text())
    provenance = manifest["fmu_provenance"]
    assert provenance["file"] == "valve_tank.ssp" and len(provenance["sha256"]) == 64
    assert set(provenance["components"]) == {"valve", "tank"}
    assert provenance["components"]["tank"]["source"] == "resources/tank.fmu"
    log = read_log(tmp_path / "r")
    assert {"y", "u_bar", "valve.y"} <= set(log.columns)
    assert np.isfinite(log["y"]).all() and log["valve.y"].max() > 0  # the valve opened


@pytest.mark.parametrize(
    "given, says",
    [
        ("--input u", "valve_tank.ssp has no variable 'u' for the input; its inputs: command"),
        ("--input command --record tank.h2", "no variable 'h2' for the recorded variable"),
        (
            "--input command --param tnk.area=2",
            "the parameter 'tnk.area' names no component's variable: name it element.variable",
        ),
    ],
)
def test_a_run_naming_what_the_system_lacks_is_refused_writing_nothing(
    run_cli, tmp_path, given, says
):
    line = RUN.format(path=build_ssp("valve_tank")).replace("--input command", given)
    refused(run_cli(line), says)
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_a_controller_trained_on_a_system_exports_with_the_systems_units(run_cli, tmp_path):
    from fmpy import read_model_description

    assert run_cli(RUN.format(path=build_ssp("valve_tank"))).returncode == 0
    result = run_cli("export-controller --from r --seed 1 --out controller.fmu")
    assert result.returncode == 0, result.stderr
    md = read_model_description(str(tmp_path / "controller.fmu"))
    units = {v.name: v.unit for v in md.modelVariables if v.causality in ("input", "output")}
    assert units["y"] == "m" and units["u"] == "%"  # the level and the valve's command


@pytest.mark.slow
def test_a_system_ships_to_dask_workers_as_bytes_and_gives_the_same_rows(tmp_path):
    """The .ssp travels to each worker as bytes (no shared disk assumed), lands there under its
    own name and runs as a system: the rows equal the in-process run's."""
    import pandas as pd
    from distributed import Client, LocalCluster

    from esn_fmu import FmuPlantConfig, RunConfig, Step, run

    plant = FmuPlantConfig(path=build_ssp("valve_tank"), inputs="command", outputs="level")
    config = RunConfig(method="esn+fb", plant=plant, reference=Step(level=1.0), steps=200)
    run(config, range(4), tmp_path / "here", chunk_size=2, isolate=False)
    with (
        LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        Client(cluster) as client,
    ):
        run(config, range(4), tmp_path / "dask", chunk_size=2, executor=client.get_executor())
    pd.testing.assert_frame_equal(read_log(tmp_path / "dask"), read_log(tmp_path / "here"))

"""Plants in engineering units (issue 22): what the model description declares is shown to the user."""

from __future__ import annotations

import zipfile

import pytest

from plant_models.fmus import build_fmu


def _tank_declaring(tmp_path, variable: str, attributes: str, name: str = "declared.fmu"):
    """The tank FMU whose ``variable`` declares ``attributes`` (unit, min, max, nominal) on its Real element."""
    with zipfile.ZipFile(build_fmu("tank", 2)) as z:
        items = {n: z.read(n) for n in z.namelist()}
    md = items["modelDescription.xml"].decode()
    at = md.index("<Real", md.index(f'name="{variable}"'))
    items["modelDescription.xml"] = (md[:at] + f"<Real {attributes}" + md[at + 5:]).encode()
    out = tmp_path / name
    with zipfile.ZipFile(out, "w") as z:
        for n, data in items.items():
            z.writestr(n, data)
    return out


def _with_declared_input(tmp_path):
    return _tank_declaring(tmp_path, "u", 'unit="W" min="0" max="2000" nominal="500"', "heater.fmu")


def test_inspect_shows_each_variables_unit_min_max_and_nominal(run_cli, tmp_path):
    result = run_cli("inspect", str(_with_declared_input(tmp_path)))
    assert result.returncode == 0, result.stderr
    (line,) = [line for line in result.stdout.splitlines() if line.strip().startswith("u ")]
    assert "unit=W min=0 max=2000 nominal=500" in line
    (output,) = [line for line in result.stdout.splitlines() if line.strip().startswith("y ")]
    assert "unit=" not in output and "min=" not in output  # nothing declared, nothing shown


def _with_input_range(tmp_path, low, high):
    return _tank_declaring(tmp_path, "u", f'min="{low}" max="{high}"', "limited.fmu")


def test_the_actuator_range_is_the_inputs_declared_min_and_max_and_run_json_records_it(tmp_path):
    """A tank whose pump declares 0..0.3 cannot get the 0.5 a unit level needs: ū is clipped at 0.3."""
    from esn_fmu import FmuPlantConfig, RunConfig, Step, read_log, read_manifest, run

    plant = FmuPlantConfig(path=_with_input_range(tmp_path, 0, 0.3), step_size=0.1)
    run(RunConfig(method="esn+fb", plant=plant, reference=Step(level=1.0), steps=400), range(3), tmp_path / "r")
    log = read_log(tmp_path / "r")
    assert log["u_bar"].max() == 0.3 and log["u_bar"].min() >= 0.0
    assert (log["u"] > 0.3).any()  # the controller asked for more than the actuator gives
    fmu = read_manifest(tmp_path / "r")["config"]["plant"]["fmu"]
    assert (fmu["input_min"], fmu["input_max"]) == (0.0, 0.3)


def test_the_command_line_overrides_the_declared_range_and_refuses_an_empty_one(run_cli, tmp_path):
    fmu = _with_input_range(tmp_path, 0, 0.3)
    result = run_cli("run", "--fmu", str(fmu), "--input-max", "0.2", "--method", "esn+fb", "--reference", "step",
                     "--steps", "300", "--seeds", "2", "--out", "r")
    assert result.returncode == 0, result.stderr
    from esn_fmu import read_log

    assert read_log(tmp_path / "r")["u_bar"].max() == 0.2
    bad = run_cli("run", "--fmu", str(fmu), "--input-min", "0.5", "--input-max", "0.2", "--out", "b")
    assert bad.returncode == 2 and "input 'u': input_min=0.5 must be below input_max=0.2" in bad.stderr
    assert not (tmp_path / "b").exists()


def test_a_declared_range_that_is_empty_is_refused_naming_the_input(run_cli, tmp_path):
    result = run_cli("run", "--fmu", str(_with_input_range(tmp_path, 1, 0.5)), "--steps", "20", "--seeds", "1",
                     "--out", "r")
    assert result.returncode == 2 and "input 'u'" in result.stderr and "Traceback" not in result.stderr


def test_an_input_without_a_declared_range_keeps_the_papers_f_sat():
    from esn_fmu import FmuPlant, FmuPlantConfig

    plant = FmuPlant(FmuPlantConfig(path=build_fmu("nonlinear_plant", 2)))
    try:
        assert plant.actuator_range() == (0.0, float("inf"))
    finally:
        plant.close()


@pytest.mark.parametrize(("kwargs", "expected"), [
    ({"input_min": -24.0, "input_max": 24.0, "scaling": "none"}, (-24.0, 24.0)),  # a bipolar motor voltage
    ({"input_min": -24.0, "input_max": 24.0}, (0.0, 1.0)),  # declared scaling: the range onto [0, 1]
    ({"input_min": -24.0, "input_max": 24.0, "input_scale": 96.0}, (0.0, 0.5)),  # the offset still from the range
    ({"input_min": 0.0, "input_max": 2000.0, "input_scale": 1000.0}, (0.0, 2.0)),  # watts, ū in kW
    ({"input_min": 0.0, "input_max": 10.0, "input_scale": -2.0, "input_offset": 10.0}, (0.0, 5.0)),
    ({"input_max": 2000.0}, (-float("inf"), 2000.0)),
])
def test_the_range_of_u_bar_is_the_actuators_range_in_the_controllers_units(kwargs, expected):
    from esn_fmu import FmuPlantConfig

    assert FmuPlantConfig(path="p.fmu", **kwargs).actuator_range() == expected


def _with_output_range(tmp_path, low, high):
    return _tank_declaring(tmp_path, "y", f'unit="m" min="{low}" max="{high}"', "ranged.fmu")


def test_a_reference_outside_the_outputs_declared_range_is_warned_about(tmp_path, esn_logs):
    from esn_fmu import FmuPlantConfig, RunConfig, Step, run

    plant = FmuPlantConfig(path=_with_output_range(tmp_path, 0, 2), step_size=0.1)
    run(RunConfig(method="fb", plant=plant, reference=Step(level=3.0), steps=30), range(1), tmp_path / "r")
    assert "the reference leaves the declared range [0, 2] of the output 'y'" in esn_logs.text
    esn_logs.clear()
    run(RunConfig(method="fb", plant=plant, reference=Step(level=1.5), steps=30), range(1), tmp_path / "ok")
    assert "declared range" not in esn_logs.text

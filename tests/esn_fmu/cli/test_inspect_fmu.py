"""esn-fmu inspect (esn_fmu.cli.inspect_fmu): an FMU's interfaces and variables with what they
declare, and the limits and maps a run would use, per element."""

from __future__ import annotations


import pytest

from fmu_files import tank_declaring
from plant_models.fmus import build_fmu


def _with_declared_input(tmp_path):
    return tank_declaring(tmp_path, "u", 'unit="W" min="0" max="2000" nominal="500"', "heater.fmu")


@pytest.mark.slow
def test_inspect_shows_what_a_mimo_run_would_use_per_element(run_cli):
    result = run_cli(
        f"inspect {build_fmu('two_zone', 3)} --input P1,P2 --output T1 --output T2 "
        "--reference step --step-level 300,296"
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "a run (--input P1 --input P2 --output T1 --output T2 --scaling visited)" in out
    assert "actuator limits: P2 in [0, 2000] W (u_bar[P2] in [0, 1])" in out
    assert "y[T2] = " in out and "widened to" in out


def test_inspect_shows_each_variables_unit_min_max_and_nominal(run_cli, tmp_path):
    result = run_cli(f"inspect {_with_declared_input(tmp_path)}")
    assert result.returncode == 0, result.stderr
    (line,) = [line for line in result.stdout.splitlines() if line.strip().startswith("u ")]
    assert "unit=W min=0 max=2000 nominal=500" in line
    (output,) = [line for line in result.stdout.splitlines() if line.strip().startswith("y ")]
    assert "unit=" not in output and "min=" not in output  # nothing declared, nothing shown


@pytest.mark.slow
def test_inspect_shows_the_limits_and_scaling_a_run_would_use(run_cli):
    result = run_cli(f"inspect {build_fmu('room_heater', 2)} --step-level 298.15")
    assert result.returncode == 0, result.stderr
    assert "actuator limits: u in [0, 2000] W (u_bar in [0, 1])" in result.stdout
    assert (
        "scaling (from the region the reference visits, [293.15, 298.15], widened to [285.65, "
        "305.65]): u = 2000 * u_bar + 0; y = 0.35 * y + -99.9775" in result.stdout
    )
    assert "sensor noise std 0.01 is 0.0286 K" in result.stdout


@pytest.mark.slow
def test_inspect_lists_interfaces_inputs_outputs_and_parameters(run_cli):
    result = run_cli(f"inspect {build_fmu('tank', 3)}")
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "FMI 3.0" in out and "co-simulation, model exchange" in out
    for line in ("inputs (1):", "outputs (1):", "parameters (4):"):
        assert line in out
    assert "k_out" in out and "variability=tunable" in out and "start=0.5" in out


def test_inspect_in_process_prints_the_fmu_and_what_a_run_would_use(capsys):
    from esn_fmu.cli import make_parser
    from esn_fmu.cli.inspect_fmu import main

    args = make_parser().parse_args(["inspect", str(build_fmu("room_heater", 2))])
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "room_heater-fmi2.fmu: FMI 2.0" in out
    assert "actuator limits: u in [0, 2000] W (u_bar in [0, 1])" in out


def test_inspect_says_why_a_run_cannot_start_and_still_exits_0(capsys):
    from esn_fmu.cli import make_parser
    from esn_fmu.cli.inspect_fmu import main

    args = make_parser().parse_args(
        ["inspect", str(build_fmu("room_heater", 2)), "--input", "C_th"]
    )
    assert main(args) == 0
    assert "a run with --input C_th --output y cannot start" in capsys.readouterr().out

"""Plants in engineering units (esn_fmu.scaling): what the model description declares is shown to
the user, and the controller's normalised signals are mapped onto the plant's."""

from __future__ import annotations

import zipfile

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from fmu_files import tank_declaring as _tank_declaring
from plant_models.fmus import build_fmu


def _with_declared_input(tmp_path):
    return _tank_declaring(tmp_path, "u", 'unit="W" min="0" max="2000" nominal="500"', "heater.fmu")


def _with_input_range(tmp_path, low, high):
    return _tank_declaring(tmp_path, "u", f'min="{low}" max="{high}"', "limited.fmu")


def test_the_actuator_range_is_the_inputs_declared_min_and_max_and_run_json_records_it(tmp_path):
    """A tank whose pump declares 0..0.3 cannot get the 0.5 a unit level needs: ū is clipped at
    0.3."""
    from esn_fmu import FmuPlantConfig, RunConfig, Step, read_log, read_manifest, run

    plant = FmuPlantConfig(path=_with_input_range(tmp_path, 0, 0.3), step_size=0.1)
    run(
        RunConfig(method="esn+fb", plant=plant, reference=Step(level=1.0), steps=400),
        range(3),
        tmp_path / "r",
    )
    log = read_log(tmp_path / "r")
    assert log["u_bar"].max() == 0.3 and log["u_bar"].min() >= 0.0
    assert (log["u"] > 0.3).any()  # the controller asked for more than the actuator gives
    fmu = read_manifest(tmp_path / "r")["config"]["plant"]["fmu"]
    assert (fmu["input_min"], fmu["input_max"]) == ([0.0], [0.3])  # one per input


@pytest.mark.slow
def test_the_command_line_overrides_the_declared_range_and_refuses_an_empty_one(run_cli, tmp_path):
    fmu = _with_input_range(tmp_path, 0, 0.3)
    result = run_cli(
        f"run --fmu {fmu} --input-max 0.2 --method esn+fb --reference step --steps 300 "
        "--seeds 2 --out r"
    )
    assert result.returncode == 0, result.stderr
    from esn_fmu import read_log

    assert read_log(tmp_path / "r")["u_bar"].max() == 0.2
    bad = run_cli(f"run --fmu {fmu} --input-min 0.5 --input-max 0.2 --out b")
    assert (
        bad.returncode == 2 and "input 'u': input_min=0.5 must be below input_max=0.2" in bad.stderr
    )
    assert not (tmp_path / "b").exists()


@pytest.mark.slow
def test_a_declared_range_that_is_empty_is_refused_naming_the_input(run_cli, tmp_path):
    result = run_cli(
        f"run --fmu {_with_input_range(tmp_path, 1, 0.5)} --steps 20 --seeds 1 --out r"
    )
    assert (
        result.returncode == 2 and "input 'u'" in result.stderr and "Traceback" not in result.stderr
    )


def test_an_input_without_a_declared_range_keeps_the_papers_f_sat():
    from esn_fmu import FmuPlant, FmuPlantConfig

    plant = FmuPlant(FmuPlantConfig(path=build_fmu("nonlinear_plant", 2)))
    try:
        assert np.array(plant.actuator_range()).tolist() == [[0.0], [float("inf")]]
    finally:
        plant.close()


def _with_output_range(tmp_path, low, high):
    return _tank_declaring(tmp_path, "y", f'unit="m" min="{low}" max="{high}"', "ranged.fmu")


@pytest.mark.slow
def test_a_reference_outside_the_outputs_declared_range_is_warned_about(tmp_path, esn_logs):
    from esn_fmu import FmuPlantConfig, RunConfig, Step, run

    plant = FmuPlantConfig(path=_with_output_range(tmp_path, 0, 2), step_size=0.1)
    run(
        RunConfig(method="fb", plant=plant, reference=Step(level=3.0), steps=30),
        range(1),
        tmp_path / "r",
    )
    assert "the reference leaves the declared range [0, 2] m of the output 'y'" in esn_logs.text
    esn_logs.clear()
    run(
        RunConfig(method="fb", plant=plant, reference=Step(level=1.5), steps=30),
        range(1),
        tmp_path / "ok",
    )
    assert "declared range" not in esn_logs.text


# -- signal scaling -----------------------------------------------------------------------------


def _normalised(run_dir):
    """The run's normalised y and ū, rebuilt from its logs (plant units) and the scaling run.json
    records."""
    from esn_fmu import read_log, read_manifest

    log, sc = read_log(run_dir), read_manifest(run_dir)["scaling"]
    return (sc["output_scale"] * log["y"] + sc["output_offset"]).to_numpy(), (
        (log["u_bar"] - sc["input_offset"]) / sc["input_scale"]
    ).to_numpy()


@pytest.mark.parametrize(
    ("method", "tolerance"), [("esn+fb", 1e-12), ("tesn", 1e-12), ("fb", 1e-12), ("esn", 1e-11)]
)
def test_the_papers_plant_in_other_units_gives_the_same_normalised_trajectories(
    tmp_path, method, tolerance
):
    """Scale invariance: Nonlinear 1 wrapped as y' = 300 + 10 y, u' = 100 u,
    declaring the images of the normalised ranges, against the unwrapped plant (limited to the
    same [0, 1]), over 3,000 steps of the tracking task.  Relative to the signal's largest value
    (a sample near 0 has no relative precision: 300 + 10 y rounds y = 1e-45 away).  ESN alone
    amplifies the rounding of the unit conversion most (4e-12 here)."""
    from esn_fmu import TRACKING, FmuPlantConfig, RunConfig, read_manifest, run

    cfg = {"method": method, "reference": TRACKING, "steps": 3000}
    run(
        RunConfig(
            plant=FmuPlantConfig(
                path=build_fmu("scaled_plant", 2), scaling="declared", commissioning="off"
            ),
            **cfg,
        ),
        range(3),
        tmp_path / "w",
        isolate=False,
    )
    run(
        RunConfig(
            plant=FmuPlantConfig(
                path=build_fmu("nonlinear_plant", 2),
                scaling="none",
                input_min=0.0,
                input_max=1.0,
                commissioning="off",  # the same settings as the other (the paper's)
            ),
            **cfg,
        ),
        range(3),
        tmp_path / "p",
        isolate=False,
    )
    scaling = read_manifest(tmp_path / "w")["scaling"]
    assert scaling["mode"] == "declared"
    assert (scaling["input_scale"], scaling["input_offset"]) == (100.0, 0.0)
    assert scaling["output_scale"] == pytest.approx(0.1, rel=1e-15)
    assert scaling["output_offset"] == pytest.approx(-30.0, rel=1e-15)
    (y_w, u_w), (y_p, u_p) = _normalised(tmp_path / "w"), _normalised(tmp_path / "p")
    assert np.max(np.abs(y_w - y_p)) <= tolerance * np.max(np.abs(y_p))
    assert np.max(np.abs(u_w - u_p)) <= tolerance * np.max(np.abs(u_p))


def test_the_logs_hold_plant_units_and_the_parquet_metadata_the_scaling(tmp_path):
    import json

    import pyarrow.parquet as pq

    from esn_fmu import FmuPlantConfig, RunConfig, Step, read_log, read_manifest, run

    run(
        RunConfig(
            method="esn+fb",
            plant=FmuPlantConfig(path=build_fmu("scaled_plant", 2)),
            reference=Step(level=310.0),
            steps=1500,
        ),
        range(2),
        tmp_path / "r",
        isolate=False,
    )
    log = read_log(tmp_path / "r")
    assert (
        log["y_ref"] == 310.0
    ).all()  # the step level is in the plant's units, and so is the logged reference
    final = log[log["k"] >= 1200]
    assert np.abs(final["y"] - 310.0).max() < 0.5  # y in the plant's units (the paper's y = 1)
    assert log["u_bar"].between(0.0, 100.0).all() and log["u_bar"].max() > 10.0
    manifest = read_manifest(tmp_path / "r")
    part = pq.ParquetFile(next((tmp_path / "r" / "log").glob("*.parquet")))
    assert json.loads(part.schema_arrow.metadata[b"esn_fmu.scaling"]) == manifest["scaling"]
    # visited: the region 300..310 widened to 40 (four times its span) from the declared min 300
    assert manifest["scaling"]["basis"]["mapped"] == [300.0, 340.0]
    assert manifest["scaling"]["noise_std_plant_units"] == pytest.approx(0.01 * 40 / 7, rel=1e-12)
    assert manifest["config"]["plant"]["fmu"]["output_scale"] == [
        manifest["scaling"]["output_scale"]
    ]


def test_the_papers_plant_as_an_fmu_declares_no_range_and_is_not_scaled(tmp_path):
    from esn_fmu import FmuPlant, FmuPlantConfig
    from esn_fmu.scaling import IDENTITY

    plant = FmuPlant(FmuPlantConfig(path=build_fmu("nonlinear_plant", 2)))
    try:
        assert plant.scaling() == IDENTITY and plant.scaling().is_identity
    finally:
        plant.close()


def test_a_bipolar_actuator_starts_from_its_rest_input_not_its_minimum():
    """The DC motor rests at 0 V (its input's start value): normalised ū starts at 0.5, so FB's
    first input is about 0 V, not -24 V."""
    from esn_fmu import FmuPlant, FmuPlantConfig, RunConfig, Step, simulate

    fmu = FmuPlantConfig(path=build_fmu("dc_motor", 2))
    plant = FmuPlant(fmu)
    try:
        assert plant.scaling().u_rest == 0.5
        assert np.array(plant.actuator_range()).tolist() == [[0.0], [1.0]]
    finally:
        plant.close()
    paper = replace(fmu, commissioning="off")  # the paper's gains: the first input is the rest
    traj = simulate(RunConfig(method="fb", plant=paper, reference=Step(level=100.0), steps=20), [0])
    assert abs(traj.signals["u_bar"][0, 0]) < 0.1  # volts
    assert traj.signals["y"][0, -1] > 0  # turning the right way from the start


def test_identify_excites_the_plant_once_logs_it_and_scales_the_output_by_what_it_saw(tmp_path):
    from esn_fmu import FmuPlantConfig, RunConfig, Step, read_identification, read_manifest, run

    plant = FmuPlantConfig(path=build_fmu("scaled_plant", 2), scaling="identify", identify_steps=40)
    run(
        RunConfig(method="fb", plant=plant, reference=Step(level=330.0), steps=50),
        range(2),
        tmp_path / "r",
        isolate=False,
    )
    table = read_identification(tmp_path / "r")
    assert list(table.columns) == [*"k t u y".split()] and len(table) == 40
    assert (table["u"][:20] == 100.0).all() and (
        table["u"][20:] == 0.0
    ).all()  # the range's top, then its bottom
    manifest = read_manifest(tmp_path / "r")
    low, high = table["y"].min(), table["y"].max()
    assert manifest["scaling"]["mode"] == "identify" and manifest["identify"]["rows"] == 40
    assert manifest["scaling"]["output_scale"] == pytest.approx(7.0 / (high - low))
    assert manifest["scaling"]["output_scale"] * low + manifest["scaling"][
        "output_offset"
    ] == pytest.approx(0.0, abs=1e-12)


def test_identify_finds_a_negative_gain_and_turns_the_output_around():
    from esn_fmu.scaling import (
        NORMALISED_OUTPUT,
        identification_input,
        identified_output,
        output_map,
    )

    u = identification_input(0.0, 1.0, 10)
    y = 5.0 - 2.0 * u  # the output falls as the input rises
    low, high, sign = identified_output(y)
    assert (low, high, sign) == (3.0, 5.0, -1.0)
    scale, offset, _ = output_map(low, high, None, sign=sign)
    assert (scale * high + offset, scale * low + offset) == pytest.approx(NORMALISED_OUTPUT)


@pytest.mark.slow
def test_identify_refuses_an_input_without_a_range_and_a_plant_that_does_not_respond(
    run_cli, tmp_path
):
    tank = build_fmu("tank", 2)  # its input declares no range
    result = run_cli(f"run --fmu {tank} --scaling identify --steps 20 --seeds 1 --out r")
    assert result.returncode == 2, result.stderr
    assert (
        "--scaling identify excites the input 'u'" in result.stderr
        and "--input-min" in result.stderr
    )
    dead = run_cli(
        f"run --fmu {build_fmu('typed_plant', 2)} --param enabled=false --scaling identify "
        "--input-min 0 --input-max 1 --steps 20 --seeds 1 --out d"
    )
    assert dead.returncode == 2, dead.stderr
    assert (
        "the output 'y' did not respond to the input 'u'" in dead.stderr
        and "Traceback" not in dead.stderr
    )
    assert not (tmp_path / "r").exists() and not (tmp_path / "d").exists()


def test_scaling_none_keeps_the_fmus_units_for_the_controller(tmp_path):
    from esn_fmu import FmuPlant, FmuPlantConfig

    plant = FmuPlant(FmuPlantConfig(path=build_fmu("room_heater", 2), scaling="none"))
    try:
        assert plant.scaling().is_identity
        assert np.array(plant.actuator_range()).tolist() == [[0.0], [2000.0]]
    finally:
        plant.close()


@pytest.mark.slow
def test_a_room_heater_in_kelvin_and_watts_is_controlled_with_only_the_fmu_and_the_reference(
    run_cli, tmp_path
):
    """A new user's first try: a 5 K step from 293.15 K with a 2 kW heater, nothing but
    --fmu, --reference and --step-level given.  It once reached 25 W of the 470 W needed (95 %
    error); scaled, it follows."""
    from esn_fmu import read_log, read_manifest

    result = run_cli(
        f"run --fmu {build_fmu('room_heater', 2)} --method esn+fb --reference step "
        "--step-level 298.15 --steps 1500 --seeds 3 --out r"
    )
    assert result.returncode == 0, result.stderr
    log = read_log(tmp_path / "r")
    final = log[log["k"] >= 1200]
    assert np.abs(final["y"] - 298.15).max() < 0.15  # 3 % of the 5 K step
    assert final["u_bar"].median() == pytest.approx(
        500.0, rel=0.1
    )  # watts: (298.15 - 293.15) K / 0.01 K/W
    assert read_manifest(tmp_path / "r")["scaling"]["mode"] == "visited"
    none = run_cli(
        f"run --fmu {build_fmu('room_heater', 2)} --scaling none --method fb --reference step "
        "--step-level 298.15 --steps 200 --seeds 1 --out n"
    )
    assert none.returncode == 0, none.stderr
    assert read_manifest(tmp_path / "n")["scaling"]["output_scale"] == 1.0


# -- the plant zoo --------------------------------------------------------------------------------

MODELICA_STYLE = {
    "room_heater": ("0.0", None, "300.0"),  # Modelica.Units.SI.Temperature: min=0, nominal=300
    "dc_motor": (None, None, "100.0"),  # an angular velocity: a nominal only
    "tank_level": ("0.0", None, None),  # Modelica.Units.SI.Height: min=0
    "heat_exchanger": (None, None, None),  # Modelica.Units.NonSI.Temperature_degC: a unit only
}
"""The zoo outputs that declare what a Modelica export declares: validity limits, not the
operating region (min, max, nominal as the model description gives them)."""


@pytest.mark.parametrize("name", sorted(__import__("plant_models.fmus", fromlist=["ZOO"]).ZOO))
def test_every_zoo_plant_declares_what_a_tool_export_declares_and_fmpy_agrees_with_the_adapter(
    name,
):
    """Each zoo FMU passes FMPy's validation, declares its input's unit and range and its
    output's unit (its range in full, or what a Modelica export declares: MODELICA_STYLE) and a
    DefaultExperiment, and the adapter steps it as FMPy's simulate_fmu does (the oracle), open
    loop across the actuator's range."""
    from fmpy import read_model_description, simulate_fmu
    from fmpy.validation import validate_fmu

    from esn_fmu import FmuPlant, FmuPlantConfig

    path = build_fmu(name, 2)
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path))
    variables = {v.name: v for v in md.modelVariables}
    u, y = variables["u"], variables["y"]
    assert u.unit and u.min is not None and u.max is not None and u.nominal is not None, u
    declared = (y.min, y.max, y.nominal)
    assert y.unit and declared == MODELICA_STYLE.get(name, declared), (name, declared)
    if name not in MODELICA_STYLE:
        assert None not in declared, (name, declared)
    assert md.defaultExperiment.stepSize and md.defaultExperiment.stopTime
    h = float(md.defaultExperiment.stepSize)
    low, high = float(variables["u"].min), float(variables["u"].max)
    u = np.concatenate([np.full(30, high), np.full(30, low), np.full(30, (low + high) / 2)])
    plant = FmuPlant(FmuPlantConfig(path=path, scaling="none", interface="cs"))
    try:
        ours = [plant.reset(seeds=np.array([0]))[0, 0]]
        ours += [plant.step(np.array([[x]]))[0, 0] for x in u]
    finally:
        plant.close()
    signal = np.array([(k * h, x) for k, x in enumerate(u)], dtype=[("time", float), ("u", float)])
    theirs = simulate_fmu(
        str(path),
        input=signal,
        stop_time=len(u) * h,
        step_size=h,
        output_interval=h,
        output=["y"],
        fmi_type="CoSimulation",
    )["y"]
    assert np.allclose(ours, theirs[: len(ours)], rtol=1e-12, atol=1e-12)
    assert max(ours) > min(ours)  # the plant responds across its actuator's range


def test_docs_zoo_reports_every_zoo_plant_with_its_figure():
    from pathlib import Path

    from plant_models.fmus import ZOO

    root = Path(__file__).resolve().parents[2]
    text = (root / "docs" / "zoo.md").read_text()
    for name in ZOO:
        assert f"| {name} | step | ESN+FB |" in text and f"| {name} | tracking | FB |" in text
        assert (
            f"![{name}](zoo/{name}.png)" in text
            and (root / "docs" / "zoo" / f"{name}.png").is_file()
        )
    assert "Made by `python benchmarks/zoo.py --seeds 100" in text


@pytest.mark.slow
@pytest.mark.parametrize("command", ["inspect", "run"])
def test_an_output_declaring_an_empty_range_is_exit_2_naming_it(run_cli, tmp_path, command):
    fmu = _tank_declaring(tmp_path, "y", 'unit="m" min="2" max="2"')
    args = (
        [str(fmu)]
        if command == "inspect"
        else ["--fmu", str(fmu), *"--steps 20 --seeds 1 --out r".split()]
    )
    result = run_cli(command, *args)
    assert "Traceback" not in result.stderr
    said = result.stdout + result.stderr
    assert "the output 'y' declares min=2 and max=2, an empty range" in said
    if command == "run":
        assert result.returncode == 2 and not (tmp_path / "r").exists()


@pytest.mark.slow
def test_an_output_declaring_an_empty_range_runs_with_its_map_given(run_cli, tmp_path):
    fmu = _tank_declaring(tmp_path, "y", 'unit="m" min="2" max="2"')
    result = run_cli(
        f"run --fmu {fmu} --steps 20 --seeds 1 --out r --quiet --output-scale 1 --output-offset 0"
    )
    assert result.returncode == 0, result.stderr


@pytest.mark.slow
@pytest.mark.parametrize("start", ["abc", "nan", ""])
def test_an_input_declaring_a_start_that_is_no_number_is_exit_2_naming_it(run_cli, tmp_path, start):
    with zipfile.ZipFile(build_fmu("tank", 2)) as z:
        items = {n: z.read(n) for n in z.namelist()}
    md = items["modelDescription.xml"].decode()
    at = md.index('<Real start="0.0"/>', md.index('name="u"'))
    items["modelDescription.xml"] = (md[:at] + f'<Real start="{start}"/>' + md[at + 19 :]).encode()
    with zipfile.ZipFile(tmp_path / "start.fmu", "w") as z:
        for n, data in items.items():
            z.writestr(n, data)
    result = run_cli("run --fmu start.fmu --steps 20 --seeds 1 --out r")
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"the input 'u' declares start={start!r}, not a finite number" in result.stderr


def test_identify_takes_a_response_no_larger_than_rounding_for_no_response():
    from esn_fmu.scaling import identified_output

    rounding = 300.0 + 1e-13 * np.r_[np.ones(50), np.zeros(50)]
    assert identified_output(rounding)[2] == 0.0
    assert identified_output(1e-13 * np.r_[np.ones(50), np.zeros(50)])[2] == 0.0
    assert identified_output(300.0 + 1e-3 * np.r_[np.ones(50), np.zeros(50)])[2] == 1.0


def test_a_declared_bound_as_large_as_a_double_is_taken_as_no_bound(tmp_path):
    from esn_fmu import FmuPlantConfig, RunConfig, Step, simulate

    fmu = _tank_declaring(tmp_path, "u", 'min="0" max="1.7976931348623157e308"')
    traj = simulate(
        RunConfig(
            method="esn+fb", plant=FmuPlantConfig(path=fmu), reference=Step(level=1.0), steps=200
        ),
        seeds=[0, 1],
    )
    assert np.isfinite(traj.signals["u_bar"]).all() and np.isfinite(traj.signals["y"]).all()


# -- scaling by the region the run visits (the default) -----------------------------------------


@pytest.mark.parametrize(
    "region, low, high",
    [
        ((293.15, 298.15), 0.0, None),
        ((0.0, 100.0), None, None),
        ((0.0, 1.0), 0.0, None),
        ((1.0, 2.0), 0.0, 3.0),
        ((-5.0, 5.0), -6.0, 6.0),
        ((10.0, 11.0), None, 11.5),
    ],
)
def test_visited_widens_the_region_evenly_inside_the_declared_bounds(region, low, high):
    """The mapped range holds the region, stays inside the declared bounds, and is the region
    widened to span / VISITED_FILL unless the bounds are narrower (then it is cut to them)."""
    from esn_fmu.scaling import VISITED_FILL, visited_output

    m_lo, m_hi = visited_output(region, low, high)
    assert m_lo <= region[0] and region[1] <= m_hi
    assert low is None or m_lo >= low
    assert high is None or m_hi <= high
    wanted = (region[1] - region[0]) / VISITED_FILL
    bounded = (high if high is not None else np.inf) - (low if low is not None else -np.inf)
    assert m_hi - m_lo == pytest.approx(min(wanted, bounded), rel=1e-12)
    if low is None and high is None:  # nothing in the way: the region in the middle
        assert (m_lo + m_hi) / 2 == pytest.approx(sum(region) / 2, rel=1e-12)


def test_visited_has_nothing_to_scale_by_when_the_reference_stays_at_rest():
    from esn_fmu.scaling import visited_output

    assert visited_output((300.0, 300.0), 0.0, None) is None
    assert visited_output((300.0, 300.0 + 1e-13), 0.0, None) is None


def test_the_default_scales_a_modelica_temperature_by_the_step_not_by_its_declaration(tmp_path):
    """The room heater declares T as Modelica does (min=0, nominal=300, no max): with nothing but
    the FMU and the step, the output is mapped from the region the step visits (293.15 to
    298.15 K, widened evenly to four times its span), run.json says how, and ESN+FB settles
    within 3 % of the step."""
    from esn_fmu import read_log, read_manifest
    from esn_fmu.cli import main

    out = tmp_path / "r"
    fmu = build_fmu("room_heater", 2)
    flags = "--step-level 298.15 --steps 3000 --seeds 4 --quiet --no-isolate".split()
    assert main(["run", "--fmu", str(fmu), *flags, "--out", str(out)]) == 0
    scaling = read_manifest(out)["scaling"]
    assert scaling["mode"] == "visited"
    assert scaling["basis"]["source"] == "visited"
    assert scaling["basis"]["region"] == [293.15, 298.15]
    assert scaling["basis"]["mapped"] == pytest.approx([285.65, 305.65], rel=1e-12)
    assert 7.0 / scaling["output_scale"] == pytest.approx(20.0, rel=1e-12)
    log = read_log(out, columns=["y_ref", "y"])
    final = log[log["k"] >= 2400]
    assert np.abs(final["y_ref"] - final["y"]).mean() <= 0.03 * 5.0


def test_the_default_identifies_a_speed_declaring_only_a_nominal_for_the_tracking_task(tmp_path):
    """The DC motor's speed declares only nominal=100: the paper's tracking signal is defined on
    the normalised range, so its region is what the motor reaches across the actuator's range
    (identified, both signs), and the motor tracks a signal through zero."""
    from esn_fmu import TRACKING, FmuPlantConfig, RunConfig, read_log, read_manifest, run

    plant = FmuPlantConfig(path=build_fmu("dc_motor", 2))
    out = tmp_path / "r"
    run(RunConfig(plant=plant, reference=TRACKING, steps=3000), range(3), out, isolate=False)
    basis = read_manifest(out)["scaling"]["basis"]
    assert basis["source"] == "identified" and basis["sign"] == 1.0
    low, high = basis["reached"]
    assert low < -250 and high > 250  # a bipolar speed, not [0, |nominal|]
    log = read_log(out, columns=["y_ref", "y"])
    assert log["y_ref"].min() < 0 < log["y_ref"].max()
    final = log[log["k"] >= 2400]
    span = log["y_ref"].max() - log["y_ref"].min()
    assert np.abs(final["y_ref"] - final["y"]).mean() <= 0.03 * span


@pytest.mark.slow
def test_a_declared_range_forty_times_the_step_is_warned_about_once_in_run_and_inspect(
    tmp_path, esn_logs, run_cli
):
    """A declaration that misleads is named with both ranges: once in the log of a run that
    scales by it, and in inspect's report for the same reference; the default does not scale by
    it, and its run does not warn about it (issue 40: a warning the default already handles)."""
    from esn_fmu import FmuPlantConfig, RunConfig, Step, read_manifest, run

    fmu = _tank_declaring(tmp_path, "y", 'unit="K" min="200" max="400"', "wide.fmu")
    for scaling in ("visited", "declared"):
        esn_logs.clear()
        plant = FmuPlantConfig(path=fmu, step_size=0.1, scaling=scaling)
        run(
            RunConfig(method="fb", plant=plant, reference=Step(level=5.0), steps=30),
            [0],
            tmp_path / scaling,
        )
        warned = [r.getMessage() for r in esn_logs.records if "x the region" in r.getMessage()]
        assert len(warned) == (scaling == "declared")
    assert "'y' declares [200, 400] K, 40x the region" in warned[0] and "[0, 5] K" in warned[0]
    assert read_manifest(tmp_path / "visited")["scaling"]["basis"]["source"] == "visited"
    shown = run_cli(f"inspect {fmu} --step-size 0.1 --step-level 5")
    assert shown.returncode == 0, shown.stderr
    assert "warning: the output 'y' declares [200, 400] K, 40x the region" in shown.stdout
    assert "from the region the reference visits, [0, 5]" in shown.stdout
    quiet = run_cli(f"inspect {fmu} --step-size 0.1 --step-level 250")
    assert "warning" not in quiet.stdout


def test_scaling_declared_keeps_the_declared_map(tmp_path):
    from esn_fmu import FmuPlantConfig, RunConfig, Step, read_manifest, run

    fmu = _with_output_range(tmp_path, 0, 20)
    plant = FmuPlantConfig(path=fmu, step_size=0.1, scaling="declared")
    run(
        RunConfig(method="fb", plant=plant, reference=Step(level=1.0), steps=30),
        [0],
        tmp_path / "r",
    )
    scaling = read_manifest(tmp_path / "r")["scaling"]
    assert (scaling["output_scale"], scaling["output_offset"]) == (7.0 / 20.0, 0.0)
    assert scaling["basis"] == {}


@pytest.mark.slow
def test_visited_with_a_normalised_reference_and_an_open_actuator_takes_the_declared_range(
    tmp_path,
):
    """Nothing to identify by (the tank's input declares no range): the declared output range
    maps, as declared does."""
    from esn_fmu import TRACKING, FmuPlantConfig, RunConfig, read_manifest, run

    fmu = _with_output_range(tmp_path, 0, 20)
    plant = FmuPlantConfig(path=fmu, step_size=0.1)
    run(RunConfig(method="fb", plant=plant, reference=TRACKING, steps=30), [0], tmp_path / "r")
    scaling = read_manifest(tmp_path / "r")["scaling"]
    assert (scaling["output_scale"], scaling["output_offset"]) == (7.0 / 20.0, 0.0)
    assert "actuator's range is open" in scaling["basis"]["source"]


@settings(max_examples=300, deadline=None)
@given(
    lo=st.floats(-1e6, 1e6),
    span=st.floats(1e-3, 1e6),
    below=st.one_of(st.none(), st.floats(0, 1e7)),
    above=st.one_of(st.none(), st.floats(0, 1e7)),
)
def test_visited_holds_a_region_inside_its_bounds_and_respects_them(lo, span, below, above):
    """For any region inside the declared bounds: the mapped range holds it, stays inside the
    bounds, and is as wide as span / VISITED_FILL or as the bounds allow."""
    from esn_fmu.scaling import VISITED_FILL, visited_output

    assume(span > 1e-6 * abs(lo))  # narrower is rounding, nothing to scale by (the test above)
    hi = lo + span
    low = None if below is None else lo - below
    high = None if above is None else hi + above
    m_lo, m_hi = visited_output((lo, hi), low, high)
    tol = 1e-9 * (abs(lo) + abs(hi) + span / VISITED_FILL)
    assert m_lo <= lo + tol and hi - tol <= m_hi
    assert low is None or m_lo >= low - tol
    assert high is None or m_hi <= high + tol
    room = (np.inf if high is None else high) - (-np.inf if low is None else low)
    assert m_hi - m_lo == pytest.approx(min(span / VISITED_FILL, room), rel=1e-9, abs=tol)


def test_several_inputs_are_excited_through_every_corner_of_their_ranges_one_change_at_a_time():
    from esn_fmu.scaling import identification_input, identification_inputs

    u = identification_inputs([0.0, 10.0], [1.0, 20.0], steps=4)
    np.testing.assert_array_equal(
        u, [[1, 20], [1, 20], [0, 20], [0, 20], [0, 10], [0, 10], [1, 10], [1, 10]]
    )
    assert (np.abs(np.diff(u, axis=0)) > 0).sum(axis=1).max() == 1  # one input at a time
    # one input: the two holds of --scaling identify
    np.testing.assert_array_equal(
        identification_inputs([2.0], [5.0])[:, 0], identification_input(2.0, 5.0)
    )


def test_what_each_output_reached_is_cut_to_its_declared_bounds_and_none_if_it_did_not_move():
    from esn_fmu.scaling import reached_regions

    y = np.array([[1.0, 5.0, 3.0], [4.0, 5.0, -2.0], [2.0, 5.0 + 1e-13, 8.0]])
    assert reached_regions(y, [(None, None), (0.0, 10.0), (0.0, 6.0)]) == [
        (1.0, 4.0),
        None,  # moved no more than rounding
        (0.0, 6.0),
    ]


@pytest.mark.slow
def test_a_mimo_fmu_tracks_on_what_its_outputs_reach_as_the_built_in_plant_does(run_cli, tmp_path):
    """The two-zone plant declares its temperatures as a Modelica export does (min 0 K, no max):
    the tracking signal per output spans what the heaters reach from the room's 293 K, not 0 K to
    the declaration's nominal; the FMU and the built-in plant find the same, bit for bit."""
    import pandas as pd

    from esn_fmu import read_log, read_manifest

    common = ("--method", "fb", "--reference", "tracking", "--steps", "200", "--seeds", "1")
    fmu = ("--fmu", str(build_fmu("two_zone", 2)), "--input", "P1,P2", "--output", "T1,T2")
    fmu = (*fmu, "--commissioning", "off")  # the paper's settings, as the built-in plant runs
    assert run_cli("run", *fmu, *common, "--out", "fmu", "--quiet").returncode == 0
    assert (
        run_cli("run", "--plant", "two_zone", *common, "--out", "model", "--quiet").returncode == 0
    )
    got, want = read_log(tmp_path / "fmu"), read_log(tmp_path / "model")
    columns = [*"y_ref[T1] y_ref[T2] y[T1] u[P2]".split()]
    pd.testing.assert_frame_equal(got[columns], want[columns])
    for name in ("y_ref[T1]", "y_ref[T2]"):
        assert 293.0 < got[name].min() < got[name].max() < 320.0
    basis = read_manifest(tmp_path / "fmu")["scaling"]["basis"]["outputs"]["T1"]
    assert basis["source"].startswith("reached by an open-loop excitation")


def test_the_corner_excitation_of_many_inputs_is_refused_at_once_naming_the_alternatives():
    import time

    from esn_fmu import ConfigError
    from esn_fmu.scaling import MAX_CORNER_INPUTS, identification_inputs

    assert identification_inputs([0.0] * 3, [1.0] * 3, 10).shape == (8 * 5, 3)  # 2**m corners
    started = time.perf_counter()
    with pytest.raises(ConfigError, match=r"2\*\*20 = 1,048,576 holds .*--scaling declared"):
        identification_inputs([0.0] * 20, [1.0] * 20)  # would be 31 GiB
    assert time.perf_counter() - started < 1.0
    assert identification_inputs([0.0] * MAX_CORNER_INPUTS, [1.0] * MAX_CORNER_INPUTS, 2).shape[0]

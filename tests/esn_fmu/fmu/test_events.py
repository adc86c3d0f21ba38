"""Model exchange with events: esn-fmu's FMI event algorithm, checked against FMPy's own simulation.

The oracle is ``fmpy.simulate_fmu(fmi_type="ModelExchange", solver="CVode")`` on the same file,
fed the ``u_bar`` that esn-fmu logged as a zero-order hold (duplicate time points make the jumps).
The test FMUs have what tool-exported FMUs have: state events driven by the input (a weir),
events that reset the continuous state (a flush), step events, and time events (a valve schedule).
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import simulate_fmu

from esn_fmu import RunConfig, RunError, Step, read_log, read_seeds, run, simulate
from esn_fmu.fmu import FmuPlant, FmuPlantConfig
from plant_models.fmus import build_fmu

H = 0.1
STEPS = 300
CASES = {  # model, parameters, reference level: each has events inside the run
    "state events (weir)": ("overflow_tank", {}, 1.0),
    "state events that reset the state (flush)": ("flush_tank", {}, 1.5),
    "step events": ("flush_tank", {"step_events": 1.0}, 1.5),
    "time events (valve schedule)": ("scheduled_tank", {}, 1.0),
}


def event_fmu(model: str, version: int, interface: str = "me"):
    """The FMU file: FMI 1.0 builds one per interface, FMI 2.0 and 3.0 one with both."""
    return build_fmu(model, version, interface=interface if version == 1 else None)


def config(model: str, version: int, interface: str = "me", **options) -> FmuPlantConfig:
    """FMI 1.0 has no default step size: give ``H``, which FMI 2 and 3 take from the FMU."""
    return FmuPlantConfig(
        path=event_fmu(model, version, interface),
        interface=interface,
        step_size=H if version == 1 else None,
        **options,
    )


def zero_order_hold(u: np.ndarray, h: float) -> np.ndarray:
    """FMPy's input for ``u_k`` held on ``[k h, (k+1) h)``: each jump as two rows at the same
    time."""
    t = np.arange(len(u) + 1) * h
    values = np.append(u, u[-1])
    return np.array(
        list(zip(np.repeat(t, 2)[1:], np.repeat(values, 2)[:-1])),
        dtype=[("time", np.float64), ("u", np.float64)],
    )


def fmpy_me(path, u: np.ndarray, parameters: dict, tolerance: float, h: float = H) -> np.ndarray:
    """FMPy's model-exchange ``y`` at the communication points ``0, h, ..., len(u) h`` (before
    the jumps)."""
    result = simulate_fmu(
        str(path),
        fmi_type="ModelExchange",
        solver="CVode",
        stop_time=len(u) * h,
        output_interval=h,
        input=zero_order_hold(u, h),
        output=["y"],
        relative_tolerance=tolerance,
        start_values=parameters,
    )
    t = np.arange(len(u) + 1) * h
    rows = [np.flatnonzero(np.isclose(result["time"], tk, rtol=1e-9, atol=1e-12))[0] for tk in t]
    return result["y"][rows]


def closed_loop(tmp_path, model: str, version: int, parameters: dict, level: float, **fmu_options):
    """``run`` ESN+FB on the FMU through model exchange; returns (per-seed y_k and u_bar_k, seed
    table)."""
    out = tmp_path / f"{model}-{version}"
    # the paper's settings: FMPy replays the log at the FMU's own step
    fmu = config(model, version, parameters=parameters, commissioning="off", **fmu_options)
    run(
        RunConfig(method="esn+fb", steps=STEPS, reference=Step(level=level), plant=fmu), [0, 1], out
    )
    log = read_log(out)
    y = np.stack(
        [g["y"].to_numpy() for _, g in log.groupby("seed")]
    )  # y_k, measured before u_k is applied
    u = np.stack([g["u_bar"].to_numpy() for _, g in log.groupby("seed")])
    return y, u, read_seeds(out)


@pytest.mark.slow
@pytest.mark.parametrize("version", [1, 2, 3])
@pytest.mark.parametrize("case", list(CASES))
def test_the_logged_closed_loop_agrees_with_fmpy_fed_the_logged_input(tmp_path, case, version):
    model, parameters, level = CASES[case]
    tolerance = (
        1e-10  # the same on both sides; FMPy's own error at 1e-8 is larger than 1e-6 (see below)
    )
    y, u, seeds = closed_loop(tmp_path, model, version, parameters, level, tolerance=tolerance)
    assert (seeds["events"] >= 1).all(), "the case must have events inside the run"
    for i in range(len(y)):
        reference = fmpy_me(event_fmu(model, version), u[i], parameters, tolerance)[
            :-1
        ]  # t_0 .. t_{n-1}
        assert np.abs(y[i] - reference).max() <= 1e-6 * np.abs(reference).max()


@pytest.mark.slow
@pytest.mark.parametrize("version", [1, 2, 3])
@pytest.mark.parametrize("case", list(CASES))
def test_the_event_algorithm_is_fmpys_step_for_step(monkeypatch, case, version):
    """With FMPy's one deviation removed, the trajectories are the same to rounding.

    FMPy's CVode root function re-applies the input at the solver's internal time, which runs past
    the communication point, so between a jump and the next root evaluation FMPy integrates with the
    *next* input (an error of the order of the tolerance, only in FMUs with event indicators).
    Without that call, and with FMPy's maximum solver step (stop time / 50), the two agree to 1e-9.
    """
    import fmpy.sundials as sundials

    def root_function_without_input(self, t, y, gout, user_data):
        self.set_time(t)
        self.set_x(sundials.NV_DATA_S(y), self.nx)
        self.get_z(gout, self.nz)
        return 0

    monkeypatch.setattr(sundials.CVodeSolver, "g", root_function_without_input)
    model, parameters, _ = CASES[case]
    u = np.clip(1.0 + 0.5 * np.random.default_rng(7).standard_normal(STEPS), 0.0, None)
    y, events = open_loop(model, version, "me", parameters, u, max_step=STEPS * H / 50)
    assert events[0] >= 1
    reference = fmpy_me(event_fmu(model, version), u, parameters, 1e-8)
    np.testing.assert_allclose(y, reference[1:], rtol=1e-9, atol=1e-12)


def open_loop(
    model: str, version: int, interface: str, parameters: dict, u: np.ndarray, **options
) -> tuple[np.ndarray, np.ndarray]:
    """``y_1 .. y_n`` of one instance driven by ``u`` (no controller), and its event count."""
    plant = FmuPlant(config(model, version, interface, parameters=parameters, **options))
    plant.reset(seeds=np.arange(1))
    y = np.array([plant.step(u[k : k + 1, None])[0, 0] for k in range(len(u))])
    events = plant.events
    plant.close()
    return y, events


@pytest.mark.parametrize("version", [1, 2, 3])
@pytest.mark.parametrize("case", list(CASES))
def test_co_simulation_and_model_exchange_of_one_model_agree(case, version):
    """The FMU's own co-simulation (RK4, 20 substeps, bisection to each event) vs CVode at 1e-10:
    within 1e-4.

    Open loop, the same input for both: in closed loop a flush one step earlier changes everything
    after it.
    """
    model, parameters, _ = CASES[case]
    u = np.clip(1.0 + 0.5 * np.random.default_rng(3).standard_normal(STEPS), 0.0, None)
    y_cs, _ = open_loop(model, version, "cs", parameters, u)
    y_me, events = open_loop(model, version, "me", parameters, u, tolerance=1e-10)
    assert events[0] >= 1
    np.testing.assert_allclose(y_cs, y_me, atol=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("version", [2, 3])
def test_a_tool_export_sized_drive_line_agrees_with_fmpy_in_closed_loop(tmp_path, version):
    """The bigger model (18 states, 25 event indicators, clutches that slip and stick, gear
    backlash): what ``run`` logs equals FMPy fed the logged input, as for the small event FMUs."""
    from fmpy import read_model_description

    md = read_model_description(str(build_fmu("driveline", version)))
    assert md.numberOfContinuousStates == 18 and md.numberOfEventIndicators == 25
    h, tolerance = md.defaultExperiment.stepSize, 1e-10
    y, u, seeds = closed_loop(tmp_path, "driveline", version, {}, 6.0, tolerance=tolerance)
    assert (seeds["events"] >= 3).all(), "clutches must slip (and stick again) inside the run"
    for i in range(len(y)):
        reference = fmpy_me(event_fmu("driveline", version), u[i], {}, tolerance, h=float(h))[:-1]
        assert np.abs(y[i] - reference).max() <= 1e-6 * np.abs(reference).max()


def test_co_simulation_runs_record_no_event_count():
    traj = simulate(
        RunConfig(
            method="fb",
            steps=50,
            plant=FmuPlantConfig(path=build_fmu("overflow_tank", 2), interface="cs"),
        ),
        [0],
    )
    assert traj.seed_table["events"].isna().all()  # co-simulation handles its events inside the FMU


def test_a_time_event_switches_the_valve_exactly_on_schedule():
    """With the input held, the level's slope changes at t = period (the valve throttles), not
    before."""
    plant = FmuPlant(
        FmuPlantConfig(path=build_fmu("scheduled_tank", 2), interface="me", record=("valve",))
    )
    plant.reset(seeds=np.arange(1))
    valves = []
    for _ in range(120):
        plant.step(np.array([[1.0]]))
        valves.append(plant.recorded()["valve"][0])
    plant.close()
    valves = np.array(valves)  # valve after step k, i.e. at t = (k + 1) h; period 5 = 50 steps
    assert (
        (valves[:49] == 1.0).all() and (valves[49:99] == 0.3).all() and (valves[99:] == 1.0).all()
    )


def test_an_fmu_that_asks_to_terminate_in_event_iteration_stops_the_run_cleanly(tmp_path):
    fmu = FmuPlantConfig(
        path=build_fmu("flush_tank", 3), interface="me", parameters={"max_flushes": 0}
    )
    out = tmp_path / "run"
    with pytest.raises(
        RunError, match=r"asked to terminate the simulation \(state event\) at step \d+, t = "
    ):
        run(RunConfig(method="esn+fb", steps=STEPS, reference=Step(level=1.5), plant=fmu), [4], out)
    log = read_log(out)
    assert 0 < len(log) < STEPS  # the rows up to the failing step are kept


def test_an_event_free_fmu_counts_no_events(tmp_path):
    traj = simulate(
        RunConfig(
            method="fb", steps=50, plant=FmuPlantConfig(path=build_fmu("tank", 2), interface="me")
        ),
        [0, 1],
    )
    assert traj.seed_table["events"].tolist() == [0, 0]


def test_the_event_info_the_compiled_step_reads_is_laid_out_as_the_standards_headers_say():
    """esn_fmu.fmu.events reads the discrete-state update's results at fixed offsets of its
    scratch; fmpy's ctypes structures (the FMI headers' layout on this platform) agree with them."""
    import ctypes

    from fmpy.fmi1 import fmi1EventInfo
    from fmpy.fmi2 import fmi2EventInfo

    from esn_fmu.fmu import events

    fmi2 = (
        "newDiscreteStatesNeeded",
        "terminateSimulation",
        "nominalsOfContinuousStatesChanged",
        "valuesOfContinuousStatesChanged",
        "nextEventTimeDefined",
        "nextEventTime",
    )
    assert [getattr(fmi2EventInfo, f).offset for f in fmi2] == [0, 4, 8, 12, 16, 24]
    fmi1 = (
        "iterationConverged",
        "stateValueReferencesChanged",
        "stateValuesChanged",
        "terminateSimulation",
        "upcomingTimeEvent",
        "nextEventTime",
    )
    assert [getattr(fmi1EventInfo, f).offset for f in fmi1] == [0, 1, 2, 3, 4, 8]
    assert max(ctypes.sizeof(fmi1EventInfo), ctypes.sizeof(fmi2EventInfo)) <= 32 <= events.INFO - 8
    assert (
        ctypes.sizeof(ctypes.c_bool) == 1 and ctypes.sizeof(ctypes.c_int) == 4
    )  # FMI 3 bool, FMI 2 Boolean

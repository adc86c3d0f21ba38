"""Model exchange's Python side (esn_fmu.fmu.model_exchange): a failed compiled step worded as
the event algorithm says it, naming the call, the event, the time and the seed; the plan and the
instances' rows."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu import FMUError
from esn_fmu.fmu import FmuPlant, FmuPlantConfig
from esn_fmu.fmu import events
from esn_fmu.fmu.model_exchange import ModelExchange
from plant_models.fmus import build_fmu


def test_the_plan_holds_the_fmus_calls_and_each_reset_gives_a_row_per_instance():
    """What the compiled step takes is set up once per plant: the FMI version, the addresses of
    the event calls and of the inputs' setter and outputs' getter, whether completedIntegratorStep
    is needed; the solvers' tables and the steps' state get one row per instance at each reset."""
    plant = FmuPlant(FmuPlantConfig(path=build_fmu("overflow_tank", 3), interface="me"))
    try:
        me = plant._me
        assert isinstance(me, ModelExchange) and (me.nx, me.nz) == (1, 1)
        assert me.plan[events.VERSION] == 3
        for slot in (events.ENTER_EVENT, events.UPDATE, events.ENTER_CT, events.SET_U):
            assert me.plan[slot] != 0
        assert me.tables.shape[0] == 0 and me.state.shape == (0, events.STATE)
        plant.reset(seeds=np.arange(4))
        assert me.tables.shape[0] == 4 and me.state.shape == (4, events.STATE)
        assert me.events(4).tolist() == [0, 0, 0, 0]  # none handled before the first step
        plant.step(np.full((4, 1), 2.0))
        assert me.state[:, events.TRET].tolist() == [0.1] * 4  # each solver reached t_1
    finally:
        plant.close()


def test_the_failing_seed_and_time_are_named_when_a_solver_callback_fails():
    plant = FmuPlant(FmuPlantConfig(path=build_fmu("overflow_tank", 2), interface="me"))
    plant.reset(seeds=np.array([3]))
    with pytest.raises(FMUError, match=r"seed 3"):
        plant.step(np.array([[np.nan]]))  # a NaN input makes the derivative NaN: CVode fails
    plant.close()


@pytest.mark.parametrize(
    ("what", "status", "why", "solver", "expected"),
    [
        (1, 3, 0, (0, 0, 0), "entering event mode returned error"),
        (2, 4, 0, (0, 0, 0), "setting the input returned fatal"),
        (3, 3, 1, (0, 0, 0), "the discrete-state update (state event) returned error"),
        (4, 3, 2, (0, 0, 0), "entering continuous-time mode returned error"),
        (5, 3, 0, (0, 0, 0), "setting the time returned error"),
        (6, 3, 0, (0, 0, 0), "completedIntegratorStep returned error"),
        (10, 0, 3, (0, 0, 0), "the FMU asked to terminate the simulation (step event)"),
        (11, 0, 2, (0, 0, 0), "the event iteration (time event) did not settle after 1000 updates"),
        (12, 0, 0, (0, 0, 0), "1000 events at one instant: time does not advance"),
        (
            15,
            0,
            0,
            (0, 0, 0),
            "the FMU asked to terminate the simulation (completedIntegratorStep)",
        ),
        (
            14,
            3,
            0,
            (2, 3, 3),
            "a model-exchange callback failed at step 0, t = 0.25 (seed 7): fmi2GetDerivatives "
            "returned error",
        ),
        (
            14,
            3,
            0,
            (1, 3, 0),
            "a model-exchange callback failed at step 0, t = 0.25 (seed 7): "
            "fmi2GetContinuousStates returned error",
        ),
        (14, 3, 0, (4, 3, 0), "fmi2GetNominalsOfContinuousStates returned error"),
        (
            13,
            -3,
            0,
            (3, 3, 0),
            "the model-exchange solver failed at step 0, t = 0.25 (seed 7): "
            "fmi2SetContinuousStates returned error",
        ),
    ],
)
def test_a_failure_of_the_compiled_step_is_worded_as_the_event_algorithm_says_it(
    what, status, why, solver, expected
):
    """What the compiled event algorithm reports (esn_fmu.fmu.events: the call, its status, the
    time, the event being handled, the solver's report) becomes the message naming the FMU, the
    step, the time and the seed."""
    from esn_fmu.fmu import events

    plant = FmuPlant(FmuPlantConfig(path=build_fmu("overflow_tank", 2), interface="me"))
    try:
        plant.reset(seeds=np.array([7]))
        failure = plant._me.failure  # what the compiled step fills in
        failure[events.WHAT], failure[events.CODE_STATUS], failure[events.AT_TIME] = (
            what,
            status,
            0.25,
        )
        failure[events.AT_WHY], failure[events.INSTANCE] = why, 0
        failure[events.SOLVER_FAILED : events.SOLVER_CALLBACK + 1] = solver
        message = str(plant._me.error(plant._instances, plant._fail)[2])
    finally:
        plant.close()
    assert message.startswith("FMU overflow_tank-fmi2.fmu: ") and expected in message
    assert "at step 0, t = 0.25 (seed 7)" in message

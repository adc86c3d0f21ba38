"""The model-exchange event algorithm of one communication step, compiled.

:func:`me_steps` takes every instance of a model-exchange plant through ``[t_k, t_{k+1}]`` with the
algorithm ``docs/fmu.md`` describes (the input jump in event mode, CVode to the earliest of the
step's end, the next time event and a state event, ``completedIntegratorStep``, the event iteration
and the solver restart), calling the FMU's functions and CVode's by address
(:func:`esn_fmu.fmu.compiled.call_c`), so a step runs no Python.  It is the one implementation of
that step: :meth:`esn_fmu.fmu.FmuPlant.step` calls it for all its instances and turns a failure it
reports into the error message (what failed, its status, the event it handled, the time).  The event
iteration after initialisation stays in Python (FMI 1 answers its first iteration with what
``fmiInitialize`` returned).

The calls and their order are those of fmpy's ``CVodeSolver`` and of the Python algorithm this
replaced (the same logs, bit for bit: ``tests/esn_fmu/fmu/test_events.py``,
``tests/esn_fmu/fmu/test_compiled.py``). What is per plant travels in one int64 array (``plan``: the
FMI version, the functions' addresses, the input), what is per instance in the rows of the solvers'
tables (:mod:`esn_fmu.fmu.cvode`) and of a float64 state array (the next time event, the events
handled, CVode's returned time); everything is a number or an array, so it is compiled once per
machine and cached.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .compiled import _values, call_c
from .cvode import _load_f64, _load_i32, solver_reset, solver_step

__all__ = ["me_steps", "PLAN", "STATE", "FAILURE", "INFO", "WHY", "CALLS"]

# plan: the FMI version, the addresses (0: the version has no such call), whether
# completedIntegratorStep is
# needed, and whether the inputs and the outputs are FMI 3 Float32 (the solver's own calls are in
# its table; which values of the inputs' and the outputs' buffers are the elements: at_u, at_y)
(
    VERSION,
    ENTER_EVENT,
    UPDATE,
    ENTER_CT,
    SET_TIME,
    COMPLETED,
    SET_U,
    NEEDS_COMPLETED,
    SINGLE_U,
    GET_Y,
    SINGLE_Y,
) = range(11)
PLAN = 11

# each instance's state: the next time event (NaN: none), the events handled, CVode's returned time
NEXT_EVENT, EVENTS, TRET = range(3)
STATE = 3

# a failure: what (below), the FMI status (CVode's flag for 13), the time, the event being handled
# (WHY), the
# instance, and the solver's report of a call that failed around or inside CVode
# (esn_fmu.fmu.cvode.solver_step)
WHAT, CODE_STATUS, AT_TIME, AT_WHY, INSTANCE, SOLVER_FAILED, SOLVER_STATUS, SOLVER_CALLBACK = range(
    8
)
FAILURE = 8

INFO = 48
"""Bytes of the scratch the event calls write into: the discrete-state update's results at 0-31
(FMI 2's ``fmi2EventInfo``, FMI 1's ``fmiEventInfo``, FMI 3's five flags and the time at 8), FMI
1 and 2's ``completedIntegratorStep`` flags at 32-39 (FMI 3's reuse the update's first two
flags)."""

WHY = ("input change", "state event", "time event", "step event")
"""The event an iteration handles, by code (the words of the error messages)."""

CALLS = {
    1: "entering event mode",
    2: "setting the input",
    3: "the discrete-state update ({why})",
    4: "entering continuous-time mode",
    5: "setting the time",
    6: "completedIntegratorStep",
}
"""A failure ``what`` < 10: the call that returned an error status.  The others: 10 the FMU asked
to terminate in an event iteration, 11 an iteration did not settle, 12 time did not advance, 13
CVode failed (with a solver report if a call failed first), 14 a call of the solver's failed (its
report), 15 the FMU asked to terminate from ``completedIntegratorStep``, 16 reading the output
(after the step: the plant names step ``k + 1``)."""

MAX_EVENT_ITERATIONS = 1000
"""Discrete-state updates one event may take, and events one instant may have, before the run
stops."""


@njit(cache=True, nogil=True, forceinline=True)
def _isclose(a, b):
    """``math.isclose(a, b)`` (relative tolerance 1e-9, no absolute tolerance), as CPython
    computes it."""
    if a == b:
        return True
    if np.isinf(a) or np.isinf(b):
        return False
    diff = abs(b - a)
    return diff <= abs(1e-9 * b) or diff <= abs(1e-9 * a)


@njit(cache=True, nogil=True, forceinline=True)
def _update(plan, comp, info):
    """One discrete-state update: ``(status, needs another, terminate, next time event or NaN)``."""
    version = plan[VERSION]
    at = info.ctypes.data
    if (
        version == 3
    ):  # fmi3UpdateDiscreteStates(inst, bool* x5, double*): the flags in bytes 0..4, the time at 8
        status = call_c(plan[UPDATE], (comp, at, at + 1, at + 2, at + 3, at + 4, at + 8))
        return status, info[0] != 0, info[1] != 0, _load_f64(at + 8) if info[4] != 0 else np.nan
    if (
        version == 2
    ):  # fmi2NewDiscreteStates(comp, fmi2EventInfo*): five ints, then the time at byte 24
        status = call_c(plan[UPDATE], (comp, at))
        return (
            status,
            _load_i32(at) != 0,
            _load_i32(at + 4) != 0,
            _load_f64(at + 24) if _load_i32(at + 16) != 0 else np.nan,
        )
    for b in range(
        16
    ):  # fmiEventUpdate(comp, char, fmiEventInfo*) on a fresh struct: five chars, the time at 8
        info[b] = 0
    status = call_c(plan[UPDATE], (comp, np.int8(0), at))
    return status, info[0] == 0, info[3] != 0, _load_f64(at + 8) if info[4] != 0 else np.nan


@njit(cache=True, nogil=True)
def _handle_event(plan, table, state, info, buf_u, vr_u, at_u, t, why, u, reltol, failed):
    """Event mode at ``t``: (the input change, ``why`` 0: set the inputs ``u``), iterate, back to
    continuous time, restart the solver; ``(what, status, time, why)`` of a failure (``what`` 0:
    none)."""
    comp = table[0]
    if plan[ENTER_EVENT] != 0:
        status = call_c(plan[ENTER_EVENT], (comp,))
        if status > 1:
            return np.int64(1), np.int64(status), np.float64(t), np.int64(why)
    if why == 0:
        for j in range(at_u.size):
            buf_u[at_u[j]] = u[j]
        status = _values(plan[VERSION], plan[SET_U], comp, vr_u, buf_u, plan[SINGLE_U] != 0, False)
        if status > 1:
            return np.int64(2), np.int64(status), np.float64(t), np.int64(why)
    settled = False
    for _ in range(MAX_EVENT_ITERATIONS):
        status, needs, terminate, next_event = _update(plan, comp, info)
        if status > 1:
            return np.int64(3), np.int64(status), np.float64(t), np.int64(why)
        if terminate:
            return np.int64(10), np.int64(0), np.float64(t), np.int64(why)
        state[NEXT_EVENT] = next_event
        if not needs:
            settled = True
            break
    if not settled:
        return np.int64(11), np.int64(0), np.float64(t), np.int64(why)
    if plan[ENTER_CT] != 0:
        status = call_c(plan[ENTER_CT], (comp,))
        if status > 1:
            return np.int64(4), np.int64(status), np.float64(t), np.int64(why)
    solver_reset(
        table, t, reltol, failed
    )  # it re-reads the states and nominals, which the event may change
    if failed[0] != 0:
        return np.int64(14), np.int64(failed[1]), np.float64(t), np.int64(why)
    return np.int64(0), np.int64(0), np.float64(t), np.int64(why)


@njit(cache=True, nogil=True)
def _me_step(plan, table, state, info, buf_u, vr_u, at_u, u, t, t_next, reltol, failed):
    """One instance through ``[t, t_next]``; ``(what, status, time, why)`` of a failure (``what``
    0: none)."""
    comp = table[0]
    report = _handle_event(
        plan, table, state, info, buf_u, vr_u, at_u, t, np.int64(0), u, reltol, failed
    )
    if report[0] != 0:
        return report
    time, at_this_instant, instant = t, 0, t
    while time < t_next and not _isclose(time, t_next):
        if time == instant:  # an FMU whose events never let time advance is a fault, not a hang
            at_this_instant += 1
            if at_this_instant > MAX_EVENT_ITERATIONS:
                return np.int64(12), np.int64(0), np.float64(time), np.int64(0)
        else:
            instant, at_this_instant = time, 0
        target, time_event = t_next, False
        next_event = state[NEXT_EVENT]
        if not np.isnan(next_event) and next_event <= t_next:
            target, time_event = next_event, True
            if target <= time:  # due now (announced for the current instant)
                target = time
        state_event = False
        if target > time:
            flag = solver_step(table, target, state[TRET : TRET + 1], failed)
            reached = state[TRET]
            if (
                flag < 0
            ):  # CVode failed (after a failing call, if one did: the error is that call's)
                return np.int64(13), np.int64(flag), np.float64(time), np.int64(0)
            if failed[0] != 0:
                return np.int64(14), np.int64(failed[1]), np.float64(reached), np.int64(0)
            state_event = flag > 0
            time_event = time_event and not state_event and _isclose(reached, target)
            time = reached
        status = call_c(plan[SET_TIME], (comp, time))
        if status > 1:
            return np.int64(5), np.int64(status), np.float64(time), np.int64(0)
        step_event = False
        if plan[NEEDS_COMPLETED] != 0:
            status, step_event, terminate = _completed(plan, comp, info)
            if status > 1:
                return np.int64(6), np.int64(status), np.float64(time), np.int64(0)
            if terminate:
                return np.int64(15), np.int64(0), np.float64(time), np.int64(0)
        if state_event or time_event or step_event:
            why = 1 if state_event else 2 if time_event else 3
            report = _handle_event(
                plan, table, state, info, buf_u, vr_u, at_u, time, why, u, reltol, failed
            )
            if report[0] != 0:
                return report
            state[EVENTS] += 1
    return np.int64(0), np.int64(0), np.float64(time), np.int64(0)


@njit(cache=True, nogil=True, forceinline=True)
def _completed(plan, comp, info):
    """``completedIntegratorStep``: ``(status, enter event mode, terminate)``."""
    version = plan[VERSION]
    at = info.ctypes.data
    if version == 3:  # (inst, bool noSetFMUStatePriorToCurrentPoint, bool*, bool*)
        status = call_c(plan[COMPLETED], (comp, np.int8(1), at, at + 1))
        return status, info[0] != 0, info[1] != 0
    if version == 2:  # (comp, int noSetFMUStatePriorToCurrentPoint, int*, int*)
        status = call_c(plan[COMPLETED], (comp, np.int32(1), at + 32, at + 36))
        return status, _load_i32(at + 32) != 0, _load_i32(at + 36) != 0
    status = call_c(plan[COMPLETED], (comp, at + 32))  # (comp, char* callEventUpdate)
    return status, info[32] != 0, False


@njit(cache=True, nogil=True)
def me_steps(
    plan,
    tables,
    states,
    info,
    buf_u,
    vr_u,
    at_u,
    buf_y,
    vr_y,
    at_y,
    u,
    t,
    t_next,
    reltol,
    y,
    failure,
):
    """Every instance through ``[t, t_next]`` with its inputs ``u[i]`` (one per element of
    ``at_u``, the values of ``buf_u`` the variables ``vr_u`` are set from), then its outputs (in
    the FMU's units, the values ``at_y`` of ``buf_y``) into ``y[i]``, in turn; on a failure
    ``failure`` holds (what, status, time, why, instance) and the instances after it are not
    stepped.  0 or the ``what``."""
    failed = np.zeros(3, dtype=np.int64)
    for i in range(tables.shape[0]):
        code, status, at, why = _me_step(
            plan, tables[i], states[i], info, buf_u, vr_u, at_u, u[i], t, t_next, reltol, failed
        )
        if code == 0:
            status = _values(
                plan[VERSION], plan[GET_Y], tables[i, 0], vr_y, buf_y, plan[SINGLE_Y] != 0, True
            )
            if status > 1:
                code = 16
            else:
                for j in range(at_y.size):
                    y[i, j] = buf_y[at_y[j]]
        if code != 0:
            failure[WHAT], failure[CODE_STATUS], failure[AT_TIME], failure[AT_WHY] = (
                code,
                status,
                at,
                why,
            )
            failure[SOLVER_FAILED], failure[SOLVER_STATUS], failure[SOLVER_CALLBACK] = (
                failed[0],
                failed[1],
                failed[2],
            )
            failure[INSTANCE] = i
            return code
    return 0

"""Model exchange, the Python side: what the compiled step (:func:`esn_fmu.fmu.events.me_steps`)
takes for one FMU, each instance's solver and its first event iteration, and a failed step worded
as an error.

:class:`ModelExchange` is set up once per plant (the addresses of the event calls, the solver's
vector calls and the inputs' and outputs' accessors), given its instances' rows at every
:meth:`ModelExchange.reset`, and steps them all with one call (:meth:`ModelExchange.step`).
"""

from __future__ import annotations

from typing import Any, Callable, Protocol

import numpy as np

from ..errors import FMUError, FmuConfigError
from . import events
from ._binding import Binding, status_name
from .compiled import address_of
from .cvode import TABLE, CompiledCVode
from .events import EVENTS, MAX_EVENT_ITERATIONS, NEXT_EVENT, STATE
from .ports import Port

__all__ = ["ModelExchange", "STATE"]


class Fail(Protocol):
    """The plant's error for a failure (what failed, the seed, the exception, the time)."""

    def __call__(
        self,
        what: str,
        seed: int | None = None,
        exc: BaseException | None = None,
        t: float | None = None,
    ) -> FMUError: ...


class ModelExchange:
    """The model-exchange stepping of one plant's instances (``binding``'s FMU, its inputs
    ``inp`` and outputs ``out``)."""

    def __init__(
        self, binding: Binding, fmu_name: str, md: Any, interface: Any, inp: Port, out: Port
    ) -> None:
        self.binding = binding
        self.nx, self.nz = md.numberOfContinuousStates, md.numberOfEventIndicators
        self.needs_completed_step = bool(getattr(interface, "needsCompletedIntegratorStep", True))
        self.callback_error: BaseException | None = None
        """An exception in a solver callback (ctypes would swallow it), raised after the call."""
        plan = np.zeros(events.PLAN, dtype=np.int64)
        plan[events.VERSION] = binding.version

        def address(slot: int, name: str | None, required: bool = True) -> None:
            if name is None:
                return
            if not hasattr(binding, name):
                if required:
                    raise FmuConfigError(
                        f"FMU {fmu_name}: the library does not export {binding._symbol(name)}"
                    )
                return
            plan[slot] = address_of(getattr(binding, name))

        calls = binding.event_calls
        address(events.ENTER_EVENT, calls["enter_event"])
        address(events.UPDATE, calls["update"])
        address(events.ENTER_CT, calls["enter_ct"])
        address(events.COMPLETED, calls["completed"], required=self.needs_completed_step)
        address(events.SET_TIME, binding.solver_callbacks["set_time"])
        plan[events.SET_U] = address_of(binding.value_function("Set", inp.kind))
        plan[events.NEEDS_COMPLETED] = int(self.needs_completed_step)
        plan[events.SINGLE_U] = int(inp.kind == "Float32")
        plan[events.GET_Y] = address_of(binding.value_function("Get", out.kind))
        plan[events.SINGLE_Y] = int(out.kind == "Float32")
        self.plan = plan
        self.info = np.zeros(events.INFO, dtype=np.uint8)
        self.input = (
            np.array(list(inp.buffer), dtype=np.float64),
            np.array(list(inp.vr), dtype=np.uint32),
            np.array(inp.index, dtype=np.int64),
        )
        self.output = (
            np.array(list(out.buffer), dtype=np.float64),
            np.array(list(out.vr), dtype=np.uint32),
            np.array(out.index, dtype=np.int64),
        )
        self.n_inputs, self.n_outputs = len(inp.index), len(out.index)
        self.failure = np.zeros(events.FAILURE)
        self.reset(0)

    def reset(self, n: int) -> None:
        """Rows for ``n`` instances: the solvers' tables and the steps' state."""
        self.tables = np.zeros((n, TABLE), dtype=np.int64)
        self.state = np.zeros((n, STATE))

    def events(self, n: int) -> np.ndarray:
        """Time, state and step events handled by each of the first ``n`` instances."""
        return self.state[:n, EVENTS].astype(np.int64)

    # -- one instance, after initialisation --------------------------------------------------

    def start(self, inst: Any, row: int, t0: float, config: Any, fail: Fail) -> None:
        """After ``inst`` (the ``row``-th instance) left initialisation mode at ``t0``: its event
        iteration, continuous-time mode, and its solver (``config``'s tolerance and steps)."""
        self._event_iteration(inst, t0, "after initialisation", fail)
        status = self.binding.enter_continuous_time_mode(inst.comp)
        if status > 1:
            raise fail(
                f"entering continuous-time mode returned {status_name(status)}", inst.seed, t=t0
            )
        inst.solver = self._solver(inst, self.tables[row], config, fail)
        self.state[row, NEXT_EVENT] = np.nan if inst.next_event is None else inst.next_event

    def _event_iteration(self, inst: Any, t: float, why: str, fail: Fail) -> None:
        """The iteration after initialisation: update the discrete states until they settle;
        keep the next time event.  (Every later iteration is part of the compiled step.)"""
        for _ in range(MAX_EVENT_ITERATIONS):
            info = self.binding.update_discrete_states(inst.comp)
            if info.status > 1:
                raise fail(
                    f"the discrete-state update ({why}) returned {status_name(info.status)}",
                    inst.seed,
                    t=t,
                )
            if info.terminate:
                raise fail(f"the FMU asked to terminate the simulation ({why})", inst.seed, t=t)
            inst.next_event = info.next_event_time
            if not info.needs_update:
                return
        raise fail(
            f"the event iteration ({why}) did not settle after {MAX_EVENT_ITERATIONS} updates",
            inst.seed,
            t=t,
        )

    def _solver(self, inst: Any, table: np.ndarray, config: Any, fail: Fail) -> CompiledCVode:
        """CVode for one instance, its right-hand side and root function compiled
        (:mod:`esn_fmu.fmu.cvode`), its table the row ``table`` (what the step reads)."""
        comp = inst.comp

        def guarded(name: str, fn: Any) -> Callable[..., None]:
            def call(*args: Any) -> None:
                if self.callback_error is not None:
                    return
                try:
                    status = fn(comp, *args)
                except BaseException as exc:  # ctypes would swallow it: keep it to raise after
                    self.callback_error = exc
                else:
                    if isinstance(status, int) and status > 1:
                        self.callback_error = FMUError(f"{name} returned {status_name(status)}")

            return call

        def record(error: BaseException) -> None:
            if self.callback_error is None:
                self.callback_error = error

        solver = CompiledCVode(
            nx=self.nx,
            nz=self.nz,
            comp=comp,
            functions=self.binding.solver_functions(),
            guard=guarded,
            record=record,
            startTime=config.start_time,
            maxStep=config.max_step or config.step_size,
            relativeTolerance=config.tolerance,
            maxNumSteps=100_000,
            table=table,
        )
        if self.callback_error is not None:  # reading the first states or nominals failed
            error, self.callback_error = self.callback_error, None
            raise fail("a model-exchange callback failed", inst.seed, error, t=config.start_time)
        return solver

    # -- every instance, one communication step ----------------------------------------------

    def step(self, u: np.ndarray, t: float, t_next: float, tolerance: float) -> np.ndarray | None:
        """Every instance from ``t`` to ``t_next`` with its inputs ``u`` ``(n, m)`` (the FMU's
        units); its outputs ``(n, p)``, or ``None`` if the step failed (:meth:`error` says
        why)."""
        n = self.tables.shape[0]
        y = np.empty((n, self.n_outputs))
        code = events.me_steps(
            self.plan,
            self.tables,
            self.state,
            self.info,
            *self.input,
            *self.output,
            u.reshape(n, self.n_inputs),
            t,
            t_next,
            float(tolerance),
            y,
            self.failure,
        )
        return y if code == 0 else None

    @property
    def output_failed(self) -> bool:
        """Whether the failed step failed reading the outputs after it (the plant then names
        step ``k + 1``, as co-simulation does)."""
        return int(self.failure[events.WHAT]) == 16

    def error(self, instances: list[Any], fail: Fail) -> tuple[Any, int, FMUError | None]:
        """The failed step's instance, status, and error worded as ever (``None`` when reading the
        outputs failed: the plant words that one, :attr:`output_failed`)."""
        failure = self.failure
        what, status, t = (
            int(failure[events.WHAT]),
            int(failure[events.CODE_STATUS]),
            float(failure[events.AT_TIME]),
        )
        inst = instances[int(failure[events.INSTANCE])]
        if what == 16:
            return inst, status, None
        why = events.WHY[int(failure[events.AT_WHY])]
        if what in events.CALLS:
            text = f"{events.CALLS[what].format(why=why)} returned {status_name(status)}"
            return inst, status, fail(text, inst.seed, t=t)
        texts = {
            10: f"the FMU asked to terminate the simulation ({why})",
            11: f"the event iteration ({why}) did not settle after {MAX_EVENT_ITERATIONS} updates",
            12: f"{MAX_EVENT_ITERATIONS} events at one instant: time does not advance",
            15: "the FMU asked to terminate the simulation (completedIntegratorStep)",
        }
        if what in texts:
            return inst, status, fail(texts[what], inst.seed, t=t)
        error: BaseException | None = inst.solver.reported(
            failure[events.SOLVER_FAILED : events.SOLVER_CALLBACK + 1]
        )
        if what == 13:  # CVode failed: the error is a call's that failed before, if one did
            cause = error or RuntimeError(inst.solver.cvode_error())
            return inst, status, fail("the model-exchange solver failed", inst.seed, cause, t=t)
        return inst, status, fail("a model-exchange callback failed", inst.seed, error, t=t)

"""The plant loops a :class:`~esn_fmu.simulation.Simulation` steps: the fused kernel over a
built-in plant's coefficients (:class:`FusedLoop`), and a plant object stepped through the protocol
(:class:`StepperLoop`, its compiled step where it has one)."""

from __future__ import annotations


import logging
import threading
import time

import numpy as np

from plant_models import PlantSpec

from .controller import ControllerState
from .errors import ConfigError, EsnFmuError
from .kernel import controller_step_batch, fused_block, over_seeds
from .plants import Plant, checked_plant_state
from .protocol import CompiledStep, batch_rows

logger = logging.getLogger("esn_fmu.simulation")

compile_logger = logging.getLogger("esn_fmu.compile")
"""Says when a compiled kernel is first used in a process: compiled (seconds) or loaded from
numba's cache."""


COMPILE_NOTICE_AFTER = 2.0
"""Seconds a kernel's first call may take before it is said to be compiling (loading from the
cache takes < 1 s)."""


def _timed_first_call(kernel, call):
    """Run ``call()``; on the kernel's first use in this process, log whether it compiled or hit the
    cache.

    A first call still running after :data:`COMPILE_NOTICE_AFTER` seconds is compiling (after an
    install or an update: a few seconds per kernel): that is said while it happens, not only
    afterwards.
    """
    if kernel.signatures:
        return call()
    started = time.perf_counter()

    def still_compiling() -> None:
        if (
            not kernel.signatures
        ):  # once compiled or loaded it has a signature: a long first block is not a compile
            compile_logger.info(
                "%s: compiling for this machine (first use after an install or an update, a few "
                "seconds; numba caches it for later runs)",
                kernel.__name__,
            )

    notice = threading.Timer(COMPILE_NOTICE_AFTER, still_compiling)
    notice.daemon = True
    notice.start()
    try:
        result = call()
    finally:
        notice.cancel()
    if sum(kernel.stats.cache_misses.values()):
        compile_logger.info(
            "%s: compiled in %.1f s (first use; numba caches it for later runs)",
            kernel.__name__,
            time.perf_counter() - started,
        )
    else:
        compile_logger.debug(
            "%s: loaded from numba's cache in %.2f s",
            kernel.__name__,
            time.perf_counter() - started,
        )
    return result


class FusedLoop:
    """Built-in plant and controller in one compiled kernel (the fast path)."""

    def __init__(self, spec: PlantSpec, n_seeds: int) -> None:
        self._before, self._after, self._switch = spec.coefficient_table()
        self._y = np.zeros((n_seeds, 1))  # the built-in plants' one output, batch first
        self._y_prev = np.zeros((n_seeds, 1))

    def reset(self) -> None:
        self._y[:] = 0.0
        self._y_prev[:] = 0.0

    def start_histories(self, state: ControllerState) -> None:
        """The built-in plants rest at ``y = 0`` with ``ū = 0``: the histories are already zero."""

    def plant_state(self) -> np.ndarray:
        """``[y_k, y_{k-1}]`` per seed, as :meth:`esn_fmu.plants.BuiltinPlant.state` gives it."""
        return np.concatenate([self._y, self._y_prev], axis=1)

    def restore_plant(self, state: np.ndarray | None, k: int) -> bool:
        """Put the plant's saved state back (after :meth:`reset`); False without one (it stays at
        rest)."""
        if state is None:
            return False
        state = checked_plant_state(state, 2, "the built-in plant")
        self._y[:, 0], self._y_prev[:, 0] = state[:, 0], state[:, 1]
        return True

    def advance(
        self,
        state: ControllerState,
        law: int,
        leak: float,
        k0: int,
        n: int,
        y_ref: np.ndarray,
        noise: np.ndarray,
        u_given: np.ndarray,
        out: np.ndarray,
    ) -> None:
        def block(seeds: slice) -> None:
            fused_block(
                k0,
                n,
                law,
                leak,
                self._y[seeds],
                self._y_prev[seeds],
                self._before,
                self._after,
                self._switch,
                y_ref,
                noise[seeds],
                u_given[seeds],
                *state.groups(seeds),
                out[seeds],
            )

        _timed_first_call(fused_block, lambda: over_seeds(len(self._y), block))

    def close(self) -> None:
        pass


class PlantFailed(Exception):
    """Raised by :meth:`StepperLoop.advance` when the plant fails at block-local step ``completed -
    1``.

    The rows ``0 .. completed - 1`` of the block are valid (the last one holds the input the plant
    failed on); ``cause`` is the plant's exception.
    """

    def __init__(self, cause: BaseException, completed: int) -> None:
        super().__init__(str(cause))
        self.cause = cause
        self.completed = completed


class StepperLoop:
    """Any plant, stepped once per sample for every seed (the general stepper)."""

    def __init__(self, plant: Plant, seeds: np.ndarray) -> None:
        self.plant = plant
        self._seeds = seeds
        layout = plant.signals()
        self._m, self._p = layout.m, layout.p
        self._y = np.zeros((len(seeds), self._p))
        self._u_bar = np.zeros((len(seeds), self._m))
        self._compiled: CompiledStep | None = None
        self.record_schema: dict[str, np.dtype] = dict(plant.record_schema)
        """Extra plant variables logged every step (FMU ``record=``): name -> dtype."""
        self.recorded: dict[str, np.ndarray] = {}
        """The recorded variables of the last :meth:`advance`, each ``(n_seeds, n)``, aligned
        with ``y``."""

    def _outputs(self, y: object, call: str) -> np.ndarray:
        """What the plant's ``call`` returned, which must be ``(n_seeds, p)``
        (:func:`esn_fmu.protocol.batch_rows`)."""
        return batch_rows(y, (len(self._seeds), self._p), f"{self.plant!r}.{call}() returned y")

    def reset(self) -> None:
        self._y = self._outputs(self.plant.reset(seeds=self._seeds), "reset")
        self._compiled = self.plant.compiled_step()

    def start_histories(self, state: ControllerState) -> None:
        """The plant has been at rest: ``ỹ``'s history is ``y_0``, ``ū``'s and ``u^f``'s the rest
        input."""
        state.histories.y_window[:] = self._y[:, :, None]
        state.histories.u_window[:] = state.u_rest[None, :, None]
        state.histories.u_f_prev[:] = state.u_rest[None, :]

    def plant_state(self) -> np.ndarray | None:
        """The plant's state (:meth:`esn_fmu.protocol.Plant.state`), or None if it cannot hand it
        over."""
        return self.plant.state()

    def restore_plant(self, state: np.ndarray | None, k: int) -> bool:
        """Put the plant's saved state back (after :meth:`reset`); False if it cannot take one
        (its ``restore`` refuses with ``NotImplementedError``: it stays at rest)."""
        if state is None:
            return False
        try:
            self.plant.restore(state, k)
        except NotImplementedError:
            return False
        self._y = np.asarray(state[:, : self._p], dtype=np.float64).copy()
        self._compiled = self.plant.compiled_step()
        return True

    def advance(
        self,
        state: ControllerState,
        law: int,
        leak: float,
        k0: int,
        n: int,
        y_ref: np.ndarray,
        noise: np.ndarray,
        u_given: np.ndarray,
        out: np.ndarray,
    ) -> None:
        if self._compiled is not None:
            self._advance_compiled(state, law, leak, k0, n, y_ref, noise, u_given, out)
            return
        groups = state.groups()
        record = {
            name: np.zeros((len(self._seeds), n), dtype=dtype)
            for name, dtype in self.record_schema.items()
        }
        self.recorded = record
        for kk in range(n):
            for name, values in self.plant.recorded().items() if record else ():
                record[name][:, kk] = values  # at t_k, like y_k
            step_args = (
                k0 + kk,
                kk,
                law,
                leak,
                self._y,
                y_ref,
                noise,
                u_given,
                *groups,
                out,
                self._u_bar,
            )
            if (
                kk == 0
            ):  # the first step of a block may be the kernel's first use: time its compilation
                _timed_first_call(controller_step_batch, lambda: controller_step_batch(*step_args))
            else:
                controller_step_batch(*step_args)
            # diverged seeds are frozen: their plants get the rest input and their outputs are not
            # used
            applied = np.where(state.diverged_at[:, None] < 0, self._u_bar, state.u_rest[None, :])
            try:
                self._y = self._outputs(self.plant.step(applied), "step")
            except EsnFmuError as exc:
                if isinstance(exc, ConfigError):
                    raise
                raise PlantFailed(exc, kk + 1) from exc

    def _advance_compiled(
        self,
        state: ControllerState,
        law: int,
        leak: float,
        k0: int,
        n: int,
        y_ref: np.ndarray,
        noise: np.ndarray,
        u_given: np.ndarray,
        out: np.ndarray,
    ) -> None:
        """The block in one compiled loop (the plant's :class:`~esn_fmu.protocol.CompiledStep`):
        the same steps as below."""
        c = self._compiled
        counter = (
            self.plant.step_counter
            if self.plant.step_counter is not None
            else np.zeros(1, dtype=np.int64)
        )
        failures: list[tuple[int, int, int, int, float]] = []

        def block(seeds: slice) -> None:
            failure = np.zeros(5)
            c.block(
                k0,
                n,
                law,
                leak,
                self._y[seeds],
                y_ref,
                noise[seeds],
                u_given[seeds],
                state.groups(seeds),
                out[seeds],
                *c.args(seeds),
                state.u_rest,
                counter,
                failure,
            )
            if failure[2] != 0:
                kk, i, code, status, y = failure
                failures.append((int(kk), seeds.start + int(i), int(code), int(status), float(y)))

        c.start(n)
        _timed_first_call(c.block, lambda: over_seeds(len(self._y), block))
        # the first failing step, its first failing seed: what one loop over all seeds meets first
        if failures:
            kk, i, code, status, y = min(failures)
            self.recorded = c.recorded(kk + 1)
            raise PlantFailed(
                c.failure(k0 + kk, i, code, status, y), kk + 1
            )  # sets the plant's own counter
        self.recorded = c.recorded(n)
        c.advanced(n)

    def close(self) -> None:
        self.plant.close()

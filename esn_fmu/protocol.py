"""The plant protocol: everything the core calls on a plant, and a base class with the defaults.

A plant is stepped in lockstep for a batch of seeds (batch axis first).  It declares its ``m``
inputs and ``p`` outputs in ``signals()`` (:class:`esn_fmu.signals.SignalLayout`, one input ``u``
and one output ``y`` by default).  The values it takes and returns are in the controller's units
(``scaling()`` says how they map to the plant's own).  One shape, whatever ``m`` and ``p``: an
input is ``(n_seeds, m)``, an output ``(n_seeds, p)`` (batch first, one column per signal; a plant
with one input reads ``u_bar[:, 0]``):

* ``signals()``: the plant's inputs and outputs, named (an FMU's variables): the log's columns,
  the kernel's rows and the maps into plant units derive from them;
* ``reset(*, seeds) -> y0``: back to rest for a batch of seeds; returns ``y_0``;
* ``step(u_bar) -> y``: apply ``ū_k`` for one sample; returns ``y_{k+1}``;
* ``close()``: release resources (idempotent);
* ``describe() -> dict``: what ran, as JSON (``run.json`` records it, ``--resume`` compares it);
* ``record_schema``: the extra variables logged every step, name -> numpy dtype (may be empty),
  and ``recorded()``: their values at the last communication point, each ``(n_seeds,)``;
* ``seed_columns()``: columns the plant adds to the seed table (``events`` for model exchange);
* ``check_batch_size(n)``: refuse a batch this plant cannot hold (an FMU instantiable once);
* ``actuator_range()``: the range ``(u_min, u_max)`` the controller clips ``ū`` to (the paper's
  ``f_sat``, :data:`F_SAT`, unless the plant's actuator says otherwise): two arrays of ``m``, one
  bound per input;
* ``scaling()``: the maps between the plant's units and the controller's normalised units and the
  input the plant rests at (:class:`esn_fmu.scaling.Scaling`; :data:`~esn_fmu.scaling.IDENTITY`
  unless the plant is scaled);
* ``compiled_step()``: ``None``, or a :class:`CompiledStep` that steps the plant from compiled code
  (an FMU's co-simulation; :class:`esn_fmu.simulation.StepperLoop` runs it), made after ``reset``;
* ``step_counter``: ``None``, or a one-element int64 array the plant writes the step it is about
  to take into, so a coordinating process can name the step a crash happened at;
* ``state()``: ``None`` (the plant cannot hand its state over), or its state after the last step as
  an array ``(n_seeds, n_state)``, whose first ``p`` columns are the outputs the plant last
  returned,
  and ``restore(state, k)``: put such a state back, the next step being step ``k`` (a run continued
  from a saved one, ``init_from=``).

:class:`PlantBase` gives every member but ``reset``, ``step`` and ``close`` its default;
:func:`esn_fmu.plants.check_plant` checks the whole contract.  The core calls no member that
is not declared here (no ``getattr`` on plants).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Protocol, runtime_checkable

import numpy as np

from .errors import ConfigError
from .scaling import IDENTITY, Scaling
from .signals import SISO, SignalLayout

__all__ = [
    "Plant",
    "PlantBase",
    "CompiledStep",
    "PLANT_MEMBERS",
    "F_SAT",
    "batch_rows",
    "missing_members",
]

F_SAT = (0.0, float("inf"))
"""The paper's saturation ``f_sat(u) = max(u, 0)`` (section 3.1) as an actuator range of ``ū``."""


@runtime_checkable
class Plant(Protocol):
    """A plant stepped in lockstep for a batch of seeds (see the module docstring)."""

    step_counter: np.ndarray | None

    def signals(self) -> SignalLayout: ...

    def reset(self, *, seeds: np.ndarray) -> np.ndarray: ...

    def step(self, u_bar: np.ndarray) -> np.ndarray: ...

    def close(self) -> None: ...

    def describe(self) -> dict[str, Any]: ...

    @property
    def record_schema(self) -> dict[str, np.dtype]: ...

    def recorded(self) -> dict[str, np.ndarray]: ...

    def seed_columns(self) -> dict[str, np.ndarray]: ...

    def check_batch_size(self, n: int) -> None: ...

    def actuator_range(self) -> tuple[np.ndarray, np.ndarray]: ...

    def scaling(self) -> Scaling: ...

    def compiled_step(self) -> "CompiledStep | None": ...

    def state(self) -> np.ndarray | None: ...

    def restore(self, state: np.ndarray, k: int) -> None: ...


class CompiledStep(NamedTuple):
    """A plant stepped from compiled code (an FMU's co-simulation, :mod:`esn_fmu.fmu.compiled`).

    ``block`` is a compiled loop called for a slice ``seeds`` of the seeds (slices run in threads at
    once, :func:`esn_fmu.kernel.over_seeds`) as ``block(k0, n, law, leak, y, y_ref, noise, u_given,
    controller, out, *args(seeds), u_rest, step_counter, failure)``, every per-seed array given for
    the slice only (``controller``: the controller's four groups; the plant's own ``args(seeds)``
    too, a few typed records: for an FMU its calls, its input and output variables with their
    maps, its recorded variables, their raw values and its clock); it returns the steps it
    completed. ``advanced(n)`` is told them, and ``failure(k, i, code, status, y)`` makes the error
    for a failed step ``k`` of seed index ``i`` (of all seeds). ``start(n)`` is called before a
    block of ``n`` steps, and ``recorded(done)`` gives the plant's recorded variables at the
    block's first ``done`` steps, each ``(n_seeds, done)`` (empty without any).
    """

    block: Any
    args: Callable[[slice], tuple]
    advanced: Callable[[int], None]
    failure: Callable[[int, int, int, int, float], Exception]
    start: Callable[[int], None]
    recorded: Callable[[int], dict[str, np.ndarray]]


PLANT_MEMBERS = (
    "reset",
    "step",
    "close",
    "describe",
    "record_schema",
    "recorded",
    "seed_columns",
    "check_batch_size",
    "actuator_range",
    "scaling",
    "compiled_step",
    "step_counter",
    "state",
    "restore",
    "signals",
)
"""Every member of :class:`Plant` (a test checks this list against the protocol)."""


def batch_rows(values: Any, shape: tuple[int, int], what: str) -> np.ndarray:
    """``values`` as float64, which must have the protocol's one shape ``shape`` (``(n_seeds, m)``
    for inputs, ``(n_seeds, p)`` for outputs); any other is a :class:`ConfigError` saying
    ``what`` had which shape."""
    values = np.array(values, dtype=np.float64)
    if values.shape != shape:
        raise ConfigError(
            f"{what} of shape {values.shape}, expected {shape}: the plant protocol's signals are "
            "batch first, one column per signal (esn_fmu.protocol)"
        )
    return values


def missing_members(plant: object) -> list[str]:
    """The protocol members ``plant`` lacks (empty for a plant)."""
    return [name for name in PLANT_MEMBERS if not hasattr(plant, name)]


class PlantBase:
    """Defaults for everything in :class:`Plant` but ``reset``, ``step`` and ``close``.

    Subclass it for a plant of your own: no recorded variables, no seed columns, any batch
    size, and ``describe()`` naming the class (override it to record the plant's parameters).
    """

    step_counter: np.ndarray | None = None

    def describe(self) -> dict[str, Any]:
        """What ran: ``{"class": "module.Class"}`` (override to add the plant's parameters)."""
        cls = type(self)
        return {"class": f"{cls.__module__}.{cls.__qualname__}"}

    @property
    def record_schema(self) -> dict[str, np.dtype]:
        return {}

    def signals(self) -> SignalLayout:
        """One input ``u`` and one output ``y``."""
        return SISO

    def recorded(self) -> dict[str, np.ndarray]:
        return {}

    def seed_columns(self) -> dict[str, np.ndarray]:
        return {}

    def check_batch_size(self, n: int) -> None:
        return None

    def actuator_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The paper's ``f_sat`` for every input: ``ū >= 0``, no upper limit."""
        m = self.signals().m
        return np.full(m, F_SAT[0]), np.full(m, F_SAT[1])

    def scaling(self) -> Scaling:
        """No scaling: the controller works in the plant's units, and ``ū``'s history starts at
        0."""
        return IDENTITY

    def compiled_step(self) -> "CompiledStep | None":
        """None: the plant is stepped from Python (:meth:`step`)."""
        return None

    def state(self) -> np.ndarray | None:
        """None: this plant cannot hand its state over (a continued run restarts it from rest)."""
        return None

    def restore(self, state: np.ndarray, k: int) -> None:
        """Refuse: a plant whose :meth:`state` is None has none to restore."""
        raise NotImplementedError(
            f"{type(self).__name__} cannot restore a state (its state() is None)"
        )

    def note_step(self, k: int) -> None:
        """Write ``k`` into :attr:`step_counter`, if a coordinator gave one."""
        if self.step_counter is not None:
            self.step_counter[0] = k

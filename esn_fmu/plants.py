"""The plant protocol, the built-in plants behind it, and a conformance checker.

A plant is anything with

* ``reset(*, seeds) -> y0``: back to rest for a batch of seeds; returns ``y_0``, shape ``(n_seeds,)``;
* ``step(u_bar) -> y``: apply ``ū_k`` (shape ``(n_seeds,)``) for one sample; returns ``y_{k+1}``;
* ``close()``: release resources (idempotent).

Built-in plants are pure transition functions (:mod:`plant_models.nonlinear`)
wrapped by :class:`BuiltinPlant`; FMU plants (:mod:`esn_fmu.fmu`) look the
same from outside.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import TYPE_CHECKING, Any, Iterator, Protocol, overload, runtime_checkable

import numpy as np
from numba import njit

from plant_models import PlantSpec, PlantSpecError
from plant_models import builtin_plant_spec as _builtin_plant_spec
from plant_models.nonlinear import nonlinear_transition

from .errors import ConfigError, EsnFmuError

if TYPE_CHECKING:
    from .fmu import FmuArchive, FmuPlant, FmuPlantConfig


@contextmanager
def plant_errors() -> Iterator[None]:
    """Turn ``plant_models``' errors into the core's :class:`ConfigError` (``plant_models`` imports nothing of ours)."""
    try:
        yield
    except PlantSpecError as exc:
        raise ConfigError(str(exc)) from None


def builtin_plant_spec(name: str, **kwargs: Any) -> PlantSpec:
    """A built-in plant by name: ``nonlinear1``, ``nonlinear2``, or ``switching`` (with ``switch_step``).

    Examples
    --------
    >>> builtin_plant_spec("switching", switch_step=2000).switch_step
    2000
    """
    with plant_errors():
        return _builtin_plant_spec(name, **kwargs)

__all__ = ["Plant", "BuiltinPlant", "open_plant", "check_plant", "PlantCheckError"]


@runtime_checkable
class Plant(Protocol):
    """A SISO plant stepped in lockstep for a batch of seeds."""

    def reset(self, *, seeds: np.ndarray) -> np.ndarray: ...

    def step(self, u_bar: np.ndarray) -> np.ndarray: ...

    def close(self) -> None: ...


@njit(cache=True)
def _transition_batch(y, y_prev, u_bar, coeffs):
    out = np.empty_like(y)
    for i in range(y.shape[0]):
        out[i] = nonlinear_transition(y[i], y_prev[i], u_bar[i], coeffs)
    return out


class BuiltinPlant:
    """A built-in nonlinear plant (Nonlinear 1, Nonlinear 2 or switching) behind the plant protocol.

    Examples
    --------
    >>> from plant_models import builtin_plant_spec
    >>> plant = BuiltinPlant(builtin_plant_spec("nonlinear1"))
    >>> plant.reset(seeds=np.arange(2))
    array([0., 0.])
    >>> plant.step(np.array([0.155, 0.0])).round(3)
    array([0.966, 0.   ])
    """

    def __init__(self, spec: PlantSpec) -> None:
        self.spec = spec
        self._before, self._after, self._switch = spec.coefficient_table()
        self._y = np.zeros(0)
        self._y_prev = np.zeros(0)
        self._k = 0

    def reset(self, *, seeds: np.ndarray) -> np.ndarray:
        n = len(seeds)
        self._y = np.zeros(n)
        self._y_prev = np.zeros(n)
        self._k = 0
        return self._y.copy()

    def step(self, u_bar: np.ndarray) -> np.ndarray:
        coeffs = self._before if self._k < self._switch else self._after
        y_next = _transition_batch(self._y, self._y_prev, np.ascontiguousarray(u_bar, dtype=np.float64), coeffs)
        self._y_prev, self._y = self._y, y_next
        self._k += 1
        return y_next.copy()

    def close(self) -> None:
        self._y = np.zeros(0)

    def __repr__(self) -> str:
        return f"BuiltinPlant({self.spec.name!r})"


@overload
def open_plant(spec: PlantSpec, archive: None = None) -> "BuiltinPlant": ...
@overload
def open_plant(spec: "FmuPlantConfig", archive: "FmuArchive | None" = None) -> "FmuPlant": ...


def open_plant(spec: "PlantSpec | FmuPlantConfig", archive: "FmuArchive | None" = None) -> "BuiltinPlant | FmuPlant":
    """The plant object a plant spec describes (the one place plants are built from a spec).

    A :class:`~plant_models.PlantSpec` gives a :class:`BuiltinPlant`; an
    :class:`~esn_fmu.fmu.FmuPlantConfig` gives an :class:`~esn_fmu.fmu.FmuPlant`, reusing
    ``archive`` (an FMU already opened and extracted) when given.

    Examples
    --------
    >>> open_plant(builtin_plant_spec("nonlinear2"))
    BuiltinPlant('nonlinear2')
    """
    if isinstance(spec, PlantSpec):
        if archive is not None:
            raise ConfigError("archive= is for FMU plants; a built-in plant has none")
        return BuiltinPlant(spec)
    from .fmu import FmuPlant, FmuPlantConfig

    if not isinstance(spec, FmuPlantConfig):
        raise ConfigError(f"a plant is a PlantSpec or an FmuPlantConfig, not {type(spec).__name__}")
    return FmuPlant(spec, archive)


class PlantCheckError(EsnFmuError, AssertionError):
    """A plant does not follow the plant protocol."""


def check_plant(plant: Plant, *, n_seeds: int = 3, steps: int = 20, u_level: float = 0.2) -> None:
    """Check that ``plant`` follows the protocol (in the spirit of Gymnasium's ``check_env``).

    Checks: the methods exist; ``reset`` and ``step`` return finite float arrays
    of shape ``(n_seeds,)``; a reset replays the same trajectory for the same
    inputs (determinism); each seed's trajectory does not depend on the other
    seeds' inputs (batch independence); ``close`` can be called twice.

    Raises
    ------
    PlantCheckError
        Naming the first check that failed.
    """
    for name in ("reset", "step", "close"):
        if not callable(getattr(plant, name, None)):
            raise PlantCheckError(f"{plant!r} has no method {name}()")
    seeds = np.arange(n_seeds, dtype=np.int64)
    rng = np.random.default_rng(12345)
    inputs = u_level * (1.0 + 0.5 * rng.standard_normal((steps, n_seeds))).clip(0.0)

    def rollout(u_seq: np.ndarray) -> np.ndarray:
        y0 = np.asarray(plant.reset(seeds=seeds))
        _check_output(plant, "reset", y0, n_seeds)
        ys = [y0]
        for k in range(u_seq.shape[0]):
            y = np.asarray(plant.step(u_seq[k].copy()))
            _check_output(plant, f"step {k}", y, n_seeds)
            ys.append(y)
        return np.stack(ys, axis=1)

    first = rollout(inputs)
    again = rollout(inputs)
    if not np.array_equal(first, again):
        raise PlantCheckError(f"{plant!r}: a reset does not replay the same trajectory for the same inputs")
    other = inputs.copy()
    other[:, 1:] = 0.0
    changed = rollout(other)
    if not np.array_equal(changed[0], first[0]):
        raise PlantCheckError(f"{plant!r}: seed 0's output changed when only the other seeds' inputs changed")
    plant.close()
    plant.close()


def _check_output(plant: Plant, where: str, y: np.ndarray, n: int) -> None:
    if y.shape != (n,):
        raise PlantCheckError(f"{plant!r} {where}: returned shape {y.shape}, expected ({n},)")
    if not np.issubdtype(y.dtype, np.floating):
        raise PlantCheckError(f"{plant!r} {where}: returned dtype {y.dtype}, expected a float array")
    if not np.isfinite(y).all():
        raise PlantCheckError(f"{plant!r} {where}: returned non-finite values {y}")

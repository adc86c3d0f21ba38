"""The built-in plants behind the plant protocol, the one plant factory, and a conformance checker.

The protocol itself (every member the core calls) is :mod:`esn_fmu.protocol`.  Built-in plants
are pure transition functions (:mod:`plant_models.nonlinear`) wrapped by :class:`BuiltinPlant`;
FMU plants (:mod:`esn_fmu.fmu`) look the same from outside.
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING, Any, overload

import numpy as np
from numba import njit

from plant_models import PlantSpec
from plant_models.nonlinear import nonlinear_transition

from .config import MimoPlantConfig, builtin_plant_spec, plant_errors
from .errors import ConfigError, EsnFmuError
from .scaling import (
    Scaling,
    identification_inputs,
    input_map,
    output_map,
    reached_regions,
    visited_output,
)
from .signals import SignalLayout
from .protocol import PLANT_MEMBERS, Plant, PlantBase, missing_members

if TYPE_CHECKING:
    from .fmu import FmuArchive, FmuPlant, FmuPlantConfig
    from .fmu.archive import ParsedDescription

__all__ = [
    "Plant",
    "PlantBase",
    "BuiltinPlant",
    "open_plant",
    "check_plant",
    "MimoPlant",
    "require_plant",
    "describe",
    "PlantCheckError",
    "builtin_plant_spec",
    "plant_errors",
]


@njit(cache=True)
def _transition_batch(y, y_prev, u_bar, coeffs):
    out = np.empty_like(y)
    for i in range(y.shape[0]):
        out[i] = nonlinear_transition(y[i], y_prev[i], u_bar[i], coeffs)
    return out


class BuiltinPlant(PlantBase):
    """A built-in nonlinear plant (Nonlinear 1, Nonlinear 2 or switching) behind the plant protocol.

    Examples
    --------
    >>> from plant_models import builtin_plant_spec
    >>> plant = BuiltinPlant(builtin_plant_spec("nonlinear1"))
    >>> plant.reset(seeds=np.arange(2))  # (n_seeds, p)
    array([[0.],
           [0.]])
    >>> plant.step(np.array([[0.155], [0.0]])).round(3)  # ū (n_seeds, m) -> y (n_seeds, p)
    array([[0.966],
           [0.   ]])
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
        return self._y[:, None].copy()

    def step(self, u_bar: np.ndarray) -> np.ndarray:
        coeffs = self._before if self._k < self._switch else self._after
        u = np.ascontiguousarray(np.asarray(u_bar, dtype=np.float64)[:, 0])
        y_next = _transition_batch(self._y, self._y_prev, u, coeffs)
        self._y_prev, self._y = self._y, y_next
        self._k += 1
        return y_next[:, None].copy()

    def close(self) -> None:
        self._y = np.zeros(0)

    def state(self) -> np.ndarray:
        """``[y_k, y_{k-1}]`` of every seed, ``(n_seeds, 2)`` (the fused kernel's plant state
        too)."""
        return np.stack([self._y, self._y_prev], axis=1)

    def restore(self, state: np.ndarray, k: int) -> None:
        state = checked_plant_state(state, 2, repr(self))
        self._y, self._y_prev = state[:, 0].copy(), state[:, 1].copy()
        self._k = int(k)

    def describe(self) -> dict[str, Any]:
        """The plant spec (its name and coefficients), as ``run.json`` records a built-in plant."""
        return self.spec.to_dict()

    def __repr__(self) -> str:
        return f"BuiltinPlant({self.spec.name!r})"


def checked_plant_state(state: np.ndarray, width: int, plant: str) -> np.ndarray:
    """A saved plant state of ``width`` values per seed, as float64; any other is a
    :class:`ConfigError` (a saved run changed or damaged, or of another plant)."""
    state = np.asarray(state, dtype=np.float64)
    if state.ndim != 2 or state.shape[1] != width:
        found = state.shape[1] if state.ndim == 2 else state.shape
        raise ConfigError(
            f"the saved state of {plant} has {found} values per seed, this plant's has {width}: "
            "the saved run was changed or damaged, or is of another plant"
        )
    return state


class MimoPlant(PlantBase):
    """A plant with several inputs and outputs (:mod:`plant_models.mimo`: the quadruple tank, the
    two-zone and the mixing plant), in its engineering units, behind the plant protocol.

    ``reference`` is the level each output is to reach (plant units, one per output), or
    ``region`` the lowest and highest level a varying reference asks of each output: the maps
    into the controller's units take each input's declared range onto ``ū`` in [0, 1] and each
    output's region from its rest value to that level (or across that region), widened as an
    FMU's ``visited`` scaling widens it (:func:`esn_fmu.scaling.visited_output`), onto ``y`` in
    [0, 7]; without either (a reference on the normalised range), what each output reaches
    driven open loop through the corners of the inputs' ranges (:attr:`reached`).  As an FMU
    plant does, it takes and returns the controller's units (the logs are in the plant's, through
    :meth:`scaling`).  ``parameters`` change the model's parameters by name.

    Examples
    --------
    >>> plant = MimoPlant("quadruple_tank", reference=(14.0, 11.0))
    >>> plant.signals().inputs, plant.signals().outputs
    (('v1', 'v2'), ('h1', 'h2'))
    >>> plant.reset(seeds=np.arange(2)).shape  # both outputs, in the controller's units
    (2, 2)
    """

    def __init__(
        self,
        name: str,
        *,
        reference: tuple[float, ...] | None = None,
        region: tuple[tuple[float, float], ...] | None = None,
        parameters: dict[str, float] | None = None,
    ) -> None:
        from plant_models.mimo import mimo_model

        try:
            self.model = mimo_model(name)
            self.parameters = self.model.parameter_values(**(parameters or {}))
        except KeyError as exc:
            raise ConfigError(str(exc.args[0])) from None
        self._changes = dict(parameters or {})
        if reference is not None and len(reference) != self.model.p:
            raise ConfigError(
                f"reference={reference!r}: {self.model.name} has {self.model.p} outputs"
            )
        if region is not None and (reference is not None or len(region) != self.model.p):
            raise ConfigError(
                f"region={region!r}: give {self.model.name}'s {self.model.p} outputs a "
                "(lowest, highest) each, and no reference with it"
            )
        self.reference = None if reference is None else tuple(float(v) for v in reference)
        self.region = (
            tuple((float(low), float(high)) for low, high in region)
            if region is not None
            else None
            if reference is None
            else tuple((v, v) for v in self.reference)
        )
        """Each output's ``(lowest, highest)`` reference (plant units), or ``None``."""
        self.reached = self._reached() if self.region is None else None
        """Without a region (a reference on the normalised range): what each output reaches
        driven open loop through the corners of the inputs' ranges, as an FMU's is found
        (:func:`esn_fmu.scaling.identification_inputs`; ``None`` per output that did not move)."""
        self._x = np.zeros((0, len(self.model.states)))
        maps = self.scaling()
        self._u_scale, self._u_offset = np.array(maps.input_maps(self.model.m)).T
        self._y_scale, self._y_offset = np.array(maps.output_maps(self.model.p)).T

    def signals(self) -> SignalLayout:
        return SignalLayout(
            tuple(s.name for s in self.model.inputs), tuple(s.name for s in self.model.outputs)
        )

    def _normalised_outputs(self) -> np.ndarray:
        return self._y_scale * self.model.output(self._x, self.parameters) + self._y_offset

    def reset(self, *, seeds: np.ndarray) -> np.ndarray:
        self._x = self.model.start_states(len(seeds))
        return self._normalised_outputs()

    def step(self, u_bar: np.ndarray) -> np.ndarray:
        u_bar = np.asarray(u_bar, dtype=np.float64).reshape(self._x.shape[0], self.model.m)
        self._x = self.model.advance(
            self._x, self._u_scale * u_bar + self._u_offset, self.parameters
        )
        return self._normalised_outputs()

    def close(self) -> None:
        self._x = np.zeros((0, len(self.model.states)))

    def actuator_range(self) -> tuple[np.ndarray, np.ndarray]:
        """Each input's declared range, in the controller's units."""
        low = np.array([float(s.min) for s in self.model.inputs])
        high = np.array([float(s.max) for s in self.model.inputs])
        return (low - self._u_offset) / self._u_scale, (high - self._u_offset) / self._u_scale

    def _reached(self) -> list[tuple[float, float] | None] | None:

        lows, highs = [s.min for s in self.model.inputs], [s.max for s in self.model.inputs]
        if None in lows or None in highs:
            return None
        u = identification_inputs(lows, highs)
        x, y = self.model.start_states(1), np.empty((len(u), self.model.p))
        for k in range(len(u)):
            x = self.model.advance(x, u[k : k + 1], self.parameters)
            y[k] = self.model.output(x, self.parameters)[0]
        return reached_regions(y, [(s.min, s.max) for s in self.model.outputs])

    def scaling(self) -> Scaling:

        inputs = [input_map(s.min, s.max, s.nominal)[:2] for s in self.model.inputs]
        outputs = []
        for j, s in enumerate(self.model.outputs):
            low, high = s.min, s.max
            if self.region is not None:
                region = (min(s.start, *self.region[j]), max(s.start, *self.region[j]))
                low, high = visited_output(region, s.min, s.max) or (low, high)
            elif self.reached is not None and self.reached[j] is not None:
                low, high = self.reached[j]
            outputs.append(output_map(low, high, s.nominal)[:2])
        rest = [
            min(max((s.start - offset) / scale, 0.0), 1.0)
            for s, (scale, offset) in zip(self.model.inputs, inputs)
        ]
        return Scaling(
            tuple(a for a, _ in inputs),
            tuple(b for _, b in inputs),
            tuple(a for a, _ in outputs),
            tuple(b for _, b in outputs),
            tuple(rest),
        )

    def state(self) -> np.ndarray:
        """``[y, x]`` of every seed: the outputs (the controller's units), then the model's
        states."""
        return np.concatenate([self._normalised_outputs(), self._x], axis=1)

    def restore(self, state: np.ndarray, k: int) -> None:
        state = checked_plant_state(state, self.model.p + self._x.shape[1], repr(self))
        self._x = state[:, self.model.p :].copy()

    def describe(self) -> dict[str, Any]:
        return {"mimo": self.model.name, "parameters": self._changes, "reference": self.reference}

    def __repr__(self) -> str:
        return f"MimoPlant({self.model.name!r})"


@overload
def open_plant(spec: PlantSpec, archive: None = None, *, region: None = None) -> "BuiltinPlant": ...
@overload
def open_plant(
    spec: "FmuPlantConfig",
    archive: "FmuArchive | None" = None,
    *,
    region: tuple[tuple[float, float], ...] | None = None,
    parsed: "ParsedDescription | None" = None,
) -> "FmuPlant": ...
@overload
def open_plant(
    spec: MimoPlantConfig,
    archive: None = None,
    *,
    region: tuple[tuple[float, float], ...] | None = None,
) -> "MimoPlant": ...


def open_plant(
    spec: "PlantSpec | FmuPlantConfig | MimoPlantConfig",
    archive: "FmuArchive | None" = None,
    *,
    region: Any = None,
    parsed: "ParsedDescription | None" = None,
) -> "BuiltinPlant | FmuPlant | MimoPlant":
    """The plant object a plant spec describes (the one place plants are built from a spec).

    A :class:`~plant_models.PlantSpec` gives a :class:`BuiltinPlant`; an
    :class:`~esn_fmu.fmu.FmuPlantConfig` gives an :class:`~esn_fmu.fmu.FmuPlant`, reusing
    ``archive`` (an FMU already opened and extracted) when given; ``region`` is the output range
    the reference visits in the plant's units, one ``(lowest, highest)`` per output
    (:func:`esn_fmu.references.reference_region`; what ``scaling="visited"`` scales by, ``None``
    for a reference on the normalised range); ``parsed`` is the coordinator's model description
    of the FMU (a worker does not read it again); a :class:`~esn_fmu.config.MimoPlantConfig`
    gives a :class:`MimoPlant` scaled by ``region``.

    Examples
    --------
    >>> open_plant(builtin_plant_spec("nonlinear2"))
    BuiltinPlant('nonlinear2')
    """
    if isinstance(spec, PlantSpec):
        if archive is not None:
            raise ConfigError("archive= is for FMU plants; a built-in plant has none")
        return BuiltinPlant(spec)
    if isinstance(spec, MimoPlantConfig):
        return MimoPlant(spec.name, region=region)
    from .fmu import FmuPlant, FmuPlantConfig

    if not isinstance(spec, FmuPlantConfig):
        raise ConfigError(
            "a plant is a PlantSpec, a MimoPlantConfig or an FmuPlantConfig, not "
            f"{type(spec).__name__}"
        )
    from .fmu.ssp import is_ssp

    if is_ssp(spec.path):  # a system of FMUs (an SSP archive): its own plant
        from .fmu.system import SystemPlant

        return SystemPlant(spec, archive, region=region)
    return FmuPlant(spec, archive, region=region, parsed=parsed)


class PlantCheckError(EsnFmuError, AssertionError):
    """A plant does not follow the plant protocol."""


def describe(plant: Plant) -> dict[str, Any]:
    """``plant.describe()``, checked to be a non-empty JSON table (what ``run.json`` records of
    the plant)."""
    description = plant.describe()
    try:
        if not isinstance(description, dict) or not description:
            raise TypeError("not a non-empty table")
        json.dumps(description)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"{plant!r}.describe() must give a non-empty JSON table naming the plant ({exc}): "
            f"{description!r}"
        ) from None
    return description


def require_plant(plant: object) -> Plant:
    """``plant`` if it has every member of the plant protocol; else a :class:`ConfigError` naming
    the missing ones (what the core checks at its boundary, before a step is taken)."""
    missing = missing_members(plant)
    if missing:
        raise ConfigError(
            f"{plant!r} is not a plant: it lacks {', '.join(missing)} (subclass esn_fmu.PlantBase "
            "for the defaults; see esn_fmu.protocol)"
        )
    return plant  # type: ignore[return-value]


def check_plant(plant: Plant, *, n_seeds: int = 3, steps: int = 20, u_level: float = 0.2) -> None:
    """Check that ``plant`` follows the whole protocol (in the spirit of Gymnasium's ``check_env``).

    Checks: every member of :class:`~esn_fmu.protocol.Plant` exists; ``describe()`` is a JSON table;
    ``check_batch_size`` accepts the batch; ``signals()`` is a layout and ``actuator_range()`` and
    ``scaling()`` have its dimensions; ``reset`` and ``step`` return finite float arrays of
    shape ``(n_seeds, p)`` (``step`` is given ``(n_seeds, m)``); ``record_schema`` names dtypes
    and ``recorded()`` gives exactly those variables, each ``(n_seeds,)`` of its dtype, after
    reset and every step; ``seed_columns()``
    gives arrays of ``(n_seeds,)``; a reset replays the same trajectory for the same inputs
    (determinism); each seed's trajectory does not depend on the other seeds' inputs (batch
    independence); ``close`` can be called twice.

    Raises
    ------
    PlantCheckError
        Naming the first check that failed.
    """
    missing = missing_members(plant)
    if missing:
        raise PlantCheckError(f"{plant!r} lacks {', '.join(missing)} of the plant protocol")
    for name in PLANT_MEMBERS:
        if name not in ("record_schema", "step_counter") and not callable(getattr(plant, name)):
            raise PlantCheckError(f"{plant!r}.{name} is not a method")
    try:
        describe(plant)
    except ConfigError as exc:
        raise PlantCheckError(str(exc)) from None
    try:
        plant.check_batch_size(n_seeds)
    except EsnFmuError as exc:
        raise PlantCheckError(f"{plant!r} refuses a batch of {n_seeds} seeds: {exc}") from None
    layout = plant.signals()
    if not isinstance(layout, SignalLayout):
        raise PlantCheckError(
            f"{plant!r}.signals() = {layout!r}: expected an esn_fmu.signals.SignalLayout"
        )
    m, p = layout.m, layout.p
    low, high = (np.asarray(bound) for bound in plant.actuator_range())
    if not (low.shape == high.shape == (m,) and bool(np.all(low < high))):
        raise PlantCheckError(
            f"{plant!r}.actuator_range() = {(low, high)!r}: expected two arrays of {m} (one bound "
            "per input), low < high"
        )
    scaling = plant.scaling()
    try:
        fine = (
            isinstance(scaling, Scaling)
            and all(s != 0 for s, _ in scaling.input_maps(m))
            and all(s != 0 for s, _ in scaling.output_maps(p))
            and bool(np.all((low <= scaling.rest(m)) & (scaling.rest(m) <= high)))
        )
    except ConfigError:  # a map per element, of another number of elements
        fine = False
    if not fine:
        raise PlantCheckError(
            f"{plant!r}.scaling() = {scaling!r}: expected an esn_fmu.scaling.Scaling with non-zero "
            "scales (one per input and output, or one for all) and u_rest inside the actuator's "
            "range"
        )
    schema = dict(plant.record_schema)
    for name, dtype in schema.items():
        try:
            np.dtype(dtype)
        except TypeError:
            raise PlantCheckError(
                f"{plant!r}.record_schema[{name!r}] = {dtype!r} is not a numpy dtype"
            ) from None
    seeds = np.arange(n_seeds, dtype=np.int64)
    rng = np.random.default_rng(12345)
    # each input around u_level of its actuator's range (from its low end for an open range)
    spread = (1.0 + 0.5 * rng.standard_normal((steps, n_seeds, m))).clip(0.0)
    span = np.where(np.isfinite(high - low), high - low, 1.0)
    inputs = np.clip(low + span * np.minimum(u_level * spread, 1.0), low, high)
    out_shape = (n_seeds, p)

    def rollout(u_seq: np.ndarray) -> np.ndarray:
        y0 = np.asarray(plant.reset(seeds=seeds))
        _check_output(plant, "reset", y0, out_shape)
        _check_recorded(plant, "reset", schema, n_seeds)
        ys = [y0]
        for k in range(u_seq.shape[0]):
            y = np.asarray(plant.step(u_seq[k].copy()))
            _check_output(plant, f"step {k}", y, out_shape)
            _check_recorded(plant, f"step {k}", schema, n_seeds)
            ys.append(y)
        for name, column in plant.seed_columns().items():
            if np.asarray(column).shape != (n_seeds,):
                raise PlantCheckError(
                    f"{plant!r}.seed_columns()[{name!r}] has shape {np.asarray(column).shape}, "
                    f"expected ({n_seeds},)"
                )
        return np.stack(ys, axis=1)

    first = rollout(inputs)
    again = rollout(inputs)
    if not np.array_equal(first, again):
        raise PlantCheckError(
            f"{plant!r}: a reset does not replay the same trajectory for the same inputs"
        )
    other = inputs.copy()
    other[:, 1:] = 0.0
    changed = rollout(other)
    if not np.array_equal(changed[0], first[0]):
        raise PlantCheckError(
            f"{plant!r}: seed 0's output changed when only the other seeds' inputs changed"
        )
    plant.close()
    plant.close()


def _check_recorded(plant: Plant, where: str, schema: dict[str, Any], n: int) -> None:
    values = plant.recorded()
    if list(values) != list(schema):
        raise PlantCheckError(
            f"{plant!r} {where}: recorded() gives {list(values)}, record_schema names "
            f"{list(schema)}"
        )
    for name, column in values.items():
        column = np.asarray(column)
        if column.shape != (n,) or column.dtype != np.dtype(schema[name]):
            raise PlantCheckError(
                f"{plant!r} {where}: recorded {name!r} is {column.dtype} of shape {column.shape}, "
                f"expected {np.dtype(schema[name])} of shape ({n},)"
            )


def _check_output(plant: Plant, where: str, y: np.ndarray, shape: tuple[int, ...]) -> None:
    if y.shape != shape:
        raise PlantCheckError(f"{plant!r} {where}: returned shape {y.shape}, expected {shape}")
    if not np.issubdtype(y.dtype, np.floating):
        raise PlantCheckError(
            f"{plant!r} {where}: returned dtype {y.dtype}, expected a float array"
        )
    if not np.isfinite(y).all():
        raise PlantCheckError(f"{plant!r} {where}: returned non-finite values {y}")

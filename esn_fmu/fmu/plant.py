"""The FMU plant: one FMU instance per seed behind the plant protocol, for any FMI version.

:class:`FmuPlant` maps the controller's ``ū`` and ``y`` to FMU variables, sets
parameters and start values (typed from the model description), and advances
every instance by one communication step ``h`` per sample; the communication
time is ``t_k = t_0 + k h``, never accumulated.  The FMI version only chooses the
binding module (:mod:`.fmi2`, :mod:`.fmi3`, ...); nothing here branches on it.

Co-simulation
    One ``doStep(t_k, h)`` per sample; the FMU handles its own events.

Model exchange (the FMI event algorithm, per instance and communication step)
    1. The input is a zero-order hold that jumps at ``t_k``: enter event mode, set
       it, update the discrete states until they settle, back to continuous-time
       mode, restart the solver at ``t_k`` (as FMPy does at input discontinuities).
    2. Integrate with CVode to the earliest of ``t_{k+1}``, the FMU's next time
       event, or a state event (a root of an event indicator).  Call
       ``completedIntegratorStep``; it may ask for a step event.
    3. At a time, state or step event: set the time to the event time, enter event
       mode, iterate the discrete-state update until it settles (``terminateSimulation``
       ends the run with a clear error), back to continuous-time mode, restart the
       solver (its states are re-read, so changed state values and nominals are
       taken), and continue to ``t_{k+1}``.
    The same event iteration runs once after initialisation.  Events are counted
    per seed (:attr:`FmuPlant.events`, the ``events`` column of the seed table).

The plant's state
    An FMU that declares it can get, set and serialize its state hands each instance's over
    (:meth:`FmuPlant.state`, saved with the controller) and takes it back into a fresh instance
    (:meth:`FmuPlant.restore`), so a continued run goes on exactly; any other restarts from rest.
"""

from __future__ import annotations

import logging
import math
from ctypes import c_char, c_uint
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..config import FmuPlantConfig
from ..errors import ConfigError, FMUError, FmuConfigError
from ..protocol import CompiledStep, PlantBase
from ..scaling import (
    LARGEST_VALUE,
    NORMALISED_INPUT,
    NORMALISED_OUTPUT,
    Scaling,
    identification_input,
    identification_inputs,
    identified_output,
    reached_regions,
    visited_output,
)
from ..signals import SignalLayout
from ._binding import Binding, library_path, status_name
from .archive import FmuArchive, ParsedDescription, declared_range, open_fmu, platform_folder
from .variables import Mapped, coerce_values, numpy_dtype, require_settable, require_signal, resolve

__all__ = ["FmuPlant", "FmuPlantConfig", "BINDINGS"]

logger = logging.getLogger("esn_fmu.fmu")


def _bindings() -> dict[int, type[Binding]]:
    from .fmi1 import Fmi1
    from .fmi2 import Fmi2
    from .fmi3 import Fmi3

    return {1: Fmi1, 2: Fmi2, 3: Fmi3}


BINDINGS = _bindings()
"""The binding module of each FMI version."""


@dataclass(slots=True)
class _Instance:
    """One FMU instance (one seed) and its model-exchange state."""

    comp: Any
    seed: int
    solver: Any = None
    next_event: float | None = None
    """The next time event the iteration after initialisation announced (the step's state has it
    after)."""


@dataclass(frozen=True, slots=True)
class _Port:
    """The float variables of one role (the plant's inputs or its outputs) the hot loop writes or
    reads with one call, set up once: the variables' value references (each once), one buffer of
    their values one after the other (an FMI 3 array whole), and each element's index in it."""

    mapped: tuple[Mapped, ...]
    """One per element, in the controller's order."""
    buffer: Any
    vr: Any
    index: tuple[int, ...]
    set: Any
    get: Any

    @property
    def kind(self) -> str:
        return self.mapped[0].kind

    @property
    def n_values(self) -> int:
        return len(self.buffer)


@dataclass(slots=True)
class _Recorded:
    """Recorded variables of one type, read with one call per instance and step."""

    kind: str
    names: list[str]
    vrs: list[int]
    picks: list[int]  # element of the returned values each name takes
    n_values: int
    values: np.ndarray = field(default_factory=lambda: np.empty(0))


@dataclass(slots=True)
class _NumericRecords:
    """The numeric recorded groups, read from compiled code
    (:func:`esn_fmu.fmu.compiled.read_records`): one get call per group and instance into one
    byte buffer, each recorded value's bytes copied out to its columns of a raw row of
    ``nbytes``; :meth:`assign` and :meth:`columns` turn raw rows into values.  Strings are read
    from Python (a group of its own, not here)."""

    groups: list[_Recorded]
    arrays: tuple  # read_records' (fns, vrs, vr_at, n_values, buf, buf_at, picks)
    layout: list[
        tuple[_Recorded, int, int, Any]
    ]  # (group, column in group.values, byte in a raw row, C dtype)
    nbytes: int

    @classmethod
    def plan(cls, groups: list[_Recorded], binding: Binding) -> "_NumericRecords":
        from .compiled import address_of

        numeric = [g for g in groups if g.kind != "String"]
        fns, vr_at, buf_at, layout, picks = [], [0], [0], [], []
        nbytes = 0
        for g in numeric:
            _, _, ctype = binding.accessors(g.kind)
            c_dtype = (
                np.dtype(np.uint8) if ctype is c_char else np.dtype(ctype)
            )  # fmiBoolean is a char
            fns.append(address_of(binding.value_function("Get", g.kind)))
            vr_at.append(vr_at[-1] + len(g.vrs))
            for j, pick in enumerate(g.picks):
                picks.append((buf_at[-1] + pick * c_dtype.itemsize, c_dtype.itemsize, nbytes))
                layout.append((g, j, nbytes, c_dtype))
                nbytes += c_dtype.itemsize
            buf_at.append(
                buf_at[-1] + -(-g.n_values * c_dtype.itemsize // 8) * 8
            )  # each group 8-byte aligned
        arrays = (
            np.array(fns, dtype=np.int64),
            np.array([v for g in numeric for v in g.vrs], dtype=np.uint32),
            np.array(vr_at, dtype=np.int64),
            np.array([g.n_values for g in numeric], dtype=np.int64),
            np.zeros(max(buf_at[-1], 8), dtype=np.uint8),
            np.array(buf_at[:-1], dtype=np.int64),
            np.array(picks, dtype=np.int64).reshape(-1, 3),
        )
        return cls(numeric, arrays, layout, nbytes)

    def assign(self, raw: np.ndarray) -> None:
        """Each group's ``values`` (n, names) from raw rows ``raw`` (n, nbytes)."""
        n = raw.shape[0]
        for g in self.groups:
            g.values = np.empty((n, len(g.names)), dtype=numpy_dtype(g.kind))
        for g, j, at, c_dtype in self.layout:
            g.values[:, j] = raw[:, at : at + c_dtype.itemsize].copy().view(c_dtype)[:, 0]

    def columns(self, raw: np.ndarray) -> dict[str, np.ndarray]:
        """Each recorded value over steps, (n, steps), from raw rows over steps ``raw`` (n,
        nbytes, steps)."""
        out = {}
        for g, j, at, c_dtype in self.layout:
            block = np.ascontiguousarray(raw[:, at : at + c_dtype.itemsize, :].transpose(0, 2, 1))
            out[g.names[j]] = block.view(c_dtype)[:, :, 0].astype(numpy_dtype(g.kind))
        return out


def output_problem(name: str, y: float) -> str:
    """Why the plant's output ``y`` (controller units) ends the run: not a number, or beyond
    :data:`~esn_fmu.scaling.LARGEST_VALUE` (errors, their squares and sums must stay finite)."""
    if math.isfinite(y):
        return (
            f"the output {name!r} is {y:g}, beyond +-{LARGEST_VALUE:g} (errors, their squares "
            "and sums must stay finite)"
        )
    return f"the output {name!r} is {y}"


class FmuPlant(PlantBase):
    """One FMU instance per seed, stepped in lockstep, behind the plant protocol.

    Examples
    --------
    >>> from plant_models.fmus import build_fmu
    >>> plant = FmuPlant(FmuPlantConfig(path=build_fmu("nonlinear_plant", 2)))
    >>> plant.reset(seeds=np.arange(2))
    array([0., 0.])
    >>> plant.step(np.array([0.155, 0.0])).round(3)
    array([0.966, 0.   ])
    >>> plant.close()
    """

    def __init__(
        self,
        config: FmuPlantConfig,
        archive: FmuArchive | None = None,
        *,
        region: tuple[float, float] | None = None,
        parsed: ParsedDescription | None = None,
    ) -> None:
        """``region``: the lowest and highest output the reference asks for, in the FMU's units
        (``None`` for a reference on the normalised range, or none known), which
        ``scaling="visited"`` scales the output by; ``parsed``: the coordinator's model
        description of the FMU, so it is not read again (a worker's)."""
        self._region = region
        self._map_cache: dict[str, tuple[FmuPlantConfig, tuple[Any, Any]]] = {}
        """Each role's scale and offset, with the config they are of (:meth:`_maps`)."""
        self._rest: np.ndarray | None = None
        self._own_archive = archive is None
        self.archive: FmuArchive | None = (
            archive if archive is not None else open_fmu(config.path, parsed)
        )
        self.binding: Binding | None = None
        self._instances: list[_Instance] = []
        self._last_events = np.zeros(0, dtype=np.int64)
        try:
            self.config = config.with_experiment(self.archive)
            self._setup()
        except BaseException:
            self.close()
            raise

    # -- set-up, once per plant -------------------------------------------------------------

    def _setup(self) -> None:
        a, cfg = self.archive, self.config
        md = a.model_description
        if cfg.interface == "cs" and md.coSimulation is None:
            raise FmuConfigError(
                f"FMU {a.name} offers no co-simulation (interfaces: {', '.join(a.interfaces)})"
            )
        if cfg.interface == "me" and md.modelExchange is None:
            raise FmuConfigError(
                f"FMU {a.name} offers no model exchange (interfaces: {', '.join(a.interfaces)})"
            )
        self.model_exchange = cfg.interface == "me" or (
            cfg.interface == "auto" and md.coSimulation is None
        )
        self._interface = md.modelExchange if self.model_exchange else md.coSimulation
        self.interface_name = "model exchange" if self.model_exchange else "co-simulation"
        inputs = [resolve(a, name, "input") for name in cfg.input_names]
        for inp in inputs:
            require_signal(a, inp, "input", ("input",))
        self.config = cfg = self._with_declared_range(cfg, inputs)
        outputs = [resolve(a, name, "output") for name in cfg.output_names]
        for out in outputs:
            require_signal(a, out, "output", ("output",))
        several = len(inputs) > 1 or len(outputs) > 1
        if several and cfg.scaling == "identify":
            raise FmuConfigError(
                f"FMU {a.name}: --scaling identify excites one input and reads one output; with "
                f"{len(inputs)} inputs and {len(outputs)} outputs use --scaling visited, declared "
                "or none (each element is then scaled by its own declared range)"
            )
        self.identification: dict[str, np.ndarray] | None = None
        """``scaling="identify"``'s excitation: ``u`` and ``y`` in the FMU's units (``None``
        without one)."""
        self.scaling_basis: dict[str, Any] = {}
        """How the output's map was chosen (``run.json``'s ``scaling``): its ``source`` and the
        ranges it came from."""
        deferred = cfg.scaling in ("identify", "visited") and not cfg.is_scaled
        if not deferred:
            declared = [self._declared_output(out) for out in outputs]
            self.config = cfg = cfg.with_scaling(
                declared[0] if len(outputs) == 1 else tuple(declared),
                input_nominal=self._nominals(inputs),
            )
        self.parameters: list[tuple[Mapped, list[Any]]] = []
        for name, value in cfg.parameters:
            mapped = resolve(a, name, "parameter")
            require_settable(a, mapped)
            self.parameters.append((mapped, coerce_values(a, mapped, value)))
        self._recorded = self._plan_records(
            [resolve(a, name, "recorded variable") for name in cfg.record]
        )
        self._load_library()
        self._numeric_records = _NumericRecords.plan(self._recorded, self.binding)
        self._strings_recorded = [g for g in self._recorded if g.kind == "String"]
        self._raw_records = np.zeros((0, self._numeric_records.nbytes), dtype=np.uint8)
        """The numeric recorded values at the last communication point, as raw rows (n, nbytes)."""
        self._input_starts = [self._start_values(inp)[inp.element or 0] for inp in inputs]
        """Each input's start value (the value it rests at before the first step)."""
        self._input = self._port(inputs, "input")
        self._output = self._port(outputs, "output")
        self._k = 0
        self._seeds = np.zeros(0, dtype=np.int64)
        self._nx = md.numberOfContinuousStates if self.model_exchange else 0
        self._nz = md.numberOfEventIndicators if self.model_exchange else 0
        self._needs_completed_step = bool(
            getattr(self._interface, "needsCompletedIntegratorStep", True)
        )
        self._callback_error: BaseException | None = None
        if self.model_exchange:
            self._plan_model_exchange()
        if deferred and cfg.scaling == "identify":
            self._identify(inputs[0])
        elif deferred:
            self._scale_by_visited(inputs, outputs)

    def _scale_by_visited(self, inputs: list[Mapped], outputs: list[Mapped]) -> None:
        """``scaling="visited"`` (:mod:`esn_fmu.scaling`): each output's map from the region the
        reference visits and the output the FMU rests at, or, for a reference on the normalised
        range, from what the plant reaches (one output: identified; several: driven through the
        corners of the inputs' ranges, :meth:`_reached`; inside the declared bounds)."""
        cfg = self.config
        nominals = self._nominals(inputs)
        if len(inputs) > 1 or len(outputs) > 1:
            rests, choices, bases = self.rest_outputs(), [], {}
            regions = [self._region] if len(outputs) == 1 else self._region
            reached = self._reached(len(inputs), outputs) if self._region is None else None
            for j, out in enumerate(outputs):
                if not declared_range(out.variable):
                    choice, basis = (
                        self._declared_output(out),
                        {"source": "none: the output declares no unit, range or nominal"},
                    )
                elif self._region is None and (reached is None or reached[j] is None):
                    choice, basis = (
                        self._declared_output(out),
                        {
                            "source": "from the declared ranges (a reference on the normalised "
                            + (
                                "range; an input's range is open: nothing to excite it by)"
                                if reached is None
                                else "range; the output did not move when the inputs did)"
                            )
                        },
                    )
                elif self._region is None:
                    choice = (*reached[j], None)
                    basis = {
                        "source": "reached by an open-loop excitation through the corners of the "
                        f"inputs' ranges ({len(inputs)} inputs, {cfg.identify_steps // 2} steps "
                        "each; a reference on the normalised range)",
                        "mapped": list(reached[j]),
                    }
                else:
                    choice, basis = self._visited_choice(out, regions[j], float(rests[j]))
                choices.append(choice)
                bases[out.name] = basis
            self.config = cfg.with_scaling(
                tuple(choices) if len(outputs) > 1 else choices[0], input_nominal=nominals
            )
            self.scaling_basis = {"source": "per output", "outputs": bases}
            return
        (inp,), (out,) = inputs, outputs
        declared = self._declared_output(out)
        low, high, nominal = declared
        if not declared_range(out.variable):  # no unit, min, max or nominal: not scaled
            self.config = cfg.with_scaling(declared, input_nominal=nominals)
            self.scaling_basis = {"source": "none: the output declares no unit, range or nominal"}
            return
        if self._region is None:
            if cfg.input_min is not None and cfg.input_max is not None:
                self._identify(inp, bounds=(low, high))
                return
            self.config = cfg.with_scaling(declared, input_nominal=nominals)
            self.scaling_basis = {
                "source": "from the declared ranges (the actuator's range is open: nothing to "
                "identify by)"
            }
            return
        choice, self.scaling_basis = self._visited_choice(out, self._region, self.rest_output())
        self.config = cfg.with_scaling(choice, input_nominal=nominals)

    def _reached(self, m: int, outputs: list[Mapped]) -> list[tuple[float, float] | None] | None:
        """For a reference on the normalised range with several inputs or outputs: what each
        output reaches when one instance is driven open loop through the corners of the inputs'
        box (:func:`esn_fmu.scaling.identification_inputs`), cut to its declared bounds (``None``
        per output that did not move; ``None`` if an input's range is open)."""
        cfg = self.config
        lows = [cfg.element("input_min", i) for i in range(m)]
        highs = [cfg.element("input_max", i) for i in range(m)]
        if None in lows or None in highs:
            return None
        u = identification_inputs(lows, highs, cfg.identify_steps)
        y = self._excite(
            u,
            "the open-loop excitation across the inputs' ranges (what a reference on the "
            "normalised range is scaled by)",
        )
        bounds = [self._declared_bounds(out, "output") for out in outputs]
        reached = reached_regions(y.reshape(len(u), -1), bounds)
        logger.info(
            "a reference on the normalised range: %d open-loop steps through the corners of the "
            "inputs' ranges reached %s",
            len(u),
            ", ".join(
                f"{out.name} [{r[0]:g}, {r[1]:g}]" if r else f"{out.name} (did not move)"
                for out, r in zip(outputs, reached)
            ),
        )
        return reached

    def _visited_choice(
        self, out: Mapped, region: tuple[float, float], rest: float
    ) -> tuple[tuple[float | None, float | None, float | None], dict[str, Any]]:
        """``visited``'s ``(min, max, nominal)`` for one output whose reference visits ``region``
        from ``rest``, and how it was chosen (:attr:`scaling_basis`)."""
        declared = self._declared_output(out)
        low, high, _ = declared
        region = (min(region[0], rest), max(region[1], rest))
        mapped = visited_output(region, low, high)
        if mapped is None:
            return declared, {
                "source": "from the declared ranges (the reference stays at the rest output)",
                "region": [region[0], region[1]],
            }
        logger.info(
            "--scaling visited: %r visits [%g, %g] (from rest at %g); [%g, %g] is mapped onto the "
            "controller's range",
            out.name,
            region[0],
            region[1],
            rest,
            *mapped,
        )
        return (*mapped, None), {
            "source": "visited",
            "region": [region[0], region[1]],
            "rest_output": rest,
            "mapped": [mapped[0], mapped[1]],
        }

    def rest_outputs(self) -> np.ndarray:
        """Each output after initialisation, before the first step, in the FMU's units (one
        instance, freed after): where a step reference starts from; ``(p,)``."""
        if self._rest is None:
            self._rest = self._open_loop(np.zeros(0))[0]
        return self._rest

    def rest_output(self, j: int = 0) -> float:
        """Output ``j``'s value at rest (:meth:`rest_outputs`)."""
        return float(self.rest_outputs()[j])

    def _excite(self, u: np.ndarray, what: str) -> np.ndarray:
        """The outputs after each ``u[k]`` applied open loop (:meth:`_open_loop`); an FMU error on
        the way is an :class:`FmuConfigError` saying ``what`` failed."""
        try:
            return self._open_loop(u)[1]
        except FMUError as exc:
            raise FmuConfigError(f"FMU {self.archive.name}: {what} failed: {exc}") from exc

    def _open_loop(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One instance, in the FMU's units: its outputs after initialisation, and after each
        ``u[k]`` applied open loop (``u`` of ``(steps,)`` for one input and one output gives
        ``(steps,)``; of ``(steps, m)`` gives each output's, ``(steps, p)``); the instances are
        freed after."""
        cfg = self.config
        self.config = replace(
            cfg, input_scale=1.0, input_offset=0.0, output_scale=1.0, output_offset=0.0
        )
        try:
            rest = np.atleast_1d(self.reset(seeds=np.zeros(1, dtype=np.int64))[0]).astype(float)
            y = np.empty((len(u), *rest.shape[: u.ndim - 1]))
            for k in range(len(u)):
                y[k] = self.step(u[k : k + 1])[0]
        finally:
            self._free_instances()
            self.config = cfg
            self._k = 0
        return rest, y

    def _identify(
        self, inp: Mapped, bounds: tuple[float | None, float | None] = (None, None)
    ) -> None:
        """``scaling="identify"``: excite one instance open loop across the actuator's range (in
        the FMU's units), and take the output's range and the gain's sign from its response (cut
        to ``bounds``, the declared range ``visited`` respects)."""
        cfg, name = self.config, self.archive.name
        low, high = cfg.input_min, cfg.input_max
        if low is None or high is None:
            declared = declared_range(inp.variable)
            raise FmuConfigError(
                f"FMU {name}: --scaling identify excites the input {cfg.input!r} across its range, "
                "but its range "
                f"is open (min={low}, max={high}; declared: {declared or 'nothing'}): give "
                "--input-min and "
                "--input-max, or use --scaling declared / none"
            )
        u = identification_input(low, high, cfg.identify_steps)
        y = self._excite(u, f"--scaling {cfg.scaling}: the excitation")
        y_low, y_high, sign = identified_output(y)
        if sign == 0:
            raise FmuConfigError(
                f"FMU {name}: --scaling {cfg.scaling}: the output {cfg.output!r} did not respond "
                "to the input "
                f"{cfg.input!r} ({low:g} then {high:g} for {len(u) // 2} steps each gave y from "
                f"{y_low:g} to "
                f"{y_high:g}): the plant cannot be excited this way; use --scaling declared, or "
                "give "
                "--output-scale and --output-offset"
            )
        self.identification = {"k": np.arange(len(u), dtype=np.int64), "u": u, "y": y}
        reached = (
            y_low if bounds[0] is None else max(y_low, bounds[0]),
            y_high if bounds[1] is None else min(y_high, bounds[1]),
        )
        if not reached[0] < reached[1]:
            reached = (y_low, y_high)
        self.config = cfg.with_scaling(
            (*reached, None), input_nominal=self._nominal(inp), sign=sign
        )
        self.scaling_basis = {
            "source": "identified",
            "reached": [y_low, y_high],
            "mapped": list(reached),
            "sign": sign,
        }
        logger.info(
            "--scaling identify: %d open-loop steps (%g then %g on %r) gave %r from %g to %g, gain "
            "%s",
            len(u),
            high,
            low,
            cfg.input,
            cfg.output,
            y_low,
            y_high,
            "positive" if sign > 0 else "negative",
        )

    def _declared_bounds(self, mapped: Mapped, role: str) -> tuple[float | None, float | None]:
        """A variable's declared ``min`` and ``max`` as numbers (``None`` where not declared or
        infinite); a declaration that is not a number, or NaN, is an :class:`FmuConfigError`
        naming it."""
        declared = declared_range(mapped.variable)
        bounds: list[float | None] = []
        for key in ("min", "max"):
            if key not in declared:
                bounds.append(None)
                continue
            try:
                value = float(declared[key])
            except ValueError:
                raise FmuConfigError(
                    f"FMU {self.archive.name}: the {role} {mapped.name!r} declares {key}="
                    f"{declared[key]!r}, not a number"
                ) from None
            if math.isnan(value):
                raise FmuConfigError(
                    f"FMU {self.archive.name}: the {role} {mapped.name!r} declares {key}=NaN; give "
                    f"--{role}-{key}"
                )
            bounds.append(value if abs(value) <= LARGEST_VALUE else None)  # a tool's "no bound"
        return bounds[0], bounds[1]

    def _nominals(self, inputs: list[Mapped]) -> Any:
        """The inputs' declared nominals (:meth:`_nominal`): a number for one input, a tuple for
        several (what :meth:`~esn_fmu.config.FmuPlantConfig.with_scaling` takes)."""
        nominals = tuple(self._nominal(inp) for inp in inputs)
        return nominals[0] if len(nominals) == 1 else nominals

    def _nominal(self, mapped: Mapped) -> float | None:
        """A variable's declared ``nominal`` as a finite number, else ``None``."""
        try:
            value = float(declared_range(mapped.variable).get("nominal", "nan"))
        except ValueError:
            return None
        return value if math.isfinite(value) else None

    def _declared_output(self, out: Mapped) -> tuple[float | None, float | None, float | None]:
        """The output's declared ``(min, max, nominal)`` (what ``scaling="declared"`` maps); an
        empty declared range (``min >= max``) is an :class:`FmuConfigError` unless the output's
        map is given."""
        low, high = self._declared_bounds(out, "output")
        cfg = self.config
        if (
            low is not None
            and high is not None
            and not low < high
            and cfg.scaling != "none"
            and None in (cfg.output_scale, cfg.output_offset)
        ):
            raise FmuConfigError(
                f"FMU {self.archive.name}: the output {out.name!r} declares min={low:g} and "
                f"max={high:g}, an empty range to scale by: give --output-scale and "
                "--output-offset, or use --scaling identify / none"
            )
        return low, high, self._nominal(out)

    def _with_declared_range(self, cfg: FmuPlantConfig, inputs: list[Mapped]) -> FmuPlantConfig:
        """``cfg`` with each actuator's range taken from its input's declared ``min``/``max``
        where not given."""
        bounds = {"input_min": [], "input_max": []}
        for i, inp in enumerate(inputs):
            for name, value in zip(bounds, self._declared_bounds(inp, "input")):
                given = cfg.element(name, i)
                bounds[name].append(given if given is not None else value)
        if len(inputs) == 1:
            limits = {
                name: values[0]
                for name, values in bounds.items()
                if getattr(cfg, name) is None and values[0] is not None
            }
        else:
            limits = {name: tuple(values) for name, values in bounds.items()}
        try:
            return replace(cfg, **limits)
        except ConfigError as exc:  # the declared min is not below the declared (or given) max
            declared = "; ".join(f"{inp.name}: {declared_range(inp.variable)}" for inp in inputs)
            if len(inputs) == 1:
                declared = str(declared_range(inputs[0].variable))
            raise FmuConfigError(f"FMU {self.archive.name}: {exc} (declared: {declared})") from None

    def output_unit(self, j: int = 0) -> str:
        """Output ``j``'s declared unit (``""`` if none)."""
        return declared_range(self._output.mapped[j].variable).get("unit", "")

    def output_range(self, j: int = 0) -> tuple[float, float] | None:
        """Output ``j``'s declared ``[min, max]`` in the FMU's units, an open side infinite;
        ``None`` if it declares neither (or nothing usable: only a warning hangs on it)."""
        try:
            low, high = self._declared_bounds(self._output.mapped[j], "output")
        except FmuConfigError:
            return None
        if low is None and high is None:
            return None
        return (-math.inf if low is None else low, math.inf if high is None else high)

    def scaling(self) -> Scaling:
        """The maps between the FMU's units and the controller's (:mod:`esn_fmu.scaling`), and
        the normalised input the FMU rests at (its input's start value)."""
        starts = self._input_starts
        return self.config.signal_scaling(starts[0] if len(starts) == 1 else tuple(starts))

    def actuator_range(self) -> tuple[float, float]:
        """The range of ``ū`` the controller clips to: the input's ``input_min``/``input_max``
        (given, else declared) in the controller's units; the paper's ``f_sat`` if the input has
        no range."""
        return self.config.actuator_range()

    def signal_summary(self, noise_std: float) -> list[str]:
        """What a run on this plant would use, as ``esn-fmu inspect`` prints it: the actuator's
        limits and the maps between the FMU's units and the controller's (``noise_std``: the
        sensor noise, normalised)."""
        cfg, sc = self.config, self.scaling()
        m, p = len(cfg.input_names), len(cfg.output_names)
        in_units = [declared_range(x.variable).get("unit", "") for x in self._input.mapped]
        out_units = [self.output_unit(j) for j in range(p)]
        low, high = (np.broadcast_to(b, (m,)) for b in self.actuator_range())
        in_maps, out_maps, rests = sc.input_maps(m), sc.output_maps(p), sc.rest(m)

        def limits(i: int) -> str:
            lo, hi = cfg.element("input_min", i), cfg.element("input_max", i)
            if lo is None and hi is None:
                return "none declared: the paper's f_sat"
            return f"[{lo:g}, {hi:g}] {in_units[i]}".rstrip()

        def how(basis: dict[str, Any]) -> str:
            source = basis.get("source", "none" if cfg.scaling == "none" else "declared")
            if source == "visited":
                text = "from the region the reference visits, [{:g}, {:g}], widened to [{:g}, {:g}]"
                return text.format(*basis["region"], *basis["mapped"])
            if source == "identified":
                return "identified from {} open-loop steps: {} reached [{:g}, {:g}]".format(
                    cfg.identify_steps, cfg.output, *basis["reached"]
                )
            return "from the declared ranges" if source == "declared" else source

        flags = " ".join(
            [f"--input {name}" for name in cfg.input_names]
            + [f"--output {name}" for name in cfg.output_names]
        )
        lines = [f"  a run ({flags} --scaling {cfg.scaling}) would use:"]
        if m == 1 and p == 1:
            (s_u, o_u), (s_y, o_y) = in_maps[0], out_maps[0]
            lines += [
                f"    actuator limits: {cfg.input} in {limits(0)} (u_bar in [{low[0]:g}, "
                f"{high[0]:g}])",
                f"    scaling ({how(self.scaling_basis)}): {cfg.input} = {s_u:.6g} * u_bar + "
                f"{o_u:.6g}; y = {s_y:.6g} * {cfg.output} + {o_y:.6g}",
            ]
            starts = f"{rests[0]:.6g} (the input's start value)"
            noise = f"{noise_std / abs(s_y):.3g} {out_units[0]}".rstrip()
        else:
            bases = self.scaling_basis.get("outputs", {})
            for i, name in enumerate(cfg.input_names):
                s_u, o_u = in_maps[i]
                lines += [
                    f"    actuator limits: {name} in {limits(i)} (u_bar[{name}] in "
                    f"[{low[i]:g}, {high[i]:g}])",
                    f"    scaling (from the declared ranges): {name} = {s_u:.6g} * u_bar[{name}] "
                    f"+ {o_u:.6g}",
                ]
            for j, name in enumerate(cfg.output_names):
                s_y, o_y = out_maps[j]
                lines.append(
                    f"    scaling ({how(bases.get(name, {}))}): y[{name}] = {s_y:.6g} * {name} + "
                    f"{o_y:.6g}"
                )
            starts = ", ".join(f"{r:.6g}" for r in rests) + " (the inputs' start values)"
            noise = ", ".join(
                f"{noise_std / abs(s_y):.3g} {unit}".rstrip()
                for (s_y, _), unit in zip(out_maps, out_units)
            )
        lines.append(
            f"    normalised ranges: u_bar {list(NORMALISED_INPUT)}, y {list(NORMALISED_OUTPUT)}; "
            f"u_bar starts at {starts}; sensor noise std {noise_std:g} is {noise}"
        )
        return lines

    def _plan_records(self, mapped: list[Mapped]) -> list[_Recorded]:
        groups: dict[str, _Recorded] = {}
        for m in mapped:
            if m.kind in ("Binary", "Clock"):
                raise FmuConfigError(
                    f"FMU {self.archive.name}: {m.name!r} has type {m.kind}, which esn-fmu "
                    "cannot record"
                )
            group = groups.setdefault(m.kind, _Recorded(m.kind, [], [], [], 0))
            if m.value_reference not in group.vrs:  # elements of one FMI 3 array share one read
                group.vrs.append(m.value_reference)
                group.n_values += m.size
            if m.size > 1 and m.element is None:
                raise FmuConfigError(
                    f"FMU {self.archive.name}: {m.name!r} is an array of {m.size}; record its "
                    f"elements by name ({m.name}[0] ...)"
                )
            group.names.append(m.name)
            group.picks.append(self._offset_of(group, mapped, m.value_reference) + (m.element or 0))
        return list(groups.values())

    @staticmethod
    def _offset_of(group: _Recorded, mapped: list[Mapped], vr: int) -> int:
        """Where the values of ``vr`` start among those one read of the group returns."""
        sizes = {m.value_reference: m.size for m in mapped if m.kind == group.kind}
        return sum(sizes[v] for v in group.vrs[: group.vrs.index(vr)])

    def _start_values(self, mapped: Mapped) -> list[float]:
        start = mapped.variable.start
        if start is None:
            return [0.0] * mapped.size
        try:
            values = [float(x) for x in str(start).split()]
        except ValueError:
            values = []
        if not values or not all(math.isfinite(v) for v in values):
            raise FmuConfigError(
                f"FMU {self.archive.name}: the input {mapped.name!r} declares start={start!r}, not "
                "a "
                "finite number (the value it rests at before the first step)"
            )
        return values if len(values) == mapped.size else [values[0]] * mapped.size

    def _load_library(self) -> None:
        a = self.archive
        binding = BINDINGS[a.fmi_version]
        ident = self._interface.modelIdentifier
        library = library_path(a.directory, platform_folder(a.fmi_version), ident)
        try:
            self.binding = binding(
                library, model_exchange=self.model_exchange, identifier=ident, fmu_name=a.name
            )
        except (OSError, AttributeError) as exc:
            raise FmuConfigError(f"FMU {a.name}: its binary cannot be loaded: {exc}") from exc

    def _port(self, elements: list[Mapped], role: str) -> _Port:
        """The variables of ``elements`` as one call sets or gets them: each variable once (two
        elements of one FMI 3 array share it), its values in one buffer (an input's from its
        start values), each element's index there.  The elements must be of one type."""
        kinds = {m.kind for m in elements}
        if len(kinds) > 1:
            listed = ", ".join(f"{m.name!r} ({m.kind})" for m in elements)
            raise FmuConfigError(
                f"FMU {self.archive.name}: the {role}s {listed} are of different types; esn-fmu "
                f"sets or gets a plant's {role}s with one call: give {role}s of one type"
            )
        set_fn, get_fn, ctype = self.binding.accessors(elements[0].kind)
        variables: dict[int, Mapped] = {}
        for m in elements:
            variables.setdefault(m.value_reference, m)
        offsets, values = {}, []
        for vr, m in variables.items():
            offsets[vr] = len(values)
            values += self._start_values(m) if role == "input" else [0.0] * m.size
        return _Port(
            tuple(elements),
            (ctype * len(values))(*values),
            (c_uint * len(variables))(*variables),
            tuple(offsets[m.value_reference] + (m.element or 0) for m in elements),
            set_fn,
            get_fn,
        )

    # -- errors ------------------------------------------------------------------------------

    def _fail(
        self,
        what: str,
        seed: int | None = None,
        exc: BaseException | None = None,
        t: float | None = None,
    ) -> FMUError:
        if t is None:
            t = self.config.start_time + self._k * self.config.step_size
        where = f" (seed {seed})" if seed is not None else ""
        detail = f": {exc}" if exc is not None else ""
        return FMUError(
            f"FMU {self.archive.name}: {what} at step {self._k}, t = {t:g}{where}{detail}"
        )

    def _check(self, status: int, what: str, inst: _Instance, t: float | None = None) -> None:
        if status > 1:
            raise self._fail(f"{what} returned {status_name(status)}", inst.seed, t=t)

    # -- the protocol -------------------------------------------------------------------------

    def reset(self, *, seeds: np.ndarray) -> np.ndarray:
        """Free any previous instances and start one instance per seed at rest (``t_0``)."""
        self._free_instances()
        self.check_batch_size(len(seeds))
        self._k = 0
        self._seeds = np.asarray(seeds)
        if self.model_exchange:  # the solvers' tables and the steps' state, one row per instance
            from .cvode import TABLE
            from .events import STATE

            self._me_tables = np.zeros((len(self._seeds), TABLE), dtype=np.int64)
            self._me_state = np.zeros((len(self._seeds), STATE))
        for seed in self._seeds:
            name = f"{self.archive.path.stem}_seed{int(seed)}"
            try:
                comp = self.binding.instantiate(
                    name, self.archive.token, self.archive.directory / "resources"
                )
            except Exception as exc:
                raise self._fail("instantiation failed", int(seed), exc) from exc
            if not comp:
                raise FmuConfigError(
                    f"FMU {self.archive.name}: instantiation failed (see the log for the FMU's "
                    "message)"
                )
            inst = _Instance(comp, int(seed))
            self._instances.append(inst)
            try:
                self._initialise(inst)
            except FMUError:
                raise
            except Exception as exc:
                raise self._fail("initialisation failed", int(seed), exc) from exc
        return self._read_outputs()

    def check_batch_size(self, n: int) -> None:
        """Refuse ``n > 1`` instances of an FMU that can be instantiated only once per process."""
        if self._interface.canBeInstantiatedOnlyOncePerProcess and n > 1:
            raise FmuConfigError(
                f"FMU {self.archive.name} can be instantiated only once per process, but {n} seeds "
                "need "
                f"{n} instances: run one seed per process (--isolate with --chunk-size 1)"
            )

    def _initialise(self, inst: _Instance) -> None:
        b, cfg, comp = self.binding, self.config, inst.comp
        t0 = cfg.start_time
        self._check(
            b.enter_initialization(comp, t0, cfg.tolerance if self.model_exchange else None),
            "entering initialisation mode",
            inst,
            t0,
        )
        for mapped, values in self.parameters:
            self._set_parameter(inst, mapped, values)
        rest = self.scaling()  # the inputs the controller's history starts from
        u_rest = [
            cfg.element("input_scale", i) * u + cfg.element("input_offset", i)
            for i, u in enumerate(rest.rest(len(self._input.index)))
        ]
        self._check(self._write_input(comp, u_rest), "setting the input", inst, t0)
        self._check(b.exit_initialization(comp), "exiting initialisation mode", inst, t0)
        if self.model_exchange:
            self._event_iteration(inst, t0, "after initialisation")
            self._check(
                b.enter_continuous_time_mode(comp), "entering continuous-time mode", inst, t0
            )
            from .events import NEXT_EVENT

            row = len(self._instances) - 1
            inst.solver = self._make_solver(inst, self._me_tables[row])
            self._me_state[row, NEXT_EVENT] = np.nan if inst.next_event is None else inst.next_event

    def _set_parameter(self, inst: _Instance, mapped: Mapped, values: list[Any]) -> None:
        b, comp = self.binding, inst.comp
        if (
            mapped.element is not None
        ):  # one element of an FMI 3 array: read the array, change one value
            status, current = b.get_values(comp, mapped.kind, [mapped.value_reference], mapped.size)
            if status > 1:
                raise FmuConfigError(
                    f"FMU {self.archive.name}: reading {mapped.name!r} returned "
                    f"{status_name(status)}"
                )
            current[mapped.element] = values[0]
            values = current
        if mapped.kind == "String":
            values = [str(v).encode() for v in values]
        status = b.set_values(comp, mapped.kind, [mapped.value_reference], values)
        if status > 1:
            raise FmuConfigError(
                f"FMU {self.archive.name}: setting {mapped.name!r} returned {status_name(status)}: "
                "the value cannot be set (see the log for the FMU's message)"
            )

    def _write_input(self, comp: Any, values: Any) -> int:
        """Set the inputs of one instance to ``values`` (one per element, in the FMU's units)."""
        s = self._input
        for at, value in zip(s.index, values):
            s.buffer[at] = value
        return s.set(comp, s.vr, len(s.vr), s.buffer, s.n_values)

    def _read_outputs(self) -> np.ndarray:
        s = self._output
        out = np.empty((len(self._instances), len(s.index)))
        for i, inst in enumerate(self._instances):
            status = s.get(inst.comp, s.vr, len(s.vr), s.buffer, s.n_values)
            if status > 1:
                raise self._output_failure(status, inst.seed)
            for j, at in enumerate(s.index):
                out[i, j] = s.buffer[at]
        return self._outputs(out)

    def _output_failure(self, status: int, seed: int) -> FMUError:
        names = ", ".join(repr(m.name) for m in self._output.mapped)
        return self._fail(f"reading the output {names} returned {status_name(status)}", seed)

    def _maps(self, role: str) -> tuple[Any, Any]:
        """The ``role``'s (``"input"``, ``"output"``) scale and offset: numbers for one element,
        arrays of one per element for several (what broadcasts over a batch ``(n, m)``)."""
        cfg, port = self.config, self._input if role == "input" else self._output
        cached = self._map_cache.get(role)
        if cached is not None and cached[0] is cfg:  # once per config (each step asks)
            return cached[1]
        scale, offset = getattr(cfg, f"{role}_scale"), getattr(cfg, f"{role}_offset")
        if len(port.index) > 1:
            scale, offset = (
                np.array([cfg.element(name, j) for j in range(len(port.index))], dtype=np.float64)
                for name in (f"{role}_scale", f"{role}_offset")
            )
        self._map_cache[role] = (cfg, (scale, offset))
        return scale, offset

    def _outputs(self, out: np.ndarray) -> np.ndarray:
        """``y`` from the outputs in the FMU's units ``out`` (a row per instance, an element per
        column), checked, then the recorded variables read; ``(n,)`` for one output."""
        s = self._output
        scale, offset = self._maps("output")
        y = scale * (out[:, 0] if out.shape[1] == 1 else out) + offset
        if not (
            np.abs(y) <= LARGEST_VALUE
        ).all():  # once per step: the cheap test first, the first bad seed only then
            bad, j = divmod(int(np.flatnonzero(~(np.abs(y) <= LARGEST_VALUE))[0]), out.shape[1])
            raise self._fail(
                output_problem(s.mapped[j].name, y.reshape(out.shape)[bad, j]),
                int(self._seeds[bad]),
            )
        if self._recorded:
            self._read_recorded()
        return y

    def _read_recorded(self) -> None:
        """Every instance's recorded variables: the numeric ones from compiled code (the one
        reader, also inside the compiled co-simulation loop), strings from Python."""
        from .compiled import read_records_all

        n, records = len(self._instances), self._numeric_records
        if records.groups:
            raw = np.empty((n, records.nbytes), dtype=np.uint8)
            comps = np.array([inst.comp or 0 for inst in self._instances], dtype=np.int64)
            i, g, status = read_records_all(self.binding.version, *records.arrays, comps, raw)
            if i >= 0:
                raise self._recorded_failure(records.groups[g], status, self._instances[i].seed)
            self._raw_records = raw
            records.assign(raw)
        for group in self._strings_recorded:
            values = np.empty((n, len(group.names)), dtype=object)
            for i, inst in enumerate(self._instances):
                status, got = self.binding.get_values(
                    inst.comp, group.kind, group.vrs, group.n_values
                )
                if status > 1:
                    raise self._recorded_failure(group, status, inst.seed)
                values[i] = [(got[p] or b"").decode("utf-8", "replace") for p in group.picks]
            group.values = values

    def _recorded_failure(self, group: _Recorded, status: int, seed: int) -> FMUError:
        return self._fail(f"reading {', '.join(group.names)} returned {status_name(status)}", seed)

    @property
    def record_schema(self) -> dict[str, Any]:
        """Recorded variable name -> numpy dtype, in the order of ``config.record``."""
        kinds = {name: numpy_dtype(g.kind) for g in self._recorded for name in g.names}
        return {name: kinds[name] for name in self.config.record}

    def recorded(self) -> dict[str, np.ndarray]:
        """The recorded variables at the last communication point, each of shape ``(n_seeds,)``."""
        out = {}
        for g in self._recorded:
            for j, name in enumerate(g.names):
                out[name] = g.values[:, j]
        return {name: out[name] for name in self.config.record}

    @property
    def events(self) -> np.ndarray:
        """Time, state and step events handled per seed (model exchange; zeros for
        co-simulation); after :meth:`close`, the counts of the last run."""
        if not self._instances:
            return self._last_events
        if not self.model_exchange:
            return np.zeros(len(self._instances), dtype=np.int64)
        from .events import EVENTS

        return self._me_state[: len(self._instances), EVENTS].astype(np.int64)

    @property
    def solver_calls(self) -> np.ndarray:
        """Model exchange: how often CVode has called each seed's right-hand side and root
        function so far, ``(n_seeds, 2)`` (the FMU's own work per step, what
        ``benchmarks/bench_fmu.py`` measures the floor of); zeros for co-simulation."""
        return np.array(
            [inst.solver.calls if inst.solver is not None else (0, 0) for inst in self._instances],
            dtype=np.int64,
        ).reshape(-1, 2)

    def describe(self) -> dict[str, Any]:
        """As ``run.json``'s ``config.plant`` records an FMU plant: ``{"fmu": {...}}`` (the
        file's identity is in ``fmu_provenance``)."""
        return {"fmu": self.config.to_dict()}

    def signals(self) -> SignalLayout:
        """The FMU's input and output variables this plant connects."""
        return self.config.signals()

    def seed_columns(self) -> dict[str, np.ndarray]:
        """Columns this plant adds to the seed table: ``events`` for model exchange."""
        return {"events": self.events} if self.model_exchange else {}

    # -- the plant's state, for a run that continues this one -------------------------------

    @property
    def can_save_state(self) -> bool:
        """Whether the FMU declares ``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` and its
        library exports the calls (FMI 2 and 3; FMI 1 has none)."""
        return bool(
            getattr(self._interface, "canGetAndSetFMUstate", False)
            and getattr(self._interface, "canSerializeFMUstate", False)
            and self.binding is not None
            and self.binding.can_serialize()
        )

    def state(self) -> np.ndarray | None:
        """Every instance's state, enough to continue exactly (:meth:`restore`), ``(n_seeds,
        width)``: the outputs ``y`` (the controller's units), for model exchange the step's state
        (the next time event, the events handled, the solver's time), then the FMU's serialized
        state: its length in bytes and the bytes, four to a value (each a whole number below
        2**32, little-endian), rows padded with zeros to the longest.  ``None`` if the FMU cannot
        hand its state over, or refused to this time (said as a warning: a run continued from this
        one restarts the plant from rest)."""
        if not self._instances or not self.can_save_state:
            return None
        blobs = []
        for inst in self._instances:
            status, data = self.binding.serialize_state(inst.comp)
            if status > 1:
                logger.warning(
                    "FMU %s: saving the state of seed %d returned %s (see the log for the FMU's "
                    "message): a run continued from this one restarts the plant from rest",
                    self.archive.name,
                    inst.seed,
                    status_name(status),
                )
                return None
            blobs.append(data)
        words = np.zeros((len(blobs), 1 + max(-(-len(b) // 4) for b in blobs)))
        for row, data in zip(words, blobs):
            row[0] = len(data)
            packed = np.frombuffer(data + bytes(-len(data) % 4), dtype="<u4")
            row[1 : 1 + len(packed)] = packed
        y = self._read_outputs().reshape(len(self._instances), -1)
        head = [y, self._me_state[: len(self._instances)]] if self.model_exchange else [y]
        return np.concatenate([*head, words], axis=1)

    def restore(self, state: np.ndarray, k: int) -> None:
        """Put :meth:`state`'s rows back into the instances :meth:`reset` made (one row per
        seed, in their order), the next step being ``k``.  An FMU that refuses a saved state (not
        one of its own: another FMU, or another version of it) is an :class:`FMUError`; an FMU
        that cannot take a state back refuses with ``NotImplementedError``, as any plant does."""
        if not self.can_save_state:
            raise NotImplementedError(f"FMU {self.archive.name} cannot restore a state")
        state = np.asarray(state, dtype=np.float64)
        at = len(self._output.index)
        if self.model_exchange:
            from .events import STATE

            self._me_state[: len(self._instances)] = state[:, at : at + STATE]
            at += STATE
        self._k = int(k)
        for inst, row in zip(self._instances, state):
            n_bytes = float(row[at]) if len(row) > at else -1.0
            if not (n_bytes.is_integer() and 0 <= n_bytes <= 4 * (len(row) - at - 1)):
                raise ConfigError(
                    f"the saved state of FMU {self.archive.name} (seed {inst.seed}) does not hold "
                    "the FMU state it says it does: the saved run was changed or damaged"
                )
            n_bytes = int(n_bytes)
            packed = row[at + 1 : at + 1 + -(-n_bytes // 4)].astype("<u4")
            status = self.binding.deserialize_state(inst.comp, packed.tobytes()[:n_bytes])
            if status > 1:
                raise self._fail(
                    f"restoring the saved state returned {status_name(status)} (a state saved by "
                    "another FMU, or another version of this one?)",
                    inst.seed,
                )
        self._read_outputs()  # the recorded variables at the restored point

    def step(self, u_bar: np.ndarray) -> np.ndarray:
        """Apply ``ū_k`` to every instance, advance one communication step, return ``y_{k+1}``."""
        cfg = self.config
        t = cfg.start_time + self._k * cfg.step_size
        t_next = cfg.start_time + (self._k + 1) * cfg.step_size
        scale, offset = self._maps("input")
        u = scale * np.asarray(u_bar, dtype=np.float64) + offset
        self.note_step(self._k)  # shared with a coordinating process that names the step of a crash
        n = len(self._instances)
        if self.model_exchange:
            y_fmu = np.empty((n, len(self._output.index)))
            code = self._me_steps(
                self._me_plan,
                self._me_tables,
                self._me_state,
                self._me_info,
                self._me_input,
                self._input_vr,
                self._input_at,
                self._me_output,
                self._output_vr,
                self._output_at,
                u.reshape(n, len(self._input.index)),
                t,
                t_next,
                float(cfg.tolerance),
                y_fmu,
                self._me_failure,
            )
            if code != 0:
                raise self._model_exchange_failure(self._me_failure)
            self._k += 1
            return self._outputs(y_fmu)
        else:
            self._step_co_simulation(u, t, t_next - t)
        self._k += 1
        return self._read_outputs()

    def compiled_step(self) -> CompiledStep | None:
        """Co-simulation stepped from compiled code (:mod:`.compiled`): the same calls as
        :meth:`step` through the FMU's function pointers, for every instance made by the last
        :meth:`reset`, numeric recorded variables included.  ``None`` for model exchange (its
        step is compiled on its own, :mod:`.events`) and while a string variable is recorded
        (strings are read from Python)."""
        if self.model_exchange or self._strings_recorded or not self._instances:
            return None
        from .compiled import (
            FAILED_CALL,
            FMU_LOCK,
            Calls,
            Clock,
            Port,
            Records,
            co_simulation_block,
        )

        inp, out = self._input, self._output
        version, fns = self.binding.compiled_calls(inp.kind, out.kind)
        fns = np.array(fns, dtype=np.int64)
        comps = np.array([inst.comp or 0 for inst in self._instances], dtype=np.int64)
        cfg = self.config

        def port(signal: _Port, role: str) -> Port:  # a slice's own buffer
            return Port(
                np.array(list(signal.vr), dtype=np.uint32),
                np.array(list(signal.buffer), dtype=np.float64),
                np.array(signal.index, dtype=np.int64),
                signal.kind == "Float32",
                *(
                    np.array(
                        [cfg.element(f"{role}_{what}", j) for j in range(len(signal.index))],
                        dtype=np.float64,
                    )
                    for what in ("scale", "offset")
                ),
            )

        records = self._numeric_records
        block: list[np.ndarray] = [np.zeros((len(comps), records.nbytes, 1), dtype=np.uint8)]

        def start(
            n: int,
        ) -> None:  # the block's raw recorded rows; column 0: the values before its first step
            block[0] = np.empty((len(comps), records.nbytes, n + 1), dtype=np.uint8)
            if records.groups:
                block[0][:, :, 0] = self._raw_records

        def args(seeds: slice) -> tuple:  # each slice's own buffers: slices run in threads at once
            fns_r, vrs_r, vr_at, n_values, buf, buf_at, picks = records.arrays
            return (
                Calls(
                    version, fns, comps[seeds], np.zeros(3, dtype=np.int8), np.zeros(1), FMU_LOCK
                ),
                port(inp, "input"),
                port(out, "output"),
                Records(fns_r, vrs_r, vr_at, n_values, buf.copy(), buf_at, picks),
                block[0][seeds],
                Clock(float(cfg.start_time), float(cfg.step_size)),
            )

        def recorded(done: int) -> dict[str, np.ndarray]:
            """The recorded variables at the block's first ``done`` steps (before each step, like
            ``y``)."""
            return records.columns(block[0][:, :, :done]) if records.groups else {}

        def advanced(n: int) -> None:
            self._k += n
            if (
                records.groups
            ):  # the values at the last communication point, for the next block and recorded()
                self._raw_records = block[0][:, :, n].copy()
                records.assign(self._raw_records)

        def failure(k: int, i: int, code: int, status: int, y: float) -> Exception:
            # as step() names its failures: a call at step k, what is read after it at step k + 1
            self._k = k
            seed = self._instances[i].seed
            if code >= 3:
                self._k = k + 1
            if code == 4:  # the status is the output's element
                return self._fail(output_problem(out.mapped[status].name, y), seed)
            if code == 5:
                return self._recorded_failure(records.groups[int(y)], status, seed)
            names = ", ".join(repr(m.name) for m in out.mapped)
            what = FAILED_CALL[code] + (f" {names}" if code == 3 else "")
            return self._fail(f"{what} returned {status_name(status)}", seed)

        return CompiledStep(
            co_simulation_block,
            args,
            advanced,
            failure,
            start,
            recorded,
        )

    def _step_co_simulation(self, u: np.ndarray, t: float, h: float) -> None:
        do_step = self.binding.do_step
        for i, inst in enumerate(self._instances):
            status = self._write_input(inst.comp, np.atleast_1d(u[i]).tolist())
            if status > 1:
                raise self._fail(f"setting the input returned {status_name(status)}", inst.seed)
            status = do_step(inst.comp, t, h)
            if status > 1:
                raise self._fail(f"doStep returned {status_name(status)}", inst.seed)

    # -- model exchange ----------------------------------------------------------------------

    def _plan_model_exchange(self) -> None:
        """What :func:`~esn_fmu.fmu.events.me_steps` takes for this FMU: the version and the
        addresses of the event calls, the solver's vector calls, CVode's and the input's setter
        (set up once per plant)."""
        from . import events
        from .compiled import address_of

        b, inp = self.binding, self._input
        plan = np.zeros(events.PLAN, dtype=np.int64)
        plan[events.VERSION] = b.version

        def address(slot: int, name: str | None, required: bool = True) -> None:
            if name is None:
                return
            if not hasattr(b, name):
                if required:
                    raise FmuConfigError(
                        f"FMU {self.archive.name}: the library does not export {b._symbol(name)}"
                    )
                return
            plan[slot] = address_of(getattr(b, name))

        calls = b.event_calls
        address(events.ENTER_EVENT, calls["enter_event"])
        address(events.UPDATE, calls["update"])
        address(events.ENTER_CT, calls["enter_ct"])
        address(events.COMPLETED, calls["completed"], required=self._needs_completed_step)
        address(events.SET_TIME, b.solver_callbacks["set_time"])
        plan[events.SET_U] = address_of(b.value_function("Set", inp.kind))
        plan[events.NEEDS_COMPLETED] = int(self._needs_completed_step)
        plan[events.SINGLE_U] = int(inp.kind == "Float32")
        self._me_plan = plan
        self._me_info = np.zeros(events.INFO, dtype=np.uint8)
        out = self._output
        plan[events.GET_Y] = address_of(b.value_function("Get", out.kind))
        plan[events.SINGLE_Y] = int(out.kind == "Float32")
        self._me_input = np.array(list(inp.buffer), dtype=np.float64)
        self._input_vr = np.array(list(inp.vr), dtype=np.uint32)
        self._input_at = np.array(inp.index, dtype=np.int64)
        self._me_output = np.array(list(out.buffer), dtype=np.float64)
        self._output_vr = np.array(list(out.vr), dtype=np.uint32)
        self._output_at = np.array(out.index, dtype=np.int64)
        self._me_failure = np.zeros(events.FAILURE)
        self._me_steps = events.me_steps

    def _make_solver(self, inst: _Instance, table: np.ndarray) -> Any:
        """CVode for one instance, its right-hand side and root function compiled
        (:mod:`esn_fmu.fmu.cvode`), its table the plant's row ``table`` (what
        :func:`~esn_fmu.fmu.events.me_steps` reads)."""
        from .cvode import CompiledCVode

        comp = inst.comp

        def guarded(name: str, fn: Any):
            def call(*args):
                if self._callback_error is not None:
                    return
                try:
                    status = fn(comp, *args)
                except BaseException as exc:  # ctypes would swallow it: keep it for step() to raise
                    self._callback_error = exc
                else:
                    if isinstance(status, int) and status > 1:
                        self._callback_error = FMUError(f"{name} returned {status_name(status)}")

            return call

        def record(error: BaseException) -> None:
            if self._callback_error is None:
                self._callback_error = error

        solver = CompiledCVode(
            nx=self._nx,
            nz=self._nz,
            comp=comp,
            functions=self.binding.solver_functions(),
            guard=guarded,
            record=record,
            startTime=self.config.start_time,
            maxStep=self.config.max_step or self.config.step_size,
            relativeTolerance=self.config.tolerance,
            maxNumSteps=100_000,
            table=table,
        )
        if self._callback_error is not None:  # reading the first states or nominals failed
            error, self._callback_error = self._callback_error, None
            raise self._fail(
                "a model-exchange callback failed", inst.seed, error, t=self.config.start_time
            )
        return solver

    def _event_iteration(self, inst: _Instance, t: float, why: str) -> None:
        """The iteration after initialisation: update the discrete states until they settle; keep
        the next time event.  (Every later iteration is part of the compiled step,
        :mod:`esn_fmu.fmu.events`.)"""
        from .events import MAX_EVENT_ITERATIONS

        for _ in range(MAX_EVENT_ITERATIONS):
            info = self.binding.update_discrete_states(inst.comp)
            self._check(info.status, f"the discrete-state update ({why})", inst, t)
            if info.terminate:
                raise self._fail(
                    f"the FMU asked to terminate the simulation ({why})", inst.seed, t=t
                )
            inst.next_event = info.next_event_time
            if not info.needs_update:
                return
        raise self._fail(
            f"the event iteration ({why}) did not settle after {MAX_EVENT_ITERATIONS} updates",
            inst.seed,
            t=t,
        )

    def _model_exchange_failure(self, failure: np.ndarray) -> FMUError:
        """The error of a failed compiled step (:func:`~esn_fmu.fmu.events.me_steps`), worded as
        ever."""
        from . import events
        from .events import MAX_EVENT_ITERATIONS

        what, status, t = (
            int(failure[events.WHAT]),
            int(failure[events.CODE_STATUS]),
            float(failure[events.AT_TIME]),
        )
        inst = self._instances[int(failure[events.INSTANCE])]
        if what == 16:  # the output is read after the step, as the co-simulation path reads it
            self._k += 1
            return self._output_failure(status, inst.seed)
        why = events.WHY[int(failure[events.AT_WHY])]
        if what in events.CALLS:
            return self._fail(
                f"{events.CALLS[what].format(why=why)} returned {status_name(status)}",
                inst.seed,
                t=t,
            )
        if what == 10:
            return self._fail(f"the FMU asked to terminate the simulation ({why})", inst.seed, t=t)
        if what == 11:
            return self._fail(
                f"the event iteration ({why}) did not settle after {MAX_EVENT_ITERATIONS} updates",
                inst.seed,
                t=t,
            )
        if what == 12:
            return self._fail(
                f"{MAX_EVENT_ITERATIONS} events at one instant: time does not advance",
                inst.seed,
                t=t,
            )
        if what == 15:
            return self._fail(
                "the FMU asked to terminate the simulation (completedIntegratorStep)",
                inst.seed,
                t=t,
            )
        error: BaseException | None = inst.solver.reported(
            failure[events.SOLVER_FAILED : events.SOLVER_CALLBACK + 1]
        )
        if what == 13:  # CVode failed: the error is a call's that failed before, if one did
            return self._fail(
                "the model-exchange solver failed",
                inst.seed,
                error or RuntimeError(inst.solver.cvode_error()),
                t=t,
            )
        return self._fail("a model-exchange callback failed", inst.seed, error, t=t)

    # -- clean-up ----------------------------------------------------------------------------

    def _free_instances(self) -> None:
        b = self.binding
        if self._instances:
            self._last_events = self.events
        for inst in self._instances:
            inst.solver = None
            if b is None:
                continue
            try:
                b.terminate(inst.comp)
            except Exception as exc:  # a failed instance may refuse to terminate; free it anyway
                logger.debug("terminate failed: %s", exc)
            try:
                b.free_instance(inst.comp)
            except Exception as exc:
                logger.debug("freeInstance failed: %s", exc)
        self._instances = []

    def close(self) -> None:
        """Free every instance, unload the library and (if this plant opened it) remove the
        extracted FMU."""
        if getattr(self, "archive", None) is None:
            return
        self._free_instances()
        if self.binding is not None:
            self.binding.unload()
            self.binding = None
        if self._own_archive:
            self.archive.close()
        self.archive = None

    def __repr__(self) -> str:
        name = self.archive.name if self.archive is not None else "closed"
        cfg = self.config
        if cfg.inputs is None and cfg.outputs is None:
            return f"FmuPlant({name!r}, input={cfg.input!r}, output={cfg.output!r})"
        return f"FmuPlant({name!r}, inputs={cfg.input_names!r}, outputs={cfg.output_names!r})"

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
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..config import FmuPlantConfig
from ..errors import FMUError, FmuConfigError
from ..protocol import CompiledStep, PlantBase
from ..scaling import LARGEST_VALUE, Scaling
from ..signals import SignalLayout
from ._binding import Binding, library_path, status_name
from .archive import FmuArchive, ParsedDescription, declared_range, open_fmu, platform_folder
from .co_simulation import CompiledBlocks, step_instances
from .records import RecordedVariables
from .ports import make_port, set_parameter, start_values
from .resolution import (
    Experiment,
    actuator_range,
    declared_bounds,
    is_deferred,
    resolve,
    signal_scaling,
    signal_summary,
    with_declared_range,
    with_experiment,
)
from .saved import pack_states, unpack_state
from .variables import Mapped, coerce_values, require_settable, require_signal
from .variables import resolve as resolve_name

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

    The pieces it composes, as FMPy's ``simulateCS``/``simulateME`` compose theirs: the config
    resolved against the FMU (:mod:`.resolution`), the input and output variables
    (:mod:`.ports`), the recorded variables (:mod:`.records`), co-simulation stepping
    (:mod:`.co_simulation`) or model exchange (:mod:`.model_exchange`), saved states
    (:mod:`.saved`).  What is left here is the instances' lifecycle.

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
        self._me: Any = None
        """Model exchange's stepping (:class:`.model_exchange.ModelExchange`); ``None`` for
        co-simulation."""
        self._instances: list[_Instance] = []
        self._last_events = np.zeros(0, dtype=np.int64)
        try:
            self.config = with_experiment(config, self.archive)
            self._setup()
        except BaseException:
            self.close()
            raise

    # -- set-up, once per plant -------------------------------------------------------------

    def _setup(self) -> None:
        a, cfg = self.archive, self.config
        md = a.model_description
        for code, offered, text in (
            ("cs", md.coSimulation, "co-simulation"),
            ("me", md.modelExchange, "model exchange"),
        ):
            if cfg.interface == code and offered is None:
                raise FmuConfigError(
                    f"FMU {a.name} offers no {text} (interfaces: {', '.join(a.interfaces)})"
                )
        self.model_exchange = cfg.interface == "me" or (
            cfg.interface == "auto" and md.coSimulation is None
        )
        self._interface = md.modelExchange if self.model_exchange else md.coSimulation
        self.interface_name = "model exchange" if self.model_exchange else "co-simulation"
        inputs = self._signals(cfg.input_names, "input")
        self.config = cfg = with_declared_range(cfg, a.name, inputs)
        outputs = self._signals(cfg.output_names, "output")
        if (len(inputs) > 1 or len(outputs) > 1) and cfg.scaling == "identify":
            raise FmuConfigError(
                f"FMU {a.name}: --scaling identify excites one input and reads one output; with "
                f"{len(inputs)} inputs and {len(outputs)} outputs use --scaling visited, declared "
                "or none (each element is then scaled by its own declared range)"
            )
        self.scaling_basis: dict[str, Any] = {}
        """How the output's map was chosen (``run.json``'s ``scaling``): its ``source`` and the
        ranges it came from."""
        self.identification: dict[str, np.ndarray] | None = None
        """``scaling="identify"``'s excitation: ``u`` and ``y`` in the FMU's units (``None``
        without one)."""
        deferred = is_deferred(cfg)
        if not deferred:
            self.config, self.scaling_basis, self.identification = resolve(
                cfg, a.name, inputs, outputs
            )
        self.parameters: list[tuple[Mapped, list[Any]]] = []
        for name, value in cfg.parameters:
            mapped = resolve_name(a, name, "parameter")
            require_settable(a, mapped)
            self.parameters.append((mapped, coerce_values(a, mapped, value)))
        recorded = [resolve_name(a, name, "recorded variable") for name in cfg.record]
        self._load_library()
        self._records = RecordedVariables(a.name, recorded, self.binding, cfg.record)
        self._input_starts = [start_values(a.name, inp)[inp.element or 0] for inp in inputs]
        """Each input's start value (the value it rests at before the first step)."""
        self._input = make_port(a.name, inputs, "input", self.binding)
        self._output = make_port(a.name, outputs, "output", self.binding)
        self._k = 0
        self._seeds = np.zeros(0, dtype=np.int64)
        if self.model_exchange:
            from .model_exchange import ModelExchange

            self._me = ModelExchange(
                self.binding, a.name, md, self._interface, self._input, self._output
            )
        if deferred:
            self.config, self.scaling_basis, self.identification = resolve(
                self.config,
                a.name,
                inputs,
                outputs,
                region=self._region,
                experiment=Experiment(self.rest_outputs, self._excite),
            )

    def _signals(self, names: tuple[str, ...], role: str) -> list[Mapped]:
        """The variables ``names`` of ``role`` (``"input"``, ``"output"``), each checked."""
        mapped = [resolve_name(self.archive, name, role) for name in names]
        for m in mapped:
            require_signal(self.archive, m, role, (role,))
        return mapped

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

    # -- the open-loop experiment resolution runs -------------------------------------------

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

    # -- what the plant tells the run --------------------------------------------------------

    def output_unit(self, j: int = 0) -> str:
        """Output ``j``'s declared unit (``""`` if none)."""
        return declared_range(self._output.mapped[j].variable).get("unit", "")

    def output_range(self, j: int = 0) -> tuple[float, float] | None:
        """Output ``j``'s declared ``[min, max]`` in the FMU's units, an open side infinite;
        ``None`` if it declares neither (or nothing usable: only a warning hangs on it)."""
        try:
            low, high = declared_bounds(self.archive.name, self._output.mapped[j], "output")
        except FmuConfigError:
            return None
        if low is None and high is None:
            return None
        return (-math.inf if low is None else low, math.inf if high is None else high)

    def scaling(self) -> Scaling:
        """The maps between the FMU's units and the controller's (:mod:`esn_fmu.scaling`), and
        the normalised input the FMU rests at (its input's start value)."""
        starts = self._input_starts
        return signal_scaling(self.config, starts[0] if len(starts) == 1 else tuple(starts))

    def actuator_range(self) -> tuple[float, float]:
        """The range of ``ū`` the controller clips to: the input's ``input_min``/``input_max``
        (given, else declared) in the controller's units; the paper's ``f_sat`` if the input has
        no range."""
        return actuator_range(self.config)

    def signal_summary(self, noise_std: float) -> list[str]:
        """What a run on this plant would use, as ``esn-fmu inspect`` prints it
        (:func:`.resolution.signal_summary`)."""
        units = (
            [declared_range(x.variable).get("unit", "") for x in self._input.mapped],
            [self.output_unit(j) for j in range(len(self._output.mapped))],
        )
        return signal_summary(self.config, self.scaling(), self.scaling_basis, units, noise_std)

    @property
    def record_schema(self) -> dict[str, Any]:
        """Recorded variable name -> numpy dtype, in the order of ``config.record``."""
        return self._records.schema

    def recorded(self) -> dict[str, np.ndarray]:
        """The recorded variables at the last communication point, each of shape ``(n_seeds,)``."""
        return self._records.values()

    @property
    def events(self) -> np.ndarray:
        """Time, state and step events handled per seed (model exchange; zeros for
        co-simulation); after :meth:`close`, the counts of the last run."""
        if not self._instances:
            return self._last_events
        if self._me is None:
            return np.zeros(len(self._instances), dtype=np.int64)
        return self._me.events(len(self._instances))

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

    def _output_failure(self, status: int, seed: int) -> FMUError:
        names = ", ".join(repr(m.name) for m in self._output.mapped)
        return self._fail(f"reading the output {names} returned {status_name(status)}", seed)

    # -- the instances -----------------------------------------------------------------------

    def reset(self, *, seeds: np.ndarray) -> np.ndarray:
        """Free any previous instances and start one instance per seed at rest (``t_0``)."""
        self._free_instances()
        self.check_batch_size(len(seeds))
        self._k = 0
        self._seeds = np.asarray(seeds)
        if self._me is not None:
            self._me.reset(len(self._seeds))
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
                f"need {n} instances: run one seed per process (--isolate with --chunk-size 1)"
            )

    def _initialise(self, inst: _Instance) -> None:
        b, cfg, comp = self.binding, self.config, inst.comp
        t0 = cfg.start_time
        tolerance = cfg.tolerance if self.model_exchange else None
        self._check(
            b.enter_initialization(comp, t0, tolerance), "entering initialisation mode", inst, t0
        )
        for mapped, values in self.parameters:
            set_parameter(b, comp, self.archive.name, mapped, values)
        scale, offset = self._maps("input")
        u_rest = np.broadcast_to(
            scale * self.scaling().rest(len(self._input.index)) + offset, (len(self._input.index),)
        )
        self._check(self._input.write(comp, u_rest), "setting the input", inst, t0)
        self._check(b.exit_initialization(comp), "exiting initialisation mode", inst, t0)
        if self._me is not None:
            self._me.start(inst, len(self._instances) - 1, t0, cfg, self._fail)

    def _read_outputs(self) -> np.ndarray:
        out = np.empty((len(self._instances), len(self._output.index)))
        for i, inst in enumerate(self._instances):
            status = self._output.read(inst.comp, out[i])
            if status > 1:
                raise self._output_failure(status, inst.seed)
        return self._outputs(out)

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
        scale, offset = self._maps("output")
        y = scale * (out[:, 0] if out.shape[1] == 1 else out) + offset
        if not (np.abs(y) <= LARGEST_VALUE).all():  # the cheap test first, the bad seed only then
            bad, j = divmod(int(np.flatnonzero(~(np.abs(y) <= LARGEST_VALUE))[0]), out.shape[1])
            raise self._fail(
                output_problem(self._output.mapped[j].name, y.reshape(out.shape)[bad, j]),
                int(self._seeds[bad]),
            )
        if self._records:
            instances = self._instances
            self._records.read(
                self.binding, [i.comp for i in instances], [i.seed for i in instances], self._fail
            )
        return y

    # -- stepping ----------------------------------------------------------------------------

    def step(self, u_bar: np.ndarray) -> np.ndarray:
        """Apply ``ū_k`` to every instance, advance one communication step, return ``y_{k+1}``."""
        cfg = self.config
        t = cfg.start_time + self._k * cfg.step_size
        t_next = cfg.start_time + (self._k + 1) * cfg.step_size
        scale, offset = self._maps("input")
        u = scale * np.asarray(u_bar, dtype=np.float64) + offset
        self.note_step(self._k)  # shared with a coordinating process that names the step of a crash
        if self._me is not None:
            y_fmu = self._me.step(u, t, t_next, cfg.tolerance)
            if y_fmu is None:
                inst, status, error = self._me.error(self._instances, self._fail)
                if error is None:  # the output is read after the step, as in co-simulation
                    self._k += 1
                    error = self._output_failure(status, inst.seed)
                raise error
            self._k += 1
            return self._outputs(y_fmu)
        step_instances(self.binding, self._input, self._instances, u, t, t_next - t, self._fail)
        self._k += 1
        return self._read_outputs()

    def compiled_step(self) -> CompiledStep | None:
        """Co-simulation stepped from compiled code (:class:`.co_simulation.CompiledBlocks`): the
        same calls as :meth:`step` through the FMU's function pointers, for every instance made
        by the last :meth:`reset`, numeric recorded variables included.  ``None`` for model
        exchange (its step is compiled on its own, :mod:`.events`) and while a string variable is
        recorded (strings are read from Python)."""
        if self.model_exchange or self._records.strings or not self._instances:
            return None
        from .compiled import FAILED_CALL, co_simulation_block

        cfg, records, out = self.config, self._records, self._output
        maps = tuple(
            tuple(
                np.broadcast_to(np.asarray(v, dtype=np.float64), (len(port.index),)).copy()
                for v in self._maps(role)
            )
            for role, port in (("input", self._input), ("output", out))
        )
        comps = np.array([inst.comp or 0 for inst in self._instances], dtype=np.int64)
        blocks = CompiledBlocks(
            self.binding,
            (self._input, out),
            maps,
            comps,
            records.numeric,
            (cfg.start_time, cfg.step_size),
        )

        def advanced(n: int) -> None:
            self._k += n
            if records.numeric.groups:  # the values at the last communication point
                records.keep(blocks.after(n))

        def failure(k: int, i: int, code: int, status: int, y: float) -> Exception:
            # as step() names its failures: a call at step k, what is read after it at step k + 1
            seed = self._instances[i].seed
            self._k = k + 1 if code >= 3 else k
            if code == 4:  # the status is the output's element
                return self._fail(output_problem(out.mapped[status].name, y), seed)
            if code == 5:
                return records.numeric.groups[int(y)].failure(status, seed, self._fail)
            names = ", ".join(repr(m.name) for m in out.mapped)
            what = FAILED_CALL[code] + (f" {names}" if code == 3 else "")
            return self._fail(f"{what} returned {status_name(status)}", seed)

        return CompiledStep(
            co_simulation_block,
            blocks.args,
            advanced,
            failure,
            lambda n: blocks.start(n, records.raw),
            blocks.recorded,
        )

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
        state (:func:`.saved.pack_states`).  ``None`` if the FMU cannot hand its state over, or
        refused to this time (said as a warning: a run continued from this one restarts the
        plant from rest)."""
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
        n = len(self._instances)
        y = self._read_outputs().reshape(n, -1)
        head = [y, self._me.state[:n]] if self._me is not None else [y]
        return np.concatenate([*head, pack_states(blobs)], axis=1)

    def restore(self, state: np.ndarray, k: int) -> None:
        """Put :meth:`state`'s rows back into the instances :meth:`reset` made (one row per
        seed, in their order), the next step being ``k``.  An FMU that refuses a saved state (not
        one of its own: another FMU, or another version of it) is an :class:`FMUError`; an FMU
        that cannot take a state back refuses with ``NotImplementedError``, as any plant does."""
        if not self.can_save_state:
            raise NotImplementedError(f"FMU {self.archive.name} cannot restore a state")
        state = np.asarray(state, dtype=np.float64)
        at = len(self._output.index)
        if self._me is not None:
            width = self._me.state.shape[1]
            self._me.state[: len(self._instances)] = state[:, at : at + width]
            at += width
        self._k = int(k)
        for inst, row in zip(self._instances, state):
            data = unpack_state(row[at:], self.archive.name, inst.seed)
            status = self.binding.deserialize_state(inst.comp, data)
            if status > 1:
                raise self._fail(
                    f"restoring the saved state returned {status_name(status)} (a state saved by "
                    "another FMU, or another version of this one?)",
                    inst.seed,
                )
        self._read_outputs()  # the recorded variables at the restored point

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

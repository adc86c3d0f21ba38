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
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import FmuPlantConfig
from ..errors import FMUError, FmuConfigError
from ..protocol import CompiledStep, PlantBase, batch_rows
from ..scaling import LARGEST_VALUE, Scaling
from ..signals import SignalLayout
from ._binding import Binding, status_name
from .bindings import load_binding
from .archive import FmuArchive, ParsedDescription, open_fmu
from .co_simulation import compiled_co_simulation, step_instances
from .records import RecordedVariables
from .ports import make_port, output_problem, parameters, set_parameter
from .resolution import (
    Experiment,
    Resolution,
    actuator_range,
    element_maps,
    is_deferred,
    signal_variables,
    unscaled_open_loop,
    uses_model_exchange,
    with_declared_range,
    with_experiment,
)
from .saved import can_serialize, restore_states, serialized_states

__all__ = ["FmuPlant", "FmuPlantConfig", "ResolvedPlant"]

logger = logging.getLogger("esn_fmu.fmu")


@dataclass(slots=True)
class _Instance:
    """One FMU instance (one seed) and its model-exchange state."""

    comp: Any
    seed: int
    solver: Any = None
    next_event: float | None = None
    """The next time event the iteration after initialisation announced (the step's state has it
    after)."""


class ResolvedPlant(PlantBase):
    """What an FMU plant and a system of FMUs (:class:`.system.SystemPlant`) share: the config
    they step with, resolved against their signals (:attr:`resolution`,
    :class:`.resolution.Resolution`), and what it tells the run."""

    resolution: Resolution

    @property
    def config(self) -> FmuPlantConfig:
        """The config the plant steps with (resolved, :mod:`.resolution`)."""
        return self._config

    @config.setter
    def config(self, config: FmuPlantConfig) -> None:
        self._config = config
        self._maps = element_maps(config)

    def scaling(self) -> Scaling:
        """The maps between the FMU's units and the controller's (:mod:`esn_fmu.scaling`), and
        the normalised input the FMU rests at (its input's start value)."""
        return self.resolution.scaling(self.config)

    def actuator_range(self) -> tuple[np.ndarray, np.ndarray]:
        """The range of ``ū`` the controller clips to, one bound per input: each input's
        ``input_min``/``input_max`` (given, else declared) in the controller's units; the paper's
        ``f_sat`` for an input with no range."""
        return actuator_range(self.config)

    def describe(self) -> dict[str, Any]:
        """As ``run.json``'s ``config.plant`` records an FMU plant: ``{"fmu": {...}}`` (the
        file's identity is in ``fmu_provenance``)."""
        return {"fmu": self.config.to_dict()}

    def signals(self) -> SignalLayout:
        """The FMU's input and output variables this plant connects."""
        return self.config.signals()


class FmuPlant(ResolvedPlant):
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
    >>> plant.reset(seeds=np.arange(1))  # y (n_seeds, p)
    array([[0.]])
    >>> plant.step(np.array([[0.155]])).round(3)  # ū (n_seeds, m) -> y (n_seeds, p)
    array([[0.966]])
    >>> plant.close()
    """

    def __init__(
        self,
        config: FmuPlantConfig,
        archive: FmuArchive | None = None,
        *,
        region: tuple[tuple[float, float], ...] | None = None,
        parsed: ParsedDescription | None = None,
    ) -> None:
        """``region``: the lowest and highest level the reference asks of each output, one pair
        per output in the FMU's units (:func:`esn_fmu.references.reference_region`; ``None`` for
        a reference on the normalised range, or none known), which
        ``scaling="visited"`` scales the output by; ``parsed``: the coordinator's model
        description of the FMU, so it is not read again (a worker's)."""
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
            self._setup(region)
        except BaseException:
            self.close()
            raise

    # -- set-up, once per plant -------------------------------------------------------------

    def _setup(self, region: Any) -> None:
        a, cfg = self.archive, self.config
        md = a.model_description
        self.model_exchange = uses_model_exchange(cfg, a)
        self._interface = md.modelExchange if self.model_exchange else md.coSimulation
        self.interface_name = "model exchange" if self.model_exchange else "co-simulation"
        inputs = signal_variables(a, cfg.inputs, "input")
        self.config = cfg = with_declared_range(cfg, a.name, inputs)
        outputs = signal_variables(a, cfg.outputs, "output")
        experiment = Experiment(a.name, self._open_loop)  # on one instance of this plant
        self.resolution = Resolution(a.name, inputs, outputs, experiment)
        """The signals resolved (:class:`.resolution.Resolution`): what they declare, how each
        map was chosen."""
        deferred = is_deferred(cfg)
        if not deferred:
            self.config = self.resolution.resolve(cfg)
        self.parameters = parameters(a, cfg.parameters)
        self.binding = load_binding(a, self.model_exchange, self._interface.modelIdentifier)
        self._records = RecordedVariables(a, cfg.record, self.binding)
        self._input = make_port(a.name, inputs, "input", self.binding)
        self._output = make_port(a.name, outputs, "output", self.binding)
        self._k = 0
        if self.model_exchange:
            from .model_exchange import ModelExchange

            self._me = ModelExchange(
                self.binding, a.name, md, self._interface, self._input, self._output
            )
        if deferred:
            self.config = self.resolution.resolve(self.config, region)

    # -- the open-loop experiment resolution runs ---------------------------------------------

    def _open_loop(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One instance, in the FMU's units (:func:`.resolution.unscaled_open_loop`); the
        instances are freed after."""
        return unscaled_open_loop(self, u, self._at_rest)

    def _at_rest(self) -> None:
        self._free_instances()
        self._k = 0

    # -- what the plant tells the run --------------------------------------------------------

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
        n = len(self._instances)
        if not n:
            return self._last_events
        return self._me.events(n) if self._me is not None else np.zeros(n, dtype=np.int64)

    @property
    def solver_calls(self) -> np.ndarray:
        """Model exchange: how often CVode has called each seed's right-hand side and root
        function so far, ``(n_seeds, 2)``; zeros for co-simulation."""
        solvers = [inst.solver for inst in self._instances]
        calls = [s.calls if s is not None else (0, 0) for s in solvers]
        return np.array(calls, dtype=np.int64).reshape(-1, 2)

    def seed_columns(self) -> dict[str, np.ndarray]:
        """Columns this plant adds to the seed table: ``events`` for model exchange."""
        return {"events": self.events} if self.model_exchange else {}

    # -- errors ------------------------------------------------------------------------------

    def _fail(self, what: str, seed: int | None = None, exc: Any = None, t: Any = None) -> FMUError:
        """The error of ``what`` failing at this step (its time unless ``t``), naming the seed."""
        t = self.config.start_time + self._k * self.config.step_size if t is None else t
        where = (f" (seed {seed})" if seed is not None else "") + (
            f": {exc}" if exc is not None else ""
        )
        return FMUError(f"FMU {self.archive.name}: {what} at step {self._k}, t = {t:g}{where}")

    def _check(self, status: int, what: str, inst: _Instance, t: float | None = None) -> None:
        if status > 1:
            raise self._fail(f"{what} returned {status_name(status)}", inst.seed, t=t)

    def _fail_at(self, k: int, what: str, seed: int) -> FMUError:
        """The error of a failure at step ``k`` (a compiled block's)."""
        self._k = k
        return self._fail(what, seed)

    def _output_failure(self, status: int, seed: int) -> FMUError:
        names = ", ".join(repr(m.name) for m in self._output.mapped)
        return self._fail(f"reading the output {names} returned {status_name(status)}", seed)

    # -- the instances -----------------------------------------------------------------------

    def reset(self, *, seeds: np.ndarray) -> np.ndarray:
        """Free any previous instances and start one instance per seed at rest (``t_0``)."""
        self._free_instances()
        self.check_batch_size(len(seeds))
        self._k = 0
        if self._me is not None:
            self._me.reset(len(seeds))
        for seed in np.asarray(seeds):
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
        u_rest = self.resolution.rest_inputs(cfg)  # where the controller's history starts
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

    def _outputs(self, out: np.ndarray) -> np.ndarray:
        """``y`` from the outputs in the FMU's units ``out`` (a row per instance, an element per
        column), checked, then the recorded variables read; ``(n, p)``."""
        scale, offset = self._maps["output"]
        y = scale * out + offset
        if not (np.abs(y) <= LARGEST_VALUE).all():  # the cheap test first, the bad seed only then
            bad, j = divmod(int(np.flatnonzero(~(np.abs(y) <= LARGEST_VALUE))[0]), out.shape[1])
            raise self._fail(
                output_problem(self._output.mapped[j].name, y[bad, j]),
                self._instances[bad].seed,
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
        scale, offset = self._maps["input"]
        what, shape = (
            f"FMU {self.archive.name}: step() was given u_bar",
            (len(self._instances), len(scale)),
        )
        u = scale * batch_rows(u_bar, shape, what) + offset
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
        cfg = self.config

        def advance(n: int) -> None:
            self._k += n

        return compiled_co_simulation(
            self.binding,
            (self._input, self._output),
            (self._maps["input"], self._maps["output"]),
            self._instances,
            self._records,
            (cfg.start_time, cfg.step_size),
            advance,
            self._fail_at,
        )

    # -- the plant's state, for a run that continues this one -------------------------------

    @property
    def can_save_state(self) -> bool:
        """Whether the FMU declares ``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` and its
        library exports the calls (FMI 2 and 3; FMI 1 has none)."""
        return can_serialize(self._interface, self.binding)

    def state(self) -> np.ndarray | None:
        """Every instance's state, enough to continue exactly (:meth:`restore`), ``(n_seeds,
        width)``: the outputs ``y`` (the controller's units), for model exchange the step's state
        (the next time event, the events handled, the solver's time), then the FMU's serialized
        state (:mod:`.saved`).  ``None`` if the FMU cannot hand its state over, or refused to
        this time (a warning says so)."""
        if not self._instances or not self.can_save_state:
            return None
        words = serialized_states(self.binding, self._instances, self.archive.name)
        if words is None:
            return None
        n = len(self._instances)
        head = [self._read_outputs()]
        head += [self._me.state[:n]] if self._me is not None else []
        return np.concatenate([*head, words], axis=1)

    def restore(self, state: np.ndarray, k: int) -> None:
        """Put :meth:`state`'s rows back into the instances :meth:`reset` made (one row per
        seed, in their order), the next step being ``k``; an FMU that cannot take a state back
        refuses with ``NotImplementedError``, as any plant does."""
        if not self.can_save_state:
            raise NotImplementedError(f"FMU {self.archive.name} cannot restore a state")
        state = np.asarray(state, dtype=np.float64)
        at = len(self._output.index)
        if self._me is not None:
            width = self._me.state.shape[1]
            self._me.state[: len(self._instances)] = state[:, at : at + width]
            at += width
        self._k = int(k)
        restore_states(self.binding, self._instances, state[:, at:], self.archive.name, self._fail)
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
        return f"FmuPlant({name!r}, inputs={cfg.inputs!r}, outputs={cfg.outputs!r})"

"""A plant that is a system of FMUs (an SSP, :mod:`.ssp`): one :class:`~esn_fmu.fmu.FmuPlant`
per component, stepped by a fixed-step master behind the plant protocol.

The master, per communication step ``t_k -> t_k + h`` (:data:`MASTERS`):

``gauss-seidel`` (the default)
    The components in :func:`.ssp.stepping_order`: each takes its inputs from the system's
    inputs of this step and from the outputs its upstream components reached at ``t_k + h``
    (a connection a loop is cut at carries the value of the step before), then takes its step.
    Before the first step each component's inputs are their declared start values.
``jacobi`` (FMPy's ``simulate_ssp``)
    Every component takes the values its connections carried after the previous step (the
    system's inputs too), all step, then every connection carries the new values; before the
    first step every connection carries 0, as FMPy's master initialises its connectors.  Its
    results equal ``fmpy.ssp.simulation.simulate_ssp`` (FMI 1 and 2 co-simulation, which is
    all FMPy's master steps; it ignores linear transformations, so compare systems without).

Every connection maps its value by its linear transformation (``end = factor start +
offset``).  The system's own connectors are the plant's inputs and outputs; a component's
connector (``tank.h``) is what ``record`` and ``parameters`` name inside it.  The system's
inputs and outputs take their units, ranges and start values from the component connector
they feed or are fed by (through the connection's transformation), so the scaling
(:mod:`.resolution`) and commissioning see what an FMU plant shows.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

import numpy as np

from ..config import FmuPlantConfig
from ..plant_config import MASTERS
from ..errors import FMUError, FmuConfigError
from ..protocol import PlantBase, batch_rows
from ..scaling import LARGEST_VALUE, Scaling
from ..signals import SignalLayout
from .plant import FmuPlant
from .ports import output_problem
from .resolution import (
    Experiment,
    Resolution,
    actuator_range,
    element_maps,
    is_deferred,
    signal_variables,
    with_declared_range,
)
from .ssp import Endpoint, SspArchive, open_ssp

__all__ = ["MASTERS", "SystemPlant"]

logger = logging.getLogger("esn_fmu.fmu")


class SystemPlant(PlantBase):
    """An SSP system of FMUs behind the plant protocol (the module's description).

    Examples
    --------
    >>> from plant_models.ssp import build_ssp
    >>> plant = SystemPlant(FmuPlantConfig(path=build_ssp("chain2"), step_size=0.1))
    >>> plant.reset(seeds=np.arange(1))  # y (n_seeds, p)
    array([[0.]])
    >>> plant.close()
    """

    model_exchange = False

    def __init__(
        self,
        config: FmuPlantConfig,
        archive: SspArchive | None = None,
        *,
        region: tuple[tuple[float, float], ...] | None = None,
    ) -> None:
        self._own_archive = archive is None
        self.archive: SspArchive | None = archive if archive is not None else open_ssp(config.path)
        self.components: list[tuple[Any, FmuPlant]] = []
        self.master = config.master
        try:
            self._config = self._with_experiment(config)
            self._setup(region)
        except BaseException:
            self.close()
            raise

    # -- set-up ------------------------------------------------------------------------------

    @property
    def config(self) -> FmuPlantConfig:
        return self._config

    @config.setter
    def config(self, config: FmuPlantConfig) -> None:
        self._config = config
        self._maps = element_maps(config)

    @property
    def interface_name(self) -> str:
        return f"SSP system ({self.master})"

    def _with_experiment(self, cfg: FmuPlantConfig) -> FmuPlantConfig:
        """The system's step size: given, else the components' DefaultExperiment step when they
        all declare one (the smallest, when they differ: ours, said in the log); its start
        time: given, else the SSD's DefaultExperiment's, else 0."""
        a = self.archive
        step = cfg.step_size
        if step is None:
            steps = []
            for c in a.components:
                de = c.archive.model_description.defaultExperiment
                text = getattr(de, "stepSize", None) if de is not None else None
                if text is not None:
                    steps.append(float(text))
            if len(steps) != len(a.components) or not all(s > 0 for s in steps):
                raise FmuConfigError(
                    f"SSP {a.name}: not every component declares a DefaultExperiment step size: "
                    "give the system's communication step with --step-size (step_size= in "
                    "Python)"
                )
            step = min(steps)
            if len(set(steps)) > 1:
                logger.info(
                    "SSP %s: the components' steps differ (%s): the system steps at the "
                    "smallest, %g",
                    a.name,
                    ", ".join(f"{s:g}" for s in steps),
                    step,
                )
        start = cfg.start_time if cfg.start_time is not None else (a.start_time or 0.0)
        return replace(cfg, step_size=float(step), start_time=float(start))

    def _setup(self, region: Any) -> None:
        a, cfg = self.archive, self.config
        if cfg.interface == "me":
            raise FmuConfigError(
                f"SSP {a.name}: --interface me is for one FMU; a system steps each component by "
                "its own (co-simulation where it offers it)"
            )
        inputs = signal_variables(a, cfg.inputs, "input")
        outputs = signal_variables(a, cfg.outputs, "output")
        self.config = cfg = with_declared_range(cfg, a.name, inputs)
        self.resolution = Resolution(a.name, inputs, outputs, Experiment(a.name, self._open_loop))
        deferred = is_deferred(cfg)
        if not deferred:
            self.config = self.resolution.resolve(cfg)
        given = self._routed(cfg.parameters, "parameter")
        records = self._routed(tuple((n, None) for n in cfg.record), "recorded variable")
        for c in a.components:
            parameters = tuple(c.parameters) + tuple(given.get(c.name, ()))
            plant = FmuPlant(
                FmuPlantConfig(
                    path=c.archive.path,
                    inputs=c.inputs,
                    outputs=c.outputs,
                    step_size=cfg.step_size,
                    start_time=cfg.start_time,
                    parameters=parameters,
                    record=tuple(n for n, _ in records.get(c.name, ())),
                    scaling="none",
                    commissioning="off",
                    tolerance=cfg.tolerance,
                    max_step=cfg.max_step,
                ),
                c.archive,
            )
            self.components.append((c, plant))
        self._sources = self._wiring()
        self._k = 0
        self._values: dict[str, np.ndarray] = {}
        self._u_last: np.ndarray | None = None
        if deferred:
            self.config = self.resolution.resolve(self.config, region)

    def _routed(self, pairs: tuple, what: str) -> dict[str, list[tuple[str, Any]]]:
        """``component.name`` pairs routed to their component (``name`` inside it)."""
        names = {c.name for c in self.archive.components}
        out: dict[str, list[tuple[str, Any]]] = {}
        for name, value in pairs:
            element, _, inner = name.partition(".")
            if element not in names or not inner:
                raise FmuConfigError(
                    f"SSP {self.archive.name}: the {what} {name!r} names no component's "
                    f"variable: name it element.variable ({', '.join(sorted(names))})"
                )
            out.setdefault(element, []).append((inner, value))
        return out

    def _wiring(self) -> list[list[tuple[int, int, float, float] | None]]:
        """Per component, per input connector: where its value comes from, ``(source, index,
        factor, offset)`` (source -1: the system's input ``index``; else the component at that
        position in the stepping order, its output ``index``), ``None`` if unconnected (its
        start value)."""
        a = self.archive
        position = {c.name: i for i, (c, _) in enumerate(self.components)}
        system_inputs = {name: i for i, name in enumerate(self.config.inputs)}
        wiring = []
        for c, _ in self.components:
            row = []
            for name in c.inputs:
                link = a.feeding(Endpoint(c.name, name))
                if link is None:
                    row.append(None)
                elif link.start.element is None:
                    index = system_inputs.get(link.start.connector)
                    row.append(None if index is None else (-1, index, link.factor, link.offset))
                else:
                    source = a.component(link.start.element)
                    row.append(
                        (
                            position[source.name],
                            source.outputs.index(link.start.connector),
                            link.factor,
                            link.offset,
                        )
                    )
            wiring.append(row)
        self._system_outputs = []
        for name in self.config.outputs:
            link = a.feeding(Endpoint(None, name))
            source = a.component(link.start.element)
            self._system_outputs.append(
                (
                    position[source.name],
                    source.outputs.index(link.start.connector),
                    link.factor,
                    link.offset,
                )
            )
        return wiring

    # -- the open-loop experiment the resolution runs ------------------------------------------

    def _open_loop(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.config
        self.config = replace(
            cfg, input_scale=1.0, input_offset=0.0, output_scale=1.0, output_offset=0.0
        )
        try:
            rest = self.reset(seeds=np.zeros(1, dtype=np.int64))[0]
            y = np.empty((len(u), len(rest)))
            for k in range(len(u)):
                y[k] = self.step(u[k : k + 1])[0]
        finally:
            self._free()
            self.config = cfg
        return rest, y

    # -- what the plant tells the run --------------------------------------------------------

    def scaling(self) -> Scaling:
        return self.resolution.scaling(self.config)

    def actuator_range(self) -> tuple[np.ndarray, np.ndarray]:
        return actuator_range(self.config)

    @property
    def record_schema(self) -> dict[str, Any]:
        out = {}
        for c, plant in self.components:
            out.update({f"{c.name}.{n}": t for n, t in plant.record_schema.items()})
        return {name: out[name] for name in self.config.record}

    def recorded(self) -> dict[str, np.ndarray]:
        out = {}
        for c, plant in self.components:
            out.update({f"{c.name}.{n}": v for n, v in plant.recorded().items()})
        return {name: out[name] for name in self.config.record}

    def describe(self) -> dict[str, Any]:
        return {"fmu": self.config.to_dict()}

    def signals(self) -> SignalLayout:
        return self.config.signals()

    def seed_columns(self) -> dict[str, np.ndarray]:
        return {}

    def check_batch_size(self, n: int) -> None:
        for _, plant in self.components:
            plant.check_batch_size(n)

    # -- stepping ----------------------------------------------------------------------------

    def reset(self, *, seeds: np.ndarray) -> np.ndarray:
        self._k = 0
        n = len(seeds)
        self._values = {}
        for c, plant in self.components:
            self._values[c.name] = plant.reset(seeds=seeds)
        if self.master == "jacobi":  # FMPy: every connector starts at 0
            self._values = {name: np.zeros_like(v) for name, v in self._values.items()}
            self._u_last = np.zeros((n, len(self.config.inputs)))
        return self._system_y()

    def _starts(self, plant: FmuPlant) -> np.ndarray:
        return plant.resolution.rest_inputs(plant.config)

    def _system_y(self) -> np.ndarray:
        """``y`` in the controller's units from the components' outputs, checked."""
        values = [c.name for c, _ in self.components]
        raw = np.stack(
            [f * self._values[values[src]][:, j] + o for src, j, f, o in self._system_outputs],
            axis=1,
        )
        scale, offset = self._maps["output"]
        y = scale * raw + offset
        if not (np.abs(y) <= LARGEST_VALUE).all():
            bad, j = divmod(int(np.flatnonzero(~(np.abs(y) <= LARGEST_VALUE))[0]), y.shape[1])
            raise FMUError(
                f"SSP {self.archive.name}: {output_problem(self.config.outputs[j], y[bad, j])} "
                f"at step {self._k}"
            )
        return y

    def step(self, u_bar: np.ndarray) -> np.ndarray:
        """Apply ``ū_k`` to the system's inputs, step every component once (:data:`MASTERS`),
        return ``y_{k+1}``."""
        n = len(next(iter(self._values.values())))
        scale, offset = self._maps["input"]
        shape = (n, len(scale))
        u = (
            scale * batch_rows(u_bar, shape, f"SSP {self.archive.name}: step() was given u_bar")
            + offset
        )
        self.note_step(self._k)
        jacobi = self.master == "jacobi"
        held = dict(self._values) if jacobi else self._values
        given = self._u_last if jacobi else u
        names = [c.name for c, _ in self.components]
        fresh = {}
        for (c, plant), wiring in zip(self.components, self._sources):
            inputs = np.empty((n, len(wiring)))
            for j, source in enumerate(wiring):
                if source is None:
                    inputs[:, j] = self._starts(plant)[j]
                    continue
                src, index, f, o = source
                value = given[:, index] if src < 0 else held[names[src]][:, index]
                inputs[:, j] = f * value + o
            out = plant.step(inputs)
            (fresh if jacobi else self._values)[c.name] = out
        if jacobi:
            self._values = fresh
            self._u_last = u
        self._k += 1
        return self._system_y()

    # -- clean-up ----------------------------------------------------------------------------

    def _free(self) -> None:
        for _, plant in self.components:
            plant._free_instances()
        self._k = 0

    def close(self) -> None:
        if getattr(self, "archive", None) is None:
            return
        for _, plant in self.components:
            plant.close()
        self.components = []
        if self._own_archive:
            self.archive.close()
        self.archive = None

    def __repr__(self) -> str:
        name = self.archive.name if self.archive is not None else "closed"
        cfg = self.config
        return f"SystemPlant({name!r}, inputs={cfg.inputs!r}, outputs={cfg.outputs!r})"

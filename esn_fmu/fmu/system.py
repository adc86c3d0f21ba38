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
from typing import Any

import numpy as np

from ..config import FmuPlantConfig
from ..plant_config import MASTERS
from ..errors import FMUError, FmuConfigError
from ..protocol import CompiledStep, batch_rows
from ..scaling import LARGEST_VALUE
from .compiled import Clock, Wiring, system_block
from .plant import FmuPlant, ResolvedPlant
from .ports import output_problem
from .resolution import (
    Experiment,
    Resolution,
    is_deferred,
    signal_variables,
    unscaled_open_loop,
    with_declared_range,
)
from .ssp import Endpoint, Link, SspArchive, open_ssp, with_system_experiment

__all__ = ["MASTERS", "SystemPlant"]

logger = logging.getLogger("esn_fmu.fmu")


class SystemPlant(ResolvedPlant):
    """An SSP system of FMUs behind the plant protocol (the module's description).

    Examples
    --------
    >>> from plant_models.ssp import build_ssp
    >>> plant = SystemPlant(FmuPlantConfig(path=build_ssp("chain2"), step_size=0.1))
    >>> plant.reset(seeds=np.arange(1))  # y (n_seeds, p)
    array([[0.]])
    >>> plant.close()
    """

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
        try:
            self._config = with_system_experiment(config, self.archive)
            self._setup(region)
        except BaseException:
            self.close()
            raise

    # -- set-up ------------------------------------------------------------------------------

    @property
    def master(self) -> str:
        """The fixed-step master (``config.master``: the module's description)."""
        return self.config.master

    @property
    def interface_name(self) -> str:
        return f"SSP system ({self.master})"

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
        self._routes = self._wiring()
        self._output_at = tuple(self._routes[2][:, c].astype(np.int64) for c in (0, 1))
        """Each system output's component and its output there (indices, once)."""
        self._k = 0
        self._held = np.zeros((0, len(self.components), 1))
        """Each seed's components' outputs after their last step, ``(n, components, outputs)``
        (Jacobi: zeros before the first, as FMPy's connectors)."""
        self._u_last = np.zeros((0, len(cfg.inputs)))
        """Each seed's system input of the last step (what Jacobi's connections carry)."""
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

    def _wiring(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """How values flow (:class:`.compiled.Wiring`'s arrays): per component and input
        ``(source, index, factor, offset)`` (source -2 unconnected, -1 the system's input
        ``index``, else the component at that position in the stepping order, its output
        ``index``), each input's start value, and per system output its component's output."""
        a = self.archive
        position = {c.name: i for i, (c, _) in enumerate(self.components)}
        system_inputs = {name: i for i, name in enumerate(self.config.inputs)}
        width = max([len(c.inputs) for c, _ in self.components] + [1])
        wiring = np.zeros((len(self.components), width, 4))
        starts = np.zeros((len(self.components), width))
        wiring[:, :, 0] = -2.0

        def source(link: Link) -> tuple[float, float, float, float]:
            if link.start.element is None:
                return (-1.0, system_inputs[link.start.connector], link.factor, link.offset)
            upstream = a.component(link.start.element)
            index = upstream.outputs.index(link.start.connector)
            return (position[upstream.name], index, link.factor, link.offset)

        for i, (c, plant) in enumerate(self.components):
            starts[i, : len(c.inputs)] = plant.resolution.rest_inputs(plant.config)
            for j, name in enumerate(c.inputs):
                link = a.feeding(Endpoint(c.name, name))
                driven = link is not None and (
                    link.start.element is not None or link.start.connector in system_inputs
                )
                if driven:
                    wiring[i, j] = source(link)
        outputs = np.array([source(a.feeding(Endpoint(None, n))) for n in self.config.outputs])
        return wiring, starts, outputs.reshape(len(self.config.outputs), 4)

    # -- the open-loop experiment the resolution runs ------------------------------------------

    def _open_loop(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return unscaled_open_loop(self, u, self._free)

    # -- what the plant tells the run --------------------------------------------------------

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

    @property
    def model_exchange(self) -> bool:
        """Whether a component runs model exchange (its events are then counted)."""
        return any(plant.model_exchange for _, plant in self.components)

    def seed_columns(self) -> dict[str, np.ndarray]:
        """``events``: the time, state and step events the components handled, per seed, where
        one runs model exchange (as an FMU plant's)."""
        if not self.model_exchange:
            return {}
        return {"events": sum(plant.events for _, plant in self.components)}

    def check_batch_size(self, n: int) -> None:
        for _, plant in self.components:
            plant.check_batch_size(n)

    # -- stepping ----------------------------------------------------------------------------

    def reset(self, *, seeds: np.ndarray) -> np.ndarray:
        self._k = 0
        n = len(seeds)
        width = max([len(c.outputs) for c, _ in self.components] + [1])
        self._held = np.zeros((n, len(self.components), width))
        for i, (c, plant) in enumerate(self.components):
            self._held[:, i, : len(c.outputs)] = plant.reset(seeds=seeds)
        self._u_last = np.zeros((n, len(self.config.inputs)))
        if self.master == "jacobi":  # FMPy: every connector starts at 0
            self._held[:] = 0.0
        return self._system_y()

    def _system_y(self) -> np.ndarray:
        """``y`` in the controller's units from the components' outputs, checked."""
        routes, (src, index) = self._routes[2], self._output_at
        raw = routes[:, 2] * self._held[:, src, index] + routes[:, 3]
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
        """Apply ``ū_k`` to the system's inputs, step every component once (the module's
        masters), return ``y_{k+1}``."""
        n = self._held.shape[0]
        scale, offset = self._maps["input"]
        what = f"SSP {self.archive.name}: step() was given u_bar"
        u = scale * batch_rows(u_bar, (n, len(scale)), what) + offset
        self.note_step(self._k)
        jacobi = self.master == "jacobi"
        held = self._held.copy() if jacobi else self._held
        given = self._u_last if jacobi else u
        wiring, starts, _ = self._routes
        for i, (c, plant) in enumerate(self.components):
            inputs = np.empty((n, len(c.inputs)))
            for j in range(len(c.inputs)):
                source, index, factor, offset = wiring[i, j]
                if source == -2:
                    inputs[:, j] = starts[i, j]
                    continue
                value = given[:, int(index)] if source == -1 else held[:, int(source), int(index)]
                inputs[:, j] = factor * value + offset
            self._held[:, i, : len(c.outputs)] = plant.step(inputs)
        self._u_last = u
        self._k += 1
        return self._system_y()

    def compiled_step(self) -> CompiledStep | None:
        """The system stepped from compiled code (:func:`.compiled.system_block`): each
        component's calls as its own :meth:`FmuPlant.compiled_step` makes them, routed by the
        wiring.  ``None`` (the Python path) where a component runs model exchange or records a
        variable."""
        plants = [plant for _, plant in self.components]
        if not plants or any(p.model_exchange or p.config.record for p in plants):
            return None
        steps = [p.compiled_step() for p in plants]
        if any(s is None for s in steps):
            return None
        wiring, starts, outputs = self._routes
        (u_scale, u_offset), (y_scale, y_offset) = (
            tuple(np.broadcast_to(np.asarray(v, dtype=np.float64), (size,)).copy() for v in pair)
            for pair, size in (
                (self._maps["input"], len(self.config.inputs)),
                (self._maps["output"], len(self.config.outputs)),
            )
        )
        routes = Wiring(
            wiring, starts, outputs, u_scale, u_offset, y_scale, y_offset, self.master == "jacobi"
        )
        clock = Clock(float(self.config.start_time), float(self.config.step_size))

        def args(seeds: slice) -> tuple:
            per = [s.args(seeds) for s in steps]
            return (
                tuple(a[0] for a in per),
                tuple(a[1] for a in per),
                tuple(a[2] for a in per),
                routes,
                self._held[seeds],
                self._u_last[seeds],
                clock,
            )

        def advanced(n: int) -> None:
            self._k += n
            for s in steps:
                s.advanced(n)

        def failure(k: int, i: int, code: int, status: int, y: float) -> Exception:
            if code == 4:
                name = self.config.outputs[status]
                return FMUError(
                    f"SSP {self.archive.name}: {output_problem(name, y)} at step {k + 1}"
                )
            return steps[int(y)].failure(k, i, code, status, 0.0)

        def start(n: int) -> None:
            for s in steps:
                s.start(n)

        return CompiledStep(system_block, args, advanced, failure, start, lambda done: {})

    # -- the plant's state, for a run that continues this one -------------------------------

    def state(self) -> np.ndarray | None:
        """Every seed's system state, ``(n_seeds, width)``: ``y``, the components' outputs held
        (what the connections carry), the system's last input, each component's state width and
        then each component's :meth:`FmuPlant.state`; ``None`` if a component cannot hand its
        state over."""
        states = [plant.state() for _, plant in self.components]
        if not self.components or any(x is None for x in states):
            return None
        n = self._held.shape[0]
        widths = np.array([[x.shape[1] for x in states]] * n, dtype=np.float64)
        head = [self._system_y(), self._held.reshape(n, -1), self._u_last, widths]
        return np.concatenate([*head, *states], axis=1)

    def restore(self, state: np.ndarray, k: int) -> None:
        """Put :meth:`state`'s rows back into the instances :meth:`reset` made, the next step
        being ``k``."""
        if not all(plant.can_save_state for _, plant in self.components):
            raise NotImplementedError(f"SSP {self.archive.name}: a component cannot restore")
        state = np.asarray(state, dtype=np.float64)
        n, (_, c, width) = state.shape[0], self._held.shape
        at = len(self.config.outputs)
        self._held[:] = state[:, at : at + c * width].reshape(n, c, width)
        at += c * width
        self._u_last[:] = state[:, at : at + self._u_last.shape[1]]
        at += self._u_last.shape[1]
        widths = state[0, at : at + c].astype(np.int64)
        at += c
        for (_, plant), w in zip(self.components, widths):
            plant.restore(state[:, at : at + w], k)
            at += w
        self._k = int(k)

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

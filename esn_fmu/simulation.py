"""The closed loop: sense -> controller -> saturation -> plant -> log, over blocks of steps.

Two loops close it, with the same compiled controller step
(:func:`esn_fmu.kernel.controller_step`):

* :class:`StepperLoop` steps any :class:`~esn_fmu.plants.Plant` (FMUs included)
  once per sample for all seeds together;
* :class:`FusedLoop` runs the built-in plants inside the compiled kernel, many
  steps per seed at a time (the fast path; same numbers, see the tests).

:class:`Simulation` owns one batch of seeds: their controller state, their noise
streams, TESN's prior phase, and yields the log block by block so memory does
not grow with the run length.  :func:`simulate` collects everything into a
:class:`Trajectory` for small runs and notebooks.
"""

from __future__ import annotations

import logging
import time
import typing
from dataclasses import dataclass, field
from typing import Iterator, Literal

import numpy as np
import pandas as pd


from .config import FmuPlantConfig, MimoPlantConfig, RunConfig
from .controller import ControllerState, HyperDraws, init_controller
from .errors import ConfigError
from .hyper import HYPER_NAMES
from .methods import LAW_OPEN_LOOP
from .plants import Plant, open_plant, require_plant
from .protocol import F_SAT
from .randomness import stream, validate_seeds
from .references import checked_values, is_normalised, reference_region
from .scaling import IDENTITY
from .signals import SISO, SignalLayout

__all__ = [
    "Simulation",
    "PlantFailed",
    "Block",
    "Trajectory",
    "simulate",
    "FusedLoop",
    "StepperLoop",
    "Engine",
    "Start",
]

from .loops import FusedLoop, PlantFailed, StepperLoop  # noqa: E402

logger = logging.getLogger(__name__)

Engine = Literal["auto", "fused", "stepper"]
ENGINES: tuple[str, ...] = typing.get_args(Engine)
"""The engines by name: ``fused`` (built-in plant and controller in one compiled kernel), the
general ``stepper``, or ``auto`` (the fused one where it applies)."""


@dataclass(frozen=True, slots=True)
class Block:
    """Steps ``k0 .. k0 + n - 1`` of a batch: ``signals`` is ``(n_seeds, layout.n_rows, n)``,
    ``y_ref`` ``(p, n)`` (the plant's units); ``recorded`` holds the plant's recorded variables
    (FMU ``record=``), each ``(n_seeds, n)``."""

    k0: int
    y_ref: np.ndarray
    signals: np.ndarray
    recorded: dict[str, np.ndarray] = field(default_factory=dict)
    snapshot: dict | None = None
    """:meth:`Simulation.saved` after this block, when it ends at a snapshot step
    (``snapshot_every``)."""

    @property
    def n_steps(self) -> int:
        return self.signals.shape[2]


@dataclass(frozen=True)
class Start:
    """Where a simulation starts from a saved one (``init_from=``): step ``k``, every seed's
    saved controller (named arrays as :meth:`esn_fmu.state.ControllerState.arrays` gives them, in
    the simulation's seed order), the plant's saved state (``None``: the plant starts from rest)
    and the noise streams' states (``None``: each seed's own stream from its start, as for a
    trained controller given to other seeds)."""

    k: int
    controller: dict[str, np.ndarray]
    plant: np.ndarray | None = None
    noise: list | None = None

    def check(self, state: ControllerState, config) -> None:
        """Refuse a saved controller of other dimensions than ``config``'s (a
        :class:`ConfigError` naming both)."""
        for name in ("W_rT", "W_inT"):
            saved, drawn = np.shape(self.controller[name])[1:], getattr(state.fixed, name).shape[1:]
            if saved != drawn:
                raise ConfigError(
                    f"the saved controller has {name} of shape {saved}, this config's is {drawn}: "
                    f"continue it with its own reservoir_size and tap_size"
                )


class Simulation:
    """One batch of seeds running one :class:`RunConfig`.

    Parameters
    ----------
    config
        What to simulate.
    seeds
        Distinct integers >= 0; each seed's result does not depend on the others.
    plant
        A plant object to step instead of the one ``config.plant`` describes (an FMU
        plant in ``config.plant`` is opened here when none is given).
    engine
        ``"fused"`` (built-in plants only), ``"stepper"``, or ``"auto"`` (fused
        when no plant object is given).
    """

    def __init__(
        self,
        config: RunConfig,
        seeds,
        *,
        plant: Plant | None = None,
        engine: Engine = "auto",
        start: "Start | None" = None,
    ) -> None:
        self.config = config
        self.seeds = validate_seeds(seeds)
        self.start = start
        """A saved controller to start from (``init_from=``), or None: every seed drawn afresh."""
        k_start = start.k if start is not None else 0
        if engine not in ENGINES:
            raise ConfigError(f"engine={engine!r}: choose {', '.join(ENGINES)}")
        if engine == "fused" and plant is not None:
            raise ConfigError(
                "engine='fused' runs the built-in plants only; use 'stepper' with a plant object"
            )
        if plant is None and isinstance(config.plant, MimoPlantConfig) and engine == "fused":
            raise ConfigError(
                f"engine='fused' runs the paper's plants; {config.plant.name} is stepped "
                "('stepper')"
            )
        ctrl = config.controller
        reference = checked_values(config.reference, k_start + config.steps + ctrl.tap_size)
        if plant is None and isinstance(config.plant, (FmuPlantConfig, MimoPlantConfig)):
            # its outputs scaled by the region the reference visits, as run() scales them
            config.plant.signals().check_loop(reference, ctrl)
            plant = open_plant(config.plant, region=reference_region(config, reference))
        if plant is not None:
            require_plant(plant)
        self.layout = plant.signals() if plant is not None else SISO
        """The plant's inputs and outputs: the rows of the kernel's output, the log's columns."""
        m = self.layout.m
        self.scaling = plant.scaling() if plant is not None else IDENTITY
        """The maps between the plant's units and the controller's (:mod:`esn_fmu.scaling`)."""
        self.layout.check_loop(reference, ctrl)
        if is_normalised(config.reference):
            self.y_ref, self.y_ref_plant = reference, self.scaling.reference_to_plant(reference)
        else:
            self.y_ref, self.y_ref_plant = (
                self.scaling.reference_to_normalised(reference),
                reference,
            )
        """``y^d`` as the controller sees it (normalised) and as the logs hold it (the plant's
        units)."""
        t0 = time.perf_counter()
        self.actuator = plant.actuator_range() if plant is not None else F_SAT
        """The range ``(u_min, u_max)`` of ``ū`` (the plant's actuator; the paper's f_sat for
        built-in plants)."""
        self.state, self.hyper = init_controller(
            ctrl,
            self.seeds,
            actuator=self.actuator,
            u_rest=self.scaling.rest(m),
            gains=self.layout.feedback_gains(ctrl),
        )
        if start is not None:
            start.check(self.state, ctrl)
            self.state.restore(start.controller)
        logger.debug("initialised %d seeds in %.2f s", len(self.seeds), time.perf_counter() - t0)
        n = len(self.seeds)
        if plant is None and engine != "stepper":
            self.loop: FusedLoop | StepperLoop = FusedLoop(config.plant, n)
        else:
            self.loop = StepperLoop(
                plant if plant is not None else open_plant(config.plant), self.seeds
            )
        self._noise = [stream(int(s), "noise") for s in self.seeds]
        if (
            start is not None and start.noise is not None
        ):  # the same seeds continued: their noise goes on
            for g, saved in zip(self._noise, start.noise):
                g.bit_generator.state = saved
        self.k_start = k_start
        """The first closed-loop step this simulation takes (0, or where a continued run
        stopped)."""
        self._k = k_start
        self.warm_start = False
        """Whether a saved controller met a plant that restarted from rest (its histories
        restarted too)."""
        self.end_state: dict[str, np.ndarray | list] | None = None
        """:meth:`saved` after the last step, once :meth:`blocks` has run to the end."""
        self.prior: dict[str, np.ndarray] | None = None

    @property
    def n_seeds(self) -> int:
        return len(self.seeds)

    @property
    def steps_done(self) -> int:
        """Closed-loop steps simulated (and yielded) so far."""
        return self._k - self.k_start

    @property
    def k(self) -> int:
        """The next closed-loop step (``k_start + steps_done``)."""
        return self._k

    def saved(self) -> dict[str, np.ndarray | list]:
        """Every seed's state after the steps so far, enough to continue exactly
        (:class:`Start`): the controller's named arrays, the plant's state (``None`` if it cannot
        hand it over) and the noise streams'."""
        return {
            "controller": self.state.arrays(),
            "plant": self.loop.plant_state(),
            "noise": [g.bit_generator.state for g in self._noise],
        }

    @property
    def law(self) -> int:
        """The code of the method's control law (:data:`esn_fmu.methods.LAWS`)."""
        return self.config.method.spec.law.code

    def prior_phase(self) -> dict[str, np.ndarray] | None:
        """A prior phase (TESN's, TESN+FB's): open-loop ``f_sat(N(mean, std))`` inputs, RLS on the
        measured outputs.

        The plant and the reservoirs start from rest, the readout and ``P`` learn,
        then the plant and the reservoirs are put back to rest (``w_out`` and ``P``
        are kept) so that every method's closed loop starts from the same state.
        Returns the prior-phase log (signals of shape ``(n_seeds, steps)``), or
        ``None`` for methods without a prior phase.
        """
        if (
            not self.config.method.spec.prior_phase or self.start is not None
        ):  # a saved controller is trained
            return None
        prior = self.config.controller.prior
        m, p = self.layout.m, self.layout.p
        inputs = np.empty((self.n_seeds, m, prior.steps))
        noise = np.empty((self.n_seeds, p, prior.steps))
        for idx, seed in enumerate(self.seeds):
            rng = stream(int(seed), "prior")
            # step-major draws (a step's m inputs, then the next step's): one input is the paper's
            inputs[idx] = rng.normal(prior.mean, prior.std, (prior.steps, m)).T
            noise[idx] = rng.standard_normal((prior.steps, p)).T * self.config.controller.noise_std
        out = np.empty((self.n_seeds, self.layout.n_rows, prior.steps))
        self.loop.reset()
        self.loop.start_histories(self.state)
        y_ref = np.zeros((p, prior.steps + self.config.controller.tap_size))
        self.loop.advance(
            self.state,
            LAW_OPEN_LOOP.code,
            self.config.controller.leak_rate,
            0,
            prior.steps,
            y_ref,
            noise,
            inputs,
            out,
        )
        failed = self.state.diverged_at >= 0
        if failed.any():
            logger.warning("%d seed(s) diverged during the prior phase", int(failed.sum()))
            self.state.diverged_at[failed] = 0
        self.state.restart_loop()
        self.scaling.signals_to_plant(out, self.layout)
        self.prior = self.layout.by_column(out)
        return self.prior

    def blocks(
        self,
        block_steps: int = 1000,
        *,
        into: np.ndarray | None = None,
        snapshot_every: int | None = None,
    ) -> Iterator[Block]:
        """Run the closed loop (after the prior phase, if any), yielding the log block by block.

        If the plant fails mid-block, the rows up to and including the failing step are yielded as a
        last, shorter block, then the plant's error is raised.  With ``into``, an ``(n_seeds,
        layout.n_rows, steps)`` array, the whole log is written there and each block's ``signals``
        is a view of it (what :func:`simulate` does: no copy at the end).  With ``snapshot_every``
        ``K``, blocks also end at every step that is a multiple of ``K``, and a block ending there
        carries :meth:`saved` as its ``snapshot``.
        """
        expected = (self.n_seeds, self.layout.n_rows, self.config.steps)
        if into is not None and into.shape != expected:
            raise ConfigError(f"into= has shape {into.shape}, expected {expected}")
        if block_steps < 1:
            raise ConfigError(f"block_steps={block_steps!r}: must be >= 1")
        if self._k != self.k_start:
            raise RuntimeError("a Simulation runs once; make a new one")
        if self.config.method.spec.prior_phase and self.prior is None:
            self.prior_phase()
        self.loop.reset()
        start = self.start
        if start is None or not self.loop.restore_plant(start.plant, self.k_start):
            if start is not None:  # a trained controller on a plant at rest: the warm start
                self.warm_start = True
                self.state.restart_loop()
            self.loop.start_histories(self.state)
            if start is not None:
                self._measured_rest()
        ctrl = self.config.controller
        law, leak, delta = self.law, ctrl.leak_rate, ctrl.tap_size
        to_plant = self.scaling.signals_to_plant
        empty = np.empty((self.n_seeds, self.layout.m, 0))
        try:
            end = self.k_start + self.config.steps
            while self._k < end:
                k0 = self._k
                n = min(block_steps, end - k0)
                if snapshot_every:
                    n = min(n, snapshot_every - k0 % snapshot_every)
                # step-major (a step's p draws together), so no draw depends on the block's length
                noise = (
                    np.stack([g.standard_normal((n, self.layout.p)).T for g in self._noise])
                    * ctrl.noise_std
                )
                at = k0 - self.k_start
                out = (
                    np.empty((self.n_seeds, self.layout.n_rows, n))
                    if into is None
                    else into[:, :, at : at + n]
                )
                # (p, n + delta), contiguous: the kernels read it row by row
                y_ref = np.ascontiguousarray(self.y_ref[:, k0 : k0 + n + delta])
                try:
                    self.loop.advance(self.state, law, leak, k0, n, y_ref, noise, empty, out)
                except PlantFailed as failure:
                    done = failure.completed
                    self._k += done
                    to_plant(out[:, :, :done], self.layout)
                    yield Block(
                        k0=k0,
                        y_ref=self.y_ref_plant[:, k0 : k0 + done].copy(),
                        signals=out[:, :, :done].copy(),
                        recorded={k: v[:, :done].copy() for k, v in self._recorded().items()},
                    )
                    raise failure.cause
                self._k += n
                if self._k == end:  # before the plant is closed: what a continued run starts from
                    self.end_state = self.saved()
                snapshot = (
                    self.saved() if snapshot_every and self._k % snapshot_every == 0 else None
                )
                to_plant(out, self.layout)
                yield Block(
                    k0=k0,
                    y_ref=self.y_ref_plant[:, k0 : k0 + n].copy(),
                    signals=out,
                    recorded=self._recorded(),
                    snapshot=snapshot,
                )
        finally:
            self.loop.close()

    def _measured_rest(self) -> None:
        """The warm start's ``ỹ`` history: a trained controller meets a plant at rest as a
        deployed one can, its ``ỹ`` history the first measurement ``ỹ_0`` (sensor noise
        included: all the controller sees of the plant's rest; the first step's change
        ``ỹ_{-1} - ỹ_0`` is then zero), after its reservoirs restart washed out and ``ū``'s and
        ``u^f``'s histories at the rest input.  The exported controller's ``start_at_rest`` does
        the same (:mod:`esn_fmu.export`)."""
        histories = self.state.histories
        first_noise = np.empty((self.n_seeds, self.layout.p))
        for i, g in enumerate(self._noise):  # step k_start's draws, read and put back
            kept = g.bit_generator.state
            first_noise[i] = g.standard_normal((1, self.layout.p))[0]
            g.bit_generator.state = kept
        rest = histories.y_window[:, :, -1]  # the plant's rest output (start_histories)
        histories.y_window[:] = (rest + first_noise * self.config.controller.noise_std)[:, :, None]

    def _recorded(self) -> dict[str, np.ndarray]:
        return self.loop.recorded if isinstance(self.loop, StepperLoop) else {}

    @property
    def record_schema(self) -> dict[str, np.dtype]:
        """The plant's recorded variables (name -> dtype), empty for built-in plants."""
        return self.loop.record_schema if isinstance(self.loop, StepperLoop) else {}

    def seed_table(self) -> pd.DataFrame:
        """One row per seed: the seed, its drawn hyperparameters, the step it diverged at (or NA)
        and the events its FMU plant handled (model exchange; NA otherwise)."""
        diverged = pd.array(
            np.where(self.state.diverged_at >= 0, self.state.diverged_at, 0), dtype="Int64"
        )
        diverged[self.state.diverged_at < 0] = pd.NA
        h: HyperDraws = self.hyper
        extra = self.loop.plant.seed_columns() if isinstance(self.loop, StepperLoop) else {}
        events = pd.array(
            extra["events"] if "events" in extra else [pd.NA] * self.n_seeds, dtype="Int64"
        )
        return pd.DataFrame(
            {
                "seed": self.seeds,
                **{name: getattr(h, name) for name in HYPER_NAMES},
                "diverged_at": diverged,
                "events": events,
            }
        )


@dataclass(frozen=True, slots=True)
class Trajectory:
    """A whole run in memory: each signal ``(n_seeds, steps)``, keyed by the log's column names
    (``layout``'s), and ``y_ref`` ``(steps,)`` for one output, ``(p, steps)`` for several.  What
    a user indexes is squeezed for one output, as python-control squeezes a SISO response; inside
    the core a reference is always ``(p, steps)``.

    Examples
    --------
    >>> traj = simulate(RunConfig(method="fb", steps=50), seeds=[0, 1])
    >>> traj.signals["u_bar"].shape
    (2, 50)
    >>> list(traj.to_pandas().columns)[:4]
    ['seed', 'k', 'y_ref', 'y']
    """

    config: RunConfig
    seeds: np.ndarray
    y_ref: np.ndarray
    signals: dict[str, np.ndarray]
    seed_table: pd.DataFrame
    prior: dict[str, np.ndarray] | None
    layout: SignalLayout = SISO

    @property
    def error(self) -> np.ndarray:
        """Tracking error ``y^d_k - y_k``: ``(n_seeds, steps)`` for one output, ``(n_seeds, p,
        steps)`` for several (squeezed as :attr:`y_ref` is)."""
        y = np.stack([self.signals[c] for c in self.layout.columns("y")], axis=1)
        error = self.y_ref.reshape(self.layout.p, -1)[None] - y
        return error[:, 0] if self.layout.p == 1 else error

    def to_pandas(self) -> pd.DataFrame:
        """The long table: one row per (seed, k) with ``seed, k``, the reference and every signal
        (the log's columns, :mod:`esn_fmu.signals`)."""
        n, steps = self.signals[self.layout.row_columns[0]].shape
        data = {
            "seed": np.repeat(self.seeds, steps),
            "k": np.tile(np.arange(steps, dtype=np.int64), n),
        }
        for column, values in zip(
            self.layout.reference_columns, self.y_ref.reshape(self.layout.p, steps)
        ):
            data[column] = np.tile(values, n)
        data.update({name: self.signals[name].ravel() for name in self.layout.row_columns})
        return pd.DataFrame(data)


def simulate(
    config: RunConfig,
    seeds,
    *,
    plant: Plant | None = None,
    engine: Engine = "auto",
    block_steps: int = 1000,
) -> Trajectory:
    """Run ``config`` for ``seeds`` and keep everything in memory.

    For large runs use :func:`esn_fmu.run`, which streams to Parquet instead.  An FMU plant
    is the config's: ``RunConfig(plant=FmuPlantConfig(...))``.

    Examples
    --------
    >>> traj = simulate(RunConfig(method="esn+fb", steps=200), seeds=range(4))
    >>> bool(np.isfinite(traj.signals["y"]).all())
    True
    """
    if plant is not None and config.fmu is not None:
        raise ConfigError("give either plant= or an FMU plant, not both")
    if config.fmu is not None and config.fmu.commissioning != "off":
        from .commissioning import commission_run

        config = commission_run(config).config
    from .preflight import check_resources

    check_resources(config, len(validate_seeds(seeds)), block_steps=block_steps, in_memory=True)
    sim = Simulation(config, seeds, plant=plant, engine=engine)
    sim.prior_phase()
    log = np.empty((sim.n_seeds, sim.layout.n_rows, config.steps))  # the blocks write into it
    blocks = list(sim.blocks(block_steps, into=log))
    signals = sim.layout.by_column(log)
    for name in sim.record_schema:  # FMU variables recorded every step
        signals[name] = np.concatenate([b.recorded[name] for b in blocks], axis=1)
    y_ref = np.concatenate([b.y_ref for b in blocks], axis=1)  # (p, steps)
    return Trajectory(
        config=config,
        seeds=sim.seeds,
        y_ref=y_ref[0] if sim.layout.p == 1 else y_ref,
        signals=signals,
        seed_table=sim.seed_table(),
        prior=sim.prior,
        layout=sim.layout,
    )

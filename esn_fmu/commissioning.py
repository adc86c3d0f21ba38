"""Commissioning: a short identification experiment on an FMU plant, and the settings it gives.

What an engineer does before closing a loop on a plant nobody has tuned for (Åström and
Hägglund's step-test autotuning; Skogestad's SIMC rules, 2003), in four steps:

1. **The experiment** (:mod:`esn_fmu.step_test`): one instance of the plant, open loop, in
   its own units.  A *baseline* holds every input at the value it rests at
   (its start value); then, for each input in turn, that input steps to ``u_0 + a`` for a hold
   and to ``u_0 - a`` for another (``a`` = :data:`STEP_SHARE` of its actuator range, both levels
   inside the range; an input resting at an end of its range steps twice the same way), the
   other inputs resting.  Each output's change is the stepped run less the baseline, so the
   plant's own drift (an initial transient, a start away from rest) is taken away exactly: the
   runs are deterministic.  ``1 + m`` runs of ``2 x hold`` steps: linear in the inputs.
2. **The model** (:mod:`esn_fmu.identification`): per input-output pair, the static gain with
   its sign (from both levels), the time constant and the dead time (from both steps), whether it
   integrates, an inverse response, an overshoot.
3. **The settings** (:func:`choose_settings`), each by a named rule (docs/commissioning.md):
   the output map's sign (a negative gain flips it, so the controller's normalised plant always
   has a positive gain and the loop closes the right way), the sample period (a power-of-two
   multiple of the FMU's step, :data:`SAMPLES_PER_LAG`), the P-D gains by SIMC on the
   normalised model, integrating and non-minimum-phase pairs by their own SIMC rules, and TESN's
   prior from the input the reference's region asks for.
4. **What a user sees**: :class:`Commissioning` (the experiment, the models, the settings, the
   rules), which ``run`` records in run.json and logs in one line, and ``esn-fmu identify``
   writes out (the model, a study file, a figure).

Commissioning chooses only what is left at its default: a gain, sample period or prior given by
the user is kept (:func:`apply`).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Callable, NamedTuple, Sequence

import numpy as np

from .errors import FmuConfigError
from .identification import UNSTABLE, PairModel
from .plants import open_plant
from .references import checked_values, reference_region
from .step_test import (
    STEP_SHARE,
    ExperimentData,
    fit_models,
    hold_steps,
    operating_input,
    operating_model,
    operating_run,
    run_experiment,
    settled_reach,
)
from .scaling import NORMALISED_INPUT, NORMALISED_OUTPUT

if TYPE_CHECKING:  # pragma: no cover
    from .config import RunConfig
    from .fmu.plant import FmuPlant
    from .plant_config import FmuPlantConfig

logger = logging.getLogger(__name__)

__all__ = [
    "Commissioning",
    "Settings",
    "commission",
    "choose_settings",
    "apply",
    "commissioned",
    "commission_run",
    "commissioned_once",
    "actuator_spans",
    "Commissioned",
    "STEP_SHARE",
    "SAMPLES_PER_LAG",
    "STEP_FACTORS",
    "TAU_C_SAMPLES",
    "BELOW_RESONANCE",
    "PAIRING_RGA",
    "rga_pairing",
]

SAMPLES_PER_LAG = 3.0
"""The sample period is chosen so that the plant's lag spans about this many samples (ours,
calibrated on ``esn-fmu tune``: its best sample periods on the zoo gave the lag 2 to 4 samples,
and the paper's plants respond within one or two), as a power-of-two multiple of the FMU's own
step (:data:`STEP_FACTORS`, the nearest on a log scale)."""

STEP_FACTORS = (0.5, 1.0, 2.0, 4.0, 8.0)
"""The multiples of the FMU's own step commissioning picks the sample period from (ours; tune's
``step_factor`` searches 0.5 to 4)."""

PROPORTIONAL = 0.1
"""The share of SIMC's proportional gain ``K_c`` the law's ``K_D`` gets (ours, calibrated on the
zoo: with all of it the tracking tasks end 1.5 to 5 times further off; the ESN's feedforward
gives the fast part of the response, and ``K_D`` acts on the noisy measurement)."""

PAIRING_RGA = (0.67, 1.5)
"""A pairing of inputs with outputs is used where each pair's relative gain lies in this range
(ours, from Bristol's rule: near 1, never negative); else the static decoupler."""

TAU_C_SAMPLES = 2.0
"""SIMC's closed-loop time constant is at least this many samples (ours: the sensor noise and
the ESN share the loop)."""

BELOW_RESONANCE = 0.5
"""With a resonance of period ``P`` (:attr:`PairModel.ringing`), SIMC's ``τ_c`` is at least this
times ``P``: the loop's bandwidth ``1/τ_c`` then stays below about a third of the resonance's
frequency ``2π/P``, the rule of thumb for a lightly damped mode the controller does not model
(ours, checked on a PythonFMU drive: at ``τ_c`` = 2 samples, a fifth of the period, the loop
oscillates against the actuator's limits and ends 14 % off; at half the period, 0.02 %)."""


@dataclass(frozen=True)
class Settings:
    """What commissioning chose, in the controller's units: ``k_p``, ``k_d`` (the P-D law's,
    section 2.2), ``step_factor`` (the sample period as a multiple of the FMU's own step),
    ``output_sign`` (per output: -1 flips its map), ``prior_mean``/``prior_std`` (TESN's), and
    for several inputs ``gain_p``/``gain_d`` (the P-D law's gain matrices); ``rules`` names the
    rule behind each, ``notes`` what an operator should know."""

    k_p: float
    k_d: float
    step_factor: float
    output_sign: tuple[float, ...]
    prior_mean: float
    prior_std: float
    gain_p: tuple[tuple[float, ...], ...] | None = None
    gain_d: tuple[tuple[float, ...], ...] | None = None
    output_map: tuple[tuple[float, float], ...] | None = None
    """Each output's map ``(scale, offset)`` made anew (a reference on the normalised range),
    before the sign is applied; ``None``: the resolved map stays."""
    rules: dict[str, str] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        out = {
            "k_p": self.k_p,
            "k_d": self.k_d,
            "step_factor": self.step_factor,
            "output_sign": list(self.output_sign),
            "prior_mean": self.prior_mean,
            "prior_std": self.prior_std,
            "rules": dict(self.rules),
            "notes": list(self.notes),
        }
        if self.output_map is not None:
            out["output_map"] = [list(r) for r in self.output_map]
        if self.gain_p is not None:
            out["gain_p"] = [list(r) for r in self.gain_p]
            out["gain_d"] = [list(r) for r in (self.gain_d or ())]
        return out


@dataclass(frozen=True)
class Commissioning:
    """An FMU plant commissioned: the experiment (:class:`ExperimentData`), each pair's model
    (``models[j][i]``: output ``j``, input ``i``, in the plant's units and seconds), the
    normalised gains the rules used, and the :class:`Settings`."""

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    data: ExperimentData
    models: tuple[tuple[PairModel, ...], ...]
    normalised_gain: np.ndarray
    settings: Settings

    @property
    def plant_steps(self) -> int:
        """The plant steps the experiment took (its cost): ``(1 + m) x 2 x hold``, and ``4 x
        hold`` at an operating point."""
        return self.data.plant_steps

    def record(self) -> dict[str, Any]:
        """run.json's ``commissioning``: the experiment's shape, the models and the settings."""
        return {
            "experiment": {
                "hold": self.data.hold,
                "step_size": self.data.step_size,
                "plant_steps": self.plant_steps,
                "levels": {
                    name: {"rest": lv[0], "first": lv[1], "second": lv[2]}
                    for name, lv in zip(self.inputs, self.data.levels)
                },
            },
            "models": {
                f"{out}<-{inp}": self.models[j][i].to_dict()
                for j, out in enumerate(self.outputs)
                for i, inp in enumerate(self.inputs)
            },
            "normalised_gain": self.normalised_gain.tolist(),
            "settings": self.settings.to_dict(),
        }

    def log(self) -> None:
        """Log :meth:`line`, and each note as a warning."""
        logger.info("%s", self.line())
        for note in self.settings.notes:
            logger.warning("commissioning: %s", note)

    def line(self) -> str:
        """The one line ``run`` logs: what the experiment found and what was chosen."""
        s = self.settings
        found = "; ".join(
            f"{out}<-{inp}: " + _describe(self.models[j][i])
            for j, out in enumerate(self.outputs)
            for i, inp in enumerate(self.inputs)
        )
        flips = [o for o, sign in zip(self.outputs, s.output_sign) if sign < 0]
        chosen = (
            f"K_P {s.k_p:.3g}, K_D {s.k_d:.3g}, sample period x{s.step_factor:g}"
            + (f", output map of {', '.join(flips)} flipped (negative gain)" if flips else "")
            + (
                ""
                if s.gain_p is None
                else ", inputs paired with outputs by relative gain"
                if s.rules.get("gain_matrix", "").startswith("the pairing")
                else ", a static decoupler"
            )
        )
        return f"commissioning ({self.plant_steps} open-loop steps): {found}; chose {chosen}"


def _describe(model: PairModel) -> str:
    if not model.responds:
        return "no response"
    if model.integrating:
        text = f"integrating, rate gain {model.gain:.3g}/s, delay {model.dead_time:.3g} s"
    else:
        text = (
            f"gain {model.gain:.3g}, time constant {model.time_constant:.3g} s, "
            f"delay {model.dead_time:.3g} s"
        )
    flags = [n for n, on in (("inverse response", model.inverse_response),
                              ("overshoot", model.overshoot)) if on]  # fmt: skip
    if model.ringing:
        flags.append(f"rings with a period of {model.ringing:.3g} s")
    return text + (f" ({', '.join(flags)})" if flags else "")


# -- 3. the settings -------------------------------------------------------------------------------


def lag_of(model: PairModel, gain: float) -> float:
    """The time a pair takes to show most of a change, in seconds: ``τ + θ``, and for an
    integrating pair (``gain``: its normalised rate gain per second) ``θ`` plus the time its
    output takes to cross one normalised unit at a unit input, ``1 / |k'|``."""
    if model.integrating:
        return model.dead_time + (1.0 / abs(gain) if gain else 0.0)
    return model.lag


def step_factor(lags: Sequence[float], h: float) -> float:
    """The sample period as a multiple of the FMU's step ``h`` (one of :data:`STEP_FACTORS`):
    the one that makes the slowest pair's lag nearest :data:`SAMPLES_PER_LAG` samples, on a log
    scale (1 if no pair has a lag)."""
    lags = [lag for lag in lags if lag > 0]
    if not lags:
        return 1.0
    want = max(lags) / (SAMPLES_PER_LAG * h)
    return min(STEP_FACTORS, key=lambda f: abs(math.log(f / want)))


def simc_gains(model: PairModel, gain: float, h: float) -> tuple[float, float, str]:
    """``(K_P, K_D, rule)`` of the incremental P-D law for one pair by Skogestad's SIMC rules
    (2003), on the normalised model (``gain``: normalised static gain, or rate gain per second
    for an integrating pair; ``h``: the run's sample period).

    The incremental law ``u_k = ū_{k-1} + K_P e_k + K_D (ỹ_{k-1} - ỹ_k)`` is a PI controller in
    velocity form acting with its proportional part on the measurement: ``K_D = K_c`` and
    ``K_P = K_c h / τ_I``; the law gets :data:`PROPORTIONAL` of ``K_c`` as ``K_D``.  SIMC:
    ``τ_c = max(θ, lag / 2, 2 h)`` (ours: the tight ``τ_c = θ`` bounded below, :func:`lag_of`,
    :data:`TAU_C_SAMPLES`); first order plus delay ``K_c = τ / (k (τ_c + θ))``,
    ``τ_I = min(τ, 4 (τ_c + θ))``; integrating ``K_c = 1 / (k' (τ_c + θ))``,
    ``τ_I = 4 (τ_c + θ)``.  An inverse response doubles ``τ_c`` (its delay is already the time
    the response takes to turn), an overshoot too; a resonance keeps ``τ_c`` at least
    :data:`BELOW_RESONANCE` of its period."""
    theta = model.dead_time
    tau_c = max(theta, 0.5 * lag_of(model, gain), TAU_C_SAMPLES * h)
    if model.inverse_response or model.overshoot:
        tau_c *= 2.0
    slowed = BELOW_RESONANCE * model.ringing > tau_c
    tau_c = max(tau_c, BELOW_RESONANCE * model.ringing)
    if model.integrating:
        k_c = 1.0 / (gain * (tau_c + theta))
        tau_i = 4.0 * (tau_c + theta)
        rule = "SIMC, integrating process"
    else:
        tau = max(model.time_constant, h)
        k_c = tau / (gain * (tau_c + theta))
        tau_i = min(tau, 4.0 * (tau_c + theta))
        rule = "SIMC, first order plus dead time"
    if model.inverse_response:
        rule += ", detuned for an inverse response"
    elif model.overshoot:
        rule += ", detuned for an overshoot"
    if slowed:
        rule += ", slowed below a resonance"
    return float(k_c * h / tau_i), float(PROPORTIONAL * k_c), rule


def choose_settings(
    models: Sequence[Sequence[PairModel]],
    maps: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    h: float,
) -> tuple[Settings, np.ndarray]:
    """The settings from the models (``models[j][i]``), the maps between the plant's units and
    the controller's (``maps``: the inputs' and the outputs' scale and offset) and the FMU's step
    ``h`` (TESN's prior the middle of the normalised range: :func:`prior_for` knows better where
    the reference's region is known).  Returns the settings and the normalised gains ``(p, m)``
    (a flipped output's made positive)."""
    (s_u, _), (s_y, _) = maps
    p, m = len(models), len(models[0])
    flat = [models[j][i] for j in range(p) for i in range(m)]
    responding = [mo for mo in flat if mo.responds]
    if not responding:
        raise FmuConfigError(
            "commissioning: no output responded to any input's steps: the plant cannot be "
            "controlled through these inputs"
        )
    unstable = [mo for mo in flat if mo.responds and mo.unstable]
    if unstable:
        raise FmuConfigError(
            "commissioning: the plant is unstable in open loop (after an input's step its output "
            f"ran away ever faster, its rate growing more than {UNSTABLE:g}-fold within a "
            "quarter of the hold): SIMC's rules and the paper's controllers need a plant that is "
            "stable or integrating; stabilise it first (an FMU parameter, an inner loop)"
        )
    gain = np.array([[models[j][i].gain * s_y[j] * s_u[i] for i in range(m)] for j in range(p)])
    notes: list[str] = []
    rules: dict[str, str] = {}
    lags = [lag_of(models[j][i], gain[j, i]) for j in range(p) for i in range(m)]
    factor = step_factor([lag for lag, mo in zip(lags, flat) if mo.responds], h)
    rules["step_factor"] = (
        f"the slowest lag about {SAMPLES_PER_LAG:g} samples, a power of two times the FMU's step"
    )
    h_run = factor * h
    if m == 1 and p == 1:
        model, k = flat[0], float(gain[0, 0])
        if not model.responds:
            raise FmuConfigError("commissioning: the output did not respond to the input's steps")
        sign = -1.0 if k < 0 else 1.0
        rules["output_sign"] = "the static gain's sign (a negative gain flips the output's map)"
        peak = abs(model.peak_gain * s_y[0] * s_u[0])
        k_p, k_d, rules["gains"] = simc_gains(model, max(abs(k), peak), h_run)
        gain = gain * sign
        mean, std = prior_for(None, (1.0, 0.0), None)
        if model.inverse_response:
            notes.append("an inverse response (a non-minimum-phase zero): the gains are detuned")
        return (
            Settings(k_p, k_d, factor, (sign,), mean, std, rules=rules, notes=tuple(notes)),
            gain,
        )
    return _mimo_settings(models, gain, factor, h_run, rules, notes)


def prior_for(
    input_for: "Callable[[float], float] | None",
    input_map: tuple[float, float],
    visited: tuple[float, float] | None,
) -> tuple[float, float]:
    """TESN's prior ``N(mean, std)`` in normalised input, for one input and one output: centred
    between the inputs the ends of the run's region need (``visited``, plant units: the
    reference's region and the output the plant rests at; ``input_for(y)`` the input that holds
    the output at ``y`` by the measured gain, plant units), its std half their distance (at
    least 5 % of the range); the middle of the normalised range when there is no region or no
    such input (an integrating plant rests at any output)."""
    lo, hi = NORMALISED_INPUT
    if input_for is None or visited is None:
        return 0.5 * (lo + hi), 0.25 * (hi - lo)
    scale, offset = input_map
    ends = [(input_for(y) - offset) / scale for y in visited]
    mean = float(np.clip(0.5 * (ends[0] + ends[1]), lo, hi))
    std = float(max(0.5 * abs(ends[1] - ends[0]), 0.05 * (hi - lo)))
    return mean, std


def _mimo_settings(
    models: Sequence[Sequence[PairModel]],
    gain: np.ndarray,
    factor: int,
    h_run: float,
    rules: dict[str, str],
    notes: list[str],
) -> tuple[Settings, np.ndarray]:
    """Several inputs and outputs: the P-D law acts through the inverse of the steady-state gain
    matrix (a static decoupler: each output then sees a unit gain), its scalar gains by SIMC on
    the slowest pair; TESN's prior the middle of the range."""
    p, m = gain.shape
    if p != m:
        raise FmuConfigError(
            f"commissioning: {m} inputs and {p} outputs; a static decoupler needs as many of each "
            "(give a gain matrix, --gain-p)"
        )
    if abs(np.linalg.det(gain)) < 1e-12 * max(1.0, float(np.abs(gain).max()) ** m):
        raise FmuConfigError(
            "commissioning: the steady-state gain matrix is singular: the inputs cannot move "
            "the outputs apart"
        )
    decoupler = np.linalg.inv(gain)
    rga = gain * decoupler.T  # (p, m): output j's relative gain to input i
    notes.append(
        "relative gain array " + "; ".join(", ".join(f"{v:.3g}" for v in row) for row in rga)
    )
    pairing = rga_pairing(rga)
    if pairing is None:
        matrix = decoupler
        loops = [models[j][i] for j in range(p) for i in range(m) if models[j][i].responds]
        rules["gain_matrix"] = (
            "the inverse of the steady-state gain matrix (a static decoupler: no pairing's "
            f"relative gains all lie in [{PAIRING_RGA[0]:g}, {PAIRING_RGA[1]:g}])"
        )
    else:  # each input on its paired output, by the inverse of that pair's gain
        matrix = np.zeros((m, p))
        for i, j in enumerate(pairing):
            matrix[i, j] = 1.0 / gain[j, i]
        loops = [models[j][i] for i, j in enumerate(pairing)]
        rules["gain_matrix"] = (
            f"the pairing by relative gain (Bristol: each in [{PAIRING_RGA[0]:g}, "
            f"{PAIRING_RGA[1]:g}], the nearest 1), each loop by the inverse of its pair's gain"
        )
        notes.append(
            "paired " + ", ".join(f"input {i} with output {j}" for i, j in enumerate(pairing))
        )
    slowest = max(loops, key=lambda mo: mo.lag)
    k_p, k_d, rule = simc_gains(replace(slowest, integrating=False), 1.0, h_run)
    rules["gains"] = rule + " on the unit-gain loops, the slowest pair's dynamics"
    rows = tuple(tuple(float(v) for v in row) for row in matrix)
    lo, hi = NORMALISED_INPUT
    return (
        Settings(
            k_p, k_d, factor, (1.0,) * p, 0.5 * (lo + hi), 0.25 * (hi - lo),
            gain_p=rows, gain_d=rows, rules=rules, notes=tuple(notes),
        ),
        gain,
    )  # fmt: skip


def rga_pairing(rga: np.ndarray) -> tuple[int, ...] | None:
    """The pairing of inputs with outputs (``pairing[i]``: input ``i``'s output) whose relative
    gains all lie in :data:`PAIRING_RGA`, the one nearest 1 (the sum of ``|log λ|``); ``None``
    if none does."""
    import itertools

    p, m = rga.shape
    best, score = None, math.inf
    for perm in itertools.permutations(range(p), m):
        values = [rga[j, i] for i, j in enumerate(perm)]
        if all(PAIRING_RGA[0] <= v <= PAIRING_RGA[1] for v in values):
            total = sum(abs(math.log(v)) for v in values)
            if total < score:
                best, score = tuple(perm), total
    return best


# -- 4. the whole of it ----------------------------------------------------------------------------


def actuator_spans(cfg: "FmuPlantConfig") -> list[tuple[float, float] | None]:
    """Each input's physical range ``(min, max)`` in its units, given or (resolved) declared;
    ``None`` for one with an open side: what commissioning needs to step it."""
    spans: list[tuple[float, float] | None] = []
    for i in range(len(cfg.inputs)):
        low, high = cfg.element("input_min", i), cfg.element("input_max", i)
        finite = low is not None and high is not None and math.isfinite(low) and math.isfinite(high)
        spans.append((float(low), float(high)) if finite else None)
    return spans


def commission(
    plant: "FmuPlant",
    run_steps: int,
    region: Sequence[tuple[float, float]] | None = None,
    *,
    normalised: bool = False,
) -> Commissioning:
    """Commission ``plant`` (an :class:`~esn_fmu.fmu.FmuPlant`, its signals resolved): run the
    experiment on one instance of it, fit the models and choose the settings for a run of
    ``run_steps`` steps whose reference visits ``region`` (plant units, one pair per output).
    ``normalised``: the reference is defined on the normalised range, so one output's map is
    made anew from what the plant reaches in steady state across the actuator's range (the
    region the first scaling saw may hold the plant's own decay or ringing)."""
    from .fmu.resolution import element_maps

    cfg = plant.config
    resolution = plant.resolution
    spans = actuator_spans(cfg)
    for i, name in enumerate(cfg.inputs):
        if spans[i] is None:
            low, high = cfg.element("input_min", i), cfg.element("input_max", i)
            raise FmuConfigError(
                f"FMU {plant.archive.name}: commissioning steps the input {name!r} across a "
                f"share of its range, but its range is open (min={low}, max={high}): give "
                "--input-min and --input-max (the actuator's physical limits)"
            )
    ranges = [span for span in spans if span is not None]
    rests = [float(v) for v in resolution.rest_inputs(cfg)]
    hold = hold_steps(run_steps)
    data = run_experiment(resolution.experiment, rests, ranges, hold, cfg.step_size)
    models = fit_models(data)
    tail = max(hold // 10, 1)
    # where the models hold: the inputs at rest and the outputs the baseline settles to
    centre = (list(rests), [float(v) for v in np.mean(data.y[0, -tail:], axis=0)])
    siso = len(rests) == 1 and len(cfg.outputs) == 1
    u_op = None
    if siso and region is not None:
        u_op = operating_input(models[0][0], rests[0], centre[1][0], region[0], ranges[0])
    if u_op is not None:  # the reference asks for an input far from rest: look there too
        u, y = operating_run(resolution.experiment, u_op, ranges[0], hold)
        data = replace(data, operating=(u, y))
        near = operating_model(u, y, hold, cfg.step_size)
        peak = max(models[0][0].peak_gain, near.peak_gain, key=abs)
        models = ((replace(near, peak_gain=peak),),)
        centre = ([u_op], [float(np.mean(y[2 * hold - tail : 2 * hold]))])
    maps = element_maps(cfg)
    in_map, out_map = maps["input"], maps["output"]
    model = models[0][0]
    output_map = None
    if normalised and siso:  # the output's map anew, from where the plant settles at each end
        reach = settled_reach(resolution.experiment, ranges[0], hold)
        data = replace(data, ends=reach)
        if reach[1] > reach[0]:
            n0, n1 = NORMALISED_OUTPUT
            scale = (n1 - n0) / (reach[1] - reach[0])
            output_map = (scale, n0 - scale * reach[0])
            out_map = (np.array([output_map[0]]), np.array([output_map[1]]))
    settings, gain = choose_settings(models, (in_map, out_map), cfg.step_size)
    if siso and not model.integrating and region is not None:
        u_c, y_c = centre[0][0], centre[1][0]
        y0 = float(data.rest[0])

        def holds(y: float) -> float:  # the input that holds the output at y, by the gain
            return min(max(u_c + (y - y_c) / model.gain, ranges[0][0]), ranges[0][1])

        visited = (min(region[0][0], y0), max(region[0][1], y0))
        mean, std = prior_for(holds, (float(in_map[0][0]), float(in_map[1][0])), visited)
        rules = {**settings.rules, "prior": "the inputs the run's region asks for, by the gain"}
        settings = replace(settings, prior_mean=mean, prior_std=std, rules=rules)
    if output_map is not None:
        rules = {
            **settings.rules,
            "output_map": "where the output settles with the actuator at each end of its range, "
            "onto the normalised range (a reference defined on it)",
        }
        settings = replace(settings, output_map=(output_map,), rules=rules)
    elif region is not None:
        settings = _with_reach_notes(settings, models, centre, ranges, region, cfg.outputs)
    return Commissioning(tuple(cfg.inputs), tuple(cfg.outputs), data, models, gain, settings)


def _with_reach_notes(
    settings: Settings,
    models: Sequence[Sequence[PairModel]],
    centre: tuple[Sequence[float], Sequence[float]],
    ranges: Sequence[tuple[float, float]],
    region: Sequence[tuple[float, float]] | None,
    outputs: Sequence[str],
) -> Settings:
    """A note for each output whose reference leaves what the inputs' ranges can reach by the
    gains measured around ``centre`` (the inputs there, the outputs there; a first-order pair:
    an integrating one reaches anything)."""
    if region is None:
        return settings
    notes = list(settings.notes)
    u_c, y_c = centre
    for j, (low, high) in enumerate(region):
        row = models[j]
        if any(mo.integrating for mo in row):
            continue
        lo = hi = float(y_c[j])
        for mo, u0, (a, b) in zip(row, u_c, ranges):
            ends = (mo.gain * (a - u0), mo.gain * (b - u0))
            lo, hi = lo + min(ends), hi + max(ends)
        if low < lo or high > hi:
            notes.append(
                f"the reference asks {outputs[j]} for [{low:g}, {high:g}], but the inputs' "
                f"ranges reach about [{lo:g}, {hi:g}] by the gains measured: it may not be reached"
            )
    return replace(settings, notes=tuple(notes))


def apply(
    config: "RunConfig", commissioning: Commissioning, *, step_size_given: bool = False
) -> "RunConfig":
    """``config`` (its FMU's signals resolved) with what commissioning chose for every setting
    left at its default (a value the user gave is kept): the P-D gains (and gain matrices),
    TESN's prior, the sample period (unless ``step_size_given``: the user's step size) and each
    output's map sign."""
    from .config import ControllerConfig, PriorConfig

    s = commissioning.settings
    defaults, prior_defaults = ControllerConfig(), PriorConfig()
    ctrl = config.controller
    changes: dict[str, Any] = {}
    if ctrl.k_p == defaults.k_p:
        changes["k_p"] = s.k_p
    if ctrl.k_d == defaults.k_d:
        changes["k_d"] = s.k_d
    if s.gain_p is not None and ctrl.gain_p is None and ctrl.pairing is None:
        changes["gain_p"], changes["gain_d"] = s.gain_p, s.gain_d
    prior = ctrl.prior
    if prior.mean == prior_defaults.mean and prior.std == prior_defaults.std:
        changes["prior"] = replace(prior, mean=s.prior_mean, std=s.prior_std)
    fmu = config.fmu
    fmu_changes: dict[str, Any] = {}
    if s.step_factor != 1.0 and not step_size_given:
        fmu_changes["step_size"] = s.step_factor * fmu.step_size
    scales, offsets = fmu.output_scale, fmu.output_offset
    if s.output_map is not None:
        scales = tuple(float(sc) for sc, _ in s.output_map)
        offsets = tuple(float(off) for _, off in s.output_map)
    if any(sign < 0 for sign in s.output_sign):  # y' = n0 + n1 - y: the range the same, reversed
        n0, n1 = NORMALISED_OUTPUT
        scales = tuple(sc * sign for sc, sign in zip(scales, s.output_sign))
        offsets = tuple(
            (n0 + n1 - off) if sign < 0 else off for off, sign in zip(offsets, s.output_sign)
        )
    if (scales, offsets) != (fmu.output_scale, fmu.output_offset):
        fmu_changes["output_scale"], fmu_changes["output_offset"] = scales, offsets
    return replace(
        config,
        controller=replace(ctrl, **changes),
        plant=replace(fmu, **fmu_changes) if fmu_changes else fmu,
    )


class Commissioned(NamedTuple):
    """A run's config after commissioning (:func:`commissioned`), what it found (``None`` if it
    did not run) and why it did not (``None`` if it did)."""

    config: "RunConfig"
    found: Commissioning | None
    skipped: str | None = None

    def log(self) -> None:
        """Log what commissioning chose, or (a warning) why it did not run."""
        if self.found is not None:
            self.found.log()
        elif self.skipped is not None:
            logger.warning("%s", self.skipped)


def commissioned(
    config: "RunConfig", plant: "FmuPlant", region: Sequence[tuple[float, float]] | None
) -> Commissioned:
    """Commission the run's FMU plant ``plant`` (opened for ``config``, its signals resolved)
    and the run's config with what it chose (:func:`apply`).  ``region``: what the reference
    visits in the plant's units (``None`` for a reference on the normalised range: then its
    range as the resolved maps put it in the plant's units).  With ``commissioning="auto"`` a
    plant commissioning cannot be run on (an input without a range, no response) keeps the
    paper's settings, and :attr:`Commissioned.skipped` says why."""
    resolved = replace(config, plant=plant.config)
    if config.fmu.commissioning == "off":
        return Commissioned(resolved, None)
    normalised = region is None
    if normalised:  # its range in the plant's units, as the resolved maps put it
        values = checked_values(config.reference, config.steps + config.controller.tap_size)
        in_plant = plant.scaling().reference_to_plant(values)
        region = tuple((float(row.min()), float(row.max())) for row in in_plant)
    try:
        found = commission(plant, config.steps, region, normalised=normalised)
    except FmuConfigError as exc:
        if config.fmu.commissioning == "on":
            raise
        return Commissioned(
            resolved, None, f"{exc} (--commissioning auto: the paper's settings are used)"
        )
    step_size_given = config.fmu.step_size is not None
    return Commissioned(apply(resolved, found, step_size_given=step_size_given), found)


def commission_run(config: "RunConfig", *, log: bool = True) -> Commissioned:
    """``config`` as commissioning its FMU plant leaves it (:mod:`esn_fmu.commissioning`), on one
    instance opened for it and closed after, and what it found; the line saying what it chose
    logged (``log``)."""
    region = reference_region(config)
    probe = open_plant(config.fmu, region=region)
    try:
        done = commissioned(config, probe, region)
    finally:
        probe.close()
    if log:
        done.log()
    return done


def commissioned_once(config: "RunConfig") -> tuple["RunConfig", bool]:
    """``config`` with its FMU plant commissioned once for many runs (a study's trials: each runs
    it with commissioning off, and the study's first trial is the commissioned configuration);
    whether commissioning chose the settings."""
    fmu = config.fmu
    if fmu is None or fmu.commissioning == "off":
        return config, False
    done = commission_run(config)
    plant = replace(done.config.fmu, commissioning="off")
    return replace(done.config, plant=plant), done.found is not None

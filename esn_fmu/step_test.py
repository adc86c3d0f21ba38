"""The step test commissioning runs on a plant (:mod:`esn_fmu.commissioning`): its inputs, its
runs on one instance of the plant (an :class:`~esn_fmu.fmu.resolution.Experiment`, in the plant's
units) and each input-output pair's model fitted from them (:mod:`esn_fmu.identification`).

A *baseline* holds every input at the value it rests at (its start value); then, for each input
in turn, that input steps to ``u_0 + a`` for a hold and to ``u_0 - a`` for another (``a`` =
:data:`STEP_SHARE` of its actuator range, both levels inside the range; an input resting at an
end of its range steps twice the same way), the other inputs resting.  Each output's change is
the stepped run less the baseline, so the plant's own drift (an initial transient, a start away
from rest) is taken away exactly: the runs are deterministic.  ``1 + m`` runs of ``2 x hold``
steps: linear in the inputs.  Where the reference asks one input for a value far from rest, a run
there (:func:`operating_run`); for a reference on the normalised range, where the output settles
at each end of the actuator's range (:func:`settled_reach`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .identification import PairModel, fit_step

if TYPE_CHECKING:  # pragma: no cover
    from .fmu.resolution import Experiment

__all__ = [
    "ExperimentData",
    "STEP_SHARE",
    "HOLD_RANGE",
    "hold_steps",
    "experiment_inputs",
    "run_experiment",
    "operating_input",
    "operating_run",
    "operating_model",
    "settled_reach",
    "fit_models",
]

STEP_SHARE = 0.2
"""The experiment's step, as a share of the actuator's range (ours): large enough to stand
well above rounding and a nonlinearity's curvature, small enough to stay near where the plant
rests."""

HOLD_RANGE = (100, 2000)
"""The fewest and most steps of one hold (ours): a quarter of the run's steps, within these."""


@dataclass(frozen=True)
class ExperimentData:
    """The experiment in the plant's units: ``u`` ``(1 + m, steps, m)`` the inputs of the
    baseline and of each input's run, ``y`` ``(1 + m, steps, p)`` the outputs after each step,
    ``rest`` ``(p,)`` the outputs before the first step, ``levels`` each input's rest and two
    levels, ``hold`` the steps of one level, ``step_size`` the FMU's step."""

    u: np.ndarray
    y: np.ndarray
    rest: np.ndarray
    levels: tuple[tuple[float, float, float], ...]
    hold: int
    step_size: float
    operating: tuple[np.ndarray, np.ndarray] | None = None
    """One input and one output whose reference asks for an input far from rest: the run at
    that operating input, ``(u, y)`` each ``(4 hold,)``: two holds to settle there, then a step
    up and a step down (:func:`operating_run`)."""

    ends: tuple[float, float] | None = None
    """One input and one output, a reference on the normalised range: where the output settles
    with the input at each end of its range (:func:`settled_reach`, two holds)."""

    @property
    def plant_steps(self) -> int:
        """The plant steps the experiment took (its cost)."""
        return (
            int(self.u.shape[0] * self.u.shape[1])
            + (0 if self.operating is None else len(self.operating[0]))
            + (0 if self.ends is None else 2 * self.hold)
        )

    def change(self, i: int) -> np.ndarray:
        """Each output's change caused by input ``i``'s steps: its run less the baseline,
        ``(steps, p)``."""
        return self.y[1 + i] - self.y[0]


# -- 1. the experiment ---------------------------------------------------------------------------


def hold_steps(run_steps: int) -> int:
    """One hold of the experiment: a quarter of the run's steps, within :data:`HOLD_RANGE`."""
    low, high = HOLD_RANGE
    return int(min(max(run_steps // 4, low), high))


def experiment_inputs(
    rests: Sequence[float], ranges: Sequence[tuple[float, float]], hold: int
) -> tuple[np.ndarray, tuple[tuple[float, float, float], ...]]:
    """The experiment's inputs, ``(1 + m, 2 hold, m)``: the baseline (every input at rest), then
    each input stepped to its two levels in turn; and each input's ``(rest, first, second)``."""
    m = len(rests)
    u = np.tile(np.asarray(rests, dtype=np.float64), (1 + m, 2 * hold, 1))
    levels = []
    for i, (u0, (low, high)) in enumerate(zip(rests, ranges)):
        a = STEP_SHARE * (high - low)
        up, down = min(u0 + a, high), max(u0 - a, low)
        if up - u0 < a / 2:  # resting at the top: twice down
            up, down = max(u0 - a, low), max(u0 - 2 * a, low)
        elif u0 - down < a / 2:  # resting at the bottom: twice up
            up, down = min(u0 + a, high), min(u0 + 2 * a, high)
        u[1 + i, :hold, i], u[1 + i, hold:, i] = up, down
        levels.append((float(u0), float(up), float(down)))
    return u, tuple(levels)


def run_experiment(
    experiment: "Experiment",
    rests: Sequence[float],
    ranges: Sequence[tuple[float, float]],
    hold: int,
    step_size: float,
) -> ExperimentData:
    """Run the baseline and each input's steps on one instance (:class:`Experiment`, the
    plant's units)."""
    u, levels = experiment_inputs(rests, ranges, hold)
    y = np.stack(
        [
            experiment.excite(u[r], "commissioning's experiment (the baseline)" if r == 0 else
                              f"commissioning's experiment (input {r - 1}'s steps)")
            for r in range(len(u))
        ]
    )  # fmt: skip
    return ExperimentData(u, y, experiment.rest(), levels, hold, step_size)


def operating_input(
    model: PairModel,
    u0: float,
    y_rest: float,
    region: tuple[float, float],
    span: tuple[float, float],
) -> float | None:
    """For one input and one output: the input the middle of the reference's region asks for by
    the gain measured near rest, kept a step inside the actuator's range (``span``); ``None`` if
    it lies within the first experiment's levels (no second experiment needed) or the pair does
    not settle."""
    if not model.responds or model.integrating or model.gain == 0.0:
        return None
    low, high = span
    a = STEP_SHARE * (high - low)
    wanted = u0 + (0.5 * (region[0] + region[1]) - y_rest) / model.gain
    u_op = float(min(max(wanted, low + a), high - a))
    return u_op if abs(u_op - u0) > 1.5 * a else None


def operating_run(
    experiment: "Experiment", u_op: float, span: tuple[float, float], hold: int
) -> tuple[np.ndarray, np.ndarray]:
    """The second experiment at the operating input ``u_op`` (one input): two holds there to
    settle, then ``u_op + a`` and ``u_op - a`` for a hold each; its ``(u, y)``."""
    a = STEP_SHARE * (span[1] - span[0])
    u = np.full(4 * hold, u_op)
    u[2 * hold : 3 * hold], u[3 * hold :] = u_op + a, u_op - a
    y = experiment.excite(u[:, None], "commissioning's experiment (at the operating input)")
    return u, y[:, 0]


def operating_model(u: np.ndarray, y: np.ndarray, hold: int, h: float) -> PairModel:
    """The pair's model at the operating input from :func:`operating_run`: the gain of each step
    (the larger in magnitude its peak gain), the dynamics averaged over both."""
    tail = max(hold // 10, 1)
    base = float(np.mean(y[2 * hold - tail : 2 * hold]))
    up, down = float(u[2 * hold]), float(u[3 * hold])
    u_op = float(u[0])
    first = fit_step(y[2 * hold : 3 * hold] - base, up - u_op, h)
    settled = float(np.mean(y[3 * hold - tail : 3 * hold]))
    second = fit_step(y[3 * hold :] - settled, down - up, h)
    end = float(np.mean(y[-tail:]))
    gain = (settled - end) / (up - down)
    local = [(settled - base) / (up - u_op), (end - settled) / (down - up)]
    both = [m for m in (first, second) if m.responds and not m.integrating] or [first]
    return PairModel(
        gain=float(gain),
        peak_gain=float(max(local, key=abs)),
        time_constant=float(np.mean([m.time_constant for m in both])),
        dead_time=float(np.mean([m.dead_time for m in both])),
        inverse_response=first.inverse_response or second.inverse_response,
        overshoot=first.overshoot or second.overshoot,
    )


def settled_reach(
    experiment: "Experiment", span: tuple[float, float], hold: int
) -> tuple[float, float]:
    """Where one output settles with its one input at each end of its range (a hold at the top,
    then one at the bottom; each hold's last tenth): the region a reference on the normalised
    range is mapped onto, its transients (a decay from an off-rest start, ringing) left out."""
    u = np.repeat(np.array([span[1], span[0]], dtype=np.float64), hold)
    y = experiment.excite(u[:, None], "commissioning's experiment (the actuator's ends)")[:, 0]
    tail = max(hold // 10, 1)
    ends = (float(np.mean(y[hold - tail : hold])), float(np.mean(y[-tail:])))
    return min(ends), max(ends)


# -- 2. the model ----------------------------------------------------------------------------------


def fit_models(data: ExperimentData) -> tuple[tuple[PairModel, ...], ...]:
    """Each pair's model (``[j][i]``: output ``j``, input ``i``): the gain from both levels
    (the change at the end of each hold over the input's change from rest), the dynamics from
    the first step (and the second, where the first settled, averaged)."""
    hold, h = data.hold, data.step_size
    p, m = data.y.shape[2], data.u.shape[2]
    tail = max(hold // 10, 1)
    models = []
    for j in range(p):
        row = []
        for i in range(m):
            u0, first, second = data.levels[i]
            dy = data.change(i)[:, j]
            one = fit_step(dy[:hold], first - u0, h)
            if not one.responds or one.integrating:
                row.append(one)
                continue
            settled = float(np.mean(dy[hold - tail : hold]))
            two = fit_step(dy[hold:] - settled, second - first, h)
            end = float(np.mean(dy[-tail:]))
            gain = (settled - end) / (first - second) if first != second else one.gain
            # the gain between rest and the first level, and between the two levels
            local = [one.gain, (end - settled) / (second - first) if second != first else gain]
            if two.responds and not two.integrating:
                tau = 0.5 * (one.time_constant + two.time_constant)
                theta = 0.5 * (one.dead_time + two.dead_time)
            else:
                tau, theta = one.time_constant, one.dead_time
            row.append(
                replace(
                    one,
                    gain=float(gain),
                    peak_gain=float(max(local, key=abs)),
                    time_constant=float(tau),
                    dead_time=float(theta),
                    inverse_response=one.inverse_response or two.inverse_response,
                    overshoot=one.overshoot or two.overshoot,
                )
            )
        models.append(tuple(row))
    return tuple(models)

"""A plant's step response fitted to the models process control tunes from (no FMU here).

Commissioning (:mod:`esn_fmu.commissioning`) steps each input of a plant open loop and hands
the change it caused in each output, the plant's own drift taken away, to :func:`fit_step`:

* a **first-order plus dead time** model ``k e^{-θs} / (τs + 1)`` (the static gain with its
  sign, the time constant, the dead time), its two characteristic times read where the
  response reaches 28.3 % and 63.2 % of its final change (Smith's two-point method:
  ``τ = 1.5 (t63 - t28)``, ``θ = t63 - τ``);
* an **integrating** model ``k' e^{-θs} / s`` where the response does not settle within the
  hold (its last quarter still moves by more than :data:`STILL_MOVING` of the whole change):
  ``k'`` from the slope of the hold's second half, ``θ`` where that line crosses zero (the lag
  and the delay together, as SIMC lumps them); and where it stops at a limit, a ramp that ends
  abruptly (from 63 % to 95 % of its change in less than :data:`ABRUPT` of the time a first-order
  response takes, the level of a tank reaching its brim): ``k'`` from its steepest slope;
* an **inverse response** (the output first moves against its final direction by more than
  :data:`AGAINST` of the change, a non-minimum-phase zero): flagged, its time until the
  response turns taken into the effective delay (SIMC's half rule for a zero);
* an **overshoot** (the response passes its final value by more than :data:`OVERSHOOT`,
  momentum or a lightly damped mode): flagged, so the rules detune, and its time constant the
  time it rings (:data:`SETTLED`), not the time it takes to rise.

Times are in seconds, samples ``y[k]`` being the output after ``k + 1`` steps of ``h``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

__all__ = [
    "PairModel",
    "fit_step",
    "STILL_MOVING",
    "AGAINST",
    "OVERSHOOT",
    "ABRUPT",
    "UNMOVED",
]

STILL_MOVING = 0.15
"""Integrating: the hold's last quarter moves the output by more than this share of its whole
change (a first-order response with the hold four time constants long moves by 1.8 %)."""

AGAINST = 0.05
"""An inverse response: the output first moves against its final direction by more than this
share of the final change."""

SETTLED = 0.05
"""An overshooting response has settled once it stays within this share of its final change;
its time constant is then a quarter of its settling time past the delay, as a first-order
response settles within 2 % in four time constants (the rise alone would make a ringing plant
look fast)."""

ABRUPT = 0.5
"""A response that goes from 63 % to 95 % of its change in less than this share of the time a
first-order response of the same two-point fit takes (``2 τ``) is a ramp that hit a limit (two
equal lags take 0.78 of it, a first-order response 1)."""

OVERSHOOT = 0.10
"""An overshoot: the response passes its final value by more than this share of it."""

UNMOVED = 1e-9
"""An output whose change stays below this share of its level (and below 1e-12 absolute) did
not respond to the input."""


@dataclass(frozen=True)
class PairModel:
    """What one input does to one output, in the plant's units and seconds.

    ``gain``: the static gain ``dy/du`` (an integrating pair: the rate's gain ``d(dy/dt)/du``,
    per second); ``peak_gain``: the largest in magnitude of the gains measured between levels
    (the one a controller must stay stable for; ``gain`` if only one was measured);
    ``time_constant`` ``τ`` (0 for an integrating pair); ``dead_time`` ``θ``, the effective delay
    (an inverse response's time to turn included); ``integrating``,
    ``inverse_response``, ``overshoot`` as :func:`fit_step` found them; ``responds`` False if the
    output did not move (then the rest means nothing)."""

    gain: float
    time_constant: float
    dead_time: float
    integrating: bool = False
    inverse_response: bool = False
    overshoot: bool = False
    responds: bool = True
    peak_gain: float | None = None

    def __post_init__(self) -> None:
        if self.peak_gain is None:
            object.__setattr__(self, "peak_gain", self.gain)

    def response(self, t: np.ndarray, du: float) -> np.ndarray:
        """The model's change of the output at times ``t`` after a step of ``du`` at ``t = 0``."""
        t = np.asarray(t, dtype=np.float64)
        after = np.maximum(t - self.dead_time, 0.0)
        if not self.responds:
            return np.zeros_like(t)
        if self.integrating:
            return self.gain * du * after
        if self.time_constant <= 0.0:
            return np.where(t >= self.dead_time, self.gain * du, 0.0)
        return self.gain * du * (1.0 - np.exp(-after / self.time_constant))

    @property
    def lag(self) -> float:
        """``τ + θ``: the time the output takes to show most of a change (an integrating pair's
        ``θ``)."""
        return self.time_constant + self.dead_time

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _crossing(t: np.ndarray, x: np.ndarray, level: float) -> float:
    """The first time ``x`` (rising from 0) reaches ``level``, linearly interpolated (``t[-1]``
    if it never does)."""
    above = np.flatnonzero(x >= level)
    if above.size == 0:
        return float(t[-1])
    i = int(above[0])
    if i == 0:
        x0, t0 = 0.0, float(t[0]) - (float(t[1] - t[0]) if len(t) > 1 else float(t[0]))
    else:
        x0, t0 = float(x[i - 1]), float(t[i - 1])
    x1, t1 = float(x[i]), float(t[i])
    return t0 + (level - x0) / (x1 - x0) * (t1 - t0) if x1 != x0 else t1


def fit_step(dy: np.ndarray, du: float, h: float) -> PairModel:
    """Fit :class:`PairModel` to ``dy``, the change of one output after each of ``len(dy)`` steps
    of ``h`` seconds since a step of ``du`` in one input (its own drift already taken away).

    Examples
    --------
    >>> t = 0.5 * np.arange(1, 201)  # a first-order response, k = 2, tau = 10 s, theta = 3 s
    >>> dy = 2.0 * 0.5 * (1 - np.exp(-np.maximum(t - 3.0, 0) / 10.0))
    >>> m = fit_step(dy, 0.5, 0.5)
    >>> round(m.gain, 3), round(m.time_constant, 1), round(m.dead_time, 1), m.integrating
    (2.0, 10.0, 3.0, False)
    """
    dy = np.asarray(dy, dtype=np.float64)
    if du == 0.0 or len(dy) < 8:
        raise ValueError("fit_step needs a non-zero step and at least 8 samples")
    n = len(dy)
    t = h * np.arange(1, n + 1, dtype=np.float64)
    tail = max(n // 10, 1)
    final = float(np.mean(dy[-tail:]))
    scale = float(np.max(np.abs(dy)))
    if not scale > 1e-12 + UNMOVED * scale:
        return PairModel(0.0, 0.0, 0.0, responds=False)
    # integrating: the last quarter still moves by a large share of the whole change
    quarter = float(np.mean(dy[-tail:]) - np.mean(dy[3 * n // 4 - tail : 3 * n // 4]))
    if abs(final) < 1e-12 or abs(quarter) > STILL_MOVING * abs(final):
        half = slice(n // 2, n)
        slope, intercept = np.polyfit(t[half], dy[half], 1)
        if slope == 0.0:
            return PairModel(0.0, 0.0, 0.0, responds=False)
        theta = max(-intercept / slope, 0.0)
        against = -np.sign(slope) * dy
        return PairModel(
            gain=float(slope / du),
            time_constant=0.0,
            dead_time=float(theta),
            integrating=True,
            inverse_response=bool(np.max(against) > AGAINST * abs(slope) * t[-1]),
        )
    sign = math.copysign(1.0, final)
    x = sign * dy / abs(final)  # rising from 0 to 1
    inverse = bool(np.min(x) < -AGAINST)
    turn = 0.0
    if inverse:  # the time until the response turns towards its final value for good
        below = np.flatnonzero(x < 0.0)
        turn = float(t[below[-1]]) if below.size else 0.0
    t28, t63 = _crossing(t, x, 0.283), _crossing(t, x, 0.632)
    tau = max(1.5 * (t63 - t28), 0.0)
    theta = max(t63 - tau, 0.0, turn if inverse else 0.0)
    overshoot = bool(np.max(x) > 1.0 + OVERSHOOT)
    if not overshoot and tau > 2 * h and _crossing(t, x, 0.95) - t63 < ABRUPT * 2 * tau:
        return _stopped_ramp(t, dy, du)  # a limit stops a ramp without overshooting it
    if overshoot:  # a lightly damped mode: its lag is how long it rings, not how fast it rises
        ringing = np.flatnonzero(np.abs(x - 1.0) > SETTLED)
        t_settle = float(t[ringing[-1]]) if ringing.size else float(t[0])
        tau = max(tau, (t_settle - theta) / 4.0)
    return PairModel(
        gain=float(final / du),
        time_constant=float(tau),
        dead_time=float(theta),
        inverse_response=inverse,
        overshoot=overshoot,
    )


def _stopped_ramp(t: np.ndarray, dy: np.ndarray, du: float) -> PairModel:
    """An integrating pair whose output stopped at a limit: the rate gain from the steepest
    slope (over a tenth of the rise), the delay where that tangent crosses zero."""
    window = max(len(t) // 40, 2)
    slopes = (dy[window:] - dy[:-window]) / (t[window:] - t[:-window])
    at = int(np.argmax(np.abs(slopes)))
    slope = float(slopes[at])
    t_mid, y_mid = 0.5 * (t[at] + t[at + window]), 0.5 * (dy[at] + dy[at + window])
    theta = max(t_mid - y_mid / slope, 0.0)
    return PairModel(gain=slope / du, time_constant=0.0, dead_time=float(theta), integrating=True)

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
  response takes, the level of a tank reaching its brim): ``k'`` from its steepest slope; and
  where the rate itself keeps growing (the last quarter's slope more than :data:`UNSTABLE` times
  the third's), an **unstable** pair, which no rule here can tune;
* an **inverse response** (the output first moves against its final direction by more than
  :data:`AGAINST` of the change, a non-minimum-phase zero): flagged, its time until the
  response turns taken into the effective delay (SIMC's half rule for a zero);
* an **overshoot** (the response passes its final value by more than :data:`OVERSHOOT`,
  momentum or a lightly damped mode): flagged, so the rules detune, and its time constant the
  time it rings (:data:`SETTLED`), not the time it takes to rise;
* a **resonance** (what the fitted model leaves of the response rings: its autocorrelation
  turns below :data:`RINGS_AGAINST` at half a period and back above :data:`RINGS_AGAIN` at a
  whole one, at least four periods fitting in the hold, and it is more than :data:`RINGS` of
  the change): its period, so the rules keep the loop slower than the mode (a drive's shaft,
  a lightly damped mass, momentum under a ramp).  Sensor noise does not ring (its
  autocorrelation is near 0 at every lag), nor does a smooth misfit (it does not come back).

Times are in seconds, samples ``y[k]`` being the output after ``k + 1`` steps of ``h``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np

__all__ = [
    "PairModel",
    "fit_step",
    "ringing_period",
    "STILL_MOVING",
    "AGAINST",
    "OVERSHOOT",
    "ABRUPT",
    "UNMOVED",
    "UNSTABLE",
    "RINGS",
    "RINGS_AGAINST",
    "RINGS_AGAIN",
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

RINGS = 0.001
"""A resonance: what the fitted model leaves of the response has a standard deviation above this
share of the response's largest change.  Small on purpose: a drive's shaft ringing by half a
percent of the open-loop change is what a fast loop excites until it oscillates."""

SMOOTH = 3
"""The degree of the polynomial taken from the residual before its autocorrelation: a smooth
misfit of the model (a second lag, a slow drift) goes, four or more periods of a ringing stay."""

RINGS_AGAINST = -0.25
RINGS_AGAIN = 0.2
"""A resonance: the residual's autocorrelation falls below ``RINGS_AGAINST`` at its first
minimum (half a period) and is above ``RINGS_AGAIN`` at twice that lag (a whole period)."""

UNSTABLE = 2.0
"""Unstable: the slope of the hold's last quarter is more than this many times the third
quarter's, the same way (an integrator's is the same, a lag's smaller, a ramp stopped at a
limit's zero; an exponential's grows by ``e`` every time constant)."""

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
    ``inverse_response``, ``overshoot`` as :func:`fit_step` found them; ``ringing``: the period
    of a resonance in seconds (0: none found); ``unstable`` the output's rate grows by itself (an
    open-loop unstable pair); ``responds`` False if the output did not move (then the rest
    means nothing)."""

    gain: float
    time_constant: float
    dead_time: float
    integrating: bool = False
    inverse_response: bool = False
    overshoot: bool = False
    responds: bool = True
    peak_gain: float | None = None
    ringing: float = 0.0
    unstable: bool = False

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
    model = _fit(dy, du, h)
    if not model.responds:
        return model
    t = h * np.arange(1, len(dy) + 1, dtype=np.float64)
    period = ringing_period(dy - model.response(t, du), float(np.max(np.abs(dy))), h)
    return replace(model, ringing=period) if period else model


def ringing_period(residual: np.ndarray, change: float, h: float) -> float:
    """The period (seconds) at which ``residual`` rings, 0 if it does not (the module's rule:
    its smooth part of degree :data:`SMOOTH` taken away, :data:`RINGS`, :data:`RINGS_AGAINST`,
    :data:`RINGS_AGAIN`)."""
    r = np.asarray(residual, dtype=np.float64)
    x = np.linspace(-1.0, 1.0, len(r))
    r = r - np.polynomial.polynomial.polyval(x, np.polynomial.polynomial.polyfit(x, r, SMOOTH))
    energy = float(np.dot(r, r))
    if not np.std(r) > RINGS * change or energy == 0.0:
        return 0.0
    n = len(r)
    longest = n // 8  # four whole periods in the hold
    acf = np.array([np.dot(r[: n - k], r[k:]) for k in range(longest + 1)]) / energy
    falling = np.flatnonzero((acf[1:-1] <= acf[:-2]) & (acf[1:-1] < acf[2:])) + 1
    if falling.size == 0:
        return 0.0
    half = int(falling[0])
    if 2 * half > longest or not (acf[half] < RINGS_AGAINST and acf[2 * half] > RINGS_AGAIN):
        return 0.0
    return 2.0 * half * h


def _fit(dy: np.ndarray, du: float, h: float) -> PairModel:
    """The gain, lags and shape of :func:`fit_step`'s model, before its resonance."""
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
        q = n // 4
        third, last = (
            float(np.polyfit(t[s], dy[s], 1)[0]) for s in (slice(2 * q, 3 * q), slice(3 * q, n))
        )
        return PairModel(
            gain=float(slope / du),
            time_constant=0.0,
            dead_time=float(theta),
            integrating=True,
            inverse_response=bool(np.max(against) > AGAINST * abs(slope) * t[-1]),
            unstable=bool(third * last > 0 and abs(last) > UNSTABLE * abs(third)),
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

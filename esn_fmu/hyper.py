"""Hyperparameters that are either fixed or drawn per seed.

The paper's robustness tests draw the RLS and P-D hyperparameters per seed
(section 3.2):

* ``alpha = 10**U(-1, 1)``
* ``lambda = 1 - 10**U(-4, -2)``
* ``K_P = U(0, 0.01)`` and ``K_D = U(0, 1e-4)``

Each distribution maps one uniform number ``q`` in [0, 1) to a value, so every
hyperparameter consumes exactly one draw of its seed's hyperparameter stream
whether it is random or fixed: making one of them random never changes the
values drawn for another.

The text forms above are what the CLI and TOML files accept; :func:`parse_hyper`
reads them and ``str(dist)`` writes them back.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Callable, Union

import numpy as np

from .errors import ConfigError

__all__ = [
    "Uniform",
    "LogUniform",
    "OneMinusLogUniform",
    "Hyper",
    "parse_hyper",
    "draw_hyper",
    "hyper_bounds",
    "HYPER_NAMES",
    "HYPER_RANGES",
]


@dataclass(frozen=True, slots=True)
class _Interval:
    """A distribution drawn as ``value(low + (high - low) q)`` for a uniform ``q`` in [0, 1); its
    subclasses say what ``value`` is and how the distribution is written."""

    low: float
    high: float

    _FORM = "{}({},{})"
    _EXPONENTS = False  # 10**x of the bounds must be a finite, non-zero float64

    def __post_init__(self) -> None:
        _check_interval(self, self.low, self.high)
        if self._EXPONENTS:
            _check_exponents(self, self.low, self.high)

    @staticmethod
    def _value(x):
        return x

    def from_unit(self, q: np.ndarray) -> np.ndarray:
        return self._value(self.low + (self.high - self.low) * q)

    def bounds(self) -> tuple[float, float]:
        a, b = self._value(self.low), self._value(self.high)
        return (a, b) if a <= b else (b, a)

    def __str__(self) -> str:
        return self._FORM.format(repr(self.low), repr(self.high))


@dataclass(frozen=True, slots=True)
class Uniform(_Interval):
    """``U(low, high)``: uniform between ``low`` and ``high``."""

    _FORM = "U({},{})"


@dataclass(frozen=True, slots=True)
class LogUniform(_Interval):
    """``10**U(low, high)``: log-uniform, exponents between ``low`` and ``high``."""

    _FORM = "10**U({},{})"
    _EXPONENTS = True

    @staticmethod
    def _value(x):
        return 10.0**x


@dataclass(frozen=True, slots=True)
class OneMinusLogUniform(_Interval):
    """``1 - 10**U(low, high)``: a forgetting factor whose distance to 1 is log-uniform."""

    _FORM = "1-10**U({},{})"
    _EXPONENTS = True

    @staticmethod
    def _value(x):
        return 1.0 - 10.0**x


HYPER_RANGES: dict[str, tuple[str, "Callable[[float, float], bool]"]] = {
    "alpha": ("> 0", lambda lo, hi: lo > 0),
    "forgetting_factor": ("in (0, 1]", lambda lo, hi: lo > 0 and hi <= 1),
    "k_p": (">= 0", lambda lo, hi: lo >= 0),
    "k_d": (">= 0", lambda lo, hi: lo >= 0),
}
"""The hyperparameters that may be drawn per seed (the paper's random RLS and random P-D tests),
each with the range its values (every value a distribution can draw) must lie in."""

HYPER_NAMES = tuple(HYPER_RANGES)
"""Their names, in the order of each seed's hyperparameter draws (and of the seed table's
columns)."""

Distribution = Union[Uniform, LogUniform, OneMinusLogUniform]
Hyper = Union[float, Distribution]
"""A hyperparameter value: a float, or a distribution drawn once per seed."""

_NUMBER = r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*"
_FORMS = (
    (re.compile(rf"^\s*U\({_NUMBER},{_NUMBER}\)\s*$"), Uniform),
    (re.compile(rf"^\s*10\s*\*\*\s*U\({_NUMBER},{_NUMBER}\)\s*$"), LogUniform),
    (re.compile(rf"^\s*1\s*-\s*10\s*\*\*\s*U\({_NUMBER},{_NUMBER}\)\s*$"), OneMinusLogUniform),
)


def _check_interval(dist: object, low: float, high: float) -> None:
    if not (math.isfinite(low) and math.isfinite(high)) or not low < high:
        raise ConfigError(
            f"{type(dist).__name__}({low!r}, {high!r}): the bounds must be finite with low < high"
        )


MAX_EXPONENT = 300
"""``10**x`` is a finite, non-zero float64 for ``|x| <= 300`` (float64 ends near 1.8e308)."""


def _check_exponents(dist: object, low: float, high: float) -> None:
    if max(abs(low), abs(high)) > MAX_EXPONENT:
        raise ConfigError(
            f"{dist}: exponents must be within [-{MAX_EXPONENT}, {MAX_EXPONENT}] "
            f"(10**{high if abs(high) > MAX_EXPONENT else low} is not a finite non-zero float64)"
        )


def parse_hyper(text: str | float | int, *, name: str) -> Hyper:
    """Read a hyperparameter from a number or from ``U(a,b)``, ``10**U(a,b)``, ``1-10**U(a,b)``.

    Parameters
    ----------
    text
        A number, or the text form of a distribution.
    name
        The hyperparameter's name, used in the error message.

    Examples
    --------
    >>> parse_hyper("10**U(-1,1)", name="alpha")
    LogUniform(low=-1.0, high=1.0)
    >>> parse_hyper("1e-3", name="k_p")
    0.001
    """
    if isinstance(text, bool):
        raise ConfigError(
            f"{name}={text!r}: expected a number or a distribution such as 'U(0,0.01)'"
        )
    if isinstance(text, (int, float)):
        return float(text)
    for pattern, kind in _FORMS:
        match = pattern.match(text)
        if match:
            try:
                return kind(float(match.group(1)), float(match.group(2)))
            except ConfigError as exc:
                raise ConfigError(f"{name}={text!r}: {exc}") from None
    try:
        return float(text)
    except ValueError:
        raise ConfigError(
            f"{name}={text!r}: expected a number or one of 'U(a,b)', '10**U(a,b)', '1-10**U(a,b)'"
        ) from None


def hyper_bounds(value: Hyper) -> tuple[float, float]:
    """The smallest and largest value a hyperparameter can take."""
    if isinstance(value, (int, float)):
        return (float(value), float(value))
    return value.bounds()


def draw_hyper(value: Hyper, q: np.ndarray) -> np.ndarray:
    """Map uniform numbers ``q`` (shape ``(n_seeds,)``) to the hyperparameter's per-seed values."""
    if isinstance(value, (int, float)):
        return np.full(q.shape, float(value))
    return value.from_unit(q)


def hyper_to_json(value: Hyper) -> float | str:
    """The JSON / TOML form of a hyperparameter (a number or its text form)."""
    return float(value) if isinstance(value, (int, float)) else str(value)

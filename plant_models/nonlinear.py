"""The paper's discrete-time nonlinear plants (sections 3.1 and 3.2).

Both plants belong to one family,

.. math::  c\\,y_{k+1}^3 = \\frac{y_k^a}{b + y_{k-1}^6} + (g \\tanh \\bar u_k)^q ,

* Nonlinear 1, eq. (Nonlinear 1): ``c=2, a=4, b=5, g=7, q=8``
* Nonlinear 2, eq. (Nonlinear 2): ``c=1, a=8, b=7, g=9, q=3``

so one transition function serves both, and the switching plant of the
disturbance test is Nonlinear 1 before step ``N`` and Nonlinear 2 from step
``N`` on (the paper uses ``N = 2000``).  The plant starts at rest:
``y_0 = y_{-1} = 0``.  Outputs are never negative (every term of the right-hand
side is, for ``ū >= 0``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

__all__ = [
    "PlantSpecError",
    "NonlinearCoefficients",
    "NONLINEAR_1",
    "NONLINEAR_2",
    "PlantSpec",
    "nonlinear_transition",
    "builtin_plant_spec",
    "builtin_plant_names",
]


@dataclass(frozen=True, slots=True, kw_only=True)
class NonlinearCoefficients:
    """Coefficients of ``c y_{k+1}^3 = y_k^a / (b + y_{k-1}^6) + (g tanh ū_k)^q``."""

    c: float
    a: float
    b: float
    g: float
    q: float

    def __post_init__(self) -> None:
        if not self.c > 0:
            _config_error(f"plant coefficient c={self.c!r}: must be > 0")
        if not self.b > 0:
            _config_error(f"plant coefficient b={self.b!r}: must be > 0 (it is a denominator)")
        for name in ("a", "g", "q"):
            if not np.isfinite(getattr(self, name)):
                _config_error(f"plant coefficient {name}={getattr(self, name)!r}: must be finite")

    def as_array(self) -> np.ndarray:
        """The coefficients as ``[c, a, b, g, q]`` for the compiled kernels."""
        return np.array([self.c, self.a, self.b, self.g, self.q], dtype=np.float64)


NONLINEAR_1 = NonlinearCoefficients(c=2.0, a=4.0, b=5.0, g=7.0, q=8.0)
"""Eq. (Nonlinear 1): ``2 y_{k+1}^3 = y_k^4/(5 + y_{k-1}^6) + (7 tanh ū_k)^8``."""

NONLINEAR_2 = NonlinearCoefficients(c=1.0, a=8.0, b=7.0, g=9.0, q=3.0)
"""Eq. (Nonlinear 2): ``y_{k+1}^3 = y_k^8/(7 + y_{k-1}^6) + (9 tanh ū_k)^3``."""


@njit(cache=True)
def nonlinear_transition(y: float, y_prev: float, u_bar: float, coeffs: np.ndarray) -> float:
    """One step of the nonlinear plant family: ``y_{k+1}`` from ``y_k``, ``y_{k-1}`` and ``ū_k``.

    Parameters
    ----------
    y, y_prev
        The outputs ``y_k`` and ``y_{k-1}``.
    u_bar
        The applied (saturated) input ``ū_k``.
    coeffs
        ``[c, a, b, g, q]`` as returned by :meth:`NonlinearCoefficients.as_array`.

    Examples
    --------
    >>> round(nonlinear_transition(0.0, 0.0, 0.155, NONLINEAR_1.as_array()), 3)
    0.966
    """
    c, a, b, g, q = coeffs[0], coeffs[1], coeffs[2], coeffs[3], coeffs[4]
    rhs = y**a / (b + y_prev**6) + (g * np.tanh(u_bar)) ** q
    return np.cbrt(rhs / c)


@dataclass(frozen=True, slots=True, kw_only=True)
class PlantSpec:
    """A built-in plant: one coefficient set, or two with a switch step.

    Parameters
    ----------
    name
        A label for logs and figures.
    before
        Coefficients in force from step 0.
    after, switch_step
        If given, the coefficients in force from step ``switch_step`` on (the
        transition that produces ``y_{N+1}`` is the first one with ``after``).
    """

    name: str
    before: NonlinearCoefficients
    after: NonlinearCoefficients | None = None
    switch_step: int | None = None

    def __post_init__(self) -> None:
        if (self.after is None) != (self.switch_step is None):
            _config_error(f"plant {self.name!r}: 'after' and 'switch_step' go together")
        if self.switch_step is not None and self.switch_step < 0:
            _config_error(f"plant {self.name!r}: switch_step={self.switch_step!r} must be >= 0")

    def coefficient_table(self) -> tuple[np.ndarray, np.ndarray, int]:
        """``(before, after, switch_step)`` arrays for the kernels (never switches if no
        ``after``)."""
        before = self.before.as_array()
        if self.after is None:
            return before, before, np.iinfo(np.int64).max
        return before, self.after.as_array(), int(self.switch_step)  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.name, "before": _coeff_dict(self.before)}
        if self.after is not None:
            out["after"] = _coeff_dict(self.after)
            out["switch_step"] = self.switch_step
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PlantSpec":
        after = data.get("after")
        return cls(
            name=data["name"],
            before=NonlinearCoefficients(**data["before"]),
            after=None if after is None else NonlinearCoefficients(**after),
            switch_step=data.get("switch_step"),
        )


def _coeff_dict(c: NonlinearCoefficients) -> dict[str, float]:
    return {"c": c.c, "a": c.a, "b": c.b, "g": c.g, "q": c.q}


def builtin_plant_names() -> tuple[str, ...]:
    """Names accepted by :func:`builtin_plant_spec` and the CLI's ``--plant``."""
    return ("nonlinear1", "nonlinear2", "switching")


def builtin_plant_spec(name: str, *, switch_step: int | None = None) -> PlantSpec:
    """The paper's plants by name: ``nonlinear1``, ``nonlinear2`` or ``switching``.

    ``switch_step`` (default 2,000) is the switching plant's step of change; it is an
    error for the other two, which never switch.
    """
    if switch_step is not None and name in ("nonlinear1", "nonlinear2"):
        _config_error(f"switch_step applies to the switching plant only, not {name!r}")
    if name == "nonlinear1":
        return PlantSpec(name=name, before=NONLINEAR_1)
    if name == "nonlinear2":
        return PlantSpec(name=name, before=NONLINEAR_2)
    if name == "switching":
        return PlantSpec(
            name=name,
            before=NONLINEAR_1,
            after=NONLINEAR_2,
            switch_step=2000 if switch_step is None else switch_step,
        )
    _config_error(f"unknown plant {name!r}: choose one of {', '.join(builtin_plant_names())}")
    raise AssertionError  # unreachable


class PlantSpecError(ValueError):
    """A plant specification that cannot be (esn-fmu's core turns it into its ``ConfigError``)."""


def _config_error(message: str) -> None:
    raise PlantSpecError(message)

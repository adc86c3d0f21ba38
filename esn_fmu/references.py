"""Reference signals ``y^d_k``.

The paper uses a step and an undefined "complex varying signal".  Our choices
(kept here, and listed in the README):

* :class:`Step`: ``y^d_k = level`` for ``k >= start`` and 0 before; the default
  is a unit step from ``k = 0`` (Nonlinear 1 then needs a steady ``ū ≈ 0.155``).
* :class:`MultiSine` with the defaults of :data:`TRACKING`: a smooth sum of three
  sines with incommensurate periods around a positive offset, chosen so that
  ESN+FB's applied input ``ū`` on Nonlinear 1 settles to a mean near 0.24, the
  mean of the paper's "close" prior for the tracking task, ``N(0.24, 0.08)``; its
  spread is smaller than that prior's (the README's *Choices* section says why).
* :class:`ArrayReference`: user samples from an array, a CSV or Parquet column.

References are in the plant's units, except :data:`TRACKING` (a :class:`MultiSine` with
``normalised=True``): it is defined on the controller's normalised range
(:mod:`esn_fmu.scaling`), so on a scaled FMU plant it spans the same part of the plant's
range as it spans of the paper's plant.  On an unscaled plant the two are the same.

The ESN-C looks ``δ`` samples ahead, so the stepper asks for ``steps + δ``
samples; an array reference holds its last sample beyond its end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Union

import numpy as np

from .errors import ConfigError
from .scaling import LARGEST_VALUE

__all__ = [
    "Step",
    "MultiSine",
    "ArrayReference",
    "Reference",
    "TRACKING",
    "reference_from_dict",
    "reference_names",
    "checked_values",
    "is_normalised",
]


@dataclass(frozen=True, slots=True, kw_only=True)
class Step:
    """A step of height ``level`` at step ``start``; for a plant with several outputs, one level
    per output (``Step(level=(14.0, 11.0))``)."""

    level: float | tuple[float, ...] = 1.0
    start: int = 0

    def __post_init__(self) -> None:
        levels = self.level if isinstance(self.level, (tuple, list)) else (self.level,)
        if not levels or any(
            isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x)
            for x in levels
        ):
            raise ConfigError(
                f"step level={self.level!r}: must be a finite number (or one per output)"
            )
        if isinstance(self.level, list):
            object.__setattr__(self, "level", tuple(self.level))
        if (
            isinstance(self.start, bool)
            or not isinstance(self.start, (int, np.integer))
            or self.start < 0
        ):
            raise ConfigError(f"step start={self.start!r}: must be an integer >= 0 (a step index)")

    @property
    def name(self) -> str:
        return "step"

    def values(self, n: int) -> np.ndarray:
        """The first ``n`` samples ``y^d_0 .. y^d_{n-1}``: ``(n,)``, or ``(p, n)`` for one level
        per output."""
        if isinstance(self.level, tuple):
            y = np.zeros((len(self.level), n))
            y[:, self.start :] = np.array(self.level, dtype=np.float64)[:, None]
            return y
        y = np.zeros(n)
        y[self.start :] = self.level
        return y

    def to_dict(self) -> dict[str, Any]:
        level = list(self.level) if isinstance(self.level, tuple) else self.level
        return {"kind": "step", "level": level, "start": self.start}


@dataclass(frozen=True, slots=True, kw_only=True)
class MultiSine:
    """``y^d_k = offset + sum_i amplitude_i sin(2 pi k / period_i + phase_i)``."""

    offset: float
    amplitudes: tuple[float, ...]
    periods: tuple[float, ...]
    phases: tuple[float, ...]
    normalised: bool = False
    """The samples are the controller's normalised values (:data:`TRACKING`), not plant units."""

    def __post_init__(self) -> None:
        n = len(self.amplitudes)
        if n == 0 or len(self.periods) != n or len(self.phases) != n:
            raise ConfigError(
                "multi-sine: amplitudes, periods and phases need the same non-zero length"
            )
        values = (self.offset, *self.amplitudes, *self.periods, *self.phases)
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"multi-sine: every parameter must be finite, got {values!r}")
        if any(p <= 0 for p in self.periods):
            raise ConfigError(f"multi-sine periods={self.periods!r}: must be > 0")

    @property
    def name(self) -> str:
        return "tracking"

    def values(self, n: int) -> np.ndarray:
        k = np.arange(n, dtype=np.float64)
        y = np.full(n, self.offset)
        for a, p, phi in zip(self.amplitudes, self.periods, self.phases):
            y += a * np.sin(2.0 * np.pi * k / p + phi)
        return y

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": "multisine",
            "offset": self.offset,
            "amplitudes": list(self.amplitudes),
            "periods": list(self.periods),
            "phases": list(self.phases),
            **({"normalised": True} if self.normalised else {}),
        }


TRACKING = MultiSine(
    offset=3.3,
    amplitudes=(1.6, 1.0, 0.5),
    periods=(500.0, 211.0, 83.0),
    phases=(0.0, 1.0, 2.0),
    normalised=True,
)
"""The "complex varying signal" of the tracking, disturbance and robustness tests (our choice),
on the normalised range (0.2 to 6.4 of :data:`esn_fmu.scaling.NORMALISED_OUTPUT`'s 0 to 7)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class ArrayReference:
    """User-supplied reference samples; the last one is held beyond the end."""

    samples: tuple[float, ...] = field(repr=False)
    source: str = "array"

    def __post_init__(self) -> None:
        if len(self.samples) == 0:
            raise ConfigError(f"reference from {self.source}: no samples")
        arr = np.asarray(self.samples, dtype=np.float64)
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ConfigError(
                f"reference from {self.source}: sample {int(bad[0])} is {float(arr[bad[0]])!r} (in "
                "a file: an empty "
                "line or a value that is not a number); every sample must be a finite number"
            )

    @classmethod
    def from_array(cls, values: Any, *, source: str = "array") -> "ArrayReference":
        arr = np.asarray(values, dtype=np.float64).ravel()
        return cls(samples=tuple(arr.tolist()), source=source)

    @classmethod
    def from_file(cls, path: str | Path, *, column: str | None = None) -> "ArrayReference":
        """Read a reference from a CSV or Parquet file (one column, or ``column``)."""
        import pandas as pd

        path = Path(path)
        if not path.is_file():
            raise ConfigError(f"reference file {str(path)!r} does not exist")
        try:
            # a blank CSV line is a sample that is missing, not a line to skip silently
            frame = (
                pd.read_parquet(path)
                if path.suffix.lower() in {".parquet", ".pq"}
                else pd.read_csv(path, skip_blank_lines=False)
            )
        except Exception as exc:  # pandas raises many kinds here
            raise ConfigError(f"reference file {str(path)!r} cannot be read: {exc}") from exc
        if column is None:
            if frame.shape[1] != 1:
                raise ConfigError(
                    f"reference file {str(path)!r} has columns {list(frame.columns)}; name one "
                    "with a column"
                )
            column = str(frame.columns[0])
        if column not in frame.columns:
            raise ConfigError(
                f"reference file {str(path)!r} has no column {column!r}; it has "
                f"{list(frame.columns)}"
            )
        kind = frame[column].dtype
        if (
            pd.api.types.is_datetime64_any_dtype(kind)
            or pd.api.types.is_timedelta64_dtype(kind)
            or pd.api.types.is_bool_dtype(kind)
            or isinstance(kind, pd.PeriodDtype)
        ):
            raise ConfigError(
                f"reference file {str(path)!r}: column {column!r} holds {kind} values, not "
                "numbers; a "
                "reference is one number per step (a time column is not needed: sample k is step k)"
            )
        values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=np.float64)
        return cls.from_array(values, source=f"{path}:{column}")

    def first(self, n: int) -> "ArrayReference":
        """This reference with only the samples a run of ``n`` samples uses (the same values for
        it): a run records its reference in ``run.json`` and every part, so the samples beyond
        are not carried along."""
        if len(self.samples) <= n:
            return self
        return replace(self, samples=self.samples[:n])

    @property
    def name(self) -> str:
        return "array"

    def values(self, n: int) -> np.ndarray:
        arr = np.asarray(self.samples, dtype=np.float64)
        if arr.size >= n:
            return arr[:n].copy()
        return np.concatenate([arr, np.full(n - arr.size, arr[-1])])

    def to_dict(self) -> dict[str, Any]:
        return {"kind": "array", "source": self.source, "samples": list(self.samples)}


Reference = Union[Step, MultiSine, ArrayReference]


def reference_names() -> tuple[str, ...]:
    """Names accepted by the CLI's ``--reference`` (besides a file path)."""
    return ("step", "tracking")


def reference_from_dict(data: dict[str, Any]) -> Reference:
    """Rebuild a reference from its :meth:`to_dict` form (also the TOML ``[reference]`` table)."""
    data = dict(data)
    kind = data.pop("kind", None)
    try:
        if kind == "step":
            return Step(**data)
        if kind == "tracking":
            return TRACKING
        if kind == "multisine":
            return MultiSine(
                offset=float(data["offset"]),
                amplitudes=tuple(map(float, data["amplitudes"])),
                periods=tuple(map(float, data["periods"])),
                phases=tuple(map(float, data["phases"])),
                normalised=bool(data.get("normalised", False)),
            )
        if kind == "array":
            return ArrayReference.from_array(
                data["samples"], source=str(data.get("source", "array"))
            )
        if kind == "file":
            return ArrayReference.from_file(data["path"], column=data.get("column"))
    except (KeyError, TypeError) as exc:
        raise ConfigError(f"reference {kind!r}: bad or missing field ({exc})") from exc
    raise ConfigError(
        f"unknown reference kind {kind!r}: choose one of step, tracking, multisine, array, file"
    )


def is_normalised(reference: "Reference") -> bool:
    """Whether ``reference``'s samples are normalised values (else plant units, as for every user
    object)."""
    return isinstance(reference, MultiSine) and reference.normalised


def used_part(reference: "Reference", n: int) -> "Reference":
    """``reference`` as a run of ``n`` samples uses it (a long :class:`ArrayReference` cut to
    ``n`` samples)."""
    return reference.first(n) if isinstance(reference, ArrayReference) else reference


def checked_values(reference: "Reference", n: int) -> np.ndarray:
    """The first ``n`` samples of ``reference``, refused with a :class:`ConfigError` if one is not
    finite.

    The one check for every reference, including user objects that follow the protocol.
    """
    values = np.asarray(reference.values(n), dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ConfigError(
            f"reference sample {int(bad[0])} is {float(values[bad[0]])!r}: every sample must be "
            "finite"
        )
    huge = np.flatnonzero(np.abs(values) > LARGEST_VALUE)
    if huge.size:
        raise ConfigError(
            f"reference sample {int(huge[0])} is {float(values[huge[0]])!r}: a reference stays "
            "within "
            f"+-{LARGEST_VALUE:g} (errors, their squares and sums must stay finite)"
        )
    return values

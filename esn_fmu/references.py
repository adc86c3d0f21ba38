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
* :class:`ArrayReference`: user samples from an array, a CSV or Parquet column (one column
  per output for a plant with several, named by the outputs by default).

For a plant with several outputs, :func:`tracking` gives each output the tracking signal
:data:`TRACKING_LAG` steps after the output before it (our choice: the same signal, so every
output spans the same part of its range, but not in step, so the outputs move apart as well as
together); :class:`RunConfig <esn_fmu.config.RunConfig>` does this for :data:`TRACKING`.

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
from typing import Any, Sequence, Union

import numpy as np

from .errors import ConfigError
from .scaling import LARGEST_VALUE

__all__ = [
    "Step",
    "MultiSine",
    "ArrayReference",
    "Reference",
    "TRACKING",
    "TRACKING_LAG",
    "tracking",
    "reference_from_dict",
    "reference_names",
    "checked_values",
    "is_normalised",
    "reference_region",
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
    lags: tuple[int, ...] = ()
    """For several outputs: output ``j`` follows the signal ``lags[j]`` steps late,
    ``y^d_{j,k} = s(k - lags[j])`` (:func:`tracking`); empty: one output."""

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
        object.__setattr__(self, "lags", tuple(self.lags))
        if any(isinstance(d, bool) or not isinstance(d, (int, np.integer)) for d in self.lags):
            raise ConfigError(f"multi-sine lags={self.lags!r}: must be whole numbers of steps")

    @property
    def name(self) -> str:
        return "tracking"

    def values(self, n: int) -> np.ndarray:
        """``(n,)``, or ``(p, n)`` with one row per lag."""
        k = np.arange(n, dtype=np.float64)
        if self.lags:
            k = k[None, :] - np.array(self.lags, dtype=np.float64)[:, None]
        y = np.full(k.shape, self.offset)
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
            **({"lags": list(self.lags)} if self.lags else {}),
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

TRACKING_LAG = 125
"""Steps between one output's tracking signal and the next one's (a quarter of the longest
period of :data:`TRACKING`, 500 steps; our choice)."""


def tracking(p: int = 1) -> MultiSine:
    """The tracking signal for ``p`` outputs: :data:`TRACKING` for one, else output ``j`` follows
    it ``j * TRACKING_LAG`` steps late.

    >>> tracking(2).values(3).shape
    (2, 3)
    """
    if isinstance(p, bool) or not isinstance(p, int) or p < 1:
        raise ConfigError(f"tracking(p={p!r}): p must be an integer >= 1 (the outputs)")
    return TRACKING if p == 1 else replace(TRACKING, lags=tuple(j * TRACKING_LAG for j in range(p)))


@dataclass(frozen=True, slots=True, kw_only=True)
class ArrayReference:
    """User-supplied reference samples, one sequence (one output) or one row per output; the last
    sample is held beyond the end."""

    samples: tuple[float, ...] | tuple[tuple[float, ...], ...] = field(repr=False)
    source: str = "array"

    def __post_init__(self) -> None:
        rows = len(self.samples) > 0 and isinstance(self.samples[0], (tuple, list, np.ndarray))
        if rows:
            object.__setattr__(self, "samples", tuple(tuple(row) for row in self.samples))
            if len({len(row) for row in self.samples}) != 1:
                raise ConfigError(
                    f"reference from {self.source}: the outputs' rows have "
                    f"{sorted({len(row) for row in self.samples})} samples; give each as many"
                )
        if len(self.samples) == 0 or (rows and len(self.samples[0]) == 0):
            raise ConfigError(f"reference from {self.source}: no samples")
        arr = np.atleast_2d(np.asarray(self.samples, dtype=np.float64))
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            j, k = (int(i) for i in bad[0])
            where = f"output {j}'s sample {k}" if rows else f"sample {k}"
            raise ConfigError(
                f"reference from {self.source}: {where} is {float(arr[j, k])!r} (in a file: an "
                "empty line or a value that is not a number); every sample must be a finite number"
            )

    @classmethod
    def from_array(cls, values: Any, *, source: str = "array") -> "ArrayReference":
        """From samples ``(steps,)``, or ``(p, steps)`` for one row per output (as
        :meth:`values` gives them)."""
        arr = np.asarray(values, dtype=np.float64)
        if arr.ndim == 2 and arr.shape[0] > 1:
            return cls(samples=tuple(tuple(row) for row in arr.tolist()), source=source)
        return cls(samples=tuple(arr.ravel().tolist()), source=source)

    @classmethod
    def from_file(
        cls, path: str | Path, *, column: str | Sequence[str] | None = None
    ) -> "ArrayReference":
        """Read a reference from a CSV or Parquet file: its one column, or ``column``; for a plant
        with several outputs a column per output (``column=("h1", "h2")``, in the outputs'
        order)."""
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
            header = (
                [str(c) for c in frame.columns]
                if path.suffix.lower() in {".parquet", ".pq"}
                else [str(c) for c in pd.read_csv(path, header=None, nrows=1).iloc[0]]
            )  # as written: pandas renames a repeated CSV column (h1, h1.1)
        except Exception as exc:  # pandas raises many kinds here
            raise ConfigError(f"reference file {str(path)!r} cannot be read: {exc}") from exc
        repeated = sorted({name for name in header if header.count(name) > 1})
        if repeated:
            raise ConfigError(
                f"reference file {str(path)!r} names the column {repeated[0]!r} more than once: "
                "which one is the reference is ambiguous; give each column its own name"
            )
        if column is None:
            if frame.shape[1] != 1:
                raise ConfigError(
                    f"reference file {str(path)!r} has columns {list(frame.columns)}; name one "
                    "with a column (a plant with several outputs: one per output, in their order)"
                )
            column = str(frame.columns[0])
        names = [column] if isinstance(column, str) else list(column)
        missing = [name for name in names if name not in frame.columns]
        if missing or not names:
            raise ConfigError(
                f"reference file {str(path)!r} has no column {(missing or [''])[0]!r}; it has "
                f"{list(frame.columns)}"
            )
        rows = [_numeric_column(frame, name, path) for name in names]
        source = f"{path}:{','.join(names)}"
        return cls.from_array(rows[0] if isinstance(column, str) else rows, source=source)

    def first(self, n: int) -> "ArrayReference":
        """This reference with only the samples a run of ``n`` samples uses (the same values for
        it): a run records its reference in ``run.json`` and every part, so the samples beyond
        are not carried along."""
        if self.steps <= n:
            return self
        cut = self.samples[:n] if self.p == 1 else tuple(row[:n] for row in self.samples)
        return replace(self, samples=cut)

    @property
    def p(self) -> int:
        """The outputs it gives a sample of."""
        return len(self.samples) if isinstance(self.samples[0], tuple) else 1

    @property
    def steps(self) -> int:
        """The samples it holds (of each output)."""
        return len(self.samples[0]) if self.p > 1 else len(self.samples)

    @property
    def name(self) -> str:
        return "array"

    def values(self, n: int) -> np.ndarray:
        """``(n,)``, or ``(p, n)`` for one row per output."""
        arr = np.asarray(self.samples, dtype=np.float64)
        if arr.shape[-1] >= n:
            return arr[..., :n].copy()
        held = np.repeat(arr[..., -1:], n - arr.shape[-1], axis=-1)
        return np.concatenate([arr, held], axis=-1)

    def to_dict(self) -> dict[str, Any]:
        samples = [list(row) for row in self.samples] if self.p > 1 else list(self.samples)
        return {"kind": "array", "source": self.source, "samples": samples}


def _numeric_column(frame: Any, column: str, path: Path) -> np.ndarray:
    """A reference file's column as numbers (a value that is not one becomes NaN, refused with
    its position by :class:`ArrayReference`); a column of times, dates or truth values refused."""
    import pandas as pd

    kind = frame[column].dtype
    if (
        pd.api.types.is_datetime64_any_dtype(kind)
        or pd.api.types.is_timedelta64_dtype(kind)
        or pd.api.types.is_bool_dtype(kind)
        or isinstance(kind, pd.PeriodDtype)
    ):
        raise ConfigError(
            f"reference file {str(path)!r}: column {column!r} holds {kind} values, not numbers; a "
            "reference is one number per step (a time column is not needed: sample k is step k)"
        )
    return pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=np.float64)


Reference = Union[Step, MultiSine, ArrayReference]


def reference_names() -> tuple[str, ...]:
    """Names accepted by the CLI's ``--reference`` (besides a file path)."""
    return ("step", "tracking")


def reference_from_dict(data: dict[str, Any], outputs: Sequence[str] = ("y",)) -> Reference:
    """Rebuild a reference from its :meth:`to_dict` form (also the TOML ``[reference]`` table);
    ``outputs`` are the plant's: a file's columns default to their names when there are several
    (``[reference] kind = "file"`` with no ``column``)."""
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
                lags=tuple(data.get("lags", ())),
            )
        if kind == "array":
            return ArrayReference.from_array(
                data["samples"], source=str(data.get("source", "array"))
            )
        if kind == "file":
            column = data.get("column")
            if column is None and len(outputs) > 1:
                column = tuple(outputs)
            return ArrayReference.from_file(
                data["path"],
                column=column if isinstance(column, (str, type(None))) else tuple(column),
            )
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
    """The first ``n`` samples of ``reference`` as rows, one per output: ``(p, n)`` (a reference
    of one output, whose ``values`` are ``(n,)``, gives ``(1, n)``), refused with a
    :class:`ConfigError` if one is not finite.

    The one check for every reference, including user objects that follow the protocol, and the
    one place the core takes a reference's samples: past it they are always rows.
    """
    values = np.atleast_2d(np.asarray(reference.values(n), dtype=np.float64))

    def sample(at: int) -> str:  # a flat index: which output's sample, and its value
        output, k = divmod(at, values.shape[-1])
        which = "" if values.shape[0] == 1 else f"output {output}'s "
        return f"{which}reference sample {k} is {float(values.flat[at])!r}"

    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        raise ConfigError(f"{sample(int(bad[0]))}: every sample must be finite")
    huge = np.flatnonzero(np.abs(values) > LARGEST_VALUE)
    if huge.size:
        raise ConfigError(
            f"{sample(int(huge[0]))}: a reference stays within +-{LARGEST_VALUE:g} (errors, their "
            "squares and sums must stay finite)"
        )
    return values


def reference_region(
    config: Any, values: np.ndarray | None = None
) -> tuple[tuple[float, float], ...] | None:
    """The lowest and highest level the run's reference asks of each output, in plant units: one
    ``(lowest, highest)`` per output (``None`` for a reference defined on the normalised range,
    whose plant units the scaling decides).  ``values``: its samples, when already checked
    (:func:`checked_values`' rows); ``config`` a :class:`esn_fmu.config.RunConfig`."""
    if is_normalised(config.reference):
        return None
    if values is None:
        values = checked_values(config.reference, config.steps + config.controller.tap_size)
    return tuple((float(row.min()), float(row.max())) for row in values)

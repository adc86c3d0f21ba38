"""Signal scaling: the one map between a plant's engineering units and the controller's normalised
units.

The controller (ESN, RLS, P-D law, sensor noise, divergence test) works on normalised
signals, in the ranges the paper's hyperparameters were tuned for; the plant sees its
own units.  For an FMU plant (:class:`esn_fmu.FmuPlantConfig`):

.. math::

    u_\\text{plant} = s_u\\,\\bar u + o_u, \\qquad  y = s_y\\,y_\\text{plant} + o_y

(``input_scale``/``input_offset`` and ``output_scale``/``output_offset``).  How the four
numbers are chosen (``scaling=``, ``--scaling``):

``visited`` (the default)
    The input as ``declared``; the output from the region the run visits, not from what it
    declares (a tool export declares validity limits: a temperature ``min=0``, no max).  For a
    reference in plant units, the region is the reference's range over the run and the output
    the plant rests at, widened evenly so that it fills :data:`VISITED_FILL` of
    :data:`NORMALISED_OUTPUT` and moved inside the declared bounds where it crosses one
    (:func:`visited_output`).  For a reference defined on the normalised range (``tracking``),
    the region is what the plant reaches: identified as ``identify`` does (inside the declared
    bounds) when the actuator's range is closed, else the declared range.  An output that
    declares nothing at all (no ``unit``, ``min``, ``max`` or ``nominal``, like the paper's plant
    as an FMU) is taken to be in the controller's units and is not scaled.  The gain is taken
    to be positive (``identify`` finds its sign).
``declared``
    The actuator's range (``input_min``/``input_max``, given or declared) onto
    :data:`NORMALISED_INPUT`; the output's declared ``min``/``max`` onto
    :data:`NORMALISED_OUTPUT`.  A signal with no finite range but a ``nominal`` maps
    ``[0, |nominal|]`` onto the normalised range; a signal with neither is not scaled.
``identify``
    The input as ``declared``; the output's range and the sign of the plant's gain from a
    short open-loop excitation across the actuator's range before the closed loop
    (:func:`identification_input`), logged in the run's ``identify`` table.
``none``
    No scaling: the controller works in the FMU's units (the paper's plant as an FMU).

A scale or offset given explicitly is used as given; the mode fills in only the others.
The built-in plants are never scaled (:data:`IDENTITY`).  Logs hold plant units
(:data:`LOG_UNITS` says how each signal maps); ``run.json``'s ``scaling`` record holds
the four numbers, so the normalised signals are ``s_y y + o_y`` and ``(u - o_u) / s_u``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from .errors import ConfigError
from .signals import LOGGED, ROLES, SISO, SignalLayout

LARGEST_VALUE = 1e100
"""The largest magnitude of a signal esn-fmu takes as a number: a reference beyond it is refused,
a declared bound beyond it is taken as no bound (tools write ``max="1.797e308"`` for none)."""

__all__ = [
    "NORMALISED_OUTPUT",
    "NORMALISED_INPUT",
    "SCALINGS",
    "IDENTIFY_STEPS",
    "LOG_UNITS",
    "Scaling",
    "IDENTITY",
    "MAPS",
    "image_of_range",
    "input_map",
    "output_map",
    "identification_input",
    "identification_inputs",
    "identified_output",
    "reached_regions",
    "VISITED_FILL",
    "MISLEADING_RATIO",
    "visited_output",
    "declaration_warnings",
]

NORMALISED_OUTPUT = (0.0, 7.0)
"""The range of ``y`` the paper's hyperparameters were tuned for (its plants' outputs, its
references from 0.2 to 6.4): an output's declared range is mapped onto it."""

NORMALISED_INPUT = (0.0, 1.0)
"""The range of ``ū`` a declared actuator range is mapped onto (the paper's plants need 0 to
about 0.35, TESN's prior data N(1, 0.3) reaches beyond 1)."""

SCALINGS = ("visited", "declared", "identify", "none")
"""The scaling modes (``--scaling``)."""

MAX_CORNER_INPUTS = 8
"""The most inputs whose ranges' corners (``2**m`` holds) :func:`identification_inputs` visits."""
IDENTIFY_STEPS = 400
"""Default length of ``identify``'s open-loop excitation (communication steps)."""

LOG_UNITS = {signal.name: signal.role for signal in LOGGED}
"""How each logged signal is turned into plant units (its :attr:`esn_fmu.signals.Signal.role`,
:data:`esn_fmu.signals.ROLES`)."""


def rows_to_plant(
    signals: np.ndarray, roles: np.ndarray, scales: np.ndarray, offsets: np.ndarray
) -> None:
    """Turn ``signals`` ``(n_seeds, n_rows, steps)`` into plant units in place, row ``j`` by its
    role and its element's ``(scale, offset)`` (:meth:`esn_fmu.signals.SignalLayout.row_maps`):
    an output ``(y_n - o) / s``, an input ``s u_n + o``, an input increment ``s u_n``."""
    output, inputs, _ = (ROLES.index(role) for role in ROLES)
    for j, (role, scale, offset) in enumerate(zip(roles, scales, offsets)):
        if role == output:
            signals[:, j] = (signals[:, j] - offset) / scale
        elif role == inputs:
            signals[:, j] = scale * signals[:, j] + offset
        else:
            signals[:, j] *= scale


def _elements(value: float | tuple[float, ...], n: int, what: str) -> list[float]:
    """``value`` for each of ``n`` elements: a number for every one, or one number each."""
    if isinstance(value, tuple):
        if len(value) != n:
            raise ConfigError(f"{what}: {len(value)} values for {n} elements")
        return [float(v) for v in value]
    return [float(value)] * n


@dataclass(frozen=True, slots=True)
class Scaling:
    """The affine maps between plant units and the controller's units, and where ``ū``'s history
    starts.

    ``u_rest`` is the normalised input the plant rests at (its input's start value, clipped to the
    actuator's range): the controller's ``ū`` history starts there, so a bipolar actuator resting at
    0 V is not driven to its minimum on the first step.

    Each field is a number (one input and one output, or the same map for every element) or a
    tuple of one number per input (``input_*``, ``u_rest``) or per output (``output_*``): a plant
    with several inputs and outputs maps each element by its own range.
    """

    input_scale: float | tuple[float, ...] = 1.0
    input_offset: float | tuple[float, ...] = 0.0
    output_scale: float | tuple[float, ...] = 1.0
    output_offset: float | tuple[float, ...] = 0.0
    u_rest: float | tuple[float, ...] = 0.0

    def __post_init__(self) -> None:
        for name in ("input_scale", "input_offset", "output_scale", "output_offset", "u_rest"):
            value = getattr(self, name)
            if isinstance(value, (list, np.ndarray)):
                object.__setattr__(self, name, tuple(float(v) for v in value))

    @property
    def is_identity(self) -> bool:
        """No mapping at all (logs then hold the controller's values unchanged, bit for bit)."""
        return (
            all(s == 1.0 for s in np.atleast_1d(self.input_scale))
            and all(o == 0.0 for o in np.atleast_1d(self.input_offset))
            and all(s == 1.0 for s in np.atleast_1d(self.output_scale))
            and all(o == 0.0 for o in np.atleast_1d(self.output_offset))
        )

    def input_maps(self, m: int = 1) -> list[tuple[float, float]]:
        """Each of ``m`` inputs' ``(scale, offset)``: ``u_plant = scale ū + offset``."""
        scales = _elements(self.input_scale, m, "input_scale")
        return list(zip(scales, _elements(self.input_offset, m, "input_offset")))

    def output_maps(self, p: int = 1) -> list[tuple[float, float]]:
        """Each of ``p`` outputs' ``(scale, offset)``: ``y = scale y_plant + offset``."""
        scales = _elements(self.output_scale, p, "output_scale")
        return list(zip(scales, _elements(self.output_offset, p, "output_offset")))

    def rest(self, m: int = 1) -> np.ndarray:
        """The normalised input each of ``m`` inputs rests at, ``(m,)``."""
        return np.array(_elements(self.u_rest, m, "u_rest"))

    def reference_to_normalised(self, y_ref: np.ndarray) -> np.ndarray:
        """A reference in plant units, one row per output ``(p, steps)``, as the controller sees
        it."""
        if self.is_identity:
            return y_ref
        scale, offset = np.array(self.output_maps(y_ref.shape[0])).T
        return scale[:, None] * y_ref + offset[:, None]

    def reference_to_plant(self, y_ref: np.ndarray) -> np.ndarray:
        """A normalised reference (:data:`esn_fmu.references.TRACKING`), one row per output
        ``(p, steps)``, in plant units."""
        if self.is_identity:
            return y_ref
        scale, offset = np.array(self.output_maps(y_ref.shape[0])).T
        return (y_ref - offset[:, None]) / scale[:, None]

    def signals_to_plant(self, signals: np.ndarray, layout: SignalLayout = SISO) -> None:
        """Turn a block of the kernel's output, ``(n_seeds, layout.n_rows, steps)``, into plant
        units in place, each row by its own element's map."""
        if self.is_identity:
            return
        rows_to_plant(
            signals, *layout.row_maps(self.input_maps(layout.m), self.output_maps(layout.p))
        )

    def record(self, noise_std: float) -> dict[str, Any]:
        """What ``run.json`` and the Parquet metadata record: the maps and the sensor noise in
        plant units (a list per field of a plant with several inputs or outputs)."""

        def plain(value: float | tuple[float, ...]) -> float | list[float]:
            return list(value) if isinstance(value, tuple) else value

        noise = (
            [noise_std / abs(s) for s in self.output_scale]
            if isinstance(self.output_scale, tuple)
            else noise_std / abs(self.output_scale)
        )
        return {
            "input_scale": plain(self.input_scale),
            "input_offset": plain(self.input_offset),
            "output_scale": plain(self.output_scale),
            "output_offset": plain(self.output_offset),
            "u_rest": plain(self.u_rest),
            "noise_std": noise_std,
            "noise_std_plant_units": noise,
            "normalised_input": list(NORMALISED_INPUT),
            "normalised_output": list(NORMALISED_OUTPUT),
            "log_units": LOG_UNITS,
        }


IDENTITY = Scaling()
"""The built-in plants' scaling: none."""


MAPS = ("input_scale", "input_offset", "output_scale", "output_offset")
"""An FMU plant's four map fields, in the order they are recorded."""


def image_of_range(
    low: float | None, high: float | None, affine: Callable[[float], float]
) -> tuple[float, float]:
    """``(min, max)`` of ``[low, high]`` mapped through an affine map (``None``: that side is
    open, infinite); a negative slope turns the range around."""
    ends = (
        float(affine(-math.inf if low is None else low)),
        float(affine(math.inf if high is None else high)),
    )
    return (min(ends), max(ends))


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def input_map(
    low: float | None, high: float | None, nominal: float | None
) -> tuple[float, float, str]:
    """``(input_scale, input_offset, source)`` with ``u_plant = input_scale * ū + input_offset``
    taking :data:`NORMALISED_INPUT` onto ``[low, high]`` (else ``[0, |nominal|]``, else the
    identity)."""
    n0, n1 = NORMALISED_INPUT
    if _finite(low) and _finite(high):
        scale = (high - low) / (n1 - n0)
        return scale, low - scale * n0, "range"
    if _finite(nominal) and nominal != 0:
        return abs(nominal) / (n1 - n0), -abs(nominal) / (n1 - n0) * n0, "nominal"
    return 1.0, 0.0, "none"


def output_map(
    low: float | None, high: float | None, nominal: float | None, *, sign: float = 1.0
) -> tuple[float, float, str]:
    """``(output_scale, output_offset, source)`` with ``y = output_scale * y_plant +
    output_offset`` taking ``[low, high]`` (else ``[0, |nominal|]``, else nothing: the identity)
    onto :data:`NORMALISED_OUTPUT`; ``sign = -1`` (a plant whose output falls as its input rises)
    turns the range around, so the gain the controller sees is positive."""
    n0, n1 = NORMALISED_OUTPUT
    if _finite(low) and _finite(high):
        lo, hi, source = low, high, "range"
    elif _finite(nominal) and nominal != 0:
        lo, hi, source = 0.0, abs(nominal), "nominal"
    else:
        return 1.0, 0.0, "none"
    scale = (n1 - n0) / (hi - lo)
    if sign < 0:
        return -scale, n1 + scale * lo, source
    return scale, n0 - scale * lo, source


def identification_input(low: float, high: float, steps: int = IDENTIFY_STEPS) -> np.ndarray:
    """``identify``'s open-loop excitation in plant units: the actuator's maximum for the first
    half of ``steps``, its minimum for the rest (two holds across the whole range, long enough to
    settle on a plant whose DefaultExperiment step resolves its dynamics)."""
    u = np.full(steps, float(low))
    u[: steps // 2] = high
    return u


def identification_inputs(
    lows: Sequence[float], highs: Sequence[float], steps: int = IDENTIFY_STEPS
) -> np.ndarray:
    """The excitation of a plant with several inputs, in plant units, ``(2**m * (steps // 2), m)``:
    each corner of the inputs' box held for half of ``steps``, from every input at its maximum,
    one input changing at a time (a Gray code); for one input, :func:`identification_input`'s
    two holds."""
    m, hold = len(lows), steps // 2
    if m > MAX_CORNER_INPUTS:
        raise ConfigError(
            f"a reference on the normalised range is scaled by what each output reaches through "
            f"the corners of the inputs' ranges: 2**{m} = {2**m:,} holds of {hold} steps for "
            f"{m} inputs (at most {MAX_CORNER_INPUTS} inputs: {2**MAX_CORNER_INPUTS} holds). Give "
            "the reference in the plant's units (--step-level a,b,...; a file reference), or "
            "scale by the declared ranges (--scaling declared)"
        )
    corners = [
        [lows[i] if ((g ^ (g >> 1)) >> i) & 1 else highs[i] for i in range(m)] for g in range(2**m)
    ]
    return np.repeat(np.array(corners, dtype=np.float64), hold, axis=0)


def reached_regions(
    y: np.ndarray, bounds: Sequence[tuple[float | None, float | None]]
) -> list[tuple[float, float] | None]:
    """Each output's ``(lowest, highest)`` over its response to :func:`identification_inputs`
    (``y``: ``(steps, p)``), cut to its declared ``bounds`` where they are narrower; ``None``
    for an output that did not move (no more than rounding, :data:`UNMOVED`)."""
    out: list[tuple[float, float] | None] = []
    for j, (low, high) in enumerate(bounds):
        lo, hi = float(np.min(y[:, j])), float(np.max(y[:, j]))
        if not hi - lo > UNMOVED * (abs(lo) + abs(hi)) + UNMOVED_ABS:
            out.append(None)
            continue
        cut = (lo if low is None else max(lo, low), hi if high is None else min(hi, high))
        out.append(cut if cut[0] < cut[1] else (lo, hi))
    return out


UNMOVED, UNMOVED_ABS = 1e-9, 1e-12
"""An identified output range narrower than ``UNMOVED`` of the output's size plus ``UNMOVED_ABS``
(in the plant's units) is rounding, not a response: scaling by it would blow noise up by 1e11."""


def identified_output(y: np.ndarray) -> tuple[float, float, float]:
    """``(low, high, sign)`` from the output's response to :func:`identification_input` (``y[k]``
    after ``u[k]``): the range it covered and the sign of the gain (the end of the high hold
    against the end of the low hold).  ``sign`` is 0 if the output did not move, or moved no more
    than rounding does (:data:`UNMOVED`)."""
    half = len(y) // 2
    low, high = float(np.min(y)), float(np.max(y))
    change = float(y[half - 1] - y[-1])
    if not high - low > UNMOVED * (abs(low) + abs(high)) + UNMOVED_ABS or change == 0:
        return low, high, 0.0
    return low, high, math.copysign(1.0, change)


VISITED_FILL = 0.25
"""The share of :data:`NORMALISED_OUTPUT` the region a run visits fills under ``visited``: a
quarter, as the zoo's declared ranges give their steps (a 5 K step of a room heater that reaches
20 K, 100 rad/s of a motor's 600), so the plant's gain in the controller's units stays near the
one the paper's hyperparameters were tuned for (docs/method.md)."""

MISLEADING_RATIO = 10.0
"""A declared output range wider than this many times the region the run visits is warned about
(``inspect`` and ``run``): scaled by it, the run would use a sliver of the controller's range."""


def visited_output(
    region: tuple[float, float], low: float | None, high: float | None
) -> tuple[float, float] | None:
    """The output range ``visited`` maps onto :data:`NORMALISED_OUTPUT`: ``region`` (the lowest
    and highest output the run visits, plant units) widened evenly to ``span / VISITED_FILL``, then
    moved inside the declared bounds ``[low, high]`` (``None``: open) where it crosses one, and cut
    to them if it is wider.  ``None`` if the region has no width (a reference that stays at the
    rest output): nothing to scale by.

    >>> visited_output((293.15, 298.15), 0.0, None)
    (285.65, 305.65)
    >>> visited_output((0.0, 1.0), 0.0, None)   # a level from empty: moved up to min=0
    (0.0, 4.0)
    """
    lo, hi = float(region[0]), float(region[1])
    span = hi - lo
    if not span > UNMOVED * (abs(lo) + abs(hi)) + UNMOVED_ABS:
        return None
    margin = span * (1.0 / VISITED_FILL - 1.0) / 2.0
    m_lo, m_hi = lo - margin, hi + margin
    width = m_hi - m_lo
    if low is not None and m_lo < low:
        m_lo, m_hi = low, low + width
    if high is not None and m_hi > high:
        m_lo, m_hi = high - width, high
    if low is not None and m_lo < low:  # wider than the declared range: cut to it
        m_lo = low
    return m_lo + 0.0, m_hi + 0.0


def declaration_warnings(
    name: str,
    declared: tuple[float | None, float | None],
    reference: np.ndarray,
    rest: float,
    unit: str = "",
    *,
    width: bool = True,
) -> list[str]:
    """What ``inspect`` and ``run`` warn about an output's declared range (``None``: an open side)
    against the reference's samples and the output the plant rests at (plant units): a reference
    that leaves it, or a range more than :data:`MISLEADING_RATIO` times wider than the region the
    run visits (from rest to the reference: a step's height; ``width=False`` leaves that one out,
    for a run whose output map is not the declaration).  Each names the variable and the two
    ranges.

    >>> print(*declaration_warnings("T", (200.0, 400.0), np.array([298.15]), 293.15, "K"))
    ... # doctest: +ELLIPSIS
    the output 'T' declares [200, 400] K, 40x the region the run visits (from rest to the ...
    """
    low, high = declared
    lo = min(float(np.min(reference)), rest)
    hi = max(float(np.max(reference)), rest)
    unit = f" {unit}" if unit else ""
    shown = f"[{'-inf' if low is None else f'{low:g}'}, {'inf' if high is None else f'{high:g}'}]"
    out = []
    outside = np.zeros(len(reference), dtype=bool)
    if low is not None:
        outside |= reference < low
    if high is not None:
        outside |= reference > high
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        asked = f"[{float(np.min(reference)):g}, {float(np.max(reference)):g}]{unit}"
        out.append(
            f"the reference leaves the declared range {shown}{unit} of the output {name!r}: it "
            f"asks for {asked} (y^d_{k} = {reference[k]:g}; {int(outside.sum())} of "
            f"{len(reference)} samples outside): the plant cannot follow it there"
        )
    span = hi - lo
    wide = low is not None and high is not None and high - low > MISLEADING_RATIO * span
    if width and span > 0 and wide:
        out.append(
            f"the output {name!r} declares {shown}{unit}, {(high - low) / span:.3g}x the region "
            f"the run visits (from rest to the reference), [{lo:g}, {hi:g}]{unit}: scaled by "
            "the declaration (--scaling declared) the run would use a sliver of the controller's "
            "range; the default (--scaling visited) scales by the region"
        )
    return out

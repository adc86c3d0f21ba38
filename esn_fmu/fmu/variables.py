"""FMU variables by name: resolving them to value references and typing the values a user gives.

Names are the model description's, FMI 3 array elements as ``name[i]`` (0-based).
Values given by a user (``--param k=2``, ``parameters={...}``) are converted to the
variable's type from the model description, and refused with a message naming the
variable when they do not fit the type or its ``min`` / ``max``.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import FmuConfigError

__all__ = [
    "Mapped",
    "resolve",
    "require_signal",
    "require_settable",
    "coerce_values",
    "FLOAT_KINDS",
    "numpy_dtype",
]

_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")

FLOAT_KINDS = ("Real", "Float64", "Float32")
"""Variable types that can carry the controller's ``ū`` and ``y`` (converted to float64 at the
boundary)."""

_INTEGER_RANGES = {
    "Integer": (-(2**31), 2**31 - 1),
    "Int8": (-(2**7), 2**7 - 1),
    "UInt8": (0, 2**8 - 1),
    "Int16": (-(2**15), 2**15 - 1),
    "UInt16": (0, 2**16 - 1),
    "Int32": (-(2**31), 2**31 - 1),
    "UInt32": (0, 2**32 - 1),
    "Int64": (-(2**63), 2**63 - 1),
    "UInt64": (0, 2**64 - 1),
}
_NUMPY = {
    "Real": np.float64,
    "Float64": np.float64,
    "Float32": np.float32,
    "Boolean": np.bool_,
    "Integer": np.int32,
    "Enumeration": np.int64,
    "Int8": np.int8,
    "UInt8": np.uint8,
    "Int16": np.int16,
    "UInt16": np.uint16,
    "Int32": np.int32,
    "UInt32": np.uint32,
    "Int64": np.int64,
    "UInt64": np.uint64,
}


def numpy_dtype(kind: str) -> Any:
    """The numpy dtype of a variable type's values (``object`` for strings)."""
    return _NUMPY.get(kind, object)


@dataclass(frozen=True)
class Mapped:
    """A variable (or one element of an FMI 3 array) resolved to its value reference."""

    name: str
    variable: Any
    value_reference: int
    size: int
    element: int | None

    @property
    def kind(self) -> str:
        return self.variable.type


def resolve(archive: Any, name: str, role: str) -> Mapped:
    """Find variable ``name`` (or the array element ``base[i]``); unknown names get close
    matches."""
    var = archive.variables.get(name)
    if var is not None:
        size = int(np.prod(var.shape)) if var.shape else 1
        return Mapped(name, var, var.valueReference, size, None)
    match = _ELEMENT.match(name)
    if match and match["base"] in archive.variables:
        var = archive.variables[match["base"]]
        size = int(np.prod(var.shape)) if var.shape else 1
        index = int(match["index"])
        if not var.shape:
            raise FmuConfigError(
                f"FMU {archive.name}: {role} {name!r}: {match['base']!r} is not an array"
            )
        if index >= size:
            raise FmuConfigError(
                f"FMU {archive.name}: {role} {name!r}: index {index} is out of range "
                f"(array of {size}, indices are 0-based)"
            )
        return Mapped(name, var, var.valueReference, size, index)
    lowered = {n.lower(): n for n in archive.variables}
    close = [
        lowered[n] for n in difflib.get_close_matches(name.lower(), list(lowered), n=5, cutoff=0.5)
    ]
    hint = f"; close matches: {', '.join(close)}" if close else ""
    if role in ("input", "output"):  # what the FMU offers for the role, and how to name it
        declared = [n for n, v in archive.variables.items() if v.causality == role]
        hint += (
            f"; its {role}s: {', '.join(declared)} (name one with --{role} NAME)"
            if declared
            else f"; it declares no {role}"
        )
    raise FmuConfigError(f"FMU {archive.name} has no variable {name!r} for the {role}{hint}")


def require_signal(archive: Any, mapped: Mapped, role: str, causalities: Sequence[str]) -> None:
    """The controller's input and output must be floating-point variables of the right causality."""
    v = mapped.variable
    if v.type not in FLOAT_KINDS:
        raise FmuConfigError(
            f"FMU {archive.name}: the {role} {mapped.name!r} has type {v.type}; "
            f"the controller's {role} maps {'/'.join(FLOAT_KINDS)} variables only"
        )
    if v.causality not in causalities:
        options = [
            n
            for n, x in archive.variables.items()
            if x.causality in causalities and x.type in FLOAT_KINDS
        ]
        raise FmuConfigError(
            f"FMU {archive.name}: the {role} {mapped.name!r} has causality {v.causality!r}; "
            f"it must be {' or '.join(causalities)} (candidates: {', '.join(options) or 'none'})"
        )
    if mapped.size > 1 and mapped.element is None:  # a bare array name: which element is meant?
        raise FmuConfigError(
            f"FMU {archive.name}: the {role} {mapped.name!r} is an array of {mapped.size}; name "
            f"its element, {mapped.name}[0] ... {mapped.name}[{mapped.size - 1}]"
        )


def require_settable(archive: Any, mapped: Mapped) -> None:
    """Parameters, inputs and variables with an exact or approximate start value can be set."""
    v = mapped.variable
    if v.type in ("Binary", "Clock"):
        raise FmuConfigError(
            f"FMU {archive.name}: {mapped.name!r} has type {v.type}, which esn-fmu cannot set"
        )
    if (
        v.variability == "constant"
        or v.causality in ("calculatedParameter", "independent")
        or (v.causality in ("output", "local") and v.initial not in ("exact", "approx"))
    ):
        raise FmuConfigError(
            f"FMU {archive.name}: {mapped.name!r} (causality {v.causality}, variability "
            f"{v.variability}, initial {v.initial}) cannot be set; parameters, inputs and "
            "variables with an exact or approximate start value can"
        )


def _bound(text: Any, convert: Any) -> Any:
    if text is None:
        return None
    try:
        return convert(text)
    except (TypeError, ValueError):
        return None


def _one(archive: Any, mapped: Mapped, value: Any) -> Any:
    """Convert one user value to the type of ``mapped``; refuse what does not fit."""
    v, kind = mapped.variable, mapped.variable.type
    where = f"FMU {archive.name}: {mapped.name!r} ({kind})"
    if kind in FLOAT_KINDS:
        if isinstance(value, bool) or not isinstance(
            value, (int, float, np.integer, np.floating, str)
        ):
            raise FmuConfigError(f"{where}: {value!r} is not a number")
        try:
            x = float(value)
        except ValueError:
            raise FmuConfigError(f"{where}: {value!r} is not a number") from None
        if not math.isfinite(x):
            raise FmuConfigError(f"{where}: {value!r} is not finite")
        if kind == "Float32" and abs(x) > float(np.finfo(np.float32).max):
            raise FmuConfigError(f"{where}: {value!r} does not fit a 32-bit float")
        low, high = _bound(v.min, float), _bound(v.max, float)
    elif kind in _INTEGER_RANGES or kind == "Enumeration":
        x = _integer(where, mapped, value)
        low, high = _INTEGER_RANGES.get(kind, _INTEGER_RANGES["Int64"])
        if not low <= x <= high:
            raise FmuConfigError(f"{where}: {value!r} is outside the type's range [{low}, {high}]")
        low, high = _bound(v.min, int), _bound(v.max, int)
    elif kind == "Boolean":
        return _boolean(where, value)
    elif kind == "String":
        if not isinstance(value, str):
            raise FmuConfigError(f"{where}: {value!r} is not a string")
        return value
    else:
        raise FmuConfigError(f"{where}: esn-fmu cannot set variables of type {kind}")
    if (low is not None and x < low) or (high is not None and x > high):
        raise FmuConfigError(
            f"{where}: {value!r} is outside [{v.min if v.min is not None else '-inf'}, "
            f"{v.max if v.max is not None else 'inf'}] (the variable's min and max)"
        )
    return x


def _integer(where: str, mapped: Mapped, value: Any) -> int:
    items = getattr(mapped.variable.declaredType, "items", None) or []
    names = ", ".join(f"{i.name} ({i.value})" for i in items)
    if isinstance(value, str) and mapped.variable.type == "Enumeration":
        for item in items:
            if item.name == value.strip():
                return int(item.value)
        try:  # or an item's value
            value = int(value.strip(), 0)
        except ValueError:
            raise FmuConfigError(f"{where}: {value!r} is not one of its items: {names}") from None
    if isinstance(value, bool):
        raise FmuConfigError(f"{where}: {value!r} is not an integer")
    if isinstance(value, str):
        try:
            value = int(value.strip(), 0)
        except ValueError:
            raise FmuConfigError(f"{where}: {value!r} is not an integer") from None
    if isinstance(value, (float, np.floating)):
        if not (math.isfinite(value) and float(value).is_integer()):
            raise FmuConfigError(f"{where}: {value!r} is not an integer")
    if not isinstance(value, (int, float, np.integer, np.floating)):
        raise FmuConfigError(f"{where}: {value!r} is not an integer")
    x = int(value)
    if mapped.variable.type == "Enumeration" and items and x not in {int(i.value) for i in items}:
        raise FmuConfigError(f"{where}: {value!r} is not one of its items: {names}")
    return x


def _boolean(where: str, value: Any) -> bool:
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer, float)) and value in (0, 1):
        return bool(value)
    if isinstance(value, str) and value.strip().lower() in ("true", "false", "1", "0"):
        return value.strip().lower() in ("true", "1")
    raise FmuConfigError(f"{where}: {value!r} is not a Boolean (true, false, 1 or 0)")


def coerce_values(archive: Any, mapped: Mapped, value: Any) -> list[Any]:
    """The value(s) to set for ``mapped``: one for a scalar or an element, ``size`` for a whole
    array."""
    if mapped.kind == "String" and isinstance(value, tuple) and mapped.size == 1:
        value = ",".join(map(str, value))  # a comma inside a string, not an array
    values = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    expected = 1 if mapped.element is not None else mapped.size
    if len(values) != expected:
        raise FmuConfigError(
            f"FMU {archive.name}: parameter {mapped.name!r} takes {expected} value(s), "
            f"got {len(values)}"
        )
    return [_one(archive, mapped, x) for x in values]

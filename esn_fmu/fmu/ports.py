"""The FMU variables the hot loop writes and reads: the plant's inputs and its outputs, each role
set or got with one call per instance (a :class:`Port`), and the values set once before
initialisation (parameters, start values)."""

from __future__ import annotations

import math
from ctypes import c_uint
from dataclasses import dataclass
from typing import Any

from ..errors import FmuConfigError
from ..scaling import LARGEST_VALUE
from ._binding import Binding, status_name
from .variables import Mapped, coerce_values, require_settable, resolve

__all__ = [
    "Port",
    "make_port",
    "output_problem",
    "parameters",
    "set_parameter",
    "start_values",
]


@dataclass(frozen=True, slots=True)
class Port:
    """The float variables of one role (the plant's inputs or its outputs) the hot loop writes or
    reads with one call, set up once: the variables' value references (each once), one buffer of
    their values one after the other (an FMI 3 array whole), and each element's index in it."""

    mapped: tuple[Mapped, ...]
    """One per element, in the controller's order."""
    buffer: Any
    vr: Any
    index: tuple[int, ...]
    set: Any
    get: Any

    @property
    def kind(self) -> str:
        return self.mapped[0].kind

    @property
    def n_values(self) -> int:
        return len(self.buffer)

    def write(self, comp: Any, values: Any) -> int:
        """Set one instance's variables to ``values`` (one per element); the call's status."""
        for at, value in zip(self.index, values):
            self.buffer[at] = value
        return self.set(comp, self.vr, len(self.vr), self.buffer, self.n_values)

    def read(self, comp: Any, into: Any) -> int:
        """Get one instance's variables into ``into`` (one per element); the call's status."""
        status = self.get(comp, self.vr, len(self.vr), self.buffer, self.n_values)
        if status <= 1:
            for j, at in enumerate(self.index):
                into[j] = self.buffer[at]
        return status


def start_values(fmu_name: str, mapped: Mapped) -> list[float]:
    """An input's declared start values (0 where none is declared), one per value of its
    variable; a start that is not a finite number is an :class:`FmuConfigError`."""
    start = mapped.variable.start
    if start is None:
        return [0.0] * mapped.size
    try:
        values = [float(x) for x in str(start).split()]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) for v in values):
        raise FmuConfigError(
            f"FMU {fmu_name}: the input {mapped.name!r} declares start={start!r}, not a finite "
            "number (the value it rests at before the first step)"
        )
    return values if len(values) == mapped.size else [values[0]] * mapped.size


def make_port(fmu_name: str, elements: list[Mapped], role: str, binding: Binding) -> Port:
    """The variables of ``elements`` as one call sets or gets them: each variable once (two
    elements of one FMI 3 array share it), its values in one buffer (an input's from its start
    values), each element's index there.  The elements must be of one type."""
    kinds = {m.kind for m in elements}
    if len(kinds) > 1:
        listed = ", ".join(f"{m.name!r} ({m.kind})" for m in elements)
        raise FmuConfigError(
            f"FMU {fmu_name}: the {role}s {listed} are of different types; esn-fmu sets or gets "
            f"a plant's {role}s with one call: give {role}s of one type"
        )
    set_fn, get_fn, ctype = binding.accessors(elements[0].kind)
    variables: dict[int, Mapped] = {}
    for m in elements:
        variables.setdefault(m.value_reference, m)
    offsets, values = {}, []
    for vr, m in variables.items():
        offsets[vr] = len(values)
        values += start_values(fmu_name, m) if role == "input" else [0.0] * m.size
    return Port(
        tuple(elements),
        (ctype * len(values))(*values),
        (c_uint * len(variables))(*variables),
        tuple(offsets[m.value_reference] + (m.element or 0) for m in elements),
        set_fn,
        get_fn,
    )


def parameters(archive: Any, given: tuple[tuple[str, Any], ...]) -> list[tuple[Mapped, list[Any]]]:
    """The parameters and start values ``given`` (name, value), each mapped to its variable
    (which must be settable) and its values typed from the model description."""
    out = []
    for name, value in given:
        mapped = resolve(archive, name, "parameter")
        require_settable(archive, mapped)
        out.append((mapped, coerce_values(archive, mapped, value)))
    return out


def set_parameter(
    binding: Binding, comp: Any, fmu_name: str, mapped: Mapped, values: list[Any]
) -> None:
    """Set a parameter or start value of one instance (in initialisation mode); one element of
    an FMI 3 array is set by reading the array and changing that value."""
    if mapped.element is not None:
        status, current = binding.get_values(
            comp, mapped.kind, [mapped.value_reference], mapped.size
        )
        if status > 1:
            raise FmuConfigError(
                f"FMU {fmu_name}: reading {mapped.name!r} returned {status_name(status)}"
            )
        current[mapped.element] = values[0]
        values = current
    if mapped.kind == "String":
        values = [str(v).encode() for v in values]
    status = binding.set_values(comp, mapped.kind, [mapped.value_reference], values)
    if status > 1:
        raise FmuConfigError(
            f"FMU {fmu_name}: setting {mapped.name!r} returned {status_name(status)}: the value "
            "cannot be set (see the log for the FMU's message)"
        )


def output_problem(name: str, y: float) -> str:
    """Why the plant's output ``y`` (controller units) ends the run: not a number, or beyond
    :data:`~esn_fmu.scaling.LARGEST_VALUE` (errors, their squares and sums must stay finite)."""
    if math.isfinite(y):
        return (
            f"the output {name!r} is {y:g}, beyond +-{LARGEST_VALUE:g} (errors, their squares "
            "and sums must stay finite)"
        )
    return f"the output {name!r} is {y}"

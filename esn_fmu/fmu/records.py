"""The FMU variables a run records every step (``FmuPlantConfig.record``), as extra log columns.

The variables are grouped by type, each group read with one call per instance and step: the
numeric groups from compiled code (:func:`esn_fmu.fmu.compiled.read_records_all`, also inside the
compiled co-simulation loop) into raw rows of bytes, strings from Python.
"""

from __future__ import annotations

from ctypes import c_char
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..errors import FMUError, FmuConfigError
from ._binding import Binding, status_name
from .variables import Mapped, numpy_dtype, resolve

__all__ = ["Group", "NumericRecords", "RecordedVariables"]

Fail = Callable[[str, int], FMUError]
"""The plant's error for a failed call (what failed, the seed), worded with the step and time."""


@dataclass(slots=True)
class Group:
    """Recorded variables of one type, read with one call per instance and step."""

    kind: str
    names: list[str]
    vrs: list[int]
    picks: list[int]  # element of the returned values each name takes
    n_values: int
    values: np.ndarray = field(default_factory=lambda: np.empty(0))

    def failure(self, status: int, seed: int, fail: Fail) -> FMUError:
        return fail(f"reading {', '.join(self.names)} returned {status_name(status)}", seed)


def _groups(fmu_name: str, mapped: list[Mapped]) -> list[Group]:
    groups: dict[str, Group] = {}
    for m in mapped:
        if m.kind in ("Binary", "Clock"):
            raise FmuConfigError(
                f"FMU {fmu_name}: {m.name!r} has type {m.kind}, which esn-fmu cannot record"
            )
        group = groups.setdefault(m.kind, Group(m.kind, [], [], [], 0))
        if m.value_reference not in group.vrs:  # elements of one FMI 3 array share one read
            group.vrs.append(m.value_reference)
            group.n_values += m.size
        if m.size > 1 and m.element is None:
            raise FmuConfigError(
                f"FMU {fmu_name}: {m.name!r} is an array of {m.size}; record its elements by "
                f"name ({m.name}[0] ...)"
            )
        group.names.append(m.name)
        sizes = {x.value_reference: x.size for x in mapped if x.kind == group.kind}
        offset = sum(sizes[v] for v in group.vrs[: group.vrs.index(m.value_reference)])
        group.picks.append(offset + (m.element or 0))  # where its values start in the read
    return list(groups.values())


@dataclass(slots=True)
class NumericRecords:
    """The numeric groups, read from compiled code: one get call per group and instance into
    one byte buffer, each recorded value's bytes copied out to its columns of a raw row of
    ``nbytes``; :meth:`assign` and :meth:`columns` turn raw rows into values."""

    groups: list[Group]
    arrays: tuple  # read_records' (fns, vrs, vr_at, n_values, buf, buf_at, picks)
    layout: list[tuple[Group, int, int, Any]]  # (group, column in its values, byte in a row, dtype)
    nbytes: int

    @classmethod
    def plan(cls, groups: list[Group], binding: Binding) -> "NumericRecords":
        from .compiled import address_of

        numeric = [g for g in groups if g.kind != "String"]
        fns, vr_at, buf_at, layout, picks = [], [0], [0], [], []
        nbytes = 0
        for g in numeric:
            _, _, ctype = binding.accessors(g.kind)
            c_dtype = np.dtype(np.uint8) if ctype is c_char else np.dtype(ctype)  # fmiBoolean
            fns.append(address_of(binding.value_function("Get", g.kind)))
            vr_at.append(vr_at[-1] + len(g.vrs))
            for j, pick in enumerate(g.picks):
                picks.append((buf_at[-1] + pick * c_dtype.itemsize, c_dtype.itemsize, nbytes))
                layout.append((g, j, nbytes, c_dtype))
                nbytes += c_dtype.itemsize
            buf_at.append(buf_at[-1] + -(-g.n_values * c_dtype.itemsize // 8) * 8)  # aligned
        arrays = (
            np.array(fns, dtype=np.int64),
            np.array([v for g in numeric for v in g.vrs], dtype=np.uint32),
            np.array(vr_at, dtype=np.int64),
            np.array([g.n_values for g in numeric], dtype=np.int64),
            np.zeros(max(buf_at[-1], 8), dtype=np.uint8),
            np.array(buf_at[:-1], dtype=np.int64),
            np.array(picks, dtype=np.int64).reshape(-1, 3),
        )
        return cls(numeric, arrays, layout, nbytes)

    def assign(self, raw: np.ndarray) -> None:
        """Each group's ``values`` (n, names) from raw rows ``raw`` (n, nbytes)."""
        n = raw.shape[0]
        for g in self.groups:
            g.values = np.empty((n, len(g.names)), dtype=numpy_dtype(g.kind))
        for g, j, at, c_dtype in self.layout:
            g.values[:, j] = raw[:, at : at + c_dtype.itemsize].copy().view(c_dtype)[:, 0]

    def columns(self, raw: np.ndarray) -> dict[str, np.ndarray]:
        """Each recorded value over steps, (n, steps), from raw rows over steps ``raw`` (n,
        nbytes, steps)."""
        out = {}
        for g, j, at, c_dtype in self.layout:
            block = np.ascontiguousarray(raw[:, at : at + c_dtype.itemsize, :].transpose(0, 2, 1))
            out[g.names[j]] = block.view(c_dtype)[:, :, 0].astype(numpy_dtype(g.kind))
        return out


class RecordedVariables:
    """The variables of ``archive`` named by ``order`` (the config's ``record``), read at each
    communication point: :meth:`read` after every step, :meth:`values` the last values,
    :attr:`raw` the numeric ones as raw rows (what the compiled loop starts a block from)."""

    def __init__(self, archive: Any, order: tuple[str, ...], binding: Binding) -> None:
        self.order = order
        mapped = [resolve(archive, name, "recorded variable") for name in order]
        self.groups = _groups(archive.name, mapped)
        self.numeric = NumericRecords.plan(self.groups, binding)
        self.strings = [g for g in self.groups if g.kind == "String"]
        self.raw = np.zeros((0, self.numeric.nbytes), dtype=np.uint8)
        """The numeric values at the last communication point, as raw rows (n, nbytes)."""

    def __bool__(self) -> bool:
        return bool(self.groups)

    @property
    def schema(self) -> dict[str, Any]:
        """Recorded variable name -> numpy dtype, in the order of ``record``."""
        kinds = {name: numpy_dtype(g.kind) for g in self.groups for name in g.names}
        return {name: kinds[name] for name in self.order}

    def read(self, binding: Binding, comps: list[Any], seeds: list[int], fail: Fail) -> None:
        """Every instance's values (``comps``, one per seed of ``seeds``)."""
        from .compiled import read_records_all

        n, numeric = len(comps), self.numeric
        if numeric.groups:
            raw = np.empty((n, numeric.nbytes), dtype=np.uint8)
            handles = np.array([c or 0 for c in comps], dtype=np.int64)
            i, g, status = read_records_all(binding.version, *numeric.arrays, handles, raw)
            if i >= 0:
                raise numeric.groups[g].failure(status, seeds[i], fail)
            self.keep(raw)
        for group in self.strings:
            values = np.empty((n, len(group.names)), dtype=object)
            for i, comp in enumerate(comps):
                status, got = binding.get_values(comp, group.kind, group.vrs, group.n_values)
                if status > 1:
                    raise group.failure(status, seeds[i], fail)
                values[i] = [(got[p] or b"").decode("utf-8", "replace") for p in group.picks]
            group.values = values

    def keep(self, raw: np.ndarray) -> None:
        """Take the numeric values of raw rows ``raw`` (n, nbytes) as the last ones."""
        self.raw = raw
        self.numeric.assign(raw)

    def values(self) -> dict[str, np.ndarray]:
        """The values at the last communication point, each of shape ``(n_seeds,)``."""
        out = {name: g.values[:, j] for g in self.groups for j, name in enumerate(g.names)}
        return {name: out[name] for name in self.order}

"""The controller's signals with their dimensions, declared once.

A plant has ``m`` inputs and ``p`` outputs, each with a name (an FMU's variable, or ``u`` and
``y`` for a built-in SISO plant).  :class:`SignalLayout` declares every signal the closed loop
logs and how wide it is, and everything shaped by the signals derives from it:

* the kernel's output array ``(n_seeds, layout.n_rows, n_steps)``: one row per element, the
  signals in the order of :data:`LOGGED` (:meth:`SignalLayout.rows`);
* the log's Parquet schema and column names (:meth:`SignalLayout.log_schema`,
  :meth:`SignalLayout.columns`);
* the maps into plant units, each row by its signal's :attr:`Signal.role` and its element's map
  (:meth:`SignalLayout.row_maps`);
* the readers: a signal's name stands for all its elements' columns
  (:meth:`SignalLayout.expand`, used by :func:`esn_fmu.read_log` and the analysis loaders).

Column names: a plant with one input and one output logs ``y``, ``u``, ``y_ref``... exactly as a
SISO run always has; a plant with more logs one column per element, ``signal[element]``
(``y[h1]``, ``u_bar[v2]``, ``y_ref[h1]``).  ``run.json`` records the layout
(:meth:`SignalLayout.record`); a run without one is SISO.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
import pyarrow as pa

from .errors import ConfigError

__all__ = ["Signal", "LOGGED", "REFERENCE", "SignalLayout", "SISO"]

ROLES = ("output", "input", "input increment")
"""How a signal's element turns into plant units: ``output`` ``(y_n - o_y) / s_y``; ``input``
``s_u u_n + o_u``; ``input increment`` ``s_u u_n`` (the P-D term, so that ``u = u_f + u_b`` holds in
plant units too)."""


@dataclass(frozen=True, slots=True)
class Signal:
    """One logged signal: its name, its role (whether it has the plant's outputs or inputs as
    elements, and how it turns into plant units) and what it is."""

    name: str
    role: str
    doc: str

    @property
    def of_outputs(self) -> bool:
        """Whether its elements are the plant's outputs (else its inputs)."""
        return self.role == "output"


LOGGED = (
    Signal("y", "output", "the plant's output y_k"),
    Signal("y_meas", "output", "the measured output: y_k with the sensor's noise"),
    Signal("u", "input", "the control law's input u_k, before saturation"),
    Signal("u_bar", "input", "the applied input ū_k = f_sat(u_k)"),
    Signal("u_f", "input", "the feedforward u^f_k (the ESN-C's readout)"),
    Signal("u_b", "input increment", "the feedback u^b_k (the P-D law)"),
)
"""Every signal the closed loop logs at every step, in the order of the kernel's rows."""
REFERENCE = Signal("y_ref", "output", "the reference y^d_k")
"""The reference, logged beside them (one element per output)."""
_BY_NAME = {s.name: s for s in (REFERENCE, *LOGGED)}


def _names(what: str, names: Sequence[str]) -> tuple[str, ...]:
    if isinstance(names, str):
        names = (names,)
    names = tuple(names)
    if not names:
        raise ConfigError(f"a plant has at least one {what}")
    for name in names:
        if not isinstance(name, str) or not name:
            raise ConfigError(f"{what} name {name!r}: a non-empty string")
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ConfigError(f"{what}s {repeated}: each {what} is named once")
    return names


@dataclass(frozen=True, slots=True)
class SignalLayout:
    """A plant's ``inputs`` (m names) and ``outputs`` (p names), and so every logged signal's
    width, rows, columns and maps (see the module docstring)."""

    inputs: tuple[str, ...] = ("u",)
    outputs: tuple[str, ...] = ("y",)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inputs", _names("input", self.inputs))
        object.__setattr__(self, "outputs", _names("output", self.outputs))

    @property
    def m(self) -> int:
        """The number of inputs."""
        return len(self.inputs)

    @property
    def p(self) -> int:
        """The number of outputs."""
        return len(self.outputs)

    @property
    def is_siso(self) -> bool:
        return self.m == self.p == 1

    def signal(self, name: str) -> Signal:
        try:
            return _BY_NAME[name]
        except KeyError:
            raise ConfigError(f"signal {name!r}: the signals are {', '.join(_BY_NAME)}") from None

    def elements(self, name: str) -> tuple[str, ...]:
        """The element names of signal ``name``: the outputs or the inputs."""
        return self.outputs if self.signal(name).of_outputs else self.inputs

    def width(self, name: str) -> int:
        return len(self.elements(name))

    def columns(self, name: str) -> tuple[str, ...]:
        """Signal ``name``'s log columns: ``(name,)`` for a SISO plant, else ``name[element]``
        for each element."""
        if self.is_siso:
            return (name,)
        return tuple(self.column(name, element) for element in self.elements(name))

    def column(self, name: str, element: str | None) -> str:
        """The log column of signal ``name``'s ``element`` (an output's or an input's name):
        ``name`` itself for a SISO plant, else ``name[element]``."""
        return name if self.is_siso else f"{name}[{element}]"

    def rows(self, name: str) -> slice:
        """Where signal ``name`` (one of :data:`LOGGED`) lies along the kernel output's row
        axis."""
        start = 0
        for signal in LOGGED:
            width = self.width(signal.name)
            if signal.name == name:
                return slice(start, start + width)
            start += width
        raise ConfigError(f"signal {name!r}: the logged signals are {', '.join(self.logged)}")

    @property
    def logged(self) -> tuple[str, ...]:
        """The names of the logged signals (:data:`LOGGED`), in row order."""
        return tuple(signal.name for signal in LOGGED)

    @property
    def n_rows(self) -> int:
        """The kernel output's row count: ``2 p + 4 m``."""
        return sum(self.width(signal.name) for signal in LOGGED)

    @property
    def row_columns(self) -> tuple[str, ...]:
        """The log column of each row of the kernel's output, in row order."""
        return tuple(c for signal in LOGGED for c in self.columns(signal.name))

    @property
    def reference_columns(self) -> tuple[str, ...]:
        return self.columns(REFERENCE.name)

    @property
    def log_columns(self) -> tuple[str, ...]:
        """The log's columns: ``seed``, ``k``, ``t``, the reference, then the rows."""
        return ("seed", "k", "t", *self.reference_columns, *self.row_columns)

    def log_schema(self) -> pa.Schema:
        """The log's Parquet schema (the controller's columns; recorded variables come after,
        :func:`esn_fmu.logs.log_schema`)."""
        return pa.schema(
            [pa.field("seed", pa.int64()), pa.field("k", pa.int64())]
            + [pa.field(c, pa.float64()) for c in self.log_columns[2:]]
        )

    def expand(self, columns: Sequence[str]) -> list[str]:
        """``columns`` with each signal's name replaced by all its columns (``y`` -> ``y[h1]``,
        ``y[h2]``); other names (an element's column, ``seed``, a recorded variable) are kept."""
        out: list[str] = []
        for column in columns:
            out.extend(self.columns(column) if column in _BY_NAME else (column,))
        return list(dict.fromkeys(out))

    def row_maps(
        self,
        input_maps: Sequence[tuple[float, float]],
        output_maps: Sequence[tuple[float, float]],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per row of the kernel's output, how it turns into plant units, given each input's
        ``(scale, offset)`` (m of them) and each output's (p): ``(role code, scale, offset)``
        arrays of ``n_rows``, role codes indexing :data:`ROLES`."""
        if len(input_maps) != self.m or len(output_maps) != self.p:
            raise ConfigError(
                f"{len(input_maps)} input and {len(output_maps)} output maps for a plant with "
                f"{self.m} inputs and {self.p} outputs"
            )
        role, scale, offset = [], [], []
        for signal in LOGGED:
            maps = output_maps if signal.of_outputs else input_maps
            for s, o in maps:
                role.append(ROLES.index(signal.role))
                scale.append(s)
                offset.append(o)
        return np.array(role), np.array(scale, dtype=float), np.array(offset, dtype=float)

    def check_loop(self, reference: np.ndarray, controller: Any = None) -> None:
        """Refuse a loop the controller cannot close on this plant, before a step is taken: a
        P-D law that can act on the outputs (as many inputs as outputs, which a pairing pairs, or
        a gain matrix of the plant's shape; ``controller`` a
        :class:`esn_fmu.config.ControllerConfig`, ``None`` the default), and a reference of one
        row per output (``reference``'s samples, ``(rows, steps)``,
        :func:`esn_fmu.references.checked_values`)."""
        if controller is None or getattr(controller, "gain_p", None) is None:
            if self.m != self.p:
                raise ConfigError(
                    f"the plant has {self.m} input(s) ({', '.join(self.inputs)}) and {self.p} "
                    f"output(s) ({', '.join(self.outputs)}): a pairing needs as many of each; "
                    f"give a gain matrix of {self.m} x {self.p} instead (gain_p, --gain-p "
                    "'ROW;ROW', a row of gains per input, docs/mimo.md)"
                )
        if controller is not None:
            self.feedback_gains(controller)
        rows = reference.shape[0]
        if rows != self.p:
            raise ConfigError(
                f"the reference gives {rows} output(s), the plant has {self.p} "
                f"({', '.join(self.outputs)}): give one level per output, e.g. "
                "Step(level=(...)) or --step-level a,b"
            )

    def feedback_gains(self, controller: Any) -> tuple[np.ndarray, np.ndarray] | None:
        """The P-D law's ``(G_P, G_D)``, each ``(m, p)`` (:class:`esn_fmu.state.Fixed`), from a
        :class:`esn_fmu.config.ControllerConfig`'s ``gain_p``/``gain_d`` or its ``pairing``;
        ``None`` for one input and one output (the paper's law, ``G = 1``)."""
        gain_p, gain_d = controller.gain_p, controller.gain_d
        if gain_p is None:
            if self.is_siso:
                return None
            G = self.pairing_matrix(controller.pairing)
            return G, G
        if self.is_siso:
            raise ConfigError(
                "gain_p: a gain matrix is for a plant with several inputs or outputs; this one "
                "has one of each (set k_p and k_d)"
            )
        G_p = np.array(gain_p, dtype=np.float64)
        G_d = G_p if gain_d is None else np.array(gain_d, dtype=np.float64)
        if G_p.shape != (self.m, self.p):
            raise ConfigError(
                f"gain_p is {G_p.shape[0]} x {G_p.shape[1]}: the plant has {self.m} input(s) "
                f"({', '.join(self.inputs)}) and {self.p} output(s) "
                f"({', '.join(self.outputs)}), give {self.m} row(s) of {self.p} gain(s)"
            )
        return G_p, G_d

    def pairing_matrix(self, pairing: Sequence[int] | None) -> np.ndarray:
        """The P-D law's ``(m, p)`` matrix: input ``i`` acts on output ``pairing[i]`` (each input
        on the output of its own index when ``None``)."""
        pairing = tuple(range(self.m)) if pairing is None else tuple(pairing)
        if len(pairing) != self.m or max(pairing) >= self.p or len(set(pairing)) != self.m:
            raise ConfigError(
                f"pairing={pairing!r}: give each of the {self.m} inputs "
                f"({', '.join(self.inputs)}) one of the {self.p} outputs "
                f"({', '.join(self.outputs)}) by index, each once"
            )
        G = np.zeros((self.m, self.p))
        G[np.arange(self.m), pairing] = 1.0
        return G

    def by_column(self, out: np.ndarray) -> dict[str, np.ndarray]:
        """The kernel's output ``(n_seeds, n_rows, steps)`` as one view ``(n_seeds, steps)`` per
        log column."""
        if out.shape[1] != self.n_rows:
            raise ValueError(f"{out.shape[1]} rows for a layout of {self.n_rows}")
        return {column: out[:, j] for j, column in enumerate(self.row_columns)}

    def record(self) -> dict[str, list[str]]:
        """What ``run.json`` records (:meth:`of_record` reads it back)."""
        return {"inputs": list(self.inputs), "outputs": list(self.outputs)}

    @classmethod
    def of_record(cls, record: Mapping[str, Any] | None) -> "SignalLayout":
        """The layout ``run.json`` recorded; a run without one (or from before layouts were
        recorded) is SISO."""
        if not record:
            return SISO
        return cls(tuple(record["inputs"]), tuple(record["outputs"]))


SISO = SignalLayout()
"""One input ``u``, one output ``y``: the paper's plant, and every plant that does not say
otherwise."""

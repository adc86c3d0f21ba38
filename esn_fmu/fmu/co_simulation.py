"""Co-simulation stepping: one ``doStep(t_k, h)`` per instance and sample, from Python
(:func:`step_instances`) or from compiled code (:class:`CompiledBlocks`, what
:meth:`esn_fmu.fmu.FmuPlant.compiled_step` hands the run: the same calls through the FMU's
function pointers, :func:`esn_fmu.fmu.compiled.co_simulation_block`)."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..errors import FMUError
from ._binding import Binding, status_name
from .compiled import FMU_LOCK, Calls, Clock, Port, Records
from .ports import Port as Variables
from .records import NumericRecords

__all__ = ["CompiledBlocks", "step_instances"]


def step_instances(
    binding: Binding,
    inputs: Variables,
    instances: list[Any],
    u: np.ndarray,
    t: float,
    h: float,
    fail: Callable[[str, int], FMUError],
) -> None:
    """Set every instance's inputs (row ``u[i]``, the FMU's units) and advance it from ``t`` by
    ``h``."""
    do_step = binding.do_step
    for i, inst in enumerate(instances):
        status = inputs.write(inst.comp, np.atleast_1d(u[i]).tolist())
        if status > 1:
            raise fail(f"setting the input returned {status_name(status)}", inst.seed)
        status = do_step(inst.comp, t, h)
        if status > 1:
            raise fail(f"doStep returned {status_name(status)}", inst.seed)


def _port(variables: Variables, maps: tuple[np.ndarray, np.ndarray]) -> Port:
    """A slice's own copy of a role's variables and each element's map."""
    return Port(
        np.array(list(variables.vr), dtype=np.uint32),
        np.array(list(variables.buffer), dtype=np.float64),
        np.array(variables.index, dtype=np.int64),
        variables.kind == "Float32",
        *maps,
    )


class CompiledBlocks:
    """What :func:`~esn_fmu.fmu.compiled.co_simulation_block` takes for the instances ``comps``
    of ``binding``'s FMU: its calls, the inputs and outputs with their maps (``maps``: each
    role's scale and offset arrays, one value per element), the numeric recorded variables
    with their raw rows over the block, and the clock ``t_k = t0 + k h``."""

    def __init__(
        self,
        binding: Binding,
        ports: tuple[Variables, Variables],
        maps: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
        comps: np.ndarray,
        records: NumericRecords,
        clock: tuple[float, float],
    ) -> None:
        inp, out = ports
        version, fns = binding.compiled_calls(inp.kind, out.kind)
        self.version, self.fns = version, np.array(fns, dtype=np.int64)
        self.ports, self.maps, self.comps = ports, maps, comps
        self.records, self.clock = records, Clock(float(clock[0]), float(clock[1]))
        self.raw = np.zeros((len(comps), records.nbytes, 1), dtype=np.uint8)
        """The block's raw recorded rows; column 0: the values before its first step."""

    def start(self, n: int, last: np.ndarray) -> None:
        """Before a block of ``n`` steps, from the recorded rows ``last`` of the step before."""
        self.raw = np.empty((len(self.comps), self.records.nbytes, n + 1), dtype=np.uint8)
        if self.records.groups:
            self.raw[:, :, 0] = last

    def args(self, seeds: slice) -> tuple:
        """Each slice's own buffers: slices run in threads at once."""
        fns_r, vrs_r, vr_at, n_values, buf, buf_at, picks = self.records.arrays
        return (
            Calls(
                self.version,
                self.fns,
                self.comps[seeds],
                np.zeros(3, dtype=np.int8),
                np.zeros(1),
                FMU_LOCK,
            ),
            _port(self.ports[0], self.maps[0]),
            _port(self.ports[1], self.maps[1]),
            Records(fns_r, vrs_r, vr_at, n_values, buf.copy(), buf_at, picks),
            self.raw[seeds],
            self.clock,
        )

    def recorded(self, done: int) -> dict[str, np.ndarray]:
        """The recorded variables at the block's first ``done`` steps (before each step, like
        ``y``)."""
        return self.records.columns(self.raw[:, :, :done]) if self.records.groups else {}

    def after(self, n: int) -> np.ndarray:
        """The recorded rows after the block's ``n`` steps."""
        return self.raw[:, :, n].copy()

"""Co-simulation stepping: one ``doStep(t_k, h)`` per instance and sample, from Python
(:func:`step_instances`) or from compiled code (:class:`CompiledBlocks`, what
:meth:`esn_fmu.fmu.FmuPlant.compiled_step` hands the run: the same calls through the FMU's
function pointers, :func:`esn_fmu.fmu.compiled.co_simulation_block`)."""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from ..errors import FMUError
from ._binding import Binding, status_name
from .compiled import FAILED_CALL, FMU_LOCK, Calls, Clock, Port, Records, co_simulation_block
from .ports import Port as Variables
from .ports import output_problem
from ..protocol import CompiledStep
from .records import NumericRecords, RecordedVariables

__all__ = ["CompiledBlocks", "compiled_co_simulation", "step_instances"]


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
        status = inputs.write(inst.comp, u[i].tolist())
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
    role's scale and offset, a number or one per element), the numeric recorded variables
    with their raw rows over the block, and the clock ``t_k = t0 + k h``."""

    def __init__(
        self,
        binding: Binding,
        ports: tuple[Variables, Variables],
        maps: tuple[tuple[Any, Any], tuple[Any, Any]],
        comps: np.ndarray,
        records: NumericRecords,
        clock: tuple[float, float],
    ) -> None:
        inp, out = ports
        maps = tuple(
            tuple(
                np.broadcast_to(np.asarray(v, dtype=np.float64), (len(port.index),)).copy()
                for v in pair
            )
            for pair, port in zip(maps, ports)
        )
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

    def error(
        self,
        k: int,
        code: int,
        status: int,
        y: float,
        seed: int,
        fail_at: Callable[[int, str, int], FMUError],
    ) -> FMUError:
        """The error of a block's failed step ``k`` of ``seed`` (``code``, ``status`` and ``y``
        as the block reports them), named as :meth:`~esn_fmu.fmu.FmuPlant.step` names its
        failures: a call at step ``k``, what is read after it at step ``k + 1``."""
        at, out = (k + 1 if code >= 3 else k), self.ports[1]
        if code == 4:  # the status is the output's element
            return fail_at(at, output_problem(out.mapped[status].name, y), seed)
        if code == 5:
            group = self.records.groups[int(y)]
            return group.failure(status, seed, lambda what, s: fail_at(at, what, s))
        names = ", ".join(repr(m.name) for m in out.mapped)
        what = FAILED_CALL[code] + (f" {names}" if code == 3 else "")
        return fail_at(at, f"{what} returned {status_name(status)}", seed)


def compiled_co_simulation(
    binding: Binding,
    ports: tuple[Variables, Variables],
    maps: tuple[tuple[Any, Any], tuple[Any, Any]],
    instances: list[Any],
    records: RecordedVariables,
    clock: tuple[float, float],
    advance: Callable[[int], None],
    fail_at: Callable[[int, str, int], FMUError],
) -> CompiledStep:
    """The plant's :class:`~esn_fmu.protocol.CompiledStep` over ``instances``: the block loop,
    each slice's arguments (:class:`CompiledBlocks`), ``advance(n)`` told the steps done (the
    recorded values kept from the block's last), and a failure named by ``fail_at``."""
    seeds = [inst.seed for inst in instances]
    comps = np.array([inst.comp or 0 for inst in instances], dtype=np.int64)
    blocks = CompiledBlocks(binding, ports, maps, comps, records.numeric, clock)

    def advanced(n: int) -> None:
        advance(n)
        if records.numeric.groups:  # the values at the last communication point
            records.keep(blocks.after(n))

    def failure(k: int, i: int, code: int, status: int, y: float) -> Exception:
        return blocks.error(k, code, status, y, seeds[i], fail_at)

    def start(n: int) -> None:
        blocks.start(n, records.raw)

    return CompiledStep(co_simulation_block, blocks.args, advanced, failure, start, blocks.recorded)

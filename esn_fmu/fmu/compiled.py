"""FMU co-simulation at compiled speed: no Python frame per FMI call.

:func:`co_simulation_block` runs a block of closed-loop steps in one compiled loop for a slice of
the seeds: per step, the slice's controllers (:func:`esn_fmu.kernel.controller_step`), then its
FMU instances in turn.  Slices run in threads (:func:`esn_fmu.kernel.over_seeds`), and every FMU
call is made holding one lock per process (:data:`FMU_LOCK`): the FMI standard lets an importer
call different instances in parallel only from different processes, and calls of one instance
from several threads when the importer rules out races.  So no two FMU calls ever overlap, while
one thread's controllers run beside another thread's FMU calls (the controller is most of a
step).  Each instance sees its calls in the order the Python path makes them.

One instance's step (:func:`co_simulation_step`) sets the input, calls ``doStep`` and gets the
output through the FMU's own C functions, called by address (:func:`call_c`, resolved once per
run by the binding module of its FMI version), with the status checks, the unit maps and the
times of :meth:`esn_fmu.fmu.FmuPlant.step`, so the two paths give the same bits.

Everything the loop takes is a number or an array (the functions' addresses included), so it
is compiled once per machine and cached, for every FMU and FMI version.
"""

from __future__ import annotations

import ctypes
import platform
from typing import Any, NamedTuple

import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from ..scaling import LARGEST_VALUE

from ..kernel import controller_step_batch

__all__ = [
    "Calls",
    "Clock",
    "Port",
    "Records",
    "call_c",
    "co_simulation_step",
    "co_simulation_block",
    "system_block",
    "Wiring",
    "address_of",
    "FAILED_CALL",
    "FMU_LOCK",
]

FAILED_CALL = {1: "setting the input", 2: "doStep", 3: "reading the output"}
"""What a failure ``code`` names; code 4 is an output that is not a number esn-fmu takes
(:func:`esn_fmu.fmu.ports.output_problem`), 5 reading recorded variables."""


FMU_LOCK = np.zeros(1, dtype=np.int64)
"""The process's lock around the FMU calls of the compiled loops: 1 while a thread holds it."""

_SPIN_HINT = platform.machine() in ("x86_64", "AMD64")
"""Whether a spin-wait loop tells the CPU so (x86's ``pause``: the other hardware thread of the
core runs)."""


@intrinsic
def _exchange(typingctx, lock, value):
    """Atomically store ``value`` in ``lock[0]`` (an int64 array) and return what it held
    (acquire-release)."""
    if not (
        isinstance(lock, types.Array)
        and lock.dtype == types.int64
        and isinstance(value, types.Integer)
    ):
        return None

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        new = context.cast(builder, args[1], signature.args[1], types.int64)
        return builder.atomic_rmw("xchg", data, new, "acq_rel")

    return types.int64(lock, value), codegen


@intrinsic
def _peek(typingctx, lock):
    """``lock[0]``, read atomically (what a waiting thread spins on without writing)."""
    if not (isinstance(lock, types.Array) and lock.dtype == types.int64):
        return None

    def codegen(context, builder, signature, args):
        data = context.make_array(signature.args[0])(context, builder, args[0]).data
        value = builder.load_atomic(data, "acquire", 8)
        if _SPIN_HINT:
            pause = builder.module.declare_intrinsic(
                "llvm.x86.sse2.pause", (), llvm_ir.FunctionType(llvm_ir.VoidType(), [])
            )
            builder.call(pause, [])
        return value

    return types.int64(lock), codegen


@njit(cache=True, nogil=True, forceinline=True)
def _acquire(lock):
    while _exchange(lock, 1) != 0:
        while _peek(lock) != 0:
            pass


@njit(cache=True, nogil=True, forceinline=True)
def _release(lock):
    _exchange(lock, 0)


def address_of(fn: Any) -> int:
    """The address of a ctypes function (what :func:`call_c` calls)."""
    return int(ctypes.cast(fn, ctypes.c_void_p).value)


@intrinsic
def call_c(typingctx, address, args):
    """Call the C function at ``address`` with the tuple ``args``; it returns a 32-bit status.

    Each argument is passed as its own machine type: integers (and pointers, as ``intp`` addresses)
    in integer registers, floats as doubles, which is the C calling convention of ``void*``/``T*``,
    ``size_t``, ``int``, ``char``/``bool`` (``int8``) and ``double`` parameters on the 64-bit
    platforms FMUs ship binaries for.
    """
    if not (isinstance(address, types.Integer) and isinstance(args, types.BaseTuple)):
        return None

    def codegen(context, builder, signature, llargs):
        addr, tup = llargs
        values = cgutils.unpack_tuple(builder, tup, len(args))
        fnty = llvm_ir.FunctionType(
            llvm_ir.IntType(32), [context.get_value_type(t) for t in args.types]
        )
        fn = builder.inttoptr(addr, fnty.as_pointer())
        return builder.call(fn, values)

    return types.int32(address, args), codegen


@njit(cache=True, nogil=True, forceinline=True)
def _values(version, fn, comp, vr, buf, single, reading):
    """Set (``reading`` false) or get the values of the variables ``vr`` through ``buf`` (float64,
    the variables' values one after the other; an FMI 3 ``Float32``, ``single``, through a float32
    copy, as the Python path's ``c_float`` buffer) with one call; the FMI status."""
    n_vr = np.uint64(vr.size)
    if version != 3:
        return call_c(fn, (comp, vr.ctypes.data, n_vr, buf.ctypes.data))
    if not single:
        return call_c(fn, (comp, vr.ctypes.data, n_vr, buf.ctypes.data, np.uint64(buf.size)))
    b32 = buf.astype(np.float32)
    status = call_c(fn, (comp, vr.ctypes.data, n_vr, b32.ctypes.data, np.uint64(b32.size)))
    if reading:
        for j in range(
            b32.size
        ):  # a loop, not buf[:] = b32: numba's shape-checked copy adds seconds to the compile
            buf[j] = b32[j]
    return status


@njit(cache=True, nogil=True)
def read_records(version, fns, vrs, vr_at, n_values, buf, buf_at, picks, comp, into):
    """Read one instance's recorded variables: one get call per group of one type (``fns[g]`` on
    the value references ``vrs[vr_at[g]:vr_at[g + 1]]`` into ``buf`` from byte ``buf_at[g]``),
    then each recorded value's bytes into ``into`` (``picks``: rows of source byte, length,
    destination byte).  ``(failing group or -1, its status)``; after a failure nothing more is
    read or copied."""
    for g in range(fns.size):
        n_vr = np.uint64(vr_at[g + 1] - vr_at[g])
        vr, data = vrs[vr_at[g] :].ctypes.data, buf[buf_at[g] :].ctypes.data
        if version == 3:
            status = call_c(fns[g], (comp, vr, n_vr, data, np.uint64(n_values[g])))
        else:
            status = call_c(fns[g], (comp, vr, n_vr, data))
        if status > 1:
            return g, status
    for p in range(picks.shape[0]):
        source, length, target = picks[p, 0], picks[p, 1], picks[p, 2]
        for b in range(length):
            into[target + b] = buf[source + b]
    return -1, 0


@njit(cache=True, nogil=True)
def read_records_all(version, fns, vrs, vr_at, n_values, buf, buf_at, picks, comps, into):
    """:func:`read_records` for every instance (row ``i`` of ``into``); ``(failing instance or
    -1, group, status)``."""
    for i in range(comps.size):
        g, status = read_records(
            version, fns, vrs, vr_at, n_values, buf, buf_at, picks, comps[i], into[i]
        )
        if g >= 0:
            return i, g, status
    return -1, -1, 0


class Calls(NamedTuple):
    """The FMU functions a slice of instances is stepped through."""

    version: int
    """The FMI version (1, 2, 3)."""
    fns: np.ndarray
    """The addresses (int64) of the input's setter, ``doStep`` and the output's getter."""
    comps: np.ndarray
    """Each seed's instance (int64 handles)."""
    flags: np.ndarray
    """FMI 3 ``doStep``'s three boolean results (int8, 3)."""
    last_time: np.ndarray
    """FMI 3 ``doStep``'s last successful time (float64, 1)."""
    lock: np.ndarray
    """:data:`FMU_LOCK`."""


class Port(NamedTuple):
    """The FMU variables of one role (the plant's inputs or its outputs), set or got with one call,
    and the affine map of each element between the FMU's units and the controller's."""

    vr: np.ndarray
    """The value references (uint32) the calls pass, each variable once."""
    buf: np.ndarray
    """The values the calls pass (float64; the variables' values one after the other, an FMI 3
    array variable whole)."""
    at: np.ndarray
    """Each element's index in ``buf`` (int64)."""
    single: bool
    """The variables are FMI 3 ``Float32`` (passed through a float32 copy)."""
    scale: np.ndarray
    """Each element's scale (float64): an input is ``scale ū + offset`` in the FMU's units, an
    output ``scale y_fmu + offset`` in the controller's."""
    offset: np.ndarray


class Records(NamedTuple):
    """:func:`read_records`' arrays but the instance and ``into``: one get call per group of one
    type, then each recorded value's bytes."""

    fns: np.ndarray
    vrs: np.ndarray
    vr_at: np.ndarray
    n_values: np.ndarray
    buf: np.ndarray
    buf_at: np.ndarray
    picks: np.ndarray


class Clock(NamedTuple):
    """Communication times ``t_k = t0 + k h`` (what :meth:`esn_fmu.fmu.FmuPlant.step`
    computes)."""

    t0: float
    h: float


@njit(cache=True, nogil=True)
def co_simulation_step(calls, comp, inputs, outputs, u, t, h):
    """One instance's step: set its inputs to ``u`` (one value per element, in the FMU's units),
    ``doStep(t, h)``, get its outputs into ``outputs.buf``; ``(code, status)``.

    ``calls`` (:class:`Calls`) has the functions for this FMI version; ``inputs``, ``outputs``
    (:class:`Port`) the variables; an FMI 3 array is written and read whole.
    """
    version, fns = calls.version, calls.fns
    flags = calls.flags
    for j in range(inputs.at.size):
        inputs.buf[inputs.at[j]] = u[j]
    status = _values(version, fns[0], comp, inputs.vr, inputs.buf, inputs.single, False)
    if status > 1:
        return 1, status
    if version == 3:
        status = call_c(
            fns[1],
            (
                comp,
                t,
                h,
                np.int8(1),
                flags[0:].ctypes.data,
                flags[1:].ctypes.data,
                flags[2:].ctypes.data,
                calls.last_time.ctypes.data,
            ),
        )
        if status <= 1 and flags[1] != 0:  # a request to terminate ends the run, as in Python
            status = 3
    elif version == 2:
        status = call_c(fns[1], (comp, t, h, np.int32(1)))
    else:
        status = call_c(fns[1], (comp, t, h, np.int8(1)))
    if status > 1:
        return 2, status
    status = _values(version, fns[2], comp, outputs.vr, outputs.buf, outputs.single, True)
    if status > 1:
        return 3, status
    return 0, 0


@njit(cache=True, nogil=True)
def co_simulation_block(
    k0,
    n_block,
    law,
    leak,
    y,
    y_ref,
    noise,
    u_given,
    controller,
    out,
    calls,
    inputs,
    outputs,
    records,
    recorded,
    clock,
    u_rest,
    step_counter,
    failure,
):
    """``n_block`` closed-loop steps from ``k0`` for the seeds it is given: their controllers
    (``controller``: the four groups of :meth:`esn_fmu.state.ControllerState.groups`), then their
    FMU instances (:class:`Calls`), holding ``calls.lock`` (:data:`FMU_LOCK`) for the instances'
    calls.

    After each step the instance's recorded variables (:class:`Records`) are read into
    ``recorded[i, :, kk + 1]`` (raw bytes; column 0 holds them before the block), a failing read
    being code 5 with the group's index as ``failure``'s output.

    Each input is mapped by ``inputs`` (a diverged seed's instance gets the rest inputs
    ``u_rest``), each output by ``outputs`` (:class:`Port`), the times are ``clock``'s
    (:class:`Clock`), as :meth:`esn_fmu.fmu.FmuPlant.step` computes them; ``step_counter[0]`` holds
    the step being taken.  Returns the steps completed; on a failure ``failure`` holds ``(block
    step, seed index, code, status, output)`` (an output that is not a number, code 4: the output's
    element as the status) and that step's row of ``out`` is written, as the stepper does.
    """
    fixed, learned, hist, scratch = controller
    lock, comps = calls.lock, calls.comps
    t0, h = clock.t0, clock.h
    n, m, p = y.shape[0], inputs.at.size, outputs.at.size
    u_bar = np.empty((n, m))
    u_fmu = np.empty(m)
    for kk in range(n_block):
        k = k0 + kk
        controller_step_batch(
            k, kk, law, leak, y, y_ref, noise, u_given, fixed, learned, hist, scratch, out, u_bar
        )
        step_counter[0] = k
        t = t0 + k * h
        step = (t0 + (k + 1) * h) - t
        _acquire(lock)
        for i in range(n):
            applied = u_bar[i] if hist.diverged_at[i] < 0 else u_rest
            for j in range(m):
                u_fmu[j] = inputs.scale[j] * applied[j] + inputs.offset[j]
            code, status = co_simulation_step(calls, comps[i], inputs, outputs, u_fmu, t, step)
            y_next = 0.0
            if code == 0:
                for j in range(p):
                    y_next = outputs.scale[j] * outputs.buf[outputs.at[j]] + outputs.offset[j]
                    if not abs(y_next) <= LARGEST_VALUE:  # NaN, inf or beyond 1e100
                        code, status = 4, j
                        break
            if code != 0:
                _release(lock)
                failure[0], failure[1], failure[2], failure[3], failure[4] = (
                    kk,
                    i,
                    code,
                    status,
                    y_next,
                )
                return kk + 1
            if records.fns.size:
                g, status = read_records(
                    calls.version,
                    records.fns,
                    records.vrs,
                    records.vr_at,
                    records.n_values,
                    records.buf,
                    records.buf_at,
                    records.picks,
                    comps[i],
                    recorded[i, :, kk + 1],
                )
                if g >= 0:
                    _release(lock)
                    failure[0], failure[1], failure[2], failure[3], failure[4] = kk, i, 5, status, g
                    return kk + 1
            for j in range(p):
                y[i, j] = outputs.scale[j] * outputs.buf[outputs.at[j]] + outputs.offset[j]
        _release(lock)
    return n_block


class Wiring(NamedTuple):
    """How an SSP system's values flow (:mod:`esn_fmu.fmu.system`), for :func:`system_block`.

    ``inputs[c, j]`` is component ``c``'s input ``j``: ``(source, index, factor, offset)``,
    source -2 unconnected (its start value ``starts[c, j]``), -1 the system's input ``index``,
    else the component at that position in the stepping order, its output ``index``; the value
    is ``factor * source + offset``.  ``outputs[j]`` is the system's output ``j`` the same way
    (a component's output).  ``u_scale``/``u_offset`` map ``ū`` to the system's inputs,
    ``y_scale``/``y_offset`` the system's outputs to ``y``.  ``jacobi``: FMPy's master (every
    connection carries the value of the step before; ``u_last`` the system's input then)."""

    inputs: np.ndarray
    starts: np.ndarray
    outputs: np.ndarray
    u_scale: np.ndarray
    u_offset: np.ndarray
    y_scale: np.ndarray
    y_offset: np.ndarray
    jacobi: bool


@njit(cache=True, nogil=True)
def system_block(
    k0,
    n_block,
    law,
    leak,
    y,
    y_ref,
    noise,
    u_given,
    controller,
    out,
    calls,
    inputs,
    outputs,
    wiring,
    held,
    u_last,
    clock,
    u_rest,
    step_counter,
    failure,
):
    """:func:`co_simulation_block` for a system of co-simulation FMUs: per step the slice's
    controllers, then per seed its components in stepping order, each taking its inputs as
    ``wiring`` (:class:`Wiring`) routes them from the system's input and the outputs ``held``
    (``(n, components, outputs)``: each component's outputs after its last step; Gauss-Seidel
    reads them as updated within the step, Jacobi as they were before it).  ``calls``,
    ``inputs``, ``outputs``: one :class:`Calls` and two :class:`Port` per component (a
    component's maps are the identity: it steps in its own units).  On a failure ``failure``
    holds ``(block step, seed index, code, status, output)``; for codes 1 to 3 the output is
    the failing component's position."""
    fixed, learned, hist, scratch = controller
    lock = calls[0].lock
    t0, h = clock.t0, clock.h
    n, m, p = y.shape[0], wiring.u_scale.size, wiring.y_scale.size
    n_comp, width = held.shape[1], held.shape[2]
    u_bar = np.empty((n, m))
    u_sys = np.empty(m)
    u_c = np.empty(max(wiring.inputs.shape[1], 1))
    before = np.empty((n_comp, width))
    for kk in range(n_block):
        k = k0 + kk
        controller_step_batch(
            k, kk, law, leak, y, y_ref, noise, u_given, fixed, learned, hist, scratch, out, u_bar
        )
        step_counter[0] = k
        t = t0 + k * h
        step = (t0 + (k + 1) * h) - t
        _acquire(lock)
        for i in range(n):
            applied = u_bar[i] if hist.diverged_at[i] < 0 else u_rest
            for j in range(m):
                u_sys[j] = wiring.u_scale[j] * applied[j] + wiring.u_offset[j]
            if wiring.jacobi:
                for c in range(n_comp):
                    for j in range(width):
                        before[c, j] = held[i, c, j]
            for c in range(n_comp):
                inp, outp = inputs[c], outputs[c]
                for j in range(inp.at.size):
                    source, index = int(wiring.inputs[c, j, 0]), int(wiring.inputs[c, j, 1])
                    factor, offset = wiring.inputs[c, j, 2], wiring.inputs[c, j, 3]
                    if source == -2:
                        u_c[j] = wiring.starts[c, j]
                    elif source == -1:
                        value = u_last[i, index] if wiring.jacobi else u_sys[index]
                        u_c[j] = factor * value + offset
                    else:
                        value = before[source, index] if wiring.jacobi else held[i, source, index]
                        u_c[j] = factor * value + offset
                code, status = co_simulation_step(
                    calls[c], calls[c].comps[i], inp, outp, u_c, t, step
                )
                if code != 0:
                    _release(lock)
                    failure[0], failure[1], failure[2], failure[3], failure[4] = (
                        kk,
                        i,
                        code,
                        status,
                        c,
                    )
                    return kk + 1
                for j in range(outp.at.size):
                    held[i, c, j] = outp.buf[outp.at[j]]
            if wiring.jacobi:
                for j in range(m):
                    u_last[i, j] = u_sys[j]
            for j in range(p):
                source, index = int(wiring.outputs[j, 0]), int(wiring.outputs[j, 1])
                raw = wiring.outputs[j, 2] * held[i, source, index] + wiring.outputs[j, 3]
                y_next = wiring.y_scale[j] * raw + wiring.y_offset[j]
                if not abs(y_next) <= LARGEST_VALUE:  # NaN, inf or beyond 1e100
                    _release(lock)
                    failure[0], failure[1], failure[2], failure[3], failure[4] = (
                        kk,
                        i,
                        4,
                        j,
                        y_next,
                    )
                    return kk + 1
                y[i, j] = y_next
        _release(lock)
    return n_block

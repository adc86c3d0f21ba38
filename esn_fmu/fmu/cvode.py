"""CVode for a model-exchange FMU with compiled callbacks: no Python frame per solver call.

:class:`CompiledCVode` is fmpy's :class:`fmpy.sundials.CVodeSolver` (the same SUNDIALS library, the
same settings, the same ``step``/``reset`` and the same calls in the same order), except that
CVode's right-hand side and root function are C callbacks compiled with ``numba.cfunc``: they call
the FMU's ``SetTime``, ``SetContinuousStates``, ``GetDerivatives`` and ``GetEventIndicators`` by
address, with the instance and the addresses read from CVode's ``user_data`` (one small int64 table
per instance).  So the dozens of right-hand sides and root evaluations CVode asks for per
communication step cost what the FMU's own functions cost.  The solver's step and reset (fmpy's,
around the CVode call) are compiled too (:func:`solver_step`, :func:`solver_reset`): the event
algorithm (:mod:`esn_fmu.fmu.events`) calls them from compiled code, and :meth:`CompiledCVode.step`
/ :meth:`CompiledCVode.reset` from Python.

A failing FMU call inside a callback is recorded in the table (which call, its status) and every
later callback returns at once, as the Python callbacks did; the solver hands the error to
``record`` after each CVode call, so a failing FMU gives the same message as before.  The callbacks
take no Python-object argument, so they are compiled once per machine and cached.
"""

from __future__ import annotations

import ctypes
from typing import Any, Callable

import fmpy.sundials as sundials  # this module is imported only for a model-exchange plant
from fmpy.sundials import (
    CV_BDF,
    CVodeCreate,
    CVodeInit,
    CVodeRootInit,
    CVodeSetLinearSolver,
    CVodeSetMaxNumSteps,
    CVodeSetMaxStep,
    CVodeSetNoInactiveRootWarn,
    CVodeSVtolerances,
    CVRhsFn,
    CVRootFn,
    N_VNew_Serial,
    NV_DATA_S,
    SUNContext,
    SUNContext_Create,
    SUNContext_PushErrHandler,
    SUNDenseMatrix,
    SUNErrHandlerFn,
    SUNLinSol_Dense,
    SUN_COMM_NULL,
    _assert_cv_success,
)
import numpy as np
from llvmlite import ir as llvm_ir
from numba import cfunc, njit, types
from numba.extending import intrinsic

from ..errors import FMUError
from ._binding import status_name
from .compiled import address_of, call_c

__all__ = ["CompiledCVode", "CALLBACK_CALLS", "SOLVER_CALLS", "solver_step", "solver_reset"]

# the table behind user_data: the instance, the four functions, the sizes, the data offset, the
# error, how
# often CVode called each callback, and what the solver's step and reset take (solver_step,
# solver_reset):
# CVode's memory, the state vector, the addresses of its data and of the absolute tolerances' data,
# the FMU's
# get_x and get_nominals, CVode and CVodeReInit, CVode's NORMAL task code
(
    COMP,
    SET_TIME,
    SET_X,
    GET_DX,
    GET_Z,
    NX,
    NZ,
    DISCRETE,
    DATA_AT,
    FAILED,
    STATUS,
    RHS_CALLS,
    ROOT_CALLS,
    MEM,
    VEC_X,
    DATA_X,
    DATA_ABSTOL,
    GET_X,
    GET_NOMINALS,
    CVODE,
    REINIT,
    NORMAL,
) = range(22)
TABLE = 22

CALLBACK_CALLS = {1: "set_time", 2: "set_x", 3: "get_dx", 4: "get_z"}
"""The solver callback (fmpy's name) a failure code in the table names."""


def _loader(kind: Any, result: Any, doc: str) -> Any:
    """An intrinsic reading the value of LLVM type ``kind`` at an address, as the numba type
    ``result`` (an integer narrower than 64 bits is sign-extended)."""

    @intrinsic
    def load(typingctx, address):
        if not isinstance(address, types.Integer):
            return None

        def codegen(context, builder, signature, args):
            value = builder.load(builder.inttoptr(args[0], kind.as_pointer()))
            if isinstance(kind, llvm_ir.IntType) and kind.width < 64:
                value = builder.sext(value, llvm_ir.IntType(64))
            return value

        return result(address), codegen

    load.__doc__ = doc
    return load


_load = _loader(llvm_ir.IntType(64), types.int64, "The 64-bit integer at ``address``.")
_load_i32 = _loader(llvm_ir.IntType(32), types.int64, "The 32-bit integer at ``address``.")
_load_f64 = _loader(llvm_ir.DoubleType(), types.float64, "The double at ``address``.")


@intrinsic
def _store(typingctx, address, value):
    """Write the 64-bit integer or double ``value`` at ``address``."""
    if not isinstance(address, types.Integer) or not isinstance(
        value, (types.Integer, types.Float)
    ):
        return None

    def codegen(context, builder, signature, args):
        kind = (
            llvm_ir.DoubleType()
            if isinstance(signature.args[1], types.Float)
            else llvm_ir.IntType(64)
        )
        pointer = builder.inttoptr(args[0], kind.as_pointer())
        builder.store(args[1], pointer)
        return context.get_dummy_value()

    return types.none(address, value), codegen


_SIGNATURE = types.int32(types.float64, types.intp, types.intp, types.intp)
"""CVRhsFn and CVRootFn: ``(t, N_Vector y, N_Vector ydot | double *gout, void *user_data)``,
pointers as addresses."""


@njit(cache=True, nogil=True, forceinline=True)
def _failed(table, code, status):
    """Record that the FMU call ``code`` (:data:`CALLBACK_CALLS`) returned ``status``; 0 for
    CVode (the error is raised after the solver call, as the Python callbacks did)."""
    _store(table + 8 * STATUS, np.int64(status))
    _store(table + 8 * FAILED, np.int64(code))
    return np.int32(0)


@njit(cache=True, nogil=True, forceinline=True)
def _enter(table, t, counter):
    """What both callbacks do first: count the call, then (unless an FMU call failed before)
    ``set_time(t)``; ``(go on, the instance)``."""
    _store(table + 8 * counter, _load(table + 8 * counter) + 1)
    comp = _load(table + 8 * COMP)
    if _load(table + 8 * FAILED) != 0:
        return False, comp
    status = call_c(_load(table + 8 * SET_TIME), (comp, t))
    if status > 1:
        _failed(table, np.int64(1), status)
        return False, comp
    return True, comp


@cfunc(_SIGNATURE, cache=True, nopython=True)
def _rhs(t, y, ydot, table):
    """CVRhsFn: ``set_time(t)``, then ``set_x(y)``, ``get_dx(ydot)`` (a model without states:
    ``ydot = 0``)."""
    ok, comp = _enter(table, t, np.int64(RHS_CALLS))
    if not ok:
        return 0
    at = _load(table + 8 * DATA_AT)
    ydot_data = _load(_load(ydot) + at)
    if _load(table + 8 * DISCRETE) != 0:
        _store(ydot_data, 0.0)
        return 0
    nx = np.uint64(_load(table + 8 * NX))
    status = call_c(_load(table + 8 * SET_X), (comp, _load(_load(y) + at), nx))
    if status > 1:
        return _failed(table, np.int64(2), status)
    status = call_c(_load(table + 8 * GET_DX), (comp, ydot_data, nx))
    if status > 1:
        return _failed(table, np.int64(3), status)
    return 0


@cfunc(_SIGNATURE, cache=True, nopython=True)
def _root(t, y, gout, table):
    """CVRootFn: ``set_time(t)``, ``set_x(y)`` (if the model has states), ``get_z(gout)``."""
    ok, comp = _enter(table, t, np.int64(ROOT_CALLS))
    if not ok:
        return 0
    if _load(table + 8 * DISCRETE) == 0:
        status = call_c(
            _load(table + 8 * SET_X),
            (comp, _load(_load(y) + _load(table + 8 * DATA_AT)), np.uint64(_load(table + 8 * NX))),
        )
        if status > 1:
            return _failed(table, np.int64(2), status)
    status = call_c(_load(table + 8 * GET_Z), (comp, gout, np.uint64(_load(table + 8 * NZ))))
    if status > 1:
        return _failed(table, np.int64(4), status)
    return 0


@njit(cache=True, nogil=True, forceinline=True)
def _vector_call(table, fn, data):
    """The FMU's ``get_x``/``set_x``/``get_nominals`` (the address ``fn``) on CVode's vector data
    at ``data``; its status (a model without states: 0, not called).  (Addresses, not table
    slots: one compiled version.)"""
    if table[DISCRETE] != 0:
        return np.int32(0)
    return call_c(fn, (table[COMP], data, np.uint64(table[NX])))


@njit(cache=True, nogil=True)
def solver_step(table, target, tret, failed):
    """fmpy's ``CVodeSolver.step`` for the instance of ``table``: the FMU's states into CVode's
    vector, CVode towards ``target`` (the time reached into ``tret[0]``), the vector back into the
    FMU; CVode's flag.

    ``failed`` gets the first call that failed, 0 if none (1 ``get_x``, 2 a right-hand side or root
    callback, whose code in the table is then ``failed[2]``, 3 ``set_x``), and its status in
    ``failed[1]``; a callback's failure is collected from the table once (cleared there), and
    ``set_x`` is not called after a failure.
    """
    failed[0], failed[1], failed[2] = 0, 0, 0
    status = _vector_call(table, table[GET_X], table[DATA_X])
    if status > 1:
        failed[0], failed[1] = 1, status
    flag = call_c(
        table[CVODE], (table[MEM], target, table[VEC_X], tret.ctypes.data, np.int32(table[NORMAL]))
    )
    if table[FAILED] != 0:
        if failed[0] == 0:
            failed[0], failed[1], failed[2] = 2, table[STATUS], table[FAILED]
        table[FAILED] = table[STATUS] = 0
    if failed[0] == 0:
        status = _vector_call(table, table[SET_X], table[DATA_X])
        if status > 1:
            failed[0], failed[1] = 3, status
    return flag


@njit(cache=True, nogil=True)
def solver_reset(table, t, reltol, failed):
    """fmpy's ``CVodeSolver.reset``: the FMU's states and nominals (the absolute tolerances:
    nominal × relative tolerance), then ``CVodeReInit`` at ``t``.  ``failed`` as
    :func:`solver_step` (1 ``get_x``, 4 ``get_nominals``); after a failure nothing more is
    called."""
    failed[0], failed[1], failed[2] = 0, 0, 0
    if table[DISCRETE] == 0:
        status = _vector_call(table, table[GET_X], table[DATA_X])
        if status > 1:
            failed[0], failed[1] = 1, status
            return
        status = _vector_call(table, table[GET_NOMINALS], table[DATA_ABSTOL])
        if status > 1:
            failed[0], failed[1] = 4, status
            return
        for j in range(table[NX]):
            address = table[DATA_ABSTOL] + 8 * j
            _store(address, _load_f64(address) * reltol)
    call_c(table[REINIT], (table[MEM], t, table[VEC_X]))


SOLVER_CALLS = {1: "get_x", 3: "set_x", 4: "get_nominals"}
"""The FMU call (fmpy's name) a ``failed[0]`` of :func:`solver_step` / :func:`solver_reset` names
(2: a callback, :data:`CALLBACK_CALLS`)."""


def _cvode_library() -> Any:
    from fmpy.sundials.libraries import sundials_cvode

    set_user_data = sundials_cvode.CVodeSetUserData
    set_user_data.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    set_user_data.restype = ctypes.c_int
    return set_user_data


class CompiledCVode:
    """fmpy's ``CVodeSolver`` for one FMU instance, its right-hand side and root function compiled.

    ``functions`` are the binding's solver functions (fmpy's callback name -> (the standard's name,
    the ctypes function)); ``comp`` the instance.  ``get_x``, ``set_x`` and ``get_nominals`` are
    called from Python around each CVode call, as fmpy does, through ``guard`` (the plant's
    error-recording wrapper); an FMU call failing inside a callback is handed to ``record``.
    """

    def __init__(
        self,
        *,
        nx: int,
        nz: int,
        comp: Any,
        functions: dict[str, tuple[str, Any]],
        guard: Callable[[str, Any], Callable[..., Any]],
        record: Callable[[BaseException], None],
        startTime: float,
        maxStep: float = float("inf"),
        relativeTolerance: float = 1e-5,
        maxNumSteps: int = 500,
        table: np.ndarray | None = None,
    ) -> None:
        from fmpy.sundials.nvector_serial import _N_VectorContent_Serial

        self._names = {key: name for key, (name, _) in functions.items()}
        self.get_x = guard(*functions["get_x"])
        self.set_x = guard(*functions["set_x"])
        self.get_nominals = guard(*functions["get_nominals"])
        self.record = record
        self.error_info = None
        self.reltol = relativeTolerance
        self.discrete = nx == 0
        self.nx = 1 if self.discrete else nx
        self.nz = nz

        self.sunctx = SUNContext()
        _assert_cv_success(SUNContext_Create(SUN_COMM_NULL, ctypes.byref(self.sunctx)))
        self.x = N_VNew_Serial(self.nx, self.sunctx)
        self.abstol = N_VNew_Serial(self.nx, self.sunctx)
        self.px = NV_DATA_S(self.x)
        self.pabstol = NV_DATA_S(self.abstol)
        self.npabstol = np.ctypeslib.as_array(self.pabstol, (self.nx,))
        if self.discrete:
            np.ctypeslib.as_array(self.px, (self.nx,))[:] = 1.0
            self.npabstol[:] = 1.0
        else:
            self.get_x(self.px, self.nx)
            self.get_nominals(self.pabstol, self.nx)
        self.npabstol *= self.reltol

        self.table = (
            np.zeros(TABLE, dtype=np.int64) if table is None else table
        )  # the plant's row, if given
        self.table[:] = 0
        self.table[COMP] = int(
            comp or 0
        )  # the instance's address (ctypes gives a c_void_p result as an int)
        for slot, key in (
            (SET_TIME, "set_time"),
            (SET_X, "set_x"),
            (GET_DX, "get_dx"),
            (GET_Z, "get_z"),
        ):
            self.table[slot] = address_of(functions[key][1])
        self.table[NX], self.table[NZ], self.table[DISCRETE] = self.nx, nz, int(self.discrete)
        self.table[DATA_AT] = _N_VectorContent_Serial.data.offset

        self.cvode_mem = CVodeCreate(CV_BDF, self.sunctx)
        self.table[MEM] = int(self.cvode_mem or 0)
        self.table[VEC_X] = ctypes.cast(self.x, ctypes.c_void_p).value or 0
        self.table[DATA_X] = ctypes.cast(self.px, ctypes.c_void_p).value or 0
        self.table[DATA_ABSTOL] = ctypes.cast(self.pabstol, ctypes.c_void_p).value or 0
        self.table[GET_X] = address_of(functions["get_x"][1])
        self.table[GET_NOMINALS] = address_of(functions["get_nominals"][1])
        self.table[CVODE], self.table[REINIT] = (
            address_of(sundials.CVode),
            address_of(sundials.CVodeReInit),
        )
        self.table[NORMAL] = sundials.CV_NORMAL
        self.f_ = CVRhsFn(_rhs.address)
        self.g_ = CVRootFn(_root.address)
        self.ehfun_ = SUNErrHandlerFn(self.ehfun)
        _assert_cv_success(CVodeInit(self.cvode_mem, self.f_, startTime, self.x))
        _assert_cv_success(_cvode_library()(self.cvode_mem, self.table.ctypes.data))
        _assert_cv_success(CVodeSVtolerances(self.cvode_mem, relativeTolerance, self.abstol))
        _assert_cv_success(CVodeRootInit(self.cvode_mem, self.nz, self.g_))
        self.A = SUNDenseMatrix(self.nx, self.nx, self.sunctx)
        self.LS = SUNLinSol_Dense(self.x, self.A, self.sunctx)
        _assert_cv_success(CVodeSetLinearSolver(self.cvode_mem, self.LS, self.A))
        _assert_cv_success(CVodeSetMaxStep(self.cvode_mem, maxStep))
        _assert_cv_success(CVodeSetMaxNumSteps(self.cvode_mem, maxNumSteps))
        _assert_cv_success(CVodeSetNoInactiveRootWarn(self.cvode_mem))
        _assert_cv_success(SUNContext_PushErrHandler(self.sunctx, self.ehfun_, None))
        self._roots = np.zeros(self.nz, dtype=np.int32)
        self._tret = np.zeros(1)
        self._failed = np.zeros(3, dtype=np.int64)

    def ehfun(self, line, func, file, msg, err_code, err_user_data, sunctx) -> None:
        """SUNDIALS' error handler (called only on an error)."""
        self.error_info = (
            err_code,
            func.decode("utf-8"),
            file.decode("utf-8"),
            msg.decode("utf-8"),
        )

    @property
    def calls(self) -> tuple[int, int]:
        """How often CVode has called the right-hand side and the root function (the FMU's work)."""
        return int(self.table[RHS_CALLS]), int(self.table[ROOT_CALLS])

    def reported(self, failed: np.ndarray) -> FMUError | None:
        """The error of the call a :func:`solver_step` or :func:`solver_reset` report ``failed``
        names (None: no call failed), named as the standard names it."""
        what, status, code = (int(v) for v in failed[:3])
        if not what:
            return None
        name = self._names[CALLBACK_CALLS[code] if what == 2 else SOLVER_CALLS[what]]
        return FMUError(f"{name} returned {status_name(status)}")

    def _hand_over(self) -> None:
        error = self.reported(self._failed)
        if error is not None:
            self.record(error)

    def step(self, t: float, tNext: float) -> tuple[bool, np.ndarray, float]:
        """Integrate from ``t`` towards ``tNext``; (a root was found, which roots, the time
        reached).  (The plant's event algorithm, :mod:`esn_fmu.fmu.events`, calls
        :func:`solver_step` itself.)"""
        flag = solver_step(self.table, tNext, self._tret, self._failed)
        self._hand_over()
        roots_found = self._roots  # one array per solver, filled at a root
        roots_found[:] = 0
        if flag == sundials.CV_ROOT_RETURN:
            sundials._assert_cv_success(
                sundials.CVodeGetRootInfo(self.cvode_mem, np.ctypeslib.as_ctypes(roots_found))
            )
        elif flag < 0:
            raise RuntimeError(self.cvode_error())
        return flag > 0, roots_found, float(self._tret[0])

    def reset(self, time: float) -> None:
        """Restart at ``time`` from the FMU's states and nominals (an event may have changed
        them)."""
        solver_reset(self.table, time, self.reltol, self._failed)
        self._hand_over()

    def cvode_error(self) -> str:
        """What SUNDIALS' error handler said about CVode's last failure."""
        return "CVode error (code %s) in module %s, function %s: %s" % (
            self.error_info or ("?", "?", "?", "?")
        )

    def __del__(self) -> None:
        if getattr(self, "cvode_mem", None) is not None:
            sundials.CVodeFree(ctypes.byref(ctypes.c_void_p(self.cvode_mem)))
            self.cvode_mem = None

"""FMI 1.0: the function tables and thin calls.

FMI 1.0 has two standards in one: an FMU is either for co-simulation (``fmiDoStep``,
``fmiInitializeSlave``) or for model exchange (``fmiInitialize`` with its event info,
``fmiEventUpdate``), and every function name carries the model identifier as a
prefix (``tank_fmiDoStep``).  There is no event mode to enter or leave: the
calls for those are no-ops, and the event info ``fmiInitialize`` returns answers
the first discrete-state update.
"""

from __future__ import annotations

from ctypes import POINTER, byref, c_char, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import Any, Sequence

from ._binding import Binding, EventInfo

__all__ = ["Fmi1"]

_C = c_void_p
_VR = POINTER(c_uint)

# the variable types of FMI 1.0 and the C type of their values (fmiBoolean is a char)
CTYPES = {
    "Real": c_double,
    "Integer": c_int,
    "Enumeration": c_int,
    "Boolean": c_char,
    "String": c_char_p,
}
_SUFFIX = {
    "Real": "Real",
    "Integer": "Integer",
    "Enumeration": "Integer",
    "Boolean": "Boolean",
    "String": "String",
}


def _table(model_exchange: bool) -> dict[str, tuple[Any, list[Any]]]:
    from fmpy.fmi1 import fmi1CallbackFunctions, fmi1EventInfo

    t: dict[str, tuple[Any, list[Any]]] = {}
    for suffix, ctype in (
        ("Real", c_double),
        ("Integer", c_int),
        ("Boolean", c_char),
        ("String", c_char_p),
    ):
        t[f"fmiSet{suffix}"] = (c_int, [_C, _VR, c_size_t, POINTER(ctype)])
        t[f"fmiGet{suffix}"] = (c_int, [_C, _VR, c_size_t, POINTER(ctype)])
    if model_exchange:
        t.update(
            {
                "fmiInstantiateModel": (
                    c_void_p,
                    [c_char_p, c_char_p, fmi1CallbackFunctions, c_char],
                ),
                "fmiFreeModelInstance": (None, [_C]),
                "fmiInitialize": (c_int, [_C, c_char, c_double, POINTER(fmi1EventInfo)]),
                "fmiTerminate": (c_int, [_C]),
                "fmiEventUpdate": (c_int, [_C, c_char, POINTER(fmi1EventInfo)]),
                "fmiCompletedIntegratorStep": (c_int, [_C, POINTER(c_char)]),
                "fmiSetTime": (c_int, [_C, c_double]),
                "fmiSetContinuousStates": (c_int, [_C, POINTER(c_double), c_size_t]),
                "fmiGetContinuousStates": (c_int, [_C, POINTER(c_double), c_size_t]),
                "fmiGetDerivatives": (c_int, [_C, POINTER(c_double), c_size_t]),
                "fmiGetEventIndicators": (c_int, [_C, POINTER(c_double), c_size_t]),
                "fmiGetNominalContinuousStates": (c_int, [_C, POINTER(c_double), c_size_t]),
            }
        )
    else:
        t.update(
            {
                "fmiInstantiateSlave": (
                    c_void_p,
                    [
                        c_char_p,
                        c_char_p,
                        c_char_p,
                        c_char_p,
                        c_double,
                        c_char,
                        c_char,
                        fmi1CallbackFunctions,
                        c_char,
                    ],
                ),
                "fmiFreeSlaveInstance": (None, [_C]),
                "fmiInitializeSlave": (c_int, [_C, c_double, c_char, c_double]),
                "fmiTerminateSlave": (c_int, [_C]),
                "fmiDoStep": (c_int, [_C, c_double, c_double, c_char]),
            }
        )
    return t


def _true(flag: Any) -> bool:
    """An ``fmiBoolean`` (a char, which ctypes gives as ``bytes``) as a bool."""
    return flag not in (b"\0", b"", 0, False, None)


class Fmi1(Binding):
    """An FMI 1.0 library: a co-simulation slave or a model-exchange model."""

    version = 1
    solver_callbacks = {
        "get_x": "fmiGetContinuousStates",
        "set_x": "fmiSetContinuousStates",
        "get_dx": "fmiGetDerivatives",
        "get_z": "fmiGetEventIndicators",
        "get_nominals": "fmiGetNominalContinuousStates",
        "set_time": "fmiSetTime",
    }
    event_calls = {
        "enter_event": None,
        "update": "fmiEventUpdate",
        "enter_ct": None,
        "completed": "fmiCompletedIntegratorStep",
    }

    def __init__(self, library: Path, **kwargs: Any) -> None:
        from fmpy import calloc, free
        from fmpy.fmi1 import (
            fmi1CallbackAllocateMemoryTYPE,
            fmi1CallbackFreeMemoryTYPE,
            fmi1CallbackFunctions,
            fmi1CallbackLoggerTYPE,
            fmi1EventInfo,
            fmi1StepFinishedTYPE,
        )

        self.functions = _table(kwargs["model_exchange"])
        super().__init__(library, **kwargs)
        self.require(
            ["fmiSetReal", "fmiGetReal"]
            + (
                ["fmiInstantiateModel", "fmiEventUpdate"]
                if self.model_exchange
                else ["fmiInstantiateSlave", "fmiDoStep"]
            )
        )
        callbacks = fmi1CallbackFunctions()
        callbacks.logger = fmi1CallbackLoggerTYPE(
            lambda comp, instance, status, category, message: self.log_message(
                instance, status, category, message
            )
        )
        callbacks.allocateMemory = fmi1CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi1CallbackFreeMemoryTYPE(free)
        callbacks.stepFinished = fmi1StepFinishedTYPE()
        self._callbacks = callbacks
        self._info_type = fmi1EventInfo
        self._pending: dict[int, Any] = {}  # the event info fmiInitialize returned, per component
        self._start: dict[int, tuple[float, float | None]] = {}

    def _symbol(self, name: str) -> str:
        return f"{self.identifier}_{name}"

    # -- life cycle ----------------------------------------------------------------------------

    def instantiate(self, name: str, token: str, resources: Path) -> Any:
        if self.model_exchange:
            return self.fmiInstantiateModel(name.encode(), token.encode(), self._callbacks, b"\0")
        location = resources.parent.as_uri().encode()
        return self.fmiInstantiateSlave(
            name.encode(),
            token.encode(),
            location,
            b"application/x-fmu-sharedlibrary",
            0.0,
            b"\0",
            b"\0",
            self._callbacks,
            b"\0",
        )

    def enter_initialization(self, comp: Any, start_time: float, tolerance: float | None) -> int:
        self._start[comp] = (start_time, tolerance)
        return self.fmiSetTime(comp, start_time) if self.model_exchange else 0

    def exit_initialization(self, comp: Any) -> int:
        start_time, tolerance = self._start.pop(comp, (0.0, None))
        if not self.model_exchange:
            return self.fmiInitializeSlave(comp, start_time, b"\0", 0.0)
        info = self._info_type()
        status = self.fmiInitialize(
            comp, b"\1" if tolerance is not None else b"\0", tolerance or 0.0, byref(info)
        )
        self._pending[comp] = info
        return status

    def terminate(self, comp: Any) -> int:
        self._pending.pop(comp, None)
        return self.fmiTerminate(comp) if self.model_exchange else self.fmiTerminateSlave(comp)

    def free_instance(self, comp: Any) -> None:
        (self.fmiFreeModelInstance if self.model_exchange else self.fmiFreeSlaveInstance)(comp)

    # -- values --------------------------------------------------------------------------------

    def accessors(self, kind: str) -> tuple[Any, Any, Any]:
        """``(set, get, ctype)`` for the hot loop: ``set(comp, vr, n_vr, buffer, n_values)`` ->
        status."""
        setter, getter = (
            getattr(self, f"fmiSet{_SUFFIX[kind]}"),
            getattr(self, f"fmiGet{_SUFFIX[kind]}"),
        )
        return (
            (lambda c, vr, n, buf, nv: setter(c, vr, n, buf)),
            (lambda c, vr, n, buf, nv: getter(c, vr, n, buf)),
            CTYPES[kind],
        )

    def set_values(self, comp: Any, kind: str, vrs: Sequence[int], values: Sequence[Any]) -> int:
        """Set scalar variables of type ``kind`` (Real, Integer, Enumeration, Boolean, String)."""
        if kind == "Boolean":
            values = [b"\1" if v else b"\0" for v in values]
        buf = (CTYPES[kind] * len(values))(*values)
        return getattr(self, f"fmiSet{_SUFFIX[kind]}")(
            comp, (c_uint * len(vrs))(*vrs), len(vrs), buf
        )

    def get_values(
        self, comp: Any, kind: str, vrs: Sequence[int], n_values: int
    ) -> tuple[int, list[Any]]:
        buf = (CTYPES[kind] * n_values)()
        status = getattr(self, f"fmiGet{_SUFFIX[kind]}")(
            comp, (c_uint * len(vrs))(*vrs), len(vrs), buf
        )
        values = list(buf)
        if kind == "Boolean":
            values = [_true(v) for v in values]
        return status, values

    # -- co-simulation -------------------------------------------------------------------------

    def do_step(self, comp: Any, t: float, h: float) -> int:
        return self.fmiDoStep(comp, t, h, b"\1")

    def compiled_calls(self, input_kind: str, output_kind: str) -> tuple[int, tuple[int, int, int]]:
        """The FMI version and the addresses :func:`esn_fmu.fmu.compiled.co_simulation_step`
        calls: ``fmiSetReal``, ``fmiDoStep``, ``fmiGetReal``."""
        from .compiled import address_of

        return self.version, (
            address_of(self.value_function("Set", input_kind)),
            address_of(self.fmiDoStep),
            address_of(self.value_function("Get", output_kind)),
        )

    def value_function(self, direction: str, kind: str) -> Any:
        """``fmiSet<kind>`` or ``fmiGet<kind>`` (``direction`` "Set" or "Get"), the ctypes
        function."""
        return getattr(self, f"fmi{direction}{_SUFFIX[kind]}")

    # -- model exchange ------------------------------------------------------------------------

    def update_discrete_states(self, comp: Any) -> EventInfo:
        info = self._pending.pop(comp, None)
        status = 0
        if info is None:
            info = self._info_type()
            status = self.fmiEventUpdate(comp, b"\0", byref(info))
        return EventInfo(
            status,
            not _true(info.iterationConverged),
            _true(info.terminateSimulation),
            False,
            _true(info.stateValuesChanged) or _true(info.stateValueReferencesChanged),
            info.nextEventTime if _true(info.upcomingTimeEvent) else None,
        )

    def enter_continuous_time_mode(self, comp: Any) -> int:
        return 0

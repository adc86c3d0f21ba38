"""FMI 2.0: the function table and thin calls (co-simulation and model exchange share one
library)."""

from __future__ import annotations

from ctypes import POINTER, byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import Any, Sequence

from ._binding import Binding, EventInfo

__all__ = ["Fmi2"]

_C = c_void_p
_VR = POINTER(c_uint)

# the variable types of FMI 2.0 and the C type of their values (Enumeration values are Integers)
CTYPES = {
    "Real": c_double,
    "Integer": c_int,
    "Enumeration": c_int,
    "Boolean": c_int,
    "String": c_char_p,
}
_SUFFIX = {
    "Real": "Real",
    "Integer": "Integer",
    "Enumeration": "Integer",
    "Boolean": "Boolean",
    "String": "String",
}


def _table() -> dict[str, tuple[Any, list[Any]]]:
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2EventInfo

    t: dict[str, tuple[Any, list[Any]]] = {
        "fmi2Instantiate": (
            c_void_p,
            [c_char_p, c_int, c_char_p, c_char_p, POINTER(fmi2CallbackFunctions), c_int, c_int],
        ),
        "fmi2FreeInstance": (None, [_C]),
        "fmi2SetupExperiment": (c_int, [_C, c_int, c_double, c_double, c_int, c_double]),
        "fmi2EnterInitializationMode": (c_int, [_C]),
        "fmi2ExitInitializationMode": (c_int, [_C]),
        "fmi2Terminate": (c_int, [_C]),
        "fmi2DoStep": (c_int, [_C, c_double, c_double, c_int]),
        "fmi2EnterEventMode": (c_int, [_C]),
        "fmi2NewDiscreteStates": (c_int, [_C, POINTER(fmi2EventInfo)]),
        "fmi2EnterContinuousTimeMode": (c_int, [_C]),
        "fmi2CompletedIntegratorStep": (c_int, [_C, c_int, POINTER(c_int), POINTER(c_int)]),
        "fmi2SetTime": (c_int, [_C, c_double]),
        "fmi2SetContinuousStates": (c_int, [_C, POINTER(c_double), c_size_t]),
        "fmi2GetContinuousStates": (c_int, [_C, POINTER(c_double), c_size_t]),
        "fmi2GetDerivatives": (c_int, [_C, POINTER(c_double), c_size_t]),
        "fmi2GetEventIndicators": (c_int, [_C, POINTER(c_double), c_size_t]),
        "fmi2GetNominalsOfContinuousStates": (c_int, [_C, POINTER(c_double), c_size_t]),
        "fmi2GetFMUstate": (c_int, [_C, POINTER(c_void_p)]),
        "fmi2SetFMUstate": (c_int, [_C, c_void_p]),
        "fmi2FreeFMUstate": (c_int, [_C, POINTER(c_void_p)]),
        "fmi2SerializedFMUstateSize": (c_int, [_C, c_void_p, POINTER(c_size_t)]),
        "fmi2SerializeFMUstate": (c_int, [_C, c_void_p, c_void_p, c_size_t]),
        "fmi2DeSerializeFMUstate": (c_int, [_C, c_void_p, c_size_t, POINTER(c_void_p)]),
    }
    for suffix, ctype in (
        ("Real", c_double),
        ("Integer", c_int),
        ("Boolean", c_int),
        ("String", c_char_p),
    ):
        t[f"fmi2Set{suffix}"] = (c_int, [_C, _VR, c_size_t, POINTER(ctype)])
        t[f"fmi2Get{suffix}"] = (c_int, [_C, _VR, c_size_t, POINTER(ctype)])
    return t


class Fmi2(Binding):
    """An FMI 2.0 library: instances of one interface (co-simulation or model exchange)."""

    version = 2
    solver_callbacks = {
        "get_x": "fmi2GetContinuousStates",
        "set_x": "fmi2SetContinuousStates",
        "get_dx": "fmi2GetDerivatives",
        "get_z": "fmi2GetEventIndicators",
        "get_nominals": "fmi2GetNominalsOfContinuousStates",
        "set_time": "fmi2SetTime",
    }
    state_calls = {
        "get": "fmi2GetFMUstate",
        "set": "fmi2SetFMUstate",
        "free": "fmi2FreeFMUstate",
        "size": "fmi2SerializedFMUstateSize",
        "serialize": "fmi2SerializeFMUstate",
        "deserialize": "fmi2DeSerializeFMUstate",
    }
    event_calls = {
        "enter_event": "fmi2EnterEventMode",
        "update": "fmi2NewDiscreteStates",
        "enter_ct": "fmi2EnterContinuousTimeMode",
        "completed": "fmi2CompletedIntegratorStep",
    }

    def __init__(self, library: Path, **kwargs: Any) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
            fmi2EventInfo,
        )

        self.functions = _table()
        super().__init__(library, **kwargs)
        self.require(
            ["fmi2Instantiate", "fmi2SetReal", "fmi2GetReal"]
            + (["fmi2NewDiscreteStates"] if self.model_exchange else ["fmi2DoStep"])
        )
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(
            lambda env, instance, status, category, message: self.log_message(
                instance, status, category, message
            )
        )
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = callbacks
        self._info = fmi2EventInfo()

    # -- life cycle ----------------------------------------------------------------------------

    def instantiate(self, name: str, token: str, resources: Path) -> Any:
        kind = 0 if self.model_exchange else 1  # fmi2ModelExchange, fmi2CoSimulation
        return self.fmi2Instantiate(
            name.encode(),
            kind,
            token.encode(),
            resources.as_uri().encode(),
            byref(self._callbacks),
            0,
            0,
        )

    def enter_initialization(self, comp: Any, start_time: float, tolerance: float | None) -> int:
        status = self.fmi2SetupExperiment(
            comp, tolerance is not None, tolerance or 0.0, start_time, 0, 0.0
        )
        return status if status > 1 else max(status, self.fmi2EnterInitializationMode(comp))

    def exit_initialization(self, comp: Any) -> int:
        return self.fmi2ExitInitializationMode(comp)

    def terminate(self, comp: Any) -> int:
        return self.fmi2Terminate(comp)

    def free_instance(self, comp: Any) -> None:
        self.fmi2FreeInstance(comp)

    # -- values --------------------------------------------------------------------------------

    def accessors(self, kind: str) -> tuple[Any, Any, Any]:
        """``(set, get, ctype)`` for the hot loop: ``set(comp, vr, n_vr, buffer, n_values)`` ->
        status."""
        setter, getter = (
            getattr(self, f"fmi2Set{_SUFFIX[kind]}"),
            getattr(self, f"fmi2Get{_SUFFIX[kind]}"),
        )
        return (
            (lambda c, vr, n, buf, nv: setter(c, vr, n, buf)),
            (lambda c, vr, n, buf, nv: getter(c, vr, n, buf)),
            CTYPES[kind],
        )

    def set_values(self, comp: Any, kind: str, vrs: Sequence[int], values: Sequence[Any]) -> int:
        """Set scalar variables of type ``kind`` (Real, Integer, Enumeration, Boolean, String)."""
        ctype = CTYPES[kind]
        buf = (ctype * len(values))(*values)
        return getattr(self, f"fmi2Set{_SUFFIX[kind]}")(
            comp, (c_uint * len(vrs))(*vrs), len(vrs), buf
        )

    def get_values(
        self, comp: Any, kind: str, vrs: Sequence[int], n_values: int
    ) -> tuple[int, list[Any]]:
        buf = (CTYPES[kind] * n_values)()
        status = getattr(self, f"fmi2Get{_SUFFIX[kind]}")(
            comp, (c_uint * len(vrs))(*vrs), len(vrs), buf
        )
        return status, list(buf)

    # -- co-simulation -------------------------------------------------------------------------

    def do_step(self, comp: Any, t: float, h: float) -> int:
        return self.fmi2DoStep(comp, t, h, 1)

    def compiled_calls(self, input_kind: str, output_kind: str) -> tuple[int, tuple[int, int, int]]:
        """The FMI version and the addresses :func:`esn_fmu.fmu.compiled.co_simulation_step` calls:
        ``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal``."""
        from .compiled import address_of

        return self.version, (
            address_of(self.value_function("Set", input_kind)),
            address_of(self.fmi2DoStep),
            address_of(self.value_function("Get", output_kind)),
        )

    def value_function(self, direction: str, kind: str) -> Any:
        """``fmi2Set<kind>`` or ``fmi2Get<kind>`` (``direction`` "Set" or "Get"), the ctypes
        function."""
        return getattr(self, f"fmi2{direction}{_SUFFIX[kind]}")

    # -- model exchange ------------------------------------------------------------------------

    def update_discrete_states(self, comp: Any) -> EventInfo:
        info = self._info
        status = self.fmi2NewDiscreteStates(comp, byref(info))
        return EventInfo(
            status,
            bool(info.newDiscreteStatesNeeded),
            bool(info.terminateSimulation),
            bool(info.nominalsOfContinuousStatesChanged),
            bool(info.valuesOfContinuousStatesChanged),
            info.nextEventTime if info.nextEventTimeDefined else None,
        )

    def enter_continuous_time_mode(self, comp: Any) -> int:
        return self.fmi2EnterContinuousTimeMode(comp)

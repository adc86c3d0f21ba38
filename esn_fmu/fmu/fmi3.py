"""FMI 3.0: the function table and thin calls (co-simulation and model exchange share one
library)."""

from __future__ import annotations

import os
from ctypes import (
    POINTER,
    byref,
    c_bool,
    c_char_p,
    c_double,
    c_float,
    c_int8,
    c_int16,
    c_int32,
    c_int64,
    c_size_t,
    c_uint,
    c_uint8,
    c_uint16,
    c_uint32,
    c_uint64,
    c_void_p,
)
from pathlib import Path
from typing import Any, Sequence

from ._binding import Binding, EventInfo

__all__ = ["Fmi3"]

_C = c_void_p
_VR = POINTER(c_uint)
_B = POINTER(c_bool)

# the variable types of FMI 3.0 and the C type of their values (Enumeration values are Int64)
CTYPES = {
    "Float64": c_double,
    "Float32": c_float,
    "Int8": c_int8,
    "UInt8": c_uint8,
    "Int16": c_int16,
    "UInt16": c_uint16,
    "Int32": c_int32,
    "UInt32": c_uint32,
    "Int64": c_int64,
    "UInt64": c_uint64,
    "Enumeration": c_int64,
    "Boolean": c_bool,
    "String": c_char_p,
}
_SUFFIX = {kind: ("Int64" if kind == "Enumeration" else kind) for kind in CTYPES}


def _table() -> dict[str, tuple[Any, list[Any]]]:
    from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

    t: dict[str, tuple[Any, list[Any]]] = {
        "fmi3InstantiateModelExchange": (
            c_void_p,
            [c_char_p, c_char_p, c_char_p, c_bool, c_bool, c_void_p, fmi3LogMessageCallback],
        ),
        "fmi3InstantiateCoSimulation": (
            c_void_p,
            [
                c_char_p,
                c_char_p,
                c_char_p,
                c_bool,
                c_bool,
                c_bool,
                c_bool,
                _VR,
                c_size_t,
                c_void_p,
                fmi3LogMessageCallback,
                fmi3IntermediateUpdateCallback,
            ],
        ),
        "fmi3FreeInstance": (None, [_C]),
        "fmi3GetFMUState": (c_int32, [_C, POINTER(c_void_p)]),
        "fmi3SetFMUState": (c_int32, [_C, c_void_p]),
        "fmi3FreeFMUState": (c_int32, [_C, POINTER(c_void_p)]),
        "fmi3SerializedFMUStateSize": (c_int32, [_C, c_void_p, POINTER(c_size_t)]),
        "fmi3SerializeFMUState": (c_int32, [_C, c_void_p, c_void_p, c_size_t]),
        "fmi3DeserializeFMUState": (c_int32, [_C, c_void_p, c_size_t, POINTER(c_void_p)]),
        "fmi3EnterInitializationMode": (
            c_int32,
            [_C, c_bool, c_double, c_double, c_bool, c_double],
        ),
        "fmi3ExitInitializationMode": (c_int32, [_C]),
        "fmi3Terminate": (c_int32, [_C]),
        "fmi3DoStep": (c_int32, [_C, c_double, c_double, c_bool, _B, _B, _B, POINTER(c_double)]),
        "fmi3EnterEventMode": (c_int32, [_C]),
        "fmi3UpdateDiscreteStates": (c_int32, [_C, _B, _B, _B, _B, _B, POINTER(c_double)]),
        "fmi3EnterContinuousTimeMode": (c_int32, [_C]),
        "fmi3CompletedIntegratorStep": (c_int32, [_C, c_bool, _B, _B]),
        "fmi3SetTime": (c_int32, [_C, c_double]),
        "fmi3SetContinuousStates": (c_int32, [_C, POINTER(c_double), c_size_t]),
        "fmi3GetContinuousStates": (c_int32, [_C, POINTER(c_double), c_size_t]),
        "fmi3GetContinuousStateDerivatives": (c_int32, [_C, POINTER(c_double), c_size_t]),
        "fmi3GetEventIndicators": (c_int32, [_C, POINTER(c_double), c_size_t]),
        "fmi3GetNominalsOfContinuousStates": (c_int32, [_C, POINTER(c_double), c_size_t]),
    }
    for suffix in sorted(set(_SUFFIX.values())):
        ctype = CTYPES[suffix]
        t[f"fmi3Set{suffix}"] = (c_int32, [_C, _VR, c_size_t, POINTER(ctype), c_size_t])
        t[f"fmi3Get{suffix}"] = (c_int32, [_C, _VR, c_size_t, POINTER(ctype), c_size_t])
    return t


class Fmi3(Binding):
    """An FMI 3.0 library: instances of one interface (co-simulation or model exchange)."""

    version = 3
    solver_callbacks = {
        "get_x": "fmi3GetContinuousStates",
        "set_x": "fmi3SetContinuousStates",
        "get_dx": "fmi3GetContinuousStateDerivatives",
        "get_z": "fmi3GetEventIndicators",
        "get_nominals": "fmi3GetNominalsOfContinuousStates",
        "set_time": "fmi3SetTime",
    }
    state_calls = {
        "get": "fmi3GetFMUState",
        "set": "fmi3SetFMUState",
        "free": "fmi3FreeFMUState",
        "size": "fmi3SerializedFMUStateSize",
        "serialize": "fmi3SerializeFMUState",
        "deserialize": "fmi3DeserializeFMUState",
    }
    event_calls = {
        "enter_event": "fmi3EnterEventMode",
        "update": "fmi3UpdateDiscreteStates",
        "enter_ct": "fmi3EnterContinuousTimeMode",
        "completed": "fmi3CompletedIntegratorStep",
    }

    def __init__(self, library: Path, **kwargs: Any) -> None:
        from fmpy.fmi3 import fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

        self.functions = _table()
        super().__init__(library, **kwargs)
        self.require(
            ["fmi3SetFloat64", "fmi3GetFloat64"]
            + (
                ["fmi3InstantiateModelExchange", "fmi3UpdateDiscreteStates"]
                if self.model_exchange
                else ["fmi3InstantiateCoSimulation", "fmi3DoStep"]
            )
        )
        self._log_callback = fmi3LogMessageCallback(
            lambda env, status, category, message: self.log_message(None, status, category, message)
        )
        self._intermediate = fmi3IntermediateUpdateCallback()
        self._flags = tuple(c_bool() for _ in range(5))
        self._time = c_double()

    # -- life cycle ----------------------------------------------------------------------------

    def instantiate(self, name: str, token: str, resources: Path) -> Any:
        path = (str(resources) + os.sep).encode()
        if self.model_exchange:
            return self.fmi3InstantiateModelExchange(
                name.encode(), token.encode(), path, False, False, None, self._log_callback
            )
        return self.fmi3InstantiateCoSimulation(
            name.encode(),
            token.encode(),
            path,
            False,
            False,
            False,
            False,
            None,
            0,
            None,
            self._log_callback,
            self._intermediate,
        )

    def enter_initialization(self, comp: Any, start_time: float, tolerance: float | None) -> int:
        return self.fmi3EnterInitializationMode(
            comp, tolerance is not None, tolerance or 0.0, start_time, False, 0.0
        )

    def exit_initialization(self, comp: Any) -> int:
        return self.fmi3ExitInitializationMode(comp)

    def terminate(self, comp: Any) -> int:
        return self.fmi3Terminate(comp)

    def free_instance(self, comp: Any) -> None:
        self.fmi3FreeInstance(comp)

    # -- values --------------------------------------------------------------------------------

    def accessors(self, kind: str) -> tuple[Any, Any, Any]:
        """``(set, get, ctype)`` for the hot loop: ``set(comp, vr, n_vr, buffer, n_values)`` ->
        status."""
        return (
            getattr(self, f"fmi3Set{_SUFFIX[kind]}"),
            getattr(self, f"fmi3Get{_SUFFIX[kind]}"),
            CTYPES[kind],
        )

    def set_values(self, comp: Any, kind: str, vrs: Sequence[int], values: Sequence[Any]) -> int:
        """Set variables of type ``kind`` (Float64, Int32, Boolean, String, ...; arrays
        flattened)."""
        buf = (CTYPES[kind] * len(values))(*values)
        return getattr(self, f"fmi3Set{_SUFFIX[kind]}")(
            comp, (c_uint * len(vrs))(*vrs), len(vrs), buf, len(values)
        )

    def get_values(
        self, comp: Any, kind: str, vrs: Sequence[int], n_values: int
    ) -> tuple[int, list[Any]]:
        buf = (CTYPES[kind] * n_values)()
        status = getattr(self, f"fmi3Get{_SUFFIX[kind]}")(
            comp, (c_uint * len(vrs))(*vrs), len(vrs), buf, n_values
        )
        return status, list(buf)

    # -- co-simulation -------------------------------------------------------------------------

    def do_step(self, comp: Any, t: float, h: float) -> int:
        event, stop, early, _, _ = self._flags
        status = self.fmi3DoStep(
            comp, t, h, True, byref(event), byref(stop), byref(early), byref(self._time)
        )
        return 3 if status <= 1 and stop.value else status  # a request to terminate ends the run

    def compiled_calls(self, input_kind: str, output_kind: str) -> tuple[int, tuple[int, int, int]]:
        """The FMI version and the addresses :func:`esn_fmu.fmu.compiled.co_simulation_step` calls:
        ``fmi3SetFloat64/32``, ``fmi3DoStep``, ``fmi3GetFloat64/32``."""
        from .compiled import address_of

        return self.version, (
            address_of(self.value_function("Set", input_kind)),
            address_of(self.fmi3DoStep),
            address_of(self.value_function("Get", output_kind)),
        )

    def value_function(self, direction: str, kind: str) -> Any:
        """``fmi3Set<kind>`` or ``fmi3Get<kind>`` (``direction`` "Set" or "Get"), the ctypes
        function."""
        return getattr(self, f"fmi3{direction}{_SUFFIX[kind]}")

    # -- model exchange ------------------------------------------------------------------------

    def update_discrete_states(self, comp: Any) -> EventInfo:
        f = self._flags
        status = self.fmi3UpdateDiscreteStates(comp, *(byref(x) for x in f), byref(self._time))
        return EventInfo(
            status,
            f[0].value,
            f[1].value,
            f[2].value,
            f[3].value,
            self._time.value if f[4].value else None,
        )

    def enter_continuous_time_mode(self, comp: Any) -> int:
        return self.fmi3EnterContinuousTimeMode(comp)

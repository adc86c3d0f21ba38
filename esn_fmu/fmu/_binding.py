"""What every FMI binding module shares: loading the library, declaring its functions, statuses.

A binding (:mod:`.fmi2`, :mod:`.fmi3`, ...) is the function table of one version of the
standard and thin calls over it, with the component passed explicitly so that one
loaded library serves one instance per seed.  Nothing above the bindings branches
on the FMI version.
"""

from __future__ import annotations

import ctypes
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable

__all__ = [
    "Binding",
    "EventInfo",
    "STATUS",
    "library_path",
    "status_name",
]

logger = logging.getLogger("esn_fmu.fmu")

STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_LEVELS = (
    logging.DEBUG,
    logging.WARNING,
    logging.WARNING,
    logging.ERROR,
    logging.CRITICAL,
    logging.INFO,
)


def status_name(status: int) -> str:
    return STATUS[status] if 0 <= status < len(STATUS) else f"status {status}"


@dataclass(slots=True)
class EventInfo:
    """The result of one discrete-state update (FMI 2 ``newDiscreteStates``, FMI 3
    ``updateDiscreteStates``, FMI 1 ``eventUpdate``)."""

    status: int = 0
    needs_update: bool = False
    terminate: bool = False
    nominals_changed: bool = False
    values_changed: bool = False
    next_event_time: float | None = None


def library_path(directory: Path, platform_folder: str, identifier: str) -> Path:
    """``binaries/<platform>/<modelIdentifier>.<so|dylib|dll>`` inside an extracted FMU."""
    folder = directory / "binaries" / platform_folder
    for ext in (".so", ".dylib", ".dll"):
        candidate = folder / (identifier + ext)
        if candidate.is_file():
            return candidate
    return folder / (identifier + ".so")


class Binding:
    """Base of the per-version bindings: the loaded library, its declared functions and the FMU log.

    Subclasses set :attr:`version`, :attr:`platform_folder` and :attr:`functions`
    (``name -> (restype, argtypes)``) and implement the calls.
    """

    version: int = 0
    functions: dict[str, tuple[Any, list[Any]]] = {}
    solver_callbacks: dict[str, str] = {}
    """fmpy's CVode solver callback name -> this standard's function (component first)."""
    state_calls: dict[str, str] = {}
    """The FMU state's calls (FMI 2 and 3; FMI 1 has none) -> this standard's function: ``get``,
    ``set``, ``free``, ``size``, ``serialize``, ``deserialize`` (:meth:`serialize_state`)."""
    event_calls: dict[str, str | None] = {}
    """The model-exchange event algorithm's calls (:mod:`esn_fmu.fmu.events`) -> this standard's
    function (``None``: the standard has no such call): ``enter_event``, ``update``,
    ``enter_ct``, ``completed``."""

    def __init__(
        self, library: Path, *, model_exchange: bool, identifier: str, fmu_name: str
    ) -> None:
        self.model_exchange = model_exchange
        self.identifier = identifier
        self.fmu_name = fmu_name
        self.dll = ctypes.CDLL(str(library))
        self._declare(self.functions)

    def _symbol(self, name: str) -> str:
        return name

    def _declare(self, table: dict[str, tuple[Any, list[Any]]]) -> None:
        for name, (restype, argtypes) in table.items():
            try:
                fn = getattr(self.dll, self._symbol(name))
            except AttributeError:
                continue  # optional for this interface; calling it fails with a clear error below
            fn.restype = restype
            fn.argtypes = argtypes
            setattr(self, name, fn)

    def require(self, names: Iterable[str]) -> None:
        """Raise ``AttributeError`` naming the first function the library does not export."""
        for name in names:
            if not hasattr(self, name):
                raise AttributeError(f"the library does not export {self._symbol(name)}")

    def log_message(
        self, instance: bytes | None, status: int, category: bytes | None, message: bytes | None
    ) -> None:
        """Route one FMU log message to the ``esn_fmu.fmu`` logger."""
        text = (message or b"").decode("utf-8", "replace")
        cat = (category or b"").decode("utf-8", "replace")
        who = (instance or b"").decode("utf-8", "replace") or self.fmu_name
        level = _LEVELS[status] if 0 <= status < len(_LEVELS) else logging.ERROR
        logger.log(level, "%s [%s] %s: %s", who, status_name(status), cat, text)

    def solver_functions(self) -> dict[str, tuple[str, Callable[..., int]]]:
        """The functions the ODE solver calls: fmpy's callback name -> (this standard's name, the
        function), each taking the component first (``get_x(comp, px, nx)``)."""
        return {key: (name, getattr(self, name)) for key, name in self.solver_callbacks.items()}

    def can_serialize(self) -> bool:
        """Whether the library exports every call of :attr:`state_calls` (the model description
        must declare ``canGetAndSetFMUstate`` and ``canSerializeFMUstate`` too)."""
        return bool(self.state_calls) and all(hasattr(self, n) for n in self.state_calls.values())

    def _state_functions(self) -> dict[str, Callable[..., int]]:
        """:attr:`state_calls` as this library's functions, by key."""
        return {key: getattr(self, name) for key, name in self.state_calls.items()}

    def serialize_state(self, comp: Any) -> tuple[int, bytes]:
        """The instance's FMU state, serialized: ``(status, bytes)`` (the worst status of the
        get, size and serialize calls; no bytes if one failed)."""
        call = self._state_functions()
        state = ctypes.c_void_p()
        status = call["get"](comp, ctypes.byref(state))
        if status > 1:
            return status, b""
        try:
            size = ctypes.c_size_t()
            status = max(status, call["size"](comp, state, ctypes.byref(size)))
            if status > 1:
                return status, b""
            buffer = (ctypes.c_uint8 * size.value)()
            status = max(status, call["serialize"](comp, state, buffer, size.value))
            return status, bytes(buffer) if status <= 1 else b""
        finally:
            call["free"](comp, ctypes.byref(state))

    def deserialize_state(self, comp: Any, data: bytes) -> int:
        """Put a state :meth:`serialize_state` gave back into the instance; the worst status of
        the deserialize and set calls."""
        call = self._state_functions()
        state = ctypes.c_void_p()
        buffer = (ctypes.c_uint8 * len(data)).from_buffer_copy(data)
        status = call["deserialize"](comp, buffer, len(data), ctypes.byref(state))
        if status > 1:
            return status
        try:
            return max(status, call["set"](comp, state))
        finally:
            call["free"](comp, ctypes.byref(state))

    def unload(self) -> None:
        """Drop the library handle (the OS unloads it once nothing refers to it)."""
        handle = getattr(self.dll, "_handle", None)
        self.dll = None
        if handle:
            try:
                import _ctypes

                _ctypes.dlclose(handle)
            except (ImportError, AttributeError, OSError) as exc:
                logger.debug("dlclose failed: %s", exc)

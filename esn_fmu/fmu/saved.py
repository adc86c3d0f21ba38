"""An FMU's serialized states as float64 rows (what the controller table's ``plant_state``
holds): each row the state's length in bytes, then its bytes four to a value (each a whole
number below 2**32, little-endian), rows padded with zeros to the longest."""

from __future__ import annotations

import logging
from typing import Any, Callable

import numpy as np

from ..errors import ConfigError, FMUError
from ._binding import Binding, status_name

__all__ = [
    "can_serialize",
    "pack_states",
    "restore_states",
    "serialized_states",
    "unpack_state",
]

logger = logging.getLogger("esn_fmu.fmu")


def can_serialize(interface: Any, binding: Binding | None) -> bool:
    """Whether the FMU's ``interface`` declares ``canGetAndSetFMUstate`` and
    ``canSerializeFMUstate`` and its library (``binding``) exports the calls (FMI 2 and 3; FMI 1
    has none)."""
    return bool(
        getattr(interface, "canGetAndSetFMUstate", False)
        and getattr(interface, "canSerializeFMUstate", False)
        and binding is not None
        and binding.can_serialize()
    )


def pack_states(blobs: list[bytes]) -> np.ndarray:
    """One row per serialized state of ``blobs``, ``(len(blobs), width)``."""
    words = np.zeros((len(blobs), 1 + max(-(-len(b) // 4) for b in blobs)))
    for row, data in zip(words, blobs):
        row[0] = len(data)
        packed = np.frombuffer(data + bytes(-len(data) % 4), dtype="<u4")
        row[1 : 1 + len(packed)] = packed
    return words


def unpack_state(row: np.ndarray, fmu_name: str, seed: int) -> bytes:
    """The serialized state a row of :func:`pack_states` holds; a row that does not hold the
    state it says it does is a :class:`ConfigError`."""
    n_bytes = float(row[0]) if len(row) else -1.0
    if not (n_bytes.is_integer() and 0 <= n_bytes <= 4 * (len(row) - 1)):
        raise ConfigError(
            f"the saved state of FMU {fmu_name} (seed {seed}) does not hold the FMU state it says "
            "it does: the saved run was changed or damaged"
        )
    n_bytes = int(n_bytes)
    return row[1 : 1 + -(-n_bytes // 4)].astype("<u4").tobytes()[:n_bytes]


def serialized_states(binding: Binding, instances: list[Any], fmu_name: str) -> np.ndarray | None:
    """Every instance's serialized state as rows (:func:`pack_states`); ``None`` if the FMU
    refuses one (said as a warning: a run continued from this one restarts the plant from
    rest)."""
    blobs = []
    for inst in instances:
        status, data = binding.serialize_state(inst.comp)
        if status > 1:
            logger.warning(
                "FMU %s: saving the state of seed %d returned %s (see the log for the FMU's "
                "message): a run continued from this one restarts the plant from rest",
                fmu_name,
                inst.seed,
                status_name(status),
            )
            return None
        blobs.append(data)
    return pack_states(blobs)


def restore_states(
    binding: Binding,
    instances: list[Any],
    rows: np.ndarray,
    fmu_name: str,
    fail: Callable[[str, int], FMUError],
) -> None:
    """Put each row of :func:`serialized_states` back into its instance (in their order); a
    state the FMU refuses (another FMU's, or another version's) is the plant's error."""
    for inst, row in zip(instances, rows):
        status = binding.deserialize_state(inst.comp, unpack_state(row, fmu_name, inst.seed))
        if status > 1:
            raise fail(
                f"restoring the saved state returned {status_name(status)} (a state saved by "
                "another FMU, or another version of this one?)",
                inst.seed,
            )

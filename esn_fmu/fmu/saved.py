"""An FMU's serialized states as float64 rows (what the controller table's ``plant_state``
holds): each row the state's length in bytes, then its bytes four to a value (each a whole
number below 2**32, little-endian), rows padded with zeros to the longest."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError

__all__ = ["pack_states", "unpack_state"]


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

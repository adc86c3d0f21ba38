"""Seeded randomness: one :class:`numpy.random.SeedSequence` per seed, split into named streams.

Each seed ``s`` owns five independent streams, built as
``SeedSequence(entropy=s, spawn_key=(index,))`` so that a stream depends only on
the seed and its name, never on which other seeds run beside it or in what
order.  Nothing in esn-fmu uses a global random state.
"""

from __future__ import annotations

import numpy as np

__all__ = ["STREAMS", "stream", "validate_seeds"]

STREAMS = ("reservoir", "readout", "noise", "prior", "hyper")
"""The named streams of a seed, in the order of their spawn keys.

* ``reservoir``: ``W_r``, then ``W_in``, then the pre-washout state.
* ``readout``: the initial readout ``w_out``.
* ``noise``: closed-loop sensor noise, drawn step block by step block.
* ``prior``: TESN's prior-phase inputs, then the prior-phase sensor noise.
* ``hyper``: one uniform per hyperparameter (alpha, lambda, K_P, K_D).
"""


def stream(seed: int, name: str) -> np.random.Generator:
    """The generator of stream ``name`` of ``seed``.

    Examples
    --------
    >>> a = stream(7, "noise").standard_normal(3)
    >>> b = stream(7, "noise").standard_normal(3)
    >>> bool((a == b).all())
    True
    """
    return np.random.Generator(
        np.random.PCG64(np.random.SeedSequence(entropy=int(seed), spawn_key=(STREAMS.index(name),)))
    )


def validate_seeds(seeds: "list[int] | tuple[int, ...] | np.ndarray | range") -> np.ndarray:
    """Seeds as an ``int64`` array; each a distinct integer >= 0."""
    from .errors import ConfigError

    values = list(seeds) if isinstance(seeds, range) else seeds
    if isinstance(values, (list, tuple)):
        for s in values:
            if isinstance(s, bool) or not isinstance(s, (int, np.integer)):
                raise ConfigError(f"seeds: {s!r} is not an integer")
            if not 0 <= int(s) < 2**63:
                raise ConfigError(f"seeds: {s!r} is out of range: seeds are integers in [0, 2**63)")
    arr = np.asarray(values)
    if arr.ndim != 1 or arr.size == 0:
        raise ConfigError(f"seeds: expected a non-empty list of integers, got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        raise ConfigError(f"seeds: expected integers, got {arr.dtype}")
    if (arr < 0).any():
        raise ConfigError(f"seeds: must be >= 0, got {int(arr[arr < 0][0])}")
    if (
        arr.dtype.kind == "u" and (arr >= 2**63).any()
    ):  # uint64 beyond int64: out of range, not negative
        raise ConfigError(
            f"seeds: {int(arr[arr >= 2**63][0])} is out of range: seeds are integers in [0, 2**63)"
        )
    if np.unique(arr).size != arr.size:
        raise ConfigError("seeds: every seed must be distinct")
    return arr.astype(np.int64)

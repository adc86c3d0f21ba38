"""A file's sha256, the one way the core computes it (run parts in the manifest, FMU provenance)."""

from __future__ import annotations

import hashlib
import os

__all__ = ["file_sha256"]


def file_sha256(path: str | os.PathLike[str], *, sync: bool = False) -> str:
    """The hex sha256 of a file's bytes, read in blocks (``sync``: also ``fsync`` it, for a part
    about to be renamed into place)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 22), b""):
            digest.update(block)
        if sync:
            os.fsync(fh.fileno())
    return digest.hexdigest()

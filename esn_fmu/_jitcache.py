"""Keep numba's on-disk cache honest across modules.

numba re-compiles a cached function when *its own* source file changes, but
not when a function it calls from another file does (the fused kernel inlines
``esn_fmu.equations`` and ``plant_models.nonlinear``).  So before the compiled
modules are imported we hash the sources of every compiled module together and,
if the hash changed since the cache was written, drop the cache files of all of
them.  Installed users never see this; developers editing an equation do.
"""

from __future__ import annotations

import hashlib
import logging
import pickle
from pathlib import Path

logger = logging.getLogger(__name__)

_PACKAGE = Path(__file__).resolve().parent
COMPILED_SOURCES = (
    _PACKAGE / "methods.py",  # the laws' codes and parts are compile-time constants of the kernels
    _PACKAGE / "equations.py",
    _PACKAGE / "kernel.py",
    _PACKAGE / "plants.py",
    _PACKAGE / "fmu" / "compiled.py",  # inlines the controller step of kernel.py
    _PACKAGE / "fmu" / "cvode.py",  # the solver callbacks inline compiled.py's call_c
    _PACKAGE
    / "fmu"
    / "events.py",  # the event algorithm calls cvode.py's solver step and compiled.py's calls
    _PACKAGE.parent / "plant_models" / "nonlinear.py",
)


def ensure_fresh_cache() -> None:
    """Delete stale numba cache files of the compiled modules (best effort, never raises)."""
    try:
        digest = hashlib.sha256(
            b"".join(p.read_bytes() for p in COMPILED_SOURCES if p.is_file())
        ).hexdigest()
        stamp = _PACKAGE / "__pycache__" / "esn_fmu_jit.sha256"
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for source in COMPILED_SOURCES:
            for cached in (source.parent / "__pycache__").glob(f"{source.stem}.*.nb[ic]"):
                cached.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)
        logger.debug("numba cache reset for %s", ", ".join(p.name for p in COMPILED_SOURCES))
    except OSError as exc:  # a read-only install keeps whatever cache it has
        logger.debug("numba cache check skipped: %s", exc)


DAMAGED = (
    pickle.UnpicklingError,
    EOFError,
    ValueError,
    TypeError,
    AttributeError,
    IndexError,
    KeyError,
)
"""What unpickling a truncated or garbled cache file raises."""


def guard_damaged_cache() -> None:
    """Take a damaged numba cache file for a miss: say so, delete it, compile again.

    numba loads a cached function by unpickling its index (``.nbi``) and data (``.nbc``) files; a
    file cut short (a full disk, a copy interrupted) or garbled raised ``UnpicklingError: pickle
    data was truncated`` at the first call, naming neither numba nor its cache, and every later run
    did the same.  Applies to every numba cache of the process (a damaged file is a miss for any
    function); idempotent.
    """
    from numba.core import caching

    if getattr(caching.Cache.load_overload, "esn_fmu_guard", False):
        return
    load = caching.Cache.load_overload

    def load_overload(self, sig, target_context):
        try:
            return load(self, sig, target_context)
        except DAMAGED as exc:
            files = self._cache_file
            logger.warning(
                "numba's cache of %s in %s is damaged (%s: %s): deleting it and compiling again",
                self._name,
                files._cache_path,
                type(exc).__name__,
                exc,
            )
            index = Path(files._index_path)
            for damaged in [index, *index.parent.glob(f"{index.stem}.*.nbc")]:
                damaged.unlink(missing_ok=True)
            return None

    load_overload.esn_fmu_guard = True  # type: ignore[attr-defined]
    caching.Cache.load_overload = load_overload

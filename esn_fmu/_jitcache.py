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
    _PACKAGE / "fmu" / "events.py",  # the event algorithm calls cvode.py's solver step and compiled.py's calls
    _PACKAGE.parent / "plant_models" / "nonlinear.py",
)


def ensure_fresh_cache() -> None:
    """Delete stale numba cache files of the compiled modules (best effort, never raises)."""
    try:
        digest = hashlib.sha256(b"".join(p.read_bytes() for p in COMPILED_SOURCES if p.is_file())).hexdigest()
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

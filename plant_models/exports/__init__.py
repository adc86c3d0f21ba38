"""Plants exported by another tool: PythonFMU (FMI 2.0 co-simulation, its own C wrapper and
``modelDescription.xml``), written as a user of that tool writes them: no units, no ranges,
names such as ``w[2]``, one plant not at rest at the start, one unstable by default.

:data:`PYTHONFMU` maps a name to its script (in this folder); :func:`build_pythonfmu` runs
PythonFMU's own builder on it (``pythonfmu build``) and caches the ``.fmu`` as the C plants'
builds are cached (``$ESN_FMU_CACHE``), keyed by the script and PythonFMU's version.  Running
such an FMU needs ``pythonfmu`` importable by the process that loads it (its wrapper embeds the
interpreter and imports the slave's base class), as with any PythonFMU export.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

from ..fmu_build.build import cache_dir, copy_into

__all__ = ["PYTHONFMU", "build_pythonfmu"]

HERE = Path(__file__).resolve().parent

PYTHONFMU: dict[str, str] = {
    "coupled_inertias": "CoupledInertias.py",
    "state_space": "StateSpace.py",
    "noisy_room": "NoisyRoom.py",
}
"""The PythonFMU plants: a lightly damped two-inertia drive (momentum; outputs ``w[1]``,
``w[2]``), the Reference FMUs' first-order ``StateSpace`` with its default ``A = 1`` (unstable),
and a room whose thermometer is noisy and 30 s late and which starts 5 K above the outside."""


def build_pythonfmu(
    name: str, out: str | os.PathLike[str] | None = None, *, force: bool = False
) -> Path:
    """Build (or take from the cache) the PythonFMU plant ``name`` with PythonFMU's builder;
    the path of the ``.fmu`` (in the cache unless ``out`` names a directory)."""
    if name not in PYTHONFMU:
        raise KeyError(f"unknown PythonFMU plant {name!r}: choose one of {', '.join(PYTHONFMU)}")
    try:
        from pythonfmu import __version__ as version
        from pythonfmu.builder import FmuBuilder
    except ImportError as exc:  # pragma: no cover - the test extra installs it
        raise ImportError(
            "building the PythonFMU plants needs PythonFMU: pip install pythonfmu"
        ) from exc
    script = HERE / PYTHONFMU[name]
    key = hashlib.sha256(script.read_bytes() + version.encode()).hexdigest()[:32]
    file_name = f"{script.stem}.fmu"
    cached = cache_dir() / f"pythonfmu-{key}" / file_name
    if force or not cached.is_file():
        cached.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=cached.parent) as tmp:
            built = FmuBuilder.build_FMU(script, dest=tmp)
            os.replace(built, cached)  # atomic: a reader never sees half an FMU
    return cached if out is None else copy_into(cached, out)

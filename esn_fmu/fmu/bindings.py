"""The binding of each FMI version (:mod:`.fmi1`, :mod:`.fmi2`, :mod:`.fmi3`), loaded over an
FMU's library."""

from __future__ import annotations

from typing import Any

from plant_models.fmu_build import platform_folder

from ..errors import FmuConfigError
from ._binding import Binding, library_path
from .fmi1 import Fmi1
from .fmi2 import Fmi2
from .fmi3 import Fmi3

__all__ = ["BINDINGS", "load_binding"]

BINDINGS: dict[int, type[Binding]] = {1: Fmi1, 2: Fmi2, 3: Fmi3}
"""The binding of each FMI version."""


def load_binding(archive: Any, model_exchange: bool, identifier: str) -> Binding:
    """The binding of the archive's FMI version (:mod:`.fmi1`, :mod:`.fmi2`, :mod:`.fmi3`) over
    its library ``identifier`` for this platform; a binary that cannot be loaded is an
    :class:`~esn_fmu.errors.FmuConfigError`."""
    binding = BINDINGS[archive.fmi_version]
    library = library_path(archive.directory, platform_folder(archive.fmi_version), identifier)
    try:
        return binding(
            library, model_exchange=model_exchange, identifier=identifier, fmu_name=archive.name
        )
    except (OSError, AttributeError) as exc:
        raise FmuConfigError(f"FMU {archive.name}: its binary cannot be loaded: {exc}") from exc

"""Building FMUs of the C framework (``plant_models/fmu/framework/``): the data model
(:mod:`.model`), the writers of ``modelDescription.xml`` and ``variables.h``
(:mod:`.description`) and the compiler with its build cache (:mod:`.build`), as FMPy splits
``model_description.py``, ``template.py`` and ``build.py``. The plant catalogue
(:mod:`plant_models.fmus`) and the exported controller (:mod:`esn_fmu.export`) both build through
it."""

from __future__ import annotations

from .build import build_model, cache_dir, platform_folder
from .description import build_description, model_description, variables_header
from .model import SOURCE_DIR, TYPE_CODES, FmuBuildError, FmuModel, FmuVariable, c_sources

__all__ = [
    "FmuBuildError",
    "FmuModel",
    "FmuVariable",
    "SOURCE_DIR",
    "TYPE_CODES",
    "build_description",
    "build_model",
    "c_sources",
    "cache_dir",
    "model_description",
    "platform_folder",
    "variables_header",
]

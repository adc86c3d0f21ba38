"""esn-fmu: online-learning ESN control with P-D feedback adjustments, for built-in and FMU plants.

Reproduces and extends "Improving Initial Transients of Online Learning Echo
State Network Control System with Feedback Adjustments".
"""

from __future__ import annotations

import logging

from ._version import __version__

from ._jitcache import ensure_fresh_cache, guard_damaged_cache

ensure_fresh_cache()
guard_damaged_cache()

from plant_models import PlantSpec

from .methods import METHODS, Method, MethodSpec
from .config import ControllerConfig, FmuPlantConfig, MimoPlantConfig, PriorConfig, RunConfig
from .errors import ConfigError, EsnFmuError, FMUError, OutputError, RunError
from .hyper import LogUniform, OneMinusLogUniform, Uniform, parse_hyper
from .protocol import Plant, PlantBase
from .plants import BuiltinPlant, MimoPlant, builtin_plant_spec, check_plant
from .references import TRACKING, ArrayReference, MultiSine, Step
from .simulation import Simulation, Trajectory, simulate
from .fmu import FmuPlant, describe_fmu
from .logs import (
    read_controller,
    read_identification,
    read_log,
    read_manifest,
    read_prior,
    read_seeds,
)
from .runner import RunSummary, run
from .tuning import TuneResult, tune
from .export import export_controller

logging.getLogger(__name__).addHandler(logging.NullHandler())

__all__ = [
    "__version__",
    "ArrayReference",
    "BuiltinPlant",
    "ConfigError",
    "ControllerConfig",
    "EsnFmuError",
    "FMUError",
    "FmuPlant",
    "FmuPlantConfig",
    "LogUniform",
    "METHODS",
    "Method",
    "MethodSpec",
    "MultiSine",
    "OneMinusLogUniform",
    "OutputError",
    "Plant",
    "PlantBase",
    "PlantSpec",
    "PriorConfig",
    "RunConfig",
    "MimoPlantConfig",
    "RunError",
    "RunSummary",
    "TuneResult",
    "Simulation",
    "Step",
    "TRACKING",
    "Trajectory",
    "Uniform",
    "builtin_plant_spec",
    "check_plant",
    "MimoPlant",
    "describe_fmu",
    "export_controller",
    "parse_hyper",
    "read_log",
    "read_manifest",
    "read_controller",
    "read_prior",
    "read_identification",
    "read_seeds",
    "run",
    "simulate",
    "tune",
]

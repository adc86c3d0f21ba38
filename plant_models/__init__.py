"""The plants of the paper, as pure transition functions and as FMU sources.

``plant_models.nonlinear`` holds the discrete-time nonlinear plants of
sections 3.1 and 3.2 (Nonlinear 1, Nonlinear 2 and the switching plant of the
disturbance test).
"""

from .nonlinear import (
    NONLINEAR_1,
    NONLINEAR_2,
    NonlinearCoefficients,
    PlantSpec,
    PlantSpecError,
    builtin_plant_names,
    builtin_plant_spec,
    nonlinear_transition,
)

__all__ = [
    "NONLINEAR_1",
    "NONLINEAR_2",
    "NonlinearCoefficients",
    "PlantSpec",
    "PlantSpecError",
    "builtin_plant_names",
    "builtin_plant_spec",
    "nonlinear_transition",
]

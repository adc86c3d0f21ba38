"""The paper's plants (and six more) as FMUs, built from C source on first use and cached.

One description per model (below) is the single source of its variables: the
FMI 1.0, 2.0 and 3.0 ``modelDescription.xml`` and the C header ``variables.h``
(offsets, value references, start values) are all generated from it, and the
C sources in ``plant_models/fmu/`` implement each FMI API once for every model
(``framework/fmi1_plant.c``, ``fmi2_plant.c``, ``fmi3_plant.c`` over ``model.h``).

Models:

* ``nonlinear_plant``: Nonlinear 1 / Nonlinear 2 / switching (discrete time,
  co-simulation; one ``doStep`` is one sample).  Parameters ``before`` and
  ``after`` hold ``[c, a, b, g, q]``, ``switch_step`` the first step with ``after``.
* ``scaled_plant``: Nonlinear 1 in other units (``u' = 100 u``, ``y' = 300 + 10 y``, declared ranges
  the images of the normalised ranges), for the scale-invariance test.
* the plant zoo (:data:`ZOO`, ``plant_models/fmu/zoo/``): nine unseen plants in engineering units.
* ``tank``: a continuous-time nonlinear tank, ``A dh/dt = k_in u - k_out sqrt(h)``,
  co-simulation (RK4 substeps) and model exchange.
* ``overflow_tank``: the tank with an overflow weir (state events driven by the input).
* ``flush_tank``: a siphon that resets the level to ``h_reset`` at ``h_flush`` (events that
  reset the continuous state; optional step events, ``max_flushes`` to ask for termination).
* ``scheduled_tank``: an outflow valve switched by time events every ``period``.
* ``driveline``: a drive line as a modelling tool exports one (18 states, 25 event indicators:
  clutches that slip and stick, gear backlash, a brake), model exchange at h = 0.005 s.
* ``typed_plant``: a variable of every type (``Float32``, ``Int32`` with ``min``/``max``,
  ``Boolean``, ``Enumeration``, ``String``; integer and Boolean locals to record).
* ``faulty``: a test plant that fails at ``fail_step`` (error, discard, NaN or a
  segfault, or a doStep that never returns, by ``fail_mode``).

The event tanks co-simulate with RK4 substeps, bisecting to each event, and offer model
exchange; the list is :data:`MODELS`.

FMI 3 FMUs declare ``before``, ``after`` and the faulty plant's ``u`` as arrays;
FMI 2 FMUs name their elements ``before[0]`` ... (structured naming).

Build them all with ``esn-fmu build-fmus`` (or :func:`build_fmu`); the cache
lives in ``$ESN_FMU_CACHE`` or ``~/.cache/esn-fmu/fmus`` and is keyed by a hash
of the sources, the description and the compiler command.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.sax.saxutils import quoteattr

from .nonlinear import NONLINEAR_1 as _NONLINEAR_1
from .nonlinear import NONLINEAR_2 as _NONLINEAR_2
from .mimo import MIMO_MODELS, MimoModel, MimoSignal

__all__ = [
    "FmuVariable",
    "FmuModel",
    "MODELS",
    "ZOO",
    "build_fmu",
    "build_model",
    "cache_dir",
    "FmuBuildError",
    "platform_folder",
    "variants",
]

logger = logging.getLogger(__name__)

SOURCE_DIR = Path(__file__).resolve().parent / "fmu"


class FmuBuildError(RuntimeError):
    """The C compiler (or the packaging) failed; the message has the compiler output."""


TYPE_CODES = {"Float64": 0, "Float32": 1, "Int32": 2, "Boolean": 3, "Enumeration": 4, "String": 5}
"""The C framework's VT_... codes (model.h) of each variable type."""


@dataclass(frozen=True)
class FmuVariable:
    """One variable: ``Float64`` unless ``type`` says otherwise (an array if ``start`` is a tuple).

    ``type`` is one of :data:`TYPE_CODES`; ``Float32`` is ``Real`` in FMI 1 and 2, ``Int32``
    is ``Integer``; an ``Enumeration`` names its ``items`` (values 1, 2, ...).
    """

    name: str
    causality: str  # input, output, parameter, local
    start: float | int | bool | str | tuple[float, ...]
    variability: str = "continuous"  # continuous, discrete, fixed, tunable
    description: str = ""
    initial: str | None = None
    derivative_of: str | None = None
    state: bool = False
    type: str = "Float64"
    items: tuple[str, ...] = ()
    min: float | None = None
    max: float | None = None
    unit: str | None = None
    nominal: float | None = None
    finite: bool = False
    """The FMU refuses a value that is not a finite number (the exported controller's
    measurements: a NaN sensor reading is an error, not a NaN input)."""

    def bounds(self) -> str:
        """The ``unit``, ``min``, ``max`` and ``nominal`` attributes (those given)."""
        unit = f" unit={quoteattr(self.unit)}" if self.unit else ""
        return unit + "".join(
            f' {k}="{_start_text(self, x)}"'
            for k, x in (("min", self.min), ("max", self.max), ("nominal", self.nominal))
            if x is not None
        )

    @property
    def size(self) -> int:
        return len(self.start) if isinstance(self.start, tuple) else 1

    @property
    def settable(self) -> bool:
        return self.causality in ("input", "parameter")

    @property
    def set_code(self) -> str:
        """Who may set it, and when, as the framework's ``SET_*`` (model.h)."""
        if self.causality == "input":
            return "SET_INPUT"
        if self.causality == "parameter":
            return "SET_FIXED" if self.variability == "fixed" else "SET_TUNABLE"
        return "SET_NEVER"


@dataclass(frozen=True)
class FmuModel:
    name: str
    description: str
    source: str
    variables: tuple[FmuVariable, ...]
    model_exchange: bool = False
    step_size: float = 1.0
    event_indicators: tuple[str, ...] = ()
    """Local variables holding the event indicators (their number is the FMU's
    numberOfEventIndicators)."""
    stop_time: float | None = None
    """The DefaultExperiment's stopTime (omitted if ``None``)."""
    folder: str | Path = "models"
    """Where ``source`` lives under ``plant_models/fmu/`` (``zoo`` for the plant zoo), or an
    absolute path (a model built by another package, as esn-fmu's exported controller)."""
    extra_sources: tuple[str, ...] = ()
    """More C files of the model in ``folder``, compiled with ``source``."""
    lifecycle: bool = False
    """The model implements ``model_instantiate``, ``model_restart`` and ``model_free``
    (``model.h``); otherwise the generated ``variables.h`` defines them as doing nothing."""
    internal_reals: int = 0
    """Doubles of the model's own storage after its variables in ``r[]`` (zero at every reset,
    then ``model_restart``'s; saved with the FMU state)."""
    can_get_and_set_state: bool = False
    """Declare FMI's get/set and (de)serialize FMU state (the framework implements them for every
    model without String variables)."""
    variable_step: bool = True
    """``canHandleVariableCommunicationStepSize``."""

    def offsets(self) -> dict[str, int]:
        out, offset = {}, 0
        for v in self.variables:
            out[v.name] = offset
            offset += v.size
        return out


def _tank_variables(*extra: FmuVariable) -> tuple[FmuVariable, ...]:
    """The variables every tank shares (input, level, its derivative, area, gains, CS substeps)."""
    return (
        FmuVariable("u", "input", 0.0, description="inflow command"),
        FmuVariable("y", "output", 0.0, initial="calculated", description="level"),
        FmuVariable("h", "local", 0.0, initial="exact", state=True, description="level (state)"),
        FmuVariable("der(h)", "local", 0.0, derivative_of="h", description="d level / dt"),
        FmuVariable("area", "parameter", 1.0, variability="fixed", description="cross-section A"),
        FmuVariable("k_in", "parameter", 1.0, variability="tunable", description="inflow gain"),
        FmuVariable(
            "k_out", "parameter", 0.5, variability="tunable", description="outflow coefficient"
        ),
        *extra,
    )


def _substeps(default: float) -> FmuVariable:
    return FmuVariable(
        "substeps",
        "parameter",
        default,
        variability="fixed",
        description="RK4 steps per communication step (co-simulation)",
    )


NONLINEAR_1 = tuple(float(x) for x in _NONLINEAR_1.as_array())
NONLINEAR_2 = tuple(float(x) for x in _NONLINEAR_2.as_array())
"""The paper's coefficients ``[c, a, b, g, q]`` (one definition, :mod:`plant_models.nonlinear`)."""

MODELS: dict[str, FmuModel] = {
    m.name: m
    for m in (
        FmuModel(
            name="nonlinear_plant",
            description="The paper's plants: c y[k+1]^3 = y[k]^a/(b + y[k-1]^6) + (g tanh u[k])^q, "
            "one sample per doStep",
            source="nonlinear_plant.c",
            variables=(
                FmuVariable("u", "input", 0.0, description="applied input u_bar"),
                FmuVariable("y", "output", 0.0, initial="exact", description="plant output y[k]"),
                FmuVariable(
                    "before",
                    "parameter",
                    NONLINEAR_1,
                    variability="fixed",
                    description="[c, a, b, g, q] before switch_step (Nonlinear 1)",
                ),
                FmuVariable(
                    "after",
                    "parameter",
                    NONLINEAR_2,
                    variability="fixed",
                    description="[c, a, b, g, q] from switch_step on (Nonlinear 2)",
                ),
                FmuVariable(
                    "switch_step",
                    "parameter",
                    1e18,
                    variability="fixed",
                    description="first step with the 'after' coefficients (never by default)",
                ),
                FmuVariable("y_prev", "local", 0.0, initial="exact", description="y[k-1]"),
            ),
        ),
        FmuModel(
            name="scaled_plant",
            description="Nonlinear 1 in other units: u' = 100 u, y' = 300 + 10 y, with declared "
            "ranges [0, 100] and "
            "[300, 370] (the images of the normalised ranges)",
            source="scaled_plant.c",
            variables=(
                FmuVariable(
                    "u", "input", 0.0, unit="cU", min=0.0, max=100.0, description="u' = 100 u"
                ),
                FmuVariable(
                    "y",
                    "output",
                    300.0,
                    initial="exact",
                    unit="dK",
                    min=300.0,
                    max=370.0,
                    description="y' = 300 + 10 y",
                ),
                FmuVariable(
                    "coefficients",
                    "parameter",
                    NONLINEAR_1,
                    variability="fixed",
                    description="[c, a, b, g, q] (Nonlinear 1)",
                ),
                FmuVariable(
                    "y_paper", "local", 0.0, initial="exact", description="the paper's y[k]"
                ),
                FmuVariable(
                    "y_prev", "local", 0.0, initial="exact", description="the paper's y[k-1]"
                ),
            ),
        ),
        FmuModel(
            name="tank",
            can_get_and_set_state=True,  # as Modelica tools' exports declare it
            description="Nonlinear tank: area dh/dt = k_in u - k_out sqrt(h), y = h",
            source="tank.c",
            model_exchange=True,
            step_size=0.1,
            variables=_tank_variables(_substeps(10.0)),
        ),
        FmuModel(
            name="overflow_tank",
            can_get_and_set_state=True,  # as Modelica tools' exports declare it
            description="Tank with an overflow weir (state events): A dh/dt = k_in u - k_out "
            "sqrt(h) - "
            "overflowing k_weir (h - h_weir)",
            source="overflow_tank.c",
            model_exchange=True,
            step_size=0.1,
            event_indicators=("z",),
            variables=_tank_variables(
                FmuVariable(
                    "h_weir", "parameter", 0.8, variability="fixed", description="weir crest level"
                ),
                FmuVariable(
                    "k_weir",
                    "parameter",
                    5.0,
                    variability="fixed",
                    description="weir discharge gain",
                ),
                FmuVariable(
                    "overflow", "local", 0.0, initial="calculated", description="flow over the weir"
                ),
                FmuVariable(
                    "overflowing",
                    "local",
                    0.0,
                    variability="discrete",
                    initial="exact",
                    description="1 while the level is above the weir (changes at state events)",
                ),
                FmuVariable(
                    "z",
                    "local",
                    0.0,
                    initial="calculated",
                    description="event indicator h - h_weir",
                ),
                _substeps(20.0),
            ),
        ),
        FmuModel(
            name="driveline",
            description="Drive line exported as a modelling tool would: nine inertias, eight "
            "spring-damper "
            "couplings through friction clutches (four with gear backlash), a viscous load and a "
            "brake; "
            "18 states, 25 event indicators",
            source="driveline.c",
            model_exchange=True,
            step_size=0.005,
            stop_time=15.0,
            event_indicators=tuple(f"z_{n}" for n in range(25)),
            variables=(
                FmuVariable(
                    "u",
                    "input",
                    0.0,
                    description="motor torque",
                    unit="N.m",
                    min=0.0,
                    max=10.0,
                    nominal=5.0,
                ),
                FmuVariable(
                    "y",
                    "output",
                    0.0,
                    initial="calculated",
                    description="load speed w_8",
                    unit="rad/s",
                    min=0.0,
                    max=12.0,
                    nominal=10.0,
                ),
                *(
                    FmuVariable(
                        f"phi_{i}",
                        "local",
                        0.0,
                        initial="exact",
                        state=True,
                        unit="rad",
                        description=f"angle of inertia {i}",
                    )
                    for i in range(9)
                ),
                *(
                    FmuVariable(
                        f"w_{i}",
                        "local",
                        0.0,
                        initial="exact",
                        state=True,
                        unit="rad/s",
                        description=f"speed of inertia {i}",
                    )
                    for i in range(9)
                ),
                *(
                    FmuVariable(f"der(phi_{i})", "local", 0.0, derivative_of=f"phi_{i}")
                    for i in range(9)
                ),
                *(
                    FmuVariable(f"der(w_{i})", "local", 0.0, derivative_of=f"w_{i}")
                    for i in range(9)
                ),
                FmuVariable(
                    "inertia",
                    "parameter",
                    0.1,
                    variability="fixed",
                    unit="kg.m2",
                    description="each J_i",
                ),
                FmuVariable(
                    "k", "parameter", 50.0, variability="fixed", description="coupling stiffness"
                ),
                FmuVariable(
                    "d", "parameter", 0.5, variability="fixed", description="coupling damping"
                ),
                FmuVariable(
                    "t_max",
                    "parameter",
                    9.0,
                    variability="fixed",
                    description="clutch 0's capacity",
                ),
                FmuVariable(
                    "dt_max",
                    "parameter",
                    -0.3,
                    variability="fixed",
                    description="capacity step per clutch",
                ),
                FmuVariable(
                    "mu",
                    "parameter",
                    0.8,
                    variability="fixed",
                    description="kinetic / static friction",
                ),
                FmuVariable(
                    "lash",
                    "parameter",
                    0.02,
                    variability="fixed",
                    unit="rad",
                    description="half the gap",
                ),
                FmuVariable(
                    "friction",
                    "parameter",
                    0.02,
                    variability="fixed",
                    description="bearing friction",
                ),
                FmuVariable(
                    "c_load", "parameter", 0.5, variability="fixed", description="viscous load"
                ),
                FmuVariable(
                    "w_max",
                    "parameter",
                    11.0,
                    variability="fixed",
                    unit="rad/s",
                    description="speed above which the brake acts",
                ),
                FmuVariable(
                    "k_brake", "parameter", 5.0, variability="fixed", description="brake gain"
                ),
                FmuVariable(
                    "gain",
                    "parameter",
                    1.0,
                    variability="tunable",
                    description="motor torque per unit u",
                ),
                *(
                    FmuVariable(
                        f"engaged_{i}",
                        "local",
                        1.0,
                        variability="discrete",
                        initial="exact",
                        description=f"clutch {i} engaged (1) or slipping (0)",
                    )
                    for i in range(8)
                ),
                *(
                    FmuVariable(
                        f"direction_{i}",
                        "local",
                        1.0,
                        variability="discrete",
                        initial="exact",
                        description=f"clutch {i}'s slip direction",
                    )
                    for i in range(8)
                ),
                *(
                    FmuVariable(
                        f"contact_{j}",
                        "local",
                        0.0,
                        variability="discrete",
                        initial="exact",
                        description=f"gear {j}'s contact flank (-1, 0 in the gap, 1)",
                    )
                    for j in range(4)
                ),
                *(
                    FmuVariable(
                        f"theta0_{i}",
                        "local",
                        0.0,
                        variability="discrete",
                        initial="exact",
                        description=f"clutch {i}'s spring seat",
                    )
                    for i in range(8)
                ),
                FmuVariable(
                    "braking",
                    "local",
                    0.0,
                    variability="discrete",
                    initial="exact",
                    description="1 while the brake acts",
                ),
                FmuVariable(
                    "slips",
                    "local",
                    0.0,
                    variability="discrete",
                    initial="exact",
                    description="clutch slips so far",
                ),
                *(
                    FmuVariable(
                        f"z_{n}",
                        "local",
                        0.0,
                        initial="calculated",
                        description=f"event indicator {n}",
                    )
                    for n in range(25)
                ),
                _substeps(10.0),
            ),
        ),
        FmuModel(
            name="flush_tank",
            description="Flush tank (events reset the state): A dh/dt = k_in u - k_out sqrt(h); "
            "h := h_reset when h reaches h_flush",
            source="flush_tank.c",
            model_exchange=True,
            step_size=0.1,
            event_indicators=("z",),
            variables=_tank_variables(
                FmuVariable(
                    "h_flush",
                    "parameter",
                    1.2,
                    variability="fixed",
                    description="level that starts a flush",
                ),
                FmuVariable(
                    "h_reset",
                    "parameter",
                    0.2,
                    variability="fixed",
                    description="level after a flush",
                ),
                FmuVariable(
                    "step_events",
                    "parameter",
                    0.0,
                    variability="fixed",
                    description="1: ask for event mode after every integrator step",
                ),
                FmuVariable(
                    "max_flushes",
                    "parameter",
                    -1.0,
                    variability="fixed",
                    description="ask to terminate at the flush after this many (never if negative)",
                ),
                FmuVariable(
                    "flushes",
                    "local",
                    0.0,
                    variability="discrete",
                    initial="exact",
                    description="flushes so far",
                ),
                FmuVariable(
                    "z",
                    "local",
                    0.0,
                    initial="calculated",
                    description="event indicator h_flush - h",
                ),
                _substeps(20.0),
            ),
        ),
        FmuModel(
            name="scheduled_tank",
            can_get_and_set_state=True,  # as Modelica tools' exports declare it
            description="Tank with a scheduled outflow valve (time events): A dh/dt = k_in u - "
            "k_out v sqrt(h), "
            "v switches between 1 and throttle every period",
            source="scheduled_tank.c",
            model_exchange=True,
            step_size=0.1,
            variables=_tank_variables(
                FmuVariable(
                    "period",
                    "parameter",
                    5.0,
                    variability="fixed",
                    description="time between valve switches",
                ),
                FmuVariable(
                    "throttle",
                    "parameter",
                    0.3,
                    variability="fixed",
                    description="valve opening when throttled",
                ),
                FmuVariable(
                    "valve",
                    "local",
                    1.0,
                    variability="discrete",
                    initial="exact",
                    description="valve opening (changes at time events)",
                ),
                _substeps(20.0),
            ),
        ),
        FmuModel(
            name="typed_plant",
            description="y[k+1] = a y[k] + enabled gain f(u[k]) (f = identity or tanh by mode), "
            "repeat times per "
            "doStep: a variable of every type",
            source="typed_plant.c",
            variables=(
                FmuVariable(
                    "u", "input", 0.0, type="Float32", description="input (Float32 in FMI 3)"
                ),
                FmuVariable(
                    "y",
                    "output",
                    0.0,
                    initial="exact",
                    variability="discrete",
                    type="Float32",
                    description="output (Float32 in FMI 3)",
                ),
                FmuVariable("gain", "parameter", 1.0, variability="tunable", min=0.0, max=100.0),
                FmuVariable("a", "parameter", 0.5, variability="fixed"),
                FmuVariable(
                    "repeat",
                    "parameter",
                    1,
                    variability="fixed",
                    type="Int32",
                    min=1,
                    max=10,
                    description="updates per doStep",
                ),
                FmuVariable(
                    "enabled",
                    "parameter",
                    True,
                    variability="fixed",
                    type="Boolean",
                    description="false: the input has no effect",
                ),
                FmuVariable(
                    "mode",
                    "parameter",
                    1,
                    variability="fixed",
                    type="Enumeration",
                    items=("linear", "saturating"),
                    description="f(u) = u or tanh(u)",
                ),
                FmuVariable(
                    "label",
                    "parameter",
                    "plant",
                    variability="fixed",
                    type="String",
                    description="a name, whose length is label_length",
                ),
                FmuVariable(
                    "count",
                    "local",
                    0,
                    variability="discrete",
                    initial="exact",
                    type="Int32",
                    description="updates so far",
                ),
                FmuVariable(
                    "positive",
                    "local",
                    False,
                    variability="discrete",
                    initial="exact",
                    type="Boolean",
                    description="y > 0",
                ),
                FmuVariable(
                    "label_length",
                    "local",
                    0,
                    variability="discrete",
                    initial="exact",
                    type="Int32",
                ),
            ),
        ),
        FmuModel(
            name="faulty",
            description="Test plant y[k+1] = a y[k] + u[0] + u[1] that fails at fail_step",
            source="faulty.c",
            variables=(
                FmuVariable("u", "input", (0.0, 0.0), description="two inputs, added"),
                FmuVariable("y", "output", 0.0, initial="exact"),
                FmuVariable("a", "parameter", 0.5, variability="tunable"),
                FmuVariable(
                    "fail_step",
                    "parameter",
                    -1.0,
                    variability="fixed",
                    description="step at which to fail (never if negative)",
                ),
                FmuVariable(
                    "fail_mode",
                    "parameter",
                    1.0,
                    variability="fixed",
                    description="1 error, 2 discard, 3 NaN output, 4 segfault, 5 hang in doStep, "
                    "6 an output of 1e308",
                ),
                FmuVariable(
                    "fail_seed",
                    "parameter",
                    -1.0,
                    variability="fixed",
                    description="only the instance named ..._seed<fail_seed> fails (all if "
                    "negative)",
                ),
            ),
        ),
    )
}


def _param(
    name: str,
    value: float,
    unit: str | None = None,
    description: str = "",
    variability: str = "fixed",
) -> FmuVariable:
    return FmuVariable(
        name, "parameter", value, variability=variability, unit=unit, description=description
    )


def _state(name: str, start: float, unit: str | None = None, description: str = "") -> FmuVariable:
    return FmuVariable(name, "local", start, initial="exact", unit=unit, description=description)


def _signal(
    name: str,
    start: float,
    unit: str,
    low: float | None,
    high: float | None,
    nominal: float | None,
    description: str,
) -> FmuVariable:
    """A zoo plant's input ``u`` or output ``y`` (computed from the states), declaring its unit
    and what range it has (``None``: not declared, as a Modelica export leaves a ``max``)."""
    causality, initial = ("input", None) if name == "u" else ("output", "calculated")
    return FmuVariable(
        name,
        causality,
        start,
        initial=initial,
        unit=unit,
        min=low,
        max=high,
        nominal=nominal,
        description=description,
    )


def _zoo(
    name: str,
    description: str,
    *,
    step_size: float,
    stop_time: float,
    input: FmuVariable,
    output: FmuVariable,
    variables: tuple[FmuVariable, ...],
    substeps: float = 10.0,
) -> FmuModel:
    """A plant of the zoo: co-simulation, engineering units, declared ranges and a
    DefaultExperiment."""
    return FmuModel(
        name=name,
        description=description,
        source=f"{name}.c",
        folder="zoo",
        step_size=step_size,
        stop_time=stop_time,
        variables=(input, output, *variables, _substeps(substeps)),
    )


ZOO: dict[str, FmuModel] = {
    m.name: m
    for m in (
        _zoo(
            "room_heater",
            "Room heater: C dT/dt = P - (T - T_amb)/R_th, y = T (thermal: slow, a large offset)",
            step_size=60.0,
            stop_time=6.0e4,
            input=_signal("u", 0.0, "W", 0.0, 2000.0, 1000.0, "heating power P"),
            # as Modelica.Units.SI.Temperature declares it: min=0, nominal=300, no max
            output=_signal("y", 293.15, "K", 0.0, None, 300.0, "room temperature T"),
            variables=(
                _state("T", 293.15, "K", "room temperature (state)"),
                _param("C_th", 6.0e4, "J/K", "heat capacity"),
                _param("R_th", 0.01, "K/W", "thermal resistance"),
                _param("T_amb", 293.15, "K", "ambient temperature"),
                _param("P_max", 2000.0, "W", "largest heating power"),
            ),
        ),
        _zoo(
            "dc_motor",
            "DC motor: L di/dt = V - R i - K w, J dw/dt = K i - b w, y = w (fast, a bipolar "
            "actuator)",
            step_size=0.01,
            stop_time=40.0,
            substeps=20.0,
            input=_signal("u", 0.0, "V", -24.0, 24.0, 12.0, "armature voltage V"),
            # an angular velocity: a tool's nominal only
            output=_signal("y", 0.0, "rad/s", None, None, 100.0, "shaft speed w"),
            variables=(
                _state("i", 0.0, "A", "armature current"),
                _state("w", 0.0, "rad/s", "shaft speed"),
                _param("R", 1.0, "Ohm"),
                _param("L", 0.5e-3, "H"),
                _param("K", 0.08, "V.s/rad"),
                _param("J", 1.0e-4, "kg.m2"),
                _param("b", 1.0e-4, "N.m.s/rad"),
            ),
        ),
        _zoo(
            "ph_reactor",
            "pH neutralisation of a strong acid by a buffered base: a titration curve, y = pH",
            step_size=0.5,
            stop_time=1500.0,
            input=_signal("u", 0.0, "L/min", 0.0, 2.0, 1.0, "base flow"),
            output=_signal("y", 1.30103, "pH", 1.0, 13.0, 7.0, "pH of the outflow"),
            variables=(
                _state("x", -0.05, "mol/L", "net strong-ion concentration [Na+] - [Cl-]"),
                _state("w", 0.0, "mol/L", "total carbonate (the buffer)"),
                _param("V", 10.0, "L", "tank volume"),
                _param("F_a", 1.0, "L/min", "acid flow"),
                _param("c_a", 0.05, "mol/L", "acid (HCl) concentration"),
                _param("c_b", 0.04, "mol/L", "base (NaOH) concentration"),
                _param("c_buf", 0.03, "mol/L", "buffer (NaHCO3) concentration of the base stream"),
                _param("pKa", 6.35, "", "the buffer's pKa"),
            ),
        ),
        _zoo(
            "furnace",
            "Furnace, first order plus dead time: tau dT/dt = T_0 + gain u(t - dead_time) - T",
            step_size=10.0,
            stop_time=3.0e4,
            input=_signal("u", 0.0, "%", 0.0, 100.0, 50.0, "heater power"),
            output=_signal("y", 20.0, "degC", 20.0, 1020.0, 500.0, "load temperature T"),
            variables=(
                _state("T", 20.0, "degC", "load temperature (state)"),
                _param("T_0", 20.0, "degC"),
                _param("gain", 10.0, "degC/%"),
                _param("tau", 60.0, "s", "time constant"),
                _param("dead_time", 30.0, "s", "dead time (a whole number of steps, at most 16)"),
                FmuVariable(
                    "delay_line",
                    "local",
                    (0.0,) * 17,
                    initial="exact",
                    unit="%",
                    description="the inputs of the last 17 steps",
                ),
                FmuVariable(
                    "u_delayed",
                    "local",
                    0.0,
                    initial="exact",
                    unit="%",
                    description="the input that reaches the load",
                ),
            ),
        ),
        _zoo(
            "tank_level",
            "Tank with square-root outflow: A dh/dt = q/1000 - a sqrt(2 g h), y = h",
            step_size=20.0,
            stop_time=6.0e4,
            input=_signal("u", 0.0, "L/s", 0.0, 10.0, 5.0, "inflow q"),
            # as Modelica.Units.SI.Height declares it: min=0
            output=_signal("y", 0.0, "m", 0.0, None, None, "level h"),
            variables=(
                _state("h", 0.0, "m", "level (state)"),
                _param("area", 1.0, "m2", "cross-section A"),
                _param("outlet_area", 0.0016, "m2", "outlet cross-section a"),
            ),
        ),
        _zoo(
            "pump_level",
            "Integrating level: A dh/dt = k_pump u - q_demand, 0 <= h <= h_max, y = h",
            step_size=5.0,
            stop_time=1.5e4,
            input=_signal(
                "u", 40.0, "%", 0.0, 100.0, 50.0, "pump speed (40 % balances the demand)"
            ),
            output=_signal("y", 1.0, "m", 0.0, 3.0, 1.5, "level h"),
            variables=(
                _state("h", 1.0, "m", "level (state)"),
                _param("area", 2.0, "m2"),
                _param("k_pump", 2.0e-4, "m3/s/%", "pump flow per percent"),
                _param("q_demand", 8.0e-3, "m3/s", "outflow demand"),
                _param("h_max", 3.0, "m", "brim"),
            ),
        ),
        _zoo(
            "drum_level",
            "Boiler drum level (non-minimum phase): gain (1 - T_z s)/((1 + T_1 s)(1 + T_2 s))",
            step_size=2.0,
            stop_time=6000.0,
            input=_signal("u", 10.0, "kg/s", 0.0, 20.0, 10.0, "feedwater flow"),
            output=_signal("y", 0.0, "mm", -100.0, 100.0, 50.0, "drum level (from normal)"),
            variables=(
                _state("x1", 0.0, "mm"),
                _state("x2", 0.0, "mm"),
                _param("gain", 10.0, "mm/(kg/s)"),
                _param("u_0", 10.0, "kg/s", "feedwater flow at normal level"),
                _param("T_1", 20.0, "s"),
                _param("T_2", 5.0, "s"),
                _param("T_z", 6.0, "s", "inverse-response time"),
            ),
        ),
        _zoo(
            "valve_flow",
            "Flow through a valve with backlash and a rate-limited positioner, then a lag",
            step_size=0.5,
            stop_time=1500.0,
            input=_signal("u", 0.0, "%", 0.0, 100.0, 50.0, "valve command"),
            output=_signal("y", 0.0, "m3/h", 0.0, 50.0, 25.0, "flow q"),
            variables=(
                _state("q", 0.0, "m3/h", "flow (state)"),
                _state("p", 0.0, "%", "valve stem position"),
                _param("q_max", 50.0, "m3/h"),
                _param("tau", 3.0, "s"),
                _param("backlash", 4.0, "%", "dead band width"),
                _param("rate", 10.0, "%/s", "stem rate limit"),
            ),
        ),
        _zoo(
            "heat_exchanger",
            "Heat exchanger (Hammerstein): equal-percentage valve, then two lags",
            step_size=2.0,
            stop_time=6000.0,
            input=_signal("u", 0.0, "%", 0.0, 100.0, 50.0, "hot-water valve opening"),
            # as Modelica.Units.NonSI.Temperature_degC declares it: a unit only
            output=_signal("y", 20.0, "degC", None, None, None, "outlet temperature"),
            variables=(
                _state("T1", 20.0, "degC"),
                _state("T2", 20.0, "degC"),
                _param("T_in", 20.0, "degC"),
                _param("dT_max", 60.0, "K", "temperature rise at full flow"),
                _param("rangeability", 30.0, "", "valve rangeability R"),
                _param("tau_1", 10.0, "s"),
                _param("tau_2", 4.0, "s"),
            ),
        ),
    )
}
"""The plant zoo (``docs/zoo.md``): unseen plants in engineering units, each declaring its
input's and output's unit, min, max and nominal and a DefaultExperiment, as tool exports do."""
MODELS.update(ZOO)

_MIMO_SOURCES = {"quadruple_tank_nmp": "quadruple_tank"}
"""The MIMO plants that share another's C source (their parameters differ)."""


def _mimo_fmu(model: MimoModel) -> FmuModel:
    """A MIMO plant of :mod:`plant_models.mimo` as an FMU of the zoo: its inputs, outputs, states
    (with their derivatives, for model exchange), parameters and CS substeps, each declared as the
    model declares it."""

    def signal(s: MimoSignal, causality: str) -> FmuVariable:
        return FmuVariable(
            s.name,
            causality,
            s.start,
            initial=None if causality == "input" else "calculated",
            unit=s.unit,
            min=s.min,
            max=s.max,
            nominal=s.nominal,
            description=s.description,
        )

    states = []
    for s in model.states:
        states.append(
            FmuVariable(
                s.name,
                "local",
                s.start,
                initial="exact",
                state=True,
                unit=s.unit,
                description=s.description,
            )
        )
        states.append(
            FmuVariable(
                f"der({s.name})",
                "local",
                0.0,
                derivative_of=s.name,
                unit=f"{s.unit}/s",
                description=f"d {s.name} / dt",
            )
        )
    return FmuModel(
        name=model.name,
        description=model.description,
        source=f"{_MIMO_SOURCES.get(model.name, model.name)}.c",
        folder="zoo",
        model_exchange=True,
        can_get_and_set_state=True,
        step_size=model.step_size,
        stop_time=model.stop_time,
        variables=(
            *(signal(s, "input") for s in model.inputs),
            *(signal(s, "output") for s in model.outputs),
            *states,
            *(_param(name, value, unit, text) for name, value, unit, text in model.parameters),
            _substeps(float(model.substeps)),
        ),
    )


MIMO_ZOO: dict[str, FmuModel] = {name: _mimo_fmu(m) for name, m in MIMO_MODELS.items()}
"""The plants with several inputs and outputs (:data:`plant_models.mimo.MIMO_MODELS`) as FMUs:
co-simulation and model exchange, engineering units, declared ranges, a DefaultExperiment."""
MODELS.update(MIMO_ZOO)


def platform_folder(fmi_version: int) -> str:
    """The ``binaries/`` sub-folder for this machine, as FMPy names it: ``linux64`` style for FMI
    1 and 2, ``x86_64-linux`` style for FMI 3 (the one definition: the builds here and esn-fmu's
    FMU loader use it)."""
    from fmpy import platform, platform_tuple

    return platform_tuple if fmi_version == 3 else platform


def _elements(model: FmuModel, fmi_version: int) -> list[tuple[str, FmuVariable, int, int]]:
    """``(name, variable, value reference, offset)`` per FMI variable; FMI 2 expands arrays."""
    offsets = model.offsets()
    out = []
    vr = 0
    for v in model.variables:
        if v.size == 1 or fmi_version == 3:  # FMI 1 and 2 name array elements a[0], a[1] ...
            out.append((v.name, v, vr, offsets[v.name]))
            vr += 1
        else:
            for i in range(v.size):
                out.append((f"{v.name}[{i}]", v, vr, offsets[v.name] + i))
                vr += 1
    return out


def _c_name(name: str) -> str:
    return name.replace("(", "_").replace(")", "").replace("[", "_").replace("]", "")


def _fmt(x: float) -> str:
    return repr(float(x))


def _start_number(v: FmuVariable, index: int | None = None) -> float:
    if v.type == "String":
        return 0.0
    start = v.start[index or 0] if isinstance(v.start, tuple) else v.start
    return float(start)


def variables_header(model: FmuModel, fmi_version: int, guid: str) -> str:
    """The generated ``variables.h``: offsets, start values and the value-reference table."""
    offsets = model.offsets()
    n_reals = sum(v.size for v in model.variables)
    strings = [v for v in model.variables if v.type == "String"]
    lines = [
        f"/* generated by plant_models.fmus for {model.name}, FMI {fmi_version}.0: do not edit */",
        "#include <math.h>",
        "#include <stddef.h>",
        '#include "model.h"',
    ]
    for v in model.variables:
        lines.append(f"#define OFF_{_c_name(v.name)} {offsets[v.name]}")
    for slot, v in enumerate(strings):
        lines.append(f"#define STR_{_c_name(v.name)} {slot}")
    starts = []
    for v in model.variables:
        starts.extend(_start_number(v, i) for i in range(v.size))
    lines.append(f"const size_t N_START = {n_reals};")
    lines.append(f"const size_t N_REALS = {n_reals + model.internal_reals};")
    if not model.lifecycle:
        lines.append("int model_instantiate(ModelInstance *m) { (void)m; return MODEL_OK; }")
        lines.append("int model_restart(ModelInstance *m) { (void)m; return MODEL_OK; }")
        lines.append("void model_free(ModelInstance *m) { (void)m; }")
    lines.append(f"const size_t N_EVENT_INDICATORS = {len(model.event_indicators)};")
    lines.append(f"const size_t N_STRINGS = {len(strings)};")
    lines.append(
        "const char *START_STRINGS[] = {"
        + ", ".join(
            '"' + str(v.start).replace("\\", "\\\\").replace('"', '\\"') + '"' for v in strings
        )
        + ("" if strings else "NULL")
        + "};"
    )
    lines.append(f'const char *MODEL_GUID = "{guid}";')
    lines.append("const double START_VALUES[] = {" + ", ".join(_fmt(x) for x in starts) + "};")
    rows = []
    for name, v, vr, offset in _elements(model, fmi_version):
        count = v.size if fmi_version == 3 else 1
        where = strings.index(v) if v.type == "String" else offset
        low = "-INFINITY" if v.min is None or v.min == -math.inf else _fmt(float(v.min))
        high = "INFINITY" if v.max is None or v.max == math.inf else _fmt(float(v.max))
        rows.append(
            f"    {{{vr}u, {where}, {count}, {v.set_code}, {TYPE_CODES[v.type]}, {low}, {high}, "
            f"{int(v.finite)}}}, /* {name} */"
        )
    lines.append("const VariableInfo VARIABLES[] = {\n" + "\n".join(rows) + "\n};")
    time_vr = len(rows) if fmi_version == 3 else 0xFFFFFFFF
    lines.append(f"const unsigned int TIME_VR = {time_vr}u; /* FMI 3's independent variable */")
    lines.append(f"const size_t N_VARIABLES = {len(rows)};")
    return "\n".join(lines) + "\n"


def _calculated_output(v: FmuVariable) -> bool:
    return v.causality == "output" and v.initial == "calculated"


def _has_start(v: FmuVariable) -> bool:
    """Derivatives and calculated variables have no start value."""
    return v.derivative_of is None and v.initial != "calculated"


_ELEMENT = {  # the XML element of each type, by FMI version
    1: {
        "Float64": "Real",
        "Float32": "Real",
        "Int32": "Integer",
        "Boolean": "Boolean",
        "Enumeration": "Enumeration",
        "String": "String",
    },
    2: {
        "Float64": "Real",
        "Float32": "Real",
        "Int32": "Integer",
        "Boolean": "Boolean",
        "Enumeration": "Enumeration",
        "String": "String",
    },
    3: {t: t for t in TYPE_CODES},
}


def _start_text(v: FmuVariable, value: object) -> str:
    if v.type == "Boolean":
        return "true" if value else "false"
    if v.type in ("Int32", "Enumeration"):
        return str(int(value))
    if v.type == "String":
        return str(value)
    return _fmt(value)


def _unit_definitions(model: FmuModel, fmi_version: int) -> list[str]:
    """``<UnitDefinitions>`` naming every unit a variable declares (FMI 1.0 calls them base
    units)."""
    units = sorted({v.unit for v in model.variables if v.unit})
    if not units:
        return []
    element = "BaseUnit unit" if fmi_version == 1 else "Unit name"
    return [
        "  <UnitDefinitions>",
        *(f"    <{element}={quoteattr(u)}/>" for u in units),
        "  </UnitDefinitions>",
    ]


def _enum_type(v: FmuVariable) -> str:
    return f"{v.name}_type"


def _type_definitions(model: FmuModel, fmi_version: int) -> list[str]:
    enums = [v for v in model.variables if v.type == "Enumeration"]
    if not enums:
        return []
    lines = ["  <TypeDefinitions>"]
    for v in enums:
        if fmi_version == 1:
            items = "".join(f"<Item name={quoteattr(i)}/>" for i in v.items)
            lines.append(
                "    <Type "
                f'name="{_enum_type(v)}"><EnumerationType>{items}</EnumerationType></Type>'
            )
        elif fmi_version == 2:
            items = "".join(
                f'<Item name={quoteattr(i)} value="{k}"/>' for k, i in enumerate(v.items, start=1)
            )
            lines.append(
                "    <SimpleType "
                f'name="{_enum_type(v)}"><Enumeration>{items}</Enumeration></SimpleType>'
            )
        else:
            items = "".join(
                f'<Item name={quoteattr(i)} value="{k}"/>' for k, i in enumerate(v.items, start=1)
            )
            lines.append(f'    <EnumerationType name="{_enum_type(v)}">{items}</EnumerationType>')
    lines.append("  </TypeDefinitions>")
    return lines


_FMI1_CAUSALITY = {
    "input": "input",
    "output": "output",
    "parameter": "internal",
    "local": "internal",
}
_FMI1_VARIABILITY = {
    "fixed": "parameter",
    "tunable": "parameter",
    "continuous": "continuous",
    "discrete": "discrete",
}


def _attributes(name: str, v: FmuVariable, vr: int, fmi_version: int) -> str:
    """The attributes every variable element has."""
    if fmi_version == 1:
        causality, variability = _FMI1_CAUSALITY[v.causality], _FMI1_VARIABILITY[v.variability]
        if v.type != "Float64" and v.type != "Float32" and variability == "continuous":
            variability = "discrete"
        attrs = (
            f'name={quoteattr(name)} valueReference="{vr}" causality="{causality}" '
            f'variability="{variability}"'
        )
    else:
        variability = v.variability
        if v.type not in ("Float64", "Float32") and variability == "continuous":
            variability = "discrete"  # only floating-point variables can be continuous
        attrs = (
            f'name={quoteattr(name)} valueReference="{vr}" causality="{v.causality}" '
            f'variability="{variability}"'
        )
        if v.initial:
            attrs += f' initial="{v.initial}"'
    if v.description:
        attrs += f" description={quoteattr(v.description)}"
    return attrs


def _header(model: FmuModel, fmi_version: int, guid: str, interface: str) -> list[str]:
    """The root element's opening tag and the interface elements."""
    ident = model.name
    root = (
        f'<fmiModelDescription fmiVersion="{fmi_version}.0" modelName="{ident}" '
        f'description={quoteattr(model.description)} generationTool="esn-fmu" '
        f'variableNamingConvention="structured"'
    )
    if fmi_version == 1:
        n_states = sum(1 for v in model.variables if v.state)
        return [
            root + f' modelIdentifier="{ident}" guid="{guid}" '
            f'numberOfContinuousStates="{n_states if interface == "me" else 0}" '
            f'numberOfEventIndicators="{len(model.event_indicators) if interface == "me" else 0}">'
        ]
    state = "true" if model.can_get_and_set_state else "false"
    variable = "true" if model.variable_step else "false"
    if fmi_version == 2:
        lines = [root + f' guid="{guid}" numberOfEventIndicators="{len(model.event_indicators)}">']
        files = "".join(f"<File name={quoteattr(f)}/>" for f in c_sources(model, 2))
        capabilities = f'canGetAndSetFMUstate="{state}" canSerializeFMUstate="{state}"'
        if model.model_exchange:
            lines.append(
                f'  <ModelExchange modelIdentifier="{ident}" {capabilities}>'
                f"<SourceFiles>{files}</SourceFiles></ModelExchange>"
            )
        lines.append(
            f'  <CoSimulation modelIdentifier="{ident}" '
            f'canHandleVariableCommunicationStepSize="{variable}" '
            f'canBeInstantiatedOnlyOncePerProcess="false" {capabilities}>'
            f"<SourceFiles>{files}</SourceFiles></CoSimulation>"
        )
        return lines
    lines = [root + f' instantiationToken="{guid}">']
    capabilities = f'canGetAndSetFMUState="{state}" canSerializeFMUState="{state}"'
    if model.model_exchange:
        lines.append(
            f'  <ModelExchange modelIdentifier="{ident}" needsCompletedIntegratorStep="true" '
            f"{capabilities}/>"
        )
    lines.append(
        f'  <CoSimulation modelIdentifier="{ident}" '
        f'canHandleVariableCommunicationStepSize="{variable}" '
        f'canBeInstantiatedOnlyOncePerProcess="false" hasEventMode="false" {capabilities}/>'
    )
    return lines


def c_sources(model: FmuModel, fmi_version: int) -> list[str]:
    """The C files an FMU of ``model`` compiles (in its ``sources/``): the framework's shared
    helpers, its FMI version's API, the model's own files."""
    return [p.name for p in _model_sources(model, fmi_version) if p.suffix == ".c"]


def build_description(model: FmuModel) -> str:
    """FMI 3's ``sources/buildDescription.xml``: what an importer compiles to rebuild the binary
    (``fmpy.build.build_platform_binary``, for one)."""
    files = "\n".join(f"      <SourceFile name={quoteattr(f)}/>" for f in c_sources(model, 3))
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            '<fmiBuildDescription fmiVersion="3.0">',
            f'  <BuildConfiguration modelIdentifier="{model.name}">',
            '    <SourceFileSet language="C99">',
            files,
            "    </SourceFileSet>",
            "  </BuildConfiguration>",
            "</fmiBuildDescription>",
            "",
        ]
    )


def _variable_fmi12(
    name: str, v: FmuVariable, vr: int, fmi_version: int, index: dict[str, int]
) -> str:
    attrs = _attributes(name, v, vr, fmi_version)
    element = _ELEMENT[fmi_version][v.type]
    value = v.start[int(name.split("[")[1][:-1])] if isinstance(v.start, tuple) else v.start
    inner = (f' declaredType="{_enum_type(v)}"' if v.type == "Enumeration" else "") + v.bounds()
    if v.derivative_of and fmi_version == 2:
        inner += f' derivative="{index[v.derivative_of]}"'
    elif _has_start(v) or fmi_version == 1:
        if v.derivative_of is None and not _calculated_output(v):
            inner += f" start={quoteattr(_start_text(v, value))}"
            if fmi_version == 1 and v.causality in ("input", "parameter"):
                inner += ' fixed="true"'
    return f"    <ScalarVariable {attrs}><{element}{inner}/></ScalarVariable>"


def _variable_fmi3(name: str, v: FmuVariable, vr: int, name_to_vr: dict[str, int]) -> str:
    attrs = _attributes(name, v, vr, 3) + v.bounds()
    if v.type == "Enumeration":
        attrs += f' declaredType="{_enum_type(v)}"'
    children = f'<Dimension start="{v.size}"/>' if v.size > 1 else ""
    if v.derivative_of:
        attrs += f' derivative="{name_to_vr[v.derivative_of]}"'
    elif _has_start(v):
        if v.type == "String":
            children += f"<Start value={quoteattr(str(v.start))}/>"
        else:
            values = v.start if isinstance(v.start, tuple) else (v.start,)
            attrs += f' start="{" ".join(_start_text(v, x) for x in values)}"'
    return (
        f"    <{v.type} {attrs}>{children}</{v.type}>" if children else f"    <{v.type} {attrs}/>"
    )


def model_description(model: FmuModel, fmi_version: int, guid: str, interface: str = "cs") -> str:
    """The ``modelDescription.xml`` of ``model`` for FMI 1.0, 2.0 or 3.0.

    FMI 1.0 FMUs offer one interface each (``interface`` = ``"cs"`` or ``"me"``); FMI 2.0 and
    3.0 FMUs offer co-simulation and, for continuous models, model exchange.
    """
    elems = _elements(model, fmi_version)
    name_to_vr = {name: vr for name, _, vr, _ in elems}
    index = {name: i for i, (name, _, _, _) in enumerate(elems, start=1)}
    if fmi_version in (1, 2):
        variables = [_variable_fmi12(name, v, vr, fmi_version, index) for name, v, vr, _ in elems]
    else:
        variables = [_variable_fmi3(name, v, vr, name_to_vr) for name, v, vr, _ in elems]
        variables.append(
            f'    <Float64 name="time" valueReference="{len(elems)}" causality="independent" '
            'variability="continuous" description="simulation time"/>'
        )
    structure: list[str] = []
    if fmi_version == 2:
        outputs = [index[n] for n, v, _, _ in elems if v.causality == "output"]
        derivs = [index[n] for n, v, _, _ in elems if v.derivative_of]
        initial = sorted([index[n] for n, v, _, _ in elems if _calculated_output(v)] + derivs)
        structure = (
            ["  <ModelStructure>", "    <Outputs>"]
            + [f'      <Unknown index="{i}"/>' for i in outputs]
            + ["    </Outputs>"]
        )
        if derivs:
            structure += (
                ["    <Derivatives>"]
                + [f'      <Unknown index="{i}"/>' for i in derivs]
                + ["    </Derivatives>"]
            )
        if initial:
            structure += (
                ["    <InitialUnknowns>"]
                + [f'      <Unknown index="{i}"/>' for i in initial]
                + ["    </InitialUnknowns>"]
            )
        structure.append("  </ModelStructure>")
    elif fmi_version == 3:
        outputs = [vr for _, v, vr, _ in elems if v.causality == "output"]
        derivs = [vr for _, v, vr, _ in elems if v.derivative_of]
        initial = [vr for _, v, vr, _ in elems if _calculated_output(v)] + derivs
        structure = ["  <ModelStructure>"]
        structure += [f'    <Output valueReference="{vr}"/>' for vr in outputs]
        structure += [f'    <ContinuousStateDerivative valueReference="{vr}"/>' for vr in derivs]
        structure += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in sorted(initial)]
        structure += [
            f'    <EventIndicator valueReference="{name_to_vr[n]}"/>'
            for n in model.event_indicators
        ]
        structure.append("  </ModelStructure>")
    else:  # FMI 1.0: the interface is the Implementation element (co-simulation) or its absence
        if interface == "cs":
            structure = [
                "  <Implementation>",
                "    <CoSimulation_StandAlone>",
                '      <Capabilities canHandleVariableCommunicationStepSize="true" '
                'canHandleEvents="true"/>',
                "    </CoSimulation_StandAlone>",
                "  </Implementation>",
            ]
    stop = f' stopTime="{_fmt(model.stop_time)}"' if model.stop_time is not None else ""
    experiment = (
        f'  <DefaultExperiment startTime="0.0"{stop}/>'
        if fmi_version == 1  # FMI 1.0 has no step size
        else f'  <DefaultExperiment startTime="0.0"{stop} stepSize="{_fmt(model.step_size)}"/>'
    )
    return "\n".join(
        [
            '<?xml version="1.0" encoding="UTF-8"?>',
            *_header(model, fmi_version, guid, interface),
            *_unit_definitions(model, fmi_version),
            *_type_definitions(model, fmi_version),
            experiment,
            "  <ModelVariables>",
            *variables,
            "  </ModelVariables>",
            *structure,
            "</fmiModelDescription>",
            "",
        ]
    )


def variants() -> list[tuple[str, int, str | None]]:
    """Every FMU the models build as: ``(name, fmi_version, interface)``; FMI 1.0 once per
    interface."""
    out: list[tuple[str, int, str | None]] = []
    for name, model in MODELS.items():
        out += [(name, 1, i) for i in (("cs", "me") if model.model_exchange else ("cs",))]
        out += [(name, 2, None), (name, 3, None)]
    return out


def cache_dir() -> Path:
    """Where built FMUs are cached: ``$ESN_FMU_CACHE`` or ``~/.cache/esn-fmu/fmus``."""
    return Path(os.environ.get("ESN_FMU_CACHE", Path.home() / ".cache" / "esn-fmu" / "fmus"))


def _headers_dir() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def _compiler() -> list[str]:
    """The C compiler's command: ``$CC`` (which may carry arguments, ``ccache gcc``), else ``cc``
    or ``gcc`` on the PATH; one that cannot be run is a :class:`FmuBuildError` saying so."""
    given = os.environ.get("CC")
    command = shlex.split(given) if given else [shutil.which("cc") or shutil.which("gcc") or ""]
    if not command or not command[0]:
        raise FmuBuildError(
            "no C compiler found: FMUs are compiled for this platform. Install one "
            "(Debian/Ubuntu: apt-get install gcc; macOS: xcode-select --install) or set CC"
        )
    if shutil.which(command[0]) is None:
        raise FmuBuildError(f"the C compiler CC={given!r} cannot be run: {command[0]} is not found")
    return command


def build_fmu(
    name: str,
    fmi_version: int = 2,
    *,
    interface: str | None = None,
    out: str | os.PathLike[str] | None = None,
    force: bool = False,
) -> Path:
    """Build (or take from the cache) the FMU of model ``name`` for FMI ``fmi_version`` (1, 2 or 3).

    An FMI 1.0 FMU offers one interface: ``interface`` = ``"cs"`` or ``"me"`` (default: model
    exchange for continuous models, else co-simulation); FMI 2.0 and 3.0 FMUs offer both
    (model exchange for continuous models only) and take no ``interface``.
    Returns the path of the ``.fmu`` file (in the cache unless ``out`` names a directory).
    """
    if name not in MODELS:
        raise KeyError(f"unknown FMU model {name!r}: choose one of {', '.join(MODELS)}")
    if fmi_version not in (1, 2, 3):
        raise ValueError(f"fmi_version={fmi_version!r}: choose 1, 2 or 3")
    model = MODELS[name]
    if fmi_version == 1:
        interface = interface or ("me" if model.model_exchange else "cs")
        if interface not in ("cs", "me") or (interface == "me" and not model.model_exchange):
            raise ValueError(
                f"interface={interface!r}: the {name} model builds as FMI 1.0 "
                f"{'cs or me' if model.model_exchange else 'cs'}"
            )
    elif interface is not None:
        raise ValueError(
            "interface= chooses between the two FMI 1.0 kinds; FMI 2.0 and 3.0 FMUs offer both"
        )
    key = _build_key(model, fmi_version, interface or "")
    guid = "{" + str(uuid.UUID(key * 2)) + "}"
    file_name = f"{name}-fmi{fmi_version}{interface or ''}.fmu"
    cached = cache_dir() / key / file_name
    try:  # built once per key in the cache; ``out`` gets a copy
        if force or not cached.is_file():
            cached.parent.mkdir(parents=True, exist_ok=True)
            build_model(model, fmi_version, cached, guid=guid, interface=interface or "cs")
    except OSError:
        if out is None:
            raise
        cached = None  # a cache this process cannot write: ``out`` is built straight
    if out is None:
        return cached
    target = Path(out) / file_name
    target.parent.mkdir(parents=True, exist_ok=True)
    if cached is None:
        build_model(model, fmi_version, target, guid=guid, interface=interface or "cs")
        return target
    partial = target.with_name(f".{file_name}.{os.getpid()}.tmp")
    try:
        shutil.copyfile(cached, partial)
        os.replace(partial, target)
    finally:
        partial.unlink(missing_ok=True)
    return target


_FLAGS = ("-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Werror=implicit-function-declaration")


def _model_sources(model: FmuModel, fmi_version: int) -> list[Path]:
    """The framework's and the model's files (headers the models share: tank.h, zoo.h)."""
    folder = SOURCE_DIR / model.folder
    own = [folder / model.source, *(folder / f for f in model.extra_sources)]
    return [
        SOURCE_DIR / "framework" / "model.h",
        SOURCE_DIR / "framework" / "common.c",
        SOURCE_DIR / "framework" / "sha256.h",
        SOURCE_DIR / "framework" / "sha256.c",
        SOURCE_DIR / "framework" / f"fmi{fmi_version}_plant.c",
        *own,
        *sorted(folder.glob("*.h")),
    ]


def _build_key(model: FmuModel, fmi_version: int, *extra: str | bytes) -> str:
    """The hash a build is cached under: the sources, this generator, the description, the
    compiler command and ``extra``."""
    digest = hashlib.sha256()
    for part in [
        *(p.read_bytes() for p in _model_sources(model, fmi_version)),
        Path(__file__).read_bytes(),  # the XML and header generation
        repr(model).encode(),
        " ".join(_compiler() + list(_FLAGS)).encode(),
        *(x.encode() if isinstance(x, str) else x for x in extra),
    ]:
        digest.update(part)
    return digest.hexdigest()[:16]


def build_model(
    model: FmuModel,
    fmi_version: int,
    target: Path,
    *,
    guid: str,
    interface: str = "cs",
    headers: dict[str, str] | None = None,
    resources: dict[str, bytes] | None = None,
    flags: tuple[str, ...] = (),
) -> None:
    """Compile ``model`` for this platform and write its FMU to ``target`` (atomically).

    ``headers`` are generated C headers (name -> text) compiled with it and shipped in
    ``sources/`` beside ``variables.h``; ``resources`` are files (name -> bytes) for
    ``resources/``; ``flags`` are extra compiler flags for this build only (the shipped sources
    must build without them). The FMU ships its sources (FMI 2 ``<SourceFiles>``, FMI 3
    ``sources/buildDescription.xml``), so an importer can rebuild it for another platform.
    """
    sources = _model_sources(model, fmi_version)
    folder = SOURCE_DIR / model.folder
    with tempfile.TemporaryDirectory(prefix="esn-fmu-build-") as tmp:
        tmp_path = Path(tmp)
        generated = {"variables.h": variables_header(model, fmi_version, guid), **(headers or {})}
        for file_name, text in generated.items():
            (tmp_path / file_name).write_text(text)
        binary_dir = tmp_path / "fmu" / "binaries" / platform_folder(fmi_version)
        binary_dir.mkdir(parents=True)
        library = binary_dir / f"{model.name}{'.dylib' if sys.platform == 'darwin' else '.so'}"
        compile_cmd = [
            *_compiler(),
            *_FLAGS,
            *flags,
            "-Wno-format-security",
            f"-DMODEL_IDENTIFIER={model.name}",
            f"-I{tmp_path}",
            f"-I{SOURCE_DIR / 'framework'}",
            f"-I{_headers_dir()}",
            f"-I{folder}",
            *(str(src) for src in sources if src.suffix == ".c"),
            "-o",
            str(library),
            "-lm",
        ]
        try:
            result = subprocess.run(compile_cmd, capture_output=True, text=True)
        except OSError as exc:
            raise FmuBuildError(f"the C compiler {compile_cmd[0]!r} cannot be run: {exc}") from None
        if result.returncode != 0:
            raise FmuBuildError(
                f"compiling the {model.name} FMU failed:\n{' '.join(compile_cmd)}\n{result.stderr}"
            )
        if not library.is_file() or library.stat().st_size == 0:
            raise FmuBuildError(
                f"the C compiler {compile_cmd[0]!r} exited 0 but wrote no {library.name}: it is "
                f"not a C compiler esn-fmu can use\n{' '.join(compile_cmd)}"
            )
        (tmp_path / "fmu" / "modelDescription.xml").write_text(
            model_description(model, fmi_version, guid, interface)
        )
        shipped = tmp_path / "fmu" / "sources"
        shipped.mkdir()
        for src in sources:
            shutil.copy(src, shipped / src.name)
        for file_name, text in generated.items():
            (shipped / file_name).write_text(text)
        if fmi_version == 3:
            (shipped / "buildDescription.xml").write_text(build_description(model))
        for file_name, data in (resources or {}).items():
            dest = tmp_path / "fmu" / "resources" / file_name
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(data)
        target.parent.mkdir(parents=True, exist_ok=True)
        partial = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        try:
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
                for file in sorted((tmp_path / "fmu").rglob("*")):
                    if file.is_file():
                        zf.write(file, file.relative_to(tmp_path / "fmu").as_posix())
            os.replace(partial, target)
        finally:
            partial.unlink(missing_ok=True)
    logger.info("built %s", target)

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

import os
import uuid
from pathlib import Path

from .fmu_build import (
    FmuBuildError,
    FmuModel,
    FmuVariable,
    build_model,
    cache_dir,
    platform_folder,
)
from .fmu_build.build import build_key, copy_into  # a build's cache key; its copy out
from .mimo import MIMO_MODELS, MimoModel, MimoSignal
from .nonlinear import NONLINEAR_1 as _NONLINEAR_1
from .nonlinear import NONLINEAR_2 as _NONLINEAR_2

__all__ = [
    "FmuVariable",
    "FmuModel",
    "MODELS",
    "ZOO",
    "CLASSES",
    "MIMO_ZOO",
    "build_fmu",
    "build_model",
    "cache_dir",
    "FmuBuildError",
    "platform_folder",
    "variants",
]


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


def _delay_line(delayed: str, description: str) -> tuple[FmuVariable, FmuVariable]:
    """A transport delay's locals (``zoo_delay`` in ``zoo.h``): the last 17 steps' inputs, and
    the one that arrives now as ``delayed``."""
    line = FmuVariable(
        "delay_line",
        "local",
        (0.0,) * 17,
        initial="exact",
        unit="%",
        description="the inputs of the last 17 steps",
    )
    return line, FmuVariable(
        delayed, "local", 0.0, initial="exact", unit="%", description=description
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
                *_delay_line("u_delayed", "the input that reaches the load"),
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

CLASSES: dict[str, FmuModel] = {
    m.name: m
    for m in (
        _zoo(
            "cooler",
            "Cooler: tau dT/dt = T_in - T - gain v(t - dead_time), y = T (a negative gain, a "
            "transport delay, a start away from rest)",
            step_size=2.0,
            stop_time=6000.0,
            input=_signal("u", 0.0, "%", 0.0, 100.0, None, "cooling-water valve v"),
            # what a user knows of an export: its unit
            output=_signal("y", 70.0, "degC", None, None, None, "outlet temperature T"),
            variables=(
                _state("T", 70.0, "degC", "outlet temperature (state), hot at the start"),
                _param("T_in", 50.0, "degC", "inlet temperature"),
                _param("gain", 0.3, "degC/%", "cooling per % of valve opening"),
                _param("tau", 40.0, "s", "time constant"),
                _param("dead_time", 10.0, "s", "transport delay (whole steps, at most 16)"),
                *_delay_line("v_delayed", "the opening whose water reaches the exchanger"),
            ),
        ),
        _zoo(
            "mass_spring",
            "A lightly damped mass on a spring: mass x'' = F - damping x' - stiffness x, y = x "
            "(momentum)",
            step_size=0.05,
            stop_time=300.0,
            input=_signal("u", 0.0, "N", -10.0, 10.0, None, "force F"),
            output=_signal("y", 0.0, "m", None, None, None, "position x"),
            variables=(
                _state("x", 0.0, "m", "position"),
                _state("v", 0.0, "m/s", "velocity"),
                _param("mass", 1.0, "kg"),
                _param("damping", 0.4, "N.s/m", "a damping ratio of 0.1"),
                _param("stiffness", 4.0, "N/m", "a natural frequency of 2 rad/s"),
                _param("F_max", 10.0, "N", "largest force"),
            ),
        ),
    )
}
"""Plants of the classes tool exports are full of, declaring only what a user knows (the
actuator's range and the output's unit): commissioning's test bench (docs/commissioning.md)."""
MODELS.update(CLASSES)

_MIMO_SOURCES = {"quadruple_tank_nmp": "quadruple_tank"}
"""The MIMO plants that share another's C source (their parameters differ)."""


def _mimo_fmu(model: MimoModel, name: str | None = None, *, outputs: bool = True) -> FmuModel:
    """A MIMO plant of :mod:`plant_models.mimo` as an FMU of the zoo: its inputs, outputs, states
    (with their derivatives, for model exchange), parameters and CS substeps, each declared as the
    model declares it (``outputs=False``: the outputs declare their unit only, as many exports
    do); ``name``: another name for the FMU (its source stays the model's)."""

    def signal(s: MimoSignal, causality: str) -> FmuVariable:
        declared = outputs or causality == "input"
        return FmuVariable(
            s.name,
            causality,
            s.start,
            initial=None if causality == "input" else "calculated",
            unit=s.unit,
            min=s.min if declared else None,
            max=s.max if declared else None,
            nominal=s.nominal if declared else None,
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
        name=name or model.name,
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
CLASSES["blend"] = _mimo_fmu(MIMO_MODELS["mixing_tank"], "blend", outputs=False)
"""A 2 x 2 blend whose cold valve lowers the temperature (a negative coupling), its outputs
declaring only their units: the mixing tank as such an export."""
MODELS["blend"] = CLASSES["blend"]


def variants() -> list[tuple[str, int, str | None]]:
    """Every FMU the models build as: ``(name, fmi_version, interface)``; FMI 1.0 once per
    interface."""
    out: list[tuple[str, int, str | None]] = []
    for name, model in MODELS.items():
        out += [(name, 1, i) for i in (("cs", "me") if model.model_exchange else ("cs",))]
        out += [(name, 2, None), (name, 3, None)]
    return out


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
    key = build_key(model, fmi_version, interface or "")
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
    if cached is None:
        target = Path(out) / file_name
        target.parent.mkdir(parents=True, exist_ok=True)
        build_model(model, fmi_version, target, guid=guid, interface=interface or "cs")
        return target
    return copy_into(cached, out)

"""Plants with several inputs and outputs, in engineering units, as continuous-time models.

Each :class:`MimoModel` is the reference a C FMU of the zoo is checked against
(``plant_models/fmu/zoo/<name>.c``, built by :mod:`plant_models.fmus`): the same states,
parameters, declared ranges and the same integration (``substeps`` classical Runge-Kutta 4 steps
per sample, the framework's ``rk4_step`` operation for operation), batch axis (seeds) first:

* ``quadruple_tank`` and ``quadruple_tank_nmp``: the quadruple-tank process of K. H. Johansson,
  "The quadruple-tank process: a multivariable laboratory process with an adjustable zero", IEEE
  Transactions on Control Systems Technology 8(3), 2000, with the published parameters (its
  table 1) of the minimum-phase setting ``P-`` and of the non-minimum-phase setting ``P+`` (its
  table 2), starting at the published operating point: two pumps ``v1``, ``v2`` [V] fill the
  lower tanks ``h1``, ``h2`` [cm] directly and, crosswise, through the upper tanks ``h3``,
  ``h4``; the valve ratios ``gamma1``, ``gamma2`` set the zero (``gamma1 + gamma2 > 1``:
  minimum phase);
* ``two_zone``: two rooms heated by ``P1``, ``P2`` [W], coupled through a shared wall
  (``T1``, ``T2`` [K]);
* ``mixing_tank``: a tank whose level ``h`` [m] and temperature ``T`` [degC] are set by a hot
  and a cold valve (``v_hot``, ``v_cold`` [%]), strongly coupled: both valves move both outputs.

The two-zone and the mixing plant's parameters are ours (``docs/mimo.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

__all__ = ["MimoSignal", "MimoModel", "MIMO_MODELS", "mimo_model"]


@dataclass(frozen=True, slots=True)
class MimoSignal:
    """An input, an output or a state: its name, start value and unit, and (inputs and outputs)
    the range it declares (``None``: not declared) and its nominal value."""

    name: str
    start: float
    unit: str
    description: str
    min: float | None = None
    max: float | None = None
    nominal: float | None = None


@dataclass(frozen=True)
class MimoModel:
    """A continuous-time plant ``dx/dt = f(x, u; p)``, ``y = g(x; p)`` sampled every
    ``step_size`` (see the module docstring)."""

    name: str
    description: str
    inputs: tuple[MimoSignal, ...]
    outputs: tuple[MimoSignal, ...]
    states: tuple[MimoSignal, ...]
    parameters: tuple[tuple[str, float, str, str], ...]
    """``(name, value, unit, description)`` of each parameter."""
    derivatives: Callable[[np.ndarray, np.ndarray, dict[str, float]], np.ndarray] = field(
        repr=False
    )
    """``f``: states ``(n, n_states)``, inputs ``(n, m)`` -> ``(n, n_states)``."""
    output: Callable[[np.ndarray, dict[str, float]], np.ndarray] = field(repr=False)
    """``g``: states ``(n, n_states)`` -> outputs ``(n, p)``."""
    step_size: float
    stop_time: float
    substeps: int = 10

    @property
    def m(self) -> int:
        return len(self.inputs)

    @property
    def p(self) -> int:
        return len(self.outputs)

    def parameter_values(self, **changes: float) -> dict[str, float]:
        """The parameters by name, with ``changes``."""
        values = {name: value for name, value, _, _ in self.parameters}
        unknown = sorted(set(changes) - set(values))
        if unknown:
            raise KeyError(f"{self.name} has no parameter {unknown}: it has {sorted(values)}")
        return {**values, **{k: float(v) for k, v in changes.items()}}

    def start_states(self, n: int) -> np.ndarray:
        return np.tile(np.array([s.start for s in self.states], dtype=np.float64), (n, 1))

    def rest_inputs(self) -> np.ndarray:
        """The inputs the plant rests at (their start values), ``(m,)``."""
        return np.array([s.start for s in self.inputs], dtype=np.float64)

    def advance(
        self, x: np.ndarray, u: np.ndarray, params: dict[str, float], h: float | None = None
    ) -> np.ndarray:
        """The states after one sample ``h`` (default ``step_size``) with the inputs ``u`` held:
        ``substeps`` RK4 steps, as the FMU's ``doStep`` takes them."""
        h = self.step_size if h is None else h
        n = max(int(params.get("substeps", self.substeps)), 1)
        for _ in range(n):
            x = _rk4_step(self.derivatives, x, u, params, h / n)
        return x


def _rk4_step(f, x0: np.ndarray, u: np.ndarray, p: dict[str, float], h: float) -> np.ndarray:
    """One classical Runge-Kutta 4 step, in the framework's order (``rk4_step`` in common.c)."""
    k1 = f(x0, u, p)
    k2 = f(x0 + 0.5 * h * k1, u, p)
    k3 = f(x0 + 0.5 * h * k2, u, p)
    k4 = f(x0 + h * k3, u, p)
    return x0 + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _clip(x: np.ndarray, low: float, high: float) -> np.ndarray:
    """The C models' ``clamp``: ``low`` below it, ``high`` above it (NaN stays NaN)."""
    return np.where(x < low, low, np.where(x > high, high, x))


def _quadruple_tank(x: np.ndarray, u: np.ndarray, p: dict[str, float]) -> np.ndarray:
    g = p["g"]
    h = np.maximum(x, 0.0)
    v1, v2 = _clip(u[:, 0], 0.0, p["v_max"]), _clip(u[:, 1], 0.0, p["v_max"])
    q1, q2 = p["k1"] * v1, p["k2"] * v2
    out = [p[f"a{i}"] * np.sqrt(2.0 * g * h[:, i - 1]) for i in (1, 2, 3, 4)]
    dx = np.empty_like(x)
    dx[:, 0] = (-out[0] + out[2] + p["gamma1"] * q1) / p["A1"]
    dx[:, 1] = (-out[1] + out[3] + p["gamma2"] * q2) / p["A2"]
    dx[:, 2] = (-out[2] + (1.0 - p["gamma2"]) * q2) / p["A3"]
    dx[:, 3] = (-out[3] + (1.0 - p["gamma1"]) * q1) / p["A4"]
    return dx


def _lower_levels(x: np.ndarray, p: dict[str, float]) -> np.ndarray:
    return x[:, :2].copy()


def _quadruple(name: str, setting: str, h0, v0, k, gamma) -> MimoModel:
    level = "cm"
    return MimoModel(
        name=name,
        description=(
            f"Quadruple-tank process (Johansson 2000), {setting} setting: two pumps fill the two "
            "lower tanks directly and crosswise through the upper tanks; y = the lower levels"
        ),
        inputs=(
            MimoSignal("v1", v0[0], "V", "pump 1 voltage", 0.0, 10.0, 5.0),
            MimoSignal("v2", v0[1], "V", "pump 2 voltage", 0.0, 10.0, 5.0),
        ),
        outputs=(
            MimoSignal("h1", h0[0], level, "level of lower tank 1", 0.0, 20.0, 10.0),
            MimoSignal("h2", h0[1], level, "level of lower tank 2", 0.0, 20.0, 10.0),
        ),
        states=tuple(
            MimoSignal(f"x{i + 1}", h0[i], level, f"level of tank {i + 1} (state)")
            for i in range(4)
        ),
        parameters=(
            ("A1", 28.0, "cm2", "cross-section of tank 1"),
            ("A2", 32.0, "cm2", "cross-section of tank 2"),
            ("A3", 28.0, "cm2", "cross-section of tank 3"),
            ("A4", 32.0, "cm2", "cross-section of tank 4"),
            ("a1", 0.071, "cm2", "outlet cross-section of tank 1"),
            ("a2", 0.057, "cm2", "outlet cross-section of tank 2"),
            ("a3", 0.071, "cm2", "outlet cross-section of tank 3"),
            ("a4", 0.057, "cm2", "outlet cross-section of tank 4"),
            ("g", 981.0, "cm/s2", "acceleration of gravity"),
            ("k1", k[0], "cm3/(V.s)", "pump 1 flow per volt"),
            ("k2", k[1], "cm3/(V.s)", "pump 2 flow per volt"),
            ("gamma1", gamma[0], "1", "share of pump 1's flow to tank 1 (the rest to tank 4)"),
            ("gamma2", gamma[1], "1", "share of pump 2's flow to tank 2 (the rest to tank 3)"),
            ("v_max", 10.0, "V", "largest pump voltage"),
        ),
        derivatives=_quadruple_tank,
        output=_lower_levels,
        step_size=1.0,
        stop_time=3000.0,
        substeps=10,
    )


def _two_zone(x: np.ndarray, u: np.ndarray, p: dict[str, float]) -> np.ndarray:
    P1, P2 = _clip(u[:, 0], 0.0, p["P_max"]), _clip(u[:, 1], 0.0, p["P_max"])
    T1, T2, T_amb = x[:, 0], x[:, 1], p["T_amb"]
    wall = (T1 - T2) / p["R_12"]
    dx = np.empty_like(x)
    dx[:, 0] = (P1 - (T1 - T_amb) / p["R_1"] - wall) / p["C_1"]
    dx[:, 1] = (P2 - (T2 - T_amb) / p["R_2"] + wall) / p["C_2"]
    return dx


def _temperatures(x: np.ndarray, p: dict[str, float]) -> np.ndarray:
    return x.copy()


def _mixing_tank(x: np.ndarray, u: np.ndarray, p: dict[str, float]) -> np.ndarray:
    q_hot = p["q_max"] * _clip(u[:, 0], 0.0, 100.0) / 100.0
    q_cold = p["q_max"] * _clip(u[:, 1], 0.0, 100.0) / 100.0
    h, T = x[:, 0], x[:, 1]
    q_out = p["c_out"] * np.sqrt(np.maximum(h, 0.0))
    dx = np.empty_like(x)
    dx[:, 0] = (q_hot + q_cold - q_out) / p["area"]
    dx[:, 1] = (q_hot * (p["T_hot"] - T) + q_cold * (p["T_cold"] - T)) / (
        p["area"] * np.maximum(h, p["h_min"])
    )
    return dx


MIMO_MODELS: dict[str, MimoModel] = {
    m.name: m
    for m in (
        _quadruple(
            "quadruple_tank",
            "minimum-phase (P-)",
            h0=(12.4, 12.7, 1.8, 1.4),
            v0=(3.0, 3.0),
            k=(3.33, 3.35),
            gamma=(0.70, 0.60),
        ),
        _quadruple(
            "quadruple_tank_nmp",
            "non-minimum-phase (P+)",
            h0=(12.6, 13.0, 4.8, 4.9),
            v0=(3.15, 3.15),
            k=(3.14, 3.29),
            gamma=(0.43, 0.34),
        ),
        MimoModel(
            name="two_zone",
            description="Two rooms heated apart, coupled through a shared wall: "
            "C_i dT_i/dt = P_i - (T_i - T_amb)/R_i - (T_i - T_j)/R_12",
            inputs=(
                MimoSignal("P1", 0.0, "W", "heating power of zone 1", 0.0, 2000.0, 1000.0),
                MimoSignal("P2", 0.0, "W", "heating power of zone 2", 0.0, 2000.0, 1000.0),
            ),
            # as Modelica.Units.SI.Temperature declares it: min=0, nominal=300, no max
            outputs=(
                MimoSignal("T1", 293.15, "K", "temperature of zone 1", 0.0, None, 300.0),
                MimoSignal("T2", 293.15, "K", "temperature of zone 2", 0.0, None, 300.0),
            ),
            states=(
                MimoSignal("x1", 293.15, "K", "temperature of zone 1 (state)"),
                MimoSignal("x2", 293.15, "K", "temperature of zone 2 (state)"),
            ),
            parameters=(
                ("C_1", 6.0e4, "J/K", "heat capacity of zone 1"),
                ("C_2", 8.0e4, "J/K", "heat capacity of zone 2"),
                ("R_1", 0.01, "K/W", "thermal resistance of zone 1 to the outside"),
                ("R_2", 0.012, "K/W", "thermal resistance of zone 2 to the outside"),
                ("R_12", 0.02, "K/W", "thermal resistance of the shared wall"),
                ("T_amb", 293.15, "K", "ambient temperature"),
                ("P_max", 2000.0, "W", "largest heating power of each heater"),
            ),
            derivatives=_two_zone,
            output=_temperatures,
            step_size=60.0,
            stop_time=6.0e4,
            substeps=10,
        ),
        MimoModel(
            name="mixing_tank",
            description="Mixing tank: a hot and a cold valve set its level and its temperature "
            "(A dh/dt = q_hot + q_cold - c_out sqrt(h), A h dT/dt = q_hot (T_hot - T) + "
            "q_cold (T_cold - T))",
            inputs=(
                MimoSignal("v_hot", 50.0, "%", "hot-water valve opening", 0.0, 100.0, 50.0),
                MimoSignal("v_cold", 50.0, "%", "cold-water valve opening", 0.0, 100.0, 50.0),
            ),
            outputs=(
                MimoSignal("h", 1.0, "m", "level", 0.0, 2.0, 1.0),
                MimoSignal("T", 45.0, "degC", "temperature", 10.0, 80.0, 45.0),
            ),
            states=(
                MimoSignal("x1", 1.0, "m", "level (state)"),
                MimoSignal("x2", 45.0, "degC", "temperature (state)"),
            ),
            parameters=(
                ("area", 0.5, "m2", "cross-section"),
                ("q_max", 2.0e-3, "m3/s", "flow of each valve fully open"),
                ("c_out", 2.0e-3, "m2.5/s", "outflow coefficient: q_out = c_out sqrt(h)"),
                ("T_hot", 80.0, "degC", "hot-water temperature"),
                ("T_cold", 10.0, "degC", "cold-water temperature"),
                ("h_min", 1.0e-3, "m", "the level below which the mixing is taken as at h_min"),
            ),
            derivatives=_mixing_tank,
            output=_lower_levels,
            step_size=2.0,
            stop_time=6000.0,
            substeps=10,
        ),
    )
}
"""The plants with several inputs and outputs, by name (``docs/mimo.md``)."""


def mimo_model(name: str) -> MimoModel:
    """The MIMO plant ``name`` (:data:`MIMO_MODELS`)."""
    try:
        return MIMO_MODELS[name]
    except KeyError:
        raise KeyError(
            f"unknown MIMO plant {name!r}: choose one of {', '.join(MIMO_MODELS)}"
        ) from None

"""The configs of the plants beside the paper's: a built-in plant with several inputs and
outputs (:class:`MimoPlantConfig`) and an FMU (:class:`FmuPlantConfig`), as a user gives them.
What an FMU config leaves to its FMU is worked out against the FMU
(:mod:`esn_fmu.fmu.resolution`), not here."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .errors import ConfigError
from .fields import _Config, _finite, _is_int, codec, flag
from .scaling import IDENTIFY_STEPS, MAPS, SCALINGS
from .signals import SignalLayout

__all__ = ["FmuPlantConfig", "MimoPlantConfig", "PER_ELEMENT", "mimo_plant_names"]

IDENTIFY_STEPS_MAX = 1_000_000
"""The longest ``scaling="identify"`` excitation a run takes."""

PER_ELEMENT = MAPS + ("input_min", "input_max")
"""An FMU config's fields of one value per input (``input_*``) or per output (``output_*``)."""

INTERFACES = ("auto", "cs", "me")
COMMISSIONING = ("auto", "on", "off")
"""Whether a run commissions its FMU plant first (:mod:`esn_fmu.commissioning`): ``auto``
where every input has a physical range (else it says what it needs and keeps the paper's
settings), ``on`` always (refused without the ranges), ``off`` never."""
MASTERS = ("gauss-seidel", "jacobi")
"""The fixed-step masters an SSP system is stepped by (:mod:`esn_fmu.fmu.system`): each
component taking its upstream components' outputs of the same step, or (FMPy's
``simulate_ssp``) every connection's value of the step before."""
"""An FMU plant's interfaces: co-simulation if offered, else model exchange; or the one named."""


ParameterValue = float | int | bool | str | tuple[Any, ...]


def _pairs_to_json(pairs: tuple[tuple[str, ParameterValue], ...]) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in pairs}


@dataclass(frozen=True, slots=True)
class MimoPlantConfig(_Config):
    """A built-in plant with several inputs and outputs (:mod:`plant_models.mimo`, by name: the
    plant is then :class:`esn_fmu.plants.MimoPlant`, its outputs scaled by the region the run's
    reference visits)."""

    name: str

    def __post_init__(self) -> None:
        from plant_models.mimo import MIMO_MODELS

        if self.name not in MIMO_MODELS:
            raise ConfigError(
                f"unknown MIMO plant {self.name!r}: choose one of {', '.join(MIMO_MODELS)}"
            )

    def signals(self) -> SignalLayout:
        from plant_models.mimo import mimo_model

        model = mimo_model(self.name)
        return SignalLayout(
            tuple(s.name for s in model.inputs), tuple(s.name for s in model.outputs)
        )


def mimo_plant_names() -> tuple[str, ...]:
    """The built-in plants with several inputs and outputs."""
    from plant_models.mimo import MIMO_MODELS

    return tuple(MIMO_MODELS)


@dataclass(frozen=True, slots=True, kw_only=True)
class FmuPlantConfig(_Config):
    """How the controller drives an FMU (the plant is then :class:`esn_fmu.fmu.FmuPlant`).

    Parameters
    ----------
    path
        The ``.fmu`` file.
    inputs, outputs
        Names of the FMU variables that receive ``ū`` and give ``y``, in the order the controller
        takes them (FMI 3 array elements as ``u[0]``; one name or a comma list is taken for a
        tuple of them); ``Real``, ``Float64`` or ``Float32``, the inputs, and the outputs, each of
        one type.  Each element is scaled by its own declared range.
    step_size
        Communication step ``h`` (model time units per controller sample); ``None``
        takes the FMU's ``DefaultExperiment`` step size.
    parameters
        Parameters and start values set by name before initialisation, typed from
        the model description: numbers, ``true``/``false``, enumeration item names
        or values, strings; a sequence for an array.
    record
        More FMU variables to log every step, as extra columns named after them.
    interface
        ``"auto"`` (co-simulation if offered, else model exchange), ``"cs"`` or ``"me"``.
    scaling
        How the controller's normalised signals map to the FMU's units (:mod:`esn_fmu.scaling`):
        ``"visited"`` (the default: the actuator's declared range, and the output's from the region
        the run's reference visits), ``"declared"`` (the actuator's and the output's declared ranges
        onto the ranges the paper's hyperparameters were tuned for), ``"identify"`` (the output's
        range and the gain's sign from a short open-loop excitation, ``identify_steps`` long) or
        ``"none"``.
    input_scale, input_offset, output_scale, output_offset
        ``u_fmu = input_scale * ū + input_offset`` and ``y = output_scale * y_fmu + output_offset``;
        One value per element (a number given once holds for each): ``None`` (the default) lets
        ``scaling`` choose, a number is used as given.
    input_min, input_max
        The actuator's range in the FMU's units: ``ū`` is clipped so that ``u_fmu`` stays inside it.
        ``None`` takes the input's declared ``min`` / ``max``; an input that declares neither gets
        the paper's ``f_sat`` (``ū >= 0``, no upper limit).  One bound (or ``None``) per input (a
        number given once holds for each).
    identify_steps
        Length of ``scaling="identify"``'s excitation (logged separately, not part of ``steps``).
    start_time
        ``t_0``; the communication times are ``t_0 + k h``.  ``None`` takes the
        FMU's ``DefaultExperiment`` start time (or 0).
    tolerance
        Relative tolerance of the model-exchange solver (CVode); also passed to
        the FMU at initialisation.
    max_step
        Largest internal step of the model-exchange solver; ``None`` is the
        communication step.
    """

    path: Path = field(
        metadata=flag(
            "--fmu", "an FMI 1.0 / 2.0 / 3.0 FMU to control (see 'esn-fmu inspect')", "path"
        )
    )
    inputs: tuple[str, ...] = field(
        default=("u",),
        metadata=flag(
            "--input",
            "FMU variable that receives u_bar (FMI 3 elements as u[0]); several inputs: repeat it "
            "or give a comma list (--input v1 --input v2)",
            "names",
        ),
    )
    outputs: tuple[str, ...] = field(
        default=("y",),
        metadata=flag(
            "--output",
            "FMU variable read as y; several outputs: repeat it or give a comma list",
            "names",
        ),
    )
    step_size: float | None = field(
        default=None,
        metadata=flag(
            "--step-size",
            "communication step h",
            "float",
            default="the FMU's DefaultExperiment step size",
        ),
    )
    parameters: tuple[tuple[str, ParameterValue], ...] = field(
        default=(), metadata=codec(_pairs_to_json, lambda value, name: value)
    )
    record: tuple[str, ...] = ()
    interface: str = field(
        default="auto",
        metadata=flag(
            "--interface",
            "co-simulation, model exchange (fmpy's CVode), or auto",
            "choice",
            choices=INTERFACES,
        ),
    )
    scaling: str = field(
        default="visited",
        metadata=flag(
            "--scaling",
            "map the controller's normalised signals to the FMU's units: visited (the input by "
            "its declared range, the output by the region the reference visits), declared (the "
            "input's and output's declared ranges), identify (the output's range and the gain's "
            "sign from an open-loop excitation across the actuator's range), none",
            "choice",
            choices=SCALINGS,
        ),
    )
    input_scale: tuple[float | None, ...] = field(
        default=None,  # type: ignore[assignment]  # none given: a tuple of None
        metadata=flag(
            "--input-scale", "u_fmu = scale * u_bar + offset", "float", default="from --scaling"
        ),
    )
    input_offset: tuple[float | None, ...] = field(
        default=None,  # type: ignore[assignment]  # none given: a tuple of None
        metadata=flag(
            "--input-offset",
            "the offset in u_fmu = scale * u_bar + offset",
            "float",
            default="from --scaling",
        ),
    )
    output_scale: tuple[float | None, ...] = field(
        default=None,  # type: ignore[assignment]  # none given: a tuple of None
        metadata=flag(
            "--output-scale", "y = scale * y_fmu + offset", "float", default="from --scaling"
        ),
    )
    output_offset: tuple[float | None, ...] = field(
        default=None,  # type: ignore[assignment]  # none given: a tuple of None
        metadata=flag(
            "--output-offset",
            "the offset in y = scale * y_fmu + offset",
            "float",
            default="from --scaling",
        ),
    )
    input_min: tuple[float | None, ...] = field(
        default=None,  # type: ignore[assignment]  # none given: a tuple of None
        metadata=flag(
            "--input-min",
            "the actuator's lower limit in the FMU's units",
            "float",
            default="the input's declared min",
        ),
    )
    input_max: tuple[float | None, ...] = field(
        default=None,  # type: ignore[assignment]  # none given: a tuple of None
        metadata=flag(
            "--input-max",
            "the actuator's upper limit in the FMU's units",
            "float",
            default="the input's declared max; an input that declares no range gets the paper's "
            "f_sat, u >= 0",
        ),
    )
    commissioning: str = field(
        default="auto",
        metadata=flag(
            "--commissioning",
            "step each input open loop first and set the P-D gains, the sample period, the "
            "output map's sign and TESN's prior from what the plant does (every setting left at "
            "its default; docs/commissioning.md): auto where every input has a range, on (or "
            "refuse), off (the paper's settings)",
            "choice",
            choices=COMMISSIONING,
        ),
    )
    identify_steps: int = field(
        default=IDENTIFY_STEPS,
        metadata=flag("--identify-steps", "length of --scaling identify's excitation", "int"),
    )
    start_time: float | None = None
    master: str = field(
        default="gauss-seidel",
        metadata=flag(
            "--master",
            "an SSP system's fixed-step master (--fmu SYSTEM.ssp): gauss-seidel (each component "
            "takes the outputs its upstream components reached in the same step) or jacobi "
            "(FMPy's simulate_ssp: every connection carries the value of the step before)",
            "choice",
            choices=MASTERS,
        ),
    )
    tolerance: float = field(
        default=1e-8,
        metadata=flag("--tolerance", "relative tolerance of the model-exchange solver", "float"),
    )
    max_step: float | None = field(
        default=None,
        metadata=flag(
            "--max-step", "largest model-exchange solver step", "float", default="the step size"
        ),
    )

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        self._normalise_elements()
        params = (
            self.parameters.items() if isinstance(self.parameters, Mapping) else self.parameters
        )
        normalised = []
        for item in params:
            if not (isinstance(item, (tuple, list)) and len(item) == 2):
                raise ConfigError(f"FMU parameters: {item!r} is not a (name, value) pair")
            name, value = item
            if isinstance(value, (list, tuple, np.ndarray)):
                value = tuple(x.item() if isinstance(x, np.generic) else x for x in value)
                bad = [x for x in value if not isinstance(x, (int, float, bool, str))]
            else:
                value = value.item() if isinstance(value, np.generic) else value
                bad = [] if isinstance(value, (int, float, bool, str)) else [value]
            if bad:
                raise ConfigError(
                    f"FMU parameter {name!r}: {bad[0]!r} is not a number, Boolean or string"
                )
            normalised.append((str(name), value))
        object.__setattr__(self, "parameters", tuple(normalised))
        if isinstance(self.record, str):
            object.__setattr__(self, "record", (self.record,))
        object.__setattr__(self, "record", tuple(str(r) for r in self.record))
        if len(set(self.record)) != len(self.record):
            raise ConfigError(f"FMU record={list(self.record)}: a variable is named twice")
        if self.step_size is not None and not (
            isinstance(self.step_size, (int, float))
            and math.isfinite(self.step_size)
            and self.step_size > 0
        ):
            raise ConfigError(
                f"FMU step size h={self.step_size!r} is not allowed: must be a finite number > 0"
            )
        if self.interface not in INTERFACES:
            raise ConfigError(f"FMU interface={self.interface!r}: choose auto, cs or me")
        if self.master not in MASTERS:
            raise ConfigError(f"FMU master={self.master!r}: choose {', '.join(MASTERS)}")
        if self.commissioning not in COMMISSIONING:
            raise ConfigError(
                f"FMU commissioning={self.commissioning!r}: choose {', '.join(COMMISSIONING)}"
            )
        if self.scaling not in SCALINGS:
            raise ConfigError(f"FMU scaling={self.scaling!r}: choose {', '.join(SCALINGS)}")
        if not (_is_int(self.identify_steps) and 4 <= self.identify_steps <= IDENTIFY_STEPS_MAX):
            raise ConfigError(
                f"FMU identify_steps={self.identify_steps!r}: must be an integer from 4 to "
                f"{IDENTIFY_STEPS_MAX:,} (the excitation runs one instance in this process before "
                "the "
                "run, and is logged whole; two holds of a plant's settling time are enough)"
            )
        if self.tolerance is not None and not _finite(self.tolerance):
            raise ConfigError(f"FMU tolerance={self.tolerance!r}: must be a finite number")
        for name in MAPS:
            values = getattr(self, name)
            if any(value is not None and not _finite(value) for value in values):
                shown = values[0] if len(values) == 1 else list(values)
                raise ConfigError(f"FMU {name}={shown!r}: must be a finite number")
        for i, name in enumerate(self.inputs):
            low, high = self.element("input_min", i), self.element("input_max", i)
            for key, value in (("input_min", low), ("input_max", high)):
                if value is not None and (
                    isinstance(value, bool)
                    or not isinstance(value, (int, float))
                    or math.isnan(value)
                ):
                    raise ConfigError(
                        f"FMU {key}={value!r} for the input {name!r}: must be a number (or "
                        "none: the input's declared range)"
                    )
            if low is not None and high is not None and not low < high:
                raise ConfigError(
                    f"FMU input {name!r}: input_min={low!r} must be below input_max={high!r}"
                )
        if self.start_time is not None and not math.isfinite(self.start_time):
            raise ConfigError(f"FMU start_time={self.start_time!r}: must be finite")
        if self.max_step is not None and not (math.isfinite(self.max_step) and self.max_step > 0):
            raise ConfigError(f"FMU max_step={self.max_step!r}: must be a finite number > 0")
        if not self.tolerance > 0:
            raise ConfigError(f"FMU tolerance={self.tolerance!r}: must be > 0")
        if 0 in self.output_scale or 0 in self.input_scale:
            raise ConfigError("FMU input_scale and output_scale must not be 0")

    def _normalise_elements(self) -> None:
        """``inputs`` / ``outputs`` as tuples of names (one name, or a comma list, as a text), and
        the per-element fields as tuples of one value per element (a value given once holds for
        each)."""
        for many in ("inputs", "outputs"):
            names = getattr(self, many)
            if isinstance(names, str):
                names = tuple(n.strip() for n in names.split(","))
            if not isinstance(names, (list, tuple)) or not all(
                isinstance(n, str) and n for n in names
            ):
                raise ConfigError(f"FMU {many}={names!r}: expected a list of variable names")
            names = tuple(names)
            if not names:
                raise ConfigError(f"FMU {many}=[]: name at least one variable")
            if len(set(names)) != len(names):
                raise ConfigError(f"FMU {many}={list(names)}: a variable is named twice")
            object.__setattr__(self, many, names)
        for name in PER_ELEMENT:
            n = len(self.inputs if name.startswith("input") else self.outputs)
            value = getattr(self, name)
            if isinstance(value, (list, tuple, np.ndarray)):
                value = tuple(v.item() if isinstance(v, np.generic) else v for v in value)
                if len(value) != n:
                    raise ConfigError(
                        f"FMU {name}={list(value)}: {len(value)} values for {n} "
                        f"{'inputs' if name.startswith('input') else 'outputs'}"
                    )
            else:
                value = (value.item() if isinstance(value, np.generic) else value,) * n
            object.__setattr__(self, name, value)

    def element(self, name: str, j: int) -> Any:
        """A per-element field's value for element ``j``."""
        return getattr(self, name)[j]

    @property
    def is_scaled(self) -> bool:
        """Whether all four scale and offset numbers are set (after :meth:`with_scaling`)."""
        return all(None not in getattr(self, name) for name in MAPS)

    def signals(self) -> SignalLayout:
        """The FMU's variables the controller connects: its inputs and its outputs."""
        return SignalLayout(self.inputs, self.outputs)

    @property
    def name(self) -> str:
        """The FMU's file name (what summaries call the plant)."""
        return self.path.name

"""An FMU config resolved against the FMU it names: the one place an FMU plant's signals are
worked out, before the plant steps.

Given the opened FMU (:class:`~esn_fmu.fmu.archive.FmuArchive`) and the variables a config names
(:class:`~esn_fmu.fmu.variables.Mapped`), the functions here fill in what the config leaves to
the FMU, each from one source:

* :func:`with_experiment`: the step size and start time from the ``DefaultExperiment``;
* :func:`with_declared_range`: each actuator's range from its input's declared ``min``/``max``;
* :func:`resolve`: every scale and offset (:mod:`esn_fmu.scaling`'s modes), from the declared
  ranges, the region the reference visits, or an open-loop experiment on the plant (an
  :class:`Experiment`, which the plant runs in the FMU's units), and how each was chosen;
* :func:`signal_scaling` and :func:`actuator_range`: the resolved config's maps and limits as the
  controller takes them; :func:`signal_summary`: the same as ``esn-fmu inspect`` prints them.

The plant (:class:`~esn_fmu.fmu.FmuPlant`) steps with the resolved config and works nothing out
itself; the config module (:mod:`esn_fmu.config`) only holds and validates what a user gives.
"""

from __future__ import annotations

import logging
import math
from dataclasses import replace
from typing import Any, Callable, NamedTuple, Sequence

import numpy as np

from ..config import FmuPlantConfig
from ..errors import ConfigError, FMUError, FmuConfigError
from ..scaling import (
    LARGEST_VALUE,
    MAPS,
    NORMALISED_INPUT,
    NORMALISED_OUTPUT,
    Scaling,
    identification_input,
    identification_inputs,
    identified_output,
    image_of_range,
    input_map,
    output_map,
    reached_regions,
    visited_output,
)
from .archive import declared_range
from .ports import start_values
from .variables import Mapped, require_signal
from .variables import resolve as resolve_name

__all__ = [
    "Experiment",
    "Resolution",
    "Resolved",
    "actuator_range",
    "declared_bounds",
    "declared_output_range",
    "element_maps",
    "resolve",
    "signal_scaling",
    "signal_summary",
    "signal_variables",
    "uses_model_exchange",
    "with_declared_range",
    "with_experiment",
    "with_scaling",
]

logger = logging.getLogger("esn_fmu.fmu")

Bounds = tuple[float | None, float | None]
Declared = tuple[float | None, float | None, float | None]
"""An output's ``(min, max, nominal)``: what its map is made from."""


class Experiment:
    """The open-loop experiment :func:`resolve` runs on one instance of the plant, in the FMU's
    units: ``open_loop(u)`` gives the outputs after initialisation ``(p,)`` and after each
    ``u[k]`` applied open loop, ``(steps, p)`` for ``u`` of ``(steps, m)`` (of the FMU
    ``fmu_name``)."""

    def __init__(
        self, fmu_name: str, open_loop: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]
    ) -> None:
        self.fmu_name = fmu_name
        self._open_loop = open_loop
        self._rest: np.ndarray | None = None

    def rest(self) -> np.ndarray:
        """The outputs at rest, after initialisation (run once)."""
        if self._rest is None:
            self._rest = self._open_loop(np.zeros((0, 1)))[0]
        return self._rest

    def excite(self, u: np.ndarray, what: str) -> np.ndarray:
        """The outputs after each ``u[k]``, ``(steps, p)`` for ``u`` of ``(steps, m)``; an FMU
        error on the way is an :class:`FmuConfigError` saying ``what`` failed."""
        try:
            return self._open_loop(u)[1]
        except FMUError as exc:
            raise FmuConfigError(f"FMU {self.fmu_name}: {what} failed: {exc}") from exc


def unscaled_open_loop(
    plant: Any, u: np.ndarray, free: Callable[[], None]
) -> tuple[np.ndarray, np.ndarray]:
    """An open-loop run of one instance of ``plant`` (an FMU or a system) in its own units, what
    :class:`Experiment` runs: its outputs after initialisation ``(p,)``, and after each ``u[k]``
    applied (``u`` of ``(steps, m)`` gives ``(steps, p)``); ``free()`` frees the instance after,
    and the plant's maps are put back."""
    cfg = plant.config
    plant.config = replace(
        cfg, input_scale=1.0, input_offset=0.0, output_scale=1.0, output_offset=0.0
    )
    try:
        rest = plant.reset(seeds=np.zeros(1, dtype=np.int64))[0]
        y = np.empty((len(u), len(rest)))
        for k in range(len(u)):
            y[k] = plant.step(u[k : k + 1])[0]
    finally:
        free()
        plant.config = cfg
    return rest, y


class Resolved(NamedTuple):
    """A config with every scale and offset filled in, and how they were chosen."""

    config: FmuPlantConfig
    basis: dict[str, Any]
    """``run.json``'s ``scaling``: the ``source`` of each output's map and the ranges it came
    from."""
    identification: dict[str, np.ndarray] | None
    """``scaling="identify"``'s excitation: ``k``, ``u`` and ``y`` in the FMU's units."""


class Resolution:
    """One FMU plant's signals resolved: its input and output variables, what they declare, the
    experiment run on the plant, and (after :meth:`resolve`) how each map was chosen.  The plant
    (:class:`~esn_fmu.fmu.FmuPlant`) makes one and steps with the config it resolves; ``run``
    and ``inspect`` read the rest from it."""

    def __init__(
        self,
        fmu_name: str,
        inputs: list[Mapped],
        outputs: list[Mapped],
        experiment: Experiment,
    ) -> None:
        self.fmu_name, self.inputs, self.outputs = fmu_name, inputs, outputs
        self.starts = [start_values(fmu_name, inp)[inp.element or 0] for inp in inputs]
        """Each input's start value (the value it rests at before the first step)."""
        self.experiment = experiment
        self.config: FmuPlantConfig | None = None
        """The resolved config (after :meth:`resolve`)."""
        self.basis: dict[str, Any] = {}
        """How the output's map was chosen (``run.json``'s ``scaling``): its ``source`` and the
        ranges it came from."""
        self.identification: dict[str, np.ndarray] | None = None
        """``scaling="identify"``'s excitation: ``k``, ``u`` and ``y`` in the FMU's units
        (``None`` without one)."""

    def resolve(self, cfg: FmuPlantConfig, region: Any = None) -> FmuPlantConfig:
        """``cfg`` resolved (:func:`resolve`, the experiment run if its mode needs one)."""
        resolved = resolve(
            cfg,
            self.fmu_name,
            self.inputs,
            self.outputs,
            region=region,
            experiment=self.experiment,
        )
        self.config, self.basis, self.identification = resolved
        return resolved.config

    def scaling(self, cfg: FmuPlantConfig) -> Scaling:
        """``cfg``'s maps with the normalised input the FMU rests at (:func:`signal_scaling`)."""
        starts = self.starts
        return signal_scaling(cfg, tuple(starts))

    def rest_inputs(self, cfg: FmuPlantConfig) -> np.ndarray:
        """Each input in the FMU's units before the first step, ``(m,)``: the normalised input
        it rests at (:meth:`scaling`), mapped by ``cfg``."""
        m = len(self.inputs)
        scale, offset = element_maps(cfg)["input"]
        return scale * self.scaling(cfg).rest(m) + offset

    def rest_outputs(self) -> np.ndarray:
        """Each output after initialisation, before the first step, in the FMU's units (one
        instance, freed after): where a step reference starts from; ``(p,)``."""
        return self.experiment.rest()

    def rest_output(self, j: int = 0) -> float:
        """Output ``j``'s value at rest (:meth:`rest_outputs`)."""
        return float(self.rest_outputs()[j])

    def output_unit(self, j: int = 0) -> str:
        """Output ``j``'s declared unit (``""`` if none)."""
        return declared_range(self.outputs[j].variable).get("unit", "")

    def output_range(self, j: int = 0) -> tuple[float, float] | None:
        """Output ``j``'s declared range (:func:`declared_output_range`)."""
        return declared_output_range(self.fmu_name, self.outputs[j])

    def summary(self, noise_std: float) -> list[str]:
        """What a run would use, as ``esn-fmu inspect`` prints it (:func:`signal_summary`)."""
        units = (
            [declared_range(x.variable).get("unit", "") for x in self.inputs],
            [self.output_unit(j) for j in range(len(self.outputs))],
        )
        cfg = self.config
        return signal_summary(cfg, self.scaling(cfg), self.basis, units, noise_std)


# -- the experiment and the declarations ---------------------------------------------------------


def with_experiment(cfg: FmuPlantConfig, archive: Any) -> FmuPlantConfig:
    """``cfg`` with ``step_size`` and ``start_time`` taken from the FMU's ``DefaultExperiment``
    where they are not given; a clear error if the step size is given nowhere."""
    de = archive.model_description.defaultExperiment
    step, start = cfg.step_size, cfg.start_time
    if step is None:
        text = getattr(de, "stepSize", None) if de is not None else None
        try:
            step = float(text) if text is not None else None
        except ValueError:
            step = None
        if step is None or not (math.isfinite(step) and step > 0):
            raise FmuConfigError(
                f"FMU {archive.name} has no usable DefaultExperiment step size "
                f"({'none given' if text is None else repr(text)}): give the communication step "
                "with --step-size (step_size= in Python)"
            )
    if start is None:
        text = getattr(de, "startTime", None) if de is not None else None
        try:
            start = float(text) if text is not None else 0.0
        except ValueError:
            start = 0.0
        start = start if math.isfinite(start) else 0.0
    advanced = (start + step) - start
    if not abs(advanced - step) <= 1e-6 * step:
        raise FmuConfigError(
            f"FMU {archive.name}: time would not advance as it should from the start time "
            f"{start!r} in steps of {step!r} (t0 + h - t0 = {advanced!r} in floating point): "
            "give a start time nearer 0 (--set fmu.start_time=0, start_time= in Python) or a "
            "longer step"
        )
    return replace(cfg, step_size=step, start_time=start)


def signal_variables(archive: Any, names: tuple[str, ...], role: str) -> list[Mapped]:
    """The variables ``names`` of ``role`` (``"input"``, ``"output"``), each checked to have that
    causality and a float type."""
    mapped = [resolve_name(archive, name, role) for name in names]
    for m in mapped:
        require_signal(archive, m, role, (role,))
    return mapped


def declared_bounds(fmu_name: str, mapped: Mapped, role: str) -> Bounds:
    """A variable's declared ``min`` and ``max`` as numbers (``None`` where not declared or
    infinite); a declaration that is not a number, or NaN, is an :class:`FmuConfigError`
    naming it."""
    declared = declared_range(mapped.variable)
    bounds: list[float | None] = []
    for key in ("min", "max"):
        if key not in declared:
            bounds.append(None)
            continue
        try:
            value = float(declared[key])
        except ValueError:
            raise FmuConfigError(
                f"FMU {fmu_name}: the {role} {mapped.name!r} declares {key}={declared[key]!r}, "
                "not a number"
            ) from None
        if math.isnan(value):
            raise FmuConfigError(
                f"FMU {fmu_name}: the {role} {mapped.name!r} declares {key}=NaN; give "
                f"--{role}-{key}"
            )
        bounds.append(value if abs(value) <= LARGEST_VALUE else None)  # a tool's "no bound"
    return bounds[0], bounds[1]


def declared_output_range(fmu_name: str, out: Mapped) -> tuple[float, float] | None:
    """An output's declared ``[min, max]`` in the FMU's units, an open side infinite; ``None``
    if it declares neither (or nothing usable: only a warning hangs on it)."""
    try:
        low, high = declared_bounds(fmu_name, out, "output")
    except FmuConfigError:
        return None
    if low is None and high is None:
        return None
    return (-math.inf if low is None else low, math.inf if high is None else high)


def nominal(mapped: Mapped) -> float | None:
    """A variable's declared ``nominal`` as a finite number, else ``None``."""
    try:
        value = float(declared_range(mapped.variable).get("nominal", "nan"))
    except ValueError:
        return None
    return value if math.isfinite(value) else None


def declared_output(cfg: FmuPlantConfig, fmu_name: str, out: Mapped) -> Declared:
    """The output's declared ``(min, max, nominal)`` (what ``scaling="declared"`` maps); an
    empty declared range (``min >= max``) is an :class:`FmuConfigError` unless the output's map
    is given."""
    low, high = declared_bounds(fmu_name, out, "output")
    if (
        low is not None
        and high is not None
        and not low < high
        and cfg.scaling != "none"
        and None in (*cfg.output_scale, *cfg.output_offset)
    ):
        raise FmuConfigError(
            f"FMU {fmu_name}: the output {out.name!r} declares min={low:g} and max={high:g}, an "
            "empty range to scale by: give --output-scale and --output-offset, or use --scaling "
            "identify / none"
        )
    return low, high, nominal(out)


def with_declared_range(cfg: FmuPlantConfig, fmu_name: str, inputs: list[Mapped]) -> FmuPlantConfig:
    """``cfg`` with each actuator's range taken from its input's declared ``min``/``max`` where
    not given."""
    bounds: dict[str, list[float | None]] = {"input_min": [], "input_max": []}
    for i, inp in enumerate(inputs):
        for name, value in zip(bounds, declared_bounds(fmu_name, inp, "input")):
            given = cfg.element(name, i)
            bounds[name].append(given if given is not None else value)
    limits = {name: tuple(values) for name, values in bounds.items()}
    try:
        return replace(cfg, **limits)
    except ConfigError as exc:  # the declared min is not below the declared (or given) max
        declared = "; ".join(f"{inp.name}: {declared_range(inp.variable)}" for inp in inputs)
        if len(inputs) == 1:
            declared = str(declared_range(inputs[0].variable))
        raise FmuConfigError(f"FMU {fmu_name}: {exc} (declared: {declared})") from None


def uses_model_exchange(cfg: FmuPlantConfig, archive: Any) -> bool:
    """Whether a plant of ``cfg`` runs the FMU's model exchange: ``interface="me"``, or
    ``"auto"`` for an FMU without co-simulation; an interface the FMU does not offer is an
    :class:`FmuConfigError`."""
    md = archive.model_description
    for code, offered, text in (
        ("cs", md.coSimulation, "co-simulation"),
        ("me", md.modelExchange, "model exchange"),
    ):
        if cfg.interface == code and offered is None:
            raise FmuConfigError(
                f"FMU {archive.name} offers no {text} (interfaces: {', '.join(archive.interfaces)})"
            )
    return cfg.interface == "me" or (cfg.interface == "auto" and md.coSimulation is None)


# -- the maps ------------------------------------------------------------------------------------


def with_scaling(
    cfg: FmuPlantConfig,
    outputs: Sequence[Declared] | None = None,
    *,
    input_nominals: Sequence[float | None] | None = None,
    sign: float = 1.0,
) -> FmuPlantConfig:
    """``cfg`` with every scale and offset not given filled in by ``cfg.scaling``
    (:mod:`esn_fmu.scaling`): each input's from its actuator range (else its nominal in
    ``input_nominals``), each output's from its ``(min, max, nominal)`` in ``outputs`` (declared,
    or identified with the gain's ``sign``; ``None``: nothing known).  ``scaling="none"`` fills in
    the identity."""
    m, p = len(cfg.inputs), len(cfg.outputs)
    outputs = tuple(outputs) if outputs is not None else ((None, None, None),) * p
    nominals = tuple(input_nominals) if input_nominals is not None else (None,) * m
    if cfg.scaling == "none":
        inputs, outs = [(1.0, 0.0)] * m, [(1.0, 0.0)] * p
    else:
        inputs = [input_map(cfg.input_min[i], cfg.input_max[i], nominals[i])[:2] for i in range(m)]
        outs = [
            (cfg.output_scale[j], cfg.output_offset[j])
            if None not in (cfg.output_scale[j], cfg.output_offset[j])
            else output_map(*outputs[j], sign=sign)[:2]
            for j in range(p)
        ]
    chosen = {
        "input_scale": [s for s, _ in inputs],
        "input_offset": [o for _, o in inputs],
        "output_scale": [s for s, _ in outs],
        "output_offset": [o for _, o in outs],
    }
    return replace(
        cfg,
        **{
            name: tuple(c if g is None else g for g, c in zip(getattr(cfg, name), values))
            for name, values in chosen.items()
        },
    )


def actuator_range(cfg: FmuPlantConfig) -> tuple[np.ndarray, np.ndarray]:
    """The range of ``ū`` that keeps ``u_fmu`` in ``[input_min, input_max]`` (an open side is
    unbounded); the paper's ``f_sat`` range ``(0, inf)`` when neither is given.  Two arrays of one
    bound per input."""
    scaled = None
    ranges = []
    for i in range(len(cfg.inputs)):
        low, high = cfg.element("input_min", i), cfg.element("input_max", i)
        if low is None and high is None:
            ranges.append((0.0, math.inf))
            continue
        s_u, o_u = cfg.element("input_scale", i), cfg.element("input_offset", i)
        if s_u is None or o_u is None:  # not scaled yet: what with_scaling would choose
            scaled = scaled or with_scaling(cfg)
            s_u, o_u = scaled.element("input_scale", i), scaled.element("input_offset", i)
        ranges.append(image_of_range(low, high, lambda u_fmu, s=s_u, o=o_u: (u_fmu - o) / s))
    return np.array([r[0] for r in ranges]), np.array([r[1] for r in ranges])


def element_maps(cfg: FmuPlantConfig) -> dict[str, tuple[Any, Any]]:
    """Each role's (``"input"``, ``"output"``) scale and offset as the plant applies them: arrays
    of one per element (what broadcasts over a batch ``(n, m)``)."""
    return {
        role: tuple(
            np.array([cfg.element(name, j) for j in range(n)], dtype=np.float64)
            for name in (f"{role}_scale", f"{role}_offset")
        )
        for role, n in (("input", len(cfg.inputs)), ("output", len(cfg.outputs)))
    }


def signal_scaling(cfg: FmuPlantConfig, starts: Sequence[float] | None = None) -> Scaling:
    """The maps as a :class:`~esn_fmu.scaling.Scaling` (after :func:`resolve`; before, the scales
    not given are 1 and the offsets 0); ``starts`` are the inputs' start values in the FMU's units
    (one per input; 0 if not given)."""
    m, p = len(cfg.inputs), len(cfg.outputs)
    starts = (0.0,) * m if starts is None else tuple(starts)
    low, high = actuator_range(cfg)
    values: dict[str, list[float]] = {name: [] for name in MAPS + ("u_rest",)}
    for i in range(m):
        s_u, o_u = cfg.element("input_scale", i), cfg.element("input_offset", i)
        s_u = 1.0 if s_u is None else float(s_u)
        o_u = 0.0 if o_u is None else float(o_u)
        values["input_scale"].append(s_u)
        values["input_offset"].append(o_u)
        values["u_rest"].append(min(max((starts[i] - o_u) / s_u, low[i]), high[i]) + 0.0)
    for j in range(p):
        s_y, o_y = cfg.element("output_scale", j), cfg.element("output_offset", j)
        values["output_scale"].append(1.0 if s_y is None else float(s_y))
        values["output_offset"].append(0.0 if o_y is None else float(o_y))
    return Scaling(**{name: float(v[0]) if len(v) == 1 else tuple(v) for name, v in values.items()})


# -- resolution ------------------------------------------------------------------------------


def _nominals(inputs: list[Mapped]) -> list[float | None]:
    """The inputs' declared nominals (what :func:`with_scaling` takes)."""
    return [nominal(inp) for inp in inputs]


def is_deferred(cfg: FmuPlantConfig) -> bool:
    """Whether resolving ``cfg`` runs an experiment or needs the reference's region: the modes
    that scale by what the plant does (``identify``, ``visited``), with a map left to choose."""
    return cfg.scaling in ("identify", "visited") and not cfg.is_scaled


def resolve(
    cfg: FmuPlantConfig,
    fmu_name: str,
    inputs: list[Mapped],
    outputs: list[Mapped],
    *,
    region: Any = None,
    experiment: Experiment | None = None,
) -> Resolved:
    """``cfg`` (its limits filled in, :func:`with_declared_range`) with every scale and offset
    filled in by its ``scaling`` mode: from the declarations, or (``identify``, ``visited``)
    from the region the reference visits (``region``: the lowest and highest level it asks of
    each output in the FMU's units, one pair per output,
    :func:`esn_fmu.references.reference_region`; ``None`` for a reference on the normalised
    range) and what ``experiment`` finds."""
    if region is not None and np.shape(region) != (len(outputs), 2):
        raise FmuConfigError(
            f"FMU {fmu_name}: region={region!r}: give one (lowest, highest) per output "
            f"({len(outputs)})"
        )
    if (len(inputs) > 1 or len(outputs) > 1) and cfg.scaling == "identify":
        raise FmuConfigError(
            f"FMU {fmu_name}: --scaling identify excites one input and reads one output; with "
            f"{len(inputs)} inputs and {len(outputs)} outputs use --scaling visited, declared or "
            "none (each element is then scaled by its own declared range)"
        )
    if not is_deferred(cfg):
        declared = [declared_output(cfg, fmu_name, out) for out in outputs]
        config = with_scaling(
            cfg,
            declared,
            input_nominals=_nominals(inputs),
        )
        return Resolved(config, {}, None)
    if experiment is None:
        raise ValueError("resolving --scaling identify or visited needs the plant's experiment")
    if cfg.scaling == "identify":
        return _identify(cfg, fmu_name, inputs[0], experiment)
    if len(inputs) > 1 or len(outputs) > 1:
        return _visited_by_output(cfg, fmu_name, inputs, outputs, region, experiment)
    (inp,), (out,) = inputs, outputs
    declared = declared_output(cfg, fmu_name, out)
    nominals = _nominals(inputs)
    if not declared_range(out.variable):  # no unit, min, max or nominal: not scaled
        return Resolved(
            with_scaling(cfg, [declared], input_nominals=nominals),
            {"source": "none: the output declares no unit, range or nominal"},
            None,
        )
    if region is None:
        if None not in (cfg.input_min[0], cfg.input_max[0]):
            return _identify(cfg, fmu_name, inp, experiment, bounds=declared[:2])
        return Resolved(
            with_scaling(cfg, [declared], input_nominals=nominals),
            {
                "source": "from the declared ranges (the actuator's range is open: nothing to "
                "identify by)"
            },
            None,
        )
    choice, basis = _visited_choice(cfg, fmu_name, out, region[0], float(experiment.rest()[0]))
    return Resolved(with_scaling(cfg, [choice], input_nominals=nominals), basis, None)


def _visited_by_output(
    cfg: FmuPlantConfig,
    fmu_name: str,
    inputs: list[Mapped],
    outputs: list[Mapped],
    region: Any,
    experiment: Experiment,
) -> Resolved:
    """``visited`` with several inputs or outputs: each output's map from the region its
    reference visits, or for a reference on the normalised range from what it reaches when the
    inputs are driven through the corners of their ranges (:func:`_reached`)."""
    rests, choices, bases = experiment.rest(), [], {}
    reached = _reached(cfg, fmu_name, len(inputs), outputs, experiment) if region is None else None
    for j, out in enumerate(outputs):
        if not declared_range(out.variable):
            choice = declared_output(cfg, fmu_name, out)
            basis: dict[str, Any] = {
                "source": "none: the output declares no unit, range or nominal"
            }
        elif region is None and (reached is None or reached[j] is None):
            choice = declared_output(cfg, fmu_name, out)
            basis = {
                "source": "from the declared ranges (a reference on the normalised "
                + (
                    "range; an input's range is open: nothing to excite it by)"
                    if reached is None
                    else "range; the output did not move when the inputs did)"
                )
            }
        elif region is None:
            choice = (*reached[j], None)
            basis = {
                "source": "reached by an open-loop excitation through the corners of the "
                f"inputs' ranges ({len(inputs)} inputs, {cfg.identify_steps // 2} steps "
                "each; a reference on the normalised range)",
                "mapped": list(reached[j]),
            }
        else:
            choice, basis = _visited_choice(cfg, fmu_name, out, region[j], float(rests[j]))
        choices.append(choice)
        bases[out.name] = basis
    config = with_scaling(cfg, choices, input_nominals=_nominals(inputs))
    return Resolved(config, {"source": "per output", "outputs": bases}, None)


def _reached(
    cfg: FmuPlantConfig, fmu_name: str, m: int, outputs: list[Mapped], experiment: Experiment
) -> list[tuple[float, float] | None] | None:
    """For a reference on the normalised range with several inputs or outputs: what each output
    reaches when one instance is driven open loop through the corners of the inputs' box
    (:func:`esn_fmu.scaling.identification_inputs`), cut to its declared bounds (``None`` per
    output that did not move; ``None`` if an input's range is open)."""
    lows = [cfg.element("input_min", i) for i in range(m)]
    highs = [cfg.element("input_max", i) for i in range(m)]
    if None in lows or None in highs:
        return None
    u = identification_inputs(lows, highs, cfg.identify_steps)
    y = experiment.excite(
        u,
        "the open-loop excitation across the inputs' ranges (what a reference on the normalised "
        "range is scaled by)",
    )
    bounds = [declared_bounds(fmu_name, out, "output") for out in outputs]
    reached = reached_regions(y, bounds)
    logger.info(
        "a reference on the normalised range: %d open-loop steps through the corners of the "
        "inputs' ranges reached %s",
        len(u),
        ", ".join(
            f"{out.name} [{r[0]:g}, {r[1]:g}]" if r else f"{out.name} (did not move)"
            for out, r in zip(outputs, reached)
        ),
    )
    return reached


def _visited_choice(
    cfg: FmuPlantConfig, fmu_name: str, out: Mapped, region: tuple[float, float], rest: float
) -> tuple[Declared, dict[str, Any]]:
    """``visited``'s ``(min, max, nominal)`` for one output whose reference visits ``region``
    from ``rest``, and how it was chosen."""
    declared = declared_output(cfg, fmu_name, out)
    low, high, _ = declared
    region = (min(region[0], rest), max(region[1], rest))
    mapped = visited_output(region, low, high)
    if mapped is None:
        return declared, {
            "source": "from the declared ranges (the reference stays at the rest output)",
            "region": [region[0], region[1]],
        }
    logger.info(
        "--scaling visited: %r visits [%g, %g] (from rest at %g); [%g, %g] is mapped onto the "
        "controller's range",
        out.name,
        region[0],
        region[1],
        rest,
        *mapped,
    )
    return (*mapped, None), {
        "source": "visited",
        "region": [region[0], region[1]],
        "rest_output": rest,
        "mapped": [mapped[0], mapped[1]],
    }


def _identify(
    cfg: FmuPlantConfig,
    fmu_name: str,
    inp: Mapped,
    experiment: Experiment,
    bounds: Bounds = (None, None),
) -> Resolved:
    """``scaling="identify"``: excite one instance open loop across the actuator's range (in the
    FMU's units), and take the output's range and the gain's sign from its response (cut to
    ``bounds``, the declared range ``visited`` respects)."""
    low, high = cfg.input_min[0], cfg.input_max[0]
    if low is None or high is None:
        declared = declared_range(inp.variable)
        raise FmuConfigError(
            f"FMU {fmu_name}: --scaling identify excites the input {cfg.inputs[0]!r} across its "
            f"range, but its range is open (min={low}, max={high}; declared: "
            f"{declared or 'nothing'}): give --input-min and --input-max, or use --scaling "
            "declared / none"
        )
    u = identification_input(low, high, cfg.identify_steps)
    y = experiment.excite(u[:, None], f"--scaling {cfg.scaling}: the excitation")[:, 0]
    y_low, y_high, sign = identified_output(y)
    if sign == 0:
        raise FmuConfigError(
            f"FMU {fmu_name}: --scaling {cfg.scaling}: the output {cfg.outputs[0]!r} did not "
            f"respond to the input {cfg.inputs[0]!r} ({low:g} then {high:g} for {len(u) // 2} "
            "steps each "
            f"gave y from {y_low:g} to {y_high:g}): the plant cannot be excited this way; use "
            "--scaling declared, or give --output-scale and --output-offset"
        )
    reached = (
        y_low if bounds[0] is None else max(y_low, bounds[0]),
        y_high if bounds[1] is None else min(y_high, bounds[1]),
    )
    if not reached[0] < reached[1]:
        reached = (y_low, y_high)
    logger.info(
        "--scaling identify: %d open-loop steps (%g then %g on %r) gave %r from %g to %g, gain %s",
        len(u),
        high,
        low,
        cfg.inputs[0],
        cfg.outputs[0],
        y_low,
        y_high,
        "positive" if sign > 0 else "negative",
    )
    return Resolved(
        with_scaling(cfg, [(*reached, None)], input_nominals=[nominal(inp)], sign=sign),
        {"source": "identified", "reached": [y_low, y_high], "mapped": list(reached), "sign": sign},
        {"k": np.arange(len(u), dtype=np.int64), "u": u, "y": y},
    )


# -- what a run would use, as an operator reads it ----------------------------------------------


def signal_summary(
    cfg: FmuPlantConfig,
    scaling: Scaling,
    basis: dict[str, Any],
    units: tuple[list[str], list[str]],
    noise_std: float,
) -> list[str]:
    """What a run on a plant of the resolved ``cfg`` would use, as ``esn-fmu inspect`` prints it:
    the actuator's limits and the maps between the FMU's units and the controller's
    (``scaling``: the maps; ``basis``: how they were chosen; ``units``: the inputs' and the
    outputs' declared units; ``noise_std``: the sensor noise, normalised)."""
    m, p = len(cfg.inputs), len(cfg.outputs)
    in_units, out_units = units
    low, high = actuator_range(cfg)
    in_maps, out_maps, rests = scaling.input_maps(m), scaling.output_maps(p), scaling.rest(m)

    def limits(i: int) -> str:
        lo, hi = cfg.element("input_min", i), cfg.element("input_max", i)
        if lo is None and hi is None:
            return "none declared: the paper's f_sat"
        return f"[{lo:g}, {hi:g}] {in_units[i]}".rstrip()

    def how(basis: dict[str, Any]) -> str:
        source = basis.get("source", "none" if cfg.scaling == "none" else "declared")
        if source == "visited":
            text = "from the region the reference visits, [{:g}, {:g}], widened to [{:g}, {:g}]"
            return text.format(*basis["region"], *basis["mapped"])
        if source == "identified":
            return "identified from {} open-loop steps: {} reached [{:g}, {:g}]".format(
                cfg.identify_steps, cfg.outputs[0], *basis["reached"]
            )
        return "from the declared ranges" if source == "declared" else source

    flags = " ".join(
        [f"--input {name}" for name in cfg.inputs] + [f"--output {name}" for name in cfg.outputs]
    )
    lines = [f"  a run ({flags} --scaling {cfg.scaling}) would use:"]
    if m == 1 and p == 1:
        (s_u, o_u), (s_y, o_y) = in_maps[0], out_maps[0]
        lines += [
            f"    actuator limits: {cfg.inputs[0]} in {limits(0)} (u_bar in [{low[0]:g}, "
            f"{high[0]:g}])",
            f"    scaling ({how(basis)}): {cfg.inputs[0]} = {s_u:.6g} * u_bar + {o_u:.6g}; y = "
            f"{s_y:.6g} * {cfg.outputs[0]} + {o_y:.6g}",
        ]
        starts = f"{rests[0]:.6g} (the input's start value)"
        noise = f"{noise_std / abs(s_y):.3g} {out_units[0]}".rstrip()
    else:
        bases = basis.get("outputs", {})
        for i, name in enumerate(cfg.inputs):
            s_u, o_u = in_maps[i]
            lines += [
                f"    actuator limits: {name} in {limits(i)} (u_bar[{name}] in "
                f"[{low[i]:g}, {high[i]:g}])",
                f"    scaling (from the declared ranges): {name} = {s_u:.6g} * u_bar[{name}] "
                f"+ {o_u:.6g}",
            ]
        for j, name in enumerate(cfg.outputs):
            s_y, o_y = out_maps[j]
            lines.append(
                f"    scaling ({how(bases.get(name, {}))}): y[{name}] = {s_y:.6g} * {name} + "
                f"{o_y:.6g}"
            )
        starts = ", ".join(f"{r:.6g}" for r in rests) + " (the inputs' start values)"
        noise = ", ".join(
            f"{noise_std / abs(s_y):.3g} {unit}".rstrip()
            for (s_y, _), unit in zip(out_maps, out_units)
        )
    lines.append(
        f"    normalised ranges: u_bar {list(NORMALISED_INPUT)}, y {list(NORMALISED_OUTPUT)}; "
        f"u_bar starts at {starts}; sensor noise std {noise_std:g} is {noise}"
    )
    return lines

"""A tune study's search space (esn-fmu tune --search): each dimension's range and how it is drawn,
the default space of a method (what it has, and nothing it ignores), the given configuration as
trial 0 (never clamped), and a point of the space applied to a config."""

from __future__ import annotations


import math
from dataclasses import dataclass, replace
from typing import Any, Mapping


from .config import RunConfig
from .errors import ConfigError


@dataclass(frozen=True, slots=True)
class Dimension:
    """One searched hyperparameter: its config ``path`` and the range searched.

    ``scale`` is ``"log"`` (log-uniform on ``[low, high]``), ``"linear"``, ``"one_minus_log"``
    (``1 - x`` log-uniform, for a forgetting factor near 1), or ``"factor"``: ``choices``,
    multiples of the FMU's sample period.
    """

    name: str
    path: str
    low: float
    high: float
    scale: str
    choices: tuple[float, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        if self.scale not in ("log", "linear", "one_minus_log", "factor"):
            raise ConfigError(f"tune: {self.name}: unknown scale {self.scale!r}")
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low < self.high):
            raise ConfigError(
                f"tune: {self.name}={self.low!r}:{self.high!r} is an empty range: give LOW:HIGH "
                "with LOW < HIGH"
            )
        if self.scale == "log" and not self.low > 0:
            raise ConfigError(f"tune: {self.name} is searched on a log scale: LOW must be > 0")
        if self.scale == "one_minus_log" and not (0 <= self.low and self.high < 1):
            raise ConfigError(
                f"tune: {self.name}={self.low!r}:{self.high!r}: a forgetting factor's range must "
                "lie in [0, 1)"
            )
        if self.scale == "factor":
            inside = tuple(c for c in self.choices if self.low <= c <= self.high)
            if not inside:
                raise ConfigError(
                    f"tune: {self.name}={self.low!r}:{self.high!r} holds none of the sample-period "
                    f"factors {list(self.choices)}"
                )
            object.__setattr__(self, "choices", inside)

    def within(self, low: float, high: float) -> "Dimension":
        """This dimension over ``[low, high]`` instead."""
        return replace(self, low=float(low), high=float(high))

    @property
    def key(self) -> str:
        """The name of what the sampler draws: the value itself, or ``1 - value`` for a
        ``one_minus_log`` dimension (log-uniform near 1)."""
        return f"one_minus_{self.name}" if self.scale == "one_minus_log" else self.name

    def distribution(self) -> Any:
        """The Optuna distribution the sampler draws :attr:`key` from."""
        import optuna

        if self.scale == "factor":
            return optuna.distributions.CategoricalDistribution(list(self.choices))
        if self.scale == "one_minus_log":
            return optuna.distributions.FloatDistribution(1.0 - self.high, 1.0 - self.low, log=True)
        return optuna.distributions.FloatDistribution(self.low, self.high, log=self.scale == "log")

    def value(self, drawn: float) -> float:
        """The hyperparameter's value from what the sampler drew."""
        return 1.0 - float(drawn) if self.scale == "one_minus_log" else float(drawn)

    def drawn(self, value: float) -> float:
        """What the sampler draws for ``value`` (the inverse of :meth:`value`)."""
        return 1.0 - float(value) if self.scale == "one_minus_log" else float(value)

    def record(self) -> dict[str, Any]:
        return {
            "path": self.path,
            "low": self.low,
            "high": self.high,
            "scale": self.scale,
            "choices": list(self.choices),
        }


def _forgetting(low: float, high: float) -> Dimension:
    return Dimension(
        "forgetting_factor",
        "controller.forgetting_factor",
        low,
        high,
        "one_minus_log",
        description="RLS's forgetting factor lambda",
    )


SPACE: dict[str, Dimension] = {
    d.name: d
    for d in (
        Dimension("k_p", "controller.k_p", 1e-4, 1.0, "log", description="P gain K_P"),
        Dimension("k_d", "controller.k_d", 1e-6, 1.0, "log", description="D gain K_D"),
        Dimension(
            "alpha", "controller.alpha", 1e-2, 1e2, "log", description="RLS regularisation alpha"
        ),
        _forgetting(0.97, 0.99999),
        Dimension(
            "leak_rate", "controller.leak_rate", 0.1, 1.0, "linear", description="leak gamma"
        ),
        Dimension(
            "spectral_radius",
            "controller.spectral_radius",
            0.1,
            1.2,
            "linear",
            description="spectral radius",
        ),
        Dimension(
            "step_factor",
            "fmu.step_size",
            0.5,
            4.0,
            "factor",
            choices=(0.5, 1.0, 2.0, 4.0),
            description="the FMU's sample period, as a multiple of its own",
        ),
    )
}
"""What ``tune`` searches by default (``--search NAME[=LOW:HIGH]`` picks and narrows): the P-D
gains, RLS's alpha and forgetting factor on log scales, the reservoir's leak and spectral radius,
and, for an FMU, the sample period as 0.5, 1, 2 or 4 times its own (``step_factor``: the step
size is the factor times the FMU's DefaultExperiment step, or the one given; a co-simulation FMU
that refuses another communication step fails those trials, which the study records)."""


_FEEDBACK = ("k_p", "k_d")
"""What only a method with the P-D feedback uses."""


def search_space(
    config: RunConfig, search: Mapping[str, tuple[float, float] | None] | None = None
) -> dict[str, Dimension]:
    """The dimensions a study of ``config`` searches: ``search`` maps names of :data:`SPACE` to a
    range (or ``None``: its default range); ``None`` searches every dimension that applies (the
    sample period only for an FMU plant)."""
    if search is not None and not search:
        raise ConfigError("tune: nothing to search (an empty --search list)")
    chosen = search if search is not None else {n: None for n in SPACE}
    out = {}
    for name, bounds in chosen.items():
        if name not in SPACE:
            raise ConfigError(f"tune: unknown parameter {name!r}: choose from {', '.join(SPACE)}")
        unused = _unused_by(config, name)
        if unused is not None:
            if search is None:
                continue
            raise ConfigError(f"tune: {name} {unused}: searching it would change nothing")
        dim = SPACE[name]
        out[name] = dim if bounds is None else dim.within(*bounds)
        _check_range(config, out[name])
    if not out:
        raise ConfigError(f"tune: {config.method.spec.label} has nothing to search")
    return out


def _unused_by(config: RunConfig, name: str) -> str | None:
    """Why ``config``'s run does not use the hyperparameter ``name`` (``None``: it does)."""
    spec = config.method.spec
    if name == "step_factor" and config.fmu is None:
        return "scales an FMU's sample period; the built-in plants have a fixed one"
    if name in _FEEDBACK and not spec.feedback:
        return f"is a gain of the P-D feedback, which {spec.label} does not have"
    if name not in _FEEDBACK and name != "step_factor" and not spec.feedforward:
        return f"is a hyperparameter of the ESN, which {spec.label} does not have"
    return None


def _check_range(config: RunConfig, dim: Dimension) -> None:
    """Refuse, before any trial, a range whose ends the controller refuses (a leak rate of 5, a
    negative spectral radius), and one that does not hold the configuration as given (the
    study's first trial is that configuration, so the best is never worse than it)."""
    if dim.scale == "factor":
        if 1.0 not in dim.choices:
            raise ConfigError(
                f"tune: step_factor={dim.low:g}:{dim.high:g} leaves out 1 (the FMU's own sample "
                "period, the configuration as given): widen the range to hold 1"
            )
        return
    field_name = dim.path.split(".", 1)[1]
    for end in (dim.low, dim.high):
        try:
            replace(config.controller, **{field_name: end})
        except ConfigError as exc:
            raise ConfigError(f"tune: {dim.name}={dim.low:g}:{dim.high:g}: {exc}") from None
    given = getattr(config.controller, field_name)
    if isinstance(given, (int, float)) and not dim.low <= float(given) <= dim.high:
        raise ConfigError(
            f"tune: {dim.name}={dim.low:g}:{dim.high:g} does not hold the configuration as given "
            f"({dim.name}={float(given):g}), the study's first trial: widen the range to hold it, "
            f"or give {dim.name} inside it"
        )


def apply_point(
    config: RunConfig, values: Mapping[str, float], space: Mapping[str, Dimension], step: float
) -> RunConfig:
    """``config`` with a trial's values (``step``: the FMU's own sample period)."""
    controller = {}
    plant = config.plant
    for name, value in values.items():
        dim = space[name]
        if dim.scale == "factor":
            plant = replace(plant, step_size=step * value)
        else:
            controller[dim.path.split(".", 1)[1]] = value
    return replace(config, plant=plant, controller=replace(config.controller, **controller))


def given_values(config: RunConfig, space: Mapping[str, Dimension]) -> dict[str, float] | None:
    """The configuration as given, as what the sampler draws (the study's first trial; each
    value lies in its range, :func:`search_space` checked that); ``None`` if a value is a
    distribution (drawn per seed, not one point)."""
    out = {}
    for name, dim in space.items():
        if dim.scale == "factor":
            out[dim.key] = 1.0
            continue
        value = getattr(config.controller, dim.path.split(".", 1)[1])
        if not isinstance(value, (int, float)):
            return None
        out[dim.key] = dim.drawn(float(value))
    return out


CENTRE = 100.0
"""With a commissioned plant, the P-D gains are searched from their commissioned value divided
by this to it multiplied by this (log scale), unless a range is given."""


def centred(
    space: Mapping[str, Dimension],
    config: RunConfig,
    search: Mapping[str, tuple[float, float] | None] | None,
) -> dict[str, Dimension]:
    """``space`` with the P-D gains searched around the commissioned ones (:data:`CENTRE`), where
    no range was given."""
    out = dict(space)
    for name in ("k_p", "k_d"):
        value = getattr(config.controller, name)
        given = search is not None and search.get(name) is not None
        if name in out and not given and isinstance(value, (int, float)) and value > 0:
            out[name] = out[name].within(value / CENTRE, value * CENTRE)
    return out


def own_step(config: RunConfig) -> float:
    """The FMU's sample period as given or declared (what ``step_factor`` multiplies)."""
    fmu = config.fmu
    if fmu is None:
        return 1.0
    if fmu.step_size is not None:
        return float(fmu.step_size)
    from .fmu import is_ssp, open_archive
    from .fmu.resolution import with_experiment
    from .fmu.ssp import with_system_experiment

    with open_archive(fmu.path) as archive:  # an FMU's DefaultExperiment, or a system's step
        given = with_system_experiment if is_ssp(fmu.path) else with_experiment
        return float(given(fmu, archive).step_size)

"""Frozen, validated configurations of a run.

Defaults are the paper's (section 3.1).  Vary a configuration with
:func:`dataclasses.replace`; every field is checked on construction, and the
message names the bad value and what is allowed.
"""

from __future__ import annotations

import enum
import math
import os
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from plant_models import PlantSpec

from .fmu.plant import FmuPlantConfig

from .errors import ConfigError
from .plants import builtin_plant_spec, plant_errors
from .hyper import HYPER_NAMES, HYPER_RANGES, Hyper, LogUniform, OneMinusLogUniform, Uniform, hyper_bounds, hyper_to_json, parse_hyper
from .references import TRACKING, Reference, reference_from_dict

__all__ = ["Method", "PriorConfig", "ControllerConfig", "RunConfig"]


class Method(str, enum.Enum):
    """The four control methods compared in the paper."""

    ESN_FB = "esn+fb"
    """Online ESN feedforward plus P-D feedback, eq. (ESN+FB output)."""
    ESN = "esn"
    """Online ESN alone, ``u_k = u^f_k``."""
    TESN = "tesn"
    """ESN pre-trained on prior open-loop data, then as ESN."""
    FB = "fb"
    """P-D feedback alone, ``u_k = ū_{k-1} + u^b_k``."""

    @classmethod
    def parse(cls, value: "str | Method") -> "Method":
        if isinstance(value, Method):
            return value
        for m in cls:
            if m.value == str(value).lower():
                return m
        raise ConfigError(f"unknown method {value!r}: choose one of {', '.join(m.value for m in cls)}")

    @property
    def uses_esn(self) -> bool:
        return self is not Method.FB


@dataclass(frozen=True, slots=True, kw_only=True)
class PriorConfig:
    """TESN's prior open-loop training data: ``steps`` inputs ``f_sat(N(mean, std))``.

    The paper's TESN uses ``N(1, 0.3)`` for 100 steps; the Discussion also uses
    ``N(0.15, 0.05)``, ``N(2.4, 0.8)``, ``N(0.24, 0.08)`` and ``N(1.5, 0.5)``.
    """

    mean: float = 1.0
    std: float = 0.3
    steps: int = 100

    def __post_init__(self) -> None:
        _require(_finite(self.mean), "prior mean", self.mean, "a finite number")
        _require(_finite(self.std) and self.std >= 0, "prior std", self.std, "a finite number >= 0")
        _require(_is_int(self.steps) and self.steps >= 1, "prior steps", self.steps, "an integer >= 1")


@dataclass(frozen=True, slots=True, kw_only=True)
class ControllerConfig:
    """Hyperparameters of the ESN, the RLS, the P-D law and the sensor (section 3.1).

    ``alpha``, ``forgetting_factor``, ``k_p`` and ``k_d`` may be a float or a
    distribution (:mod:`esn_fmu.hyper`) drawn once per seed.
    """

    reservoir_size: int = 50
    leak_rate: float = 0.8
    spectral_radius: float = 0.8
    input_scaling: float = 0.1
    tap_size: int = 5
    washout_steps: int = 100
    readout_init_scale: float = 0.01
    alpha: Hyper = 1.0
    forgetting_factor: Hyper = 1.0 - 1e-3
    k_p: Hyper = 1e-3
    k_d: Hyper = 1e-5
    noise_std: float = 0.01
    prior: PriorConfig = field(default_factory=PriorConfig)

    def __post_init__(self) -> None:
        _require(_is_int(self.reservoir_size) and self.reservoir_size >= 1, "reservoir_size r", self.reservoir_size, "an integer >= 1")
        _require(_is_int(self.tap_size) and self.tap_size >= 1, "tap_size delta", self.tap_size, "an integer >= 1")
        _require(_is_int(self.washout_steps) and self.washout_steps >= 0, "washout_steps", self.washout_steps, "an integer >= 0")
        _require(_finite(self.leak_rate) and 0 < self.leak_rate <= 1, "leak_rate gamma", self.leak_rate, "in (0, 1]")
        _require(_finite(self.spectral_radius) and self.spectral_radius > 0, "spectral_radius", self.spectral_radius, "> 0")
        _require(_finite(self.input_scaling) and self.input_scaling >= 0, "input_scaling", self.input_scaling, ">= 0")
        _require(_finite(self.readout_init_scale) and self.readout_init_scale >= 0, "readout_init_scale", self.readout_init_scale, ">= 0")
        _require(_finite(self.noise_std) and self.noise_std >= 0, "noise_std", self.noise_std, ">= 0")
        for name, (allowed, check) in HYPER_RANGES.items():
            value = getattr(self, name)
            if isinstance(value, (str, int)) and not isinstance(value, bool):
                value = parse_hyper(value, name=name)
                object.__setattr__(self, name, value)
            _require(isinstance(value, (float, Uniform, LogUniform, OneMinusLogUniform)), name, value,
                     f"{allowed}: a number or a distribution such as 'U(a,b)'")
            lo, hi = hyper_bounds(value)
            _require(_finite(lo) and _finite(hi) and check(lo, hi), name, value, allowed)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "prior":
                out[f.name] = {"mean": value.mean, "std": value.std, "steps": value.steps}
            elif f.name in HYPER_NAMES:
                out[f.name] = hyper_to_json(value)
            else:
                out[f.name] = value
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "ControllerConfig":
        data = dict(data)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown controller setting(s) {unknown}: allowed are {sorted(known)}")
        if "prior" in data:
            prior = data["prior"]
            if not isinstance(prior, dict):
                raise ConfigError(f"controller prior={prior!r}: expected a table with mean, std, steps")
            allowed = {"mean", "std", "steps"}
            if set(prior) - allowed:
                raise ConfigError(f"unknown prior setting(s) {sorted(set(prior) - allowed)}: allowed are {sorted(allowed)}")
            data["prior"] = PriorConfig(**prior)
        for name in HYPER_NAMES:
            if name in data:
                data[name] = parse_hyper(data[name], name=name)
        return cls(**data)

    @property
    def random_hyperparameters(self) -> tuple[str, ...]:
        """Names of the hyperparameters drawn per seed."""
        return tuple(
            n for n in HYPER_NAMES if not isinstance(getattr(self, n), (int, float))
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class RunConfig:
    """What one run simulates: a method on a plant following a reference for ``steps`` steps.

    The seeds are not part of the configuration: the same configuration is run
    for any set of seeds, and each seed's result does not depend on the others.

    Examples
    --------
    >>> cfg = RunConfig(method="esn+fb", steps=2000)
    >>> cfg.method, cfg.plant.name, cfg.reference.name
    (<Method.ESN_FB: 'esn+fb'>, 'nonlinear1', 'tracking')
    """

    method: Method = Method.ESN_FB
    plant: "PlantSpec | FmuPlantConfig" = field(default_factory=lambda: builtin_plant_spec("nonlinear1"))
    """A built-in plant (:class:`~plant_models.PlantSpec`) or an FMU (:class:`~esn_fmu.fmu.FmuPlantConfig`)."""
    reference: Reference = TRACKING
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    steps: int = 10_000

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", Method.parse(self.method))
        if not isinstance(self.plant, (PlantSpec, FmuPlantConfig)):
            raise ConfigError(f"plant={self.plant!r}: expected a built-in plant (builtin_plant_spec(...)) "
                              "or an FMU (FmuPlantConfig(...))")
        delta = self.controller.tap_size
        _require(
            _is_int(self.steps) and self.steps > delta,
            "steps",
            self.steps,
            f"an integer > tap_size delta={delta} (the ESN-L needs a full window of outputs)",
        )

    @property
    def fmu(self) -> "FmuPlantConfig | None":
        """The FMU plant, or ``None`` for a built-in plant."""
        return self.plant if isinstance(self.plant, FmuPlantConfig) else None

    def to_dict(self) -> dict[str, Any]:
        """As JSON: an FMU plant is ``{"fmu": {...}}``, a built-in one its coefficients."""
        return {
            "method": self.method.value,
            "plant": {"fmu": self.plant.to_dict()} if self.fmu is not None else self.plant.to_dict(),
            "reference": self.reference.to_dict(),
            "controller": self.controller.to_dict(),
            "steps": self.steps,
        }

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> "RunConfig":
        """The run a TOML study file describes (as ``esn-fmu run --config``; its ``seeds`` are the caller's,
        see :func:`seeds_from_toml`); an ``[fmu]`` table makes the plant an FMU."""
        data = read_toml(path)
        data.pop("seeds", None)
        data.pop("seed_start", None)
        fmu = data.pop("fmu", None)
        config = cls.from_dict(data)
        return config if fmu is None else cls(method=config.method, plant=FmuPlantConfig.from_dict(fmu),
                                              reference=config.reference, controller=config.controller,
                                              steps=config.steps)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "RunConfig":
        allowed = {"method", "plant", "reference", "controller", "steps"}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ConfigError(f"unknown run setting(s) {unknown}: allowed are {sorted(allowed)}")
        kwargs: dict[str, Any] = {}
        if "method" in data:
            kwargs["method"] = Method.parse(data["method"])
        if "plant" in data:
            plant = data["plant"]
            if isinstance(plant, dict) and "fmu" in plant:
                kwargs["plant"] = FmuPlantConfig.from_dict(plant["fmu"])
            else:
                if "name" not in plant and "before" not in plant:
                    raise ConfigError("plant: expected 'name' (nonlinear1, nonlinear2 or switching), 'before' "
                                      "coefficients, or an 'fmu' table")
                switch = {"switch_step": plant["switch_step"]} if "switch_step" in plant else {}
                with plant_errors():
                    kwargs["plant"] = (PlantSpec.from_dict(plant) if "before" in plant
                                       else builtin_plant_spec(plant["name"], **switch))
        if "reference" in data:
            kwargs["reference"] = reference_from_dict(data["reference"])
        if "controller" in data:
            kwargs["controller"] = ControllerConfig.from_dict(data["controller"])
        if "steps" in data:
            kwargs["steps"] = data["steps"]
        return cls(**kwargs)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _require(ok: bool, name: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"{name}={value!r} is not allowed: must be {allowed}")


# ---------------------------------------------------------------------------------------------
# TOML study files

_NUMBER = (int, float)
_FIELD_KINDS = {"int": int, "float": _NUMBER, "Hyper": (*_NUMBER, str), "PriorConfig": {
    "mean": _NUMBER, "std": _NUMBER, "steps": int}}
_TOML_SCHEMA: dict[str, Any] = {
    "method": str, "steps": int, "seeds": (int, list), "seed_start": int,
    "plant": {"name": str, "switch_step": int, "before": list, "after": list},
    "reference": dict, "fmu": dict,
    # the controller's keys and kinds are its config's fields
    "controller": {f.name: _FIELD_KINDS[str(f.type)] for f in fields(ControllerConfig)},
}
_KIND_NAMES = {str: "a string", int: "an integer", float: "a number", list: "a list", dict: "a table"}


def _kind(expected: Any) -> str:
    kinds = expected if isinstance(expected, tuple) else (expected,)
    if float in kinds:
        kinds = tuple(k for k in kinds if k is not int)  # "a number" says both
    return " or ".join(_KIND_NAMES[k] for k in kinds)


def check_toml_types(data: Mapping[str, Any], schema: Mapping[str, Any] = _TOML_SCHEMA, prefix: str = "") -> None:
    """Check the kinds of a study file's values, naming the key path: ``controller.prior: expected a table``."""
    for key, value in data.items():
        where = f"{prefix}{key}"
        if key not in schema:
            raise ConfigError(f"{where}: unknown setting; allowed {'here ' if prefix else ''}are "
                              f"{', '.join(sorted(schema))}")
        expected = schema[key]
        if isinstance(expected, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{where}: expected a table, got {value!r}")
            check_toml_types(value, expected, f"{where}.")
            continue
        kinds = expected if isinstance(expected, tuple) else (expected,)
        ok = isinstance(value, kinds) and not isinstance(value, bool)
        if not ok:
            raise ConfigError(f"{where}: expected {_kind(expected)}, got {value!r}")
        if key == "seeds" and isinstance(value, list):
            bad = [s for s in value if isinstance(s, bool) or not isinstance(s, int)]
            if bad or not value:
                raise ConfigError(f"seeds: expected a non-empty list of integers, got {value!r}")


def read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A study file's tables, parsed and kind-checked (see :func:`check_toml_types`)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"config file {str(path)!r} is a directory, not a TOML file")
    if not path.is_file():
        raise ConfigError(f"config file {str(path)!r} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"config file {str(path)!r} is not valid TOML: {exc}") from exc
    check_toml_types(data)
    return data


def seeds_from_toml(path: str | os.PathLike[str], default: int = 100) -> list[int]:
    """The seeds a study file names: ``seeds = N`` (from ``seed_start``, default 0) or ``seeds = [..]``."""
    data = read_toml(path)
    seeds, start = data.get("seeds", default), data.get("seed_start", 0)
    if isinstance(seeds, list):
        return list(seeds)
    if seeds < 1 or start < 0:
        raise ConfigError(f"seeds={seeds!r}, seed_start={start!r}: need seeds >= 1 and seed_start >= 0")
    return list(range(start, start + seeds))

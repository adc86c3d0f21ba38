"""Frozen, validated configurations of a run.

Defaults are the paper's (section 3.1).  Vary a configuration with
:func:`dataclasses.replace`; every field is checked on construction, and the
message names the bad value and what is allowed.  The configs serialise from their fields
(:mod:`esn_fmu.fields`); the plants' configs beside the paper's are :mod:`esn_fmu.plant_config`'s.
TOML study files are read and kind-checked here (:func:`read_toml`, :func:`study_config`).
"""

from __future__ import annotations

import os
import sys
import typing
from contextlib import contextmanager
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from plant_models import PlantSpec, PlantSpecError
from plant_models import builtin_plant_spec as _builtin_plant_spec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .errors import ConfigError
from .fields import Flag, _Config, _encode, _finite, _is_int, _require, codec, flag, set_path
from .hyper import (
    HYPER_NAMES,
    HYPER_RANGES,
    Hyper,
    LogUniform,
    OneMinusLogUniform,
    Uniform,
    hyper_bounds,
    hyper_to_json,
    parse_hyper,
)
from .methods import Method, MethodError, method_help
from .plant_config import FmuPlantConfig, MimoPlantConfig, PER_ELEMENT, mimo_plant_names
from .references import TRACKING, Reference, reference_from_dict, tracking
from .signals import SISO, SignalLayout

__all__ = [
    "Flag",
    "Method",
    "PriorConfig",
    "ControllerConfig",
    "FmuPlantConfig",
    "MimoPlantConfig",
    "mimo_plant_names",
    "RunConfig",
    "builtin_plant_spec",
    "config_flags",
    "plant_errors",
    "set_path",
    "study_config",
    "PER_ELEMENT",
]


@contextmanager
def plant_errors() -> Iterator[None]:
    """Turn ``plant_models``' errors into the core's :class:`ConfigError` (``plant_models``
    imports nothing of ours)."""
    try:
        yield
    except PlantSpecError as exc:
        raise ConfigError(str(exc)) from None


def builtin_plant_spec(name: str, **kwargs: Any) -> PlantSpec:
    """A built-in plant by name: ``nonlinear1``, ``nonlinear2``, or ``switching`` (with
    ``switch_step``).

    Examples
    --------
    >>> builtin_plant_spec("switching", switch_step=2000).switch_step
    2000
    """
    with plant_errors():
        return _builtin_plant_spec(name, **kwargs)


HYPER_CODEC = codec(hyper_to_json, lambda value, name: parse_hyper(value, name=name))
"""A hyperparameter: a number or a distribution's text form (``10**U(-1,1)``)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class PriorConfig(_Config):
    """TESN's prior open-loop training data: ``steps`` inputs ``f_sat(N(mean, std))``.

    The paper's TESN uses ``N(1, 0.3)`` for 100 steps; the Discussion also uses
    ``N(0.15, 0.05)``, ``N(2.4, 0.8)``, ``N(0.24, 0.08)`` and ``N(1.5, 0.5)``.
    """

    mean: float = field(
        default=1.0,
        metadata=flag("--prior-mean", "prior phase (TESN, TESN+FB): input mean", "float"),
    )
    std: float = field(default=0.3, metadata=flag("--prior-std", "prior phase: input std", "float"))
    steps: int = field(default=100, metadata=flag("--prior-steps", "prior phase: length", "int"))

    def __post_init__(self) -> None:
        _require(_finite(self.mean), "prior mean", self.mean, "a finite number")
        _require(_finite(self.std) and self.std >= 0, "prior std", self.std, "a finite number >= 0")
        _require(
            _is_int(self.steps) and self.steps >= 1, "prior steps", self.steps, "an integer >= 1"
        )


def _gain_matrix(value: Any, name: str) -> tuple[tuple[float, ...], ...] | None:
    """A gain matrix as a tuple of rows of floats (lists from TOML or JSON taken), checked: at
    least one row, every row as long and non-empty, every entry a finite number."""
    if value is None:
        return None
    rows = value.tolist() if isinstance(value, np.ndarray) else value
    ok = (
        isinstance(rows, (list, tuple))
        and len(rows) > 0
        and all(isinstance(row, (list, tuple)) and len(row) > 0 for row in rows)
        and len({len(row) for row in rows}) == 1
        and all(_finite(v) and not isinstance(v, bool) for row in rows for v in row)
    )
    _require(
        ok,
        name,
        value,
        "a matrix of finite numbers, a row per input and a column per output "
        "(e.g. ((1, 1), (1, -1)))",
    )
    return tuple(tuple(float(v) for v in row) for row in rows)


@dataclass(frozen=True, slots=True, kw_only=True)
class ControllerConfig(_Config):
    """Hyperparameters of the ESN, the RLS, the P-D law and the sensor (section 3.1).

    ``alpha``, ``forgetting_factor``, ``k_p`` and ``k_d`` may be a float or a
    distribution (:mod:`esn_fmu.hyper`) drawn once per seed.
    """

    reservoir_size: int = field(default=50, metadata=flag("--reservoir-size", "r", "int"))
    leak_rate: float = field(default=0.8, metadata=flag("--leak-rate", "gamma", "float"))
    spectral_radius: float = field(
        default=0.8, metadata=flag("--spectral-radius", "the reservoir's spectral radius", "float")
    )
    input_scaling: float = 0.1
    tap_size: int = field(default=5, metadata=flag("--tap-size", "delta", "int"))
    washout_steps: int = 100
    readout_init_scale: float = 0.01
    alpha: Hyper = field(
        default=1.0,
        metadata={
            **HYPER_CODEC,
            **flag("--alpha", "RLS alpha: a number or a distribution such as '10**U(-1,1)'"),
        },
    )
    forgetting_factor: Hyper = field(
        default=1.0 - 1e-3,
        metadata={
            **HYPER_CODEC,
            **flag("--forgetting-factor", "RLS lambda: a number or e.g. '1-10**U(-4,-2)'"),
        },
    )
    k_p: Hyper = field(
        default=1e-3,
        metadata={**HYPER_CODEC, **flag("--kp", "P gain K_P: a number or e.g. 'U(0,0.01)'")},
    )
    k_d: Hyper = field(
        default=1e-5,
        metadata={**HYPER_CODEC, **flag("--kd", "D gain K_D: a number or e.g. 'U(0,1e-4)'")},
    )
    noise_std: float = field(
        default=0.01, metadata=flag("--noise-std", "sensor noise std", "float")
    )
    prior: PriorConfig = field(default_factory=PriorConfig)
    pairing: tuple[int, ...] | None = field(
        default=None,
        metadata={
            "omit_none": True,
            **flag(
                "--pairing",
                "a plant with several inputs and outputs: the output (index, in the plant's "
                "order) each input's P-D law acts on, e.g. 1,0",
                "pairing",
                default="input i with output i",
            ),
        },
    )
    """For a plant with several inputs and outputs: the output each input's P-D law acts on
    (``pairing[i]``, indices in the plant's declared order; ``None``: input ``i`` with output
    ``i``). Ignored by the paper's one-input, one-output loop."""
    gain_p: tuple[tuple[float, ...], ...] | None = field(
        default=None,
        metadata={
            "omit_none": True,
            **flag(
                "--gain-p",
                "a plant with several inputs and outputs: the P term's gain matrix G_P instead of "
                "a pairing, a row per input (separated by ';') of a gain per output, e.g. "
                "'1,1;1,-1'; input i's P term is K_P sum_j G_P[i,j] e_j (needed when inputs and "
                "outputs differ in number)",
                "matrix",
            ),
        },
    )
    """For a plant with several inputs and outputs: the P term's gain matrix ``G_P`` (m rows, one
    per input; p columns, one per output), instead of a pairing: input ``i``'s P term is
    ``k_p sum_j G_P[i, j] e_j`` (``k_p = 1`` makes ``G_P`` the gains themselves).  Needed when
    the plant has more inputs than outputs or fewer."""
    gain_d: tuple[tuple[float, ...], ...] | None = field(
        default=None,
        metadata={
            "omit_none": True,
            **flag(
                "--gain-d",
                "the D term's gain matrix G_D, as --gain-p",
                "matrix",
                default="--gain-p's",
            ),
        },
    )
    """The D term's gain matrix ``G_D`` (as ``gain_p``; ``None``: ``gain_p``'s)."""

    def __post_init__(self) -> None:
        if isinstance(self.pairing, list):
            object.__setattr__(self, "pairing", tuple(self.pairing))
        for name in ("gain_p", "gain_d"):
            object.__setattr__(self, name, _gain_matrix(getattr(self, name), name))
        _require(
            self.gain_d is None or self.gain_p is not None,
            "gain_d",
            self.gain_d,
            "given with gain_p (the D term's matrix defaults to the P term's)",
        )
        _require(
            self.gain_p is None or self.pairing is None,
            "pairing",
            self.pairing,
            "left out when gain_p is given (the gain matrix says how the inputs act on the "
            "outputs)",
        )
        if self.gain_p is not None and self.gain_d is not None:
            rows, columns = len(self.gain_p), len(self.gain_p[0])
            _require(
                (len(self.gain_d), len(self.gain_d[0])) == (rows, columns),
                "gain_d",
                self.gain_d,
                f"a matrix of gain_p's shape, {rows} x {columns}",
            )
        _require(
            self.pairing is None
            or (
                isinstance(self.pairing, tuple)
                and len(self.pairing) > 0
                and all(_is_int(j) and j >= 0 for j in self.pairing)
                and len(set(self.pairing)) == len(self.pairing)
            ),
            "pairing",
            self.pairing,
            "distinct output indices >= 0, one per input (e.g. (1, 0)), or None",
        )
        _require(
            _is_int(self.reservoir_size) and self.reservoir_size >= 1,
            "reservoir_size r",
            self.reservoir_size,
            "an integer >= 1",
        )
        _require(
            _is_int(self.tap_size) and self.tap_size >= 1,
            "tap_size delta",
            self.tap_size,
            "an integer >= 1",
        )
        _require(
            _is_int(self.washout_steps) and self.washout_steps >= 0,
            "washout_steps",
            self.washout_steps,
            "an integer >= 0",
        )
        _require(
            _finite(self.leak_rate) and 0 < self.leak_rate <= 1,
            "leak_rate gamma",
            self.leak_rate,
            "in (0, 1]",
        )
        _require(
            _finite(self.spectral_radius) and self.spectral_radius > 0,
            "spectral_radius",
            self.spectral_radius,
            "> 0",
        )
        _require(
            _finite(self.input_scaling) and self.input_scaling >= 0,
            "input_scaling",
            self.input_scaling,
            ">= 0",
        )
        _require(
            _finite(self.readout_init_scale) and self.readout_init_scale >= 0,
            "readout_init_scale",
            self.readout_init_scale,
            ">= 0",
        )
        _require(
            _finite(self.noise_std) and self.noise_std >= 0, "noise_std", self.noise_std, ">= 0"
        )
        for name, (allowed, check) in HYPER_RANGES.items():
            value = getattr(self, name)
            if isinstance(value, (str, int)) and not isinstance(value, bool):
                value = parse_hyper(value, name=name)
                object.__setattr__(self, name, value)
            _require(
                isinstance(value, (float, Uniform, LogUniform, OneMinusLogUniform)),
                name,
                value,
                f"{allowed}: a number or a distribution such as 'U(a,b)'",
            )
            lo, hi = hyper_bounds(value)
            _require(_finite(lo) and _finite(hi) and check(lo, hi), name, value, allowed)

    @property
    def random_hyperparameters(self) -> tuple[str, ...]:
        """Names of the hyperparameters drawn per seed."""
        return tuple(n for n in HYPER_NAMES if not isinstance(getattr(self, n), (int, float)))


def _plant_to_json(plant: "PlantSpec | FmuPlantConfig | MimoPlantConfig") -> dict[str, Any]:
    """A built-in plant is its coefficients (a MIMO one its name); an FMU plant
    ``{"fmu": {...}}``."""
    return {"fmu": plant.to_dict()} if isinstance(plant, FmuPlantConfig) else plant.to_dict()


def _plant_from_json(
    plant: Any, name: str = "plant"
) -> "PlantSpec | FmuPlantConfig | MimoPlantConfig":
    if isinstance(plant, (PlantSpec, FmuPlantConfig, MimoPlantConfig)):
        return plant
    if not isinstance(plant, Mapping):
        raise ConfigError(f"plant: expected a table, got {plant!r}")
    if plant.get("name") in mimo_plant_names():
        if set(plant) != {"name"}:
            extra = sorted(set(plant) - {"name"})
            raise ConfigError(f"plant: {plant['name']} takes only its name (it has {extra})")
        return MimoPlantConfig(plant["name"])
    if "fmu" in plant:
        if set(plant) != {"fmu"}:
            raise ConfigError(
                "plant: a built-in plant and an FMU exclude each other (give name or fmu, not both)"
            )
        return FmuPlantConfig.from_dict(plant["fmu"])
    if "name" not in plant and "before" not in plant:
        raise ConfigError(
            "plant: expected 'name' (nonlinear1, nonlinear2 or switching), 'before' "
            "coefficients, or an 'fmu' table"
        )
    switch = {"switch_step": plant["switch_step"]} if "switch_step" in plant else {}
    with plant_errors():
        return (
            PlantSpec.from_dict(plant)
            if "before" in plant
            else builtin_plant_spec(plant["name"], **switch)
        )


def _method_from_json(value: Any, name: str = "method") -> Method:
    try:
        return Method.parse(value)
    except MethodError as exc:
        raise ConfigError(str(exc)) from None


@dataclass(frozen=True, slots=True, kw_only=True)
class RunConfig(_Config):
    """What one run simulates: a method on a plant following a reference for ``steps`` steps.

    The seeds are not part of the configuration: the same configuration is run
    for any set of seeds, and each seed's result does not depend on the others.

    Examples
    --------
    >>> cfg = RunConfig(method="esn+fb", steps=2000)
    >>> cfg.method, cfg.plant.name, cfg.reference.name
    (<Method.ESN_FB: 'esn+fb'>, 'nonlinear1', 'tracking')
    """

    method: Method = field(
        default=Method.ESN_FB,
        metadata={**codec(_encode, _method_from_json), **flag("--method", method_help(), "method")},
    )
    """A control method (:mod:`esn_fmu.methods`)."""
    plant: "PlantSpec | FmuPlantConfig | MimoPlantConfig" = field(
        default_factory=lambda: builtin_plant_spec("nonlinear1"),
        metadata=codec(_plant_to_json, _plant_from_json),
    )
    """A built-in plant (:class:`~plant_models.PlantSpec`), a built-in plant with several inputs
    and outputs (:class:`MimoPlantConfig`) or an FMU (:class:`FmuPlantConfig`)."""
    reference: Reference = field(
        default=TRACKING, metadata=codec(_encode, lambda value, name: reference_from_dict(value))
    )
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    steps: int = field(default=10_000, metadata=flag("--steps", "closed-loop steps", "int"))

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", _method_from_json(self.method))
        if not isinstance(self.plant, (PlantSpec, FmuPlantConfig, MimoPlantConfig)):
            raise ConfigError(
                f"plant={self.plant!r}: expected a built-in plant (builtin_plant_spec(...), "
                "MimoPlantConfig(...)) or an FMU (FmuPlantConfig(...))"
            )
        if self.reference == TRACKING and self.signals().p > 1:  # the tracking signal per output
            object.__setattr__(self, "reference", tracking(self.signals().p))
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

    def signals(self) -> SignalLayout:
        """The plant's inputs and outputs as the config names them: an FMU's variables, else one
        input and one output (a plant object's are its own ``signals()``)."""
        if isinstance(self.plant, (FmuPlantConfig, MimoPlantConfig)):
            return self.plant.signals()
        return SISO

    def with_absolute_paths(self) -> "RunConfig":
        """This config with its FMU's path absolute (what ``run.json`` and ``best.toml`` record:
        the same file from whatever directory they are read)."""
        fmu = self.fmu
        if fmu is None or Path(fmu.path).is_absolute():
            return self
        return replace(self, plant=replace(fmu, path=Path(os.path.abspath(fmu.path))))

    @classmethod
    def from_toml(cls, path: str | os.PathLike[str]) -> "RunConfig":
        """The run a TOML study file describes (as ``esn-fmu run --config``; its ``seeds`` are
        the caller's, see :func:`seeds_from_toml`); an ``[fmu]`` table makes the
        plant an FMU."""
        return study_config(split_study(read_toml(path))[0])


DEFAULT_SEEDS = 100
"""Seeds a run takes when neither ``--seeds`` nor the study file says."""
DEFAULT_SEED_START = 0
"""The first seed of ``seeds = N`` when neither ``--seed-start`` nor the study file says."""


# -- TOML study files ---------------------------------------------------------------------------


def split_study(data: Mapping[str, Any]) -> tuple[dict[str, Any], Any, Any, dict[str, Any]]:
    """A study file's tables split by what they say: what the run runs (the tables
    :func:`study_config` takes), its ``seeds`` (``None`` if not given), its ``seed_start`` (0) and
    where it is written (``storage_options``, ``{}``).  The one split, for ``esn-fmu run
    --config``, :meth:`RunConfig.from_toml` and every command that reads a study file."""
    run = dict(data)
    seeds, start = run.pop("seeds", None), run.pop("seed_start", DEFAULT_SEED_START)
    return run, seeds, start, dict(run.pop("storage_options", None) or {})


def study_config(data: Mapping[str, Any]) -> RunConfig:
    """The run a study file's tables describe (seeds removed): ``[fmu]`` is the plant when given."""
    data = dict(data)
    fmu = data.pop("fmu", None)
    if fmu is not None:
        if "plant" in data:
            raise ConfigError(
                "plant and fmu exclude each other: a run has one plant (--plant or --fmu)"
            )
        data["plant"] = {"fmu": fmu}
    reference = data.pop("reference", None)
    config = RunConfig.from_dict(data)
    if reference is None:
        return config
    # a file's columns default to the plant's outputs' names (several outputs)
    return replace(config, reference=reference_from_dict(reference, config.signals().outputs))


_NUMBER = (int, float)
_FIELD_KINDS: dict[str, Any] = {
    "int": int,
    "float": _NUMBER,
    "Hyper": (*_NUMBER, str),
    "str": str,
    "bool": bool,
}


def _field_kinds(cls: type) -> dict[str, Any]:
    """The TOML kinds of a config's fields (a nested config is a table of its own fields');
    computed from the fields when asked, so a new field is accepted in study files without a list
    to update."""
    hints = typing.get_type_hints(cls)
    out: dict[str, Any] = {}
    for f in fields(cls):
        hint = hints.get(f.name)
        if isinstance(hint, type) and issubclass(hint, _Config):
            out[f.name] = _field_kinds(hint)
        else:
            out[f.name] = _FIELD_KINDS.get(str(f.type), object)
    return out


def _toml_schema() -> dict[str, Any]:
    return {
        "method": str,
        "steps": int,
        "seeds": (int, list),
        "seed_start": int,
        "plant": {"name": str, "switch_step": int, "before": list, "after": list},
        "reference": dict,
        "fmu": dict,
        "storage_options": dict,
        # the controller's keys and kinds are its config's fields (the run's, as it resolves them)
        "controller": _field_kinds(typing.get_type_hints(RunConfig)["controller"]),
    }


_KIND_NAMES = {
    str: "a string",
    int: "an integer",
    float: "a number",
    list: "a list",
    dict: "a table",
    bool: "true or false",
}


def _kind(expected: Any) -> str:
    kinds = expected if isinstance(expected, tuple) else (expected,)
    if float in kinds:
        kinds = tuple(k for k in kinds if k is not int)  # "a number" says both
    return " or ".join(_KIND_NAMES[k] for k in kinds)


def check_toml_types(
    data: Mapping[str, Any], schema: Mapping[str, Any] | None = None, prefix: str = ""
) -> None:
    """Check the kinds of a study file's values, naming the key path: ``controller.prior:
    expected a table``."""
    schema = _toml_schema() if schema is None else schema
    for key, value in data.items():
        where = f"{prefix}{key}"
        if key not in schema:
            raise ConfigError(
                f"{where}: unknown setting; allowed {'here ' if prefix else ''}are "
                f"{', '.join(sorted(schema))}"
            )
        expected = schema[key]
        if isinstance(expected, dict):
            if not isinstance(value, dict):
                raise ConfigError(f"{where}: expected a table, got {value!r}")
            check_toml_types(value, expected, f"{where}.")
            continue
        if (
            expected is object
        ):  # a field of a type the study file does not constrain: its config checks it
            continue
        kinds = expected if isinstance(expected, tuple) else (expected,)
        ok = isinstance(value, kinds) and (bool in kinds or not isinstance(value, bool))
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
    except RecursionError:
        raise ConfigError(
            f"config file {str(path)!r} nests its tables or arrays too deeply to be a study file"
        ) from None
    check_toml_types(data)
    return _relative_to(data, path.parent)


def _relative_to(data: dict[str, Any], folder: Path) -> dict[str, Any]:
    """A study file's tables with every relative file path in them (the FMU's, a file
    reference's) taken relative to ``folder``, the study file's own: a study file means the same
    files from whatever directory it is read."""
    for table in (data.get("fmu"), (data.get("plant") or {}).get("fmu"), data.get("reference")):
        if isinstance(table, dict) and isinstance(table.get("path"), str):
            given = Path(table["path"]).expanduser()
            table["path"] = str(given if given.is_absolute() else folder / given)
    return data


def seeds_from_toml(path: str | os.PathLike[str], default: int = DEFAULT_SEEDS) -> list[int]:
    """The seeds a study file names: ``seeds = N`` (from ``seed_start``, default 0) or ``seeds =
    [..]``."""
    _, seeds, start, _ = split_study(read_toml(path))
    seeds = default if seeds is None else seeds
    if isinstance(seeds, list):
        return list(seeds)
    if seeds < 1 or start < 0:
        raise ConfigError(
            f"seeds={seeds!r}, seed_start={start!r}: need seeds >= 1 and seed_start >= 0"
        )
    return list(range(start, start + seeds))


def config_flags() -> list[tuple[str, Flag, Any]]:
    """Every config field the command line sets with a flag of its own, as ``(path, flag,
    default)``: the path dotted through a study file's tables (``controller.k_p``,
    ``fmu.step_size``), the :class:`Flag` its metadata declares, the field's default (``MISSING``
    where it has none); in the configs' field order: the run's, the controller's, its prior's, the
    FMU's."""
    found = []
    for cls, prefix in (
        (RunConfig, ""),
        (ControllerConfig, "controller."),
        (PriorConfig, "controller.prior."),
        (FmuPlantConfig, "fmu."),
    ):
        for f in fields(cls):
            if "flag" in f.metadata:
                found.append((prefix + f.name, f.metadata["flag"], f.default))
    return found

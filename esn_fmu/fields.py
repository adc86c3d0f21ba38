"""The machinery every config shares: serialisation from the fields (:class:`_Config`), a field's
codec and command-line flag in its metadata, and the checks the configs' validations use.

Every config serialises from its fields (:meth:`_Config.to_dict`, :meth:`_Config.from_dict`):
a field's JSON form is its value, a nested config's dict, or what its ``codec`` (field metadata)
says, so a new field reaches ``run.json``, TOML study files and the command line's ``--set``
without a hand-written list to update.
"""

from __future__ import annotations

import math
import typing
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any, Callable, Mapping

from .errors import ConfigError
from .methods import Method

__all__ = ["Flag", "codec", "flag", "set_path"]


def codec(encode: Callable[[Any], Any], decode: Callable[[Any, str], Any]) -> dict[str, Any]:
    """Field metadata: how a field's value is written to JSON and read back (``decode(value,
    field_name)``)."""
    return {"encode": encode, "decode": decode}


@dataclass(frozen=True, slots=True)
class Flag:
    """How the command line sets a config field (the field's ``metadata["flag"]``): the flag of
    ``esn-fmu run`` (and ``tune``, ``inspect`` where they take it), its help and the kind of value
    it takes.  The help's default is the field's own (:func:`config_flags`), never restated."""

    name: str
    """The flag, ``--kp``; its argparse dest is the name without dashes (``kp``)."""
    help: str
    kind: str = "text"
    """What the value is, as the command line parses it: ``text`` (a string the config parses:
    a number or a distribution), ``int``, ``float``, ``path``, ``names`` (repeatable, or a comma
    list), ``matrix`` (rows by ``;``, a row's entries by commas), ``pairing`` (indices by
    commas), ``method`` or ``choice`` (one of :attr:`choices`)."""
    default: str | None = None
    """What the help says the default is where the field's own default does not say it (a
    ``None`` that means "the FMU's DefaultExperiment step size")."""
    choices: tuple[str, ...] | None = None

    KINDS = ("text", "int", "float", "path", "names", "matrix", "pairing", "method", "choice")

    def __post_init__(self) -> None:
        if not self.name.startswith("--") or self.kind not in self.KINDS:
            raise ValueError(
                f"Flag({self.name!r}, kind={self.kind!r}): a --name and one of {self.KINDS}"
            )
        if (self.kind == "choice") != (self.choices is not None):
            raise ValueError(f"Flag({self.name!r}): choices= goes with kind='choice' (only)")


def flag(name: str, help: str, kind: str = "text", **more: Any) -> dict[str, Any]:
    """Field metadata: the command-line flag that sets the field (:class:`Flag`)."""
    return {"flag": Flag(name, help, kind, **more)}


def _encode(value: Any) -> Any:
    if isinstance(value, Method):
        return value.value
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "to_dict"):  # a nested config, a reference, a built-in plant spec
        return value.to_dict()
    if isinstance(value, tuple):
        return [_encode(v) for v in value]
    return value


class _Config:
    """``to_dict`` and ``from_dict`` from a config's fields (a mixin of the frozen config
    dataclasses)."""

    __slots__ = ()

    def to_dict(self) -> dict[str, Any]:
        """As JSON, one key per field."""
        out: dict[str, Any] = {}
        for f in fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            if value is None and f.metadata.get("omit_none"):
                continue  # a field of plants the paper has not (run.json unchanged without it)
            out[f.name] = f.metadata["encode"](value) if "encode" in f.metadata else _encode(value)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "") -> Any:
        """The inverse of :meth:`to_dict`: any subset of the fields (the others take their
        defaults)."""
        label = where or _LABELS.get(cls.__name__, cls.__name__)
        if not isinstance(data, Mapping):
            raise ConfigError(f"{label}: expected a table, got {data!r}")
        known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
        data = _renamed(cls, data, label)
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError(f"unknown {label} setting(s) {unknown}: allowed are {sorted(known)}")
        required = [
            f.name for f in known.values() if f.default is MISSING and f.default_factory is MISSING
        ]
        if any(name not in data for name in required):
            raise ConfigError(
                f"{label} {dict(data)!r}: expected a table with at least {', '.join(required)}"
            )
        hints = typing.get_type_hints(
            cls
        )  # resolved now: a subclass or a replaced class is followed
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            f = known[name]
            if "decode" in f.metadata:
                kwargs[name] = f.metadata["decode"](value, name)
            elif isinstance(hints.get(name), type) and issubclass(hints[name], _Config):
                kwargs[name] = hints[name].from_dict(value, f"{label}.{name}" if where else name)
            else:
                kwargs[name] = value
        try:
            return cls(**kwargs)
        except TypeError as exc:
            raise ConfigError(f"{label}: {exc}") from exc


_RENAMED = {"FmuPlantConfig": {"input": ("inputs", "u"), "output": ("outputs", "y")}}
"""Settings of files written by earlier versions (run.json, study files) under their new name,
with the default they had: an FMU config's one input (output) is one of its ``inputs``
(``outputs``)."""


def _renamed(cls: type, data: Mapping[str, Any], label: str) -> Mapping[str, Any]:
    """``data`` with its settings of an earlier name under their new one (:data:`_RENAMED`)."""
    renamed = _RENAMED.get(cls.__name__, {})
    if not renamed.keys() & data.keys():
        return data
    out = dict(data)
    for old, (new, default) in renamed.items():
        if old not in out:
            continue
        value = out.pop(old)
        if out.get(new) is None:
            out[new] = value
        elif value != default and value not in out[new]:  # earlier versions wrote both
            raise ConfigError(f"{label}: {old}={value!r} and {new}={out[new]!r}: give {new} only")
    return out


_LABELS = {
    "RunConfig": "run",
    "ControllerConfig": "controller",
    "PriorConfig": "prior",
    "FmuPlantConfig": "FMU",
}


def set_path(data: dict[str, Any], path: str, value: Any) -> None:
    """Set ``data["a"]["b"] = value`` for ``path = "a.b"``, making the tables on the way (an
    override)."""
    *tables, key = path.split(".")
    node = data
    for i, name in enumerate(tables):
        child = node.setdefault(name, {})
        if not isinstance(child, dict):
            raise ConfigError(f"{'.'.join(tables[: i + 1])}: expected a table, got {child!r}")
        node = child
    node[key] = value


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _finite(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _require(ok: bool, name: str, value: Any, allowed: str) -> None:
    if not ok:
        raise ConfigError(f"{name}={value!r} is not allowed: must be {allowed}")

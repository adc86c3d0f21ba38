"""What every config shares (esn_fmu.fields): to_dict and from_dict from the fields, a field's
codec and flag in its metadata, names of earlier versions read under their new ones."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from esn_fmu.errors import ConfigError
from esn_fmu.fields import Flag, _Config, codec, flag, set_path


@dataclass(frozen=True, slots=True, kw_only=True)
class Probe(_Config):
    path: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))

    gain: float = field(default=1.0, metadata=flag("--gain", "a gain", "float"))
    scaled: int = field(default=2, metadata=codec(lambda v: v * 10, lambda v, name: v // 10))
    note: str | None = field(default=None, metadata={"omit_none": True})


def test_a_config_is_its_fields_and_reads_back_from_them():
    probe = Probe(path=Path("a.fmu"), gain=0.5)
    assert probe.to_dict() == {"path": "a.fmu", "gain": 0.5, "scaled": 20}  # note omitted
    assert Probe.from_dict(probe.to_dict()) == probe


def test_a_table_with_an_unknown_or_a_missing_setting_is_refused_naming_it():
    with pytest.raises(ConfigError, match="unknown Probe setting\\(s\\) \\['gian'\\]"):
        Probe.from_dict({"path": "a", "gian": 1.0})
    with pytest.raises(ConfigError, match="expected a table with at least path"):
        Probe.from_dict({"gain": 1.0})
    with pytest.raises(ConfigError, match="expected a table"):
        Probe.from_dict(["path"])


def test_a_flag_is_declared_in_the_fields_metadata_and_checked():
    (spec,) = [
        f.metadata["flag"] for f in Probe.__dataclass_fields__.values() if "flag" in f.metadata
    ]
    assert spec == Flag("--gain", "a gain", "float")
    with pytest.raises(ValueError, match="a --name and one of"):
        Flag("gain", "no dashes")
    with pytest.raises(ValueError, match="choices= goes with kind='choice'"):
        Flag("--mode", "a mode", "choice")


def test_set_path_makes_the_tables_on_the_way_and_refuses_a_value_in_the_way():
    data = {"controller": {"alpha": 1.0}}
    set_path(data, "controller.prior.steps", 300)
    assert data == {"controller": {"alpha": 1.0, "prior": {"steps": 300}}}
    with pytest.raises(ConfigError, match="controller.alpha: expected a table, got 1.0"):
        set_path(data, "controller.alpha.x", 2)

"""What a task carries to a worker with no shared disk (esn_fmu.payload): the FMU's bytes and
their sha256, written once per worker process, checked every time."""

from __future__ import annotations

import pytest

from esn_fmu.digest import file_sha256
from esn_fmu.errors import FmuConfigError
from esn_fmu.payload import ShippedFmu
from plant_models.fmus import build_fmu


def test_a_shipped_fmu_is_its_bytes_and_lands_once_per_process_as_the_same_file():
    path = build_fmu("tank", 2)
    shipped = ShippedFmu.read(path)
    assert shipped.name == "tank-fmi2.fmu" and shipped.sha256 == file_sha256(path)
    copy = shipped.local_copy()
    assert copy.name == path.name and copy.read_bytes() == path.read_bytes()
    assert ShippedFmu.read(path).local_copy() == copy  # once per process, by its sha256
    assert "bytes, sha256" in repr(shipped) and len(repr(shipped)) < 100  # not the bytes


def test_bytes_damaged_in_transit_are_refused():
    shipped = ShippedFmu.read(build_fmu("tank", 2))
    flipped = shipped.data[:-1] + bytes([shipped.data[-1] ^ 1])
    damaged = ShippedFmu(shipped.name, flipped, shipped.sha256)
    with pytest.raises(FmuConfigError, match="damaged in transit"):
        damaged.local_copy()

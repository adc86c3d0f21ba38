"""Opening an FMU (esn_fmu.fmu.archive): checked before anything runs, extracted once, its model
description read once, its identity recorded; an unusable file refused naming why."""

from __future__ import annotations

import zipfile

import pytest

from esn_fmu.errors import FmuConfigError
from esn_fmu.fmu import open_fmu
from esn_fmu.fmu.archive import declared_range, describe_fmu, parsed_description
from esn_fmu.digest import file_sha256
from plant_models.fmus import build_fmu
from fmu_files import opened


def test_an_opened_fmu_says_what_it_is_and_where_it_came_from():
    path = build_fmu("typed_plant", 3)
    with open_fmu(path) as archive:
        assert archive.name == "typed_plant-fmi3.fmu" and archive.fmi_version == 3
        assert archive.interfaces == ("co-simulation",)
        assert (archive.directory / "modelDescription.xml").is_file()
        record = archive.provenance("co-simulation")
        assert record["sha256"] == file_sha256(path) and record["fmi_version"] == "3.0"
        assert record["token"] == archive.token and record["interface"] == "co-simulation"
        directory = archive.directory
    assert not directory.exists()  # closing removes what was extracted


def test_declared_range_is_what_the_variable_declares_and_nothing_else():
    with opened("room_heater", 2) as archive:
        assert declared_range(archive.variables["u"]) == {
            "unit": "W",
            "min": "0.0",
            "max": "2000.0",
            "nominal": "1000.0",
        }
        assert declared_range(archive.variables["substeps"]) == {}


def test_a_parsed_description_of_this_file_is_taken_and_of_another_file_ignored(monkeypatch):
    """A worker gets the coordinator's parsed model description: the XML is not read again for
    the same file (by its sha256), and is for another one."""
    import fmpy

    heater, tank = build_fmu("room_heater", 2), build_fmu("tank", 2)
    with open_fmu(heater) as archive:
        parsed = parsed_description(archive, ["u", "y"])
    reads = []
    original = fmpy.read_model_description
    monkeypatch.setattr(
        fmpy, "read_model_description", lambda *a, **k: reads.append(a) or original(*a, **k)
    )
    with open_fmu(heater, parsed) as archive:
        assert set(archive.variables) >= {"u", "y"}
    assert reads == []
    with open_fmu(tank, parsed):
        pass
    assert len(reads) == 1


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: p.write_bytes(b"not a zip"), "not a zip"),
        (lambda p: zipfile.ZipFile(p, "w").writestr("other.txt", "x"), "modelDescription.xml"),
        (lambda p: zipfile.ZipFile(p, "w").writestr("../escape.txt", "x"), "outside"),
    ],
)
def test_a_file_that_is_no_usable_fmu_is_refused_naming_why(tmp_path, make, message):
    path = tmp_path / "bad.fmu"
    make(path)
    with pytest.raises(FmuConfigError, match=message):
        open_fmu(path)


def test_a_missing_file_is_refused_naming_it(tmp_path):
    with pytest.raises(FmuConfigError, match="missing.fmu"):
        open_fmu(tmp_path / "missing.fmu")


def test_describe_lists_the_interfaces_and_every_variable_with_its_declarations():
    text = describe_fmu(build_fmu("room_heater", 2))
    assert "FMI 2.0" in text and "co-simulation" in text
    for name in ("u", "y", "C_th"):
        assert name in text
    assert "2000" in text and "W" in text

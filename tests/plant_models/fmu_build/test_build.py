"""Compiling an FMU (plant_models.fmu_build.build): the cache key follows every input of the
build, the platform's folder is the standard's, a compiler that cannot build is an error."""

from __future__ import annotations

import platform
import sys

import pytest

from plant_models.fmu_build.build import build_key, cache_dir, platform_folder
from plant_models.fmu_build.model import FmuBuildError
from plant_models.fmus import MODELS, build_fmu


@pytest.mark.skipif(
    not (sys.platform.startswith("linux") and platform.machine() == "x86_64"),
    reason="the names of another platform",
)
def test_the_platform_folder_is_the_standards_name_for_it():
    """FMI 1 and 2 name a 64-bit Linux ``linux64``; FMI 3 names it ``x86_64-linux``."""
    assert (platform_folder(1), platform_folder(2), platform_folder(3)) == (
        "linux64",
        "linux64",
        "x86_64-linux",
    )


def test_the_cache_key_changes_with_the_model_the_version_and_the_compiler(monkeypatch):
    tank = MODELS["tank"]
    key = build_key(tank, 2)
    assert key == build_key(tank, 2) and len(key) == 16
    assert key != build_key(tank, 3) and key != build_key(MODELS["room_heater"], 2)
    assert key != build_key(tank, 2, "a header")
    monkeypatch.setenv("CC", "cc -O3")
    assert build_key(tank, 2) != key


def test_a_build_lands_in_the_cache_and_is_taken_from_it(tmp_path):
    first = build_fmu("tank", 2)
    assert first.is_file() and cache_dir() in first.parents
    assert build_fmu("tank", 2) == first
    copy = build_fmu("tank", 2, out=tmp_path)
    assert copy.parent == tmp_path and copy.read_bytes() == first.read_bytes()


def test_a_compiler_that_is_not_there_is_refused_naming_it(monkeypatch, tmp_path):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(FmuBuildError, match="/nonexistent/cc"):
        build_fmu("tank", 2, out=tmp_path, force=True)
    assert list(tmp_path.iterdir()) == []

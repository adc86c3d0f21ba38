"""A run's manifest (esn_fmu.logs.manifest): read and checked, its status told."""

from __future__ import annotations

import json

import pytest

from esn_fmu.errors import DataError
from esn_fmu.logs.manifest import is_run_directory, manifest_problem, read_manifest, run_status


def test_a_finished_runs_manifest_says_it_is_complete(finished, tmp_path):
    manifest = read_manifest(finished)
    assert manifest_problem(manifest) is None and manifest["seeds"] == [0, 1, 2, 3]
    assert run_status(finished) == "complete" and is_run_directory(finished)
    assert run_status(tmp_path) is None and not is_run_directory(tmp_path)


@pytest.mark.parametrize(
    "change, problem",
    [
        (lambda m: m.update(seeds=[0, 0, 1, 2]), "'seeds' is not a list of distinct integers"),
        (lambda m: m.update(parts=[]), "'parts' is [], not a dict"),
    ],
)
def test_a_hand_edited_manifest_is_named_for_what_is_wrong(finished, change, problem):
    manifest = read_manifest(finished)
    change(manifest)
    assert manifest_problem(manifest) == problem


def test_a_manifest_that_is_not_json_is_a_data_error(finished, tmp_path):
    (tmp_path / "run.json").write_text("{ not json")
    with pytest.raises(DataError):
        read_manifest(tmp_path)
    assert json.loads((finished / "run.json").read_text())["status"] == "complete"

"""Reading a run back (esn_fmu.logs.reading): every part checked against the manifest, a damaged
part named, the tables read into pandas."""

from __future__ import annotations

import pytest

from esn_fmu.errors import DataError
from esn_fmu.logs.manifest import read_manifest
from esn_fmu.logs.reading import check_part, read_log, read_seeds


def test_the_log_is_a_row_per_seed_and_step_and_the_seed_table_a_row_per_seed(finished):
    log = read_log(finished)
    assert len(log) == 4 * 20 and sorted(log["seed"].unique()) == [0, 1, 2, 3]
    assert read_seeds(finished)["seed"].tolist() == [0, 1, 2, 3]
    assert len(read_log(finished, seeds=[2], steps=(5, 10))) == 5


def test_each_recorded_part_checks_against_the_manifest(finished):
    manifest = read_manifest(finished)
    for chunk, record in manifest["parts"].items():
        assert check_part(finished, "log", chunk, record, content=True, manifest=manifest) is None


def test_a_truncated_part_is_named_and_not_read(tmp_path, finished):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(finished, copy)
    part = copy / "log" / "part-00001.parquet"
    part.write_bytes(part.read_bytes()[:-100])
    with pytest.raises(DataError, match="log/part-00001.parquet"):
        read_log(copy)

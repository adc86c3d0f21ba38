"""Where a run lives, a local directory (esn_fmu.storage.location): a name told from a URI, the
run's files written whole, its lock one writer's."""

from __future__ import annotations

import pytest

from esn_fmu.errors import OutputError
from esn_fmu.storage import locate
from esn_fmu.storage.location import NAME_MAX, LocalLocation, RunLock, is_uri, lock_name


def test_a_uri_names_an_object_store_and_a_path_or_file_uri_a_directory(tmp_path):
    assert is_uri("s3://bucket/r") and is_uri("memory://r")
    assert not is_uri(tmp_path / "r") and not is_uri(f"file://{tmp_path}/r")
    assert isinstance(locate(f"file://{tmp_path}/r"), LocalLocation)


def test_a_lock_sits_beside_the_run_and_a_long_name_is_hashed():
    assert lock_name("r1") == ".r1.lock"
    long = lock_name("x" * 300)
    assert len(long) <= NAME_MAX and long.startswith(".") and long.endswith(".lock")


def test_a_local_runs_files_are_written_whole_and_listed(tmp_path):
    location = locate(tmp_path / "r")
    location.create()
    location.write_bytes("run.json", b"{}")
    staged = location.stage("log/part-00000.parquet")
    staged.write_bytes(b"PAR1")
    location.publish(staged, "log/part-00000.parquet")
    assert sorted(location.names()) == ["log/part-00000.parquet", "run.json"]
    assert location.read_bytes("log/part-00000.parquet") == b"PAR1"
    assert location.holds(locate(tmp_path / "r" / "inner")) and not location.is_empty()


def test_a_run_has_one_writer_and_says_who_holds_it(tmp_path):
    with RunLock(tmp_path / "r"):
        holder = RunLock(tmp_path / "r").holder()
        assert holder is not None and str(__import__("os").getpid()) in holder
        with pytest.raises(OutputError, match="being written by another esn-fmu process"):
            RunLock(tmp_path / "r").acquire()
    assert RunLock(tmp_path / "r").holder() is None

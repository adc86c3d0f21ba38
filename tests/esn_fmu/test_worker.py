"""A worker process's messages (esn_fmu.worker): a result written whole or not at all, and none
read from a worker that died before writing one."""

from __future__ import annotations

from esn_fmu.worker import read_result, write_result


def test_a_result_is_read_back_as_written(tmp_path):
    path = tmp_path / "result"
    write_result(path, ("ok", {"rows": 3}))
    assert read_result(path) == ("ok", {"rows": 3})
    assert not (tmp_path / "result.tmp").exists()  # written aside, then renamed


def test_a_worker_that_left_nothing_or_half_a_file_left_no_result(tmp_path):
    assert read_result(tmp_path / "missing") is None
    (tmp_path / "half").write_bytes(b"\x80\x05\x95")
    assert read_result(tmp_path / "half") is None

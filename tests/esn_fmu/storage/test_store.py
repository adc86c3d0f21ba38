"""Runs in an object store (esn_fmu.storage.store), on fsspec's in-memory filesystem: each object
put whole, the run's lock an object created only if absent."""

from __future__ import annotations

import uuid

import pytest

from esn_fmu.errors import OutputError
from esn_fmu.storage import locate
from esn_fmu.storage.store import LOCK_LEASE, StoreLocation, store_timeout


@pytest.fixture
def store():
    return locate(f"memory://esn-fmu-tests/{uuid.uuid4().hex}/r")


def test_a_memory_uri_is_a_store_whose_objects_are_put_whole(store):
    assert isinstance(store, StoreLocation) and not store.is_local
    store.create()
    store.write_bytes("run.json", b'{"status": "running"}')
    staged = store.stage("log/part-00000.parquet")
    staged.write_bytes(b"PAR1")
    store.publish(staged, "log/part-00000.parquet")
    assert store.is_file("run.json") and store.read_bytes("log/part-00000.parquet") == b"PAR1"
    assert sorted(store.names()) == ["log/part-00000.parquet", "run.json"]
    store.remove(["run.json"])
    assert not store.is_file("run.json")


def test_a_store_runs_lock_is_one_writers(store):
    with store.lock():
        with pytest.raises(OutputError):
            with store.lock():
                pass
    with store.lock():  # released, it can be taken again
        pass


def test_the_lease_and_the_timeout_are_positive_seconds():
    assert LOCK_LEASE > 0 and store_timeout() > 0

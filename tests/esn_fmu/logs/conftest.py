"""A small finished run every test of the run-directory modules reads."""

from __future__ import annotations

import pytest

from esn_fmu import RunConfig, run


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("logs") / "r"
    run(RunConfig(method="fb", steps=20), range(4), out, chunk_size=2)
    return out

"""An FMU's serialized states as float64 rows (esn_fmu.fmu.saved): each byte string back exactly,
a damaged row refused."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu.errors import ConfigError
from esn_fmu.fmu.saved import pack_states, unpack_state


def test_states_of_any_length_come_back_byte_for_byte():
    rng = np.random.default_rng(7)
    blobs = [rng.bytes(n) for n in (0, 1, 3, 4, 5, 408)]
    rows = pack_states(blobs)
    assert rows.dtype == np.float64 and rows.shape == (6, 1 + 102)
    assert [unpack_state(row, "x.fmu", i) for i, row in enumerate(rows)] == blobs
    assert rows[:, 0].tolist() == [0, 1, 3, 4, 5, 408]  # the length first
    assert (rows[:, 1:] < 2**32).all() and (rows[:, 1:] == np.floor(rows[:, 1:])).all()


def test_four_bytes_are_one_little_endian_value():
    rows = pack_states([b"\x01\x00\x00\x00\xff\xff\xff\xff"])
    assert rows.tolist() == [[8.0, 1.0, 4294967295.0]]


@pytest.mark.parametrize(
    "damage", [lambda r: r.__setitem__(0, 1e6), lambda r: r.__setitem__(0, 2.5)]
)
def test_a_row_that_does_not_hold_the_state_it_says_is_refused(damage):
    row = pack_states([b"abcdefgh"])[0]
    damage(row)
    with pytest.raises(ConfigError, match="FMU x.fmu \\(seed 3\\) does not hold the FMU state"):
        unpack_state(row, "x.fmu", 3)

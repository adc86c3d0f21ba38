"""References ``y^d``: one signal, or one row per output of a plant with several."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from esn_fmu import ArrayReference, MimoPlantConfig, RunConfig, Step
from esn_fmu.errors import ConfigError
from esn_fmu.references import TRACKING, TRACKING_LAG, reference_from_dict, tracking


def test_the_tracking_signal_of_each_output_is_the_one_before_it_delayed_by_the_lag():
    n = 2000
    rows = tracking(3).values(n)
    assert rows.shape == (3, n)
    np.testing.assert_array_equal(rows[0], TRACKING.values(n))
    for j in (1, 2):
        lag = j * TRACKING_LAG
        np.testing.assert_allclose(rows[j, lag:], TRACKING.values(n - lag), rtol=0, atol=1e-12)
    assert tracking(1) is TRACKING
    with pytest.raises(ConfigError, match="p must be an integer >= 1"):
        tracking(0)


def test_a_run_of_a_plant_with_several_outputs_tracks_on_each_by_default():
    config = RunConfig(plant=MimoPlantConfig("quadruple_tank"))
    assert config.reference == tracking(2)
    assert RunConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert RunConfig().reference is TRACKING  # one output: the paper's signal, unchanged
    # a step is the user's choice of levels: not widened to the outputs
    assert RunConfig(plant=MimoPlantConfig("two_zone"), reference=Step(level=300.0)).reference == (
        Step(level=300.0)
    )


def test_an_array_reference_of_rows_holds_each_rows_last_sample_and_reads_back():
    ref = ArrayReference.from_array([[1.0, 2.0, 3.0], [10.0, 20.0, 30.0]])
    assert (ref.p, ref.steps) == (2, 3)
    np.testing.assert_array_equal(ref.values(5), [[1, 2, 3, 3, 3], [10, 20, 30, 30, 30]])
    np.testing.assert_array_equal(ref.values(2), [[1, 2], [10, 20]])
    assert ref.first(2).samples == ((1.0, 2.0), (10.0, 20.0))
    assert reference_from_dict(json.loads(json.dumps(ref.to_dict()))) == ref
    one = ArrayReference.from_array([[1.0, 2.0]])  # one row is one output
    assert one.p == 1 and one.values(3).shape == (3,)


@pytest.mark.parametrize(
    "samples, message",
    [
        (((1.0, 2.0), (1.0,)), r"rows have \[1, 2\] samples"),
        (((1.0, 2.0), (1.0, float("nan"))), "output 1's sample 1 is nan"),
        (((), ()), "no samples"),
    ],
)
def test_a_bad_row_of_samples_is_refused_naming_it(samples, message):
    with pytest.raises(ConfigError, match=message):
        ArrayReference(samples=samples)


def test_a_reference_file_gives_a_column_per_output_named_by_the_outputs(tmp_path):
    path = tmp_path / "levels.csv"
    pd.DataFrame({"t": [0, 1, 2], "h2": [11.0, 11.5, 12.0], "h1": [14.0, 14.5, 15.0]}).to_csv(
        path, index=False
    )
    table = {"kind": "file", "path": str(path)}
    by_name = reference_from_dict(table, outputs=("h1", "h2"))
    np.testing.assert_array_equal(by_name.values(3), [[14.0, 14.5, 15.0], [11.0, 11.5, 12.0]])
    swapped = reference_from_dict({**table, "column": ["h2", "h1"]}, outputs=("h1", "h2"))
    np.testing.assert_array_equal(swapped.values(3), by_name.values(3)[::-1])
    with pytest.raises(ConfigError, match=r"no column 'T'; it has \['t', 'h2', 'h1'\]"):
        reference_from_dict(table, outputs=("h1", "T"))
    with pytest.raises(ConfigError, match="name one with a column"):
        reference_from_dict(table)  # one output: which column is not guessed


@pytest.mark.parametrize("column", [None, ("h1", "h2"), ("h1.1", "h2")])
def test_a_file_that_names_a_column_twice_is_refused_as_ambiguous(tmp_path, column):
    path = tmp_path / "levels.csv"
    path.write_text("h1,h1,h2\n14.0,15.0,11.0\n14.5,15.5,11.5\n")
    table = {"kind": "file", "path": str(path)}
    if column is not None:
        table["column"] = list(column)
    with pytest.raises(ConfigError, match="names the column 'h1' more than once"):
        reference_from_dict(table, outputs=("h1", "h2"))


def test_a_reference_sample_out_of_range_names_its_output():
    from esn_fmu.references import checked_values

    with pytest.raises(ConfigError, match=r"output 0's reference sample 0 is 1e\+300"):
        checked_values(Step(level=(1e300, 11.0)), 5)  # was a TypeError

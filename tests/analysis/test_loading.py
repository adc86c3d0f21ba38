"""Seed statistics streamed from a run's log: one output and its input at a time for a plant
with several."""

from __future__ import annotations

import numpy as np
import pytest

from esn_fmu import RunConfig, read_log, run


@pytest.mark.slow
def test_the_seed_statistics_of_a_mimo_run_read_one_output_and_its_input(tmp_path):
    """seed_stats of output T2 with the pairing's input (crosswise: heater P1) is the seed mean of
    those columns; output_stats gives every output's; what cannot be read is named."""
    from analysis.loading import output_stats, seed_stats
    from esn_fmu import MimoPlantConfig, Step
    from esn_fmu.config import ControllerConfig
    from esn_fmu.errors import DataError

    config = RunConfig(
        method="fb",
        plant=MimoPlantConfig("two_zone"),
        reference=Step(level=(300, 296)),
        steps=20,
        controller=ControllerConfig(pairing=(1, 0)),
    )
    run(config, [0, 1], tmp_path / "zones")
    stats = seed_stats(tmp_path / "zones", ["y", "e", "u_bar"], output="T2")
    assert (stats.output, stats.input) == ("T2", "P1")
    log = read_log(tmp_path / "zones")
    mean = log.groupby("k")[["y[T2]", "y_ref[T2]", "u_bar[P1]"]].mean()
    np.testing.assert_allclose(stats.mean["y"], mean["y[T2]"], rtol=1e-12)
    np.testing.assert_allclose(stats.mean["e"], mean["y_ref[T2]"] - mean["y[T2]"], rtol=1e-9)
    np.testing.assert_allclose(stats.mean["u_bar"], mean["u_bar[P1]"], rtol=1e-12)
    both = output_stats(tmp_path / "zones", ["y"])
    assert list(both) == ["T1", "T2"] and both["T1"].input == "P2"
    with pytest.raises(DataError, match=r"the run has 2 outputs \(T1, T2\); give output="):
        seed_stats(tmp_path / "zones")
    with pytest.raises(DataError, match="input='P3': the run's inputs are P1, P2"):
        seed_stats(tmp_path / "zones", output="T1", input="P3")

    matrix = RunConfig(
        method="fb",
        plant=MimoPlantConfig("two_zone"),
        reference=Step(level=(300, 296)),
        steps=20,
        controller=ControllerConfig(gain_p=((1, 0.5), (0.5, 1))),
    )
    run(matrix, [0], tmp_path / "matrix")
    with pytest.raises(DataError, match="a gain matrix .*give input= one of P1, P2"):
        seed_stats(tmp_path / "matrix", output="T1")
    assert seed_stats(tmp_path / "matrix", output="T1", input="P2").input == "P2"

"""The signal layout: one declaration of every logged signal's width, from which the kernel's rows,
the log's schema, the maps into plant units and the readers derive.

The controller closes loops of as many inputs as outputs; these tests build a plant of 2 inputs
and 3 outputs that no part of the layout may assume away, and check that the schema, the scaling
and the loaders agree on it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from analysis.loading import iter_row_groups
from esn_fmu import RunConfig, run
from esn_fmu.errors import ConfigError
from esn_fmu.logs import LOG_COLUMNS, RunDirectory, block_table, read_log, read_manifest, read_prior
from esn_fmu.scaling import rows_to_plant
from esn_fmu.signals import LOGGED, SISO, SignalLayout

TWO_BY_THREE = SignalLayout(inputs=("v1", "v2"), outputs=("h1", "h2", "h3"))


def test_a_siso_layout_keeps_todays_log_columns_exactly():
    assert SISO.log_columns == (
        "seed",
        "k",
        "t",
        "y_ref",
        "y",
        "y_meas",
        "u",
        "u_bar",
        "u_f",
        "u_b",
    )
    assert LOG_COLUMNS == SISO.log_columns
    assert SISO.n_rows == 6 and SISO.rows("u_bar") == slice(3, 4)
    # an FMU's variable names do not change a SISO run's columns
    named = SignalLayout(("Q_heater",), ("T_room",))
    assert named.log_columns == SISO.log_columns and named.is_siso


def test_each_element_has_a_row_of_its_own_in_the_order_of_the_logged_signals():
    rows = {s.name: TWO_BY_THREE.rows(s.name) for s in LOGGED}
    assert rows == {
        "y": slice(0, 3),
        "y_meas": slice(3, 6),
        "u": slice(6, 8),
        "u_bar": slice(8, 10),
        "u_f": slice(10, 12),
        "u_b": slice(12, 14),
    }
    assert TWO_BY_THREE.n_rows == 2 * 3 + 4 * 2
    assert TWO_BY_THREE.row_columns[:4] == ("y[h1]", "y[h2]", "y[h3]", "y_meas[h1]")
    assert TWO_BY_THREE.row_columns[-2:] == ("u_b[v1]", "u_b[v2]")
    assert TWO_BY_THREE.reference_columns == ("y_ref[h1]", "y_ref[h2]", "y_ref[h3]")


def test_a_signal_name_stands_for_all_its_elements_and_an_elements_column_for_itself():
    assert TWO_BY_THREE.expand(["seed", "u_bar", "y[h2]"]) == [
        *"seed u_bar[v1] u_bar[v2] y[h2]".split(),
    ]
    assert SISO.expand(["y", "u_bar"]) == ["y", "u_bar"]


@pytest.mark.parametrize(
    "inputs, outputs, message",
    [
        ((), ("y",), "at least one input"),
        (("a", "a"), ("y",), "each input is named once"),
        (("u",), ("y", ""), "non-empty"),
        (("u",), (3,), "non-empty string"),
    ],
)
def test_a_layout_refuses_what_names_no_signal(inputs, outputs, message):
    with pytest.raises(ConfigError, match=message):
        SignalLayout(inputs, outputs)


def _coded_block(layout: SignalLayout, n_seeds: int, steps: int) -> np.ndarray:
    """Every entry tells its own row, seed and step: ``1000 row + 100 seed + k``."""
    row = np.arange(layout.n_rows)[None, :, None]
    seed = np.arange(n_seeds)[:, None, None]
    k = np.arange(steps)[None, None, :]
    return (1000.0 * row + 100.0 * seed + k).astype(float)


def test_the_log_table_puts_each_row_in_its_elements_column():
    signals = _coded_block(TWO_BY_THREE, 2, 4)
    y_ref = np.array([[1.0] * 4, [2.0] * 4, [3.0] * 4])
    table = block_table(np.array([7, 9]), 10, y_ref, signals, TWO_BY_THREE, step_size=0.5)
    assert table.schema == TWO_BY_THREE.log_schema()
    frame = table.to_pandas()
    assert list(frame["seed"]) == [7] * 4 + [9] * 4
    assert list(frame["t"][:2]) == [5.0, 5.5]
    assert list(frame["y_ref[h3]"]) == [3.0] * 8
    for j, column in enumerate(TWO_BY_THREE.row_columns):
        np.testing.assert_array_equal(frame[column], signals[:, j, :].ravel())
    with pytest.raises(ValueError):  # a block of another layout's rows
        block_table(np.array([7, 9]), 0, np.zeros(4), _coded_block(SISO, 2, 4), TWO_BY_THREE)


def test_each_row_turns_into_plant_units_by_its_own_elements_map():
    input_maps = [(2.0, 10.0), (3.0, 20.0)]
    output_maps = [(4.0, 1.0), (5.0, 2.0), (8.0, 3.0)]
    signals = _coded_block(TWO_BY_THREE, 1, 1)
    normalised = signals.copy()
    rows_to_plant(signals, *TWO_BY_THREE.row_maps(input_maps, output_maps))
    value = dict(zip(TWO_BY_THREE.row_columns, signals[0, :, 0]))
    n = dict(zip(TWO_BY_THREE.row_columns, normalised[0, :, 0]))
    assert value["y[h2]"] == (n["y[h2]"] - 2.0) / 5.0  # an output: (y_n - o) / s
    assert value["y_meas[h3]"] == (n["y_meas[h3]"] - 3.0) / 8.0
    assert value["u_bar[v2]"] == 3.0 * n["u_bar[v2]"] + 20.0  # an input: s u_n + o
    assert value["u_f[v1]"] == 2.0 * n["u_f[v1]"] + 10.0
    assert value["u_b[v2]"] == 3.0 * n["u_b[v2]"]  # the P-D increment: s u_n
    with pytest.raises(ConfigError, match="2 inputs and 3 outputs"):
        TWO_BY_THREE.row_maps(input_maps[:1], output_maps)


def test_a_saved_layout_is_what_the_readers_read_by(tmp_path):
    """A run directory whose run.json records the 2 x 3 layout: read_log, read_prior and the
    analysis loader give every element's column of a signal asked for by name."""
    path = tmp_path / "mimo"
    manifest = {
        "version": "0",
        "config": RunConfig(steps=10).to_dict(),
        "seeds": [7, 9],
        "chunk_size": 2,
        "n_chunks": 1,
        "signals": TWO_BY_THREE.record(),
    }
    run_dir = RunDirectory.create(path, manifest)
    signals = _coded_block(TWO_BY_THREE, 2, 4)
    y_ref = np.arange(12.0).reshape(3, 4)
    table = block_table(np.array([7, 9]), 0, y_ref, signals, TWO_BY_THREE)
    files = {
        "log": run_dir.write_whole("log", 0, table),
        "prior": run_dir.write_whole("prior", 0, table),
    }
    run_dir.mark_part(0, {"status": "complete", "seeds": [7, 9], "files": files})
    run_dir.finish("complete")
    assert SignalLayout.of_record(read_manifest(path)["signals"]) == TWO_BY_THREE

    log = read_log(path, columns=["y", "u_b[v2]"])
    assert list(log.columns) == [*"seed k y[h1] y[h2] y[h3] u_b[v2]".split()]
    np.testing.assert_array_equal(log["y[h2]"], signals[:, 1, :].ravel())
    assert list(read_prior(path, columns=["y_ref"]).columns) == [
        *"seed k y_ref[h1] y_ref[h2] y_ref[h3]".split(),
    ]
    (group,) = iter_row_groups(path, ["seed", "k", "u_bar"])
    assert list(group) == [*"seed k u_bar[v1] u_bar[v2]".split()]
    np.testing.assert_array_equal(group["u_bar[v2]"], signals[:, 9, :].ravel())
    # the part on disk has the layout's schema and nothing else
    part = pq.read_schema(path / "log" / "part-00000.parquet")
    assert part.names == list(TWO_BY_THREE.log_columns)


def test_a_run_records_its_layout_and_a_run_without_one_reads_as_siso(tmp_path):
    out = tmp_path / "fb"
    run(RunConfig(method="fb", steps=20), range(2), out)
    manifest = read_manifest(out)
    assert manifest["signals"] == {"inputs": ["u"], "outputs": ["y"]}
    assert SignalLayout.of_record(None) == SISO
    assert list(read_log(out, columns=["y"]).columns) == ["seed", "k", "y"]


def test_a_plant_of_more_inputs_than_outputs_is_refused_before_a_step_is_taken():
    from esn_fmu import simulate
    from esn_fmu.plants import BuiltinPlant

    class TwoInputs(BuiltinPlant):
        def signals(self):
            return SignalLayout(("a", "b"), ("y",))

    with pytest.raises(
        ConfigError, match=r"2 input\(s\) \(a, b\) and 1 output\(s\) \(y\): a pairing needs as many"
    ):
        simulate(RunConfig(method="fb", steps=10), [0], plant=TwoInputs(RunConfig().plant))


def test_a_mimo_run_logs_each_element_saves_its_controllers_and_continues_exactly(tmp_path):
    """The quadruple tank through esn_fmu.run: one log column per level and pump, the saved
    controllers with their 2 x 2 shapes, and a run of 200 steps equal to one of 100 continued
    for 100, bit for bit."""
    from esn_fmu import MimoPlant, Step
    from esn_fmu.export import export_controller
    from esn_fmu.logs import read_controller

    levels = (14.0, 11.0)
    config = RunConfig(method="esn+fb", reference=Step(level=levels), steps=200)
    factory = lambda: MimoPlant("quadruple_tank", reference=levels)  # noqa: E731
    whole = run(config, range(2), tmp_path / "whole", plant_factory=factory)
    assert whole.n_diverged == 0
    # the summary's final error is every output's (the last 10 % of the steps, in cm)
    last = read_log(tmp_path / "whole", steps=(180, 200), columns=["y_ref", "y"])
    errors = [np.abs(last[f"y_ref[{h}]"] - last[f"y[{h}]"]) for h in ("h1", "h2")]
    assert whole.final_mean_abs_error == pytest.approx(np.concatenate(errors).mean(), rel=1e-12)
    log = read_log(tmp_path / "whole", columns=["y", "u_bar"])
    assert list(log.columns) == [*"seed k y[h1] y[h2] u_bar[v1] u_bar[v2]".split()]
    assert read_manifest(tmp_path / "whole")["signals"] == {
        "inputs": ["v1", "v2"],
        "outputs": ["h1", "h2"],
    }
    saved = read_controller(tmp_path / "whole", 1)
    assert saved["w_out"].shape == (2, 50) and saved["W_inT"].shape == (10, 50)
    assert saved["y_window"].shape == (2, 5) and saved["u_min"].shape == (2,)

    half = RunConfig(method="esn+fb", reference=Step(level=levels), steps=100)
    run(half, range(2), tmp_path / "first", plant_factory=factory)
    run(
        half,
        range(2),
        tmp_path / "second",
        plant_factory=factory,
        init_from=tmp_path / "first",
    )
    first = read_log(tmp_path / "first")
    second = read_log(tmp_path / "second")
    joined = pd.concat([first, second]).sort_values(["seed", "k"]).reset_index(drop=True)
    whole_log = read_log(tmp_path / "whole")
    pd.testing.assert_frame_equal(joined, whole_log)

    with pytest.raises(ConfigError, match="ran a plant object .* cannot be exported"):
        export_controller(tmp_path / "c.fmu", run=tmp_path / "whole", seed=0)

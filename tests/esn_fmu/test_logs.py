"""Parquet logs: what a run writes is what a user reads back with pandas."""

from __future__ import annotations

import json
import os

import pandas as pd
import pyarrow as pa
import pyarrow.compute  # noqa: F401  (pa.compute)
import pyarrow.parquet as pq
import pytest

import esn_fmu.chunk
from esn_fmu import RunConfig, simulate
from esn_fmu.logs import LOG_COLUMNS, read_log, read_manifest, read_prior, read_seeds
from esn_fmu.runner import run


@pytest.fixture(scope="module")
def tesn_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "tesn"
    cfg = RunConfig(method="tesn", steps=300)
    summary = run(cfg, range(10), out, chunk_size=4, block_steps=64)
    return cfg, out, summary


def test_the_log_round_trips_to_the_in_memory_trajectory(tesn_run):
    cfg, out, _ = tesn_run
    frame = read_log(out)
    expected = simulate(cfg, range(10)).to_pandas()
    assert list(frame.columns) == list(LOG_COLUMNS)
    pd.testing.assert_frame_equal(frame.drop(columns="t"), expected, check_dtype=False)
    assert (frame["t"] == frame["k"]).all()


def test_the_reader_filters_by_seed_and_step_window(tesn_run):
    _, out, _ = tesn_run
    frame = read_log(out, seeds=[2, 9], steps=(100, 150), columns=["u_bar"])
    assert list(frame.columns) == ["seed", "k", "u_bar"]
    assert sorted(frame["seed"].unique()) == [2, 9]
    assert frame["k"].min() == 100 and frame["k"].max() == 149 and len(frame) == 100


def test_every_part_carries_the_config_and_the_package_version(tesn_run):
    cfg, out, _ = tesn_run
    for file in sorted((out / "log").glob("part-*.parquet")):
        meta = pq.read_schema(file).metadata
        assert json.loads(meta[b"esn_fmu.config"]) == cfg.to_dict()
        assert meta[b"esn_fmu.version"].decode() == esn_fmu.__version__
    assert RunConfig.from_dict(read_manifest(out)["config"]) == cfg


def test_one_part_per_chunk_and_one_row_group_per_block(tesn_run):
    _, out, _ = tesn_run
    parts = sorted((out / "log").glob("part-*.parquet"))
    assert len(parts) == 3  # 10 seeds in chunks of 4
    assert pq.ParquetFile(parts[0]).num_row_groups == 5  # 300 steps in blocks of 64
    assert not list(out.rglob(".*.tmp"))


def test_the_seed_table_lists_every_seed_with_its_hyperparameters(tesn_run):
    _, out, _ = tesn_run
    seeds = read_seeds(out)
    assert seeds["seed"].tolist() == list(range(10))
    assert (seeds["alpha"] == 1.0).all()
    assert seeds["diverged_at"].isna().all() and str(seeds["diverged_at"].dtype) == "Int64"


def test_tesn_prior_phase_data_is_logged(tesn_run):
    cfg, out, _ = tesn_run
    prior = read_prior(out)
    assert len(prior) == 10 * cfg.controller.prior.steps
    # f_sat(N(1, 0.3)): applied inputs are the clipped draws
    assert (prior["u_bar"] == prior["u"].clip(lower=0)).all()
    assert prior["u"].mean() == pytest.approx(1.0, abs=0.05)


def test_the_manifest_says_the_run_is_complete_with_its_summary(tesn_run):
    _, out, summary = tesn_run
    manifest = read_manifest(out)
    assert manifest["status"] == "complete"
    assert manifest["n_diverged"] == summary.n_diverged == 0
    assert set(manifest["parts"]) == {"00000", "00001", "00002"}


def test_a_run_with_a_different_chunking_writes_the_same_rows(tesn_run, tmp_path):
    cfg, out, _ = tesn_run
    other = tmp_path / "other"
    run(cfg, range(10), other, chunk_size=10, block_steps=1000)
    pd.testing.assert_frame_equal(read_log(out), read_log(other))
    pd.testing.assert_frame_equal(read_seeds(out), read_seeds(other))


def test_memory_use_does_not_depend_on_the_number_of_seeds_written(tmp_path):
    """Blocks are handed to the writer one at a time: the largest array is one block of one
    chunk."""
    sizes = []
    original = esn_fmu.chunk.block_table

    def spy(seeds, k0, y_ref, signals, names, *args):
        sizes.append(signals.nbytes)
        return original(seeds, k0, y_ref, signals, names, *args)

    esn_fmu.chunk.block_table = spy
    try:
        run(
            RunConfig(method="fb", steps=200),
            range(40),
            tmp_path / "a",
            chunk_size=8,
            block_steps=50,
        )
    finally:
        esn_fmu.chunk.block_table = original
    assert max(sizes) == 8 * 6 * 50 * 8


# -- a manifest or a part changed by hand is an error naming it, never rows silently lost or
# repeated ----------


@pytest.fixture(scope="module")
def two_chunk_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "fb"
    run(RunConfig(method="fb", steps=40), range(4), out, chunk_size=2)
    return out


def _copy(source, tmp_path):
    import shutil

    target = tmp_path / "copy"
    shutil.copytree(source, target)
    return target


MANIFEST_EDITS = {
    "a record repeated under another spelling of its chunk": lambda m: m["parts"].update(
        {"0": m["parts"]["00000"]}
    ),
    "a record repeated as a chunk the run does not have": lambda m: m["parts"].update(
        {"00002": m["parts"]["00000"]}
    ),
    "a record copied over another chunk's": lambda m: m["parts"].update(
        {"00001": m["parts"]["00000"]}
    ),
    "a record deleted from a complete run": lambda m: m["parts"].pop("00001"),
    "a part set to crashed in a complete run": lambda m: m["parts"]["00001"].update(
        status="crashed"
    ),
    "no parts in a complete run": lambda m: m.update(parts={}),
    "a part key that is a path": lambda m: m["parts"].update(
        {"../../etc": m["parts"].pop("00001")}
    ),
    "seeds that are text": lambda m: m["parts"]["00000"].update(seeds="abc"),
    "files that are a list": lambda m: m["parts"]["00000"].update(files=[1, 2]),
    "a file without a row count": lambda m: m["parts"]["00000"]["files"]["log"].pop("rows"),
    "run seeds repeated": lambda m: m.update(seeds=[0, 0, 1, 2]),
    "a chunk size of text": lambda m: m.update(chunk_size="2"),
    "recorded columns that are not columns": lambda m: m.update(record=[1]),
    "an unknown part status": lambda m: m["parts"]["00000"].update(status="done"),
}


@pytest.mark.parametrize("edit", list(MANIFEST_EDITS))
def test_a_hand_edited_manifest_is_a_data_error_for_every_reader(two_chunk_run, tmp_path, edit):
    from esn_fmu.errors import DataError

    out = _copy(two_chunk_run, tmp_path)
    manifest = json.loads((out / "run.json").read_text())
    MANIFEST_EDITS[edit](manifest)
    (out / "run.json").write_text(json.dumps(manifest))
    for reader in (read_log, read_seeds, read_manifest):
        with pytest.raises(DataError, match="run.json is damaged"):
            reader(out)
    with pytest.raises(DataError, match="run.json is damaged"):
        run(RunConfig(method="fb", steps=40), range(4), out, chunk_size=2, resume=True)


def _rewrite_part(out, change):
    """Part 00000 of the log rewritten by ``change(table) -> table``, keeping its metadata and
    row count."""
    path = out / "log" / "part-00000.parquet"
    table = pq.read_table(path)
    changed = change(table).replace_schema_metadata(table.schema.metadata)
    assert changed.num_rows == table.num_rows
    pq.write_table(changed, path)


PART_EDITS = {
    "a column dropped": (lambda t: t.drop_columns(["y"]), "has the columns"),
    "a column renamed": (
        lambda t: t.rename_columns([("Y" if c == "y" else c) for c in t.column_names]),
        "has the columns",
    ),
    "a column added": (lambda t: t.append_column("extra", t.column("y")), "has the columns"),
    "text in y": (
        lambda t: t.set_column(t.column_names.index("y"), "y", t.column("y").cast("string")),
        "has 'y' as string",
    ),
    "negated steps": (
        lambda t: t.set_column(1, "k", pa.compute.negate(t.column("k"))),
        "holds steps -39..0",
    ),
    "nulls in y": (
        lambda t: t.set_column(t.column_names.index("y"), "y", pa.nulls(t.num_rows, pa.float64())),
        "has nulls in 'y'",
    ),
    "rows repeated": (
        lambda t: pa.concat_tables([t.slice(0, t.num_rows // 2)] * 2),
        "repeats rows",
    ),
}


@pytest.mark.parametrize("edit", list(PART_EDITS))
def test_a_part_whose_schema_or_rows_were_changed_is_a_data_error(two_chunk_run, tmp_path, edit):
    from esn_fmu.errors import DataError

    change, message = PART_EDITS[edit]
    out = _copy(two_chunk_run, tmp_path)
    _rewrite_part(out, change)
    with pytest.raises(DataError, match=message):
        read_log(out)
    summary = run(
        RunConfig(method="fb", steps=40), range(4), out, chunk_size=2, resume=True
    )  # re-runs the chunk
    assert summary.n_seeds == 4
    pd.testing.assert_frame_equal(read_log(out), read_log(two_chunk_run))


def test_reading_a_run_that_is_not_complete_says_how_many_seeds_it_has(
    two_chunk_run, tmp_path, esn_logs
):
    out = _copy(two_chunk_run, tmp_path)
    manifest = json.loads((out / "run.json").read_text())
    manifest["status"] = "incomplete"
    manifest["parts"]["00001"]["status"] = "crashed"
    (out / "run.json").write_text(json.dumps(manifest))
    with esn_logs.at_level("WARNING", logger="esn_fmu.logs"):
        assert sorted(read_log(out)["seed"].unique()) == [0, 1]
    assert "is incomplete: 2 of its 4 seeds have parts to read" in esn_logs.text


def test_reading_a_few_seeds_opens_only_the_parts_holding_them(tmp_path, monkeypatch):
    import esn_fmu.logs.reading as logs  # where read_log looks check_part up

    out = tmp_path / "many"
    run(RunConfig(method="fb", steps=20), range(40), out, chunk_size=2)  # 20 parts
    checked = []
    real = logs.check_part
    monkeypatch.setattr(logs, "check_part", lambda *a, **kw: checked.append(a[2]) or real(*a, **kw))
    frame = read_log(out, seeds=[5, 6])
    assert sorted(frame["seed"].unique()) == [5, 6] and len(frame) == 40
    assert checked == ["00002", "00003"]
    assert read_log(out, seeds=iter([7])).shape[0] == 20  # any iterable of seeds


def test_every_name_a_run_writes_inside_its_directory_fits_the_room_the_path_check_leaves(tmp_path):
    from esn_fmu.logs import TABLES, part_name
    from esn_fmu.storage import ROOM_INSIDE, locate

    location = locate(tmp_path)
    longest = max(
        len(os.fsencode(str(location.stage(part_name(t, 99999)).relative_to(tmp_path))))
        for t in TABLES
    )
    assert 1 + longest <= ROOM_INSIDE


def test_a_full_temporary_directory_staging_a_store_part_says_so_and_names_tmpdir(
    tmp_path, monkeypatch
):
    import errno

    from esn_fmu.errors import DataError

    def full(self, table, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pq.ParquetWriter, "write_table", full)
    with pytest.raises(DataError, match="staged in this machine's temporary directory .*TMPDIR"):
        run(RunConfig(method="fb", steps=20), [0, 1], "memory://full-tmp/r")


def test_a_resumed_run_reports_its_progress_from_where_it_stopped_and_forgets_the_stop(tmp_path):
    config = RunConfig(method="fb", steps=40)
    out = tmp_path / "r"
    run(config, range(8), out, chunk_size=2)
    manifest = json.loads((out / "run.json").read_text())
    for chunk in ("00002", "00003"):  # two chunks a SIGTERM stopped
        del manifest["parts"][chunk]
    manifest.update(status="incomplete", error="Terminated: ")
    (out / "run.json").write_text(json.dumps(manifest))
    seen: list[int] = []
    run(config, range(8), out, chunk_size=2, resume=True, progress=seen.append)
    assert seen[0] == 2 * 2 * 40  # the two chunks done before, at once
    assert sum(seen) == 8 * 40  # and it ends at 100 %
    finished = read_manifest(out)
    assert finished["status"] == "complete" and "error" not in finished

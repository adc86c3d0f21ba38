"""The run directory's layout (esn_fmu.logs.layout): the tables, each part's name and schema."""

from __future__ import annotations

import pyarrow as pa

from esn_fmu.logs.layout import LOG_COLUMNS, MANIFEST, TABLES, layout_of, part_name, table_schema
from esn_fmu.logs.manifest import read_manifest


def test_a_run_directory_is_its_manifest_and_a_folder_per_table():
    assert MANIFEST == "run.json"
    assert TABLES == ("log", "seeds", "prior", "identify", "controller")
    assert part_name("log", 3) == "log/part-00003.parquet" == part_name("log", "00003")


def test_the_logs_columns_are_the_signals_of_the_runs_layout(finished):
    manifest = read_manifest(finished)
    assert layout_of(manifest).is_siso
    schema = table_schema("log", manifest)
    assert tuple(schema.names[: len(LOG_COLUMNS)]) == LOG_COLUMNS
    assert schema.field("seed").type == pa.int64() and schema.field("y").type == pa.float64()

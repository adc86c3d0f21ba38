"""Parquet logs of a run: a dataset directory written part by part, read back with pandas.

Layout of a run directory::

    run.json              manifest: config, package version, seeds, parts, status
    log/part-00000.parquet    one row per (seed, k): seed, k, t, y_ref, y, y_meas, u, u_bar, u_f,
    u_b seeds/part-00000.parquet  one row per seed: drawn hyperparameters, diverged_at (null if
    finite) prior/part-00000.parquet  TESN only: the prior-phase rows (same columns as log/)
    identify/part-00000.parquet  --scaling identify only: the open-loop excitation (k, t, u, y)

Each part covers one chunk of seeds and is written as it runs, one row group
per block of steps, under a temporary name that is renamed into place when the
chunk is done, so a reader never sees half a part.  The manifest is replaced
atomically too.  Every part's schema metadata carries the run config as JSON
(``esn_fmu.config``) and the package version (``esn_fmu.version``); a scaled FMU plant's
parts also carry the scaling (``esn_fmu.scaling``, :mod:`esn_fmu.scaling`).
"""

from __future__ import annotations

from .layout import (
    CONTROLLER_VERSION,
    IDENTIFY_SCHEMA,
    LOG_COLUMNS,
    LOG_SCHEMA,
    MANIFEST,
    RUN_ID_KEY,
    SEED_SCHEMA,
    TABLES,
    _log_writer_options,
    arrow_type,
    block_table,
    controller_schema,
    controller_table,
    foreign_names,
    identification_table,
    layout_of,
    log_schema,
    own_names,
    part_name,
    part_path,
    seed_table_arrow,
    table_schema,
)
from .manifest import PART_STATUSES, is_run_directory, manifest_problem, read_manifest, run_status
from .reading import (
    check_part,
    part_files,
    part_filesystem,
    read_controller,
    read_controllers,
    read_identification,
    read_log,
    read_prior,
    read_seeds,
)
from ..storage import RunLock
from .writing import RunDirectory, prepare_output, remove_temporaries, resolve_output

__all__ = [
    "CONTROLLER_VERSION",
    "IDENTIFY_SCHEMA",
    "LOG_COLUMNS",
    "LOG_SCHEMA",
    "MANIFEST",
    "RUN_ID_KEY",
    "SEED_SCHEMA",
    "TABLES",
    "_log_writer_options",
    "arrow_type",
    "block_table",
    "controller_schema",
    "controller_table",
    "foreign_names",
    "identification_table",
    "layout_of",
    "log_schema",
    "own_names",
    "part_name",
    "part_path",
    "seed_table_arrow",
    "table_schema",
    "PART_STATUSES",
    "is_run_directory",
    "manifest_problem",
    "read_manifest",
    "run_status",
    "check_part",
    "part_files",
    "part_filesystem",
    "read_controller",
    "read_controllers",
    "read_identification",
    "read_log",
    "read_prior",
    "read_seeds",
    "RunDirectory",
    "RunLock",
    "prepare_output",
    "remove_temporaries",
    "resolve_output",
]

"""The run directory's layout: its tables, their names and schemas, and the Arrow tables a
run writes into them."""

from __future__ import annotations

import json
import logging
import os
import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa

from ..errors import ConfigError
from ..hyper import HYPER_NAMES
from ..signals import SISO, SignalLayout
from ..state import ControllerState
from ..storage import Location

logger = logging.getLogger("esn_fmu.logs")


MANIFEST = "run.json"


TABLES = ("log", "seeds", "prior", "identify", "controller")
"""The tables of a run directory, one folder of parts each."""


CONTROLLER_VERSION = 1
"""The version of the ``controller`` table's layout (its parts' ``esn_fmu.controller_version``
metadata)."""


_OWN_NAME = re.compile(
    rf"(?:{re.escape(MANIFEST)}|\.{re.escape(MANIFEST)}\.[^/]+\.tmp"
    rf"|(?:{'|'.join(TABLES)})/\.?part-\d{{5,}}\.parquet(?:\.tmp)?)"
)
"""Every name esn-fmu writes inside a run directory: the manifest, the parts and their temporary
names."""


RUN_ID_KEY = b"esn_fmu.run_id"
"""The Parquet metadata key of the run a part belongs to (the manifest's ``run_id``)."""


LOG_SCHEMA = SISO.log_schema()
"""A SISO run's log (:meth:`esn_fmu.signals.SignalLayout.log_schema` owns every run's)."""


LOG_COLUMNS = tuple(LOG_SCHEMA.names)


IDENTIFY_SCHEMA = pa.schema(
    [
        pa.field("k", pa.int64()),
        pa.field("t", pa.float64()),
        pa.field("u", pa.float64()),
        pa.field("y", pa.float64()),
    ]
)
"""``--scaling identify``'s excitation: the input applied at ``t`` and the output after it, plant
units."""


SEED_SCHEMA = pa.schema(
    [pa.field("seed", pa.int64())]
    + [pa.field(name, pa.float64()) for name in HYPER_NAMES]
    + [pa.field("diverged_at", pa.int64()), pa.field("events", pa.int64())]
)


_LOG_WRITER_OPTIONS: dict[str, Any] = {
    # lz4 after byte-stream splitting: 3 % more bytes than zstd for a quarter to a third less write
    # time
    # (the writer thread shares the cores with the kernel); reading takes about as long
    # (benchmarks/bench.py measures both)
    "compression": "lz4",
    # readers verify them: a flipped byte is an error, not a wrong value
    "write_page_checksum": True,
    # the index-like columns repeat and compress well as dictionaries; the noisy signals do not
    # (trying
    # dictionaries on them cost 4x the write time) and split into byte streams compress better
    "use_dictionary": ["seed", "k", "t"],
}


_SEED_WRITER_OPTIONS: dict[str, Any] = {"compression": "zstd", "write_page_checksum": True}


def _log_writer_options(schema: pa.Schema, layout: SignalLayout = SISO) -> dict[str, Any]:
    """The log's options: the reference's columns as dictionaries (with ``seed``, ``k``, ``t``),
    the signals' and the recorded float columns split into byte streams."""
    options = dict(_LOG_WRITER_OPTIONS)
    dictionary = [*options["use_dictionary"], *layout.reference_columns]
    options["use_dictionary"] = dictionary
    options["use_byte_stream_split"] = [
        f.name for f in schema if f.name not in dictionary and pa.types.is_floating(f.type)
    ]
    return options


def own_names(location: Location) -> list[str]:
    """The names inside a run directory that esn-fmu wrote (what ``--overwrite`` may delete)."""
    return [name for name in location.names() if _OWN_NAME.fullmatch(name)]


def foreign_names(location: Location) -> list[str]:
    """What a run directory holds that esn-fmu did not write: files, and locally any folder but a
    table's."""
    foreign = [name for name in location.names() if not _OWN_NAME.fullmatch(name)]
    if location.is_local and location.path.is_dir():
        root = location.path
        foreign += sorted(
            p.relative_to(root).as_posix() + "/"
            for p in root.rglob("*")
            if p.is_dir() and not p.is_symlink() and p.relative_to(root).as_posix() not in TABLES
        )
        foreign += sorted(
            p.relative_to(root).as_posix()
            for p in root.rglob("*")
            if p.is_symlink() or not (p.is_dir() or p.is_file())
        )  # links, sockets, fifos
    return sorted(set(foreign))


def arrow_type(dtype: Any) -> pa.DataType:
    """The Parquet column type of a recorded variable's numpy dtype (strings for ``object``)."""
    dtype = np.dtype(dtype)
    return pa.string() if dtype == np.dtype(object) else pa.from_numpy_dtype(dtype)


def log_schema(
    record: Sequence[dict[str, str]] | None = None, layout: SignalLayout = SISO
) -> pa.Schema:
    """The log's schema: the layout's columns and one column per recorded variable
    (``[{"name": ..., "type": arrow type name}, ...]``, as ``run.json`` lists them)."""
    schema = layout.log_schema()
    for column in record or ():
        if column["name"] in schema.names:
            raise ConfigError(
                f"recorded variable {column['name']!r}: the log has a column of that name already "
                f"({', '.join(schema.names)} are the controller's); record another variable, or "
                "map it as --output"
            )
        schema = schema.append(pa.field(column["name"], pa.type_for_alias(column["type"])))
    return schema


def block_table(
    seeds: np.ndarray,
    k0: int,
    y_ref: np.ndarray,
    signals: np.ndarray,
    layout: SignalLayout = SISO,
    step_size: float = 1.0,
    recorded: dict[str, np.ndarray] | None = None,
) -> pa.Table:
    """A log table for ``signals``, the kernel's output ``(n_seeds, layout.n_rows, n_steps)``, rows
    seed-major; ``y_ref`` is ``(p, n_steps)``, a row per output; ``recorded`` adds one column per
    recorded variable (each ``(n_seeds, n_steps)``)."""
    n_seeds, _, n = signals.shape
    k = np.arange(k0, k0 + n, dtype=np.int64)
    y_ref = np.asarray(y_ref)
    if y_ref.shape != (layout.p, n):
        raise ValueError(f"y_ref of shape {y_ref.shape} for a block of {(layout.p, n)}")
    columns: dict[str, np.ndarray] = {
        "seed": np.repeat(seeds.astype(np.int64), n),
        "k": np.tile(k, n_seeds),
        "t": np.tile(k * float(step_size), n_seeds),
    }
    for name, values in zip(layout.reference_columns, y_ref):
        columns[name] = np.tile(values, n_seeds)
    for name, values in layout.by_column(signals).items():
        columns[name] = values.ravel()
    schema = layout.log_schema()
    table = pa.Table.from_pydict({c: columns[c] for c in schema.names}, schema=schema)
    for name, values in (recorded or {}).items():
        table = table.append_column(
            pa.field(name, arrow_type(values.dtype)), pa.array(values.ravel())
        )
    return table


def identification_table(
    identification: dict[str, np.ndarray], start_time: float, step_size: float
) -> pa.Table:
    """``--scaling identify``'s excitation as its table: ``t_k = t_0 + k h``."""
    k = np.asarray(identification["k"], dtype=np.int64)
    return pa.table(
        {
            "k": k,
            "t": start_time + k * step_size,
            "u": identification["u"],
            "y": identification["y"],
        },
        schema=IDENTIFY_SCHEMA,
    )


def seed_table_arrow(frame: pd.DataFrame) -> pa.Table:
    return pa.Table.from_pandas(frame, schema=SEED_SCHEMA, preserve_index=False)


def part_name(table: str, chunk: str | int) -> str:
    """The name of the part of ``table`` (``log``, ``seeds``, ``prior``, ``identify``) for
    ``chunk`` inside a run directory: the layout's one owner."""
    return f"{table}/part-{int(chunk):05d}.parquet"


def part_path(path: str | os.PathLike[str], table: str, chunk: str | int) -> Path:
    """Where the part of ``table`` for ``chunk`` lives in a local run directory."""
    return Path(path) / part_name(table, chunk)


def layout_of(manifest: Mapping[str, Any]) -> SignalLayout:
    """The signal layout a run's ``run.json`` records (SISO for a run that records none)."""
    return SignalLayout.of_record(manifest.get("signals"))


def table_schema(table: str, manifest: Mapping[str, Any]) -> pa.Schema:
    """The schema of a run's ``table``, as its ``run.json`` says: the log's of the run's signal
    layout with the ``record`` columns it lists; the controller's with the reservoir and tap sizes
    of the run's ``config``."""
    if table == "controller":
        ctrl = (manifest.get("config") or {}).get("controller") or {}
        layout = layout_of(manifest)
        return controller_schema(
            int(ctrl.get("reservoir_size", 50)), int(ctrl.get("tap_size", 5)), layout.m, layout.p
        )
    if table == "seeds":
        return SEED_SCHEMA
    if table == "identify":
        return IDENTIFY_SCHEMA
    layout = layout_of(manifest)
    return log_schema(manifest.get("record") if table == "log" else None, layout)


def controller_schema(r: int, delta: int, m: int = 1, p: int = 1) -> pa.Schema:
    """The ``controller`` table of a run whose controllers have reservoir size ``r``, tap size
    ``delta``, ``m`` inputs and ``p`` outputs: one row per seed and saved step, every array of
    :meth:`esn_fmu.state.ControllerState.arrays` as a column (a fixed-size list, row-major, where
    it is not a number), the plant's state and the noise stream's."""
    fields = [pa.field("seed", pa.int64()), pa.field("step", pa.int64())]
    for name, values in ControllerState.zeros(0, r, delta, m, p).arrays().items():
        size = int(np.prod(values.shape[1:]))
        kind = pa.int64() if values.dtype.kind == "i" else pa.float64()
        fields.append(pa.field(name, pa.list_(kind, size) if values.ndim > 1 else kind))
    fields += [
        pa.field("plant_state", pa.list_(pa.float64())),
        pa.field("noise_state", pa.string()),
    ]
    return pa.schema(
        fields, metadata={b"esn_fmu.controller_version": str(CONTROLLER_VERSION).encode()}
    )


def controller_table(
    seeds: np.ndarray, step: int, saved: Mapping[str, Any], schema: pa.Schema
) -> pa.Table:
    """One row per seed of a saved state (:meth:`esn_fmu.simulation.Simulation.saved`) after
    ``step`` steps."""
    n = len(seeds)
    columns: dict[str, pa.Array] = {
        "seed": pa.array(np.asarray(seeds, dtype=np.int64)),
        "step": pa.array(np.full(n, step, dtype=np.int64)),
    }
    for name, values in saved["controller"].items():
        kind = schema.field(name).type
        if values.ndim > 1:  # one fixed-size list per seed
            flat = np.ascontiguousarray(values).reshape(n, -1).ravel()
            columns[name] = pa.FixedSizeListArray.from_arrays(
                pa.array(flat, kind.value_type), kind.list_size
            )
        else:
            columns[name] = pa.array(values, kind)
    plant = saved.get("plant")
    columns["plant_state"] = pa.array(
        [None] * n if plant is None else [list(map(float, row)) for row in plant],
        pa.list_(pa.float64()),
    )
    columns["noise_state"] = pa.array([json.dumps(state) for state in saved["noise"]], pa.string())
    return pa.table(columns, schema=schema)

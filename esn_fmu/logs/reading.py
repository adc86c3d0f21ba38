"""Reading a run back: each part checked against the manifest (its size, its hash, its schema),
the tables read with pyarrow into pandas."""

from __future__ import annotations

import json
import logging
import os
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from ..errors import ConfigError, DataError
from ..state import ControllerState, check_saved
from ..storage import Location, locate
from .layout import CONTROLLER_VERSION, RUN_ID_KEY, layout_of, part_name, table_schema
from .manifest import _is_int, read_manifest

logger = logging.getLogger("esn_fmu.logs")


_NULLABLE = {"diverged_at", "events", "plant_state"}
"""The only columns that hold nulls (a seed that stayed finite; a plant without events; a plant
that cannot hand its state over)."""


def _schema_problem(meta: pq.FileMetaData, expected: pa.Schema, steps: int | None) -> str | None:
    """Whether a part's footer disagrees with its table's schema: other columns or types, nulls
    where esn-fmu writes none, steps outside ``0 .. steps - 1`` (from the row groups'
    statistics)."""
    found = meta.schema.to_arrow_schema()
    if found.names != expected.names:
        return f"has the columns {found.names}, not the run's {expected.names}"
    for field in expected:
        if not found.field(field.name).type.equals(field.type):
            return f"has {field.name!r} as {found.field(field.name).type}, not {field.type}"
    k = expected.names.index("k") if "k" in expected.names else None
    for g in range(meta.num_row_groups):
        group = meta.row_group(g)
        for j, name in enumerate(expected.names):
            stats = group.column(j).statistics
            if stats is not None and stats.null_count and name not in _NULLABLE:
                return f"has nulls in {name!r}"
        stats = group.column(k).statistics if k is not None else None
        if (
            stats is not None
            and stats.has_min_max
            and steps is not None
            and (stats.min < 0 or stats.max >= steps)
        ):
            return f"holds steps {stats.min}..{stats.max}, the run has steps 0..{steps - 1}"
    return None


def check_part(
    path: str | os.PathLike[str] | Location,
    table: str,
    chunk: str,
    record: dict[str, Any],
    *,
    content: bool = False,
    manifest: Mapping[str, Any] | None = None,
) -> str | None:
    """What is wrong with a recorded part, or ``None``: missing, another row count, another run's
    (the ``manifest``'s ``run_id``, from the part's metadata), seeds outside the chunk's,
    columns, types, nulls or steps that are not the run's (from the footer and its statistics),
    (``content``) another hash.  Everything but the hash comes from the part's footer, so every
    read can afford it."""
    manifest = manifest or {}
    run_id = manifest.get("run_id")
    expected = (record.get("files") or {}).get(table)
    if expected is None:
        return None  # written before esn-fmu recorded parts, or a table this chunk does not have
    location = locate(path)
    name = part_name(table, chunk)
    if not location.is_file(name):
        return f"{name} is missing"
    try:
        where, filesystem = location.arrow(name)
        meta = pq.read_metadata(where, filesystem=filesystem)
    except (OSError, pa.ArrowException) as exc:
        return f"{name} cannot be read ({exc})"
    rows = meta.num_rows
    if rows != expected["rows"]:
        return f"{name} has {rows} rows, {expected['rows']} were written (truncated or replaced)"
    if run_id is not None:
        theirs = (meta.metadata or {}).get(RUN_ID_KEY, b"").decode(errors="replace")
        if theirs != run_id:
            return (
                f"{name} belongs to another run ({theirs or 'no run id'}, this run is "
                f"{run_id}): copied or replaced"
            )
    problem = _seeds_outside(meta, record.get("seeds"))
    if problem is not None:
        return f"{name} {problem}: copied or replaced"
    steps = manifest.get("end_step", (manifest.get("config") or {}).get("steps"))
    if table in ("identify", "controller"):
        steps = None
    elif table == "prior":
        steps = (
            ((manifest.get("config") or {}).get("controller") or {}).get("prior", {}).get("steps")
        )
    problem = _schema_problem(
        meta,
        table_schema(table, manifest),
        steps if _is_int(steps) else None,
    )
    if problem is not None:
        return f"{name} {problem}: changed after it was written"
    if content:
        if location.sha256(name) != expected["sha256"]:
            return f"{name} does not have the content that was written (sha256 differs)"
    return None


def _seeds_outside(meta: pq.FileMetaData, seeds: list[int] | None) -> str | None:
    """Whether a part's ``seed`` column (its row groups' statistics) strays outside its chunk's
    seeds."""
    if not seeds or meta.num_rows == 0:
        return None
    column = meta.schema.names.index("seed") if "seed" in meta.schema.names else None
    if column is None:
        return "has no seed column"
    lo, hi = min(seeds), max(seeds)
    for g in range(meta.num_row_groups):
        stats = meta.row_group(g).column(column).statistics
        if stats is not None and stats.has_min_max and (stats.min < lo or stats.max > hi):
            return f"holds seeds {stats.min}..{stats.max}, its chunk has seeds {lo}..{hi}"
    return None


def part_files(
    path: str | os.PathLike[str] | Location,
    table: str,
    *,
    storage_options: Mapping[str, Any] | None = None,
) -> list[str]:
    """The readable parts of ``table`` of a run, in chunk order (checked: a missing or cut part
    is an error); local paths, or the object store's keys (open them with
    :func:`part_filesystem`)."""
    return _part_files(locate(path, storage_options), table)


def part_filesystem(
    path: str | os.PathLike[str] | Location, *, storage_options: Mapping[str, Any] | None = None
) -> Any:
    """The filesystem :func:`part_files`' names are in (``None``: local), as pyarrow takes it."""
    return locate(path, storage_options).arrow("")[1]


def _part_files(
    location: Location,
    table: str,
    seeds: Iterable[int] | None = None,
    manifest: Mapping[str, Any] | None = None,
) -> list[str]:
    """The parts of ``table`` to read, checked (with ``seeds``, only the parts of the chunks
    holding one of them, as the manifest says: a few seeds of a 2,000-part run on a store cost a
    few parts' footers, not 2,000)."""
    manifest = read_manifest(location) if manifest is None else manifest
    readable = [r for r in manifest["parts"].values() if r.get("status") in ("complete", "failed")]
    if manifest.get("status") != "complete" and table in ("log", "seeds"):
        logger.warning(
            "run %s is %s: %d of its %d seeds have parts to read",
            location.display(),
            manifest.get("status"),
            sum(len(r.get("seeds", ())) for r in readable),
            len(manifest["seeds"]),
        )
    wanted = None if seeds is None else set(seeds)
    files = []
    for chunk, record in sorted(manifest["parts"].items()):
        if record.get("status") not in (
            "complete",
            "failed",
        ):  # a crashed chunk wrote nothing readable
            continue
        if wanted is not None and "seeds" in record and wanted.isdisjoint(record["seeds"]):
            continue
        problem = check_part(location, table, chunk, record, manifest=manifest)
        if problem is not None:
            raise DataError(
                f"run {str(location)!r}: {problem}; 'esn-fmu run --resume' with the same settings "
                "re-runs its chunk"
            )
        if (record.get("files") or {}).get(table) is not None or location.is_file(
            part_name(table, chunk)
        ):
            files.append(location.arrow(part_name(table, chunk))[0])
    return files


def _dataset(
    location: Location,
    table: str,
    seeds: Iterable[int] | None = None,
    manifest: Mapping[str, Any] | None = None,
) -> ds.Dataset | None:
    files = _part_files(location, table, seeds, manifest)
    if not files:
        return None
    verify = ds.ParquetFileFormat(
        default_fragment_scan_options=ds.ParquetFragmentScanOptions(page_checksum_verification=True)
    )
    return ds.dataset(files, format=verify, filesystem=location.arrow("")[1])


def _read(
    path: str | os.PathLike[str] | Location,
    table: str,
    *,
    seeds: Iterable[int] | None,
    steps: tuple[int, int] | None,
    columns: Sequence[str] | None,
    storage_options: Mapping[str, Any] | None,
) -> pd.DataFrame:
    """Read ``table`` of a run; a signal's name in ``columns`` stands for all its elements'
    columns (the run's signal layout)."""
    seeds = None if seeds is None else [int(s) for s in seeds]
    location = locate(path, storage_options)
    manifest = read_manifest(location)
    schema = table_schema(table, manifest)
    if columns is not None and table in ("log", "prior"):
        columns = layout_of(manifest).expand(columns)
    data = _dataset(location, table, seeds, manifest)
    if data is None:
        return schema.empty_table().to_pandas()
    if columns is not None:
        unknown = [c for c in columns if c not in data.schema.names]
        if unknown:
            raise ConfigError(
                f"columns {unknown} are not in the {table} table; it has {data.schema.names}"
            )
    expr = None
    if seeds is not None:
        expr = ds.field("seed").isin(pa.array(seeds, pa.int64()))
    if steps is not None:
        lo, hi = steps
        window = (ds.field("k") >= lo) & (ds.field("k") < hi)
        expr = window if expr is None else expr & window
    cols = (
        None
        if columns is None
        else list(dict.fromkeys(["seed", *(["k"] if "k" in schema.names else []), *columns]))
    )
    try:
        frame = data.to_table(columns=cols, filter=expr).to_pandas()
    except (
        OSError,
        pa.ArrowException,
    ) as exc:  # a page checksum mismatch names no file: name the run
        raise DataError(
            f"run {str(path)!r}: a {table} part is corrupt ({exc}); 'esn-fmu run --resume' re-runs "
            "the chunks whose parts do not have the content that was written"
        ) from None
    order = [c for c in ("seed", "k") if c in frame.columns]
    frame = frame.sort_values(order, kind="stable").reset_index(drop=True)
    keys = [frame[c].to_numpy() for c in order]
    if (
        keys
        and len(frame) > 1
        and np.logical_and.reduce([key[1:] == key[:-1] for key in keys]).any()
    ):
        raise DataError(
            f"run {str(path)!r}: a {table} part repeats rows (the same {' and '.join(order)}): it "
            "was "
            "changed after it was written; 'esn-fmu run --resume' re-runs the chunks whose parts "
            "do not "
            "have the content that was written"
        )
    return frame


def read_log(
    path: str | os.PathLike[str] | Location,
    *,
    seeds: Iterable[int] | None = None,
    steps: tuple[int, int] | None = None,
    columns: Sequence[str] | None = None,
    storage_options: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """Read a run's log as a long DataFrame, sorted by ``(seed, k)``.

    Parameters
    ----------
    path
        The run directory: a local path, ``file://``, or an object store's URI
        (``s3://bucket/runs/r1``).
    seeds
        Only these seeds (row groups of other seeds are skipped on disk).
    steps
        ``(start, stop)``: only steps ``start <= k < stop``.
    columns
        Only these columns (``seed`` and ``k`` are always included); a signal's name (``y``)
        stands for every element's column of a plant with several outputs (``y[h1]``, ``y[h2]``;
        ``docs/logs.md``).
    storage_options
        For a URI: what fsspec opens the store with (pandas' convention), e.g.
        ``{"endpoint_url": "http://localhost:9000"}``; credentials also come from the environment.
    """
    return _read(
        path,
        "log",
        seeds=seeds,
        steps=steps,
        columns=columns,
        storage_options=storage_options,
    )


def read_prior(
    path: str | os.PathLike[str] | Location,
    *,
    seeds: Iterable[int] | None = None,
    columns: Sequence[str] | None = None,
    storage_options: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """TESN's prior-phase rows (empty for other methods)."""
    return _read(
        path,
        "prior",
        seeds=seeds,
        steps=None,
        columns=columns,
        storage_options=storage_options,
    )


def read_identification(
    path: str | os.PathLike[str] | Location, *, storage_options: Mapping[str, Any] | None = None
) -> pd.DataFrame:
    """``--scaling identify``'s open-loop excitation (``k, t, u, y`` in the plant's units; empty
    without one)."""
    frame = _read(
        path,
        "identify",
        seeds=None,
        steps=None,
        columns=None,
        storage_options=storage_options,
    )
    return frame.sort_values("k", kind="stable").reset_index(drop=True)


def read_controllers(
    path: str | os.PathLike[str] | Location,
    seeds: Sequence[int],
    *,
    step: int | None = None,
    storage_options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The saved controllers of ``seeds`` (in that order, a seed may repeat) after ``step`` steps
    (``None``: the last saved): every array of :meth:`esn_fmu.state.ControllerState.arrays` with
    the batch axis first, ``step``, ``plant_state`` (``(n, n_state)``, rows zero-padded to the
    longest, or ``None`` if the plant could not hand its state over) and ``noise_state`` (one
    dict per seed).  A seed or step the run did not save is a :class:`ConfigError` naming what it
    has."""
    location = locate(path, storage_options)
    manifest = read_manifest(location)
    wanted = sorted({int(s) for s in seeds})
    data = _dataset(location, "controller", wanted)
    try:
        table = (
            None
            if data is None
            else data.to_table(filter=ds.field("seed").isin(pa.array(wanted, pa.int64())))
        )
    except (OSError, pa.ArrowException) as exc:  # a part changed after its run wrote it
        raise ConfigError(
            f"run {location.display()!r}: its saved controllers cannot be read ({exc}): the run "
            "was damaged after it was written; run it again to save them"
        ) from None
    if table is None or table.num_rows == 0:
        if not any("controller" in (r.get("files") or {}) for r in manifest["parts"].values()):
            raise ConfigError(
                f"run {location.display()!r} saved no controller state (it was written by an "
                "esn-fmu "
                "that did not save it, or none of its chunks completed)"
            )
        raise ConfigError(
            f"run {location.display()!r} saved no controller of seed(s) {wanted[:5]}; it has seeds "
            f"{manifest['seeds'][:5]}{' ...' if len(manifest['seeds']) > 5 else ''}"
        )
    seed_col, step_col = table.column("seed").to_numpy(), table.column("step").to_numpy()
    if step is None:
        last = {int(s): int(step_col[seed_col == s].max()) for s in np.unique(seed_col)}
        pick = {
            s: int(np.flatnonzero((seed_col == s) & (step_col == k))[0]) for s, k in last.items()
        }
    else:
        pick = {int(s): int(i) for i, (s, k) in enumerate(zip(seed_col, step_col)) if k == step}
    missing = [s for s in wanted if s not in pick]
    if missing:
        steps = sorted({int(k) for s, k in zip(seed_col, step_col) if s in missing})
        raise ConfigError(
            f"run {location.display()!r} saved no controller of seed {missing[0]}"
            + (f" at step {step}; it saved steps {steps}" if step is not None else "")
        )
    where = f"run {location.display()!r}"
    for fragment in data.get_fragments():
        version = (fragment.physical_schema.metadata or {}).get(b"esn_fmu.controller_version")
        if version != str(CONTROLLER_VERSION).encode():
            raise ConfigError(
                f"{where}: {fragment.path.rsplit('/', 1)[-1]} holds a controller table of "
                f"version {(version or b'(none)').decode(errors='replace')!r}; this esn-fmu reads "
                f"version {CONTROLLER_VERSION}"
            )
    order = np.array([pick[int(s)] for s in seeds])
    schema = table_schema("controller", manifest)
    shapes = _controller_shapes(manifest)
    out: dict[str, Any] = {"step": step_col[order]}
    for name, shape in shapes.items():
        column = table.column(name).combine_chunks()
        values = (
            column.flatten().to_numpy()
            if pa.types.is_fixed_size_list(schema.field(name).type)
            else column.to_numpy()
        )
        out[name] = values.reshape(table.num_rows, *shape)[order]
    plant = table.column("plant_state").to_pylist()
    if any(plant[i] is None for i in order):
        out["plant_state"] = None
    else:  # rows saved by other chunks may differ in length (an FMU's state): zero-padded
        width = max(len(plant[i]) for i in order)
        out["plant_state"] = np.array([plant[i] + [0.0] * (width - len(plant[i])) for i in order])
    noise = table.column("noise_state").to_pylist()
    try:
        out["noise_state"] = [json.loads(noise[i]) for i in order]
    except (TypeError, ValueError):
        out["noise_state"] = None
    if out["noise_state"] is None or not all(_is_noise_state(n) for n in out["noise_state"]):
        raise ConfigError(
            f"{where}: a saved noise stream's state is damaged (not the state of numpy's PCG64); "
            "run the saved run again"
        )
    check_saved({name: out[name] for name in shapes}, [int(s) for s in seeds], where)
    return out


def _is_noise_state(state: Any) -> bool:
    """Whether ``state`` is what numpy's PCG64 ``bit_generator.state`` gives (what a run saves)."""
    if not (isinstance(state, dict) and state.get("bit_generator") == "PCG64"):
        return False
    inner = state.get("state")
    return (
        isinstance(inner, dict)
        and all(isinstance(inner.get(k), int) and inner[k] >= 0 for k in ("state", "inc"))
        and state.get("has_uint32") in (0, 1)
        and isinstance(state.get("uinteger"), int)
    )


def _controller_shapes(manifest: Mapping[str, Any]) -> dict[str, tuple[int, ...]]:
    ctrl = manifest["config"].get("controller") or {}
    layout = layout_of(manifest)
    return ControllerState.saved_shapes(
        int(ctrl.get("reservoir_size", 50)), int(ctrl.get("tap_size", 5)), layout.m, layout.p
    )


def read_controller(
    path: str | os.PathLike[str] | Location,
    seed: int,
    step: int | None = None,
    *,
    storage_options: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Seed ``seed``'s saved controller as named arrays (``step=None``: at the end of the run).

    The readout ``w_out`` ``(r,)``, the RLS matrix as stored (``P``, its pending update ``q`` and
    scale ``p_scale``: the matrix is ``p_scale * (P - q q^T)``), the reservoir states ``x_c``,
    ``x_l``, the windows ``y_window``, ``u_window`` ``(delta,)``, ``W_rT``, ``W_inT`` and the gains,
    in the controller's normalised units; ``step`` is the number of closed-loop steps it had taken.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from esn_fmu import RunConfig, run
    >>> out = Path(tempfile.mkdtemp()) / "r"
    >>> _ = run(RunConfig(method="esn+fb", steps=100), [0, 1], out)
    >>> saved = read_controller(out, seed=1)
    >>> int(saved["step"]), saved["w_out"].shape, saved["P"].shape
    (100, (50,), (50, 50))
    """
    batch = read_controllers(path, [seed], step=step, storage_options=storage_options)
    return {name: None if values is None else values[0] for name, values in batch.items()}


def read_seeds(
    path: str | os.PathLike[str] | Location, *, storage_options: Mapping[str, Any] | None = None
) -> pd.DataFrame:
    """One row per seed: drawn hyperparameters, ``diverged_at`` (``<NA>`` if the seed stayed
    finite) and ``events`` (time, state and step events of a model-exchange FMU plant; ``<NA>``
    for other plants)."""
    frame = _read(
        path,
        "seeds",
        seeds=None,
        steps=None,
        columns=None,
        storage_options=storage_options,
    )
    frame["diverged_at"] = frame["diverged_at"].astype("Int64")
    if "events" in frame:
        frame["events"] = frame["events"].astype("Int64")
    return frame

"""From the command line to a run: :func:`build_run_config`, the one route from a study file,
``--set`` and the flags to a :class:`~esn_fmu.RunConfig` and its seeds; where the run is written
(its store's options) and on what it runs (an executor, a Dask cluster)."""

from __future__ import annotations

import argparse
import contextlib
import logging
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

from ..config import (
    DEFAULT_SEED_START,
    DEFAULT_SEEDS,
    RunConfig,
    check_toml_types,
    read_toml,
    set_path,
    split_study,
    study_config,
    tomllib,
)
from ..errors import ConfigError
from ..preflight import check_seed_count
from ..references import TRACKING, Step, reference_from_dict, reference_names
from .flags import _FLAG_PATHS
from .output import logger


def variable_names(values: list[str]) -> list[str]:
    """The FMU variables ``--input`` (``--output``) names: each value given, a comma list split
    (``--input v1 --input v2`` and ``--input v1,v2`` are two inputs); a name given twice is an
    error."""
    names = [name.strip() for value in values for name in value.split(",")]
    if any(not name for name in names):
        raise ConfigError(f"{','.join(values)!r}: an empty variable name")
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise ConfigError(f"the variable(s) {', '.join(twice)} are named twice")
    return names


def parse_set(item: str, flag: str = "--set") -> tuple[str, Any]:
    """``--set controller.alpha=0.5`` (or ``flag``'s KEY=VALUE): a dotted path and a TOML value
    (a bare word is a string)."""
    path, sep, text = item.partition("=")
    path = path.strip()
    if not sep or not path or any(not part for part in path.split(".")):
        example = (
            "controller.alpha=0.5 or method=fb"
            if flag == "--set"
            else "endpoint_url=http://localhost:9000"
        )
        raise ConfigError(
            f"{flag} {item!r}: expected {'PATH' if flag == '--set' else 'KEY'}=VALUE, e.g. "
            f"{example}"
        )
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()
    except RecursionError:
        raise ConfigError(f"{item[:60]!r}...: the value nests too deeply") from None
    return path, value


def build_run_config(
    args: argparse.Namespace, default_seeds: int = DEFAULT_SEEDS, *, study_seeds: bool = True
) -> tuple[RunConfig, list[int]]:
    """Merge the TOML file (if any), ``--set`` and the named flags into a validated config and a
    seed list (``study_seeds=False``: a study file's ``seeds`` are not these, said in the log:
    ``tune``'s trials run ``--seeds``, not the study's 1,000).

    Every override is a dotted path into the study file's tables, applied to those tables before the
    config is built from them (:func:`esn_fmu.config.study_config`), so a flag, ``--set`` and TOML
    reach a field the same way.
    """
    # where the run is written is not what it runs (storage_options_from_args reads it)
    data, seeds_spec, seed_start, _ = split_study(
        read_toml(args.config) if args.config is not None else {}
    )
    if not study_seeds and seeds_spec is not None:
        logger.warning(
            "%s: its seeds (%s) are a run's; each trial runs --seeds (%d unless given)",
            args.config,
            len(seeds_spec) if isinstance(seeds_spec, list) else seeds_spec,
            default_seeds,
        )
        seeds_spec, seed_start = None, DEFAULT_SEED_START
    for item in args.set:
        set_path(data, *parse_set(item))
    fmu_flags = [
        f"--{dest.replace('_', '-')}"
        for dest, path in _FLAG_PATHS.items()
        if path.startswith("fmu.") and dest != "fmu" and getattr(args, dest) is not None
    ]
    fmu_flags += (["--param"] if args.param else []) + (["--record"] if args.record else [])
    for dest, path in _FLAG_PATHS.items():
        value = getattr(args, dest)
        if dest in ("input", "output") and value is not None:  # one variable, or several
            for key in (dest, dest + "s"):  # a file's, as this or an earlier version names it
                data.get("fmu", {}).pop(key, None)  # the flag replaces what the file names
            value = variable_names(value)
        if value is not None:
            set_path(data, path, str(value) if isinstance(value, Path) else value)
    if fmu_flags and "path" not in data.get("fmu", {}):
        raise ConfigError(f"{', '.join(fmu_flags)} need --fmu")
    if args.param:
        params = dict(data["fmu"].get("parameters") or {})
        params.update(parse_params(args.param))
        data["fmu"]["parameters"] = params
    if args.record:
        data["fmu"]["record"] = [*(data["fmu"].get("record") or []), *args.record]
    if args.plant is not None or args.switch_step is not None:
        plant = dict(data.get("plant", {"name": "nonlinear1"}))
        if args.plant is not None:
            plant = {"name": args.plant}
        if args.switch_step is not None:
            plant["switch_step"] = args.switch_step
        data["plant"] = plant
    if "fmu" in data and "plant" in data:
        raise ConfigError("--plant and --fmu exclude each other (a run has one plant)")
    table = data.pop("reference", None)
    check_toml_types(
        data
    )  # flags and --set values are checked as a study file's would be, by key path
    config = study_config(data)
    reference = reference_from_args(args, table, config.signals().outputs)
    if reference is not None:
        config = replace(config, reference=reference)
    n = args.seeds if args.seeds is not None else seeds_spec
    start = args.seed_start if args.seed_start is not None else seed_start
    if isinstance(n, list):
        seeds = list(n)  # kinds checked by read_toml, values by validate_seeds
    else:
        n = default_seeds if n is None else n
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ConfigError(
                f"seeds={n!r}: must be an integer >= 1 (or a list of seeds in the config file)"
            )
        if not isinstance(start, int) or isinstance(start, bool) or not 0 <= start < 2**63 - n:
            raise ConfigError(
                f"seed start={start!r}: must be an integer >= 0 with seed start + seeds < 2**63"
            )
        check_seed_count(n)
        seeds = list(range(start, start + n))
    return config, seeds


def reference_from_args(
    args: argparse.Namespace, table: dict[str, Any] | None, outputs: Sequence[str]
) -> Any:
    """The reference the flags and the study file's ``[reference]`` table give (``None``: the
    default); a file's columns default to ``outputs``, the plant's, when it has several."""
    if args.reference is None:
        if table is None:
            return Step(level=args.step_level) if args.step_level is not None else None
        if args.step_level is not None:
            table = {**table, "level": args.step_level}
        return reference_from_dict(table, outputs)
    name = args.reference
    if args.reference_column is not None and name in ("step", "tracking"):
        raise ConfigError(
            f"--reference-column applies to a CSV / Parquet reference, not --reference {name}"
        )
    if name == "step":
        return Step(level=1.0 if args.step_level is None else args.step_level)
    if args.step_level is not None:
        raise ConfigError("--step-level applies to --reference step only")
    if name == "tracking":
        return TRACKING
    path = Path(name)
    if path.suffix.lower() in {".csv", ".parquet", ".pq"} or path.exists():
        return reference_from_dict(
            {"kind": "file", "path": str(path), "column": reference_columns(args)}, outputs
        )
    raise ConfigError(
        f"unknown reference {name!r}: choose one of {', '.join(reference_names())} or a CSV / "
        "Parquet file"
    )


def reference_columns(args: argparse.Namespace) -> str | list[str] | None:
    """``--reference-column``: one column, or one per output (repeated or a comma list)."""
    if args.reference_column is None:
        return None
    names = [name.strip() for value in args.reference_column for name in value.split(",")]
    if not all(names):
        raise ConfigError(f"--reference-column {','.join(args.reference_column)!r}: an empty name")
    return names[0] if len(names) == 1 else names


def parse_params(items: Sequence[str]) -> dict[str, Any]:
    params: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--param {item!r}: expected NAME=VALUE (arrays as NAME=a,b,c)")
        values = [
            x.strip() for x in text.split(",")
        ]  # typed later, from the FMU's model description
        params[name.strip()] = values[0] if len(values) == 1 else tuple(values)
    return params


def storage_options_from_args(args: argparse.Namespace) -> dict[str, Any]:
    """The study file's ``[storage_options]`` table, then every ``--storage-option KEY=VALUE`` (a
    TOML value; a dotted key sets a nested option, e.g. ``client_kwargs.region_name=eu-west-1``)."""
    options: dict[str, Any] = {}
    if args.config is not None:
        options.update(split_study(read_toml(args.config))[3])
    for item in args.storage_option:
        key, value = parse_set(item, "--storage-option")
        set_path(options, key, value)
    return options


@contextlib.contextmanager
def executor_of(args: argparse.Namespace):
    """The executor named by --executor, or a Dask client's for --scheduler / --dask-local."""
    if args.scheduler is not None and args.dask_local is not None:
        raise ConfigError("--scheduler and --dask-local exclude each other")
    if args.scheduler is None and args.dask_local is None:
        yield args.executor
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise ConfigError(
            "--scheduler / --dask-local need dask.distributed: pip install 'esn-fmu[dask]'"
        ) from exc
    if args.verbose == 0:  # distributed logs every start and stop at INFO
        for name in (
            "distributed",
            "distributed.scheduler",
            "distributed.nanny",
            "distributed.worker",
            "distributed.core",
            "distributed.http.proxy",
        ):
            logging.getLogger(name).setLevel(logging.WARNING)
    if args.dask_local is not None:
        if args.dask_local < 1:
            raise ConfigError(f"--dask-local={args.dask_local}: must be >= 1")
        cluster = LocalCluster(
            n_workers=args.dask_local, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = Client(cluster)
    else:
        cluster = None
        try:
            client = Client(args.scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {args.scheduler!r}: cannot connect ({exc})") from None
        except Exception as exc:  # noqa: BLE001 - whatever answered there is no Dask scheduler (garbage frames, ...)
            raise ConfigError(
                f"--scheduler {args.scheduler!r}: what answers there is not a Dask scheduler "
                f"({type(exc).__name__}: {str(exc)[:160]})"
            ) from None
    try:
        yield client.get_executor()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()

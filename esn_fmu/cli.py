"""The ``esn-fmu`` command line.

Exit codes: 0 success, 1 the run failed, 2 bad input (nothing is written).
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import logging
import math
import sys
import time
import dataclasses
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

from tqdm.auto import tqdm

from ._version import __version__
from .config import (
    DEFAULT_SEED_START,
    DEFAULT_SEEDS,
    ControllerConfig,
    FmuPlantConfig,
    RunConfig,
    builtin_plant_spec,
    check_toml_types,
    config_flags,
    mimo_plant_names,
    read_toml,
    set_path,
    split_study,
    study_config,
    tomllib,
)
from .interrupts import PENDING, interrupt, raise_pending
from .methods import METHODS, Method, MethodError
from .errors import ConfigError, EsnFmuError, FmuConfigError, OutputError
from .preflight import check_seed_count
from .plan import EXECUTORS, RunOptions
from .simulation import ENGINES
from .references import TRACKING, Step, reference_from_dict, reference_names
from plant_models import builtin_plant_names

logger = logging.getLogger("esn_fmu")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

progress_logger = logging.getLogger("esn_fmu.progress")
"""Where there is no terminal: one INFO line per finished chunk or run (``--quiet`` silences it)."""


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "unknown yet"
    seconds = max(0.0, seconds)
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


class ProgressDisplay:
    """Progress on stderr: a bar on a terminal; elsewhere (a file, a pipe, a CI log) an INFO line
    each time a unit of work finishes (a chunk of ``run``, a run of ``reproduce``) with done/total,
    elapsed time and ETA.

    ``marks`` are the cumulative seed-steps at which each unit ends, ``names`` their labels.
    """

    def __init__(
        self,
        total: int,
        *,
        desc: str,
        quiet: bool,
        unit: str,
        marks: Sequence[int],
        names: Sequence[str] | None = None,
    ) -> None:
        self.total, self.unit, self.marks, self.names = total, unit, list(marks), list(names or [])
        self.terminal = sys.stderr.isatty()
        self.quiet = quiet
        self.done, self._next = 0, 0
        self.started = time.monotonic()
        self._base: tuple[int, float] | None = None
        """Work done and the time at the first update: the rate is measured from there, so
        neither the kernels' first compile nor a resumed run's chunks done before count."""
        self.bar = tqdm(
            total=total,
            unit="seed-step",
            unit_scale=True,
            disable=quiet or not self.terminal,
            desc=desc,
            file=sys.stderr,
        )

    def update(self, n: int) -> None:
        raise_pending_signal()
        self.bar.update(n)
        self.done += n
        if self._base is None:
            self._base = (self.done, time.monotonic())
        while self._next < len(self.marks) and self.done >= self.marks[self._next]:
            self._next += 1
            if not (self.quiet or self.terminal):
                self._line()

    def _line(self) -> None:
        now = time.monotonic()
        elapsed = now - self.started
        base_done, base_time = self._base or (self.done, now)
        rate = (self.done - base_done) / (now - base_time) if now > base_time else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        name = f" ({self.names[self._next - 1]})" if self._next <= len(self.names) else ""
        progress_logger.info(
            "%s %d/%d done%s: %s of %s seed-steps (%.0f %%), %s elapsed, ETA %s",
            self.unit,
            self._next,
            len(self.marks),
            name,
            f"{self.done:,}",
            f"{self.total:,}",
            100.0 * self.done / max(self.total, 1),
            _duration(elapsed),
            _duration(eta),
        )

    def set_description(self, text: str) -> None:
        self.bar.set_description(text)

    def __enter__(self) -> "ProgressDisplay":
        return self

    def __exit__(self, *exc: object) -> None:
        self.bar.close()


class _StoreOnce(argparse._StoreAction):
    """A flag that takes one value refuses a second: ``--input A --input B`` means two inputs to
    the person typing it, so keeping the last in silence would run something else than was asked
    for."""

    def __call__(self, parser, namespace, values, option_string=None):
        given = namespace.__dict__.setdefault("_given_once", {})
        if self.dest in given:
            parser.error(
                f"{option_string} was given twice ({given[self.dest]!r}, then {values!r}); it "
                "takes "
                "one value"
            )
        given[self.dest] = values
        super().__call__(parser, namespace, values, option_string)


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.register(
            "action", None, _StoreOnce
        )  # every plain (one-value) flag of every subcommand
        self.register("action", "store", _StoreOnce)

    def parse_args(self, *args: Any, **kwargs: Any) -> argparse.Namespace:  # type: ignore[override]
        namespace = super().parse_args(*args, **kwargs)
        namespace.__dict__.pop("_given_once", None)
        return namespace

    def error(self, message: str) -> None:  # argparse's own exit code for usage errors is 2 too
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"esn-fmu: error: {message}\n")


def _method_name(text: str) -> str:
    """``--method``: a method's name or alias (any case), as its canonical name."""
    try:
        return Method.parse(text).value
    except MethodError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _step_level(text: str) -> float | tuple[float, ...]:
    """``--step-level``: a number, or one per output separated by commas."""
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: a number, or one per output separated by commas (14,11)"
        ) from None
    return values[0] if len(values) == 1 else values


def _pairing(text: str) -> list[int]:
    """``--pairing``: the output index of each input, separated by commas."""
    try:
        return [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: the output index of each input, separated by commas (1,0)"
        ) from None


def _gain_matrix(text: str) -> list[list[float]]:
    """``--gain-p 1,1;1,-1``: a gain matrix, its rows (one per input) separated by ``;``, a row's
    gains (one per output) by commas."""
    try:
        return [[float(part) for part in row.split(",")] for row in text.split(";")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: a row of gains per input, the rows separated by ';' and a row's gains "
            "(one per output) by commas, e.g. '1,1;1,-1'"
        ) from None


def _add_reference_arguments(g: Any) -> None:
    """The reference a run follows and its length (``run``, ``tune``; ``inspect`` shows what
    the same flags would scale by)."""
    g.add_argument(
        "--reference",
        help="step, tracking, or a CSV / Parquet file of samples "
        f"(default {_default('reference.name')})",
    )
    g.add_argument(
        "--reference-column",
        action="append",
        metavar="NAME",
        help="column of the reference file to use; a plant with several outputs: one per output, "
        "in their order (repeat it or a comma list; default: the columns named by the outputs)",
    )
    g.add_argument(
        "--step-level",
        type=_step_level,
        help=f"height of the step reference (default {Step().level}); for a plant with several "
        "outputs one per output, in their order: --step-level 14,11",
    )
    _config_arguments(g, "steps")


def _add_store_arguments(o: Any) -> None:
    """Where a run is written: a local directory or an object store, and its lock."""
    o.add_argument(
        "--out",
        required=True,
        help="new run directory (Parquet dataset): a path, a file:// URI, or object storage "
        "(s3://bucket/prefix, gs://..., any fsspec filesystem; credentials and endpoint from the "
        "environment, e.g. AWS_ENDPOINT_URL, or --storage-option)",
    )
    o.add_argument(
        "--storage-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option for the object store's fsspec filesystem, as pandas' storage_options "
        "(repeatable; a TOML value, e.g. endpoint_url=http://localhost:9000 or anon=true); "
        "a study file's [storage_options] table gives them too",
    )
    o.add_argument(
        "--no-lock",
        dest="lock",
        action="store_false",
        help="take no run lock (for a store without conditional writes: you make sure of one "
        "writer)",
    )
    o.add_argument(
        "--break-lock",
        action="store_true",
        help="first remove the lock a killed run left on --out (refused while its holder lives: "
        "its pid on "
        "this host, or a lease renewed within 60 s)",
    )


def _add_run_arguments(p: argparse.ArgumentParser, *, study: bool = False) -> None:
    """The flags of a run (``study``: of ``tune``'s trials, whose output is a local study
    directory: no continuation, object store or lock flags)."""
    g = p.add_argument_group("what to run")
    g.add_argument(
        "--config", type=Path, help="TOML file with the run settings; flags given here override it"
    )
    _config_arguments(g, "method")
    g.add_argument(
        "--plant",
        help=f"built-in plant: {', '.join(builtin_plant_names())} (default "
        f"{_default('plant.name')}); with several inputs and outputs: "
        f"{', '.join(mimo_plant_names())} (docs/mimo.md)",
    )
    g.add_argument(
        "--switch-step",
        type=int,
        help="switching plant: first step with Nonlinear 2 "
        f"(default {builtin_plant_spec('switching').switch_step})",
    )
    _add_reference_arguments(g)
    g.add_argument(
        "--seeds",
        type=int,
        help=f"number of seeds, run as seed-start .. seed-start+N-1 (default {DEFAULT_SEEDS})",
    )
    g.add_argument(
        "--seed-start", type=int, default=None, help=f"first seed (default {DEFAULT_SEED_START})"
    )
    if not study:
        g.add_argument(
            "--init-from",
            metavar="RUN",
            help="continue a saved run (a path or URI): each seed goes on from where it stopped, "
            "for --steps more steps, with its controller, step, reference, noise and (built-in "
            "plants) plant state",
        )
        g.add_argument(
            "--snapshot-every",
            type=int,
            metavar="K",
            help="also save every seed's controller after each multiple of K steps (its state at "
            "the end is always saved; read with esn_fmu.read_controller)",
        )
        g.add_argument(
            "--init-seed",
            type=int,
            metavar="S",
            help="with --init-from: start every seed from seed S's saved controller at step 0 (a "
            "trained "
            "controller on new seeds; the plant starts from rest)",
        )
    h = p.add_argument_group("controller (defaults: the paper's section 3.1)")
    _config_arguments(h, "controller")
    h.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="PATH=VALUE",
        help="set any config field by its path in the study file's tables, e.g. "
        "controller.alpha=0.5 "
        "or controller.washout_steps=200 (repeatable; values as in TOML)",
    )
    f = p.add_argument_group("FMU plant (instead of --plant)")
    _config_arguments(f, "fmu")
    f.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="set a parameter or start value before initialisation, typed from the FMU: numbers, "
        "true/false, enumeration items, strings (repeatable; arrays as a,b,c)",
    )
    f.add_argument(
        "--record",
        nargs="+",
        action="extend",
        default=[],
        metavar="NAME",
        help="more FMU variables to log every step, as extra Parquet columns named after them",
    )
    o = p.add_argument_group("output")
    if study:
        o.add_argument(
            "--out",
            required=True,
            help="new study directory (a local path: Optuna's journal is a file); each trial's "
            "run is written inside it",
        )
    else:
        _add_store_arguments(o)
    o.add_argument("--overwrite", action="store_true", help="replace an existing run directory")
    o.add_argument(
        "--chunk-size",
        type=int,
        default=_option("chunk_size"),
        help=f"seeds per Parquet part (run: default {_option('chunk_size')}; tune: a trial's seeds "
        "spread over the workers)",
    )
    o.add_argument(
        "--engine",
        choices=ENGINES,
        default=_option("engine"),
        help="fused compiled kernel (built-in plants) or the general stepper (default "
        f"{_option('engine')})",
    )
    o.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar (and, without a terminal, no progress lines)",
    )
    o.add_argument(
        "--resume",
        action="store_true",
        help="finish an interrupted run in --out: run only the chunks not recorded as complete",
    )
    x = p.add_argument_group("execution")
    x.add_argument(
        "--executor",
        choices=EXECUTORS,
        default=_option("executor"),
        help="where chunks run: this process, or a fresh worker process per chunk (--workers at a "
        "time); auto: in-process for built-in plants, worker processes for every FMU run "
        f"(default {_option('executor')})",
    )
    x.add_argument("--workers", type=int, help="worker processes (default: the number of cores)")
    x.add_argument(
        "--scheduler",
        help="run chunks on a Dask distributed cluster at this address (tcp://host:8786)",
    )
    x.add_argument(
        "--dask-local",
        type=int,
        metavar="N",
        help="start a local Dask cluster of N worker processes",
    )
    iso = x.add_mutually_exclusive_group()
    iso.add_argument(
        "--isolate",
        dest="isolate",
        action="store_true",
        default=None,
        help="run every chunk in a worker process of its own (the default for FMU runs): a "
        "crashing "
        "FMU fails only its chunk",
    )
    iso.add_argument(
        "--no-isolate",
        dest="isolate",
        action="store_false",
        help="run the chunks in this process (faster start-up; a crashing FMU ends the whole run)",
    )


_FLAG_PATHS = {spec.name[2:].replace("-", "_"): path for path, spec, _ in config_flags()}
"""Each flag that sets a config field (its argparse dest) -> the field, as a dotted path through
the study file's tables; from the fields' own metadata (:func:`esn_fmu.config.config_flags`)."""


def _option(name: str) -> Any:
    """The default of a run's execution option (:class:`esn_fmu.plan.RunOptions`), what its
    flag's help says."""
    return {f.name: f.default for f in dataclasses.fields(RunOptions)}[name]


def _config_arguments(group: Any, *prefixes: str) -> None:
    """Add the flags of the config fields at each of ``prefixes`` or under it (``"controller"``:
    the controller's and its prior's), as the fields' metadata declares them: the flag, the help,
    the kind of value, the default the help states (the field's own)."""
    kinds: dict[str, dict[str, Any]] = {
        "text": {},
        "int": {"type": int},
        "float": {"type": float},
        "path": {"type": Path},
        "names": {"action": "append", "default": None, "metavar": "NAME"},
        "matrix": {"type": _gain_matrix, "metavar": "ROWS"},
        "pairing": {"type": _pairing},
        "method": {
            "type": _method_name,
            "choices": [m.value for m in METHODS],
            "metavar": "METHOD",
        },
        "choice": {},
    }
    for path, spec, default in config_flags():
        if not any(path == prefix or path.startswith(prefix + ".") for prefix in prefixes):
            continue
        if spec.default is not None:  # what the default means, in words
            said = f" (default: {spec.default})"
        elif default is None or default is dataclasses.MISSING:
            said = ""
        else:  # the value itself
            said = f" (default {getattr(default, 'value', default)})"
        group.add_argument(
            spec.name,
            help=spec.help + said,
            **kinds[spec.kind],
            **({"choices": spec.choices} if spec.choices else {}),
        )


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


def flag_of(path: str) -> str:
    """The command-line flag that sets the config field at ``path`` (``controller.k_p`` ->
    ``--kp``; a bare field name is looked up under ``controller.`` and ``fmu.`` too), from
    :data:`_FLAG_PATHS`, the one table of them."""
    candidates = (path, f"controller.{path}", f"fmu.{path}")
    for dest, field in _FLAG_PATHS.items():
        if field in candidates:
            return "--" + dest.replace("_", "-")
    raise KeyError(f"no flag sets {path!r}")


def _default(path: str) -> Any:
    """The default of the config field at a study file's dotted ``path`` (what a flag's help
    says), from the configs themselves, never restated."""
    head, _, rest = path.partition(".")
    if head == "fmu":
        return {f.name: f for f in dataclasses.fields(FmuPlantConfig)}[rest].default
    value: Any = RunConfig()
    for part in path.split("."):
        value = getattr(value, part)
    return value


def _parse_set(item: str, flag: str = "--set") -> tuple[str, Any]:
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
        set_path(data, *_parse_set(item))
    fmu_flags = [
        f"--{dest.replace('_', '-')}"
        for dest, path in _FLAG_PATHS.items()
        if path.startswith("fmu.") and dest != "fmu" and getattr(args, dest) is not None
    ]
    fmu_flags += (["--param"] if args.param else []) + (["--record"] if args.record else [])
    for dest, path in _FLAG_PATHS.items():
        value = getattr(args, dest)
        if dest in ("input", "output") and value is not None:  # one variable, or several
            names = variable_names(value)
            for key in (dest, dest + "s"):
                data.get("fmu", {}).pop(key, None)  # the flag replaces what the file names
            path, value = (path, names[0]) if len(names) == 1 else (path + "s", names)
        if value is not None:
            set_path(data, path, str(value) if isinstance(value, Path) else value)
    if fmu_flags and "path" not in data.get("fmu", {}):
        raise ConfigError(f"{', '.join(fmu_flags)} need --fmu")
    if args.param:
        params = dict(data["fmu"].get("parameters") or {})
        params.update(_parse_params(args.param))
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
    reference = _reference_from_args(args, table, config.signals().outputs)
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


def _reference_from_args(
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
            {"kind": "file", "path": str(path), "column": _reference_columns(args)}, outputs
        )
    raise ConfigError(
        f"unknown reference {name!r}: choose one of {', '.join(reference_names())} or a CSV / "
        "Parquet file"
    )


def _reference_columns(args: argparse.Namespace) -> str | list[str] | None:
    """``--reference-column``: one column, or one per output (repeated or a comma list)."""
    if args.reference_column is None:
        return None
    names = [name.strip() for value in args.reference_column for name in value.split(",")]
    if not all(names):
        raise ConfigError(f"--reference-column {','.join(args.reference_column)!r}: an empty name")
    return names[0] if len(names) == 1 else names


def _parse_params(items: Sequence[str]) -> dict[str, Any]:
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
        key, value = _parse_set(item, "--storage-option")
        set_path(options, key, value)
    return options


def _cmd_run(args: argparse.Namespace) -> int:
    from .runner import run
    from .storage import locate

    config, seeds = build_run_config(args)
    storage_options = storage_options_from_args(args)
    if args.break_lock:
        location = locate(args.out, storage_options, write=True)
        if location.break_lock():
            logger.warning("removed the lock on %s", location)
    total = len(seeds) * config.steps
    chunk = max(1, args.chunk_size)
    marks = [min(i + chunk, len(seeds)) * config.steps for i in range(0, len(seeds), chunk)]
    with (
        _executor(args) as executor,
        ProgressDisplay(
            total,
            desc=f"{config.method.value} x {len(seeds)} seeds",
            quiet=args.quiet,
            unit="chunk",
            marks=marks,
        ) as bar,
    ):
        summary = run(
            config,
            seeds,
            args.out,
            overwrite=args.overwrite,
            resume=args.resume,
            chunk_size=args.chunk_size,
            engine=args.engine,
            progress=bar.update,
            executor=executor,
            workers=args.workers,
            isolate=args.isolate,
            storage_options=storage_options,
            lock=args.lock,
            init_from=args.init_from,
            init_seed=args.init_seed,
            snapshot_every=args.snapshot_every,
        )
    _say(summary.line(config))
    return EXIT_OK


def _parse_search(items: Sequence[str]) -> dict[str, tuple[float, float] | None] | None:
    """``--search k_p --search k_d=1e-6:1e-2``: the names to search, each with its range or
    ``None`` (its default); ``None`` when none is given (search every parameter)."""
    if not items:
        return None
    out: dict[str, tuple[float, float] | None] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if name in out:
            raise ConfigError(f"--search {name} is given twice")
        if not sep:
            out[name] = None
            continue
        low, colon, high = text.partition(":")
        try:
            if not colon:
                raise ValueError
            out[name] = (float(low), float(high))
        except ValueError:
            raise ConfigError(
                f"--search {item!r}: give NAME or NAME=LOW:HIGH (numbers), e.g. k_p=1e-4:0.1"
            ) from None
    return out


def _cmd_tune(args: argparse.Namespace) -> int:
    from .tuning import DEFAULT_TRIAL_SEEDS, tune

    if args.config is not None and split_study(read_toml(args.config))[3]:
        raise ConfigError(
            f"{args.config}: [storage_options] does not apply to tune (a study is a local "
            "directory)"
        )
    search = _parse_search(args.search)
    config, seeds = build_run_config(args, default_seeds=DEFAULT_TRIAL_SEEDS, study_seeds=False)
    trials = args.trials
    if trials is None and args.timeout is None:
        trials = _TUNE_TRIALS
    total = (trials or 0) * len(seeds) * config.steps
    with (
        _executor(args) as executor,
        ProgressDisplay(
            total,
            desc=f"tune {config.method.value} x {len(seeds)} seeds",
            quiet=args.quiet,
            unit="trial",
            marks=[],
        ) as bar,
    ):

        def on_trial(record: dict[str, Any]) -> None:
            low = record["best_so_far"]  # over the whole study, a resumed one's too
            bar.set_description(f"tune: trial {record['number']}, best {low:.4g}")
            if not (args.quiet or bar.terminal):
                progress_logger.info(
                    "trial %d %s: score %.4g (best so far %.4g), %.1f s%s",
                    record["number"],
                    "done" if record["state"] == "COMPLETE" else "failed",
                    record["value"],
                    low,
                    record["trial_s"],
                    "" if trials is None else f", {record['trials_done']}/{trials}",
                )

        result = tune(
            config,
            args.out,
            trials=trials,
            timeout=args.timeout,
            seeds=seeds,
            search=search,
            study_seed=args.study_seed,
            parallel_trials=args.parallel_trials,
            resume=args.resume,
            overwrite=args.overwrite,
            run_options={
                "executor": executor,
                "workers": args.workers,
                "isolate": args.isolate,
                "engine": args.engine,
                "progress": bar.update,
                **({} if args.chunk_size is None else {"chunk_size": args.chunk_size}),
            },
            on_trial=on_trial,
        )
    from analysis.tune_report import write_report

    report = write_report(result.out)
    _say(result.line())
    _say(f"report: {report / 'report.md'}")
    return EXIT_OK


_TUNE_TRIALS = 60
"""tune's default budget (trials), when neither --trials nor --timeout is given."""


@contextlib.contextmanager
def _executor(args: argparse.Namespace):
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


def _cmd_inspect(args: argparse.Namespace) -> int:
    from .fmu import FmuPlant, FmuPlantConfig, describe_fmu
    from .references import reference_region
    from .runner import declaration_problems

    _say(describe_fmu(args.fmu))
    inputs = variable_names(args.input or [_default("fmu.input")])
    outputs = variable_names(args.output or [_default("fmu.output")])
    reference = _reference_from_args(args, None, outputs)
    run_config = RunConfig(
        steps=RunConfig().steps if args.steps is None else args.steps,
        **({} if reference is None else {"reference": reference}),
    )
    try:
        config = FmuPlantConfig(
            path=args.fmu,
            inputs=inputs,
            outputs=outputs,
            scaling=args.scaling or _default("fmu.scaling"),
            input_min=args.input_min,
            input_max=args.input_max,
            step_size=args.step_size,
        )
        plant = FmuPlant(config, region=reference_region(run_config))
    except FmuConfigError as exc:
        flags = " ".join([f"--input {n}" for n in inputs] + [f"--output {n}" for n in outputs])
        _say(f"  a run with {flags} cannot start: {exc}")
        return EXIT_OK
    try:
        _say("\n".join(plant.signal_summary(ControllerConfig().noise_std)))
        run_config = replace(run_config, plant=plant.config)
        for problem in declaration_problems(run_config, plant):
            _say(f"  warning: {problem}")
    finally:
        plant.close()
    return EXIT_OK


def _cmd_export_controller(args: argparse.Namespace) -> int:
    from .export import export_controller

    config = RunConfig.from_toml(args.config) if args.config is not None else None
    path = export_controller(
        args.out,
        run=args.run,
        config=config,
        seed=args.seed,
        step=args.step,
        fmi_version=args.fmi,
        overwrite=args.overwrite,
    )
    _say(path)
    return EXIT_OK


def _cmd_build_fmus(args: argparse.Namespace) -> int:
    from fmpy.validation import validate_fmu

    from plant_models.fmus import FmuBuildError, build_fmu, cache_dir, variants

    where = args.out if args.out is not None else cache_dir()
    if where.exists() and not where.is_dir():
        raise OutputError(
            f"cannot build FMUs into {str(where)!r}: it is a file, not a directory"
            + ("" if args.out is not None else " (check ESN_FMU_CACHE)")
        )
    for name, version, interface in variants():
        try:
            path = build_fmu(name, version, interface=interface, out=args.out, force=args.force)
        except FmuBuildError as exc:
            raise EsnFmuError(str(exc)) from None
        except OSError as exc:
            raise OutputError(
                f"cannot build FMUs into {str(where)!r}: {exc.strerror or exc}"
                + ("" if args.out is not None else " (the cache; set ESN_FMU_CACHE elsewhere)")
            ) from None
        problems = validate_fmu(str(path))
        if problems:
            raise EsnFmuError(f"{path} does not validate: {'; '.join(problems)}")
        _say(path)
    return EXIT_OK


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from analysis.scenarios import RUNS, SCENARIOS

    for scenario in SCENARIOS.values():
        _say(f"{scenario.name:26s} {scenario.figure}: {scenario.caption}")
        for label, run_id in scenario.runs:
            cfg = RUNS[run_id]
            c = cfg.controller
            extras = [f"{n}={getattr(c, n)}" for n in c.random_hyperparameters]
            if cfg.method.spec.prior_phase:
                extras.append(f"prior=N({c.prior.mean}, {c.prior.std})")
            _say(
                f"    {label:22s} {run_id:28s} {cfg.method.value:7s} {cfg.plant.name:11s} "
                f"{cfg.reference.name:9s} {cfg.steps:6d} steps {' '.join(extras)}"
            )
    return EXIT_OK


def _headless() -> None:
    """The commands that draw figures write files, never windows: matplotlib's file backend (the
    library itself leaves the backend to its caller, so figures show inline in a notebook)."""
    import matplotlib

    matplotlib.use("Agg")


def _cmd_reproduce(args: argparse.Namespace) -> int:
    _headless()
    from analysis.report import reproduce
    from analysis.scenarios import RUNS, runs_for

    if args.seeds < 1:
        raise ConfigError(f"--seeds={args.seeds}: must be >= 1")
    run_ids = runs_for(args.only)
    total = sum(RUNS[r].steps for r in run_ids) * args.seeds
    marks = list(itertools.accumulate(RUNS[r].steps * args.seeds for r in run_ids))
    with ProgressDisplay(
        total, desc="reproduce", quiet=args.quiet, unit="run", marks=marks, names=run_ids
    ) as bar:
        result = reproduce(
            args.out,
            seeds=args.seeds,
            only=args.only,
            overwrite=args.overwrite,
            progress=bar.update,
            on_run=lambda run_id, n: bar.set_description(run_id),
        )
    _say(
        f"{len(run_ids)} runs x {args.seeds} seeds in {result.timings['total_s']:.0f} s: "
        f"{_claims_line(result)} -> {_report_md(result)}"
    )
    return EXIT_OK


def _report_md(result) -> str:
    """Where a reproduction's report is (a local path, or inside the object store's URI)."""
    return f"{str(result.out).rstrip('/')}/report.md"


def _claims_line(result) -> str:
    from analysis.report import verdict_counts

    c = verdict_counts(result.verdicts)
    return (
        f"{len(result.verdicts)} claims: {c['holds']} hold, {c['fails']} fail, {c['inconclusive']} "
        "inconclusive" + (f", {c['not run']} not run" if c["not run"] else "")
    )


def _cmd_publish(args: argparse.Namespace) -> int:
    from analysis.publish import publish

    written = publish(args.source, args.to, readme=args.readme)
    _say(
        f"published {len(written)} files from {args.source} to {args.to}"
        + (f"; updated the claims block of {args.readme}" if args.readme else "")
    )
    return EXIT_OK


def _cmd_publish_notebooks(args: argparse.Namespace) -> int:
    from analysis.notebooks import publish_notebooks

    times = publish_notebooks(args.out)
    _say(
        f"executed {len(times)} notebooks into {args.out}: "
        + ", ".join(f"{name} {seconds:.0f} s" for name, seconds in times.items())
    )
    return EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    _headless()
    from analysis.report import build_report

    result = build_report(args.out, only=args.only)
    _say(f"{len(result.stats)} runs: {_claims_line(result)} -> {_report_md(result)}")
    return EXIT_OK


def _cmd_sweep_priors(args: argparse.Namespace) -> int:
    _headless()
    from analysis.sweep import DEFAULT_MEANS, DEFAULT_STDS, sweep_priors
    from analysis.scenarios import RUNS, TASK_RUNS

    if args.task not in TASK_RUNS:
        raise ConfigError(f"--task {args.task!r}: choose one of {', '.join(TASK_RUNS)}")
    means = args.means or list(DEFAULT_MEANS)
    stds = args.stds or list(DEFAULT_STDS)
    steps = args.steps or RUNS[TASK_RUNS[args.task]].steps
    n_runs = len(means) * len(stds) + 1
    total = n_runs * args.seeds * steps
    marks = [(i + 1) * args.seeds * steps for i in range(n_runs)]
    with ProgressDisplay(
        total, desc="sweep-priors", quiet=args.quiet, unit="run", marks=marks
    ) as bar:
        result = sweep_priors(
            args.out,
            task=args.task,
            seeds=args.seeds,
            means=means,
            stds=stds,
            steps=args.steps,
            overwrite=args.overwrite,
            progress=bar.update,
            on_run=lambda run_id, n: bar.set_description(run_id),
        )
    row = result.correlations.query(
        "distance == 'wasserstein' and performance == 'initial_mae'"
    ).iloc[0]
    _say(
        f"{len(result.table)} priors x {args.seeds} seeds: Spearman rho(W1 distance, initial MAE) "
        f"= {row.rho:.3f} "
        f"[{row.ci_low:.3f}, {row.ci_high:.3f}] -> {result.out / 'sweep.md'}"
    )
    return EXIT_OK


def make_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="esn-fmu",
        description="Online-learning ESN control with P-D feedback adjustments (ESN+FB, ESN, TESN, "
        "FB), "
        "on the paper's built-in plants or any FMU.",
    )
    parser.add_argument("--version", action="version", version=f"esn-fmu {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    p_run = sub.add_parser(
        "run",
        help="run one method for many seeds and write Parquet logs",
        description="Run one method on a plant for many seeds; write a Parquet dataset.",
    )
    _add_run_arguments(p_run)
    p_run.set_defaults(func=_cmd_run)

    p_tune = sub.add_parser(
        "tune",
        help="search the controller's hyperparameters for a plant and a task (Optuna)",
        description="Search the P-D gains, RLS's alpha and forgetting factor, the reservoir's "
        "leak and spectral radius and (FMU plants) the sample period for the run the flags "
        "describe, with Optuna's TPE sampler (seeded: the same command gives the same study). "
        "Each trial runs --seeds seeds (default 8) and scores transient plus final error; the "
        "first trial is the configuration as given.  Writes OUT/best.toml (for run --config), "
        "OUT/tune.json, OUT/report/ (figures and report.md) and each trial's run in "
        "OUT/trials/.  Needs pip install 'esn-fmu[tune]'.",
    )
    _add_run_arguments(p_tune, study=True)
    t = p_tune.add_argument_group("tune")
    t.add_argument(
        "--trials",
        type=int,
        help=f"budget: trials in the study, counting those before --resume (default "
        f"{_TUNE_TRIALS}, or none with --timeout)",
    )
    t.add_argument(
        "--timeout",
        type=float,
        metavar="SECONDS",
        help="budget: wall time of this call (a trial that has started finishes)",
    )
    t.add_argument(
        "--search",
        action="append",
        default=[],
        metavar="NAME[=LOW:HIGH]",
        help="a parameter to search, over its default range or LOW:HIGH (repeatable; default: "
        "all of k_p, k_d, alpha, forgetting_factor, leak_rate, spectral_radius and, for an FMU, "
        "step_factor, the sample period as a multiple of its own)",
    )
    t.add_argument(
        "--parallel-trials",
        type=int,
        default=1,
        metavar="N",
        help="run N trials at once, each in a worker process of its own (or on the Dask cluster "
        "of --scheduler / --dask-local); default 1: one after the other, each spreading its "
        "seeds over the workers",
    )
    t.add_argument(
        "--study-seed",
        type=int,
        default=0,
        help="seeds the sampler (default %(default)s)",
    )
    p_tune.set_defaults(func=_cmd_tune, chunk_size=None)

    p_inspect = sub.add_parser(
        "inspect",
        help="list an FMU's interfaces, inputs, outputs and parameters",
        description="Show an FMU's FMI version, interfaces and variables (causality, "
        "variability, type, start value, unit, min, max, nominal), and the actuator limits "
        "and scaling a run would use.",
    )
    p_inspect.add_argument("fmu", type=Path, help="the .fmu file")
    _config_arguments(
        p_inspect.add_argument_group(
            "what a run would use (as for run; --scaling identify runs its excitation)"
        ),
        "fmu.input",
        "fmu.output",
        "fmu.scaling",
        "fmu.input_min",
        "fmu.input_max",
        "fmu.step_size",
    )
    _add_reference_arguments(
        p_inspect.add_argument_group("the run's reference (what --scaling visited scales by)")
    )
    p_inspect.set_defaults(func=_cmd_inspect)

    p_export = sub.add_parser(
        "export-controller",
        help="write a trained (or fresh) controller as an FMU any FMI importer runs",
        description="Write one seed's controller as an FMI 2.0 or 3.0 co-simulation FMU: from a "
        "run's saved controller (--from RUN --seed S [--step K], the end of the run by default) "
        "or a fresh one drawn exactly as seed S of a study file would be (--config FILE --seed "
        "S).  Inputs y, y_ref and the reference's preview, outputs u, u_f, u_b, in the plant's "
        "units; compiled here with the system C compiler, sources inside (docs/export.md).",
    )
    source = p_export.add_mutually_exclusive_group(required=True)
    source.add_argument("--from", dest="run", help="the run whose saved controller to export")
    source.add_argument("--config", type=Path, help="a study file (TOML) to draw a fresh one from")
    p_export.add_argument("--seed", type=int, required=True, help="the seed whose controller")
    p_export.add_argument(
        "--step",
        type=int,
        help="with --from: after this many steps (saved with run --snapshot-every)",
    )
    p_export.add_argument(
        "--fmi", type=int, choices=(2, 3), default=3, help="the FMI version (default 3)"
    )
    p_export.add_argument(
        "--out", type=Path, default=Path("controller.fmu"), help="default controller.fmu"
    )
    p_export.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p_export.set_defaults(func=_cmd_export_controller)

    p_build = sub.add_parser(
        "build-fmus",
        help="build the paper's plants (and test plants) as FMI 1 / 2 / 3 FMUs",
        description="Compile plant_models/fmu/ into FMI 1.0 (co-simulation and model exchange "
        "files), 2.0 and 3.0 FMUs (cached; validated with fmpy.validation) and print their paths.",
    )
    p_build.add_argument(
        "--out", type=Path, default=None, help="write the .fmu files here instead of the cache"
    )
    p_build.add_argument("--force", action="store_true", help="rebuild even if cached")
    p_build.set_defaults(func=_cmd_build_fmus)

    p_scen = sub.add_parser(
        "scenarios",
        help="list the paper's experiments and their runs",
        description="List the named scenarios (the paper's figures) and the runs they need.",
    )
    p_scen.set_defaults(func=_cmd_scenarios)

    p_rep = sub.add_parser(
        "reproduce",
        help="run the paper's experiments, draw its figures, write the claims report",
        description="Run every scenario (or --only some), write each run's Parquet logs, draw "
        "the paper's figures and write results/report.md with a claims table.",
    )
    p_rep.add_argument(
        "--seeds", type=int, default=1000, help="seeds per run (default 1000, as in the paper)"
    )
    p_rep.add_argument(
        "--only",
        nargs="+",
        metavar="SCENARIO",
        help="only these scenarios (see 'esn-fmu scenarios')",
    )
    p_rep.add_argument(
        "--out",
        default="results",
        help="output directory (default results/), or object storage (s3://bucket/results, as "
        "run's "
        "--out; credentials and endpoint from the environment)",
    )
    p_rep.add_argument(
        "--overwrite", action="store_true", help="replace the results in a non-empty --out"
    )
    p_rep.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    p_rep.set_defaults(func=_cmd_reproduce)

    p_sweep = sub.add_parser(
        "sweep-priors",
        help="TESN over a grid of priors: distance to ESN+FB's inputs vs performance",
        description="Run TESN with priors f_sat(N(mean, std)) over a grid, measure each prior's "
        "distance to ESN+FB's applied inputs and TESN's performance, and report their Spearman "
        "rank correlation with a bootstrap interval, a heat map and a scatter plot.",
    )
    p_sweep.add_argument("--task", default="tracking", help="tracking (default) or step")
    p_sweep.add_argument("--seeds", type=int, default=100, help="seeds per prior (default 100)")
    p_sweep.add_argument(
        "--means", type=float, nargs="+", help="prior means (default 0.1 0.2 0.4 0.8 1.5 2.5)"
    )
    p_sweep.add_argument(
        "--stds", type=float, nargs="+", help="prior stds (default 0.05 0.1 0.2 0.4 0.8)"
    )
    p_sweep.add_argument(
        "--steps", type=int, help="closed-loop steps (default: the task's reproduction length)"
    )
    p_sweep.add_argument("--out", type=Path, required=True, help="output directory")
    p_sweep.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    p_sweep.add_argument("--quiet", action="store_true", help="no progress bar or progress lines")
    p_sweep.set_defaults(func=_cmd_sweep_priors)

    p_report = sub.add_parser(
        "report",
        help="redraw the figures and the claims report from existing runs",
        description="Rebuild statistics, figures, claims and report.md from the runs of an "
        "earlier 'esn-fmu reproduce', without simulating again.",
    )
    p_report.add_argument("--only", nargs="+", metavar="SCENARIO", help="only these scenarios")
    p_report.add_argument(
        "--out",
        default="results",
        help="the reproduce output directory, or its object storage URI (s3://bucket/results)",
    )
    p_report.set_defaults(func=_cmd_report)

    p_pub = sub.add_parser(
        "publish",
        help="copy a reproduction's report, claims and figures into docs/, update "
        "the README's claims block",
        description="Copy report.md, claims.json, the Discussion "
        "tables and every figure (never the Parquet logs) from --from to --to, and rewrite the "
        "README's generated claims block from the copied claims.json.",
    )
    p_pub.add_argument(
        "--from", dest="source", type=Path, default=Path("results"), help="the reproduce output"
    )
    p_pub.add_argument(
        "--to",
        type=Path,
        default=Path("docs/results"),
        help="where to publish (default docs/results)",
    )
    p_pub.add_argument(
        "--readme", type=Path, default=None, help="README whose claims block to regenerate"
    )
    p_pub.set_defaults(func=_cmd_publish)

    p_nb = sub.add_parser(
        "publish-notebooks",
        help="execute the notebooks at their default size into docs/notebooks",
        description="Run every notebook of notebooks/ from a fresh kernel at its default size and "
        "write the executed copies (outputs kept, run time stated) and an index to --out.",
    )
    p_nb.add_argument(
        "--out", type=Path, default=Path("docs/notebooks"), help="default docs/notebooks"
    )
    p_nb.set_defaults(func=_cmd_publish_notebooks)
    return parser


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so every ``finally`` runs: workers are ended,
    half-written parts and temporary files removed, the manifest marked incomplete, the lock
    released."""


def _on_signal(signum: int, frame: Any) -> None:
    import signal

    interrupt(signum, Terminated if signum == signal.SIGTERM else KeyboardInterrupt)


def raise_pending_signal() -> None:
    """Raise the interruption a signal asked for that native code swallowed (called at every
    progress report; :mod:`esn_fmu.interrupts`)."""
    raise_pending()


def _quiet_unraisable(unraisable: Any) -> None:
    """An interruption raised inside a callback of native code is not a traceback for the user;
    it stays pending."""
    if unraisable.exc_type is not None and issubclass(
        unraisable.exc_type, (KeyboardInterrupt, Terminated)
    ):
        return
    sys.__unraisablehook__(unraisable)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``esn-fmu`` console script; returns the exit code."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return _main(argv)
    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    previous_hook, sys.unraisablehook = sys.unraisablehook, _quiet_unraisable
    PENDING.clear()
    try:
        return _main(argv)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        sys.unraisablehook = previous_hook


_KEPT_ON_TERMINATION = {
    "run": "completed chunks are kept, --resume finishes the run",
    "tune": "finished trials are kept, --resume continues the study",
}
"""What an interrupted command keeps, and how it goes on."""


def _main(argv: Sequence[str] | None) -> int:
    _closed_streams_to_devnull()
    parser = make_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=[logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)],
        format="%(levelname)s %(name)s: %(message)s",
    )
    logging.getLogger("esn_fmu.compile").setLevel(
        logging.INFO
    )  # first-call compile time stays visible
    progress_logger.setLevel(
        logging.INFO
    )  # the lines that stand for a progress bar where there is no terminal
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return args.func(args)
    except (ConfigError, OutputError) as exc:
        print(f"esn-fmu: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except EsnFmuError as exc:
        print(f"esn-fmu: {args.command} failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("esn-fmu: interrupted", file=sys.stderr)
        return EXIT_FAILED
    except Terminated:
        kept = _KEPT_ON_TERMINATION.get(args.command)
        print(f"esn-fmu: terminated (SIGTERM){'; ' + kept if kept else ''}", file=sys.stderr)
        return 128 + 15
    except BrokenPipeError:  # output piped into a pager or head that closed early
        sys.stderr.close()
        return EXIT_OK
    except _StdoutFailed as failed:
        _stdout_to_devnull()  # the interpreter's last flush must not fail again
        print(
            "esn-fmu: error: cannot write to standard output "
            f"({failed.cause.strerror or failed.cause}); what "
            "the command wrote to files is complete",
            file=sys.stderr,
        )
        return EXIT_FAILED


class _StdoutFailed(Exception):
    """Standard output could not be written (a full disk, a closed descriptor): said on stderr,
    exit 1."""

    def __init__(self, cause: OSError) -> None:
        super().__init__(str(cause))
        self.cause = cause


def _say(text: object) -> None:
    """A command's result on standard output (an error writing it is :class:`_StdoutFailed`, not
    a traceback)."""
    try:
        print(text)
        sys.stdout.flush()
    except BrokenPipeError:
        raise
    except (OSError, ValueError) as exc:  # ValueError: stdout closed
        raise _StdoutFailed(exc if isinstance(exc, OSError) else OSError(str(exc))) from exc


def _stdout_to_devnull() -> None:
    import os

    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


def _closed_streams_to_devnull() -> None:
    """A standard stream the caller closed (``2>&-``) is ``None`` in Python: the command runs all
    the same, and what it would have said there is dropped."""
    import os

    for name in ("stdout", "stderr"):
        if getattr(sys, name) is None:
            setattr(sys, name, open(os.devnull, "w"))  # noqa: SIM115 - for the rest of the process


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""The command line's flags: the parser (a flag that takes one value refuses a second), the
value types, and the argument groups of a run (``run``, ``tune``; ``inspect`` takes some), each
config field's flag declared once in its own metadata (:func:`esn_fmu.config.config_flags`)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import Any

from ..config import (
    DEFAULT_SEED_START,
    DEFAULT_SEEDS,
    FmuPlantConfig,
    RunConfig,
    builtin_plant_spec,
    config_flags,
    mimo_plant_names,
)
from ..methods import METHODS, Method, MethodError
from ..plan import EXECUTORS, RunOptions
from ..references import Step
from ..simulation import ENGINES
from .output import EXIT_BAD_INPUT
from plant_models import builtin_plant_names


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


class Parser(argparse.ArgumentParser):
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


def method_name(text: str) -> str:
    """``--method``: a method's name or alias (any case), as its canonical name."""
    try:
        return Method.parse(text).value
    except MethodError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def step_level(text: str) -> float | tuple[float, ...]:
    """``--step-level``: a number, or one per output separated by commas."""
    try:
        values = tuple(float(part) for part in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: a number, or one per output separated by commas (14,11)"
        ) from None
    return values[0] if len(values) == 1 else values


def pairing(text: str) -> list[int]:
    """``--pairing``: the output index of each input, separated by commas."""
    try:
        return [int(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: the output index of each input, separated by commas (1,0)"
        ) from None


def gain_matrix(text: str) -> list[list[float]]:
    """``--gain-p 1,1;1,-1``: a gain matrix, its rows (one per input) separated by ``;``, a row's
    gains (one per output) by commas."""
    try:
        return [[float(part) for part in row.split(",")] for row in text.split(";")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: a row of gains per input, the rows separated by ';' and a row's gains "
            "(one per output) by commas, e.g. '1,1;1,-1'"
        ) from None


def add_reference_arguments(g: Any) -> None:
    """The reference a run follows and its length (``run``, ``tune``; ``inspect`` shows what
    the same flags would scale by)."""
    g.add_argument(
        "--reference",
        help="step, tracking, or a CSV / Parquet file of samples "
        f"(default {default_of('reference.name')})",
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
        type=step_level,
        help=f"height of the step reference (default {Step().level}); for a plant with several "
        "outputs one per output, in their order: --step-level 14,11",
    )
    config_arguments(g, "steps")


def add_store_arguments(o: Any) -> None:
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


def add_run_arguments(p: argparse.ArgumentParser, *, study: bool = False) -> None:
    """The flags of a run (``study``: of ``tune``'s trials, whose output is a local study
    directory: no continuation, object store or lock flags)."""
    g = p.add_argument_group("what to run")
    g.add_argument(
        "--config", type=Path, help="TOML file with the run settings; flags given here override it"
    )
    config_arguments(g, "method")
    g.add_argument(
        "--plant",
        help=f"built-in plant: {', '.join(builtin_plant_names())} (default "
        f"{default_of('plant.name')}); with several inputs and outputs: "
        f"{', '.join(mimo_plant_names())} (docs/mimo.md)",
    )
    g.add_argument(
        "--switch-step",
        type=int,
        help="switching plant: first step with Nonlinear 2 "
        f"(default {builtin_plant_spec('switching').switch_step})",
    )
    add_reference_arguments(g)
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
    config_arguments(h, "controller")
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
    config_arguments(f, "fmu")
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
        add_store_arguments(o)
    o.add_argument("--overwrite", action="store_true", help="replace an existing run directory")
    o.add_argument(
        "--chunk-size",
        type=int,
        default=option_of("chunk_size"),
        help=f"seeds per Parquet part (run: default {option_of('chunk_size')}; tune: a trial's "
        "seeds spread over the workers)",
    )
    o.add_argument(
        "--engine",
        choices=ENGINES,
        default=option_of("engine"),
        help="fused compiled kernel (built-in plants) or the general stepper (default "
        f"{option_of('engine')})",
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
        default=option_of("executor"),
        help="where chunks run: this process, or a fresh worker process per chunk (--workers at a "
        "time); auto: in-process for built-in plants, worker processes for every FMU run "
        f"(default {option_of('executor')})",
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


def option_of(name: str) -> Any:
    """The default of a run's execution option (:class:`esn_fmu.plan.RunOptions`), what its
    flag's help says."""
    return {f.name: f.default for f in dataclasses.fields(RunOptions)}[name]


def config_arguments(group: Any, *prefixes: str) -> None:
    """Add the flags of the config fields at each of ``prefixes`` or under it (``"controller"``:
    the controller's and its prior's), as the fields' metadata declares them: the flag, the help,
    the kind of value, the default the help states (the field's own)."""
    kinds: dict[str, dict[str, Any]] = {
        "text": {},
        "int": {"type": int},
        "float": {"type": float},
        "path": {"type": Path},
        "names": {"action": "append", "default": None, "metavar": "NAME"},
        "matrix": {"type": gain_matrix, "metavar": "ROWS"},
        "pairing": {"type": pairing},
        "method": {
            "type": method_name,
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


def flag_of(path: str) -> str:
    """The command-line flag that sets the config field at ``path`` (``controller.k_p`` ->
    ``--kp``; a bare field name is looked up under ``controller.`` and ``fmu.`` too), from
    :data:`_FLAG_PATHS`, the one table of them."""
    candidates = (path, f"controller.{path}", f"fmu.{path}")
    for dest, field in _FLAG_PATHS.items():
        if field in candidates:
            return "--" + dest.replace("_", "-")
    raise KeyError(f"no flag sets {path!r}")


def default_of(path: str) -> Any:
    """The default of the config field at a study file's dotted ``path`` (what a flag's help
    says), from the configs themselves, never restated."""
    head, _, rest = path.partition(".")
    if head == "fmu":
        return {f.name: f for f in dataclasses.fields(FmuPlantConfig)}[rest].default
    value: Any = RunConfig()
    for part in path.split("."):
        value = getattr(value, part)
    return value

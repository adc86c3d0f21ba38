"""The ``esn-fmu`` command line.

Exit codes: 0 success, 1 the run failed, 2 bad input (nothing is written).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import sys
from pathlib import Path
from typing import Any, Sequence

from tqdm.auto import tqdm

from ._version import __version__
from .config import RunConfig, read_toml
from .errors import ConfigError, EsnFmuError, OutputError
from .preflight import check_seed_count
from .references import TRACKING, ArrayReference, Step, reference_from_dict, reference_names
from plant_models import builtin_plant_names

logger = logging.getLogger("esn_fmu")

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own exit code for usage errors is 2 too
        self.print_usage(sys.stderr)
        self.exit(EXIT_BAD_INPUT, f"esn-fmu: error: {message}\n")


def _add_run_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("what to run")
    g.add_argument("--config", type=Path, help="TOML file with the run settings; flags given here override it")
    g.add_argument("--method", help="esn+fb, esn, tesn or fb (default esn+fb)")
    g.add_argument("--plant", help=f"built-in plant: {', '.join(builtin_plant_names())} (default nonlinear1)")
    g.add_argument("--switch-step", type=int, help="switching plant: first step with Nonlinear 2 (default 2000)")
    g.add_argument("--reference", help="step, tracking, or a CSV / Parquet file of samples (default tracking)")
    g.add_argument("--reference-column", help="column of the reference file to use")
    g.add_argument("--step-level", type=float, help="height of the step reference (default 1.0)")
    g.add_argument("--steps", type=int, help="closed-loop steps (default 10000)")
    g.add_argument("--seeds", type=int, help="number of seeds, run as seed-start .. seed-start+N-1 (default 100)")
    g.add_argument("--seed-start", type=int, default=None, help="first seed (default 0)")
    h = p.add_argument_group("controller (defaults: the paper's section 3.1)")
    h.add_argument("--alpha", help="RLS alpha: a number or a distribution such as '10**U(-1,1)'")
    h.add_argument("--forgetting-factor", help="RLS lambda: a number or e.g. '1-10**U(-4,-2)'")
    h.add_argument("--kp", help="P gain K_P: a number or e.g. 'U(0,0.01)'")
    h.add_argument("--kd", help="D gain K_D: a number or e.g. 'U(0,1e-4)'")
    h.add_argument("--reservoir-size", type=int, help="r (default 50)")
    h.add_argument("--tap-size", type=int, help="delta (default 5)")
    h.add_argument("--spectral-radius", type=float, help="default 0.8")
    h.add_argument("--leak-rate", type=float, help="gamma (default 0.8)")
    h.add_argument("--noise-std", type=float, help="sensor noise std (default 0.01)")
    h.add_argument("--prior-mean", type=float, help="TESN prior input mean (default 1.0)")
    h.add_argument("--prior-std", type=float, help="TESN prior input std (default 0.3)")
    h.add_argument("--prior-steps", type=int, help="TESN prior length (default 100)")
    f = p.add_argument_group("FMU plant (instead of --plant)")
    f.add_argument("--fmu", type=Path, help="an FMI 1.0 / 2.0 / 3.0 FMU to control (see 'esn-fmu inspect')")
    f.add_argument("--input", default=None, help="FMU variable that receives u_bar (default u; FMI 3 elements as u[0])")
    f.add_argument("--output", default=None, help="FMU variable read as y (default y)")
    f.add_argument("--step-size", type=float,
                   help="communication step h (default: the FMU's DefaultExperiment step size)")
    f.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="set a parameter or start value before initialisation, typed from the FMU: numbers, "
                        "true/false, enumeration items, strings (repeatable; arrays as a,b,c)")
    f.add_argument("--record", nargs="+", action="extend", default=[], metavar="NAME",
                   help="more FMU variables to log every step, as extra Parquet columns named after them")
    f.add_argument("--tolerance", type=float, help="relative tolerance of the model-exchange solver (default 1e-8)")
    f.add_argument("--max-step", type=float, help="largest model-exchange solver step (default: the step size)")
    f.add_argument("--interface", choices=("auto", "cs", "me"), default=None,
                   help="co-simulation, model exchange (fmpy's CVode), or auto (default)")
    f.add_argument("--output-scale", type=float, help="y = scale * y_fmu + offset (default 1)")
    f.add_argument("--output-offset", type=float, help="(default 0)")
    f.add_argument("--input-scale", type=float, help="u_fmu = scale * u_bar + offset (default 1)")
    f.add_argument("--input-offset", type=float, help="(default 0)")
    o = p.add_argument_group("output")
    o.add_argument("--out", type=Path, required=True, help="new run directory (Parquet dataset)")
    o.add_argument("--overwrite", action="store_true", help="replace an existing run directory")
    o.add_argument("--chunk-size", type=int, default=250, help="seeds per Parquet part (default 250)")
    o.add_argument("--engine", choices=("auto", "fused", "stepper"), default="auto",
                   help="fused compiled kernel (built-in plants) or the general stepper")
    o.add_argument("--quiet", action="store_true", help="no progress bar")
    o.add_argument("--resume", action="store_true",
                   help="finish an interrupted run in --out: run only the chunks not recorded as complete")
    x = p.add_argument_group("execution")
    x.add_argument("--executor", choices=("auto", "inprocess", "processes"), default="auto",
                   help="where chunks run: this process, local worker processes, or auto (default: in-process; "
                   "isolated processes for FMU runs of several chunks)")
    x.add_argument("--workers", type=int, help="worker processes (default: the number of cores)")
    x.add_argument("--scheduler", help="run chunks on a Dask distributed cluster at this address (tcp://host:8786)")
    x.add_argument("--dask-local", type=int, metavar="N", help="start a local Dask cluster of N worker processes")
    iso = x.add_mutually_exclusive_group()
    iso.add_argument("--isolate", dest="isolate", action="store_true", default=None,
                     help="run every chunk in a process of its own: a crashing FMU fails only its chunk")
    iso.add_argument("--no-isolate", dest="isolate", action="store_false",
                     help="never isolate (faster start-up; a crashing FMU ends the whole run)")


_CONTROLLER_FLAGS = {
    "alpha": "alpha", "forgetting_factor": "forgetting_factor", "kp": "k_p", "kd": "k_d",
    "reservoir_size": "reservoir_size", "tap_size": "tap_size", "spectral_radius": "spectral_radius",
    "leak_rate": "leak_rate", "noise_std": "noise_std",
}


def build_run_config(args: argparse.Namespace) -> tuple[RunConfig, list[int]]:
    """Merge the TOML file (if any) and the flags into a validated config and a seed list."""
    data: dict[str, Any] = read_toml(args.config) if args.config is not None else {}
    args._fmu_table = data.pop("fmu", None)
    seeds_spec = data.pop("seeds", None)
    seed_start = data.pop("seed_start", 0)
    controller = dict(data.pop("controller", {}))
    for flag, field_name in _CONTROLLER_FLAGS.items():
        value = getattr(args, flag)
        if value is not None:
            controller[field_name] = value
    prior = dict(controller.get("prior", {}))
    for flag, field_name in (("prior_mean", "mean"), ("prior_std", "std"), ("prior_steps", "steps")):
        value = getattr(args, flag)
        if value is not None:
            prior[field_name] = value
    if prior:
        controller["prior"] = prior
    if args.method is not None:
        data["method"] = args.method
    if args.steps is not None:
        data["steps"] = args.steps
    if args.plant is not None or args.switch_step is not None:
        plant = dict(data.get("plant", {"name": "nonlinear1"}))
        if args.plant is not None:
            plant = {"name": args.plant}
        if args.switch_step is not None:
            plant["switch_step"] = args.switch_step
        data["plant"] = plant
    reference = _reference_from_args(args, data.pop("reference", None))
    data["controller"] = controller
    config = RunConfig.from_dict(data)
    if reference is not None:
        config = RunConfig(method=config.method, plant=config.plant, reference=reference,
                           controller=config.controller, steps=config.steps)
    n = args.seeds if args.seeds is not None else seeds_spec
    start = args.seed_start if args.seed_start is not None else seed_start
    if isinstance(n, list):
        seeds = list(n)  # kinds checked by read_toml, values by validate_seeds
    else:
        n = 100 if n is None else n
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ConfigError(f"seeds={n!r}: must be an integer >= 1 (or a list of seeds in the config file)")
        if not isinstance(start, int) or isinstance(start, bool) or not 0 <= start < 2**63 - n:
            raise ConfigError(f"seed start={start!r}: must be an integer >= 0 with seed start + seeds < 2**63")
        check_seed_count(n)
        seeds = list(range(start, start + n))
    return config, seeds


def _reference_from_args(args: argparse.Namespace, table: dict[str, Any] | None):
    if args.reference is None:
        if table is None:
            return Step(level=args.step_level) if args.step_level is not None else None
        if args.step_level is not None:
            table = {**table, "level": args.step_level}
        return reference_from_dict(table)
    name = args.reference
    if args.reference_column is not None and name in ("step", "tracking"):
        raise ConfigError(f"--reference-column applies to a CSV / Parquet reference, not --reference {name}")
    if name == "step":
        return Step(level=1.0 if args.step_level is None else args.step_level)
    if args.step_level is not None:
        raise ConfigError("--step-level applies to --reference step only")
    if name == "tracking":
        return TRACKING
    path = Path(name)
    if path.suffix.lower() in {".csv", ".parquet", ".pq"} or path.exists():
        return ArrayReference.from_file(path, column=args.reference_column)
    raise ConfigError(f"unknown reference {name!r}: choose one of {', '.join(reference_names())} or a CSV / Parquet file")


def _parse_params(items: Sequence[str]) -> dict[str, Any]:
    params: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep or not name.strip():
            raise ConfigError(f"--param {item!r}: expected NAME=VALUE (arrays as NAME=a,b,c)")
        values = [x.strip() for x in text.split(",")]  # typed later, from the FMU's model description
        params[name.strip()] = values[0] if len(values) == 1 else tuple(values)
    return params


def build_fmu_config(args: argparse.Namespace, table: dict[str, Any] | None = None):
    """The FMU plant of a run from ``--fmu`` and its flags (or the TOML ``[fmu]`` table), or ``None``."""
    from .fmu import FmuPlantConfig

    data = dict(table or {})
    if args.fmu is not None:
        data["path"] = args.fmu
    fmu_flags = {"input": args.input, "output": args.output, "step_size": args.step_size,
                 "interface": args.interface, "output_scale": args.output_scale,
                 "output_offset": args.output_offset, "input_scale": args.input_scale,
                 "input_offset": args.input_offset, "tolerance": args.tolerance, "max_step": args.max_step}
    if "path" not in data:
        given = [f"--{k.replace('_', '-')}" for k, v in fmu_flags.items() if v is not None] + (
            ["--param"] if args.param else []) + (["--record"] if args.record else [])
        if given:
            raise ConfigError(f"{', '.join(given)} need --fmu")
        return None
    data.update({k: v for k, v in fmu_flags.items() if v is not None})
    params = dict(data.pop("parameters", {}) or {})
    params.update(_parse_params(args.param))
    if args.record:
        data["record"] = [*(data.get("record") or []), *args.record]
    return FmuPlantConfig.from_dict({**data, "path": Path(data["path"]), "parameters": params})


def _cmd_run(args: argparse.Namespace) -> int:
    from .runner import run

    config, seeds = build_run_config(args)
    fmu = build_fmu_config(args, getattr(args, "_fmu_table", None))
    if fmu is not None and args.plant is not None:
        raise ConfigError("--plant and --fmu exclude each other")
    total = len(seeds) * config.steps
    if args.scheduler is not None and args.dask_local is not None:
        raise ConfigError("--scheduler and --dask-local exclude each other")
    with _executor(args) as executor, tqdm(total=total, unit="seed-step", unit_scale=True,
                                           disable=args.quiet or None, desc=f"{config.method.value} x {len(seeds)} seeds",
                                           file=sys.stderr) as bar:
        summary = run(config, seeds, args.out, overwrite=args.overwrite, resume=args.resume,
                      chunk_size=args.chunk_size, engine=args.engine, progress=bar.update, fmu=fmu,
                      executor=executor, workers=args.workers, isolate=args.isolate)
    print(summary.line(config, plant=None if fmu is None else fmu.path.name))
    return EXIT_OK


@contextlib.contextmanager
def _executor(args: argparse.Namespace):
    """The executor named by --executor, or a Dask client's for --scheduler / --dask-local."""
    if args.scheduler is None and args.dask_local is None:
        yield args.executor
        return
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise ConfigError("--scheduler / --dask-local need dask.distributed: pip install 'esn-fmu[dask]'") from exc
    if args.verbose == 0:  # distributed logs every start and stop at INFO
        for name in ("distributed", "distributed.scheduler", "distributed.nanny", "distributed.worker",
                     "distributed.core", "distributed.http.proxy"):
            logging.getLogger(name).setLevel(logging.WARNING)
    if args.dask_local is not None:
        if args.dask_local < 1:
            raise ConfigError(f"--dask-local={args.dask_local}: must be >= 1")
        cluster = LocalCluster(n_workers=args.dask_local, threads_per_worker=1, processes=True,
                               dashboard_address=None)
        client = Client(cluster)
    else:
        cluster = None
        try:
            client = Client(args.scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError) as exc:
            raise ConfigError(f"--scheduler {args.scheduler!r}: cannot connect ({exc})") from exc
    try:
        yield client.get_executor()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _cmd_inspect(args: argparse.Namespace) -> int:
    from .fmu import describe_fmu

    print(describe_fmu(args.fmu))
    return EXIT_OK


def _cmd_build_fmus(args: argparse.Namespace) -> int:
    from fmpy.validation import validate_fmu

    from plant_models.fmus import FmuBuildError, build_fmu, cache_dir, variants

    where = args.out if args.out is not None else cache_dir()
    if where.exists() and not where.is_dir():
        raise OutputError(f"cannot build FMUs into {str(where)!r}: it is a file, not a directory"
                          + ("" if args.out is not None else " (check ESN_FMU_CACHE)"))
    for name, version, interface in variants():
        try:
            path = build_fmu(name, version, interface=interface, out=args.out, force=args.force)
        except FmuBuildError as exc:
            raise EsnFmuError(str(exc)) from None
        except OSError as exc:
            raise OutputError(f"cannot build FMUs into {str(where)!r}: {exc.strerror or exc}"
                              + ("" if args.out is not None else " (the cache; set ESN_FMU_CACHE elsewhere)")) from None
        problems = validate_fmu(str(path))
        if problems:
            raise EsnFmuError(f"{path} does not validate: {'; '.join(problems)}")
        print(path)
    return EXIT_OK


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from analysis.scenarios import RUNS, SCENARIOS

    for scenario in SCENARIOS.values():
        print(f"{scenario.name:26s} {scenario.figure}: {scenario.caption}")
        for label, run_id in scenario.runs:
            cfg = RUNS[run_id]
            c = cfg.controller
            extras = [f"{n}={getattr(c, n)}" for n in c.random_hyperparameters]
            if cfg.method.value == "tesn":
                extras.append(f"prior=N({c.prior.mean}, {c.prior.std})")
            print(f"    {label:22s} {run_id:28s} {cfg.method.value:7s} {cfg.plant.name:11s} "
                  f"{cfg.reference.name:9s} {cfg.steps:6d} steps {' '.join(extras)}")
    return EXIT_OK


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from analysis.report import reproduce
    from analysis.scenarios import RUNS, runs_for

    if args.seeds < 1:
        raise ConfigError(f"--seeds={args.seeds}: must be >= 1")
    run_ids = runs_for(args.only)
    total = sum(RUNS[r].steps for r in run_ids) * args.seeds
    with tqdm(total=total, unit="seed-step", unit_scale=True, disable=args.quiet or None, file=sys.stderr) as bar:
        result = reproduce(args.out, seeds=args.seeds, only=args.only, overwrite=args.overwrite,
                           progress=bar.update, on_run=lambda run_id, n: bar.set_description(run_id))
    print(f"{len(run_ids)} runs x {args.seeds} seeds in {result.timings['total_s']:.0f} s: "
          f"{_claims_line(result)} -> {result.out / 'report.md'}")
    return EXIT_OK


def _claims_line(result) -> str:
    from analysis.report import verdict_counts

    c = verdict_counts(result.verdicts)
    return (f"{len(result.verdicts)} claims: {c['holds']} hold, {c['fails']} fail, {c['inconclusive']} inconclusive"
            + (f", {c['not run']} not run" if c["not run"] else ""))


def _cmd_publish(args: argparse.Namespace) -> int:
    from analysis.publish import publish

    written = publish(args.source, args.to, readme=args.readme)
    print(f"published {len(written)} files from {args.source} to {args.to}"
          + (f"; updated the claims block of {args.readme}" if args.readme else ""))
    return EXIT_OK


def _cmd_report(args: argparse.Namespace) -> int:
    from analysis.report import build_report

    result = build_report(args.out, only=args.only)
    print(f"{len(result.stats)} runs: {_claims_line(result)} -> {result.out / 'report.md'}")
    return EXIT_OK


def _cmd_sweep_priors(args: argparse.Namespace) -> int:
    from analysis.sweep import DEFAULT_MEANS, DEFAULT_STDS, sweep_priors
    from analysis.scenarios import RUNS, TASK_RUNS

    if args.task not in TASK_RUNS:
        raise ConfigError(f"--task {args.task!r}: choose one of {', '.join(TASK_RUNS)}")
    means = args.means or list(DEFAULT_MEANS)
    stds = args.stds or list(DEFAULT_STDS)
    steps = args.steps or RUNS[TASK_RUNS[args.task]].steps
    total = (len(means) * len(stds) + 1) * args.seeds * steps
    with tqdm(total=total, unit="seed-step", unit_scale=True, disable=args.quiet or None, file=sys.stderr) as bar:
        result = sweep_priors(args.out, task=args.task, seeds=args.seeds, means=means, stds=stds, steps=args.steps,
                              overwrite=args.overwrite, progress=bar.update,
                              on_run=lambda run_id, n: bar.set_description(run_id))
    row = result.correlations.query("distance == 'wasserstein' and performance == 'initial_mae'").iloc[0]
    print(f"{len(result.table)} priors x {args.seeds} seeds: Spearman rho(W1 distance, initial MAE) = {row.rho:.3f} "
          f"[{row.ci_low:.3f}, {row.ci_high:.3f}] -> {result.out / 'sweep.md'}")
    return EXIT_OK


def make_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="esn-fmu",
        description="Online-learning ESN control with P-D feedback adjustments (ESN+FB, ESN, TESN, FB), "
        "on the paper's built-in plants or any FMU.",
    )
    parser.add_argument("--version", action="version", version=f"esn-fmu {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    p_run = sub.add_parser("run", help="run one method for many seeds and write Parquet logs",
                           description="Run one method on a plant for many seeds; write a Parquet dataset.")
    _add_run_arguments(p_run)
    p_run.set_defaults(func=_cmd_run)

    p_inspect = sub.add_parser("inspect", help="list an FMU's interfaces, inputs, outputs and parameters",
                               description="Show an FMU's FMI version, interfaces and variables (causality, "
                               "variability, type, start value).")
    p_inspect.add_argument("fmu", type=Path, help="the .fmu file")
    p_inspect.set_defaults(func=_cmd_inspect)

    p_build = sub.add_parser("build-fmus", help="build the paper's plants (and test plants) as FMI 1 / 2 / 3 FMUs",
                             description="Compile plant_models/fmu/ into FMI 1.0 (co-simulation and model exchange "
                             "files), 2.0 and 3.0 FMUs (cached; validated with fmpy.validation) and print their paths.")
    p_build.add_argument("--out", type=Path, default=None, help="write the .fmu files here instead of the cache")
    p_build.add_argument("--force", action="store_true", help="rebuild even if cached")
    p_build.set_defaults(func=_cmd_build_fmus)

    p_scen = sub.add_parser("scenarios", help="list the paper's experiments and their runs",
                            description="List the named scenarios (the paper's figures) and the runs they need.")
    p_scen.set_defaults(func=_cmd_scenarios)

    p_rep = sub.add_parser("reproduce", help="run the paper's experiments, draw its figures, write the claims report",
                           description="Run every scenario (or --only some), write each run's Parquet logs, draw "
                           "the paper's figures and write results/report.md with a claims table.")
    p_rep.add_argument("--seeds", type=int, default=1000, help="seeds per run (default 1000, as in the paper)")
    p_rep.add_argument("--only", nargs="+", metavar="SCENARIO", help="only these scenarios (see 'esn-fmu scenarios')")
    p_rep.add_argument("--out", type=Path, default=Path("results"), help="output directory (default results/)")
    p_rep.add_argument("--overwrite", action="store_true", help="replace the results in a non-empty --out")
    p_rep.add_argument("--quiet", action="store_true", help="no progress bar")
    p_rep.set_defaults(func=_cmd_reproduce)

    p_sweep = sub.add_parser("sweep-priors", help="TESN over a grid of priors: distance to ESN+FB's inputs vs performance",
                             description="Run TESN with priors f_sat(N(mean, std)) over a grid, measure each prior's "
                             "distance to ESN+FB's applied inputs and TESN's performance, and report their Spearman "
                             "rank correlation with a bootstrap interval, a heat map and a scatter plot.")
    p_sweep.add_argument("--task", default="tracking", help="tracking (default) or step")
    p_sweep.add_argument("--seeds", type=int, default=100, help="seeds per prior (default 100)")
    p_sweep.add_argument("--means", type=float, nargs="+", help="prior means (default 0.1 0.2 0.4 0.8 1.5 2.5)")
    p_sweep.add_argument("--stds", type=float, nargs="+", help="prior stds (default 0.05 0.1 0.2 0.4 0.8)")
    p_sweep.add_argument("--steps", type=int, help="closed-loop steps (default: the task's reproduction length)")
    p_sweep.add_argument("--out", type=Path, required=True, help="output directory")
    p_sweep.add_argument("--overwrite", action="store_true", help="replace a non-empty --out")
    p_sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    p_sweep.set_defaults(func=_cmd_sweep_priors)

    p_report = sub.add_parser("report", help="redraw the figures and the claims report from existing runs",
                              description="Rebuild statistics, figures, claims and report.md from the runs of an "
                              "earlier 'esn-fmu reproduce', without simulating again.")
    p_report.add_argument("--only", nargs="+", metavar="SCENARIO", help="only these scenarios")
    p_report.add_argument("--out", type=Path, default=Path("results"), help="the reproduce output directory")
    p_report.set_defaults(func=_cmd_report)

    p_pub = sub.add_parser("publish", help="copy a reproduction's report, claims and figures into docs/, update "
                           "the README's claims block", description="Copy report.md, claims.json, the Discussion "
                           "tables and every figure (never the Parquet logs) from --from to --to, and rewrite the "
                           "README's generated claims block from the copied claims.json.")
    p_pub.add_argument("--from", dest="source", type=Path, default=Path("results"), help="the reproduce output")
    p_pub.add_argument("--to", type=Path, default=Path("docs/results"), help="where to publish (default docs/results)")
    p_pub.add_argument("--readme", type=Path, default=None, help="README whose claims block to regenerate")
    p_pub.set_defaults(func=_cmd_publish)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``esn-fmu`` console script; returns the exit code."""
    parser = make_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=[logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)],
                        format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("esn_fmu.compile").setLevel(logging.INFO)  # first-call compile time stays visible
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return args.func(args)
    except (ConfigError, OutputError) as exc:
        print(f"esn-fmu: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except EsnFmuError as exc:
        print(f"esn-fmu: run failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("esn-fmu: interrupted", file=sys.stderr)
        return EXIT_FAILED
    except BrokenPipeError:  # output piped into a pager or head that closed early
        sys.stderr.close()
        return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""``esn-fmu tune``: search the controller's hyperparameters for a plant and a task, then draw
the study's report."""

from __future__ import annotations

import argparse
from typing import Any, Sequence

from esn_fmu.cli.flags import add_run_arguments
from esn_fmu.cli.options import build_run_config, executor_of
from esn_fmu.cli.output import EXIT_OK, ProgressDisplay, progress_logger, say
from esn_fmu.config import read_toml, split_study
from esn_fmu.errors import ConfigError
from esn_fmu.tuning import DEFAULT_TRIAL_SEEDS, tune

from ..tune_report import write_report


TUNE_TRIALS = 60
"""tune's default budget (trials), when neither --trials nor --timeout is given."""


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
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
    add_run_arguments(p_tune, study=True)
    t = p_tune.add_argument_group("tune")
    t.add_argument(
        "--trials",
        type=int,
        help=f"budget: trials in the study, counting those before --resume (default "
        f"{TUNE_TRIALS}, or none with --timeout)",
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
    p_tune.set_defaults(func=main, chunk_size=None)


def parse_search(items: Sequence[str]) -> dict[str, tuple[float, float] | None] | None:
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


def main(args: argparse.Namespace) -> int:
    if args.config is not None and split_study(read_toml(args.config))[3]:
        raise ConfigError(
            f"{args.config}: [storage_options] does not apply to tune (a study is a local "
            "directory)"
        )
    search = parse_search(args.search)
    config, seeds = build_run_config(args, default_seeds=DEFAULT_TRIAL_SEEDS, study_seeds=False)
    trials = args.trials
    if trials is None and args.timeout is None:
        trials = TUNE_TRIALS
    total = (trials or 0) * len(seeds) * config.steps
    with (
        executor_of(args) as executor,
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
    report = write_report(result.out)
    say(result.line())
    say(f"report: {report / 'report.md'}")
    return EXIT_OK

"""``esn-fmu run``: one method on a plant for many seeds, written as a Parquet dataset."""

from __future__ import annotations

import argparse
from typing import Any

from ..runner import run
from ..storage import locate
from .flags import add_run_arguments
from .options import build_run_config, executor_of, storage_options_from_args
from .output import EXIT_OK, ProgressDisplay, logger, say


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
    p_run = sub.add_parser(
        "run",
        help="run one method for many seeds and write Parquet logs",
        description="Run one method on a plant for many seeds; write a Parquet dataset.",
    )
    add_run_arguments(p_run)
    p_run.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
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
        executor_of(args) as executor,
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
    say(summary.line(config))
    return EXIT_OK

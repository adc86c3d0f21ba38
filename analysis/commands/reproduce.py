"""``esn-fmu reproduce``: the paper's experiments, figures and claims report."""

from __future__ import annotations

import argparse
from typing import Any

import itertools

from esn_fmu.cli.output import EXIT_OK, ProgressDisplay, say
from esn_fmu.errors import ConfigError

from ..report import reproduce
from ..scenarios import RUNS, runs_for
from .common import claims_line, headless, report_md


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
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
    p_rep.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    headless()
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
    say(
        f"{len(run_ids)} runs x {args.seeds} seeds in {result.timings['total_s']:.0f} s: "
        f"{claims_line(result)} -> {report_md(result)}"
    )
    return EXIT_OK

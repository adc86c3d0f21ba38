"""``esn-fmu sweep-priors``: TESN over a grid of priors against ESN+FB's applied inputs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from esn_fmu.cli.output import EXIT_OK, ProgressDisplay, say
from esn_fmu.errors import ConfigError

from ..scenarios import RUNS, TASK_RUNS
from ..sweep import DEFAULT_MEANS, DEFAULT_STDS, sweep_priors
from .common import headless


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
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
    p_sweep.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    headless()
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
    say(
        f"{len(result.table)} priors x {args.seeds} seeds: Spearman rho(W1 distance, initial MAE) "
        f"= {row.rho:.3f} "
        f"[{row.ci_low:.3f}, {row.ci_high:.3f}] -> {result.out / 'sweep.md'}"
    )
    return EXIT_OK

"""``esn-fmu scenarios``: the paper's experiments and the runs each needs."""

from __future__ import annotations

import argparse
from typing import Any

from esn_fmu.cli.output import EXIT_OK, say

from ..scenarios import RUNS, SCENARIOS


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
    p_scen = sub.add_parser(
        "scenarios",
        help="list the paper's experiments and their runs",
        description="List the named scenarios (the paper's figures) and the runs they need.",
    )
    p_scen.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    for scenario in SCENARIOS.values():
        say(f"{scenario.name:26s} {scenario.figure}: {scenario.caption}")
        for label, run_id in scenario.runs:
            cfg = RUNS[run_id]
            c = cfg.controller
            extras = [f"{n}={getattr(c, n)}" for n in c.random_hyperparameters]
            if cfg.method.spec.prior_phase:
                extras.append(f"prior=N({c.prior.mean}, {c.prior.std})")
            say(
                f"    {label:22s} {run_id:28s} {cfg.method.value:7s} {cfg.plant.name:11s} "
                f"{cfg.reference.name:9s} {cfg.steps:6d} steps {' '.join(extras)}"
            )
    return EXIT_OK

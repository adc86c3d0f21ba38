"""``esn-fmu report``: the figures and the claims report again, from a reproduction's runs."""

from __future__ import annotations

import argparse
from typing import Any

from esn_fmu.cli.output import EXIT_OK, say

from ..report import build_report
from .common import claims_line, headless, report_md


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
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
    p_report.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    headless()
    result = build_report(args.out, only=args.only)
    say(f"{len(result.stats)} runs: {claims_line(result)} -> {report_md(result)}")
    return EXIT_OK

"""``esn-fmu publish``: a reproduction's report, claims and figures into docs/."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from esn_fmu.cli.output import EXIT_OK, say

from ..publish import publish


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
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
    p_pub.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    written = publish(args.source, args.to, readme=args.readme)
    say(
        f"published {len(written)} files from {args.source} to {args.to}"
        + (f"; updated the claims block of {args.readme}" if args.readme else "")
    )
    return EXIT_OK

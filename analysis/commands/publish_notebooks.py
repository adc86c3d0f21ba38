"""``esn-fmu publish-notebooks``: the notebooks executed at their default size into docs/."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from esn_fmu.cli.output import EXIT_OK, say

from ..notebooks import publish_notebooks


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
    p_nb = sub.add_parser(
        "publish-notebooks",
        help="execute the notebooks at their default size into docs/notebooks",
        description="Run every notebook of notebooks/ from a fresh kernel at its default size and "
        "write the executed copies (outputs kept, run time stated) and an index to --out.",
    )
    p_nb.add_argument(
        "--out", type=Path, default=Path("docs/notebooks"), help="default docs/notebooks"
    )
    p_nb.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    times = publish_notebooks(args.out)
    say(
        f"executed {len(times)} notebooks into {args.out}: "
        + ", ".join(f"{name} {seconds:.0f} s" for name, seconds in times.items())
    )
    return EXIT_OK

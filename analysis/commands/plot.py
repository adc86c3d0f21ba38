"""``esn-fmu plot RUN``: any run drawn (its seeds' band of y against the reference, and u)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from esn_fmu.cli.output import EXIT_OK, say
from esn_fmu.errors import ConfigError

from ..figures import plot_run


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
    p = sub.add_parser(
        "plot",
        help="draw a run: its seeds' band of y against the reference, and the input",
        description="Draw the run in RUN (a directory or URI): a row per output, the seeds' mean "
        "and band (± std) against the reference, and a row per input, the applied input, in the "
        "plant's units; every step of every seed. As FMPy's simulate --show-plot, for a run.",
    )
    p.add_argument("run", help="the run directory (a path or URI)")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the PNG to write (default: plot.png in the current directory)",
    )
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    out = args.out or Path("plot.png")
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out {out}: plot writes a PNG (a name ending in .png)")
    if out.exists() and not args.overwrite:
        raise ConfigError(f"{out} already exists; pass --overwrite to replace it")
    written = plot_run(args.run, out)
    say(f"wrote {written}")
    return EXIT_OK

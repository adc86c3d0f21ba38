"""``esn-fmu export-controller``: one seed's controller as an FMI 2.0 or 3.0 co-simulation FMU."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..config import RunConfig
from ..export import export_controller
from .output import EXIT_OK, say


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
    p_export = sub.add_parser(
        "export-controller",
        help="write a trained (or fresh) controller as an FMU any FMI importer runs",
        description="Write one seed's controller as an FMI 2.0 or 3.0 co-simulation FMU: from a "
        "run's saved controller (--from RUN --seed S [--step K], the end of the run by default) "
        "or a fresh one drawn exactly as seed S of a study file would be (--config FILE --seed "
        "S).  Inputs y, y_ref and the reference's preview, outputs u, u_f, u_b, in the plant's "
        "units; compiled here with the system C compiler, sources inside (docs/export.md).",
    )
    source = p_export.add_mutually_exclusive_group(required=True)
    source.add_argument("--from", dest="run", help="the run whose saved controller to export")
    source.add_argument("--config", type=Path, help="a study file (TOML) to draw a fresh one from")
    p_export.add_argument("--seed", type=int, required=True, help="the seed whose controller")
    p_export.add_argument(
        "--step",
        type=int,
        help="with --from: after this many steps (saved with run --snapshot-every)",
    )
    p_export.add_argument(
        "--fmi", type=int, choices=(2, 3), default=3, help="the FMI version (default 3)"
    )
    p_export.add_argument(
        "--out", type=Path, default=Path("controller.fmu"), help="default controller.fmu"
    )
    p_export.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p_export.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    config = RunConfig.from_toml(args.config) if args.config is not None else None
    path = export_controller(
        args.out,
        run=args.run,
        config=config,
        seed=args.seed,
        step=args.step,
        fmi_version=args.fmi,
        overwrite=args.overwrite,
    )
    say(path)
    return EXIT_OK

"""``esn-fmu build-fmus``: the paper's plants and the zoo as FMI 1.0 / 2.0 / 3.0 FMUs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fmpy.validation import validate_fmu

from ..errors import EsnFmuError, OutputError
from .output import EXIT_OK, say
from plant_models.fmu_build import FmuBuildError, cache_dir
from plant_models.fmus import build_fmu, variants


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
    p_build = sub.add_parser(
        "build-fmus",
        help="build the paper's plants (and test plants) as FMI 1 / 2 / 3 FMUs",
        description="Compile plant_models/fmu/ into FMI 1.0 (co-simulation and model exchange "
        "files), 2.0 and 3.0 FMUs (cached; validated with fmpy.validation) and print their paths.",
    )
    p_build.add_argument(
        "--out", type=Path, default=None, help="write the .fmu files here instead of the cache"
    )
    p_build.add_argument("--force", action="store_true", help="rebuild even if cached")
    p_build.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    where = args.out if args.out is not None else cache_dir()
    if where.exists() and not where.is_dir():
        raise OutputError(
            f"cannot build FMUs into {str(where)!r}: it is a file, not a directory"
            + ("" if args.out is not None else " (check ESN_FMU_CACHE)")
        )
    for name, version, interface in variants():
        try:
            path = build_fmu(name, version, interface=interface, out=args.out, force=args.force)
        except FmuBuildError as exc:
            raise EsnFmuError(str(exc)) from None
        except OSError as exc:
            raise OutputError(
                f"cannot build FMUs into {str(where)!r}: {exc.strerror or exc}"
                + ("" if args.out is not None else " (the cache; set ESN_FMU_CACHE elsewhere)")
            ) from None
        problems = validate_fmu(str(path))
        if problems:
            raise EsnFmuError(f"{path} does not validate: {'; '.join(problems)}")
        say(path)
    return EXIT_OK

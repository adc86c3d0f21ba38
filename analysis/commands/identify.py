"""``esn-fmu identify``: commission an FMU plant and write what it found (the fitted model, the
settings as a study file, a figure of the experiment)."""

from __future__ import annotations

import argparse
import shlex
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from esn_fmu.cli.flags import add_run_arguments
from esn_fmu.cli.options import build_run_config
from esn_fmu.cli.output import EXIT_OK, say
from esn_fmu.commissioning import commission_run
from esn_fmu.errors import ConfigError
from esn_fmu.storage import is_uri

from ..identify_report import write_identification


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
    p = sub.add_parser(
        "identify",
        help="commission an FMU: step each input open loop, fit a model, write the settings",
        description="Run commissioning's identification experiment on one instance of the FMU "
        "(each input stepped both ways inside its range, the plant's own drift taken away), fit "
        "each input-output pair (gain, time constant, dead time, integrating, inverse response) "
        "and choose the settings a run would use (docs/commissioning.md). Writes --out/model.json, "
        "--out/study.toml (for esn-fmu run --config) and --out/experiment.png.",
    )
    add_run_arguments(p, study=True)
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    config, seeds = build_run_config(args)
    if config.fmu is None:
        raise ConfigError("identify commissions an FMU plant: give --fmu PLANT.fmu")
    if is_uri(str(args.out)):
        raise ConfigError(f"--out {args.out}: identify writes a local directory, not a URI")
    out = Path(args.out)
    if out.exists() and not args.overwrite:
        raise ConfigError(f"{out} already exists; pass --overwrite to replace it")
    config = replace(config, plant=replace(config.fmu, commissioning="on"))
    done = commission_run(config, log=False)  # said below
    if out.exists():  # --overwrite, and the experiment succeeded: only now is anything removed
        import shutil

        shutil.rmtree(out)
    command = "esn-fmu " + shlex.join(sys.argv[1:]) if sys.argv[1:] else "esn-fmu identify"
    written = write_identification(done, seeds, out, command)
    say(done.found.line())
    for note in done.found.settings.notes:
        say(f"  note: {note}")
    say("wrote " + ", ".join(str(p) for p in written))
    return EXIT_OK

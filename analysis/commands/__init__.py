"""The ``esn-fmu`` commands of the layer above the core: ``tune`` (it draws its study's report),
the paper's reproduction and its reports, one module each (``add_parser(sub)``, ``main(args)``).
They reach the command line through the entry-point group ``esn_fmu.commands``
(``pyproject.toml``): the core discovers them and imports nothing of this package."""

from __future__ import annotations

from typing import Any

from . import (
    identify,
    plot,
    publish,
    publish_notebooks,
    report,
    reproduce,
    scenarios,
    sweep_priors,
    tune,
)

COMMANDS = (
    identify,
    plot,
    tune,
    scenarios,
    reproduce,
    sweep_priors,
    report,
    publish,
    publish_notebooks,
)
"""In the order ``esn-fmu --help`` lists them, after the core's."""


def register(sub: Any) -> None:
    """Add every command of this package to the ``esn-fmu`` parser's subcommands (the entry
    point ``esn_fmu.commands: analysis``)."""
    for command in COMMANDS:
        command.add_parser(sub)

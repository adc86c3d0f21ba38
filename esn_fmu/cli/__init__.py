"""The ``esn-fmu`` command line: one module per command (``add_parser(sub)``, ``main(args)``).

The core's commands are :data:`COMMANDS`; a package above the core adds its own through the
entry-point group :data:`COMMAND_GROUP` (``analysis.commands.register``: the paper's
reproduction, its reports and ``tune``), so the core imports nothing above it.

Exit codes: 0 success, 1 the command failed, 2 bad input (nothing is written).
"""

from __future__ import annotations

import argparse
import logging
import sys
from importlib.metadata import entry_points
from typing import Any, Sequence

from .._version import __version__
from ..errors import ConfigError, EsnFmuError, OutputError
from ..interrupts import PENDING, interrupt
from . import build_fmus, export_controller, inspect_fmu, run
from .flags import _FLAG_PATHS, Parser, flag_of
from .options import build_run_config, variable_names
from .output import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    EXIT_OK,
    ProgressDisplay,
    StdoutFailed,
    closed_streams_to_devnull,
    progress_logger,
    stdout_to_devnull,
)

__all__ = [
    "COMMANDS",
    "COMMAND_GROUP",
    "ProgressDisplay",
    "Terminated",
    "build_run_config",
    "flag_of",
    "main",
    "make_parser",
    "variable_names",
    "_FLAG_PATHS",
]

COMMANDS = (run, inspect_fmu, export_controller, build_fmus)
"""The core's commands, in the order ``--help`` lists them."""
COMMAND_GROUP = "esn_fmu.commands"
"""The entry-point group whose functions ``register(sub)`` add commands from above the core."""


def make_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="esn-fmu",
        description="Online-learning ESN control with P-D feedback adjustments (ESN+FB, ESN, TESN, "
        "FB), "
        "on the paper's built-in plants or any FMU.",
    )
    parser.add_argument("--version", action="version", version=f"esn-fmu {__version__}")
    parser.add_argument(
        "-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)"
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    for entry in entry_points(group=COMMAND_GROUP):  # the layers above register theirs
        entry.load()(sub)
    return parser


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so every ``finally`` runs: workers are ended,
    half-written parts and temporary files removed, the manifest marked incomplete, the lock
    released."""


def _on_signal(signum: int, frame: Any) -> None:
    import signal

    interrupt(signum, Terminated if signum == signal.SIGTERM else KeyboardInterrupt)


def _quiet_unraisable(unraisable: Any) -> None:
    """An interruption raised inside a callback of native code is not a traceback for the user;
    it stays pending."""
    if unraisable.exc_type is not None and issubclass(
        unraisable.exc_type, (KeyboardInterrupt, Terminated)
    ):
        return
    sys.__unraisablehook__(unraisable)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``esn-fmu`` console script; returns the exit code."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return _main(argv)
    previous = {sig: signal.signal(sig, _on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    previous_hook, sys.unraisablehook = sys.unraisablehook, _quiet_unraisable
    PENDING.clear()
    try:
        return _main(argv)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        sys.unraisablehook = previous_hook


_KEPT_ON_TERMINATION = {
    "run": "completed chunks are kept, --resume finishes the run",
    "tune": "finished trials are kept, --resume continues the study",
}
"""What an interrupted command keeps, and how it goes on."""


def _main(argv: Sequence[str] | None) -> int:
    closed_streams_to_devnull()
    parser = make_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=[logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)],
        format="%(levelname)s %(name)s: %(message)s",
    )
    logging.getLogger("esn_fmu.compile").setLevel(
        logging.INFO
    )  # first-call compile time stays visible
    progress_logger.setLevel(
        logging.INFO
    )  # the lines that stand for a progress bar where there is no terminal
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return args.func(args)
    except (ConfigError, OutputError) as exc:
        print(f"esn-fmu: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except EsnFmuError as exc:
        print(f"esn-fmu: {args.command} failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("esn-fmu: interrupted", file=sys.stderr)
        return EXIT_FAILED
    except Terminated:
        kept = _KEPT_ON_TERMINATION.get(args.command)
        print(f"esn-fmu: terminated (SIGTERM){'; ' + kept if kept else ''}", file=sys.stderr)
        return 128 + 15
    except BrokenPipeError:  # output piped into a pager or head that closed early
        sys.stderr.close()
        return EXIT_OK
    except StdoutFailed as failed:
        stdout_to_devnull()  # the interpreter's last flush must not fail again
        print(
            "esn-fmu: error: cannot write to standard output "
            f"({failed.cause.strerror or failed.cause}); what "
            "the command wrote to files is complete",
            file=sys.stderr,
        )
        return EXIT_FAILED

"""The error hierarchy of esn-fmu.

Every error the package raises on purpose derives from :class:`EsnFmuError`, and
also from the builtin that describes it best, so ``except ValueError`` keeps
working for callers who do not know this package.
"""

from __future__ import annotations

__all__ = [
    "EsnFmuError",
    "ConfigError",
    "OutputError",
    "RunError",
    "FMUError",
    "FmuConfigError",
    "DataError",
]


class EsnFmuError(Exception):
    """Base class of every error raised by esn-fmu."""


class ConfigError(EsnFmuError, ValueError):
    """A configuration value, command-line argument or input signal is invalid."""


class OutputError(EsnFmuError, OSError):
    """The output location cannot be used (exists, not writable, not a run)."""


class RunError(EsnFmuError, RuntimeError):
    """A run started but could not finish (for example a plant failed mid-run)."""


class FMUError(EsnFmuError, RuntimeError):
    """An FMU cannot be loaded, or failed while it was being stepped."""


class FmuConfigError(FMUError, ConfigError):
    """The FMU or its mapping cannot be used (bad archive, unknown variable, bad value, ...): bad
    input."""


class DataError(EsnFmuError, OSError):
    """A run's data on disk is missing, truncated or corrupt (the message names the file)."""

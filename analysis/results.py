"""The layout of a results directory (``esn-fmu reproduce --out results``), in one place.

::

    results/
      runs/<run id>/      one run directory each (esn_fmu.logs owns what is inside)
      stats/<run id>.parquet, figures/<figure>.png, report.md, claims.json, discussion_*.csv

:func:`simulate_into` is the one loop that runs configs into ``runs/<run id>`` (the
reproduction and the prior sweep both use it).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterable

from esn_fmu.config import RunConfig
from esn_fmu.errors import OutputError
from esn_fmu.logs import is_run_directory, prepare_output
from esn_fmu.runner import run

__all__ = ["run_path", "has_runs", "run_ids_in", "figures_dir", "stats_dir", "simulate_into", "check_replaceable"]

PathLike = str | os.PathLike[str]


def run_path(results: PathLike, run_id: str) -> Path:
    """Where run ``run_id`` of a results directory lives."""
    return Path(results) / "runs" / run_id


def has_runs(results: PathLike, run_ids: Iterable[str]) -> bool:
    """Whether every one of ``run_ids`` is a complete run directory in ``results``."""
    return all(is_run_directory(run_path(results, r)) for r in run_ids)


def run_ids_in(results: PathLike) -> list[str]:
    """The run ids present in ``results``, sorted."""
    runs = Path(results) / "runs"
    return sorted(p.name for p in runs.iterdir() if is_run_directory(p)) if runs.is_dir() else []


def figures_dir(results: PathLike) -> Path:
    """Where a reproduction's figures are written (and ``esn-fmu publish`` copies them from)."""
    return Path(results) / "figures"


def stats_dir(results: PathLike) -> Path:
    """Where a reproduction's per-step seed statistics are written (``<run id>.parquet``)."""
    return Path(results) / "stats"


def check_replaceable(results: PathLike, overwrite: bool) -> Path:
    """``results`` as a path, refusing a non-empty directory unless ``overwrite`` (before anything is written)."""
    results = Path(results)
    if results.exists() and not overwrite and any(results.iterdir()):
        raise OutputError(f"output directory {str(results)!r} is not empty; pass --overwrite to replace its results")
    return results


def simulate_into(results: PathLike, run_id: str, config: RunConfig, seeds: list[int], *,
                  progress: Callable[[int], None] | None = None,
                  on_run: Callable[[str, int], None] | None = None) -> Path:
    """Run ``config`` for ``seeds`` into ``results/runs/<run_id>`` (replacing an earlier run there).

    ``on_run(run_id, seed_steps)`` is called before the run starts (for progress bars).
    """
    if on_run is not None:
        on_run(run_id, len(seeds) * config.steps)
    path = prepare_output(run_path(results, run_id), overwrite=True)
    run(config, seeds, path, overwrite=True, progress=progress)
    return path

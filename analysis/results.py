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
from typing import Callable, ContextManager, Iterable

from esn_fmu.config import RunConfig
from esn_fmu.errors import OutputError
from esn_fmu.logs import (
    MANIFEST,
    is_run_directory,
    prepare_output,
    read_manifest,
    resolve_output,
    run_status,
)
from esn_fmu.storage import is_uri, locate
from esn_fmu.runner import run

__all__ = [
    "results_lock",
    "run_path",
    "has_runs",
    "check_complete_runs",
    "run_ids_in",
    "figures_dir",
    "stats_dir",
    "simulate_into",
    "check_replaceable",
]

PathLike = str | os.PathLike[str]


def results_lock(results: PathLike) -> ContextManager[object]:
    """One writer per results directory (``reproduce``, ``report``): the run directories' lock,
    held on the results directory itself, so a second reproduction or report on it is refused
    naming the holder."""
    return resolve_output(results).lock()


def run_path(results: PathLike, run_id: str) -> Path | str:
    """Where run ``run_id`` of a results directory lives (a URI inside an object-store
    ``results``)."""
    if is_uri(results):
        return f"{locate(results).uri}/runs/{run_id}"
    return Path(results) / "runs" / run_id


def has_runs(results: PathLike, run_ids: Iterable[str]) -> bool:
    """Whether every one of ``run_ids`` is a complete run in ``results`` (its manifest says
    ``complete``)."""
    return all(run_status(run_path(results, r)) == "complete" for r in run_ids)


def check_complete_runs(results: PathLike, run_ids: Iterable[str]) -> dict[str, dict]:
    """The manifests of ``run_ids``, refusing (:class:`OutputError`, naming them) runs that are
    missing, not complete (interrupted, failed, still running), or not of the same seeds (a
    report compares runs seed by seed, with one resampling)."""
    run_ids = list(run_ids)
    missing = [r for r in run_ids if run_status(run_path(results, r)) is None]
    if missing:
        raise OutputError(f"{str(results)!r} has no runs {missing}; run 'esn-fmu reproduce' first")
    manifests = {r: read_manifest(run_path(results, r)) for r in run_ids}
    unfinished = {r: m.get("status") for r, m in manifests.items() if m.get("status") != "complete"}
    if unfinished:
        listed = ", ".join(f"{r} ({status})" for r, status in unfinished.items())
        raise OutputError(
            f"{str(results)!r}: runs {listed} are not complete (interrupted or failed); run "
            "'esn-fmu reproduce' again to finish them, then report"
        )
    seeds = {r: m["seeds"] for r, m in manifests.items()}
    first = next(iter(seeds.values()), None)
    differ = [r for r, s in seeds.items() if s != first]
    if differ:
        counts = ", ".join(f"{r}: {len(s)} seeds" for r, s in seeds.items())
        raise OutputError(
            f"{str(results)!r}: the runs do not have the same seeds ({counts}); a report compares "
            "runs seed by seed: run 'esn-fmu reproduce --overwrite' with one --seeds"
        )
    return manifests


def run_ids_in(results: PathLike) -> list[str]:
    """The run ids present in ``results``, sorted."""
    if is_uri(results):
        names = locate(results).names()
        return sorted(
            n.split("/")[1]
            for n in names
            if n.startswith("runs/") and n.count("/") == 2 and n.endswith(f"/{MANIFEST}")
        )
    runs = Path(results) / "runs"
    return sorted(p.name for p in runs.iterdir() if is_run_directory(p)) if runs.is_dir() else []


def figures_dir(results: PathLike) -> Path:
    """Where a reproduction's figures are written (and ``esn-fmu publish`` copies them from)."""
    return Path(results) / "figures"


def stats_dir(results: PathLike) -> Path:
    """Where a reproduction's per-step seed statistics are written (``<run id>.parquet``)."""
    return Path(results) / "stats"


def check_replaceable(results: PathLike, overwrite: bool, *, stores: bool = False) -> Path | str:
    """``results`` as a path (or, where the command writes to object storage, ``stores``, its
    URI), refusing a non-empty directory unless ``overwrite`` (before anything is written)."""
    if is_uri(results):
        if not stores:
            raise OutputError(
                f"cannot write to {str(results)!r}: this command writes a local directory; "
                "'esn-fmu run', 'reproduce' and 'report' write to object storage"
            )
        location = resolve_output(results)
        if not overwrite and not location.is_empty():
            raise OutputError(
                f"output {location.uri!r} is not empty; pass --overwrite to replace its results"
            )
        return location.uri
    results = Path(results)
    if results.exists() and not overwrite and any(results.iterdir()):
        raise OutputError(
            f"output directory {str(results)!r} is not empty; pass --overwrite to replace its "
            "results"
        )
    return results


def simulate_into(
    results: PathLike,
    run_id: str,
    config: RunConfig,
    seeds: list[int],
    *,
    progress: Callable[[int], None] | None = None,
    on_run: Callable[[str, int], None] | None = None,
) -> Path | str:
    """Run ``config`` for ``seeds`` into ``results/runs/<run_id>`` (replacing an earlier run there).

    ``on_run(run_id, seed_steps)`` is called before the run starts (for progress bars).
    """
    if on_run is not None:
        on_run(run_id, len(seeds) * config.steps)
    path = run_path(results, run_id)
    prepare_output(path, overwrite=True)
    run(config, seeds, path, overwrite=True, progress=progress)
    return path

"""The data the RLS actually learned from, extracted from a run's Parquet logs.

At closed-loop step ``k`` the RLS pairs the ESN-L window ``[ỹ_{k-δ}, …, ỹ_{k-1}]``
with the target ``ū_{k-δ}`` (see :mod:`esn_fmu.kernel`).  :func:`training_pairs`
rebuilds those pairs per seed and step; :func:`applied_inputs` gives the
applied inputs ``ū`` and measured outputs ``ỹ`` themselves (the samples the
Discussion compares).  For TESN, the prior phase is included with
``phase == "prior"`` (its rows come from ``prior/``).
"""

from __future__ import annotations

import os
from typing import Iterable, Sequence

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from esn_fmu.logs import part_files, read_log, read_manifest, read_prior

from .results import run_ids_in, run_path

__all__ = ["applied_inputs", "training_pairs", "input_output_pairs", "load_runs"]


def applied_inputs(path: str | os.PathLike[str], *, seeds: Iterable[int] | None = None,
                   steps: tuple[int, int] | None = None,
                   phases: Sequence[str] = ("prior", "closed_loop")) -> pd.DataFrame:
    """``seed, k, phase, u_bar, y_meas`` of a run: the closed loop and TESN's prior phase.

    ``steps`` filters the closed loop only; prior rows (``phase == "prior"``) keep their own ``k``.
    Diverged (NaN) rows are dropped.
    """
    seeds = None if seeds is None else list(seeds)
    frames = []
    if "prior" in phases:
        prior = read_prior(path, seeds=seeds, columns=["u_bar", "y_meas"])
        if len(prior):
            frames.append(prior.assign(phase="prior"))
    if "closed_loop" in phases:
        frames.append(read_log(path, seeds=seeds, steps=steps, columns=["u_bar", "y_meas"]).assign(phase="closed_loop"))
    if not frames:
        return pd.DataFrame(columns=["seed", "k", "phase", "u_bar", "y_meas"])
    out = pd.concat(frames, ignore_index=True)
    out = out[np.isfinite(out["u_bar"]) & np.isfinite(out["y_meas"])]
    return out[["seed", "k", "phase", "u_bar", "y_meas"]].reset_index(drop=True)


def training_pairs(path: str | os.PathLike[str], *, seeds: Iterable[int] | None = None,
                   steps: tuple[int, int] | None = None,
                   phases: Sequence[str] = ("prior", "closed_loop")) -> pd.DataFrame:
    """The RLS training pairs: ``target = ū_{k-δ}`` and the window ``y_window_0 .. y_window_{δ-1}``.

    One row per seed, phase and step ``k >= δ`` (earlier steps pair with the zero history).
    """
    delta = int(read_manifest(path)["config"]["controller"]["tap_size"])
    data = applied_inputs(path, seeds=seeds, steps=None, phases=phases)
    rows = []
    for (seed, phase), group in data.groupby(["seed", "phase"], sort=True):
        group = group.sort_values("k")
        k = group["k"].to_numpy()
        u = group["u_bar"].to_numpy()
        y = group["y_meas"].to_numpy()
        if len(k) <= delta or not np.array_equal(k, np.arange(k[0], k[0] + len(k))):
            continue  # diverged mid-run: gaps break the windows
        idx = np.arange(delta, len(k))
        frame = {"seed": seed, "phase": phase, "k": k[idx], "target": u[idx - delta]}
        for j in range(delta):
            frame[f"y_window_{j}"] = y[idx - delta + j]
        rows.append(pd.DataFrame(frame))
    out = pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(
        columns=["seed", "phase", "k", "target", *[f"y_window_{j}" for j in range(delta)]])
    if steps is not None:
        lo, hi = steps
        out = out[(out["phase"] != "closed_loop") | ((out["k"] >= lo) & (out["k"] < hi))]
    return out.reset_index(drop=True)


def input_output_pairs(path: str | os.PathLike[str], *, steps: tuple[int, int] | None = None,
                       phase: str = "closed_loop", per_seed: int | None = None,
                       rng: np.random.Generator | None = None) -> pd.DataFrame:
    """The plant's input-output pairs ``(ū_j, ỹ_{j+1})`` the RLS trains on, one row per seed and ``j``.

    The RLS pairs the target ``ū_{k-δ}`` with the window ``ỹ_{k-δ} .. ỹ_{k-1}``; the first
    output that input produced is ``ỹ_{k-δ+1}``, so its training data, as input-output data of
    the plant, are the pairs ``(ū_j, ỹ_{j+1})`` with ``j = k - δ``.  ``steps`` selects ``j``
    in the closed loop; ``phase="prior"`` gives TESN's prior-phase pairs instead.
    ``per_seed`` keeps at most that many pairs of each seed, drawn with ``rng`` (memory
    then stays small for 1,000 seeds x 10,000 steps: the log is read one part at a time).
    Columns: ``seed, j, u_bar, y_next``.
    """
    if per_seed is not None and rng is None:
        raise ValueError("per_seed needs an rng to draw with")
    frames = []
    # the pairs of j in [lo, hi) need the rows k in [lo, hi]: row groups outside are skipped unread
    filters = None if steps is None else [("k", ">=", int(steps[0])), ("k", "<=", int(steps[1]))]
    for file in part_files(path, "log" if phase == "closed_loop" else "prior"):
        table = pq.read_table(file, columns=["seed", "k", "u_bar", "y_meas"], filters=filters)
        seed, k, u, y = (table.column(c).to_numpy() for c in ("seed", "k", "u_bar", "y_meas"))
        order = np.lexsort((k, seed))
        seed, k, u, y = seed[order], k[order], u[order], y[order]
        keep = (seed[1:] == seed[:-1]) & (k[1:] == k[:-1] + 1) & np.isfinite(u[:-1]) & np.isfinite(y[1:])
        if steps is not None:
            keep &= (k[:-1] >= steps[0]) & (k[:-1] < steps[1])
        seed, j, u_bar, y_next = seed[:-1][keep], k[:-1][keep], u[:-1][keep], y[1:][keep]
        if per_seed is not None:  # each seed's pairs with the per_seed smallest random keys
            key = rng.random(len(seed))
            order = np.lexsort((key, seed))
            starts = np.flatnonzero(np.r_[True, seed[order][1:] != seed[order][:-1]])
            rank = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
            chosen = np.sort(order[rank < per_seed])
            seed, j, u_bar, y_next = seed[chosen], j[chosen], u_bar[chosen], y_next[chosen]
        frames.append(pd.DataFrame({"seed": seed, "j": j, "u_bar": u_bar, "y_next": y_next}))
    if not frames:
        return pd.DataFrame({"seed": [], "j": [], "u_bar": [], "y_next": []})
    return pd.concat(frames, ignore_index=True)


def load_runs(results: str | os.PathLike[str], *, scenario: str | None = None, methods: Sequence[str] | None = None,
              seeds: Iterable[int] | None = None, steps: tuple[int, int] | None = None,
              columns: Sequence[str] | None = ("y_ref", "y", "u_bar", "u_f")) -> pd.DataFrame:
    """Logs of many runs of a reproduction (``results/runs/*``) in one DataFrame with ``run`` and ``method``.

    Filters by scenario (its runs), method, seeds and step window are applied while reading.
    """
    from analysis.scenarios import SCENARIOS

    run_ids = run_ids_in(results)
    if scenario is not None:
        wanted = set(SCENARIOS[scenario].run_ids)
        run_ids = [r for r in run_ids if r in wanted]
    seeds = None if seeds is None else list(seeds)
    frames = []
    for run_id in run_ids:
        method = read_manifest(run_path(results, run_id))["config"]["method"]
        if methods is not None and method not in methods:
            continue
        frame = read_log(run_path(results, run_id), seeds=seeds, steps=steps, columns=columns)
        frames.append(frame.assign(run=run_id, method=method))
    if not frames:
        return pd.DataFrame(columns=["run", "method", "seed", "k", *(columns or [])])
    out = pd.concat(frames, ignore_index=True)
    return out[["run", "method", *[c for c in out.columns if c not in ("run", "method")]]]

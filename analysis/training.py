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
from esn_fmu.logs import read_log, read_manifest, read_prior

from .loading import as_grid, iter_row_groups
from .results import run_ids_in, run_path

__all__ = ["applied_inputs", "training_pairs", "input_output_pairs", "load_runs"]


def applied_inputs(
    path: str | os.PathLike[str],
    *,
    seeds: Iterable[int] | None = None,
    steps: tuple[int, int] | None = None,
    phases: Sequence[str] = ("prior", "closed_loop"),
) -> pd.DataFrame:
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
        frames.append(
            read_log(path, seeds=seeds, steps=steps, columns=["u_bar", "y_meas"]).assign(
                phase="closed_loop"
            )
        )
    if not frames:
        return pd.DataFrame(columns=["seed", "k", "phase", "u_bar", "y_meas"])
    out = pd.concat(frames, ignore_index=True)
    out = out[np.isfinite(out["u_bar"]) & np.isfinite(out["y_meas"])]
    return out[["seed", "k", "phase", "u_bar", "y_meas"]].reset_index(drop=True)


def training_pairs(
    path: str | os.PathLike[str],
    *,
    seeds: Iterable[int] | None = None,
    steps: tuple[int, int] | None = None,
    phases: Sequence[str] = ("prior", "closed_loop"),
) -> pd.DataFrame:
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
    out = (
        pd.concat(rows, ignore_index=True)
        if rows
        else pd.DataFrame(
            columns=["seed", "phase", "k", "target", *[f"y_window_{j}" for j in range(delta)]]
        )
    )
    if steps is not None:
        lo, hi = steps
        out = out[(out["phase"] != "closed_loop") | ((out["k"] >= lo) & (out["k"] < hi))]
    return out.reset_index(drop=True)


def input_output_pairs(
    path: str | os.PathLike[str],
    *,
    steps: tuple[int, int] | None = None,
    phase: str = "closed_loop",
    per_seed: int | None = None,
    rng: np.random.Generator | None = None,
) -> pd.DataFrame:
    """The plant's input-output pairs ``(ū_j, ỹ_{j+1})`` the RLS trains on, one row per seed and
    ``j``.

    The RLS pairs the target ``ū_{k-δ}`` with the window ``ỹ_{k-δ} .. ỹ_{k-1}``; the first
    output that input produced is ``ỹ_{k-δ+1}``, so its training data, as input-output data of
    the plant, are the pairs ``(ū_j, ỹ_{j+1})`` with ``j = k - δ``.  ``steps`` selects ``j``
    in the closed loop; ``phase="prior"`` gives TESN's prior-phase pairs instead.
    ``per_seed`` keeps at most that many pairs of each seed, drawn with ``rng`` without
    replacement (the log is read one row group at a time and only the kept pairs are held, so
    memory stays at one block of steps for 1,000 seeds x 10,000 steps).
    Columns: ``seed, j, u_bar, y_next``.
    """
    if per_seed is not None and rng is None:
        raise ValueError("per_seed needs an rng to draw with")
    lo, hi = steps if steps is not None else (-np.inf, np.inf)
    picked: list[
        tuple[np.ndarray, ...]
    ] = []  # (seed, j, u_bar, y_next, key) of each block, or the kept ones
    # the previous row group's seeds, last step and last inputs: pairs across the block boundary
    prev = None
    # row group by row group (one chunk of seeds x one block of steps), so memory stays at one block
    for cols in iter_row_groups(
        path,
        ("seed", "k", "u_bar", "y_meas"),
        kind="log" if phase == "closed_loop" else "prior",
        steps=None if steps is None else (int(lo), int(hi)),
    ):
        seeds, k0, grid = as_grid(cols)
        u, y = grid["u_bar"], grid["y_meas"]
        n_k = u.shape[1]
        u_pair, y_next, j = u[:, :-1], y[:, 1:], np.arange(k0, k0 + n_k - 1)
        if prev is not None and np.array_equal(prev[0], seeds) and prev[1] + 1 == k0:
            u_pair, y_next = np.hstack([prev[2][:, None], u_pair]), np.hstack([y[:, :1], y_next])
            j = np.r_[k0 - 1, j]
        prev = (seeds, k0 + n_k - 1, u[:, -1])
        keep = np.isfinite(u_pair) & np.isfinite(y_next) & ((j >= lo) & (j < hi))[None, :]
        block = (
            np.broadcast_to(seeds[:, None], keep.shape)[keep],
            np.broadcast_to(j, keep.shape)[keep],
            u_pair[keep],
            y_next[keep],
        )
        if per_seed is None:
            picked.append(block)
            continue
        # each seed keeps the pairs with its per_seed smallest random keys (a uniform draw without
        # replacement), merged block by block so only the kept ones are held
        picked.append((*block, rng.random(len(block[0]))))
        seed_all, *rest = (np.concatenate(c) for c in zip(*picked))
        order = np.lexsort((rest[-1], seed_all))
        sorted_seeds = seed_all[order]
        starts = np.flatnonzero(np.r_[True, sorted_seeds[1:] != sorted_seeds[:-1]])
        rank = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
        chosen = order[rank < per_seed]
        picked = [(seed_all[chosen], *(c[chosen] for c in rest))]
    if not picked:
        return pd.DataFrame({"seed": [], "j": [], "u_bar": [], "y_next": []})
    seed, j, u_bar, y_next = (np.concatenate(c) for c in list(zip(*picked))[:4])
    order = np.lexsort((j, seed))
    return pd.DataFrame(
        {"seed": seed[order], "j": j[order], "u_bar": u_bar[order], "y_next": y_next[order]}
    )


def load_runs(
    results: str | os.PathLike[str],
    *,
    scenario: str | None = None,
    methods: Sequence[str] | None = None,
    seeds: Iterable[int] | None = None,
    steps: tuple[int, int] | None = None,
    columns: Sequence[str] | None = ("y_ref", "y", "u_bar", "u_f"),
) -> pd.DataFrame:
    """Logs of many runs of a reproduction (``results/runs/*``) in one DataFrame with ``run`` and
    ``method``.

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

"""Read run logs into per-step seed statistics without loading a whole run into memory.

The paper draws every result as the seed mean (a line) and the mean ± the
across-seed standard deviation (a band).  :func:`seed_stats` streams a run's
log row group by row group and accumulates, for every step ``k``, the count,
sum and sum of squares of each derived signal over the seeds that are still
finite (a diverged seed leaves the statistics from its divergence step on).

Derived signals:

* ``y``, ``y_ref``, ``u_bar``, ``u_f``, ``u_b`` as logged;
* ``e = y_ref - y`` (tracking error) and ``abs_e = |e|``;
* ``fb = u_bar - u_f``, the paper's "feedback element", and ``abs_fb = |fb|``;
* ``abs_u_bar = |u_bar|``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from esn_fmu.logs import read_manifest, read_seeds

__all__ = ["SeedStats", "seed_stats", "iter_row_groups", "DERIVED"]

_BASE = ("seed", "k", "y_ref", "y", "u_bar", "u_f", "u_b")

DERIVED: dict[str, Callable[[dict[str, np.ndarray]], np.ndarray]] = {
    "y": lambda c: c["y"],
    "y_ref": lambda c: c["y_ref"],
    "u_bar": lambda c: c["u_bar"],
    "u_f": lambda c: c["u_f"],
    "u_b": lambda c: c["u_b"],
    "e": lambda c: c["y_ref"] - c["y"],
    "abs_e": lambda c: np.abs(c["y_ref"] - c["y"]),
    "fb": lambda c: c["u_bar"] - c["u_f"],
    "abs_fb": lambda c: np.abs(c["u_bar"] - c["u_f"]),
    "abs_u_bar": lambda c: np.abs(c["u_bar"]),
}
"""How each derived signal is computed from the logged columns."""


def iter_row_groups(path: str | os.PathLike[str], columns: Sequence[str] = _BASE) -> Iterator[dict[str, np.ndarray]]:
    """Yield the log's row groups (one chunk of seeds x one block of steps) as numpy columns."""
    path = Path(path)
    manifest = read_manifest(path)
    for chunk, record in sorted(manifest["parts"].items()):
        if record.get("status") not in ("complete", "failed"):
            continue
        file = path / "log" / f"part-{chunk}.parquet"
        if not file.is_file():
            continue
        pf = pq.ParquetFile(file)
        for rg in range(pf.num_row_groups):
            table = pf.read_row_group(rg, columns=list(columns))
            yield {name: table.column(name).to_numpy() for name in columns}


@dataclass(frozen=True)
class SeedStats:
    """Per-step statistics over seeds: ``mean[name]``, ``std[name]`` (shape ``(steps,)``) and ``count``.

    ``std`` is the population standard deviation over the finite seeds.
    """

    run: str
    config: dict
    n_seeds: int
    n_diverged: int
    count: np.ndarray
    mean: dict[str, np.ndarray]
    std: dict[str, np.ndarray]

    @property
    def steps(self) -> int:
        return self.count.shape[0]

    @property
    def k(self) -> np.ndarray:
        return np.arange(self.steps)

    def to_frame(self) -> pd.DataFrame:
        data = {"k": self.k, "count": self.count}
        for name in self.mean:
            data[f"{name}_mean"] = self.mean[name]
            data[f"{name}_std"] = self.std[name]
        return pd.DataFrame(data)


def seed_stats(path: str | os.PathLike[str], signals: Sequence[str] = tuple(DERIVED)) -> SeedStats:
    """Per-step seed mean and standard deviation of ``signals`` for the run at ``path``.

    Examples
    --------
    >>> import tempfile
    >>> from esn_fmu import RunConfig
    >>> from esn_fmu.runner import run
    >>> out = Path(tempfile.mkdtemp()) / "fb"
    >>> _ = run(RunConfig(method="fb", steps=50), range(4), out)
    >>> stats = seed_stats(out, ["y", "abs_e"])
    >>> stats.mean["y"].shape, int(stats.count[0])
    ((50,), 4)
    """
    manifest = read_manifest(path)
    steps = int(manifest["config"]["steps"])
    count = np.zeros(steps)
    sums = {name: np.zeros(steps) for name in signals}
    squares = {name: np.zeros(steps) for name in signals}
    for cols in iter_row_groups(path):
        k = cols["k"]
        finite = np.isfinite(cols["y"]) & np.isfinite(cols["u_bar"]) & np.isfinite(cols["u_f"])
        kf = k[finite]
        count += np.bincount(kf, minlength=steps)
        sub = {name: values[finite] for name, values in cols.items()}
        for name in signals:
            v = DERIVED[name](sub)
            sums[name] += np.bincount(kf, weights=v, minlength=steps)
            squares[name] += np.bincount(kf, weights=v * v, minlength=steps)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = {n: sums[n] / count for n in signals}
        std = {n: np.sqrt(np.maximum(squares[n] / count - mean[n] ** 2, 0.0)) for n in signals}
    seeds = read_seeds(path)
    return SeedStats(run=Path(path).name, config=manifest["config"], n_seeds=len(seeds),
                     n_diverged=int(seeds["diverged_at"].notna().sum()), count=count, mean=mean, std=std)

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

For a plant with several inputs and outputs, one output and one input at a time (``output=``,
``input=``; by default the input whose P-D law acts on that output): the output's ``y`` and
``y_ref``, the input's ``u_bar``, ``u_f`` and ``u_b``, so every metric and figure of a SISO run
reads it unchanged; :func:`output_stats` gives every output's.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np
import pandas as pd
import pyarrow.parquet as pq

from esn_fmu.errors import DataError
from esn_fmu.logs import layout_of, part_files, part_filesystem, read_manifest, read_seeds

__all__ = [
    "SeedStats",
    "seed_stats",
    "output_stats",
    "element_columns",
    "iter_row_groups",
    "as_grid",
    "DERIVED",
    "bootstrap_weights",
    "BOOTSTRAP_SIGNALS",
    "BOOTSTRAP_BANDS",
]

_BASE = ("seed", "k", "y_ref", "y", "u_bar", "u_f", "u_b")
_OF_OUTPUTS = ("y_ref", "y")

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


def iter_row_groups(
    path: str | os.PathLike[str],
    columns: Sequence[str] = _BASE,
    *,
    kind: str = "log",
    steps: tuple[int, int] | None = None,
) -> Iterator[dict[str, np.ndarray]]:
    """Yield a run's row groups (one chunk of seeds x one block of steps) as numpy columns, one at a
    time.

    ``kind`` is ``"log"`` (the closed loop) or ``"prior"`` (TESN's prior phase); with ``steps = (lo,
    hi)`` row groups whose ``k`` lie wholly outside ``[lo, hi]`` are skipped unread (their
    statistics say so).  A signal's name in ``columns`` stands for every element's column (the
    run's signal layout: ``y`` is ``y[h1]``, ``y[h2]`` for a plant with two outputs).
    """
    columns = layout_of(read_manifest(path)).expand(columns)
    filesystem = part_filesystem(path)
    for file in part_files(path, kind):
        pf = pq.ParquetFile(file, page_checksum_verification=True, filesystem=filesystem)
        k_index = pf.schema_arrow.get_field_index("k")
        for rg in range(pf.num_row_groups):
            if steps is not None:
                stats = pf.metadata.row_group(rg).column(k_index).statistics
                if (
                    stats is not None
                    and stats.has_min_max
                    and (stats.max < steps[0] or stats.min > steps[1])
                ):
                    continue
            table = pf.read_row_group(rg, columns=list(columns))
            yield {name: table.column(name).to_numpy() for name in columns}


@dataclass(frozen=True)
class SeedStats:
    """Per-step statistics over seeds: ``mean[name]``, ``std[name]`` (shape ``(steps,)``) and
    ``count``.

    ``std`` is the population standard deviation over the finite seeds.
    """

    run: str
    config: dict
    n_seeds: int
    n_diverged: int
    count: np.ndarray
    mean: dict[str, np.ndarray]
    std: dict[str, np.ndarray]
    output: str | None = None
    """The output (and :attr:`input`, the input) read, for a plant with several; else ``None``."""
    input: str | None = None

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


BOOTSTRAP_SIGNALS = ("y", "y_ref", "e", "abs_e", "u_f", "abs_fb", "abs_u_bar")
"""The derived signals whose seed mean the claims' metrics read, and so the ones bootstrapped."""
BOOTSTRAP_BANDS = ("e", "u_f")
"""The signals whose across-seed band (std) the claims read: replicates have ``std`` for these
only."""


def bootstrap_weights(n_seeds: int, n_boot: int, rng: np.random.Generator) -> np.ndarray:
    """``(n_boot, n_seeds)`` resampling counts: replicate ``b`` takes seed ``s`` ``w[b, s]`` times.

    Seeds are resampled with replacement (each replicate a multinomial draw of ``n_seeds``);
    the same weights for every run of a study make the replicates paired across runs (the
    runs share their seeds), so a ratio of two runs' metrics has a paired interval.
    """
    return rng.multinomial(n_seeds, np.full(n_seeds, 1.0 / n_seeds), size=n_boot).astype(np.float64)


def element_columns(
    manifest: dict, output: str | None = None, input: str | None = None
) -> tuple[dict[str, str], str | None, str | None]:
    """Which log column each of the logged signals ``y_ref``, ``y``, ``u_bar``, ``u_f``, ``u_b``
    is read from, and the output and input chosen: for one input and one output the columns of
    those names; for several, ``output``'s and ``input``'s (``input`` by default the one whose
    P-D law acts on ``output``: the same index, or the one its ``pairing`` gives it; with a gain
    matrix or as many inputs as outputs, name it)."""
    layout = layout_of(manifest)
    base = [name for name in _BASE if name not in ("seed", "k")]
    if layout.is_siso:
        for given, names, role in (
            (output, layout.outputs, "output"),
            (input, layout.inputs, "input"),
        ):
            if given is not None and given not in names:
                raise DataError(f"{role}={given!r}: the run has one {role}, {names[0]!r}")
        return {name: name for name in base}, None, None
    if output not in layout.outputs:
        raise DataError(
            f"{'output' if output is None else f'output={output!r}'}: the run has "
            f"{layout.p} outputs ({', '.join(layout.outputs)}); give output= one of them (every "
            "output's: output_stats)"
        )
    j = layout.outputs.index(output)
    if input is None:
        controller = manifest["config"].get("controller", {})
        pairing = controller.get("pairing") or list(range(layout.m))
        paired = [i for i, target in enumerate(pairing) if target == j]
        if controller.get("gain_p") is not None or layout.m != layout.p or len(paired) != 1:
            raise DataError(
                f"output={output!r}: the run's P-D law is a gain matrix (or its inputs and "
                f"outputs differ in number): give input= one of {', '.join(layout.inputs)}"
            )
        input = layout.inputs[paired[0]]
    elif input not in layout.inputs:
        raise DataError(f"input={input!r}: the run's inputs are {', '.join(layout.inputs)}")
    columns = {name: layout.column(name, output if name in _OF_OUTPUTS else input) for name in base}
    return columns, output, input


def output_stats(
    path: str | os.PathLike[str], signals: Sequence[str] = tuple(DERIVED), **kwargs
) -> dict[str, SeedStats]:
    """:func:`seed_stats` of every output of the run at ``path``, by output name (each with the
    input paired with it; one entry for a run of one output)."""
    layout = layout_of(read_manifest(path))
    if layout.is_siso:
        return {layout.outputs[0]: seed_stats(path, signals, **kwargs)}
    return {name: seed_stats(path, signals, output=name, **kwargs) for name in layout.outputs}


def seed_stats(
    path: str | os.PathLike[str],
    signals: Sequence[str] = tuple(DERIVED),
    *,
    weights: np.ndarray | None = None,
    output: str | None = None,
    input: str | None = None,
) -> "SeedStats | tuple[SeedStats, list[SeedStats]]":
    """Per-step seed mean and standard deviation of ``signals`` for the run at ``path`` (for a
    plant with several outputs, of ``output`` and ``input``: :func:`element_columns`).

    With ``weights`` (:func:`bootstrap_weights`, one column per seed of the run in the order
    of its manifest), also returns one :class:`SeedStats` per bootstrap replicate, computed in
    the same pass over the log (a matrix product per row group and signal), for the signals
    in :data:`BOOTSTRAP_SIGNALS`.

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
    columns, output, input = element_columns(manifest, output, input)
    names = {column: name for name, column in columns.items()}
    steps = int(manifest["config"]["steps"])
    count = np.zeros(steps)
    sums = {name: np.zeros(steps) for name in signals}
    squares = {name: np.zeros(steps) for name in signals}
    boot = None
    if weights is not None:
        boot_signals = [n for n in signals if n in BOOTSTRAP_SIGNALS]
        position = {int(seed): i for i, seed in enumerate(manifest["seeds"])}
        n_boot = weights.shape[0]
        boot = {
            "count": np.zeros((n_boot, steps)),
            "sums": {n: np.zeros((n_boot, steps)) for n in boot_signals},
            "squares": {n: np.zeros((n_boot, steps)) for n in boot_signals if n in BOOTSTRAP_BANDS},
        }
    for read in iter_row_groups(path, ("seed", "k", *columns.values())):
        seeds_rg, k0, grid = as_grid({names.get(c, c): v for c, v in read.items()})
        finite = np.isfinite(grid["y"]) & np.isfinite(grid["u_bar"]) & np.isfinite(grid["u_f"])
        all_finite = bool(finite.all())  # the usual row group: no masking needed
        window = slice(k0, k0 + finite.shape[1])
        count[window] += finite.sum(axis=0)
        values, squared = {}, {}
        for name in signals:
            v = DERIVED[name](grid)
            if not all_finite:
                v = np.where(finite, v, 0.0)  # a diverged seed's steps add nothing
            values[name] = v
            v2 = squared[name] = v * v
            sums[name][window] += v.sum(axis=0)
            squares[name][window] += v2.sum(axis=0)
        if boot is not None:
            _accumulate_replicates(
                boot,
                window,
                None if all_finite else finite,
                values,
                squared,
                weights[:, [position[int(s)] for s in seeds_rg]],
            )
    seeds = read_seeds(path)

    def make(c: np.ndarray, mean: dict[str, np.ndarray], std: dict[str, np.ndarray]) -> SeedStats:
        return SeedStats(
            run=Path(path).name,
            config=manifest["config"],
            n_seeds=len(seeds),
            n_diverged=int(seeds["diverged_at"].notna().sum()),
            count=c,
            mean=mean,
            std=std,
            output=output,
            input=input,
        )

    stats = make(count, *_moments(count, sums, squares))
    if boot is None:
        return stats
    mean, std = _moments(boot["count"], boot["sums"], boot["squares"])
    replicates = [
        make(
            boot["count"][b], {n: m[b] for n, m in mean.items()}, {n: s[b] for n, s in std.items()}
        )
        for b in range(weights.shape[0])
    ]
    return stats, replicates


def _moments(count, sums, squares):
    """Means and standard deviations from the accumulated sums, computed in place (the sums
    become them)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = {}
        for n, total in sums.items():
            np.divide(total, count, out=total)
            mean[n] = total
        std = {}
        for n, sq in squares.items():
            np.divide(sq, count, out=sq)
            sq -= mean[n] ** 2
            np.maximum(sq, 0.0, out=sq)
            std[n] = np.sqrt(sq, out=sq)
    return mean, std


def as_grid(cols: dict[str, np.ndarray]) -> tuple[np.ndarray, int, dict[str, np.ndarray]]:
    """One row group as ``(seeds, k0, {column: (n_seeds, n_steps) array})``: a reshape, no copy.

    esn-fmu writes each row group as one chunk of seeds x one block of steps, seed-major
    (:func:`esn_fmu.logs.block_table`); a row group in any other layout is not its log.

    Raises
    ------
    DataError
        If the row group is not such a grid.
    """
    seed, k = cols["seed"], cols["k"]
    k0, n_k = (int(k.min()), int(k.max() - k.min() + 1)) if len(k) else (0, 0)
    n_s = len(seed) // n_k if n_k else 0
    if n_s and n_s * n_k == len(seed):
        s2, k2 = seed.reshape(n_s, n_k), k.reshape(n_s, n_k)
        if (
            (s2 == s2[:, :1]).all()
            and (k2 == np.arange(k0, k0 + n_k)).all()
            and len(np.unique(s2[:, 0])) == n_s
        ):
            return (
                s2[:, 0],
                k0,
                {
                    name: v.reshape(n_s, n_k)
                    for name, v in cols.items()
                    if name not in ("seed", "k")
                },
            )
    raise DataError(
        f"a row group of {len(seed)} rows is not a seed x step grid (seed-major, one block of "
        "steps): "
        "not a log esn-fmu wrote"
    )


def _accumulate_replicates(
    boot: dict,
    window: slice,
    finite: np.ndarray | None,
    values: dict[str, np.ndarray],
    squared: dict[str, np.ndarray],
    w: np.ndarray,
) -> None:
    """Add one row group (``finite``, ``values`` and their ``squared`` (n_seeds, n_steps), zero
    where not finite; the point statistics computed them already) to every replicate's sums: ``w
    @ X`` with ``w`` the row group's seeds' columns of the weights, one matrix product for the
    count and every signal together.  ``finite=None`` says every value is finite: each
    replicate's count is then its weights' sum at every step (whole numbers, so exactly what the
    product would give) and leaves the product."""
    sums, squares = list(boot["sums"]), [n for n in boot["sums"] if n in boot["squares"]]
    n_s, n_k = next(iter(values.values())).shape
    first = 0 if finite is None else 1
    x = np.empty((n_s, first + len(sums) + len(squares), n_k))
    if finite is not None:
        x[:, 0] = finite
    for i, name in enumerate(sums, start=first):
        x[:, i] = values[name]
    for i, name in enumerate(squares, start=first + len(sums)):
        x[:, i] = squared[name]
    # (n_boot, n_seeds) @ (n_seeds, stacks * n_steps): one product instead of one per signal
    total = (w @ x.reshape(n_s, -1)).reshape(w.shape[0], x.shape[1], n_k)
    if finite is None:
        boot["count"][:, window] += w.sum(axis=1)[:, None]
    else:
        boot["count"][:, window] += total[:, 0]
    for i, name in enumerate(sums, start=first):
        boot["sums"][name][:, window] += total[:, i]
    for i, name in enumerate(squares, start=first + len(sums)):
        boot["squares"][name][:, window] += total[:, i]

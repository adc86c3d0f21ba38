"""``esn-fmu reproduce``: run the paper's experiments, draw its figures, write the claims report.

Output layout::

    results/runs/<run-id>/        the Parquet dataset of each run
    results/stats/<run-id>.parquet  per-step seed mean / std of every derived signal
    results/figures/<figure>.png  the paper's figures
    results/claims.json           every claim's measured value and verdict
    results/report.md             figures, claims table, metrics table, timings
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import esn_fmu
from esn_fmu.logs import resolve_output
from esn_fmu.storage import is_uri
from esn_fmu.tempfiles import owned_prefix
from analysis.scenarios import CLAIMS, RUNS, SCENARIOS, runs_for

from .claims import PHRASES, SETTLE, Verdict, evaluate_claims, metric_values, required_metrics
from .distributions import LEVEL
from .discussion import (
    discussion_distances,
    draw_discussion_inputs,
    draw_mechanism,
    mechanism_distances,
    ordering_verdicts,
)
from .figures import draw_scenario
from .results import (
    check_complete_runs,
    check_replaceable,
    figures_dir,
    results_lock,
    run_path,
    simulate_into,
    stats_dir,
)
from .loading import SeedStats, bootstrap_weights, seed_stats
from .metrics import (
    INITIAL,
    band_width,
    feedback_share,
    final_window,
    settling_step,
    window_mae,
    window_rmse,
)

__all__ = ["reproduce", "build_report", "Reproduction", "write_report", "N_BOOT"]

logger = logging.getLogger(__name__)

N_BOOT = 200
"""Seed-bootstrap replicates behind every interval of the claims table."""
BOOTSTRAP_SEED = 20_240_601
"""The resampling is seeded, so a report is reproducible from its runs."""


@dataclass
class Reproduction:
    out: Path | str
    """The results directory, or its object store's URI."""
    n_seeds: int
    elapsed: dict[str, float] = field(default_factory=dict)
    distances: pd.DataFrame = field(default_factory=pd.DataFrame)
    mechanism: pd.DataFrame = field(default_factory=pd.DataFrame)
    stats: dict[str, SeedStats] = field(default_factory=dict)
    verdicts: list[Verdict] = field(default_factory=list)
    figures: dict[str, Path | str] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)


def reproduce(
    out: str | Path,
    *,
    seeds: int = 1000,
    only: Sequence[str] | None = None,
    overwrite: bool = False,
    progress: Callable[[int], None] | None = None,
    on_run: Callable[[str, int], None] | None = None,
) -> Reproduction:
    """Run the chosen scenarios (all by default) for ``seeds`` seeds, then :func:`build_report`.

    ``on_run(run_id, seed_steps)`` is called before each run starts (for progress bars).
    """
    started = time.perf_counter()
    run_ids = runs_for(only)
    with results_lock(out):  # one reproduction or report of a results directory at a time
        out = check_replaceable(out, overwrite, stores=True)
        seed_list = list(range(seeds))
        for run_id in run_ids:
            simulate_into(out, run_id, RUNS[run_id], seed_list, progress=progress, on_run=on_run)
        return _build_report(out, only=only, started=started)


def release_unused_memory() -> None:
    """Give freed memory back to the operating system: pyarrow's pool and, on glibc, the C heap.

    Each run's bootstrap arrays are freed after its statistics, but the allocators keep the pages,
    so later phases started from every earlier run's high-water mark (at 1,000 seeds this alone
    took the report's peak from 684 to 677 MB; streaming the Discussion's samples did the rest).
    """
    import ctypes
    import ctypes.util

    import pyarrow as pa

    pa.default_memory_pool().release_unused()
    name = ctypes.util.find_library("c")
    if name and "libc.so" in name:
        try:
            ctypes.CDLL(name).malloc_trim(0)
        except (OSError, AttributeError):  # not glibc
            pass


def build_report(
    out: str | Path, *, only: Sequence[str] | None = None, started: float | None = None
) -> Reproduction:
    """Statistics, figures, claims and ``report.md`` from the runs already in ``out/runs``.

    Used by :func:`reproduce`, and by ``esn-fmu report`` to redraw without simulating again.  Runs
    that are missing, not complete, or not of the same seeds are refused
    (:func:`analysis.results.check_complete_runs`).
    """
    with results_lock(out):
        return _build_report(out, only=only, started=started)


def _build_report(
    out: str | Path, *, only: Sequence[str] | None, started: float | None
) -> Reproduction:
    """The report of ``out``'s runs, written into ``out``; for an object store, written into a
    local staging directory first and then put there file by file (each one whole)."""
    if not is_uri(out):
        return _report_into(Path(out), Path(out), only=only, started=started)
    location = resolve_output(out)
    with tempfile.TemporaryDirectory(prefix=owned_prefix("report")) as staging:
        result = _report_into(Path(staging), location.uri, only=only, started=started)
        for file in sorted(Path(staging).rglob("*")):
            if file.is_file():
                location.publish(file, file.relative_to(staging).as_posix())
    result.out = location.uri
    result.figures = {
        name: f"{location.uri}/figures/{Path(path).name}" for name, path in result.figures.items()
    }
    return result


def _report_into(
    out: Path, source: Path | str, *, only: Sequence[str] | None, started: float | None
) -> Reproduction:
    """The report of the runs in ``source`` (a results directory or its URI), written into the
    directory ``out``."""
    started = time.perf_counter() if started is None else started
    run_ids = runs_for(only)
    manifests = check_complete_runs(source, run_ids)
    stats_dir(out).mkdir(parents=True, exist_ok=True)
    figures_dir(out).mkdir(parents=True, exist_ok=True)
    result = Reproduction(out=out, n_seeds=len(next(iter(manifests.values()))["seeds"]))
    result.elapsed = {r: float(m.get("elapsed_s", float("nan"))) for r, m in manifests.items()}
    t = time.perf_counter()
    # one resampling of the seeds for every run: the runs share their seeds, so ratios are paired
    weights = bootstrap_weights(result.n_seeds, N_BOOT, np.random.default_rng(BOOTSTRAP_SEED))
    values, required = {}, required_metrics(CLAIMS)
    for run_id in run_ids:
        stats, replicates = seed_stats(run_path(source, run_id), weights=weights)
        stats.to_frame().to_parquet(stats_dir(out) / f"{run_id}.parquet", index=False)
        result.stats[run_id] = stats
        values.update(metric_values(run_id, stats, required.get(run_id, ()), replicates))
        del replicates  # (n_boot, steps) arrays: keep one run's at a time
        release_unused_memory()
    result.timings["statistics_s"] = time.perf_counter() - t
    t = time.perf_counter()
    for name in list(only) if only else list(SCENARIOS):
        scenario = SCENARIOS[name]
        fig = draw_scenario(scenario, result.stats)
        path = figures_dir(out) / f"{scenario.figure}.png"
        fig.savefig(path, dpi=130)
        plt.close(fig)
        result.figures[name] = path
    result.timings["figures_s"] = time.perf_counter() - t
    t = time.perf_counter()
    release_unused_memory()
    mechanism_values, result.mechanism = mechanism_distances(
        source, rng=np.random.default_rng(BOOTSTRAP_SEED + 1)
    )
    values.update(mechanism_values)
    if not result.mechanism.empty:
        result.mechanism.to_csv(out / "discussion_mechanism.csv", index=False)
        fig = draw_mechanism(source)
        fig.savefig(figures_dir(out) / "fig_discussion_mechanism.png", dpi=130)
        plt.close(fig)
    result.verdicts = evaluate_claims(values, CLAIMS)
    result.distances = discussion_distances(source, rng=np.random.default_rng(0), n_boot=100)
    if not result.distances.empty:
        result.distances.to_csv(out / "discussion_distances.csv", index=False)
        if set(result.distances["task"]) == {"step", "tracking"}:
            fig = draw_discussion_inputs(source)
            fig.savefig(figures_dir(out) / "fig_discussion_inputs.png", dpi=130)
            plt.close(fig)
    result.timings["discussion_s"] = time.perf_counter() - t
    result.timings["simulation_s"] = sum(float(m.get("elapsed_s", 0.0)) for m in manifests.values())
    result.timings["log_writing_s"] = sum(float(m.get("write_s", 0.0)) for m in manifests.values())
    result.timings["total_s"] = time.perf_counter() - started
    write_report(result)
    return result


VERDICT_WORDS = {
    "holds": "holds",
    "fails": "**fails**",
    "inconclusive": "*inconclusive*",
    "not run": "not run",
}


def verdict_counts(verdicts: Sequence[Verdict]) -> dict[str, int]:
    """How many claims hold, fail, are inconclusive or were not run."""
    return {word: sum(v.verdict == word for v in verdicts) for word in VERDICT_WORDS}


def _criterion_record(r) -> dict:
    lo, hi = r.estimate.interval()
    c = r.criterion
    return {
        "statistic": c.name,
        "estimate": _json_number(r.estimate.value),
        "low": _json_number(lo),
        "high": _json_number(hi),
        "operator": c.op,
        "threshold": c.threshold,
        "words": PHRASES[c.phrase][0],
        "verdict": r.verdict,
    }


def _json_number(x: float) -> float | str:
    return x if np.isfinite(x) else ("never" if x > 0 else str(x))


def write_report(result: Reproduction) -> Path:
    """Write ``report.md`` and ``claims.json`` for a reproduction."""
    out = result.out
    counts = verdict_counts(result.verdicts)
    claims = [
        {
            "id": v.claim.id,
            "section": v.claim.section,
            "claim": v.claim.text,
            "verdict": v.verdict,
            "criteria": [_criterion_record(r) for r in v.results],
        }
        for v in result.verdicts
    ]
    (out / "claims.json").write_text(
        json.dumps(
            {
                "seeds": result.n_seeds,
                "bootstrap_replicates": N_BOOT,
                "level": LEVEL,
                "counts": counts,
                "claims": claims,
            },
            indent=1,
        )
    )
    lines = [
        "# Reproduction report",
        "",
        f"esn-fmu {esn_fmu.__version__}, {result.n_seeds} seeds per run, {len(result.stats)} runs, "
        f"{result.timings['total_s']:.0f} s for this report (simulation and Parquet logs "
        f"{result.timings['simulation_s']:.0f} s, of which log writing "
        f"{result.timings['log_writing_s']:.0f} s; "
        f"statistics {result.timings['statistics_s']:.0f} s; figures "
        f"{result.timings['figures_s']:.0f} s; "
        f"Discussion {result.timings['discussion_s']:.0f} s).",
        "",
        f"**{len(result.verdicts)} claims: {counts['holds']} hold, {counts['fails']} fail, "
        f"{counts['inconclusive']} inconclusive**"
        + (f", {counts['not run']} not run" if counts["not run"] else "")
        + ".",
        "",
        "Each criterion encodes the paper's own words with a threshold fixed before the rerun "
        "(`analysis/claims.py`, `PHRASES`). Every measured value has a 95 % seed-bootstrap "
        "interval "
        f"({N_BOOT} replicates, seeds resampled with replacement, the same resampling for every "
        "run so that "
        "ratios of two runs are paired). A criterion holds when its whole interval is on the "
        "claimed side of "
        "the threshold, fails when the whole interval is on the other side, and is inconclusive "
        "when the "
        "interval straddles it; a claim holds when all its criteria hold.",
        "",
        "## Claims",
        "",
        "| id | section | claim | the paper's words, read as | measured [95 % interval] | "
        "criterion | verdict |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for v in result.verdicts:
        words = "; ".join(v.phrases) or "-"
        lines.append(
            f"| {v.claim.id} | {v.claim.section} | {v.claim.text} | {words} | {v.measured} | "
            f"{v.criterion or '-'} | {VERDICT_WORDS[v.verdict]} |"
        )
    lines += ["", "## Figures", ""]
    for name, path in result.figures.items():
        scenario = SCENARIOS[name]
        lines += [
            f"### {scenario.figure} ({name})",
            "",
            f"![{scenario.figure}](figures/{path.name})",
            "",
            f"*{scenario.caption}*",
            "",
        ]
    if not result.mechanism.empty:
        lines += [
            "## Discussion: the mechanism (training data closer to the optimal distribution)",
            "",
            "The RLS trains on the plant's input-output pairs (ū_j, ỹ_{j+1}). Distance of each "
            "sample to the "
            "\"optimal\" one (ESN+FB's pairs from j = 1000 on): ESN+FB's own early pairs (j < "
            "1000), ESN's early "
            "pairs (the same loop without feedback) and each TESN prior's pairs (its prior phase). "
            "2-D "
            "Wasserstein-1 and energy distance, each coordinate divided by the optimal sample's "
            "std; 95 % "
            "seed-bootstrap intervals (`analysis/discussion.py`). Claims 8a and 8b test the "
            "orderings.",
            "",
            "| task | sample | Wasserstein-1 | energy |",
            "| --- | --- | --- | --- |",
        ]
        table = result.mechanism.pivot_table(
            index=["task", "sample"],
            columns="metric",
            values=["distance", "low", "high"],
            sort=False,
        )
        for (task, sample), row in table.iterrows():
            cells = [
                f"{row[('distance', m)]:.3g} [{row[('low', m)]:.3g}, {row[('high', m)]:.3g}]"
                for m in ("wasserstein", "energy")
            ]
            lines.append(f"| {task} | {sample} | {cells[0]} | {cells[1]} |")
        lines += [
            "",
            "![training data early and late](figures/fig_discussion_mechanism.png)",
            "",
            "*The inputs the RLS trains on (top) and its input-output pairs (bottom): ESN+FB's "
            "early pairs "
            "(orange) already lie near the optimal distribution (blue), ESN's early pairs (red) do "
            "not.*",
            "",
        ]
    if not result.distances.empty:
        lines += [
            "## Discussion: how far each TESN prior is from ESN+FB's inputs",
            "",
            "Distance between the inputs each TESN prior applied (its prior phase) and ESN+FB's "
            "applied inputs "
            'on the same task from step 1000 on (the paper\'s "optimal" distribution); 95 % '
            "seed-level "
            "bootstrap intervals (`analysis/discussion.py`).",
            "",
            "| task | prior | Wasserstein-1 | KS | energy |",
            "| --- | --- | --- | --- | --- |",
        ]
        for r in result.distances.itertuples():
            lines.append(
                f"| {r.task} | {r.prior} | {r.wasserstein:.4g} [{r.wasserstein_low:.4g}, "
                f"{r.wasserstein_high:.4g}] | {r.ks:.4g} [{r.ks_low:.4g}, {r.ks_high:.4g}] | "
                f"{r.energy:.4g} [{r.energy_low:.4g}, {r.energy_high:.4g}] |"
            )
        lines += [
            "",
            "| task | ordering claimed by the Discussion | holds |",
            "| --- | --- | --- |",
        ]
        for task, text, holds in ordering_verdicts(result.distances):
            lines.append(f"| {task} | {text} | {'yes' if holds else '**no**'} |")
        if (figures_dir(result.out) / "fig_discussion_inputs.png").is_file():
            lines += [
                "",
                "![discussion inputs](figures/fig_discussion_inputs.png)",
                "",
                "*ESN+FB's applied inputs on the step (a) and tracking (b) tasks, with the TESN "
                "priors "
                "f_sat(N(m, s)) of the paper overlaid.*",
            ]
        lines.append("")
    lines += [
        "## Metrics per run",
        "",
        "Final = the last 20 % of the run; initial = k < 1000; MAE / RMSE = mean absolute / "
        "root-mean-square "
        "tracking error over seeds and steps; band = mean across-seed std of the error; "
        "settling = first step after which the 100-step moving average of the seed-mean |e| stays "
        "below "
        f"{SETTLE['step']} (step task) or {SETTLE['tracking']} (tracking tasks); "
        "feedback share = mean |ū − u^f| / mean |ū|. Formulas: `analysis/metrics.py`.",
        "",
        "| run | final MAE | final RMSE | initial MAE | band (all) | band (initial) | settling "
        "step | feedback share (final) | diverged | time (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for run_id, s in result.stats.items():
        threshold = SETTLE["step"] if RUNS[run_id].reference.name == "step" else SETTLE["tracking"]
        settle = settling_step(s, threshold)
        lines.append(
            f"| {run_id} | {window_mae(s, final_window(s)):.4g} | "
            f"{window_rmse(s, final_window(s)):.4g} | "
            f"{window_mae(s, INITIAL):.4g} | "
            f"{band_width(s, 'e'):.4g} | {band_width(s, 'e', INITIAL):.4g} | "
            f"{settle if settle is not None else 'never'} | "
            f"{feedback_share(s, final_window(s)):.3g} | {s.n_diverged} | "
            f"{result.elapsed[run_id]:.1f} |"
        )
    lines += [
        "",
        "Run settings: `esn-fmu scenarios` lists every run; the choices the paper leaves open are "
        "in the "
        "docs/method.md (section *Choices we made where the paper is vague*).",
        "",
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path

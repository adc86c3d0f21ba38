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
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

import esn_fmu
from esn_fmu.errors import OutputError
from esn_fmu.logs import prepare_output, read_manifest
from esn_fmu.runner import run
from esn_fmu.scenarios import RUNS, SCENARIOS, runs_for

from .claims import INITIAL, THRESHOLDS, Verdict, evaluate_claims
from .discussion import discussion_distances, draw_discussion_inputs, ordering_verdicts
from .figures import draw_scenario
from .loading import SeedStats, seed_stats
from .metrics import band_width, feedback_share, final_window, settling_step, window_mae, window_rmse

__all__ = ["reproduce", "build_report", "Reproduction", "write_report"]

logger = logging.getLogger(__name__)


@dataclass
class Reproduction:
    out: Path
    n_seeds: int
    elapsed: dict[str, float] = field(default_factory=dict)
    distances: pd.DataFrame = field(default_factory=pd.DataFrame)
    stats: dict[str, SeedStats] = field(default_factory=dict)
    verdicts: list[Verdict] = field(default_factory=list)
    figures: dict[str, Path] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)


def reproduce(out: str | Path, *, seeds: int = 1000, only: Sequence[str] | None = None, overwrite: bool = False,
              progress: Callable[[int], None] | None = None, on_run: Callable[[str, int], None] | None = None
              ) -> Reproduction:
    """Run the chosen scenarios (all by default) for ``seeds`` seeds, then :func:`build_report`.

    ``on_run(run_id, seed_steps)`` is called before each run starts (for progress bars).
    """
    started = time.perf_counter()
    run_ids = runs_for(only)
    out = Path(out)
    if out.exists() and not overwrite and any(out.iterdir()):
        raise OutputError(f"output directory {str(out)!r} is not empty; pass --overwrite to replace its results")
    (out / "runs").mkdir(parents=True, exist_ok=True)
    seed_list = list(range(seeds))
    for run_id in run_ids:
        config = RUNS[run_id]
        if on_run is not None:
            on_run(run_id, seeds * config.steps)
        path = prepare_output(out / "runs" / run_id, overwrite=True)
        run(config, seed_list, path, overwrite=True, progress=progress)
    return build_report(out, only=only, started=started)


def build_report(out: str | Path, *, only: Sequence[str] | None = None, started: float | None = None) -> Reproduction:
    """Statistics, figures, claims and ``report.md`` from the runs already in ``out/runs``.

    Used by :func:`reproduce`, and by ``esn-fmu report`` to redraw without simulating again.
    """
    started = time.perf_counter() if started is None else started
    out = Path(out)
    run_ids = runs_for(only)
    missing = [r for r in run_ids if not (out / "runs" / r / "run.json").is_file()]
    if missing:
        raise OutputError(f"{str(out)!r} has no runs {missing}; run 'esn-fmu reproduce' first")
    for sub in ("stats", "figures"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    manifests = {r: read_manifest(out / "runs" / r) for r in run_ids}
    result = Reproduction(out=out, n_seeds=len(next(iter(manifests.values()))["seeds"]))
    result.elapsed = {r: float(m.get("elapsed_s", float("nan"))) for r, m in manifests.items()}
    t = time.perf_counter()
    for run_id in run_ids:
        stats = seed_stats(out / "runs" / run_id)
        stats.to_frame().to_parquet(out / "stats" / f"{run_id}.parquet", index=False)
        result.stats[run_id] = stats
    result.timings["statistics_s"] = time.perf_counter() - t
    t = time.perf_counter()
    for name in (list(only) if only else list(SCENARIOS)):
        scenario = SCENARIOS[name]
        fig = draw_scenario(scenario, result.stats)
        path = out / "figures" / f"{scenario.figure}.png"
        fig.savefig(path, dpi=130)
        plt.close(fig)
        result.figures[name] = path
    result.timings["figures_s"] = time.perf_counter() - t
    result.verdicts = evaluate_claims(result.stats)
    t = time.perf_counter()
    result.distances = discussion_distances(out, rng=np.random.default_rng(0), n_boot=100)
    if not result.distances.empty:
        result.distances.to_csv(out / "discussion_distances.csv", index=False)
        if set(result.distances["task"]) == {"step", "tracking"}:
            fig = draw_discussion_inputs(out)
            fig.savefig(out / "figures" / "fig_discussion_inputs.png", dpi=130)
            plt.close(fig)
    result.timings["discussion_s"] = time.perf_counter() - t
    result.timings["simulation_s"] = sum(float(m.get("elapsed_s", 0.0)) for m in manifests.values())
    result.timings["log_writing_s"] = sum(float(m.get("write_s", 0.0)) for m in manifests.values())
    result.timings["total_s"] = time.perf_counter() - started
    write_report(result)
    return result


def _verdict_word(v: Verdict) -> str:
    return {True: "yes", False: "**no**", None: "not run"}[v.holds]


def write_report(result: Reproduction) -> Path:
    """Write ``report.md`` and ``claims.json`` for a reproduction."""
    out = result.out
    claims = [
        {"id": v.claim.id, "section": v.claim.section, "claim": v.claim.text, "measured": v.measured,
         "criterion": v.criterion, "reproduced": v.holds}
        for v in result.verdicts
    ]
    (out / "claims.json").write_text(json.dumps({"seeds": result.n_seeds, "claims": claims}, indent=1))
    held = sum(v.holds is True for v in result.verdicts)
    failed = sum(v.holds is False for v in result.verdicts)
    lines = [
        "# Reproduction report",
        "",
        f"esn-fmu {esn_fmu.__version__}, {result.n_seeds} seeds per run, {len(result.stats)} runs, "
        f"{result.timings['total_s']:.0f} s for this report (simulation and Parquet logs "
        f"{result.timings['simulation_s']:.0f} s, of which log writing {result.timings['log_writing_s']:.0f} s; "
        f"statistics {result.timings['statistics_s']:.0f} s; figures {result.timings['figures_s']:.0f} s).",
        "",
        f"**{held} claims reproduced, {failed} not reproduced**"
        + (f", {len(result.verdicts) - held - failed} not run" if len(result.verdicts) - held - failed else "")
        + ". Thresholds were fixed before looking at the results (`analysis/claims.py`); none was tuned.",
        "",
        "## Claims",
        "",
        "| id | section | claim | measured | criterion | reproduced |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for v in result.verdicts:
        lines.append(f"| {v.claim.id} | {v.claim.section} | {v.claim.text} | {v.measured} | {v.criterion} | "
                     f"{_verdict_word(v)} |")
    lines += ["", "## Figures", ""]
    for name, path in result.figures.items():
        scenario = SCENARIOS[name]
        lines += [f"### {scenario.figure} ({name})", "", f"![{scenario.figure}](figures/{path.name})", "",
                  f"*{scenario.caption}*", ""]
    if not result.distances.empty:
        lines += [
            "## Discussion: how far each TESN prior is from ESN+FB's inputs",
            "",
            "Distance between the inputs each TESN prior applied (its prior phase) and ESN+FB's applied inputs "
            "on the same task from step 1000 on (the paper's \"optimal\" distribution); 95 % seed-level "
            "bootstrap intervals (`analysis/discussion.py`).",
            "",
            "| task | prior | Wasserstein-1 | KS | energy |",
            "| --- | --- | --- | --- | --- |",
        ]
        for r in result.distances.itertuples():
            lines.append(f"| {r.task} | {r.prior} | {r.wasserstein:.4g} [{r.wasserstein_low:.4g}, "
                         f"{r.wasserstein_high:.4g}] | {r.ks:.4g} [{r.ks_low:.4g}, {r.ks_high:.4g}] | "
                         f"{r.energy:.4g} [{r.energy_low:.4g}, {r.energy_high:.4g}] |")
        lines += ["", "| task | ordering claimed by the Discussion | holds |", "| --- | --- | --- |"]
        for task, text, holds in ordering_verdicts(result.distances):
            lines.append(f"| {task} | {text} | {'yes' if holds else '**no**'} |")
        if (result.out / "figures" / "fig_discussion_inputs.png").is_file():
            lines += ["", "![discussion inputs](figures/fig_discussion_inputs.png)", "",
                      "*ESN+FB's applied inputs on the step (a) and tracking (b) tasks, with the TESN priors "
                      "f_sat(N(m, s)) of the paper overlaid.*"]
        lines.append("")
    lines += [
        "## Metrics per run",
        "",
        "Final = the last 20 % of the run; initial = k < 1000; MAE / RMSE = mean absolute / root-mean-square "
        "tracking error over seeds and steps; band = mean across-seed std of the error; "
        f"settling = first step after which the 100-step moving average of the seed-mean |e| stays below "
        f"{THRESHOLDS['settle_step']} (step task) or {THRESHOLDS['settle_tracking']} (tracking tasks); "
        "feedback share = mean |ū − u^f| / mean |ū|. Formulas: `analysis/metrics.py`.",
        "",
        "| run | final MAE | final RMSE | initial MAE | band (all) | band (initial) | settling step | feedback share (final) | diverged | time (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for run_id, s in result.stats.items():
        threshold = THRESHOLDS["settle_step"] if RUNS[run_id].reference.name == "step" else THRESHOLDS["settle_tracking"]
        settle = settling_step(s, threshold)
        lines.append(
            f"| {run_id} | {window_mae(s, final_window(s)):.4g} | {window_rmse(s, final_window(s)):.4g} | "
            f"{window_mae(s, INITIAL):.4g} | "
            f"{band_width(s, 'e'):.4g} | {band_width(s, 'e', INITIAL):.4g} | {settle if settle is not None else 'never'} | "
            f"{feedback_share(s, final_window(s)):.3g} | {s.n_diverged} | {result.elapsed[run_id]:.1f} |"
        )
    lines += ["", "Run settings: `esn-fmu scenarios` lists every run; the choices the paper leaves open are in the "
              "README (section *Choices we made where the paper is vague*).", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path

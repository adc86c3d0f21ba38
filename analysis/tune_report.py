"""The report of a tune study (``esn-fmu tune`` writes it; :func:`write_report`).

In ``OUT/report/``:

* ``history.png``: every trial's score (failed trials marked at the top) and the best so far;
* ``importances.png``: each searched parameter's importance (Optuna's PED-ANOVA: how much its
  values among the best trials differ from its values over all; deterministic), once at least
  :data:`MIN_TRIALS_FOR_IMPORTANCE` trials finished;
* ``best_vs_given.png``: the configuration as given and the best one on the study's task (seed
  mean and band of ``y`` against the reference, and the applied input), as the paper draws them;
* ``report.md``: the best values against the given ones, the scores, the budget and the study's
  overhead per trial.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from esn_fmu.tuning import DIVERGED_PENALTY, open_study, read_study, trial_run

__all__ = ["write_report", "MIN_TRIALS_FOR_IMPORTANCE", "importances"]

MIN_TRIALS_FOR_IMPORTANCE = 4
"""PED-ANOVA needs a few finished trials to say anything."""


def importances(out: str | Path) -> dict[str, float]:
    """Each searched parameter's importance (Optuna's PED-ANOVA, normalised to sum to 1), by
    name; empty with fewer than :data:`MIN_TRIALS_FOR_IMPORTANCE` finished trials."""
    import optuna

    study = open_study(out)
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    if len(complete) < MIN_TRIALS_FOR_IMPORTANCE:
        return {}
    found = optuna.importance.get_param_importances(
        study, evaluator=optuna.importance.PedAnovaImportanceEvaluator()
    )
    return {name.removeprefix("one_minus_"): float(v) for name, v in found.items()}


def _history(ax, summary: dict[str, Any]) -> None:
    trials = summary["trials"]
    numbers = np.array([t["number"] for t in trials])
    values = np.array([t["value"] if t["state"] == "COMPLETE" else np.nan for t in trials], float)
    ok = np.isfinite(values)
    ax.plot(numbers[ok], values[ok], "o", ms=3.5, color="C0", label="trial")
    best = np.fmin.accumulate(np.where(ok, values, np.inf))
    best[~np.isfinite(best)] = np.nan
    ax.step(numbers, best, where="post", color="C3", lw=1.2, label="best so far")
    failed = numbers[~ok]
    if failed.size:
        top = np.nanmax(values) if ok.any() else 1.0
        ax.plot(failed, np.full(failed.size, top), "x", color="0.4", label="failed")
    if ok.any() and np.nanmax(values) / max(np.nanmin(values), 1e-12) > 50:
        ax.set_yscale("log")  # a wide spread of scores: every trial visible
    ax.set_xlabel("trial")
    ax.set_ylabel("score (transient + final MAE, %)")
    ax.legend(fontsize=8)


def _runs_figure(out: Path, summary: dict[str, Any], path: Path) -> None:
    """The run as given and the best one: each output against its reference, then each input
    applied (seed mean and band), a column per run."""
    import matplotlib.pyplot as plt

    from esn_fmu.logs import layout_of, read_manifest

    from .figures import plot_band, plot_tracking
    from .loading import seed_stats

    chosen = [("as given", summary["given"]), ("best", summary["best"])]
    chosen = [(label, t) for label, t in chosen if t is not None]
    layout = layout_of(read_manifest(trial_run(out, chosen[0][1]["number"])))
    siso = layout.is_siso
    rows = [("output", o) for o in layout.outputs] + [("input", i) for i in layout.inputs]
    fig, axes = plt.subplots(
        len(rows),
        len(chosen),
        figsize=(5.2 * len(chosen), 2.8 * len(rows)),
        squeeze=False,
        constrained_layout=True,
    )
    for j, (label, t) in enumerate(chosen):
        run = trial_run(out, t["number"])
        for row, (role, name) in enumerate(rows):
            ax = axes[row, j]
            element = (
                {}
                if siso
                else (
                    {"output": name, "input": layout.inputs[0]}
                    if role == "output"
                    else {"output": layout.outputs[0], "input": name}
                )
            )
            stats = seed_stats(run, ["y", "y_ref", "u_bar"], **element)
            if role == "output":
                plot_tracking(
                    ax,
                    stats,
                    title=f"{label} (trial {t['number']}): score {t['value']:.3g}, final MAE "
                    f"{t.get('final_mae_pct', math.nan):.3g} %" + ("" if siso else f"; {name}"),
                    from_zero=False,
                )
                continue
            plot_band(
                ax,
                stats.mean["u_bar"],
                stats.std["u_bar"],
                label=r"$\bar u$" + ("" if siso else f" ({name})"),
                color="C2",
                k=stats.k,
            )
            ax.set_xlabel("k")
            ax.set_ylabel("applied input u" + ("" if siso else f" {name}"))
            ax.legend(fontsize=8)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_report(out: str | Path) -> Path:
    """Write ``OUT/report/`` for the study in ``out`` (figures and ``report.md``); returns the
    folder."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    summary = read_study(out)
    where = out / "report"
    where.mkdir(exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    _history(ax, summary)
    fig.savefig(where / "history.png", dpi=90)
    plt.close(fig)
    found = importances(out)
    if found:
        fig, ax = plt.subplots(figsize=(6.4, 0.5 + 0.45 * len(found)), constrained_layout=True)
        names = list(found)[::-1]
        ax.barh(names, [found[n] for n in names], color="C0")
        ax.set_xlabel("importance (PED-ANOVA, normalised)")
        fig.savefig(where / "importances.png", dpi=90)
        plt.close(fig)
    if summary["best"] is not None:
        _runs_figure(out, summary, where / "best_vs_given.png")
    (where / "report.md").write_text(_markdown(summary, found))
    return where


def _markdown(summary: dict[str, Any], found: dict[str, float]) -> str:
    best, given = summary["best"], summary["given"]
    complete = [t for t in summary["trials"] if t["state"] == "COMPLETE"]
    lines = [
        "# Tune report",
        "",
        f"{len(summary['trials'])} trials ({len(summary['trials']) - len(complete)} failed) of "
        f"{len(summary['seeds'])} seeds each, {summary['elapsed_s']:.0f} s in the last call; "
        f"sampler TPE, study seed {summary['study_seed']}.  Score: {summary['objective']}.",
        "",
        "The study's own cost (sampling, scoring, the journal and summaries: the call's wall "
        f"time less its trials' runs): {100 * summary['overhead']:.2g} % of the runs' "
        f"{summary['runs_s']:.1f} s.",
        "",
    ]
    if best is not None:
        lines += [
            "| parameter | as given | best | importance |",
            "| --- | --- | --- | --- |",
        ]
        for name, value in best["params"].items():
            was = "" if given is None else f"{given['params'][name]:.4g}"
            share = f"{found[name]:.2f}" if name in found else ""
            lines.append(f"| {name} | {was} | {value:.4g} | {share} |")
        lines += [
            "",
            "The score is the seeds' mean of transient plus final MAE (a diverged seed counts "
            f"{DIVERGED_PENALTY:g}); the MAE columns are means over the seeds that stayed finite.",
            "",
            "| | trial | score | transient MAE % | final MAE % | diverged |",
        ]
        lines += ["| --- | --- | --- | --- | --- | --- |"]
        for label, t in (("as given", given), ("best", best)):
            if t is None:
                continue
            lines.append(
                f"| {label} | {t['number']} | {t['value']:.4g} | "
                f"{t.get('transient_mae_pct', math.nan):.3g} | "
                f"{t.get('final_mae_pct', math.nan):.3g} | {t.get('diverged', '')} |"
            )
        lines += [
            "",
            "The best configuration is `best.toml`: `esn-fmu run --config best.toml --out RUN`.",
            "",
            "![history](history.png)",
            "",
        ]
        if found:
            lines += ["![importances](importances.png)", ""]
        lines += ["![best against the configuration as given](best_vs_given.png)", ""]
    return "\n".join(lines)

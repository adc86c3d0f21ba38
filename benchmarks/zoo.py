"""The plant zoo: ESN+FB, ESN, TESN and FB on nine unseen plants in engineering units, and ESN+FB
as ``esn-fmu tune`` leaves it.

Every plant is an FMU of ``plant_models.fmus.ZOO``; every run is what a user types with only
``--fmu/--input/--output/--reference`` (``--step-level`` in the plant's units for the step):
the default scaling (``visited``: the actuator's declared range, the output's from the region
the run visits) and the DefaultExperiment's step size.  Four plants declare their output as a
Modelica export does (validity limits, not the operating region).  Per run, over seeds: the
median seed's transient MAE (first 20 % of the steps) and final MAE (last 20 %), in % of the
region the run visits (the step's height from rest, the tracking signal's range:
:func:`esn_fmu.tuning.seed_errors`), the median settling step (the first step after which the
seed's 100-step moving-average |e| stays below 5 % of it), and the diverged seeds, each with a
95 % seed-bootstrap interval.

Then, per plant and task, ESN+FB commissioned (``--commissioning on``: docs/commissioning.md),
``tune`` restarting from it (ESN+FB, ``--tune-trials`` trials of ``--tune-seeds`` seeds that are
not the benchmark's, trial 0 the commissioned configuration) and its best configuration on the
benchmark's seeds; that the study file reproduces the study's best score is checked; the
hand-picked flags where any remain.

Writes ``docs/zoo.md`` (the tables, the target checks and the notes), ``docs/zoo/<plant>.png``
(one figure per plant: seed mean and band of y against the reference, as the paper draws
them) and ``docs/zoo/zoo.csv``.

    python benchmarks/zoo.py                      # 100 seeds, 3,000 steps, 60 trials of 8 seeds
    python benchmarks/zoo.py --seeds 10 --plants dc_motor --tune-trials 10 --out /tmp/zoo
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import logging
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from esn_fmu import (
    TRACKING,
    ControllerConfig,
    FmuPlantConfig,
    RunConfig,
    Step,
    read_log,
    read_manifest,
    run,
)
from esn_fmu.cli import flag_of
from esn_fmu.logs import layout_of
from esn_fmu.tuning import BEST
from esn_fmu.tuning import region_span, seed_errors, tune
from plant_models.fmus import ZOO, build_fmu

STEP_LEVEL = {
    "room_heater": 298.15,
    "dc_motor": 100.0,
    "ph_reactor": 7.0,
    "furnace": 500.0,
    "tank_level": 1.0,
    "pump_level": 2.0,
    "drum_level": 20.0,
    "valve_flow": 30.0,
    "heat_exchanger": 50.0,
}
"""Each plant's step reference in its own units (``--step-level``); the plants start at rest."""
REMEDIES = {
    ("pump_level", "step"): {"k_d": 0.3},
    ("pump_level", "tracking"): {"step_size": 20.0, "k_d": 0.3, "k_p": 0.1},
    ("ph_reactor", "tracking"): {"step_size": 2.0, "k_p": 0.03},
}
"""The flags picked by hand (before ``tune``) where ESN+FB missed the target out of the box (found
by a small search with 10 seeds; this script checks them with the benchmark's seeds).  ``step_size``
is ``--step-size``, the others are the controller's ``--kp``/``--kd`` (per normalised unit)."""
METHODS = ("esn+fb", "esn", "tesn", "fb")
TASKS = ("step", "tracking")
TARGET_FINAL = 3.0
"""The target: the median seed's final MAE at most 3 % of the region the run visits."""
TARGET_DIVERGED = 0.10
SETTLED = 0.05
"""The settling threshold, as a fraction of the region the run visits."""
TUNE_SEEDS_FROM = 10_000
"""``tune``'s seeds start here: never the benchmark's own (0 .. --seeds - 1)."""
MODELICA_STYLE = ("room_heater", "dc_motor", "tank_level", "heat_exchanger")
"""The plants whose output declares what a Modelica export declares (docs/zoo.md)."""
SMOOTHING = 100
N_BOOT = 1000
LEVEL = 0.95


def reference_for(plant: str, task: str):
    return Step(level=STEP_LEVEL[plant]) if task == "step" else TRACKING


def per_seed(path: Path, output: str | None = None) -> pd.DataFrame:
    """One row per seed: transient and final MAE in % of the region the run visits (the step's
    height from the rest output, the tracking signal's range; :func:`esn_fmu.tuning.seed_errors`,
    what ``tune`` scores), settling step (NaN if never), diverged; of ``output`` for a plant
    with several."""
    layout = layout_of(read_manifest(path))
    names = [layout.column("y_ref", output), layout.column("y", output)]
    log = read_log(path, columns=names).rename(columns=dict(zip(names, ["y_ref", "y"])))
    log = log.sort_values(["seed", "k"])
    steps = int(read_manifest(path)["config"]["steps"])
    errors = seed_errors(log, steps)
    rest = float(log.loc[log["k"] == 0, "y"].median())
    span = region_span(log["y_ref"].to_numpy(), rest)
    settle = []
    for _, g in log.groupby("seed", sort=True):
        e = np.abs(g["y_ref"].to_numpy() - g["y"].to_numpy()) / span * 100.0
        smooth = pd.Series(e).rolling(SMOOTHING, min_periods=1).mean().to_numpy()
        above = np.flatnonzero(~(smooth < SETTLED * 100.0))
        settle.append(
            0.0 if above.size == 0 else (np.nan if above[-1] + 1 >= steps else float(above[-1] + 1))
        )
    errors["settle"] = settle
    return errors


def bootstrap(
    values: np.ndarray, statistic, rng: np.random.Generator
) -> tuple[float, float, float]:
    """The statistic and its percentile interval over seeds resampled with replacement."""
    n = len(values)
    idx = rng.integers(0, n, size=(N_BOOT, n))
    reps = np.array([statistic(values[i]) for i in idx])
    tail = (1 - LEVEL) / 2 * 100
    return (
        float(statistic(values)),
        float(np.nanpercentile(reps, tail)),
        float(np.nanpercentile(reps, 100 - tail)),
    )


def _median_settle(x: np.ndarray) -> float:
    """The median settling step, a seed that never settles counting as later than any (NaN if
    most never do)."""
    filled = np.where(np.isnan(x), np.inf, x)
    m = float(np.median(filled))
    return np.nan if np.isinf(m) else m


def summarise(seeds: pd.DataFrame, rng: np.random.Generator) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, column, stat in (
        ("transient", "transient", np.nanmedian),
        ("final", "final", np.nanmedian),
        ("settle", "settle", _median_settle),
        ("diverged", "diverged", np.sum),
    ):
        value, low, high = bootstrap(seeds[column].to_numpy(dtype=float), stat, rng)
        out.update({name: value, f"{name}_low": low, f"{name}_high": high})
    return out


COLUMNS = (*METHODS, "esn+fb (commissioned)", "esn+fb (tuned)")
"""The figure's columns: every method with the paper's settings, and ESN+FB commissioned and as
tune left it."""


def draw(plant: str, runs: dict[tuple[str, str], Path], out: Path) -> Path:
    """One figure per plant: rows step / tracking, one column per method with the paper's
    settings, one for ESN+FB commissioned and one tuned (seed mean and band, as the paper)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.figures import plot_tracking
    from analysis.loading import seed_stats

    fig, axes = plt.subplots(
        len(TASKS),
        len(COLUMNS),
        figsize=(4.0 * len(COLUMNS), 3.0 * len(TASKS)),
        squeeze=False,
        constrained_layout=True,
    )
    model = ZOO[plant]
    unit = next(v.unit for v in model.variables if v.name == "y")
    for i, task in enumerate(TASKS):
        for j, method in enumerate(COLUMNS):
            ax = axes[i, j]
            if (task, method) not in runs:
                ax.set_axis_off()
                continue
            plot_tracking(
                ax,
                seed_stats(runs[(task, method)], ["y", "y_ref"]),
                title=f"{method.upper()}, {task}",
                from_zero=False,
            )
            ax.set_ylabel(f"y [{unit}]")
    fig.suptitle(f"{plant}: {model.description}", fontsize=10)
    path = out / f"{plant}.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def fmt(row: pd.Series, name: str, digits: str = ".3g") -> str:
    value, low, high = row[name], row[f"{name}_low"], row[f"{name}_high"]
    if name == "settle":
        show = lambda x: "never" if not np.isfinite(x) else f"{x:.0f}"  # noqa: E731
        return f"{show(value)} [{show(low)}, {show(high)}]"
    if name == "diverged":
        return f"{value:.0f} [{low:.0f}, {high:.0f}]"
    return f"{value:{digits}} [{low:{digits}}, {high:{digits}}]"


def _met(row: pd.Series, seeds: int) -> bool:
    return bool(row["final"] <= TARGET_FINAL and row["diverged"] <= TARGET_DIVERGED * seeds)


def write_markdown(
    table: pd.DataFrame, args: argparse.Namespace, elapsed: float, path: Path, notes: str
) -> None:
    defaults = table[table["method"].isin(METHODS)]
    lines = [
        "# The plant zoo",
        "",
        "Nine plants esn-fmu has never seen, written with the project's C FMU framework "
        "(`plant_models/fmu/zoo/`, `plant_models.fmus.ZOO`), each in engineering units with its "
        "input's unit and actuator range and a DefaultExperiment, as tool exports give them.  "
        f"Four ({', '.join(MODELICA_STYLE)}) declare their output as a Modelica export does: "
        "validity limits, not the operating region (a temperature `min=0 nominal=300` and no "
        "max, a speed with only a nominal, a height `min=0`, a Celsius temperature with only its "
        "unit); the others declare the range they run in.  Every run is what a user types with "
        "nothing but the FMU and the reference, with the paper's settings (`--commissioning off`; "
        "commissioning, the default since, is measured on the same plants in "
        "[commissioning.md](commissioning.md)):",
        "",
        "```",
        "esn-fmu run --fmu PLANT.fmu --method METHOD --reference step --step-level L "
        "--commissioning off --out r",
        "esn-fmu run --fmu PLANT.fmu --method METHOD --reference tracking --commissioning off "
        "--out r",
        "```",
        "",
        "so the default scaling (`--scaling visited`, docs/fmu.md) maps the output from the "
        "region the run visits and the actuator from its declared range, and the "
        "DefaultExperiment gives the step size.  `tracking` is the paper's signal on the "
        "normalised range: its region is what the plant reaches, identified by a short "
        "open-loop excitation across the actuator's range.",
        "",
        f"Made by `python benchmarks/zoo.py --seeds {args.seeds} --steps {args.steps} "
        f"--tune-trials {args.tune_trials} --tune-seeds {args.tune_seeds}` "
        f"({elapsed / 60:.1f} minutes on the 2-core machine).  Errors are in % of the region "
        "the run visits (the step's height from the rest output, the tracking signal's range); "
        "each cell is the median seed's value (the diverged seeds' count) with its 95 % "
        "seed-bootstrap interval.  Transient: the first 20 % of the steps; final: the last "
        f"20 %; settling: the first step after which the seed's {SMOOTHING}-step moving-average "
        f"|e| stays below {SETTLED:.0%} of the region (never: it does not within the run).",
        "",
        "## Every method with the paper's settings",
        "",
        "| plant | task | method | transient MAE % | final MAE % | settling step | diverged |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for _, row in defaults.iterrows():
        lines.append(
            f"| {row['plant']} | {row['task']} | {row['method'].upper()} | "
            f"{fmt(row, 'transient')} | {fmt(row, 'final')} | {fmt(row, 'settle')} | "
            f"{fmt(row, 'diverged')} |"
        )
    esnfb = table[table["method"].str.startswith("esn+fb")]
    n_default = n_commissioned = n_tuned = n_pairs = 0
    lines += [
        "",
        "## ESN+FB: the paper's settings, commissioned, tuned, and by hand",
        "",
        f"The target: ESN+FB's median final MAE ≤ {TARGET_FINAL:g} % and ≤ "
        f"{TARGET_DIVERGED:.0%} of the seeds diverged.  Per plant and task: the paper's "
        "settings (nothing but the FMU and the reference, `--commissioning off`); commissioned "
        "(the same, commissioning on: [commissioning.md](commissioning.md)); `esn-fmu tune` "
        f"restarting from the commissioned settings (ESN+FB, {args.tune_trials} trials of "
        f"{args.tune_seeds} seeds {TUNE_SEEDS_FROM}.. that the benchmark does not use, trial 0 "
        "the commissioned configuration, the P-D gains searched two decades around it; the "
        "study's best configuration then run on the benchmark's seeds); and the flags picked by "
        "hand before `tune` existed, where any were needed.  *reproduced*: `esn-fmu run "
        "--config best.toml` on the study's seeds scores exactly the study's best.",
        "",
        "| plant | task | ESN+FB | settings | transient MAE % | final MAE % | diverged | target |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (plant, task), group in esnfb.groupby(["plant", "task"], sort=False):
        n_pairs += 1
        for _, row in group.iterrows():
            kind = {
                "esn+fb": "paper's settings",
                "esn+fb (commissioned)": "commissioned",
                "esn+fb (tuned)": "tuned",
                "esn+fb (flags)": "by hand",
            }[row["method"]]
            ok = _met(row, args.seeds)
            n_default += kind == "paper's settings" and ok
            n_commissioned += kind == "commissioned" and ok
            n_tuned += kind == "tuned" and ok
            settings = f"`{row['flags']}`" if isinstance(row.get("flags"), str) else ""
            if kind == "tuned":
                settings += (
                    f" (score {row['tune_score']:.3g} vs {row['tune_given']:.3g} as given; "
                    f"{'reproduced' if row['reproduced'] else '**not reproduced**'})"
                )
            lines.append(
                f"| {plant} | {task} | {kind} | {settings} | {fmt(row, 'transient')} | "
                f"{fmt(row, 'final')} | {row['diverged']:.0f} / {args.seeds} | "
                f"{'met' if ok else '**not met**'} |"
            )
    tuned = table[table["method"] == "esn+fb (tuned)"]
    lines += [
        "",
        f"**With the paper's settings: {n_default} of {n_pairs} pairs meet the target; "
        f"commissioned: {n_commissioned} of {n_pairs}; tuned from the commissioned settings: "
        f"{n_tuned} of {n_pairs}.**",
    ]
    if len(tuned):
        lines += [
            "",
            f"`tune`'s own cost (sampling, scoring, the journal; the call's wall time less its "
            f"trials' runs), trials in this process: median {100 * tuned['overhead'].median():.2g}"
            f" % of the runs' time (range {100 * tuned['overhead'].min():.2g} to "
            f"{100 * tuned['overhead'].max():.2g} %), {tuned['tune_s'].median():.0f} s per study.",
        ]
    lines += [
        "",
        notes.strip(),
        "",
        "The zoo's plants with several inputs and outputs (the quadruple tank in both settings, "
        "the two-zone and the mixing plant) have their own page, per output: "
        "[docs/zoo_mimo.md](zoo_mimo.md) (`python benchmarks/zoo_mimo.py`).",
        "",
        "## Figures",
        "",
    ]
    for plant in table["plant"].unique():
        lines += [f"![{plant}](zoo/{plant}.png)", ""]
    path.write_text("\n".join(lines))


NOTES_FILE = Path(__file__).with_name("zoo_notes.md")
"""The hand-written findings ``docs/zoo.md`` carries below the tables (kept beside this script)."""


def _flags_of(params: dict[str, float], step: float) -> str:
    """A tuned configuration as the flags that set it."""
    out = [
        f"{flag_of(k)} {v:.6g}" if k == "forgetting_factor" else f"{flag_of(k)} {v:.3g}"
        for k, v in params.items()
        if k != "step_factor"  # a multiple of the FMU's step: --step-size, below
    ]
    if "step_factor" in params:
        out.append(f"--step-size {step * params['step_factor']:g}")
    return " ".join(out)


def _chosen(out: Path) -> str:
    """What commissioning chose for a run, as the flags that would set it (run.json's record)."""
    record = read_manifest(out)["commissioning"]
    chosen = record["settings"]
    step = chosen["step_factor"] * record["experiment"]["step_size"]
    return f"--kp {chosen['k_p']:.3g} --kd {chosen['k_d']:.3g} --step-size {step:g}"


def _tune_pair(fmu: FmuPlantConfig, plant: str, task: str, args, where: Path) -> dict:
    """``tune`` for one plant and task, its study file checked to reproduce the best score; the
    best configuration."""
    from esn_fmu.tuning import score_run, read_study

    config = RunConfig(
        method="esn+fb", plant=fmu, reference=reference_for(plant, task), steps=args.steps
    )
    seeds = range(TUNE_SEEDS_FROM, TUNE_SEEDS_FROM + args.tune_seeds)
    study = where / plant / f"{task}-tune"
    started = time.perf_counter()
    result = tune(
        config,
        study,
        trials=args.tune_trials,
        seeds=seeds,
        overwrite=True,
        run_options={"executor": "inprocess", "isolate": False},
    )
    tune_s = time.perf_counter() - started
    again = where / plant / f"{task}-tune-again"
    run(RunConfig.from_toml(study / BEST), seeds, again, overwrite=True, isolate=False)
    reproduced = score_run(again, args.steps)[0] == result.best_value
    summary = read_study(study)
    return {
        "config": result.best_config,
        "flags": _flags_of(result.best_params, summary["own_step_size"] or 1.0),
        "tune_score": result.best_value,
        "tune_given": result.default_value,
        "reproduced": reproduced,
        "overhead": result.overhead,
        "tune_s": tune_s,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--plants", nargs="+", default=list(ZOO), choices=list(ZOO))
    p.add_argument("--tune-trials", type=int, default=60, help="tune's budget per plant and task")
    p.add_argument("--tune-seeds", type=int, default=8, help="seeds per tune trial")
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "docs")
    p.add_argument("--keep", type=Path, help="keep the runs here (default: a temporary directory)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    warnings.filterwarnings("ignore", "All-NaN slice", RuntimeWarning)  # seeds that never settle
    started = time.perf_counter()
    figures = args.out / "zoo"
    figures.mkdir(parents=True, exist_ok=True)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(22)))
    rows = []

    def measure(out: Path, config: RunConfig, plant: str, task: str, method: str, **extra):
        run(config, range(args.seeds), out, overwrite=True, isolate=False, chunk_size=50)
        row = {
            "plant": plant,
            "task": task,
            "method": method,
            **extra,
            **summarise(per_seed(out), rng),
        }
        rows.append(row)
        print(
            f"{plant:15s} {task:8s} {method:15s} final {row['final']:8.3g} %  transient "
            f"{row['transient']:8.3g} %  settle {row['settle']:6.0f}  diverged "
            f"{row['diverged']:.0f}",
            flush=True,
        )

    with tempfile.TemporaryDirectory(prefix="esn-fmu-zoo-") as tmp:
        where = args.keep or Path(tmp)
        for plant in args.plants:
            # the paper's settings (commissioned runs: benchmarks/commissioning.py)
            fmu = FmuPlantConfig(path=build_fmu(plant, 2), commissioning="off")
            commissioned = replace(fmu, commissioning="on")
            runs = {}
            for task in TASKS:
                for method in METHODS:
                    out = where / plant / f"{task}-{method}"
                    config = RunConfig(
                        method=method,
                        plant=fmu,
                        reference=reference_for(plant, task),
                        steps=args.steps,
                    )
                    measure(out, config, plant, task, method)
                    runs[(task, method)] = out
                out = where / plant / f"{task}-esn+fb-commissioned"
                config = RunConfig(
                    method="esn+fb",
                    plant=commissioned,
                    reference=reference_for(plant, task),
                    steps=args.steps,
                )
                measure(out, config, plant, task, "esn+fb (commissioned)")
                rows[-1]["flags"] = _chosen(out)
                runs[(task, "esn+fb (commissioned)")] = out
                if args.tune_trials > 0:
                    found = _tune_pair(commissioned, plant, task, args, where)
                    out = where / plant / f"{task}-esn+fb-tuned"
                    config = found.pop("config")
                    measure(out, config, plant, task, "esn+fb (tuned)", **found)
                    runs[(task, "esn+fb (tuned)")] = out
                remedy = REMEDIES.get((plant, task))
                if remedy is None:
                    continue
                settings = dict(remedy)
                step = settings.pop("step_size", None)
                config = RunConfig(
                    method="esn+fb",
                    reference=reference_for(plant, task),
                    steps=args.steps,
                    plant=fmu if step is None else replace(fmu, step_size=step),
                    controller=ControllerConfig(**settings),
                )
                flags = " ".join(f"{flag_of(k)} {v:g}" for k, v in remedy.items())
                measure(
                    where / plant / f"{task}-esn+fb-flags",
                    config,
                    plant,
                    task,
                    "esn+fb (flags)",
                    flags=flags,
                )
            draw(plant, runs, figures)
    table = pd.DataFrame(rows)
    table.to_csv(figures / "zoo.csv", index=False, float_format="%.6g")
    notes = NOTES_FILE.read_text() if NOTES_FILE.is_file() else ""
    write_markdown(table, args, time.perf_counter() - started, args.out / "zoo.md", notes)
    print(
        f"wrote {args.out / 'zoo.md'} and {len(args.plants)} figures in {figures}", file=sys.stderr
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

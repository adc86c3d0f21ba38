"""The plant zoo: ESN+FB, ESN, TESN and FB on nine unseen plants in engineering units (issue 22).

Every plant is an FMU of ``plant_models.fmus.ZOO``; every run is what a user types with only
``--fmu/--input/--output/--reference`` (``--step-level`` in the plant's units for the step):
the declared ranges choose the scaling and the actuator's limits, the DefaultExperiment the
step size.  Per run, over seeds: the median seed's transient MAE (first 20 % of the steps) and
final MAE (last 20 %), in % of the step (of the reference's range for tracking), the median
settling step (the first step after which the seed's 100-step moving-average |e| stays below
5 % of the step), and the diverged seeds, each with a 95 % seed-bootstrap interval.

Writes ``docs/zoo.md`` (the table, the target check and the notes), ``docs/zoo/<plant>.png``
(one figure per plant: seed mean and band of y against the reference, as the paper draws
them) and ``docs/zoo/zoo.csv``.

    python benchmarks/zoo.py                      # 100 seeds, 3,000 steps (about 10 minutes here)
    python benchmarks/zoo.py --seeds 10 --plants dc_motor --out /tmp/zoo
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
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
"""Where ESN+FB misses the target out of the box: the settings that make it work (found by a
small search with 10 seeds; this script checks them with the benchmark's seeds).  ``step_size``
is ``--step-size``, the others are the controller's ``--kp``/``--kd`` (per normalised unit)."""
FLAGS = {"step_size": "--step-size", "k_p": "--kp", "k_d": "--kd"}
METHODS = ("esn+fb", "esn", "tesn", "fb")
TASKS = ("step", "tracking")
TARGET_FINAL = 3.0
"""Issue 22's target: the median seed's final MAE at most 3 % of the step (of the reference's
range)."""
TARGET_DIVERGED = 0.10
SETTLED = 0.05
"""The settling threshold, as a fraction of the step (of the reference's range)."""
SMOOTHING = 100
N_BOOT = 1000
LEVEL = 0.95


def reference_for(plant: str, task: str):
    return Step(level=STEP_LEVEL[plant]) if task == "step" else TRACKING


def scale_of(log: pd.DataFrame, plant: str, task: str) -> float:
    """What the errors are a percentage of: the step's height from the rest output, or the
    reference's range."""
    if task == "step":
        y0 = log.loc[log["k"] == 0, "y"].median()
        return abs(STEP_LEVEL[plant] - y0)
    return float(log["y_ref"].max() - log["y_ref"].min())


def per_seed(path: Path, plant: str, task: str) -> pd.DataFrame:
    """One row per seed: transient and final MAE (% of the scale), settling step (NaN if never),
    diverged."""
    log = read_log(path, columns=["y_ref", "y"])
    scale = scale_of(log, plant, task)
    steps = int(read_manifest(path)["config"]["steps"])
    fifth = steps // 5
    rows = []
    for seed, g in log.groupby("seed", sort=True):
        e = np.abs(g["y_ref"].to_numpy() - g["y"].to_numpy()) / scale * 100.0
        diverged = not np.isfinite(e).all()
        smooth = pd.Series(e).rolling(SMOOTHING, min_periods=1).mean().to_numpy()
        above = np.flatnonzero(~(smooth < SETTLED * 100.0))
        settle = (
            0.0 if above.size == 0 else (np.nan if above[-1] + 1 >= steps else float(above[-1] + 1))
        )
        rows.append(
            {
                "seed": seed,
                "transient": np.nanmean(e[:fifth]) if not diverged else np.nan,
                "final": np.nanmean(e[-fifth:]) if not diverged else np.nan,
                "settle": settle,
                "diverged": diverged,
            }
        )
    return pd.DataFrame(rows)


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


def draw(plant: str, runs: dict[tuple[str, str], Path], out: Path) -> Path:
    """One figure per plant: rows step / tracking, one column per method (seed mean and band, as
    the paper)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.figures import plot_tracking
    from analysis.loading import seed_stats

    fig, axes = plt.subplots(
        len(TASKS),
        len(METHODS),
        figsize=(4.2 * len(METHODS), 3.0 * len(TASKS)),
        squeeze=False,
        constrained_layout=True,
    )
    model = ZOO[plant]
    unit = next(v.unit for v in model.variables if v.name == "y")
    for i, task in enumerate(TASKS):
        for j, method in enumerate(METHODS):
            ax = axes[i, j]
            plot_tracking(
                ax,
                seed_stats(runs[(task, method)], ["y", "y_ref"]),
                title=f"{method.upper()}, {task}",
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


def write_markdown(
    table: pd.DataFrame, args: argparse.Namespace, elapsed: float, path: Path, notes: str
) -> None:
    lines = [
        "# The plant zoo",
        "",
        "Nine plants esn-fmu has never seen, written with the project's C FMU framework "
        "(`plant_models/fmu/zoo/`, `plant_models.fmus.ZOO`), each in engineering units and "
        "declaring its "
        "input's and output's unit, min, max and nominal and a DefaultExperiment, as tool exports "
        "do. "
        "Every run is what a user types with nothing but the FMU and the reference:",
        "",
        "```",
        "esn-fmu run --fmu PLANT.fmu --method METHOD --reference step --step-level L --out r",
        "esn-fmu run --fmu PLANT.fmu --method METHOD --reference tracking --out r",
        "```",
        "",
        "so the declared ranges choose the scaling (`--scaling declared`) and the actuator's "
        "limits, and the "
        "DefaultExperiment the step size.  `tracking` is the paper's signal on the normalised "
        "range, i.e. "
        "from 0.2/7 to 6.4/7 of the output's declared range.",
        "",
        f"Made by `python benchmarks/zoo.py --seeds {args.seeds} --steps {args.steps}` "
        f"({elapsed / 60:.1f} minutes on the 2-core machine).  Errors are in % of the step's "
        "height from the "
        "rest output (of the reference's range for tracking); each cell is the median seed's value "
        "(the "
        "diverged seeds' count) with its 95 % seed-bootstrap interval.  Transient: the first 20 % "
        "of the "
        "steps; final: the last 20 %; settling: the first step after which the seed's "
        f"{SMOOTHING}-step "
        f"moving-average |e| stays below {SETTLED:.0%} of the step (never: it does not within the "
        "run).",
        "",
        "| plant | task | method | transient MAE % | final MAE % | settling step | diverged |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for _, row in table[table["method"] != "esn+fb (flags)"].iterrows():
        lines.append(
            f"| {row['plant']} | {row['task']} | {row['method'].upper()} | {fmt(row, 'transient')} "
            "| "
            f"{fmt(row, 'final')} | {fmt(row, 'settle')} | {fmt(row, 'diverged')} |"
        )
    lines += [
        "",
        "## The target: ESN+FB out of the box",
        "",
        f"Issue 22 asks, on every plant and task, for ESN+FB's median final MAE ≤ {TARGET_FINAL:g} "
        "% and ≤ "
        f"{TARGET_DIVERGED:.0%} of the seeds diverged.",
        "",
        "| plant | task | median final MAE % | diverged | target |",
        "| --- | --- | --- | --- | --- |",
    ]
    for _, row in table[table["method"] == "esn+fb"].iterrows():
        ok = row["final"] <= TARGET_FINAL and row["diverged"] <= TARGET_DIVERGED * args.seeds
        lines.append(
            f"| {row['plant']} | {row['task']} | {row['final']:.3g} | {row['diverged']:.0f} / "
            f"{args.seeds} | "
            f"{'met' if ok else '**not met**'} |"
        )
    fixed = table[table["method"] == "esn+fb (flags)"]
    if len(fixed):
        lines += [
            "",
            "Where the target is not met out of the box, these flags meet it (ESN+FB, the same "
            "seeds):",
            "",
            "| plant | task | flags | median final MAE % | diverged | target |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for _, row in fixed.iterrows():
            ok = row["final"] <= TARGET_FINAL and row["diverged"] <= TARGET_DIVERGED * args.seeds
            lines.append(
                f"| {row['plant']} | {row['task']} | `{row['flags']}` | {fmt(row, 'final')} | "
                f"{row['diverged']:.0f} / {args.seeds} | {'met' if ok else '**not met**'} |"
            )
    lines += ["", notes.strip(), "", "## Figures", ""]
    for plant in table["plant"].unique():
        lines += [f"![{plant}](zoo/{plant}.png)", ""]
    path.write_text("\n".join(lines))


NOTES_FILE = Path(__file__).with_name("zoo_notes.md")
"""The hand-written findings ``docs/zoo.md`` carries below the tables (kept beside this script)."""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--plants", nargs="+", default=list(ZOO), choices=list(ZOO))
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "docs")
    p.add_argument("--keep", type=Path, help="keep the runs here (default: a temporary directory)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    started = time.perf_counter()
    figures = args.out / "zoo"
    figures.mkdir(parents=True, exist_ok=True)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(22)))
    rows = []
    with tempfile.TemporaryDirectory(prefix="esn-fmu-zoo-") as tmp:
        where = args.keep or Path(tmp)
        for plant in args.plants:
            fmu = FmuPlantConfig(path=build_fmu(plant, 2))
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
                    run(
                        config, range(args.seeds), out, overwrite=True, isolate=False, chunk_size=50
                    )
                    runs[(task, method)] = out
                    row = {
                        "plant": plant,
                        "task": task,
                        "method": method,
                        **summarise(per_seed(out, plant, task), rng),
                    }
                    rows.append(row)
                    print(
                        f"{plant:15s} {task:8s} {method:7s} final {row['final']:8.3g} %  transient "
                        f"{row['transient']:8.3g} %  settle {row['settle']:6.0f}  diverged "
                        f"{row['diverged']:.0f}",
                        flush=True,
                    )
            for task in TASKS:
                remedy = REMEDIES.get((plant, task))
                if remedy is None:
                    continue
                settings = dict(remedy)
                step = settings.pop("step_size", None)
                out = where / plant / f"{task}-esn+fb-flags"
                config = RunConfig(
                    method="esn+fb",
                    reference=reference_for(plant, task),
                    steps=args.steps,
                    plant=fmu if step is None else FmuPlantConfig(path=fmu.path, step_size=step),
                    controller=ControllerConfig(**settings),
                )
                run(config, range(args.seeds), out, overwrite=True, isolate=False, chunk_size=50)
                flags = " ".join(f"{FLAGS[k]} {v:g}" for k, v in remedy.items())
                row = {
                    "plant": plant,
                    "task": task,
                    "method": "esn+fb (flags)",
                    "flags": flags,
                    **summarise(per_seed(out, plant, task), rng),
                }
                rows.append(row)
                print(
                    f"{plant:15s} {task:8s} esn+fb {flags}: final {row['final']:8.3g} %", flush=True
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

"""The zoo's plants with several inputs and outputs: ESN+FB, ESN, TESN and FB on the quadruple
tank (both settings), the two-zone and the mixing plant as FMUs, per output.

Every run is what a user types with only ``--fmu/--input/--output/--reference``: the plant's FMU
of ``plant_models.fmus.MIMO_ZOO`` (FMI 2, co-simulation), a step of one level per output
(``--step-level a,b``) or the tracking signal per output (the default reference), each input
paired with the output of its index, the default scaling and the DefaultExperiment's step size.
Then ESN+FB (and FB) with the settings ``docs/mimo.md`` found for the two plants that pairing
cannot close: the mixing tank's decoupling gain matrix, the P+ tank's crosswise pairing at a low
gain.  Per run and output, over seeds: the median seed's transient MAE (first 20 % of the steps)
and final MAE (last 20 %), in % of the region the output's reference visits (the step's height
from rest, the tracking signal's range), the median settling step and the diverged seeds, each
with a 95 % seed-bootstrap interval (:mod:`benchmarks.zoo`'s measures, one output at a time).

Writes ``docs/zoo_mimo.md`` (what ``docs/zoo.md`` and ``docs/mimo.md`` link),
``docs/zoo/mimo-<plant>.png`` (seed mean and band of each output against its reference) and
``docs/zoo/zoo_mimo.csv``.

    python benchmarks/zoo_mimo.py                 # 100 seeds, 3,000 steps
    python benchmarks/zoo_mimo.py --seeds 10 --plants quadruple_tank --out /tmp/zoo
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from esn_fmu import ControllerConfig, FmuPlantConfig, RunConfig, Step, run
from plant_models.fmus import MIMO_ZOO, build_fmu
from plant_models.mimo import mimo_model

sys.path.insert(0, str(Path(__file__).resolve().parent))
from zoo import (  # noqa: E402  (the SISO zoo's measures, one output at a time)
    METHODS,
    SETTLED,
    SMOOTHING,
    TARGET_DIVERGED,
    TARGET_FINAL,
    fmt,
    per_seed,
    summarise,
)

STEP_LEVELS = {
    "quadruple_tank": (14.0, 11.0),
    "quadruple_tank_nmp": (14.0, 12.0),
    "two_zone": (300.0, 296.0),
    "mixing_tank": (1.2, 55.0),
}
"""Each plant's step, one level per output in its units (the plants start at rest)."""
TASKS = ("step", "tracking")
REMEDIES = {
    ("mixing_tank", "step"): {"gain_p": ((1.0, 1.0), (1.0, -1.0)), "k_p": 1e-2, "k_d": 1e-4},
    ("quadruple_tank_nmp", "step"): {"pairing": (1, 0), "k_p": 1e-4, "k_d": 0.0},
}
"""The P-D law docs/mimo.md found where the pairing by index cannot close the loop."""


def _flags(settings: dict) -> str:
    out = []
    for key, value in settings.items():
        if key == "gain_p":
            out.append("--gain-p '" + ";".join(",".join(f"{g:g}" for g in r) for r in value) + "'")
        elif key == "pairing":
            out.append("--pairing " + ",".join(str(i) for i in value))
        else:
            out.append(f"--{key.replace('_', '')} {value:g}")
    return " ".join(out)


def draw(plant: str, runs: dict[tuple[str, str], Path], out: Path) -> Path:
    """One figure per plant: a row per task and output, a column per run (seed mean and band of
    the output against its reference, as the paper draws them)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from analysis.figures import plot_tracking
    from analysis.loading import seed_stats

    model = mimo_model(plant)
    columns = list(dict.fromkeys(method for _, method in runs))
    rows = [(task, o) for task in TASKS for o in model.outputs]
    fig, axes = plt.subplots(
        len(rows),
        len(columns),
        figsize=(3.6 * len(columns), 2.6 * len(rows)),
        squeeze=False,
        constrained_layout=True,
    )
    for i, (task, output) in enumerate(rows):
        for j, method in enumerate(columns):
            ax = axes[i, j]
            if (task, method) not in runs:
                ax.set_axis_off()
                continue
            stats = seed_stats(
                runs[(task, method)], ["y", "y_ref"], output=output.name, input=model.inputs[0].name
            )
            plot_tracking(ax, stats, title=f"{method}, {task}", from_zero=False)
            ax.set_ylabel(f"{output.name} [{output.unit}]")
    fig.suptitle(f"{plant}: {model.description}", fontsize=9)
    path = out / f"mimo-{plant}.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def write_markdown(table: pd.DataFrame, args: argparse.Namespace, elapsed: float, path: Path):
    lines = [
        "# The zoo's plants with several inputs and outputs",
        "",
        "[zoo](zoo.md) · [MIMO](mimo.md)",
        "",
        "The four MIMO plants of `plant_models.fmus.MIMO_ZOO` as FMI 2 co-simulation FMUs, every "
        "run what a user types with nothing but the FMU, its inputs and outputs and the "
        "reference:",
        "",
        "```",
        "esn-fmu run --fmu PLANT.fmu --input v1,v2 --output h1,h2 --method METHOD "
        "--reference step --step-level 14,11 --out r",
        "esn-fmu run --fmu PLANT.fmu --input v1,v2 --output h1,h2 --method METHOD "
        "--reference tracking --out r",
        "```",
        "",
        "(each input paired with the output of its index; `tracking`: the tracking signal per "
        "output, on each output's normalised range, whose plant units are what the output "
        "reaches when the FMU is driven open loop through the corners of the inputs' ranges, "
        "[docs/mimo.md](mimo.md#references-per-output)).  Then ESN+FB and FB with the P-D law "
        "docs/mimo.md found for the two plants that pairing cannot close.",
        "",
        f"Made by `python benchmarks/zoo_mimo.py --seeds {args.seeds} --steps {args.steps}` "
        f"({elapsed / 60:.1f} minutes on the 2-core machine).  Per output: errors in % of the "
        "region its reference visits (the step's height from the rest output, the tracking "
        "signal's range), each cell the median seed's value (the diverged seeds' count) with "
        "its 95 % seed-bootstrap interval.  Transient: the first 20 % of the steps; final: the "
        f"last 20 %; settling: the first step after which the seed's {SMOOTHING}-step "
        f"moving-average |e| stays below {SETTLED:.0%} of the region.  Target (issue 33): "
        f"ESN+FB's final MAE ≤ {TARGET_FINAL:g} % of each output's step, ≤ "
        f"{TARGET_DIVERGED:.0%} of the seeds diverged.",
        "",
        "| plant | task | method | P-D law | output | transient MAE % | final MAE % | settling "
        "step | diverged | target |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (plant, task, method, law), group in table.groupby(
        ["plant", "task", "method", "law"], sort=False
    ):
        met = (group["final"] <= TARGET_FINAL).all() and (
            group["diverged"] <= TARGET_DIVERGED * args.seeds
        ).all()
        target = ("met" if met else "**not met**") if method.startswith("ESN+FB") else ""
        target = target if task == "step" else ""
        for _, row in group.iterrows():
            lines.append(
                f"| {plant} | {task} | {method} | {law} | {row['output']} | "
                f"{fmt(row, 'transient')} | {fmt(row, 'final')} | {fmt(row, 'settle')} | "
                f"{fmt(row, 'diverged')} | {target} |"
            )
    lines += ["", "## Figures", ""]
    for plant in table["plant"].unique():
        lines += [f"![{plant}](zoo/mimo-{plant}.png)", ""]
    path.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--plants", nargs="+", default=list(MIMO_ZOO), choices=list(MIMO_ZOO))
    p.add_argument("--out", type=Path, default=Path(__file__).resolve().parent.parent / "docs")
    p.add_argument("--keep", type=Path, help="keep the runs here (default: a temporary directory)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.ERROR)
    warnings.filterwarnings("ignore", "All-NaN slice", RuntimeWarning)  # seeds that never settle
    started = time.perf_counter()
    figures = args.out / "zoo"
    figures.mkdir(parents=True, exist_ok=True)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(33)))
    rows = []
    with tempfile.TemporaryDirectory(prefix="esn-fmu-zoo-mimo-") as tmp:
        where = args.keep or Path(tmp)
        for plant in args.plants:
            model = mimo_model(plant)
            fmu = FmuPlantConfig(
                path=build_fmu(plant, 2),
                inputs=tuple(s.name for s in model.inputs),
                outputs=tuple(s.name for s in model.outputs),
                commissioning="off",  # the paper's settings (commissioning: docs/commissioning.md)
            )
            runs = {}
            for task in TASKS:
                reference = {"reference": Step(level=STEP_LEVELS[plant])} if task == "step" else {}
                cases = [(method, {}) for method in METHODS]
                remedy = REMEDIES.get((plant, task))
                if remedy is not None:
                    cases += [("esn+fb", remedy), ("fb", remedy)]
                for method, settings in cases:
                    label = method.upper() + (" (by hand)" if settings else "")
                    out = where / plant / f"{task}-{label}"
                    config = RunConfig(
                        method=method,
                        plant=fmu,
                        steps=args.steps,
                        controller=ControllerConfig(**settings),
                        **reference,
                    )
                    run(
                        config, range(args.seeds), out, overwrite=True, isolate=False, chunk_size=50
                    )
                    runs[(task, label)] = out
                    for output in fmu.outputs:
                        row = {
                            "plant": plant,
                            "task": task,
                            "method": label,
                            "law": _flags(settings) if settings else "by index",
                            "output": output,
                            **summarise(per_seed(out, output), rng),
                        }
                        rows.append(row)
                        print(
                            f"{plant:19s} {task:8s} {label:16s} {output:6s} final "
                            f"{row['final']:8.3g} %  transient {row['transient']:8.3g} %  "
                            f"diverged {row['diverged']:.0f}",
                            flush=True,
                        )
            draw(plant, runs, figures)
    table = pd.DataFrame(rows)
    table.to_csv(figures / "zoo_mimo.csv", index=False, float_format="%.6g")
    write_markdown(table, args, time.perf_counter() - started, args.out / "zoo_mimo.md")
    print(f"wrote {args.out / 'zoo_mimo.md'} and its figures in {figures}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

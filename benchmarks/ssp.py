"""An SSP system as a plant: the zoo's valve feeding a tank (``plant_models.ssp.SYSTEMS``,
``valve_tank``), controlled as a user runs it, and what stepping it as a system costs.

1. ESN+FB on the system, stepped to 1 m, with the paper's settings and commissioned: the median
   seed's transient and final MAE in % of the step (:func:`esn_fmu.scoring.seed_errors`).
2. The cost, interleaved A/B (``--reps`` rounds, the median of each): a run of the system
   against runs of each of its components alone (the same controller, the same seeds and
   steps, each FMU at the system's step, all in the compiled loop, in this process), and the
   system's compiled loop against its Python master.

Writes the section between its markers in ``docs/fmu.md``.

    python benchmarks/ssp.py                       # 100 seeds, 3,000 steps, 3 rounds
    python benchmarks/ssp.py --seeds 10 --steps 500 --reps 1 --out /tmp/fmu.md
"""

from __future__ import annotations

import argparse
import logging
import tempfile
import time
from pathlib import Path

import numpy as np

from esn_fmu import FmuPlantConfig, RunConfig, Step, read_log, run
from esn_fmu.fmu.system import SystemPlant
from esn_fmu.scoring import seed_errors
from plant_models.fmus import build_fmu
from plant_models.ssp import SYSTEMS, build_ssp

ROOT = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- ssp table -->", "<!-- end of the ssp table -->"
LEVEL = 1.0
"""The step reference: the tank's level, in m."""


def _run(config: RunConfig, seeds: int, where: Path) -> float:
    started = time.perf_counter()
    run(config, range(seeds), where, overwrite=True, isolate=False, progress=None)
    return time.perf_counter() - started


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=100)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "fmu.md")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    path = build_ssp("valve_tank")
    system = FmuPlantConfig(path=path, inputs="command", outputs="level")
    step = Step(level=LEVEL)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for mode in ("off", "auto"):
            plant = FmuPlantConfig(path=path, inputs="command", outputs="level", commissioning=mode)
            config = RunConfig(method="esn+fb", plant=plant, reference=step, steps=args.steps)
            seconds = _run(config, args.seeds, work / mode)
            errors = seed_errors(
                read_log(work / mode, columns=["seed", "k", "y_ref", "y"]), args.steps
            )
            rows.append(
                (
                    mode,
                    float(errors["transient"].median()),
                    float(errors["final"].median()),
                    seconds,
                )
            )
        # the cost: the system and its components alone, at the system's step, interleaved
        h = SystemPlant(system).config.step_size
        timed = {"system": [], "valve alone": [], "tank alone": [], "system, Python master": []}
        off = {"commissioning": "off", "step_size": h}
        configs = {
            "system": FmuPlantConfig(path=path, inputs="command", outputs="level", **off),
            "valve alone": FmuPlantConfig(path=build_fmu("valve_flow", 2), **off),
            "tank alone": FmuPlantConfig(path=build_fmu("tank_level", 2), **off),
        }
        for name, plant in configs.items():  # compile and warm every path once, untimed
            _run(RunConfig(method="esn+fb", plant=plant, reference=step, steps=50), 2, work / "w")
        original = SystemPlant.compiled_step
        for _ in range(args.reps):
            for name in timed:
                plant = configs.get(name, configs["system"])
                config = RunConfig(method="esn+fb", plant=plant, reference=step, steps=args.steps)
                if name == "system, Python master":
                    SystemPlant.compiled_step = lambda self: None
                try:
                    timed[name].append(_run(config, args.seeds, work / "t"))
                finally:
                    SystemPlant.compiled_step = original
    median = {name: float(np.median(v)) for name, v in timed.items()}
    parts = median["valve alone"] + median["tank alone"]
    description = SYSTEMS["valve_tank"].description
    lines = [
        f"Made by `python benchmarks/ssp.py --seeds {args.seeds} --steps {args.steps} --reps "
        f"{args.reps}` (the 2-core machine): `valve_tank`, {description}; "
        f"`esn-fmu run --fmu valve_tank.ssp --input command --output level --reference step "
        f"--step-level {LEVEL:g}`, {args.seeds} seeds x {args.steps} steps.",
        "",
        "| ESN+FB | transient MAE % | final MAE % | run (s) |",
        "| --- | --- | --- | --- |",
    ]
    for mode, transient, final, seconds in rows:
        kind = "the paper's settings (`--commissioning off`)" if mode == "off" else "commissioned"
        lines.append(f"| {kind} | {transient:.3g} | {final:.3g} | {seconds:.1f} |")
    lines += [
        "",
        f"The cost (the median of {args.reps} interleaved rounds, commissioning off, each a whole "
        f"run of {args.seeds} seeds x {args.steps} steps at the system's step, {h:g} s, "
        "controller included):",
        "",
        "| run | seconds |",
        "| --- | --- |",
        *(f"| {name} | {value:.2f} |" for name, value in median.items()),
        "",
        f"The system costs **{median['system'] / parts:.2f} x** its two components run alone "
        "(each of those runs its own controller too), "
        f"{median['system'] / median['valve alone']:.2f} x the valve alone; the Python master "
        f"costs {median['system, Python master'] / median['system']:.1f} x the compiled loop.",
    ]
    text = args.out.read_text() if args.out.is_file() else f"{BEGIN}\n{END}\n"
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    args.out.write_text(f"{head}{BEGIN}\n" + "\n".join(lines) + f"\n{END}{tail}")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

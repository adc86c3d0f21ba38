"""What ``esn-fmu tune`` costs beyond its trials, in one invocation.

A study of the zoo's room heater (a 5 K step, 3,000 steps, 8 seeds a trial), run twice: each
trial's seeds in worker processes (the default for an FMU), and each trial in this process
(``executor="inprocess", isolate=False``).  Per study: the trials' run time, the call's wall
time, and the study's own cost (sampling, scoring, the journal, the summaries), the wall time
less the runs, as a share of the runs' time (what ``tune.json`` reports as ``overhead``).

    python benchmarks/bench_tune.py --out docs/benchmarks/bench_tune.txt
"""

from __future__ import annotations

import argparse
import logging
import tempfile
from pathlib import Path

from esn_fmu import FmuPlantConfig, RunConfig, Step
from esn_fmu.tuning import read_study, tune
from plant_models.fmus import build_fmu

MODES = {
    "worker processes (the default for an FMU)": {},
    "this process (--executor inprocess --no-isolate)": {"executor": "inprocess", "isolate": False},
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=30)
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--out", type=Path, help="also write the table here")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    config = RunConfig(
        plant=FmuPlantConfig(path=build_fmu("room_heater", 2)),
        reference=Step(level=298.15),
        steps=args.steps,
    )
    lines = [
        f"tune on room_heater (FMI 2 co-simulation), {args.trials} trials of {args.seeds} seeds x "
        f"{args.steps} steps",
        "",
        "| trials run in | s per trial (run) | study's own cost, % of the runs |",
        "| --- | --- | --- |",
    ]
    for name, options in MODES.items():
        with tempfile.TemporaryDirectory() as tmp:
            tune(config, Path(tmp) / "s", trials=args.trials, seeds=range(args.seeds),
                 run_options=options)  # fmt: skip
            study = read_study(Path(tmp) / "s")
        per_trial = study["runs_s"] / len(study["trials"])
        lines.append(f"| {name} | {per_trial:.2f} | {100 * study['overhead']:.1f} |")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

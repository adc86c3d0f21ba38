"""The plants with several inputs and outputs, closed by ESN+FB, FB and ESN with the paper's
defaults: how far each output is from its step at the end.

Every run is ``simulate(RunConfig(method, reference=Step(level=levels), steps), seeds,
plant=MimoPlant(name, reference=levels))``: each pump, heater or valve paired with the output of
its index (and, for the two plants that pairing cannot close, crosswise too).  Per run: the mean
|error| of the last 20 % of the steps over the finite seeds, in % of each output's step from rest,
and the diverged seeds.

Writes ``docs/benchmarks/mimo.md`` (what ``docs/mimo.md`` cites).

    python benchmarks/mimo.py                 # 10 seeds, 3,000 steps
    python benchmarks/mimo.py --seeds 100 --out /tmp/mimo.md
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from esn_fmu import MimoPlant, RunConfig, Step, simulate
from esn_fmu.config import ControllerConfig
from plant_models.mimo import mimo_model

ROOT = Path(__file__).resolve().parent.parent
CASES = (
    ("quadruple_tank", (14.0, 11.0), None),
    ("two_zone", (300.0, 296.0), None),
    ("mixing_tank", (1.2, 55.0), None),
    ("mixing_tank", (1.2, 55.0), (1, 0)),
    ("quadruple_tank_nmp", (14.0, 12.0), None),
    ("quadruple_tank_nmp", (14.0, 12.0), (1, 0)),
)
METHODS = ("esn+fb", "fb", "esn")


def final_errors(name, levels, pairing, method, seeds, steps):
    """``(% of each output's step, diverged seeds, seconds)`` of one run."""
    config = RunConfig(
        method=method,
        reference=Step(level=levels),
        steps=steps,
        controller=ControllerConfig(pairing=pairing),
    )
    started = time.perf_counter()
    traj = simulate(config, range(seeds), plant=MimoPlant(name, reference=levels))
    seconds = time.perf_counter() - started
    error = traj.error[:, :, -steps // 5 :]
    finite = np.isfinite(error).all(axis=(1, 2))
    rest = np.array([s.start for s in mimo_model(name).outputs])
    step = np.abs(np.array(levels) - rest)
    mae = np.abs(error[finite]).mean(axis=(0, 2)) if finite.any() else np.full(len(levels), np.nan)
    return 100 * mae / step, int((~finite).sum()), seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks" / "mimo.md")
    args = parser.parse_args()
    lines = [
        f"Made by `python benchmarks/mimo.py --seeds {args.seeds} --steps {args.steps}`: mean "
        "|error| of the last 20 % of the steps, in % of each output's step from rest (finite "
        "seeds), and the diverged seeds.",
        "",
        "| plant | step | pairing | method | outputs | final error, % of step | diverged | s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, levels, pairing in CASES:
        model = mimo_model(name)
        outputs = ", ".join(s.name for s in model.outputs)
        step = ", ".join(f"{s.start:g} → {v:g} {s.unit}" for s, v in zip(model.outputs, levels))
        for method in METHODS:
            pct, diverged, seconds = final_errors(
                name, levels, pairing, method, args.seeds, args.steps
            )
            shown = ", ".join(f"{x:,.2f}" for x in pct)
            label = "by index" if pairing is None else str(pairing)
            lines.append(
                f"| `{name}` | {step} | {label} | {method.upper()} | {outputs} | {shown} | "
                f"{diverged} of {args.seeds} | {seconds:.0f} |"
            )
            print(lines[-1], flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

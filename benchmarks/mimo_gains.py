"""The MIMO plants' steady-state gains at rest and the relative gain of each pairing: which input
a P-D law can pair with which output (docs/mimo.md cites the table).

Each input of ``plant_models.mimo``'s models is raised by 1 % of its declared range from rest, the
others held, and the plant integrated to steady state (``--settle`` samples); ``K[j, i]`` is
output ``j``'s change per unit of input ``i``.  The relative gain array ``K * inv(K).T`` says how
each pairing fares: a pairing's element near 1 is a good loop, below 0 one that turns over when
the other loop closes.

Writes ``docs/benchmarks/mimo_gains.md``.

    python benchmarks/mimo_gains.py
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from plant_models.mimo import MIMO_MODELS, mimo_model

ROOT = Path(__file__).resolve().parent.parent


def steady_gains(name: str, settle: int) -> tuple[np.ndarray, np.ndarray]:
    """``(K, relative gain array)`` of a MIMO model at rest."""
    model = mimo_model(name)
    params = model.parameter_values()

    def steady(u: np.ndarray) -> np.ndarray:
        x = model.start_states(1)
        for _ in range(settle):
            x = model.advance(x, u[None, :], params)
        return model.output(x, params)[0]

    u0 = model.rest_inputs()
    y0 = steady(u0)
    K = np.empty((model.p, model.m))
    for i, signal in enumerate(model.inputs):
        du = np.zeros(model.m)
        du[i] = 0.01 * (signal.max - signal.min)
        K[:, i] = (steady(u0 + du) - y0) / du[i]
    return K, K * np.linalg.inv(K).T


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--settle", type=int, default=20_000, help="samples to steady state")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks" / "mimo_gains.md")
    args = parser.parse_args()
    lines = [
        f"Made by `python benchmarks/mimo_gains.py --settle {args.settle}`: each input raised by "
        "1 % of its declared range from rest and held to steady state.",
        "",
        "| plant | K (outputs × inputs, per unit of input) | relative gains, input i with output i "
        "| relative gains, crosswise |",
        "| --- | --- | --- | --- |",
    ]
    for name in MIMO_MODELS:
        model = mimo_model(name)
        K, rga = steady_gains(name, args.settle)
        units = ", ".join(f"{o.unit}/{i.unit}" for o, i in zip(model.outputs, model.inputs))
        rows = "; ".join(", ".join(f"{v:.4g}" for v in row) for row in K)
        diagonal = ", ".join(f"{rga[j, j]:.3g}" for j in range(len(rga)))
        cross = ", ".join(f"{rga[j, len(rga) - 1 - j]:.3g}" for j in range(len(rga)))
        lines.append(f"| `{name}` | [{rows}] ({units}) | {diagonal} | {cross} |")
        print(lines[-1], flush=True)
    args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

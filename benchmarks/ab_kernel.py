"""The closed loop of an earlier revision against the working tree, interleaved in one process.

    python benchmarks/ab_kernel.py --against 54c4832 [--plant builtin|fmu2|fmu3] [--seeds 100]
    [--rounds 8] [--threads 1] [--out FILE]

On a shared machine whose speed drifts by up to 2x within minutes, two benchmark runs
minutes apart cannot say whether a change made the kernel faster.  This script exports
the ``esn_fmu`` package of ``--against`` (``git archive``) under another name, imports
both into one process, and times them in alternation (old, new, old, new, ...) on the
same work: ESN+FB on the tracking task, ``Simulation.blocks`` (initialisation excluded),
the first call of each compiled outside the timing; on the built-in plant (the fused kernel) or
on the paper's plant as an FMI 2 or 3 co-simulation FMU (the compiled co-simulation loop).
Each round gives one new/old ratio; the median ratio is the comparison, the range says how much
the machine moved.
The old package is compiled afresh in its temporary directory (about half a minute).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def import_revision(rev: str, into: Path, name: str = "esn_fmu_old"):
    """The ``esn_fmu`` package of git revision ``rev``, importable as ``name`` (it imports itself
    relatively)."""
    data = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "esn_fmu"], capture_output=True, check=True
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(into, filter="data")
    (into / "esn_fmu").rename(into / name)
    sys.path.insert(0, str(into))
    return importlib.import_module(name)


def timer(package, seeds: int, steps: int, fmu: str | None = None):
    """One call: a fresh batch of ``seeds`` seeds run for ``steps`` steps; returns µs per
    seed-step.  ``fmu``: the plant is this FMU file (co-simulation), else the built-in one."""
    references = importlib.import_module(f"{package.__name__}.references")
    simulation = importlib.import_module(f"{package.__name__}.simulation")
    config = package.RunConfig(method="esn+fb", reference=references.TRACKING, steps=steps)
    if fmu is not None:
        config = dataclasses.replace(config, plant=package.FmuPlantConfig(path=fmu))
    for _ in simulation.Simulation(config, range(2)).blocks(
        100
    ):  # compile / load outside the timing
        pass

    def once() -> float:
        sim = simulation.Simulation(config, range(seeds))
        t = time.perf_counter()
        for _ in sim.blocks(1000):
            pass
        return (time.perf_counter() - t) / (seeds * steps) * 1e6

    return once


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--against", required=True, help="the git revision to compare with (e.g. a commit id)"
    )
    parser.add_argument("--plant", choices=("builtin", "fmu2", "fmu3"), default="builtin")
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument(
        "--threads",
        type=int,
        default=None,
        help="numba threads (default: all cores); 1 avoids the two vCPUs sharing one core's FP "
        "units",
    )
    parser.add_argument("--out", type=Path, help="also write the result here")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    import numba

    import esn_fmu

    if args.threads is not None:
        numba.set_num_threads(args.threads)

    fmu = None
    if args.plant != "builtin":
        from plant_models.fmus import build_fmu

        fmu = str(build_fmu("nonlinear_plant", int(args.plant[-1])))
    with tempfile.TemporaryDirectory() as tmp:
        old_pkg = import_revision(args.against, Path(tmp))
        old = timer(old_pkg, args.seeds, args.steps, fmu)
        new = timer(esn_fmu, args.seeds, args.steps, fmu)
        t_old, t_new = [], []
        for _ in range(args.rounds):
            t_old.append(old())
            t_new.append(new())
    ratios = [b / a for a, b in zip(t_old, t_new)]
    threads = numba.get_num_threads()
    plant = (
        "the built-in plant" if fmu is None else f"the paper's plant as an FMI {args.plant[-1]} FMU"
    )
    text = (
        f"ESN+FB tracking on {plant}, {args.seeds} seeds x {args.steps} steps, {args.rounds} "
        "interleaved "
        "rounds, "
        f"{threads} numba thread{'s' if threads > 1 else ''}, "
        f"us per seed-step (kernel and blocks; initialisation excluded)\n"
        f"{args.against}: median {statistics.median(t_old):.3f}, min {min(t_old):.3f}\n"
        f"working tree: median {statistics.median(t_new):.3f}, min {min(t_new):.3f}\n"
        f"new/old per round: median {statistics.median(ratios):.3f} (range "
        f"{min(ratios):.3f}-{max(ratios):.3f})\n"
    )
    print(text, end="")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    main()

"""Per-step overhead of the FMU adapter against raw fmpy calls on the same FMU.

    python benchmarks/bench_fmu.py [--steps N] [--seeds N]

Raw fmpy: one ``FMU2Slave`` per seed, and per step ``setReal([vr], [u])``,
``doStep(t, h)``, ``getReal([vr])`` (fmpy's documented low-level API).  The
adapter: :class:`esn_fmu.fmu.FmuPlant` stepping the same number of instances.
Both measured in this invocation, on the paper's plant built as an FMI 2 FMU.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from esn_fmu.fmu import FmuPlant, FmuPlantConfig
from plant_models.fmus import build_fmu


def raw_fmpy_us(path: str, seeds: int, steps: int) -> float:
    md = read_model_description(path)
    directory = extract(path)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    fmus = []
    for i in range(seeds):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=directory, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=f"raw{i}")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        fmus.append(fmu)
    u, y = vrs["u"], vrs["y"]
    out = np.empty(seeds)
    t0 = time.perf_counter()
    for k in range(steps):
        for i, fmu in enumerate(fmus):
            fmu.setReal([u], [0.155])
            fmu.doStep(currentCommunicationPoint=k * 1.0, communicationStepSize=1.0)
            out[i] = fmu.getReal([y])[0]
    dt = time.perf_counter() - t0
    for fmu in fmus:
        fmu.terminate()
        fmu.freeInstance()
    return dt / (seeds * steps) * 1e6


def adapter_us(path: str, seeds: int, steps: int) -> float:
    plant = FmuPlant(FmuPlantConfig(path=path))
    plant.reset(seeds=np.arange(seeds))
    u = np.full(seeds, 0.155)
    t0 = time.perf_counter()
    for _ in range(steps):
        plant.step(u)
    dt = time.perf_counter() - t0
    plant.close()
    return dt / (seeds * steps) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--seeds", type=int, default=20)
    args = parser.parse_args()
    path = str(build_fmu("nonlinear_plant", 2))
    raw_fmpy_us(path, 2, 10)
    adapter_us(path, 2, 10)
    raw = raw_fmpy_us(path, args.seeds, args.steps)
    ours = adapter_us(path, args.seeds, args.steps)
    print(f"{'raw fmpy (setReal, doStep, getReal), us per seed-step':58s} {raw:8.2f}")
    print(f"{'esn-fmu FmuPlant.step, us per seed-step':58s} {ours:8.2f}   ratio {ours / raw:.2f}x")


if __name__ == "__main__":
    main()

"""Per-step cost of the FMU adapter against fmpy on the same FMU, measured side by side.

    python benchmarks/bench_fmu.py [--steps N] [--seeds N] [--me-steps N] [--profile] [--first-use]

Co-simulation: raw fmpy, one ``FMU2Slave`` per seed, and per step ``setReal([vr], [u])``,
``doStep(t, h)``, ``getReal([vr])`` (fmpy's documented low-level API), against
:class:`esn_fmu.fmu.FmuPlant` stepping the same number of instances (the paper's plant, FMI 2).

Closed loop (issue 23): ESN+FB on 128 seeds x 4,000 steps (``--loop-seeds/--loop-steps``), the
paper's plant built in (the fused kernel) against the same plant as an FMI 2 and an FMI 3
co-simulation FMU, stepped from compiled code (:mod:`esn_fmu.fmu.compiled`) and from Python,
interleaved over ``--rounds`` rounds (medians of the per-round ratios; the first, compiling, call is
not timed).

Model exchange with events: ``fmpy.simulate_fmu(fmi_type="ModelExchange", solver="CVode")`` with an
input that changes every step (a zero-order hold, so every communication point is an input event for
FMPy too), against ``FmuPlant(interface="me")`` fed the same input, on each of the event test FMUs,
the event-free tank and the tool-export-sized drive line (18 states, 25 event indicators, h = 0.005
s), FMI 2 and 3.  The floor: ``benchmarks/me_floor.c`` (compiled here with the system's C compiler)
calls the same FMU's ``SetTime``/``SetContinuousStates``/``GetDerivatives`` and
``GetEventIndicators`` as many times per step as CVode called them in esn-fmu (counted by the
compiled callbacks), from C, and nothing else (FMI 2).  ``--profile`` says where esn-fmu's
model-exchange time goes (cProfile, by function).
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
import time
from dataclasses import replace
from pathlib import Path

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
        fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=directory,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=f"raw{i}",
        )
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
    u = np.full((seeds, 1), 0.155)  # (n_seeds, m)
    t0 = time.perf_counter()
    for _ in range(steps):
        plant.step(u)
    dt = time.perf_counter() - t0
    plant.close()
    return dt / (seeds * steps) * 1e6


ME_CASES = (
    ("tank", {}, 0.1, 1.0, 0.5),
    ("overflow_tank", {}, 0.1, 1.0, 0.5),
    ("flush_tank", {}, 0.1, 1.0, 0.5),
    ("scheduled_tank", {}, 0.1, 1.0, 0.5),
    ("driveline", {}, 0.005, 5.0, 2.5),
)
"""(model, parameters, step size, input mean, input std): the input is clipped at 0 (the drive
line's at 10)."""


def _zoh(u: np.ndarray, h: float) -> np.ndarray:
    t = np.arange(len(u) + 1) * h
    values = np.append(u, u[-1])
    return np.array(
        list(zip(np.repeat(t, 2)[1:], np.repeat(values, 2)[:-1])),
        dtype=[("time", np.float64), ("u", np.float64)],
    )


def fmpy_me_us(path: str, u: np.ndarray, h: float, parameters: dict) -> float:
    from fmpy import simulate_fmu

    t0 = time.perf_counter()
    simulate_fmu(
        path,
        fmi_type="ModelExchange",
        solver="CVode",
        stop_time=len(u) * h,
        output_interval=h,
        input=_zoh(u, h),
        output=["y"],
        relative_tolerance=1e-8,
        start_values=parameters,
    )
    return (time.perf_counter() - t0) / len(u) * 1e6


def adapter_me_us(
    path: str, u: np.ndarray, parameters: dict, h: float
) -> tuple[float, int, tuple[float, float]]:
    """esn-fmu's cost per step, the events, and CVode's right-hand sides and root evaluations per
    step."""
    plant = FmuPlant(FmuPlantConfig(path=path, interface="me", parameters=parameters, step_size=h))
    plant.reset(seeds=np.arange(1))
    t0 = time.perf_counter()
    for k in range(len(u)):
        plant.step(u[k : k + 1, None])  # one seed, one input
    dt = time.perf_counter() - t0
    events = int(plant.events[0])
    rhs, roots = plant.solver_calls[0]
    plant.close()
    return dt / len(u) * 1e6, events, (rhs / len(u), roots / len(u))


def _floor_harness(folder: Path) -> Path:
    """benchmarks/me_floor.c, compiled with the FMI headers fmpy ships."""
    import fmpy

    binary = folder / "me_floor"
    include = Path(fmpy.__file__).resolve().parent / "c-code"
    subprocess.run(
        [
            "cc",
            "-O2",
            "-I",
            str(include),
            str(Path(__file__).with_name("me_floor.c")),
            "-o",
            str(binary),
            "-ldl",
            "-lm",
        ],
        check=True,
    )
    return binary


def floor_us(harness: Path, path: str, rates: tuple[float, float], steps: int, h: float) -> float:
    """The FMU's own cost per step: ``rates`` right-hand sides and root evaluations per step,
    from C."""
    from fmpy import extract, read_model_description

    md = read_model_description(path)
    folder = Path(extract(path))
    try:
        library = folder / "binaries" / "linux64" / f"{md.modelExchange.modelIdentifier}.so"
        done = subprocess.run(
            [
                str(harness),
                str(library),
                md.guid,
                str(md.numberOfContinuousStates),
                str(md.numberOfEventIndicators),
                str(rates[0]),
                str(rates[1]),
                str(steps),
                str(h),
            ],
            capture_output=True,
            text=True,
            check=True,
        )
        return float(done.stdout.split()[0])
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def model_exchange(steps: int, profile: bool) -> None:
    print(
        f"\nmodel exchange, {steps} steps, input changing every step, rtol 1e-8 (one instance); "
        "floor: the FMU's "
        "own calls from C (benchmarks/me_floor.c, FMI 2)"
    )
    print(
        f"{'FMU':24s} {'h':>6s} {'events':>7s} {'rhs/step':>9s} {'roots/step':>11s} "
        f"{'fmpy us':>9s} "
        f"{'esn-fmu us':>11s} {'vs fmpy':>8s} {'floor us':>9s} {'vs floor':>9s}"
    )
    with tempfile.TemporaryDirectory() as scratch:
        harness = _floor_harness(Path(scratch))
        for version in (2, 3):
            for name, parameters, h, mean, std in ME_CASES:
                high = 10.0 if name == "driveline" else None
                u = np.clip(mean + std * np.random.default_rng(0).standard_normal(steps), 0.0, high)
                path = str(build_fmu(name, version))
                adapter_me_us(path, u[:10], parameters, h)
                theirs = fmpy_me_us(path, u, h, parameters)
                ours, events, rates = adapter_me_us(path, u, parameters, h)
                floor = floor_us(harness, str(build_fmu(name, 2)), rates, steps, h)
                print(
                    f"{name + f' (FMI {version})':24s} {h:6g} {events:7d} {rates[0]:9.1f} "
                    f"{rates[1]:11.1f} "
                    f"{theirs:9.1f} {ours:11.1f} {ours / theirs:7.2f}x {floor:9.2f} "
                    f"{ours / floor:8.1f}x"
                )
    if profile:
        import cProfile
        import pstats

        path = str(build_fmu("overflow_tank", 2))
        u = np.clip(1.0 + 0.5 * np.random.default_rng(0).standard_normal(steps), 0.0, None)
        profiler = cProfile.Profile()
        profiler.runcall(adapter_me_us, path, u, {}, 0.1)
        print(
            "\nwhere esn-fmu's model-exchange time goes (overflow_tank, FMI 2; cProfile, top "
            "functions by own time)"
        )
        pstats.Stats(profiler).sort_stats("tottime").print_stats(12)


def bare_do_step_us(path: str, seeds: int, steps: int) -> float:
    """The FMU's own cost: set the input, ``doStep``, get the output of every instance, from
    compiled code (:func:`esn_fmu.fmu.compiled.co_simulation_step`, what esn-fmu's loop calls),
    nothing else; us per seed-step."""
    from numba import njit

    from esn_fmu.fmu.compiled import co_simulation_step

    @njit(nogil=True)
    def loop(steps, calls, inputs, outputs, h):
        total = 0.0
        u = np.full(inputs.at.size, 0.155)
        for k in range(steps):
            for i in range(calls.comps.size):
                co_simulation_step(calls, calls.comps[i], inputs, outputs, u, k * h, h)
                total += outputs.buf[outputs.at[0]]
        return total

    plant = FmuPlant(FmuPlantConfig(path=path))
    try:
        plant.reset(seeds=np.arange(seeds))
        # the step's own: no lock (one thread), no records
        calls, inputs, outputs = plant.compiled_step().args(slice(None))[:3]
        h = float(plant.config.step_size)
        loop(1, calls, inputs, outputs, h)
        t0 = time.perf_counter()
        loop(steps, calls, inputs, outputs, h)
        return (time.perf_counter() - t0) / (seeds * steps) * 1e6
    finally:
        plant.close()


def closed_loop(seeds: int, steps: int, rounds: int) -> None:
    from esn_fmu import TRACKING, RunConfig, simulate

    class PythonStepped(FmuPlant):
        def compiled_step(self):
            return None

    config = RunConfig(method="esn+fb", reference=TRACKING, steps=steps)
    fmus = {v: FmuPlantConfig(path=build_fmu("nonlinear_plant", v)) for v in (2, 3)}
    runs = {"built-in (fused kernel)": lambda: simulate(config, range(seeds), engine="fused")}
    for v, fmu in fmus.items():
        runs[f"FMI {v} co-simulation, compiled loop"] = lambda fmu=fmu: simulate(
            replace(config, plant=fmu), range(seeds)
        )
        runs[f"FMI {v} co-simulation, stepped from Python"] = lambda fmu=fmu: simulate(
            config, range(seeds), plant=PythonStepped(fmu)
        )
    recording = FmuPlantConfig(path=build_fmu("nonlinear_plant", 2), record=("y", "before[0]"))
    runs["FMI 2, recording 2 variables, compiled loop"] = lambda: simulate(
        replace(config, plant=recording), range(seeds)
    )
    simulate(
        RunConfig(method="esn+fb", reference=TRACKING, steps=50), range(2)
    )  # compile / warm up
    for fmu in fmus.values():
        simulate(RunConfig(method="esn+fb", reference=TRACKING, steps=50, plant=fmu), range(2))
    times: dict[str, list[float]] = {name: [] for name in runs}
    bare: dict[int, list[float]] = {v: [] for v in fmus}
    for _ in range(rounds):
        for name, run in runs.items():
            t = time.perf_counter()
            run()
            times[name].append((time.perf_counter() - t) / (seeds * steps) * 1e6)
        for v, fmu in fmus.items():
            bare[v].append(bare_do_step_us(str(fmu.path), seeds, steps))
    base = np.array(times["built-in (fused kernel)"])
    print(
        f"closed loop, ESN+FB, {seeds} seeds x {steps} steps, {rounds} interleaved rounds "
        "(us per seed-step, median; ratio to built-in: median of the rounds' ratios [min, max])"
    )
    for name, values in times.items():
        ratio = np.array(values) / base
        print(
            f"  {name:44s} {np.median(values):7.2f}   x{np.median(ratio):.2f} [{ratio.min():.2f}, "
            f"{ratio.max():.2f}]"
        )
    print(
        "  the FMU's own cost, a bare compiled loop of set input / doStep / get output, one "
        "thread; esn-fmu's "
        "compiled loop above it, and above it and the built-in run (the controller) together "
        "(medians of the "
        "rounds' differences [min, max]):"
    )
    for v in fmus:
        ours = np.array(times[f"FMI {v} co-simulation, compiled loop"])
        above = ours - np.array(bare[v])
        beyond = above - base
        print(
            f"  FMI {v} bare doStep loop {np.median(bare[v]):19.2f}   esn-fmu "
            f"+{np.median(above):.2f} us "
            f"[{above.min():.2f}, {above.max():.2f}]; beyond the controller "
            f"{np.median(beyond):+.2f} us "
            f"[{beyond.min():+.2f}, {beyond.max():+.2f}]"
        )


_FIRST_USE = """
import sys, tempfile, time
from numba.core import event

compiling, depth = [0.0], [0]


class Compiles(event.Listener):  # seconds inside numba's outermost compiles
    def on_start(self, ev):
        depth[0] += 1
        if depth[0] == 1:
            compiling[0] -= time.perf_counter()

    def on_end(self, ev):
        depth[0] -= 1
        if depth[0] == 0:
            compiling[0] += time.perf_counter()


event.register("numba:compile", Compiles())
t = time.perf_counter()
kind = sys.argv[1]
if kind == "reproduce":
    from esn_fmu.cli import main
    with tempfile.TemporaryDirectory() as out:
        code = main(["reproduce", "--seeds", "4", "--out", out, "--quiet"])
else:
    from esn_fmu import RunConfig, simulate
    from esn_fmu.fmu import FmuPlantConfig
    from plant_models.fmus import build_fmu
    fmu = None if kind == "built-in" else FmuPlantConfig(
        path=build_fmu("nonlinear_plant" if kind == "cs" else "tank", 2), interface=kind)
    simulate(RunConfig(method="esn+fb", steps=20), range(2), fmu=fmu)
print(time.perf_counter() - t, compiling[0])
"""


def first_use() -> None:
    """A first run in a fresh interpreter with an empty numba cache: seconds in all, and
    compiling."""
    import os
    import sys

    print(
        "\nfirst use (fresh process, empty NUMBA_CACHE_DIR; FMUs already built): seconds from the "
        "start of the "
        "process, and of them compiling (numba)"
    )
    cases = (
        ("built-in", "ESN+FB 2 seeds x 20 steps, built-in plant"),
        ("cs", "ESN+FB 2 seeds x 20 steps, FMI 2 co-simulation"),
        ("me", "ESN+FB 2 seeds x 20 steps, FMI 2 model exchange"),
        ("reproduce", "esn-fmu reproduce --seeds 4 (22 runs, report)"),
    )
    build_fmu("nonlinear_plant", 2), build_fmu("tank", 2)
    for kind, label in cases:
        with tempfile.TemporaryDirectory() as cache:
            env = {**os.environ, "NUMBA_CACHE_DIR": cache}
            done = subprocess.run(
                [sys.executable, "-c", _FIRST_USE, kind],
                env=env,
                capture_output=True,
                text=True,
                check=True,
            )
            total, compiling = (float(v) for v in done.stdout.split()[-2:])
            print(f"  {label:52s} {total:6.1f} s, compiling {compiling:5.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--me-steps", type=int, default=1000)
    parser.add_argument(
        "--profile", action="store_true", help="profile the model-exchange stepping"
    )
    parser.add_argument("--loop-seeds", type=int, default=128)
    parser.add_argument("--loop-steps", type=int, default=4000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument(
        "--first-use",
        action="store_true",
        help="also time a first run in a fresh process with an empty numba cache (a minute)",
    )
    parser.add_argument(
        "--only",
        choices=("closed-loop", "model-exchange", "first-use"),
        help="only the co-simulation closed loop, the model-exchange table, or the first use",
    )
    args = parser.parse_args()
    if args.only == "closed-loop":
        closed_loop(args.loop_seeds, args.loop_steps, args.rounds)
        return
    if args.only == "first-use":
        first_use()
        return
    if args.only == "model-exchange":
        model_exchange(args.me_steps, args.profile)
        return
    path = str(build_fmu("nonlinear_plant", 2))
    raw_fmpy_us(path, 2, 10)
    adapter_us(path, 2, 10)
    raw = raw_fmpy_us(path, args.seeds, args.steps)
    ours = adapter_us(path, args.seeds, args.steps)
    print(f"{'raw fmpy (setReal, doStep, getReal), us per seed-step':58s} {raw:8.2f}")
    print(f"{'esn-fmu FmuPlant.step, us per seed-step':58s} {ours:8.2f}   ratio {ours / raw:.2f}x")
    closed_loop(args.loop_seeds, args.loop_steps, args.rounds)
    model_exchange(args.me_steps, args.profile)
    if args.first_use:
        first_use()


if __name__ == "__main__":
    main()

"""The plants with several inputs and outputs, closed by ESN+FB, FB and ESN with the paper's
defaults: how far each output is from its step at the end.

Every run is ``simulate(RunConfig(method, reference=Step(level=levels), steps), seeds,
plant=MimoPlant(name, reference=levels))``: each pump, heater or valve paired with the output of
its index; for the two plants that pairing cannot close, crosswise too, a decoupling gain matrix
(the mixing tank) and lower gains.  Per run: the mean |error| of the last 20 % of the steps over
the finite seeds, in % of each output's step from rest, and the diverged seeds.  ESN (no
feedback) runs once per plant: the P-D law's options do not reach it.

Then the tracking signal per output on each plant (ESN+FB and FB, the defaults).

Then the controller's cost per seed-step with two inputs and two outputs against one of each, at
the same reservoir size (``controller_step_batch`` alone, ESN+FB, the plant's cost left out),
interleaved rounds in this process; and model exchange on the quadruple tank's FMU through
esn-fmu against FMPy's ``simulate_fmu``, interleaved too.

Writes ``docs/benchmarks/mimo.md`` (what ``docs/mimo.md`` cites).

    python benchmarks/mimo.py                 # 10 seeds, 3,000 steps
    python benchmarks/mimo.py --seeds 100 --out /tmp/mimo.md
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from esn_fmu import MimoPlant, MimoPlantConfig, RunConfig, Step, simulate
from esn_fmu.config import ControllerConfig
from plant_models.mimo import mimo_model

ROOT = Path(__file__).resolve().parent.parent
DECOUPLED = ((1.0, 1.0), (1.0, -1.0))  # hot valve on the sum of the errors, cold on the difference
CASES = (  # plant, levels, the P-D law's ControllerConfig options
    ("quadruple_tank", (14.0, 11.0), {}),
    ("two_zone", (300.0, 296.0), {}),
    ("mixing_tank", (1.2, 55.0), {}),
    ("mixing_tank", (1.2, 55.0), {"pairing": (1, 0)}),
    ("mixing_tank", (1.2, 55.0), {"gain_p": DECOUPLED}),
    ("mixing_tank", (1.2, 55.0), {"gain_p": DECOUPLED, "k_p": 1e-2, "k_d": 1e-4}),
    ("quadruple_tank_nmp", (14.0, 12.0), {}),
    ("quadruple_tank_nmp", (14.0, 12.0), {"pairing": (1, 0)}),
    ("quadruple_tank_nmp", (14.0, 12.0), {"pairing": (1, 0), "k_p": 1e-4, "k_d": 0.0}),
)
METHODS = ("esn+fb", "fb", "esn")


def final_errors(name, levels, options, method, seeds, steps):
    """``(% of each output's step, diverged seeds, seconds)`` of one run."""
    config = RunConfig(
        method=method,
        reference=Step(level=levels),
        steps=steps,
        controller=ControllerConfig(**options),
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


def tracking_errors(name, method, seeds, steps):
    """``(% of each output's reference span, diverged seeds, seconds)`` of one run on the
    tracking signal per output (``RunConfig(plant=MimoPlantConfig(name))``'s default)."""
    config = RunConfig(method=method, plant=MimoPlantConfig(name), steps=steps)
    started = time.perf_counter()
    traj = simulate(config, range(seeds))
    seconds = time.perf_counter() - started
    error = traj.error[:, :, -steps // 5 :]
    finite = np.isfinite(error).all(axis=(1, 2))
    span = np.ptp(traj.y_ref, axis=-1)
    mae = np.abs(error[finite]).mean(axis=(0, 2)) if finite.any() else np.full(len(span), np.nan)
    return (
        100 * mae / span,
        traj.y_ref.min(axis=-1),
        traj.y_ref.max(axis=-1),
        int((~finite).sum()),
        seconds,
    )


def law_label(options: dict) -> str:
    """The P-D law a case runs, as the table shows it."""
    parts = []
    if "gain_p" in options:
        rows = "; ".join(", ".join(f"{g:g}" for g in row) for row in options["gain_p"])
        parts.append(f"G_P [{rows}]")
    else:
        parts.append(f"pairing {options['pairing']}" if "pairing" in options else "by index")
    parts += [
        f"{key[0].upper()}_{key[2].upper()} {options[key]:g}"
        for key in ("k_p", "k_d")
        if key in options
    ]
    return ", ".join(parts)


def controller_cost(dims: int, seeds: int, steps: int):
    """A timer of ``steps`` ESN+FB controller steps of ``seeds`` seeds with ``dims`` inputs and
    outputs (µs per seed-step); each call starts from the same state."""
    from esn_fmu.controller import init_controller
    from esn_fmu.equations import LAW_ESN_FB
    from esn_fmu.kernel import controller_step_batch

    config = ControllerConfig()
    state, _ = init_controller(config, np.arange(seeds), gains=(np.eye(dims),) * 2)
    saved = state.arrays()
    rng = np.random.default_rng(0)
    y = rng.uniform(0.5, 1.5, (seeds, dims))
    y_ref = np.ones((dims, steps + config.tap_size))
    noise = rng.normal(0, 0.01, (seeds, dims, steps))
    u_given = np.empty((seeds, dims, 0))
    rows = 2 * dims + 4 * dims
    out = np.empty((seeds, rows, steps))
    u_bar = np.empty((seeds, dims))

    def once() -> float:
        state.restore(saved)
        started = time.perf_counter()
        for k in range(steps):
            controller_step_batch(
                k, k, LAW_ESN_FB, 0.8, y, y_ref, noise, u_given, *state.groups(), out, u_bar
            )
        return (time.perf_counter() - started) / (seeds * steps) * 1e6

    once()  # compile / load outside the timing
    return once


def _held(u: np.ndarray, h: float, names: tuple[str, ...]) -> np.ndarray:
    """FMPy's input table for inputs ``u`` (steps, m) held over each step of ``h`` (a jump at
    each sample time)."""
    t = np.arange(len(u) + 1) * h
    values = np.vstack([u, u[-1:]])
    rows = [(time_, *row) for time_, row in zip(np.repeat(t, 2)[1:], np.repeat(values, 2, 0)[:-1])]
    return np.array(rows, dtype=[("time", np.float64)] + [(n, np.float64) for n in names])


def fmu_model_exchange(steps: int, rounds: int) -> tuple[float, float, float]:
    """The quadruple tank's FMU (FMI 3) in model exchange, open loop on held random pump
    voltages: µs per step through esn-fmu's plant (one instance) and through FMPy's
    ``simulate_fmu`` (CVode, the same tolerance), interleaved rounds; ``(esn-fmu best, FMPy best,
    median ratio)``."""
    from fmpy import simulate_fmu

    from esn_fmu.fmu import FmuPlant, FmuPlantConfig
    from plant_models.fmus import build_fmu

    path, names = str(build_fmu("quadruple_tank", 3)), ("v1", "v2")
    u = np.random.default_rng(0).uniform(2.0, 5.0, size=(steps, 2))
    config = FmuPlantConfig(
        path=path, inputs=names, outputs=("h1", "h2"), interface="me", scaling="none"
    )

    def ours() -> float:
        plant = FmuPlant(config)
        try:
            plant.reset(seeds=np.arange(1))
            started = time.perf_counter()
            for k in range(steps):
                plant.step(u[k : k + 1])
            return (time.perf_counter() - started) / steps * 1e6
        finally:
            plant.close()

    def fmpy() -> float:
        started = time.perf_counter()
        simulate_fmu(
            path,
            fmi_type="ModelExchange",
            solver="CVode",
            stop_time=float(steps),
            output_interval=1.0,
            input=_held(u, 1.0, names),
            output=["h1", "h2"],
            relative_tolerance=config.tolerance,
        )
        return (time.perf_counter() - started) / steps * 1e6

    ours(), fmpy()  # compiled and loaded once, outside the rounds
    times = [(ours(), fmpy()) for _ in range(rounds)]
    ratios = sorted(a / b for a, b in times)
    return min(a for a, _ in times), min(b for _, b in times), ratios[len(ratios) // 2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--rounds", type=int, default=8, help="interleaved rounds of the cost")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "benchmarks" / "mimo.md")
    args = parser.parse_args()
    lines = [
        f"Made by `python benchmarks/mimo.py --seeds {args.seeds} --steps {args.steps}`: mean "
        "|error| of the last 20 % of the steps, in % of each output's step from rest (finite "
        "seeds), and the diverged seeds.",
        "",
        "| plant | step | P-D law | method | outputs | final error, % of step | diverged | s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, levels, options in CASES:
        model = mimo_model(name)
        outputs = ", ".join(s.name for s in model.outputs)
        step = ", ".join(f"{s.start:g} → {v:g} {s.unit}" for s, v in zip(model.outputs, levels))
        label = law_label(options)
        for method in METHODS if not options else METHODS[:2]:
            pct, diverged, seconds = final_errors(
                name, levels, options, method, args.seeds, args.steps
            )
            shown = ", ".join(f"{x:,.2f}" for x in pct)
            lines.append(
                f"| `{name}` | {step} | {label} | {method.upper()} | {outputs} | {shown} | "
                f"{diverged} of {args.seeds} | {seconds:.0f} |"
            )
            print(lines[-1], flush=True)
    lines += [
        "",
        "The tracking signal per output (`RunConfig(plant=MimoPlantConfig(name))`'s default: "
        "each output the tracking signal on its normalised range, 125 steps after the one "
        "before; docs/mimo.md): mean |error| of the last 20 % of the steps in % of each "
        "output's reference span.",
        "",
        "| plant | outputs | reference span | method | final error, % of span | diverged | s |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name in dict.fromkeys(case[0] for case in CASES):
        model = mimo_model(name)
        outputs = ", ".join(s.name for s in model.outputs)
        for method in METHODS[:2]:
            pct, low, high, diverged, seconds = tracking_errors(
                name, method, args.seeds, args.steps
            )
            spans = ", ".join(
                f"{a:.3g}–{b:.3g} {s.unit}" for s, a, b in zip(model.outputs, low, high)
            )
            shown = ", ".join(f"{x:,.2f}" for x in pct)
            lines.append(
                f"| `{name}` | {outputs} | {spans} | {method.upper()} | {shown} | "
                f"{diverged} of {args.seeds} | {seconds:.0f} |"
            )
            print(lines[-1], flush=True)
    siso, mimo = controller_cost(1, 50, 2000), controller_cost(2, 50, 2000)
    rounds = [(siso(), mimo()) for _ in range(args.rounds)]
    ratios = sorted(b / a for a, b in rounds)
    median = ratios[len(ratios) // 2]
    lines += [
        "",
        f"The controller's cost (ESN+FB, r = 50, 50 seeds x 2,000 steps, `controller_step_batch` "
        f"alone, {args.rounds} interleaved rounds): one input and one output "
        f"{min(a for a, _ in rounds):.2f} µs per seed-step at best, two of each "
        f"{min(b for _, b in rounds):.2f}; 2 x 2 / SISO per round: median {median:.2f} "
        f"(range {ratios[0]:.2f}-{ratios[-1]:.2f}).",
    ]
    print(lines[-1])
    ours, theirs, ratio = fmu_model_exchange(2000, args.rounds)
    lines.append(
        "\nModel exchange on the quadruple tank's FMU (FMI 3, CVode at relative tolerance 1e-8, "
        f"2,000 held steps of random pump voltages, one instance, {args.rounds} interleaved "
        f"rounds): esn-fmu {ours:.1f} µs per step at best, FMPy's `simulate_fmu` {theirs:.1f}; "
        f"esn-fmu / FMPy per round: median {ratio:.3f}."
    )
    print(lines[-1])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()

"""Speed and memory of esn-fmu against a per-seed numpy baseline and the machine's matmul rate.

Run on demand (not part of the test suite)::

    python benchmarks/bench.py                 # baseline, simulate(), kernel, stepper, esn-fmu run,
    memory python benchmarks/bench.py --reproduce --out docs/benchmarks/bench.md   # and the whole
    paper python benchmarks/bench.py --quick         # smaller sizes, for a smoke run

Every number is measured in this one invocation, so ratios compare like with
like on a noisy machine.  The baseline is checked to compute the same
trajectories as esn-fmu before it is timed.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from numpy_baseline import run_one_seed  # noqa: E402

from esn_fmu import RunConfig, simulate  # noqa: E402
from esn_fmu.references import TRACKING  # noqa: E402
from analysis.publish import BENCH_BEGIN, BENCH_END, bench_block, replace_block  # noqa: E402
from esn_fmu.simulation import Simulation  # noqa: E402


def flops_per_seed_step(r: int, delta: int) -> int:
    """Floating-point operations of one ESN+FB step (multiply-adds count 2).

    Two reservoir updates ``W_r x + W_in v`` (2 (2r^2 + 2 r delta)), the RLS
    ``P x`` (2r^2), the rank-one ``P`` update (2r^2), and the O(r) work: two
    readouts, ``x^T P x``, the readout update and two leaky updates (about 14r).
    ``tanh`` is not counted.
    """
    return 2 * (2 * r * r + 2 * r * delta) + 2 * r * r + 2 * r * r + 14 * r


def matmul_rate(n: int = 2000, repeats: int = 3) -> float:
    a = np.random.default_rng(0).standard_normal((n, n))
    a @ a
    best = min(_timed(lambda: a @ a) for _ in range(repeats))
    return 2 * n**3 / best


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def baseline_us(cfg: RunConfig, seeds: int, steps: int) -> float:
    ref = simulate(cfg, [0])
    check = run_one_seed(cfg, 0, cfg.steps)
    diff = max(
        np.abs(check["y"] - ref.signals["y"][0]).max(),
        np.abs(check["u_bar"] - ref.signals["u_bar"][0]).max(),
    )
    if not diff <= 1e-9:
        raise SystemExit(
            f"baseline and esn-fmu disagree by {diff}; the comparison would be meaningless"
        )
    t = time.perf_counter()
    for s in range(seeds):
        run_one_seed(cfg, s, steps)
    return (time.perf_counter() - t) / (seeds * steps) * 1e6


def kernel_us(cfg: RunConfig, seeds: int, engine: str) -> float:
    warm = Simulation(cfg, range(2), engine=engine)  # compile outside the timing
    for _ in warm.blocks(100):
        pass
    sim = Simulation(cfg, range(seeds), engine=engine)
    t = time.perf_counter()
    for _ in sim.blocks(1000):
        pass
    return (time.perf_counter() - t) / (seeds * cfg.steps) * 1e6


def thread_scaling(cfg: RunConfig, seeds: int) -> tuple[float, float]:
    """The fused kernel on one numba thread and on all of them (µs per seed-step): whether the
    machine's cores are really two (2x) or two hyperthreads sharing one core's FP units (~1x)."""
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = kernel_us(cfg, seeds, "fused")
    finally:
        numba.set_num_threads(threads)
    return one, kernel_us(cfg, seeds, "fused")


def log_codecs(seeds: int = 250, steps: int = 1000) -> dict[str, tuple[float, float, float]]:
    """Write and read one block of the log (the writer's own options) with its codec and with zstd:
    ``{codec: (write µs, read µs per seed-step, bytes per seed-step)}``."""
    import pyarrow.parquet as pq

    from esn_fmu.logs import LOG_SCHEMA, _log_writer_options, block_table
    from esn_fmu.signals import SISO

    traj = simulate(RunConfig(method="esn+fb", reference=TRACKING, steps=steps), range(seeds))
    table = block_table(
        traj.seeds,
        0,
        traj.y_ref[:steps],
        np.stack([traj.signals[n] for n in SISO.row_columns], axis=1),
        SISO,
    )
    options = _log_writer_options(LOG_SCHEMA)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "part.parquet")
        for codec in dict.fromkeys((options["compression"], "zstd")):
            writes, reads = [], []
            for _ in range(5):
                t = time.perf_counter()
                with pq.ParquetWriter(
                    path, LOG_SCHEMA, **{**options, "compression": codec}
                ) as writer:
                    writer.write_table(table)
                writes.append(time.perf_counter() - t)
                reads.append(_timed(lambda: pq.read_table(path)))
            n = seeds * steps
            out[codec] = (min(writes) / n * 1e6, min(reads) / n * 1e6, path.stat().st_size / n)
    return out


def _child(cmd: list[str]) -> tuple[float, float]:
    """Run ``cmd`` in a fresh process; its wall time (s) and its own peak RSS (MB).

    A small wrapper process starts it, so the peak is that command's alone (``RUSAGE_CHILDREN``
    keeps the largest of all the children a process has waited for).
    """
    code = (
        "import resource, subprocess, sys, time\n"
        "t = time.perf_counter(); subprocess.run(sys.argv[1:], check=True)\n"
        "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, *cmd], check=True, capture_output=True, text=True
    )
    wall, rss = out.stdout.split()[-2:]
    return float(wall), int(rss) / 1024


def run_process(seeds: int, steps: int) -> tuple[float, float, int]:
    """``esn-fmu run`` (ESN+FB, tracking, Parquet logs) as a user starts it, in a fresh process:
    wall time (s, the whole process: start-up, imports, loading the compiled kernels from numba's
    cache, simulation, logs), peak RSS (MB) and the bytes written."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp, "run")
        wall, rss = _child(
            [
                sys.executable,
                "-m",
                "esn_fmu",
                "run",
                "--method",
                "esn+fb",
                "--reference",
                "tracking",
                "--seeds",
                str(seeds),
                "--steps",
                str(steps),
                "--out",
                str(out),
                "--quiet",
            ]
        )
        size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
        return wall, rss, size


def simulate_us(cfg: RunConfig, seeds: int, repeats: int) -> list[float]:
    """``simulate()`` as a user calls it (initialisation included), per seed-step; the first call
    compiles."""
    simulate(cfg, range(2))
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        simulate(cfg, range(seeds))
        out.append((time.perf_counter() - t) / (seeds * cfg.steps) * 1e6)
    return out


TARGETS = {  # issue 14's targets
    "simulate_us": ("<=", 0.9),
    "run_ratio": (">=", 40.0),
    "reproduce_s": ("<=", 150.0),
    "reproduce_rss_mb": ("<=", 700.0),
}


def _verdict(key: str, value: float) -> str:
    op, bound = TARGETS[key]
    met = value <= bound if op == "<=" else value >= bound
    return f"{'met' if met else 'not met'} ({op} {bound:g})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    parser.add_argument(
        "--reproduce", action="store_true", help="also time 'esn-fmu reproduce --seeds 1000'"
    )
    parser.add_argument(
        "--out", type=Path, help="write the table (markdown) here, e.g. docs/benchmarks/bench.md"
    )
    parser.add_argument("--json", type=Path, help="write the numbers to this JSON file")
    parser.add_argument(
        "--readme",
        type=Path,
        help="with --out: put the table into this markdown file's bench block "
        "(docs/performance.md)",
    )
    args = parser.parse_args()
    if args.readme and not args.out:
        parser.error("--readme needs --out (docs/performance.md quotes the committed table)")

    seeds, steps, repeats = (100, 2000, 2) if args.quick else (400, 8000, 3)
    cfg = RunConfig(method="esn+fb", reference=TRACKING, steps=steps)
    r, delta = cfg.controller.reservoir_size, cfg.controller.tap_size
    flops = flops_per_seed_step(r, delta)
    rows: dict[str, float] = {}
    rows["matmul_gflops"] = matmul_rate() / 1e9
    rows["baseline_us"] = baseline_us(
        RunConfig(method="esn+fb", reference=TRACKING, steps=2000), 3 if args.quick else 5, 2000
    )
    sim = simulate_us(cfg, seeds, repeats)
    rows["simulate_us"], rows["simulate_us_min"] = float(np.median(sim)), min(sim)
    rows["fused_us"] = kernel_us(cfg, seeds, "fused")
    rows["stepper_us"] = kernel_us(
        RunConfig(method="esn+fb", reference=TRACKING, steps=1000), min(seeds, 200), "stepper"
    )
    rows["fused_gflops"] = flops / rows["fused_us"] / 1e3
    rows["fused_1thread_us"], rows["fused_threads_us"] = thread_scaling(cfg, min(seeds, 200))
    codecs = log_codecs()
    run_process(
        4, 100
    )  # numba's cache filled (a first run after an install compiles for about a minute)
    wall, rss, size = run_process(seeds, steps)
    rows.update(
        run_s=wall,
        run_us=wall / (seeds * steps) * 1e6,
        run_rss_mb=rss,
        parquet_bytes_per_seed_step=size / (seeds * steps),
    )
    rows["run_ratio"] = rows["baseline_us"] / rows["run_us"]
    _, rss_quarter, _ = run_process(seeds // 4, steps)
    rows["run_rss_quarter_mb"] = rss_quarter

    b = rows["baseline_us"]
    table = [
        ("numpy matmul 2000x2000 (GFLOP/s)", f"{rows['matmul_gflops']:.1f}", ""),
        (
            "per-seed numpy loop of the same equations, us per seed-step (the baseline)",
            f"{b:.1f}",
            "1x",
        ),
        (
            f"simulate() in memory, {seeds} seeds x {steps} steps, us per seed-step (median of "
            f"{repeats}; min)",
            f"{rows['simulate_us']:.3f} ({rows['simulate_us_min']:.3f})",
            f"{b / rows['simulate_us']:.0f}x; target "
            f"{_verdict('simulate_us', rows['simulate_us'])}",
        ),
        (
            "  fused kernel alone (initialisation excluded), us per seed-step",
            f"{rows['fused_us']:.3f}",
            f"{b / rows['fused_us']:.0f}x",
        ),
        (
            "  general stepper (any plant object), built-in plant, us per seed-step",
            f"{rows['stepper_us']:.3f}",
            f"{b / rows['stepper_us']:.0f}x",
        ),
        (
            f"  fused kernel rate ({flops} flops per seed-step), GFLOP/s",
            f"{rows['fused_gflops']:.1f}",
            f"{rows['fused_gflops'] / rows['matmul_gflops']:.0%} of matmul",
        ),
        (
            f"  fused kernel on 1 numba thread vs {numba.get_num_threads()}, us per seed-step",
            f"{rows['fused_1thread_us']:.3f} vs {rows['fused_threads_us']:.3f}",
            f"{rows['fused_1thread_us'] / rows['fused_threads_us']:.2f}x from the second thread",
        ),
    ]
    for codec, (write, read, size) in codecs.items():
        table.append(
            (
                f"  log block 250 x 1000 with {codec}: write, read (us per seed-step); bytes per "
                "seed-step",
                f"{write:.3f}, {read:.3f}; {size:.1f}",
                "",
            )
        )
    table += [
        (
            f"esn-fmu run, {seeds} x {steps}, Parquet logs, whole process, us per seed-step",
            f"{rows['run_us']:.3f} ({wall:.1f} s)",
            f"{rows['run_ratio']:.0f}x; target {_verdict('run_ratio', rows['run_ratio'])}",
        ),
        ("  Parquet bytes per seed-step", f"{rows['parquet_bytes_per_seed_step']:.1f}", ""),
        (
            f"  peak RSS, {seeds // 4} vs {seeds} seeds (MB)",
            f"{rss_quarter:.0f} vs {rss:.0f}",
            f"{rss / rss_quarter:.2f}x",
        ),
    ]
    if args.reproduce:
        with tempfile.TemporaryDirectory() as tmp:
            rows["reproduce_s"], rows["reproduce_rss_mb"] = _child(
                [
                    sys.executable,
                    "-m",
                    "esn_fmu",
                    "reproduce",
                    "--seeds",
                    "1000",
                    "--out",
                    tmp,
                    "--quiet",
                ]
            )
            first = (Path(tmp) / "report.md").read_text().splitlines()[2]
        table += [
            (
                "esn-fmu reproduce --seeds 1000, wall (s)",
                f"{rows['reproduce_s']:.0f}",
                f"target {_verdict('reproduce_s', rows['reproduce_s'])}",
            ),
            (
                "  its peak RSS (MB)",
                f"{rows['reproduce_rss_mb']:.0f}",
                f"target {_verdict('reproduce_rss_mb', rows['reproduce_rss_mb'])}",
            ),
            ("  the report's own account", first.replace("|", "/"), ""),
        ]
    lines = [
        f"Machine: {os.cpu_count()} cores, {platform.processor() or platform.machine()}; ESN+FB on "
        "the "
        f"tracking task, r={r}, delta={delta}. Every number from one invocation of "
        "benchmarks/bench.py"
        f"{' --reproduce' if args.reproduce else ''}{' --quick' if args.quick else ''}.",
        "",
        "| measurement | value | ratio |",
        "| --- | --- | --- |",
    ]
    lines += [f"| {a} | {v} | {c} |" for a, v, c in table]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        if args.readme:
            replace_block(args.readme, BENCH_BEGIN, BENCH_END, bench_block(args.out))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

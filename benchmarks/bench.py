"""Speed and memory of esn-fmu against a per-seed numpy baseline and the machine's matmul rate.

Run on demand (not part of the test suite)::

    python benchmarks/bench.py                 # kernel, stepper, baseline, matmul, memory
    python benchmarks/bench.py --reproduce     # also time 'esn-fmu reproduce --seeds 1000'
    python benchmarks/bench.py --quick         # smaller sizes, for a smoke run

Every number is measured in this one invocation, so ratios compare like with
like on a noisy machine.  The baseline is checked to compute the same
trajectories as esn-fmu before it is timed.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from numpy_baseline import run_one_seed  # noqa: E402

from esn_fmu import RunConfig, simulate  # noqa: E402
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
    diff = max(np.abs(check["y"] - ref.signals["y"][0]).max(), np.abs(check["u_bar"] - ref.signals["u_bar"][0]).max())
    if not diff <= 1e-9:
        raise SystemExit(f"baseline and esn-fmu disagree by {diff}; the comparison would be meaningless")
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


def peak_rss_mb(seeds: int, steps: int) -> tuple[float, float, int]:
    """Peak RSS (MB), wall time and Parquet bytes of a subprocess 'esn-fmu run' writing logs."""
    with tempfile.TemporaryDirectory() as tmp:
        code = (
            "import resource, sys, time\n"
            "from esn_fmu.cli import main\n"
            "t = time.perf_counter()\n"
            f"rc = main(['run', '--seeds', '{seeds}', '--steps', '{steps}', '--out', sys.argv[1], '--quiet'])\n"
            "print('RSS', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, time.perf_counter() - t)\n"
        )
        out = subprocess.run([sys.executable, "-c", code, f"{tmp}/run"], capture_output=True, text=True, check=True)
        line = [l for l in out.stdout.splitlines() if l.startswith("RSS")][0].split()
        size = sum(f.stat().st_size for f in Path(tmp, "run").rglob("*") if f.is_file())
        return int(line[1]) / 1024, float(line[2]), size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes")
    parser.add_argument("--reproduce", action="store_true", help="also time 'esn-fmu reproduce --seeds 1000'")
    parser.add_argument("--json", type=Path, help="write the numbers to this JSON file")
    args = parser.parse_args()

    seeds, steps = (200, 2000) if args.quick else (1000, 10_000)
    cfg = RunConfig(method="esn+fb", steps=steps)
    r, delta = cfg.controller.reservoir_size, cfg.controller.tap_size
    flops = flops_per_seed_step(r, delta)
    rows: dict[str, float] = {}
    rows["matmul_gflops"] = matmul_rate() / 1e9
    rows["baseline_us"] = baseline_us(RunConfig(method="esn+fb", steps=2000), 3 if args.quick else 5, 2000)
    rows["fused_us"] = kernel_us(cfg, seeds, "fused")
    rows["stepper_us"] = kernel_us(RunConfig(method="esn+fb", steps=1000), min(seeds, 1000), "stepper")
    rows["fused_gflops"] = flops / rows["fused_us"] / 1e3
    rss_small, _, _ = peak_rss_mb(seeds // 4, steps)
    rss_full, wall_full, bytes_full = peak_rss_mb(seeds, steps)
    rows.update(rss_quarter_mb=rss_small, rss_full_mb=rss_full, run_with_logs_s=wall_full,
                parquet_bytes_per_seed_step=bytes_full / (seeds * steps))

    print(f"machine: {os.cpu_count()} cores; ESN+FB, r={r}, delta={delta}: {flops} flops per seed-step")
    print(f"{'measurement':52s} {'value':>12s} {'ratio':>10s}")
    print(f"{'numpy matmul 2000x2000 (GFLOP/s)':52s} {rows['matmul_gflops']:12.1f}")
    print(f"{'per-seed numpy baseline (us / seed-step)':52s} {rows['baseline_us']:12.2f} {'1.0x':>10s}")
    print(f"{f'esn-fmu fused kernel, {seeds} seeds x {steps} steps (us)':52s} {rows['fused_us']:12.3f} "
          f"{rows['baseline_us'] / rows['fused_us']:9.1f}x")
    print(f"{'esn-fmu general stepper, built-in plant (us)':52s} {rows['stepper_us']:12.3f} "
          f"{rows['baseline_us'] / rows['stepper_us']:9.1f}x")
    print(f"{'fused kernel rate (GFLOP/s), share of matmul':52s} {rows['fused_gflops']:12.1f} "
          f"{rows['fused_gflops'] / rows['matmul_gflops']:9.1%}")
    print(f"{f'esn-fmu run {seeds} x {steps} with Parquet logs (s)':52s} {wall_full:12.1f}")
    print(f"{'Parquet bytes per seed-step':52s} {rows['parquet_bytes_per_seed_step']:12.1f}")
    print(f"{f'peak RSS, {seeds // 4} seeds (MB)':52s} {rss_small:12.0f}")
    print(f"{f'peak RSS, {seeds} seeds (MB)':52s} {rss_full:12.0f} {rss_full / rss_small:9.2f}x")

    if args.reproduce:
        with tempfile.TemporaryDirectory() as tmp:
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "esn_fmu", "reproduce", "--seeds", "1000", "--out", tmp, "--quiet"],
                           check=True)
            rows["reproduce_s"] = time.perf_counter() - t
            text = (Path(tmp) / "report.md").read_text()
            size = sum(f.stat().st_size for f in Path(tmp, "runs").rglob("*.parquet"))
            rows["reproduce_parquet_gb"] = size / 1e9
        print(f"{'esn-fmu reproduce --seeds 1000 (s)':52s} {rows['reproduce_s']:12.0f}")
        print(f"{'  its Parquet logs (GB)':52s} {rows['reproduce_parquet_gb']:12.2f}")
        print("  " + text.splitlines()[2])
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()

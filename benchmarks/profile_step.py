"""Where the cycles of one controller step go: a micro-benchmark for each part, beside the whole
step.

    python benchmarks/profile_step.py [--calls N] [--out docs/benchmarks/profile_step.txt]

Each part of ESN+FB's step (``esn_fmu/equations.py``, ``r = 50``, ``delta = 5``) is timed
inside a compiled loop, one seed's arrays in cache, so the figure is its cost with no
dispatch overhead: the two reservoir updates (one shared pass over ``W_r`` for both
states, then ``W_in v``, ``tanh`` and the leak for each), ``tanh`` alone, the RLS update
(the pending rank-one update of ``P`` applied in the pass that forms ``P x``), ``P x``
alone, the readouts, and the plant.  The whole step is the fused kernel on one numba thread
(``Simulation.blocks``, initialisation excluded), measured in the same invocation, at ``r = 50``
and at ``r = 4``, where the matrices are negligible and what is left is the step's fixed part
(sensor, laws, windows, plant, divergence check, logging into the block); then on all threads.
The loops here are compiled afresh each run (numba's cache would not see a change in the
equations they inline).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit

from esn_fmu import ControllerConfig, RunConfig
from esn_fmu.references import TRACKING
from esn_fmu.equations import (
    matvec_rows,
    matvec_rows_pair,
    readout,
    reservoir_update_pair,
    rls_update,
    tanh_inplace,
)
from plant_models.nonlinear import NONLINEAR_1, nonlinear_transition

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench import kernel_us  # noqa: E402


@njit
def _loop_reservoir(n, x, W_rT, W_inT, v, leak, h, em1, bits):
    x_l, h_l = x[::-1].copy(), h.copy()
    for _ in range(n):
        reservoir_update_pair(x, v, x_l, v, W_rT, W_inT, leak, h, h_l, em1, bits)
        x *= 0.999  # keep the states from settling into a fixed point the CPU could predict
        x_l *= 0.999


@njit
def _loop_tanh(n, h, em1, bits):
    for _ in range(n):
        tanh_inplace(h, em1, bits)
        h *= 1.7


@njit
def _loop_matvec(n, A, x, out):
    for _ in range(n):
        matvec_rows(A, x, out)
        x[0] += 1e-9


@njit
def _loop_matvec_pair(n, A, x, out):
    y, out_y = x[::-1].copy(), out.copy()
    for _ in range(n):
        matvec_rows_pair(A, x, y, out, out_y)
        x[0] += 1e-9


@njit
def _loop_rls(n, w, P, x, lam, Px):
    acc = 0.0
    q, p_scale = np.zeros(x.shape[0]), np.ones(1)
    for i in range(n):
        rls_update(w, P, q, p_scale, x, 0.2 + 1e-6 * i, lam, Px)
        acc += w[0]
    return acc


@njit
def _loop_readout(n, w, x):
    acc = 0.0
    for _ in range(n):
        acc += readout(w, x)
        x[0] += 1e-12
    return acc


@njit
def _loop_plant(n, coeffs):
    y, y_prev = 0.0, 0.0
    for i in range(n):
        y, y_prev = nonlinear_transition(y, y_prev, 0.15 + 1e-7 * i, coeffs), y
    return y


def _time(fn, *args, calls: int) -> float:
    fn(10, *args)  # compile / load
    t0 = time.perf_counter()
    fn(calls, *args)
    return (time.perf_counter() - t0) / calls * 1e6


def fused_us(r: int, seeds: int = 64) -> float:
    """The fused kernel (ESN+FB, tracking, reservoir size ``r``), µs per seed-step,
    initialisation excluded."""
    return kernel_us(
        RunConfig(
            method="esn+fb",
            reference=TRACKING,
            steps=3000,
            controller=ControllerConfig(reservoir_size=r),
        ),
        seeds,
        "fused",
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=200_000)
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    r, delta = 50, 5
    W_rT = rng.uniform(-0.5, 0.5, (r, r)) * 0.8 / 5.0
    W_inT = rng.uniform(-1, 1, (delta, r))
    x, v = rng.uniform(-1, 1, r), rng.uniform(0, 1, delta)
    h, em1, bits = np.zeros(r), np.zeros(r), np.zeros(r, dtype=np.int64)
    P, w, Px = np.eye(r), rng.normal(size=r) * 0.01, np.zeros(r)
    n = args.calls
    parts = {
        "both reservoir updates (W_r [x_c x_l] + W_in v, tanh, leak)": _time(
            _loop_reservoir, x.copy(), W_rT, W_inT, v, 0.8, h, em1, bits, calls=n
        ),
        "  of which W_r x_c and W_r x_l in one pass": _time(
            _loop_matvec_pair, W_rT, x.copy(), h, calls=n
        ),
        "  of which tanh of r values, x2": 2
        * _time(_loop_tanh, rng.normal(size=r), em1, bits, calls=n),
        "RLS update (pending rank-one update of P with P x, one pass)": _time(
            _loop_rls, w.copy(), P.copy(), x, 0.999, Px, calls=n
        ),
        "  a plain P x (r x r mat-vec), for comparison": _time(
            _loop_matvec, P, x.copy(), Px, calls=n
        ),
        "readouts w x, x3 (u^f, e and x^T P x)": 3 * _time(_loop_readout, w, x.copy(), calls=n),
        "plant (Nonlinear 1)": _time(_loop_plant, np.asarray(NONLINEAR_1.as_array()), calls=n),
    }
    total = sum(t for name, t in parts.items() if not name.startswith("  "))
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    one_thread = fused_us(50)
    fixed_part = fused_us(4)
    numba.set_num_threads(threads)
    all_threads = fused_us(50)
    lines = [f"{'part of one ESN+FB step (one seed, one core)':62s} {'us':>8s} {'share':>7s}"]
    for name, t in parts.items():
        lines.append(f"{name:62s} {t:8.3f} {t / total:7.1%}")
    lines.append(f"{'sum of the parts (one core)':62s} {total:8.3f}")
    lines.append(
        f"{'fused kernel, one thread, per seed-step (r = 50)':62s} {one_thread:8.3f} "
        f"{total / one_thread:7.1%} of it in the parts above"
    )
    lines.append(f"{'  the same at r = 4: the fixed part of the step':62s} {fixed_part:8.3f}")
    lines.append(
        f"{f'fused kernel, {threads} threads, per seed-step (r = 50)':62s} {all_threads:8.3f} "
        f"{one_thread / all_threads:7.2f}x one thread"
    )
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")


if __name__ == "__main__":
    main()

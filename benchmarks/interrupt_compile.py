"""SIGTERM at a random moment of a run's first use of its kernels (numba compiling or loading
them): does the run end cleanly, every time?

Each trial starts ``esn-fmu run`` (400 seeds in chunks of 100, 20,000 steps, in process: the seed
threads load the kernels while the main thread does too) with an empty numba cache of its own
(``NUMBA_CACHE_DIR``), so the whole first use is compiling; sends SIGTERM after a time drawn
uniformly from ``--window``; and records what the run did: ended with exit code 143 and its
"terminated" message (clean), ended otherwise (the exit code and the last line of stderr), or
was still running ``--timeout`` seconds later (a hang; its threads' stacks are kept).

Writes ``docs/benchmarks/interrupt_compile.md``.  Not a test: one trial costs up to 30 s.

    python benchmarks/interrupt_compile.py --trials 20
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
COMMAND = [
    sys.executable,
    "-m",
    "esn_fmu",
    "run",
    "--seeds",
    "400",
    "--chunk-size",
    "100",
    "--steps",
    "20000",
    "--executor",
    "inprocess",
    "--quiet",
]


def trial(delay: float, timeout: float, scratch: Path) -> tuple[str, float, str]:
    """One run sent SIGTERM ``delay`` s after its start: ``(outcome, seconds to end, detail)``."""
    cache = tempfile.mkdtemp(dir=scratch)
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": cache,
        "PYTHONFAULTHANDLER": "1",
        "PYTHONWARNINGS": "ignore",
    }
    out = tempfile.mkdtemp(dir=scratch)
    process = subprocess.Popen(
        [*COMMAND, "--out", str(Path(out) / "r")],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(delay)
    sent = time.monotonic()
    process.send_signal(signal.SIGTERM)
    try:
        _, stderr = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGABRT)  # faulthandler prints every thread's stack
        _, stderr = process.communicate(timeout=30)
        return "hang", timeout, stderr[-3000:]
    took = time.monotonic() - sent
    last = stderr.strip().splitlines()[-1] if stderr.strip() else ""
    if process.returncode == 143 and "terminated (SIGTERM)" in last:
        return "clean", took, ""
    return "other", took, f"exit {process.returncode}: {last[:160]}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--window", type=float, nargs=2, default=(1.5, 14.0), metavar=("A", "B"))
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--out", type=Path, default=ROOT / "docs/benchmarks/interrupt_compile.md")
    args = parser.parse_args()
    rng = random.Random(args.seed)
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for i in range(args.trials):
            delay = rng.uniform(*args.window)
            outcome, took, detail = trial(delay, args.timeout, Path(scratch))
            rows.append((i, delay, outcome, took, detail))
            print(f"{i:3d} SIGTERM at {delay:5.2f} s: {outcome} after {took:.1f} s {detail[:100]}")
    counts = {k: sum(r[2] == k for r in rows) for k in ("clean", "other", "hang")}
    ended = sorted(r[3] for r in rows if r[2] != "hang")
    lines = [
        "# SIGTERM during a run's first use of its kernels",
        "",
        f"`python benchmarks/interrupt_compile.py --trials {args.trials}` "
        f"(SIGTERM {args.window[0]:g}–{args.window[1]:g} s after the start, each run with an "
        f"empty numba cache; {time.strftime('%Y-%m-%d')}).",
        "",
        f'- clean (exit 143, "terminated"): **{counts["clean"]} of {args.trials}**',
        f"- ended otherwise: {counts['other']}",
        f"- still running {args.timeout:g} s after SIGTERM: {counts['hang']}",
        f"- seconds from SIGTERM to the end: median {ended[len(ended) // 2]:.1f}, "
        f"longest {ended[-1]:.1f} (a compile under way finishes first)"
        if ended
        else "",
        "",
        "| trial | SIGTERM at (s) | outcome | ended after (s) | detail |",
        "|---:|---:|---|---:|---|",
        *(
            f"| {i} | {delay:.2f} | {outcome} | {took:.1f} | {detail[:120].replace('|', '/')} |"
            for i, delay, outcome, took, detail in rows
        ),
        "",
    ]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()

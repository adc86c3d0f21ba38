"""What object storage and a Dask cluster cost, measured on localhost in one invocation (issue 24).

    python benchmarks/bench_storage.py [--rounds 3] [--rss-seeds 1000,100000] [--baseline REV]

An S3 stand-in (moto's server, a process of its own) and a real ``dask scheduler`` with ``dask
worker`` processes (one thread each, no nanny) are started here.  Rows:

* **local vs s3**, in this process, interleaved over ``--rounds``: ESN+FB, 256 seeds x 4,000 steps,
  chunks of 64, written to a local directory and to ``s3://`` (the ratio is what the store costs).
* **this commit vs ``--baseline``** (default: the commit before issue 24), each a fresh process on
  the same local run, interleaved: local runs are unchanged and as fast (the baseline runs from a
  ``git worktree``).
* **1 vs 2 Dask workers**: ESN+FB, 384 seeds x 6,000 steps, chunks of 16, to ``s3://``,
  coordinator's wall time.
* **the coordinator's peak RSS** (``ru_maxrss`` of the process running ``esn-fmu run --scheduler``)
  at each of ``--rss-seeds`` seeds, FB, 10 steps, chunks of 250, to ``s3://`` on 2 workers: whether
  it stays flat.

Writes the table to ``docs/benchmarks/bench_storage.txt`` (``--out``).
"""

from __future__ import annotations

import argparse
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CREDENTIALS = {
    "AWS_ACCESS_KEY_ID": "bench",
    "AWS_SECRET_ACCESS_KEY": "bench",
    "AWS_DEFAULT_REGION": "us-east-1",
}


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_port(port: int, timeout: float = 60) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with socket.socket() as sock:
            if sock.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.1)
    raise RuntimeError(f"nothing listens on port {port}")


class Services:
    """moto's S3 server and a Dask scheduler, with workers added and removed on demand."""

    def __init__(self) -> None:
        self.processes: list[subprocess.Popen] = []
        port = free_port()
        self._start([sys.executable, "-m", "moto.server", "-H", "127.0.0.1", "-p", str(port)])
        wait_port(port)
        self.endpoint = f"http://127.0.0.1:{port}"
        os.environ.update({"AWS_ENDPOINT_URL": self.endpoint, **CREDENTIALS})
        port = free_port()
        self._start(
            ["dask", "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"]
        )
        wait_port(port)
        self.scheduler = f"tcp://127.0.0.1:{port}"
        self.workers: list[subprocess.Popen] = []
        import s3fs

        self.bucket = f"bench-{uuid.uuid4().hex[:8]}"
        s3fs.S3FileSystem(skip_instance_cache=True).mkdir(self.bucket)

    def _start(self, command: list[str]) -> subprocess.Popen:
        process = subprocess.Popen(
            command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
        )
        self.processes.append(process)
        return process

    def set_workers(self, n: int) -> None:
        from distributed import Client

        while len(self.workers) > n:
            worker = self.workers.pop()
            worker.terminate()
            worker.wait(timeout=60)
        while len(self.workers) < n:
            self.workers.append(
                self._start(
                    [
                        "dask",
                        "worker",
                        self.scheduler,
                        "--nthreads",
                        "1",
                        "--no-nanny",
                        "--no-dashboard",
                    ]
                )
            )
        with Client(self.scheduler, timeout=30) as client:
            deadline = time.monotonic() + 120
            while len(client.scheduler_info()["workers"]) != n:
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the cluster did not reach {n} workers")
                time.sleep(0.2)

    def close(self) -> None:
        for process in reversed(self.processes):
            if process.poll() is None:
                process.terminate()
                try:
                    process.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    process.kill()


def local_vs_s3(services: Services, rounds: int, scratch: Path) -> dict:
    from esn_fmu import RunConfig, run

    config = RunConfig(method="esn+fb", steps=4000)
    run(config, range(16), scratch / "warm", chunk_size=16)  # compiled once, not timed
    times: dict[str, list[float]] = {"local": [], "s3": []}
    for r in range(rounds):
        for where in ("local", "s3") if r % 2 == 0 else ("s3", "local"):
            out = (
                scratch / f"local-{r}"
                if where == "local"
                else f"s3://{services.bucket}/local-vs-s3-{r}"
            )
            t = time.perf_counter()
            run(config, range(256), out, chunk_size=64)
            times[where].append(time.perf_counter() - t)
    ratios = [s / loc for s, loc in zip(times["s3"], times["local"])]
    return {
        "local_s": times["local"],
        "s3_s": times["s3"],
        "ratio_median": statistics.median(ratios),
        "ratios": ratios,
    }


_TIMED_RUN = """
import sys, time
from esn_fmu import RunConfig, run
config = RunConfig(method="esn+fb", steps=4000)
run(config, range(16), sys.argv[1] + "-warm", chunk_size=16)
t = time.perf_counter()
run(config, range(256), sys.argv[1], chunk_size=64)
print(time.perf_counter() - t)
"""


def against_baseline(baseline: str, rounds: int, scratch: Path) -> dict:
    tree = scratch / "baseline-tree"
    subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), baseline],
        check=True,
        capture_output=True,
    )
    try:
        times: dict[str, list[float]] = {"this": [], "baseline": []}
        for r in range(rounds):
            for which in ("this", "baseline") if r % 2 == 0 else ("baseline", "this"):
                env = {**os.environ, "PYTHONPATH": str(ROOT if which == "this" else tree)}
                done = subprocess.run(
                    [sys.executable, "-c", _TIMED_RUN, str(scratch / f"{which}-{r}")],
                    env=env,
                    capture_output=True,
                    text=True,
                    check=True,
                    cwd=scratch,
                )
                times[which].append(float(done.stdout.strip().splitlines()[-1]))
        ratios = [t / b for t, b in zip(times["this"], times["baseline"])]
        return {
            "baseline": baseline,
            "this_s": times["this"],
            "baseline_s": times["baseline"],
            "ratio_median": statistics.median(ratios),
            "ratios": ratios,
        }
    finally:
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
            capture_output=True,
        )


_COORDINATOR = """
import resource, sys, time
from esn_fmu.cli import main
t = time.perf_counter()
code = main(sys.argv[1:])
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print("RESULT", time.perf_counter() - t, rss, code, flush=True)
"""


def coordinator(args: list[str]) -> tuple[float, float]:
    """Wall time and peak RSS (MB) of ``esn-fmu ARGS`` in a fresh process."""
    done = subprocess.run(
        [sys.executable, "-c", _COORDINATOR, *args],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONWARNINGS": "ignore"},
    )
    line = [x for x in done.stdout.splitlines() if x.startswith("RESULT")]
    if done.returncode != 0 or not line or line[0].split()[3] != "0":
        raise RuntimeError(f"esn-fmu {' '.join(args)} failed: {done.stderr[-2000:]}")
    _, elapsed, rss_kb, _ = line[0].split()
    return float(elapsed), float(rss_kb) / 1024


def workers_scaling(services: Services, rounds: int) -> dict:
    times: dict[int, list[float]] = {1: [], 2: []}
    for r in range(rounds):
        for n in (1, 2) if r % 2 == 0 else (2, 1):
            services.set_workers(n)
            elapsed, _ = coordinator(
                [
                    "run",
                    "--method",
                    "esn+fb",
                    "--steps",
                    "6000",
                    "--seeds",
                    "384",
                    "--chunk-size",
                    "16",
                    "--scheduler",
                    services.scheduler,
                    "--quiet",
                    "--out",
                    f"s3://{services.bucket}/workers-{n}-{r}",
                ]
            )
            times[n].append(elapsed)
    speedups = [one / two for one, two in zip(times[1], times[2])]
    return {
        "one_s": times[1],
        "two_s": times[2],
        "speedup_median": statistics.median(speedups),
        "speedups": speedups,
    }


def coordinator_memory(services: Services, seeds: list[int]) -> list[dict]:
    services.set_workers(2)
    rows = []
    for n in seeds:
        elapsed, rss = coordinator(
            [
                "run",
                "--method",
                "fb",
                "--steps",
                "10",
                "--seeds",
                str(n),
                "--chunk-size",
                "250",
                "--scheduler",
                services.scheduler,
                "--quiet",
                "--out",
                f"s3://{services.bucket}/rss-{n}",
            ]
        )
        import s3fs

        manifest = s3fs.S3FileSystem(skip_instance_cache=True).info(
            f"{services.bucket}/rss-{n}/run.json"
        )["size"]
        rows.append(
            {
                "seeds": n,
                "chunks": -(-n // 250),
                "elapsed_s": elapsed,
                "peak_rss_mb": rss,
                "manifest_bytes": manifest,
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--rss-seeds", default="1000,100000")
    parser.add_argument(
        "--baseline", default="f85ca08", help="the commit to compare local runs with"
    )
    parser.add_argument(
        "--out", type=Path, default=ROOT / "docs" / "benchmarks" / "bench_storage.txt"
    )
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="esn-fmu-bench-storage-"))
    services = Services()
    lines = [
        f"# benchmarks/bench_storage.py, {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
        f"{os.cpu_count()} cores, {args.rounds} interleaved rounds",
        "",
    ]
    try:
        row = local_vs_s3(services, args.rounds, scratch)
        lines.append(
            f"local vs s3 (ESN+FB, 256 seeds x 4,000 steps, chunks of 64, in one process): local "
            f"{statistics.median(row['local_s']):.2f} s, s3 {statistics.median(row['s3_s']):.2f} "
            "s, "
            f"s3/local x{row['ratio_median']:.2f} (rounds "
            f"{', '.join(f'{r:.2f}' for r in row['ratios'])})"
        )
        row = against_baseline(args.baseline, args.rounds, scratch)
        lines.append(
            f"local run, this commit vs {row['baseline']} (same run, fresh processes): this "
            f"{statistics.median(row['this_s']):.2f} s, baseline "
            f"{statistics.median(row['baseline_s']):.2f} "
            f"s, this/baseline x{row['ratio_median']:.2f} (rounds "
            f"{', '.join(f'{r:.2f}' for r in row['ratios'])})"
        )
        row = workers_scaling(services, args.rounds)
        lines.append(
            "Dask, 1 vs 2 workers (ESN+FB, 384 seeds x 6,000 steps, chunks of 16, to s3, "
            "coordinator wall "
            f"time incl. start-up): 1 worker {statistics.median(row['one_s']):.1f} s, 2 workers "
            f"{statistics.median(row['two_s']):.1f} s, speed-up x{row['speedup_median']:.2f} "
            "(rounds "
            f"{', '.join(f'{r:.2f}' for r in row['speedups'])})"
        )
        lines.append("")
        lines.append(
            "coordinator (esn-fmu run --scheduler, 2 workers, FB, 10 steps, chunks of 250, to s3):"
        )
        lines.append("| seeds | chunks | wall s | coordinator peak RSS MB | run.json bytes |")
        lines.append("| ---: | ---: | ---: | ---: | ---: |")
        for r in coordinator_memory(services, [int(x) for x in args.rss_seeds.split(",")]):
            lines.append(
                f"| {r['seeds']:,} | {r['chunks']:,} | {r['elapsed_s']:.1f} | "
                f"{r['peak_rss_mb']:.0f} | "
                f"{r['manifest_bytes']:,} |"
            )
    finally:
        services.close()
        shutil.rmtree(scratch, ignore_errors=True)
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()

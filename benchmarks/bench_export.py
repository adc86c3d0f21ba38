"""The exported controller's cost per step against the compiled kernel's per-seed step, in one
invocation (issue: at most 1.5x).

    python benchmarks/bench_export.py [--steps 20000] [--out docs/benchmarks/bench_export.txt]

The FMU (FMI 3, r = 50, delta = 5, ESN+FB) is driven from C (``export_harness.c``, compiled here):
per step, set y, y_ref and the preview, read u, doStep, as an importer does, with no interpreter in
between.  The kernel is ``Simulation.blocks`` on the paper's plant, ESN+FB on the tracking task,
one numba thread, initialisation excluded (what ``ab_kernel.py`` times).  The two are timed in
alternation, five rounds each; the ratio of medians is the comparison.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def kernel_us(steps: int, seeds: int = 64) -> float:
    from esn_fmu import RunConfig, Simulation
    from esn_fmu.references import TRACKING

    config = RunConfig(method="esn+fb", reference=TRACKING, steps=steps)
    sim = Simulation(config, range(seeds))
    t = time.perf_counter()
    for _ in sim.blocks(1000):
        pass
    return (time.perf_counter() - t) / (seeds * steps) * 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    import numba
    from fmpy import read_model_description

    from esn_fmu import RunConfig, export_controller, run
    from plant_models.fmu_build.build import _compiler, _headers_dir

    numba.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run(RunConfig(method="esn+fb", steps=500), [0], tmp / "r")
        fmu = export_controller(tmp / "c.fmu", run=tmp / "r", seed=0)
        with zipfile.ZipFile(fmu) as z:
            z.extractall(tmp / "c")
        md = read_model_description(fmu)
        vr = {v.name: v.valueReference for v in md.modelVariables}
        harness = tmp / "harness"
        subprocess.run(
            [
                *_compiler(),
                "-O2",
                f"-I{_headers_dir()}",
                str(HERE / "export_harness.c"),
                "-o",
                str(harness),
                "-ldl",
                "-lm",
            ],
            check=True,
        )
        binary = next((tmp / "c" / "binaries").rglob("*.so"))
        command = [
            str(harness),
            str(binary),
            str(tmp / "c" / "resources") + "/",
            md.instantiationToken,
            str(args.steps),
            str(vr["y"]),
            str(vr["y_ref"]),
            str(vr["y_ref_preview"]),
            str(vr["u"]),
            "5",
        ]
        kernel_us(200)  # compile / load outside the timing
        fmu_ns, kernel = [], []
        for _ in range(5):
            fmu_ns.append(
                float(subprocess.run(command, check=True, capture_output=True, text=True).stdout)
            )
            kernel.append(kernel_us(2000))
    fmu_us, kernel_med = statistics.median(fmu_ns) / 1000, statistics.median(kernel)
    text = (
        f"exported controller (FMI 3, r=50, delta=5, ESN+FB), one step from C (set inputs, get u, "
        f"doStep): median {fmu_us:.3f} us (rounds {', '.join(f'{x / 1000:.3f}' for x in fmu_ns)})\n"
        f"compiled kernel, one seed-step (ESN+FB tracking, 64 seeds x 2000 steps, 1 thread): "
        f"median {kernel_med:.3f} us (rounds {', '.join(f'{x:.3f}' for x in kernel)})\n"
        f"ratio exported / kernel: {fmu_us / kernel_med:.2f}\n"
    )
    sys.stdout.write(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

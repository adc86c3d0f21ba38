"""Commissioning on plants esn-fmu has never seen: ESN+FB out of the box with the paper's settings
(``--commissioning off``) and with commissioning (the default), against ``tune``'s best.

Every run is what a user types with nothing but the FMU, its inputs and outputs and the
reference.  The plants: the zoo (``plant_models.fmus.ZOO``, step and tracking), the classes tool
exports are full of (``CLASSES``: a cooler with a negative gain, a transport delay and an
off-rest start; a lightly damped mass; a 2 x 2 blend declaring only its outputs' units), and
the MIMO zoo (``MIMO_ZOO``, each output stepped), and plants exported by another tool (PythonFMU,
``plant_models.exports``: no units, no ranges, the user giving the actuator's limits as
``--input-min/--input-max``), with what commissioning found, or why it could not.
Per run, over seeds: the median seed's transient MAE (the first 20 % of the steps) and final MAE
(the last 20 %) in % of the region the run visits (:func:`esn_fmu.scoring.seed_errors`; for the
MIMO plants each output's mean |e| in % of its step), and the diverged or run-away seeds.  The
tuned numbers are docs/zoo.md's (``tune``, 60 trials, the study's best on the same 100 seeds).
Commissioning's own cost is its experiment's wall time against the commissioned run's.

Writes ``docs/commissioning.md`` (from its template's marked tables) and
``docs/commissioning/commissioning.csv`` (``third_party.csv``).

    python benchmarks/commissioning.py                    # 100 seeds, 3,000 steps
    python benchmarks/commissioning.py --seeds 10 --out /tmp/c
"""

from __future__ import annotations

import argparse
import logging
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from esn_fmu import TRACKING, FmuPlantConfig, RunConfig, Step, read_manifest, run
from esn_fmu.commissioning import commission_run
from esn_fmu.errors import EsnFmuError
from esn_fmu.logs import read_log
from esn_fmu.scoring import seed_errors
from plant_models.fmus import CLASSES, MIMO_ZOO, ZOO, build_fmu
from plant_models.exports import build_pythonfmu
from plant_models.mimo import mimo_model

sys.path.insert(0, str(Path(__file__).resolve().parent))
from zoo import STEP_LEVEL  # noqa: E402  (the zoo benchmark's step levels)

ROOT = Path(__file__).resolve().parent.parent
LEVELS = {**STEP_LEVEL, "cooler": 40.0, "mass_spring": 1.0}
MIMO_LEVELS = {
    "quadruple_tank": (14.0, 11.0),
    "two_zone": (300.0, 296.0),
    "mixing_tank": (1.2, 55.0),
    "quadruple_tank_nmp": (14.0, 12.0),
    "blend": (1.2, 55.0),
}
MODEL_OF = {"blend": "mixing_tank"}
"""The MIMO plant each FMU is (the blend is the mixing tank declaring only its outputs' units)."""
BEGIN, END = "<!-- commissioning table -->", "<!-- end of the commissioning table -->"
THIRD_BEGIN, THIRD_END = "<!-- third-party table -->", "<!-- end of the third-party table -->"
THIRD_PARTY = {
    "coupled_inertias": (dict(inputs="tau", outputs="w[2]", input_min=-10, input_max=10), 20.0),
    "state_space": (dict(input_min=-1, input_max=1), 1.0),
    "state_space --param A=-1": (dict(parameters={"A": -1.0}, input_min=-1, input_max=1), 0.5),
    "noisy_room": (dict(inputs="P", outputs="T", input_min=0, input_max=2000), 293.15),
}
"""The PythonFMU plants: what a user gives (the FMU declares no limits) and the step level."""


def _flags(given: dict) -> str:
    """What :data:`THIRD_PARTY` gives, as the flags a user types."""
    out = []
    for key, value in given.items():
        if key == "parameters":
            out += [f"--param {k}={v:g}" for k, v in value.items()]
        else:
            out.append(f"--{key.rstrip('s').replace('_', '-')} {value}")
    return " ".join(out)


def third_party_row(label: str, mode: str, seeds: int, steps: int, work: Path) -> dict:
    """One PythonFMU plant stepped to its level, commissioned or not: the errors, what
    commissioning found and chose (its line), or the reason the run stopped."""
    given, level = THIRD_PARTY[label]
    fmu = FmuPlantConfig(path=build_pythonfmu(label.split()[0]), commissioning=mode, **given)
    config = RunConfig(method="esn+fb", reference=Step(level=level), steps=steps, plant=fmu)
    row = {"plant": label, "task": "step", "mode": mode, "found": "", "stopped": ""}
    try:
        done = commission_run(config, log=False) if mode != "off" else None
        if done is not None:
            row["found"] = done.found.line() if done.found is not None else done.skipped
        out = work / f"third-{label.replace(' ', '_')}-{mode}"
        summary = run(config, range(seeds), out, overwrite=True, progress=None)
    except EsnFmuError as exc:  # what the user reads: the run says why
        row["stopped"] = str(exc)
        return row
    errors = seed_errors(read_log(out, columns=["seed", "k", "y_ref", "y"]), steps)
    row.update(
        transient=float(errors["transient"].median()),
        final=float(errors["final"].median()),
        diverged=int(summary.n_diverged),
        ran_away=int(summary.n_ran_away),
    )
    return row


def third_party_table(rows: pd.DataFrame) -> str:
    lines = [
        "| plant (PythonFMU) | flags | paper's settings: transient / final % | commissioned: "
        "transient / final % | what commissioning found and chose |",
        "| --- | --- | --- | --- | --- |",
    ]

    def result(r: pd.Series) -> str:
        if r["stopped"]:
            return f"stopped: {r['stopped']}"
        return f"{r['transient']:.3g} / {r['final']:.3g}{_bad(r)}"

    for label, group in rows.groupby("plant", sort=False):
        off = group[group["mode"] == "off"].iloc[0]
        on = group[group["mode"] == "auto"].iloc[0]
        found = on["found"] or ""
        lines.append(
            f"| {label.split()[0]} | `{_flags(THIRD_PARTY[label][0])}` | {result(off)} | "
            f"{result(on)} | "
            f"{found.replace('|', '/')} |"
        )
    return "\n".join(lines)


def siso_row(name: str, task: str, mode: str, seeds: int, steps: int, work: Path) -> dict:
    reference = Step(level=LEVELS[name]) if task == "step" else TRACKING
    fmu = FmuPlantConfig(path=build_fmu(name, 2), commissioning=mode)
    config = RunConfig(method="esn+fb", reference=reference, steps=steps, plant=fmu)
    cost = np.nan
    if mode != "off":
        started = time.perf_counter()
        commission_run(config)
        cost = time.perf_counter() - started
    out = work / f"{name}-{task}-{mode}"
    summary = run(config, range(seeds), out, overwrite=True, progress=None)
    errors = seed_errors(read_log(out, columns=["seed", "k", "y_ref", "y"]), steps)
    chosen = read_manifest(out).get("commissioning", {}).get("settings", {})
    return {
        "plant": name,
        "task": task,
        "mode": mode,
        "transient": float(errors["transient"].median()),
        "final": float(errors["final"].median()),
        "diverged": int(summary.n_diverged),
        "ran_away": int(summary.n_ran_away),
        "run_s": summary.elapsed_s,
        "commission_s": cost,
        "k_p": chosen.get("k_p"),
        "k_d": chosen.get("k_d"),
        "step_factor": chosen.get("step_factor"),
    }


def mimo_row(name: str, mode: str, seeds: int, steps: int, work: Path) -> dict:
    model = mimo_model(MODEL_OF.get(name, name))
    levels = MIMO_LEVELS[name]
    fmu = FmuPlantConfig(
        path=build_fmu(name, 2),
        inputs=tuple(s.name for s in model.inputs),
        outputs=tuple(s.name for s in model.outputs),
        commissioning=mode,
    )
    config = RunConfig(method="esn+fb", reference=Step(level=levels), steps=steps, plant=fmu)
    out = work / f"{name}-{mode}"
    summary = run(config, range(seeds), out, overwrite=True, progress=None)
    log = read_log(out)
    rest = np.array([s.start for s in model.outputs])
    step = np.abs(np.array(levels) - rest)
    window = max(1, steps // 5)
    finals, transients = [], []
    for j, s in enumerate(model.outputs):
        e = (log[f"y_ref[{s.name}]"] - log[f"y[{s.name}]"]).abs().to_numpy().reshape(seeds, steps)
        finals.append(100 * float(np.nanmedian(e[:, -window:].mean(axis=1))) / step[j])
        transients.append(100 * float(np.nanmedian(e[:, :window].mean(axis=1))) / step[j])
    return {
        "plant": name,
        "task": "step",
        "mode": mode,
        "transient": max(transients),
        "final": max(finals),
        "transient_by_output": transients,
        "final_by_output": finals,
        "diverged": int(summary.n_diverged),
        "ran_away": int(summary.n_ran_away),
        "run_s": summary.elapsed_s,
    }


def _bad(row: pd.Series) -> str:
    """The diverged and run-away seeds of a row, where there are any."""
    if not (row["diverged"] or row["ran_away"]):
        return ""
    return f" ({row['diverged']} diverged, {row['ran_away']} ran away)"


def table(rows: pd.DataFrame, tuned: pd.DataFrame) -> str:
    lines = [
        "| plant | task | paper's settings: transient / final % | commissioned: transient / "
        "final % | tuned: transient / final % | commissioned within 2x tuned | final <= 3 % | "
        "chosen | commissioning's cost |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (plant, task), group in rows.groupby(["plant", "task"], sort=False):
        off = group[group["mode"] == "off"].iloc[0]
        on = group[group["mode"] == "auto"].iloc[0]
        t = tuned[(tuned["plant"] == plant) & (tuned["task"] == task)]
        tt = (float(t["transient"].iloc[0]), float(t["final"].iloc[0])) if len(t) else None
        within = "" if tt is None else ("yes" if on["transient"] <= 2 * tt[0] else "**no**")
        chosen = (
            ""
            if pd.isna(on.get("k_p"))
            else f"K_P {on['k_p']:.3g}, K_D {on['k_d']:.3g}, h x{on['step_factor']:g}"
        )
        cost = (
            ""
            if pd.isna(on.get("commission_s"))
            else f"{on['commission_s']:.2f} s ({100 * on['commission_s'] / on['run_s']:.0f} %)"
        )
        lines.append(
            f"| {plant} | {task} | {off['transient']:.3g} / {off['final']:.3g}{_bad(off)} | "
            f"{on['transient']:.3g} / {on['final']:.3g}{_bad(on)} | "
            + ("" if tt is None else f"{tt[0]:.3g} / {tt[1]:.3g}")
            + f" | {within} | {'yes' if on['final'] <= 3 else '**no**'} | {chosen} | {cost} |"
        )
    return "\n".join(lines)


def _between(text: str, begin: str, end: str, body: str) -> str:
    """``text`` with what lies between the markers ``begin`` and ``end`` replaced by ``body``."""
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    return f"{head}{begin}\n{body}\n{end}{tail}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--out", type=Path, default=ROOT / "docs")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    started = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        for name in (*ZOO, *(n for n in CLASSES if n not in MODEL_OF)):
            for task in ("step", "tracking"):
                for mode in ("off", "auto"):
                    rows.append(siso_row(name, task, mode, args.seeds, args.steps, work))
                    r = rows[-1]
                    print(
                        f"{name} {task} {mode}: {r['transient']:.3g} / {r['final']:.3g}", flush=True
                    )
        for name in (*MIMO_ZOO, *MODEL_OF):
            for mode in ("off", "auto"):
                rows.append(mimo_row(name, mode, args.seeds, args.steps, work))
                r = rows[-1]
                print(f"{name} {mode}: {r['transient']:.3g} / {r['final']:.3g}", flush=True)
        third = []
        for label in THIRD_PARTY:
            for mode in ("off", "auto"):
                third.append(third_party_row(label, mode, args.seeds, args.steps, work))
                print(f"{label} {mode}: {third[-1]}", flush=True)
    frame, third = pd.DataFrame(rows), pd.DataFrame(third)
    tuned = pd.read_csv(ROOT / "docs" / "zoo" / "zoo.csv")
    tuned = tuned[tuned["method"] == "esn+fb (tuned)"]
    (args.out / "commissioning").mkdir(parents=True, exist_ok=True)
    frame.to_csv(args.out / "commissioning" / "commissioning.csv", index=False)
    third.to_csv(args.out / "commissioning" / "third_party.csv", index=False)
    page = args.out / "commissioning.md"
    made = (
        f"Made by `python benchmarks/commissioning.py --seeds {args.seeds} --steps {args.steps}` "
        f"({(time.perf_counter() - started) / 60:.1f} minutes on the 2-core machine)."
    )
    text = _between(page.read_text(), BEGIN, END, f"{made}\n\n{table(frame, tuned)}")
    page.write_text(_between(text, THIRD_BEGIN, THIRD_END, third_party_table(third)))
    print(f"wrote {page}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

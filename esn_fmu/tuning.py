"""Tuning the controller for a plant and a task: ``esn-fmu tune`` (:func:`tune`, also
``esn_fmu.tune``).

A study searches the controller's hyperparameters (:data:`SPACE`: the P-D gains, RLS's
regularisation and forgetting factor, the reservoir's leak and spectral radius, and an FMU's
sample period) with Optuna's TPE sampler.  Each trial is an ordinary run of a few seeds
(:func:`esn_fmu.run`, its seeds spread over the run's executor), scored on the run's own log
(:func:`seed_errors`, :func:`objective`; for several outputs the mean over them,
:func:`run_errors`).  The first trial is the configuration as given (the
defaults), so the best is never worse than them.

What a study directory holds (one owner of the layout: this module)::

    OUT/study.journal          Optuna's journal storage: every trial, for --resume
    OUT/trials/NNNNN/          each trial's run (read_log / read_manifest like any run)
    OUT/best.toml              the best configuration as a study file (esn-fmu run --config)
    OUT/tune.json              the summary: best and given trials, every trial, the overhead
                               (written after every trial, and at the end)

Determinism: trials run one after another (or ``parallel_trials`` at once), and the sampler of
the trials after n finished ones is seeded from the study's seed and n, so the same command gives
the same study, and a study resumed after an interruption (the unfinished trial is run again with
its parameters) is the study run without one.  Optuna is the optional extra ``esn-fmu[tune]``.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ._version import __version__
from .config import RunConfig, read_toml, study_config
from .digest import file_sha256
from .errors import ConfigError, EsnFmuError, OutputError
from .storage import RunLock, locate


__all__ = [
    "Dimension",
    "SPACE",
    "TuneResult",
    "tune",
    "seed_errors",
    "region_span",
    "objective",
    "score_run",
    "run_errors",
    "search_space",
    "study_file",
    "open_study",
    "read_study",
    "trial_run",
    "TRANSIENT_FRACTION",
    "FINAL_FRACTION",
    "DIVERGED_PENALTY",
]

logger = logging.getLogger(__name__)

JOURNAL, TRIALS, BEST, SUMMARY = "study.journal", "trials", "best.toml", "tune.json"
"""The study directory's names."""
from .scoring import (  # noqa: E402
    DIVERGED_PENALTY,
    FINAL_FRACTION,
    TRANSIENT_FRACTION,
    objective,
    region_span,
    run_errors,
    score_run,
    seed_errors,
)
from .commissioning import commissioned_once  # noqa: E402
from .search_space import (  # noqa: E402
    SPACE,
    Dimension,
    apply_point,
    centred,
    given_values,
    own_step,
    search_space,
)

STUDY_NAME = "esn-fmu-tune"
TUNE_VERSION = 1
"""The layout and the study's identity record; a study of another version is not resumed."""

DEFAULT_TRIAL_SEEDS = 8
"""Seeds per trial when none are given (``--seeds``)."""


# -- scoring: the run's own log ---------------------------------------------------------------


# -- the study file ---------------------------------------------------------------------------


def study_file(config: RunConfig, seeds: Sequence[int]) -> dict[str, Any]:
    """``config`` as a TOML study file's tables (``esn-fmu run --config`` reads them back to the
    same config): an FMU plant as ``[fmu]``, unset fields left out, and the ``seeds``."""

    def given(value: Any) -> bool:  # TOML has no null: a value (of each element) not given
        return value is not None and not (
            isinstance(value, list) and value and all(v is None for v in value)
        )

    def drop_none(node: Any) -> Any:
        if isinstance(node, dict):
            return {k: drop_none(v) for k, v in node.items() if given(v)}
        return node

    data = drop_none(config.to_dict())
    plant = data.pop("plant")
    if "fmu" in plant:
        data["fmu"] = plant["fmu"]
    elif set(plant) == {"name"}:  # a built-in plant with several inputs and outputs
        data["plant"] = plant
    else:  # a built-in plant by its name (and switch step)
        from plant_models import builtin_plant_names, builtin_plant_spec

        spec = config.plant
        switch = {} if spec.switch_step is None else {"switch_step": spec.switch_step}
        if (
            spec.name not in builtin_plant_names()
            or builtin_plant_spec(spec.name, **switch) != spec
        ):
            raise ConfigError(
                f"tune: the plant {spec.name!r} has coefficients of its own, which a study file "
                "cannot name"
            )
        data["plant"] = {"name": spec.name, **switch}
    seeds = [int(s) for s in seeds]
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        data["seeds"], data["seed_start"] = len(seeds), seeds[0]
    else:
        data["seeds"] = seeds
    return data


def _write_study_file(path: Path, config: RunConfig, seeds: Sequence[int]) -> None:
    import tomli_w

    data = study_file(config, seeds)
    text = (
        f"# esn-fmu tune's best configuration (esn-fmu {__version__}): esn-fmu run --config "
        f"{path.name} --out RUN\n" + tomli_w.dumps(data)
    )
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
    back = read_toml(path)
    back.pop("seeds", None), back.pop("seed_start", None)
    if study_config(back) != config:  # the file must say exactly what was tuned
        raise EsnFmuError(f"{path}: the study file does not read back to the tuned configuration")


# -- the study --------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TuneResult:
    """What a finished study reports."""

    out: Path
    best_trial: int
    best_value: float
    best_params: dict[str, float]
    best_config: RunConfig
    best_metrics: dict[str, float]
    default_value: float | None
    n_trials: int
    n_failed: int
    elapsed_s: float
    overhead: float
    """What the study itself cost in this call (sampling, scoring, bookkeeping, the journal and
    the summaries: the call's wall time less its trials' runs) as a fraction of the runs' time."""

    def line(self) -> str:
        """The summary the CLI prints."""
        default = (
            ""
            if self.default_value is None
            else f" (the configuration as given: {self.default_value:.4g})"
        )
        params = ", ".join(f"{k}={v:.4g}" for k, v in self.best_params.items())
        return (
            f"{self.n_trials} trials ({self.n_failed} failed) in {self.elapsed_s:.0f} s: best "
            f"trial {self.best_trial}, score {self.best_value:.4g}{default}; final MAE "
            f"{self.best_metrics.get('final_mae_pct', math.nan):.3g} % of the reference's region, "
            f"{self.best_metrics.get('diverged', 0)} diverged; {params}; study file "
            f"{self.out / BEST}"
        )


def _require_optuna() -> Any:
    try:
        import optuna
        import tomli_w  # noqa: F401
    except ImportError as exc:
        raise ConfigError(
            f"esn-fmu tune needs Optuna and tomli-w ({exc.name} is missing): pip install "
            "'esn-fmu[tune]'"
        ) from None
    return optuna


def _identity(config: RunConfig, seeds: list[int], space: Mapping[str, Dimension]) -> dict:
    """What a study is of: ``--resume`` refuses a study of anything else."""
    fmu = config.fmu
    if fmu is not None and not Path(fmu.path).is_file():
        raise ConfigError(f"FMU {str(fmu.path)!r} does not exist")
    digest = None if fmu is None else file_sha256(fmu.path)
    return {
        "tune_version": TUNE_VERSION,
        "config": config.to_dict(),
        "fmu_sha256": digest,
        "seeds": seeds,
        "space": {n: d.record() for n, d in space.items()},
    }


def _differences(a: Any, b: Any, where: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += _differences(a.get(key), b.get(key), f"{where}.{key}" if where else key)
        return out
    return [] if a == b else [f"{where}: {b!r} in the study, {a!r} now"]


def _prepare(out: Path, *, resume: bool, overwrite: bool) -> str | None:
    """Check that ``out`` can take the study, and clear it for a new one (``--overwrite``); what
    a refusal later must take back: ``"directory"`` (this call made ``out``), ``"files"`` (a
    new study in an empty or cleared ``out``), ``None`` (a resumed study)."""
    if resume and overwrite:
        raise ConfigError("--resume and --overwrite exclude each other")
    if out.exists() and not out.is_dir():
        raise OutputError(f"tune --out {str(out)!r} is a file, not a directory")
    journal = out / JOURNAL
    if resume:
        if not journal.is_file():
            raise ConfigError(f"--resume: {str(out)!r} holds no study ({JOURNAL} is missing)")
        return None
    made = "files" if out.exists() else "directory"
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise OutputError(
                f"tune --out {str(out)!r} exists and is not empty: give a new directory, "
                "--resume to continue its study, or --overwrite to replace it"
            )
        foreign = sorted(p.name for p in out.iterdir() if p.name not in _OWN)
        if foreign:
            raise OutputError(
                f"--overwrite: {str(out)!r} holds what esn-fmu tune did not write "
                f"({', '.join(foreign[:5])}): refusing to delete it"
            )
        _remove_own(out)
    out.mkdir(parents=True, exist_ok=True)
    return made


def _remove_own(out: Path) -> None:
    """Delete what ``tune`` writes in a study directory (:data:`_OWN`), and nothing else."""
    for name in _OWN:
        target = out / name
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()


_OWN = (JOURNAL, TRIALS, BEST, SUMMARY, "report", f".{BEST}.tmp", f".{SUMMARY}.tmp")
"""Everything a study directory may hold (what --overwrite deletes, and nothing else)."""


def _sampler(optuna: Any, study_seed: int, finished: int, *, parallel: bool = False) -> Any:
    """The sampler of the trials after ``finished`` finished trials: seeded from the study's seed
    and that count, so a resumed study draws what the uninterrupted one would; ``parallel``:
    trials asked together, each told the others are running (TPE's constant liar), so they
    differ."""
    seed = int(np.random.SeedSequence([study_seed, finished]).generate_state(1)[0])
    return optuna.samplers.TPESampler(seed=seed, constant_liar=parallel)


def tune(
    config: RunConfig,
    out: str | os.PathLike[str],
    *,
    trials: int | None = 60,
    timeout: float | None = None,
    seeds: Sequence[int] | range = range(DEFAULT_TRIAL_SEEDS),
    search: Mapping[str, tuple[float, float] | None] | None = None,
    study_seed: int = 0,
    resume: bool = False,
    overwrite: bool = False,
    run_options: Mapping[str, Any] | None = None,
    parallel_trials: int = 1,
    on_trial: Callable[[dict[str, Any]], None] | None = None,
) -> TuneResult:
    """Search the controller's hyperparameters for ``config``'s plant and task.

    Parameters
    ----------
    config
        The run to tune (its plant, reference, method and steps); the study's first trial is it
        as given.
    out
        A new local directory for the study (``--resume``: one holding a study).
    trials, timeout
        The budget: trials in the study (counting those before a resume), and/or seconds of this
        call (at least one trial runs; one that has started when the time runs out finishes).
    seeds
        The seeds every trial runs (a few: the score is their mean).
    search
        Names of :data:`SPACE` to search, each with a range ``(low, high)`` or ``None`` (its
        default); ``None`` searches every dimension that applies.
    study_seed
        Seeds the sampler (the same command gives the same study).
    resume
        Continue the study in ``out`` (the same config, seeds and space, else a
        :class:`ConfigError`).
    run_options
        Passed to every trial's :func:`esn_fmu.run` (``executor``, ``workers``, ``isolate``,
        ``chunk_size``, ``engine``, ``progress``).
    parallel_trials
        Trials run at once: each in a worker process of its own (its seeds in one chunk there),
        or on ``run_options["executor"]`` when that is an :class:`~concurrent.futures.Executor`
        (Dask's: the trials' runs stay on the workers, only their scores come back).  1 (the
        default): one trial after the other, its seeds spread over the executor.  The study is
        the same for the same number (the sampler sees the same finished trials).
    on_trial
        Called after each trial with its record (what ``tune.json`` lists).
    """
    optuna = _require_optuna()
    if trials is None and timeout is None:
        raise ConfigError("tune: give a budget, a number of trials or a wall time")
    if trials is not None and (isinstance(trials, bool) or not isinstance(trials, int)):
        raise ConfigError(f"tune: trials={trials!r} must be an integer")
    if trials is not None and trials < 1:
        raise ConfigError(f"tune: a budget of {trials} trials runs nothing: give at least 1")
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        raise ConfigError(f"tune: timeout={timeout!r} must be a number of seconds > 0")
    if isinstance(parallel_trials, bool) or not isinstance(parallel_trials, int):
        raise ConfigError(f"tune: parallel_trials={parallel_trials!r} must be an integer")
    if parallel_trials < 1:
        raise ConfigError(f"tune: parallel_trials={parallel_trials} must be at least 1")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ConfigError("tune: every trial needs at least one seed")
    if isinstance(study_seed, bool) or not isinstance(study_seed, int) or study_seed < 0:
        raise ConfigError(f"tune: study_seed={study_seed!r} must be an integer >= 0")
    config = config.with_absolute_paths()  # best.toml names the FMU wherever it is read
    config, commissioned = commissioned_once(config)
    space = search_space(config, search)
    if commissioned:
        space = centred(space, config, search)
    out = _study_directory(out)
    clock = {"started": time.perf_counter(), "runs_s": 0.0}  # the study's cost is the rest
    identity = _identity(config, seeds, space)
    step = own_step(config)
    run_options = dict(run_options or {})
    run_options.setdefault("chunk_size", _spread(len(seeds), run_options.get("workers")))
    parallel = run_options.get("executor", "auto")
    parallel = parallel if not isinstance(parallel, str) else "processes"
    parents = [p for p in out.parents if not p.exists()]  # made for the lock, taken back
    out.parent.mkdir(parents=True, exist_ok=True)  # if refused
    made = running = None
    try:
        with RunLock(out):  # one writer per study, as per run, from before --overwrite deletes
            made = _prepare(out, resume=resume, overwrite=overwrite)
            study = _open_study(optuna, out, identity, study_seed, resume=resume)
            if not resume:
                given = given_values(config, space)
                if given is not None:
                    study.enqueue_trial(given, user_attrs={"given": True})
            running = _Study(out, study, optuna, config, seeds, space, step, clock)
            _run_study(
                running,
                trials,
                timeout,
                parallel_trials,
                study_seed,
                run_options,
                parallel,
                on_trial,
            )
            return running.finish()
    except (ConfigError, OutputError):
        # refused (a study of something else, the config as given cannot run, another writer):
        # a new study leaves nothing behind
        if made is not None and not (running is not None and running.complete()):
            _remove_study(out, made)
        for folder in parents:  # deepest first
            try:
                folder.rmdir()
            except OSError:
                break
        raise


def _run_study(
    running: "_Study",
    trials: int | None,
    timeout: float | None,
    parallel_trials: int,
    study_seed: int,
    run_options: dict[str, Any],
    parallel: Any,
    on_trial: Callable[[dict[str, Any]], None] | None,
) -> None:
    """Run trials until the budget is spent, ``tune.json`` and ``best.toml`` written after
    every batch (an interrupted study lists every trial that finished)."""
    study, optuna = running.study, running.optuna
    ran = 0  # trials run in this call: a wall time runs at least one
    while True:
        used = _budget_used(study)
        if trials is not None and used >= trials:
            break
        if (
            timeout is not None
            and ran
            and time.perf_counter() - running.clock["started"] >= timeout
        ):
            break
        n = min(parallel_trials, trials - used) if trials is not None else parallel_trials
        ran += n
        study.sampler = _sampler(optuna, study_seed, used, parallel=n > 1)
        records = running.run_trials(n, run_options, parallel)
        running.write_summary()
        for record in records:
            if on_trial is not None:
                on_trial(record)


def _study_directory(out: str | os.PathLike[str]) -> Path:
    """The local directory a study lives in (``file://`` taken as ``run`` takes it, links
    resolved); an object store is refused (Optuna's journal is a local file)."""
    location = locate(out, write=True)
    if not location.is_local:
        raise ConfigError(
            f"tune --out {str(out)!r}: a study lives on a local disk (Optuna's journal file); give "
            "a local directory (the trials' runs may still be scaled out with --scheduler)"
        )
    return Path(location.path) if "://" in os.fspath(out) else Path(out)  # as given, to show


def _remove_study(out: Path, made: str) -> None:
    """Take back what a refused new study wrote: its files, and ``out`` itself if this call
    made it (``made``: ``"directory"`` or ``"files"``)."""
    _remove_own(out)
    if made == "directory":
        shutil.rmtree(out, ignore_errors=True)


def _open_study(optuna: Any, out: Path, identity: dict, study_seed: int, *, resume: bool) -> Any:
    """The study in ``out``: a new one recording what it is of, or (``resume``) the one there,
    refused if it is of anything else; its interrupted trials failed and queued again with their
    parameters."""
    if not resume:
        study = optuna.create_study(
            study_name=STUDY_NAME,
            storage=_storage(out),
            direction="minimize",
            sampler=_sampler(optuna, study_seed, 0),
        )
        study.set_user_attr("identity", identity)
        study.set_user_attr("study_seed", study_seed)
        return study
    study = _load(optuna, out, _sampler(optuna, study_seed, 0))  # reads; writes nothing
    recorded = study.user_attrs.get("identity")
    problems = _differences(identity, recorded) if recorded is not None else ["no identity"]
    if problems:
        raise ConfigError(
            f"--resume: the study in {str(out)!r} is of something else: {'; '.join(problems[:4])}"
        )
    if study.user_attrs.get("study_seed") != study_seed:
        raise ConfigError(
            f"--resume: the study was seeded with {study.user_attrs.get('study_seed')}, not "
            f"{study_seed}"
        )
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(t.params, user_attrs={"rerun_of": t.number})
    return study


def _values(params: Mapping[str, Any], space: Mapping[str, Dimension]) -> dict[str, float]:
    """A trial's hyperparameter values by name, from what its sampler drew."""
    return {n: d.value(params[d.key]) for n, d in space.items()}


def _budget_used(study: Any) -> int:
    """Trials that count toward ``trials``: every finished one but those an interruption failed
    (run again)."""
    rerun = {t.user_attrs.get("rerun_of") for t in study.get_trials(deepcopy=False)}
    return len(
        [
            t
            for t in study.get_trials(deepcopy=False)
            if t.state.is_finished() and t.number not in rerun
        ]
    )


def _spread(n_seeds: int, workers: int | None) -> int:
    """Seeds per chunk: a trial's seeds spread over the workers (every core by default)."""
    workers = workers or os.cpu_count() or 1
    return max(1, -(-n_seeds // workers))


def _trial_record(t: Any, space: Mapping[str, Dimension]) -> dict[str, Any]:
    """A trial as ``tune.json`` lists it: its values by name (not as drawn)."""
    return {
        "number": t.number,
        "state": t.state.name,
        "value": t.value if t.value is not None else math.nan,
        "params": _values(t.params, space) if t.params else {},
        **t.user_attrs.get("result", {}),
        **{k: v for k, v in t.user_attrs.items() if k not in ("given", "result")},
    }


@dataclass(frozen=True)
class _TrialRun:
    """One trial's run and its score, wherever it runs (here, a worker process, a Dask
    worker): ``(score, metrics, run seconds)``.  ``where`` is the run directory, or ``None``
    for a temporary one of the worker's, removed after scoring (a machine that shares no disk
    with the study)."""

    config: RunConfig
    seeds: list[int]
    where: str | None
    run_options: dict[str, Any]
    one_thread: bool = False
    """Run the compiled kernels on one thread (several trials at once share the cores)."""

    def __call__(self) -> tuple[float, dict[str, float], float]:
        import tempfile

        from .runner import run

        if self.one_thread:
            import numba

            numba.set_num_threads(1)

        where = self.where or tempfile.mkdtemp(prefix="esn-fmu-trial-")
        try:
            started = time.perf_counter()
            run(self.config, self.seeds, where, overwrite=True, **self.run_options)
            run_s = time.perf_counter() - started
            value, metrics = score_run(where, self.config.steps)
        finally:
            if self.where is None:
                shutil.rmtree(where, ignore_errors=True)
        return value, metrics, run_s


def _run_all(runs: list[_TrialRun], what: list[str], parallel: Any) -> list[Any]:
    """Each trial's outcome: its result or the error it raised (an interruption is raised)."""
    if len(runs) == 1:
        try:
            return [runs[0]()]
        except EsnFmuError as exc:
            return [exc]
    if isinstance(parallel, str):
        from .executors import run_all_isolated

        return run_all_isolated(runs, what, workers=len(runs))
    futures = [parallel.submit(r) for r in runs]
    outcomes: list[Any] = []
    for future in futures:
        try:
            outcomes.append(future.result())
        except Exception as exc:  # noqa: BLE001 - a trial's failure on the executor is its outcome
            outcomes.append(exc if isinstance(exc, EsnFmuError) else EsnFmuError(f"{exc}"))
    return outcomes


@dataclass(slots=True)
class _Study:
    """A study being run: the Optuna study and what its trials are of."""

    out: Path
    study: Any
    optuna: Any
    config: RunConfig
    seeds: list[int]
    space: Mapping[str, Dimension]
    step: float
    clock: dict[str, float]
    """This call's start and its trials' run time: what the study itself costs is the rest."""

    def complete(self) -> list[Any]:
        states = (self.optuna.trial.TrialState.COMPLETE,)
        return self.study.get_trials(deepcopy=False, states=states)

    def run_trials(self, n: int, run_options: Mapping[str, Any], parallel: Any) -> list[dict]:
        """Ask for ``n`` trials, run and score them, tell the study; their records.  One trial
        runs here, with ``run_options``; several run at once (``parallel``: ``"processes"``, a
        worker process each, or an :class:`~concurrent.futures.Executor` such as Dask's, each
        trial's seeds in one chunk where it runs).  A run that fails is a failed trial (the
        study goes on), but not one whose output cannot be written, nor the configuration as
        given when it is not a valid run at all."""
        t0 = time.perf_counter()
        asked = [
            self.study.ask({d.key: d.distribution() for d in self.space.values()}) for _ in range(n)
        ]
        values = [_values(trial.params, self.space) for trial in asked]
        remote = n > 1 and not isinstance(parallel, str)  # no disk shared with this process
        runs = [
            _TrialRun(
                apply_point(self.config, v, self.space, self.step),
                self.seeds,
                None if remote else str(trial_run(self.out, trial.number)),
                dict(run_options) if n == 1 else {"executor": "inprocess", "isolate": False},
                one_thread=n > 1,
            )
            for trial, v in zip(asked, values)
        ]
        r0 = time.perf_counter()
        outcomes = _run_all(runs, [f"trial {t.number}" for t in asked], parallel)
        if n == 1:  # the run itself: its scoring is the study's own cost
            self.clock["runs_s"] += (
                0.0 if isinstance(outcomes[0], BaseException) else outcomes[0][2]
            )
        else:  # trials at once: the batch's wall time
            self.clock["runs_s"] += time.perf_counter() - r0
        records = [self._tell(t, v, o, t0) for t, v, o in zip(asked, values, outcomes)]
        best = min((t.value for t in self.complete()), default=math.nan)
        used = _budget_used(self.study)
        for record in records:  # the whole study's, a resumed one's too
            record["best_so_far"], record["trials_done"] = best, used
        for outcome in outcomes:  # what stops the study, once every trial is told
            if isinstance(outcome, OutputError):  # where trials are written, not what they try
                raise outcome
        return records

    def _tell(self, trial: Any, values: dict[str, float], outcome: Any, t0: float) -> dict:
        """Tell the study how ``trial`` went (``outcome``: its run's result or error)."""
        failed = self.optuna.trial.TrialState.FAIL
        if isinstance(outcome, BaseException):
            value, metrics, run_s = math.nan, {"error": str(outcome)}, 0.0
            trial.set_user_attr("error", str(outcome))
            self.study.tell(trial, state=failed)
            given = trial.user_attrs.get("given")
            if given and isinstance(outcome, ConfigError):
                raise ConfigError(
                    f"tune: the configuration as given cannot run: {outcome}"
                ) from outcome
            if not isinstance(outcome, OutputError):
                logger.warning("trial %d failed: %s", trial.number, outcome)
        else:
            value, metrics, run_s = outcome
            trial.set_user_attr(  # one attribute: each is a write to the journal
                "result", {**metrics, "run_s": run_s, "trial_s": time.perf_counter() - t0}
            )
            self.study.tell(trial, value)
        return {
            "number": trial.number,
            "state": "COMPLETE" if math.isfinite(value) else "FAIL",
            "value": value,
            "params": values,
            "run_s": run_s,
            "trial_s": time.perf_counter() - t0,
            **metrics,
        }

    def summary(self) -> dict[str, Any]:
        """What ``tune.json`` holds."""
        runs_s = self.clock["runs_s"]
        elapsed = time.perf_counter() - self.clock["started"]
        complete = self.complete()
        results = [t.user_attrs.get("result", {}) for t in complete]
        overheads = [(r["trial_s"] - r["run_s"]) / r["run_s"] for r in results if r.get("run_s")]
        given = [t for t in complete if t.user_attrs.get("given")]
        best = min(complete, key=lambda t: (t.value, t.number)) if complete else None
        return {
            "esn_fmu_version": __version__,
            "tune_version": TUNE_VERSION,
            "config": self.config.to_dict(),
            "seeds": self.seeds,
            "space": {n: d.record() for n, d in self.space.items()},
            "own_step_size": self.step if self.config.fmu is not None else None,
            "study_seed": self.study.user_attrs.get("study_seed"),
            "elapsed_s": elapsed,
            "runs_s": runs_s,
            "overhead": (elapsed - runs_s) / runs_s if runs_s else math.nan,
            "overhead_per_trial_median": float(np.median(overheads)) if overheads else math.nan,
            "best": None if best is None else _trial_record(best, self.space),
            "given": _trial_record(given[0], self.space) if given else None,
            "trials": [_trial_record(t, self.space) for t in self.study.get_trials(deepcopy=False)],
            "objective": (
                f"mean over seeds of transient ({TRANSIENT_FRACTION:.0%} first steps) plus final "
                f"({FINAL_FRACTION:.0%} last steps) MAE in % of the region the run visits; a "
                f"diverged seed counts {DIVERGED_PENALTY:g}"
            ),
        }

    def write_summary(self) -> dict[str, Any]:
        """Write ``tune.json`` and, once a trial finished, ``best.toml``; the summary."""
        summary = self.summary()
        tmp = self.out / f".{SUMMARY}.tmp"
        tmp.write_text(json.dumps(summary, indent=1, allow_nan=True))
        os.replace(tmp, self.out / SUMMARY)
        best = summary["best"]
        if best is not None:
            best_config = apply_point(self.config, best["params"], self.space, self.step)
            _write_study_file(self.out / BEST, best_config, self.seeds)
        return summary

    def finish(self) -> TuneResult:
        """Write the summaries; what the study found.  The given and the best trial's runs are
        run again here when they ran where this process cannot read them (a Dask worker), so
        the study directory holds them (the same runs: a trial is a function of its config)."""
        summary = self.write_summary()
        for record in (summary["given"], summary["best"]):
            if record is not None and not trial_run(self.out, record["number"]).is_dir():
                config = apply_point(self.config, record["params"], self.space, self.step)
                _TrialRun(config, self.seeds, str(trial_run(self.out, record["number"])), {})()
        best = summary["best"]
        if best is None:
            raise EsnFmuError(
                f"tune: no trial in {str(self.out)!r} finished (see the warnings); nothing to "
                "report"
            )
        params = {n: float(best["params"][n]) for n in self.space}
        return TuneResult(
            out=self.out,
            best_trial=int(best["number"]),
            best_value=float(best["value"]),
            best_params=params,
            best_config=apply_point(self.config, params, self.space, self.step),
            best_metrics={
                k: best[k] for k in ("transient_mae_pct", "final_mae_pct", "diverged") if k in best
            },
            default_value=None if summary["given"] is None else float(summary["given"]["value"]),
            n_trials=len(summary["trials"]),
            n_failed=len([t for t in summary["trials"] if t["state"] == "FAIL"]),
            elapsed_s=summary["elapsed_s"],
            overhead=summary["overhead"],
        )


def _storage(out: Path) -> Any:
    """The study's Optuna storage: a journal file in the study directory."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return JournalStorage(JournalFileBackend(str(out / JOURNAL)))


def _load(optuna: Any, out: Path, sampler: Any = None) -> Any:
    """The study in ``out``'s journal, read without writing; a damaged journal is a
    :class:`ConfigError` saying so."""
    try:
        lines = (out / JOURNAL).read_bytes().split(b"\n")
        for line in lines[:-1]:  # the last, unterminated, is a write cut short: Optuna skips it
            json.loads(line.decode("utf-8"))
        return optuna.load_study(study_name=STUDY_NAME, storage=_storage(out), sampler=sampler)
    except (ValueError, UnicodeDecodeError, KeyError, TypeError) as exc:  # JSONDecodeError too
        raise ConfigError(
            f"{str(out / JOURNAL)!r} is damaged ({type(exc).__name__}: {exc}); the study cannot "
            "be resumed: start it again with --overwrite"
        ) from None


def open_study(out: str | os.PathLike[str]) -> Any:
    """The Optuna study in the study directory ``out`` (for Optuna's own analysis tools)."""
    optuna = _require_optuna()
    if not (Path(out) / JOURNAL).is_file():
        raise ConfigError(f"{str(out)!r} holds no tune study ({JOURNAL} is missing)")
    return _load(optuna, Path(out))


def read_study(out: str | os.PathLike[str]) -> dict[str, Any]:
    """A study directory's summary (``tune.json``), as written after every trial."""
    path = Path(out) / SUMMARY
    if not path.is_file():
        raise ConfigError(f"{str(out)!r} holds no tune study ({SUMMARY} is missing)")
    return json.loads(path.read_text())


def trial_run(out: str | os.PathLike[str], number: int) -> Path:
    """The run directory of trial ``number`` of the study in ``out``."""
    return Path(out) / TRIALS / f"{int(number):05d}"

"""Run a tuning: Optuna's ask/tell on the study machinery's Monte Carlo runs, on Dask.

``run_tuning(tuning, DIR)`` writes

``DIR/tuning.toml``, ``DIR/start.toml``
    The tuning file as given and the case to tune as resolved (the starting gains);
    ``--resume`` checks that both still match.
``DIR/optuna.journal``
    The Optuna study (``JournalStorage`` on a ``JournalFileBackend``: an append-only log of
    every ask and tell, replayed on open), named after the tuning.
``DIR/trials.parquet/``
    One row per (trial, sample) in the study row format (:mod:`..studies.store`), method
    ``trial-<number>``, with the trial number and its Optuna parameters as columns.
``DIR/best.toml``, ``DIR/validation/``, ``DIR/tuning.md``, ``DIR/tuning.html``
    When every trial is told: the best trial's case, the held-out validation study of the
    best against the starting gains (``validation.toml`` is its study file), the report.

**Trials.** Trial 0 is the case's own gains (enqueued). Trials are asked in batches of
``budget.batch``: every trial of a batch is asked, one after the other, before any sample
runs; all the batch's samples go to Dask at once (several trials in flight); a trial is told
as soon as its last sample is in, and the next batch is asked only when the whole batch is
told. Each ask uses a new sampler seeded from ``(budget.seed, trial number)``, so the sampler
sees, at every ask, the same told trials and the same random stream whatever the order the
samples finished in, the number of workers, or where a run was interrupted: with the same
file, the trial list (numbers, parameters, values) is the same.

**Resume.** A trial asked but not told (``RUNNING`` in the journal: Ctrl-C, SIGTERM, a killed
client) keeps its number and parameters; ``--resume`` scores it again, taking the samples
already in ``trials.parquet`` from there, then tells it. A batch whose asks were cut short
is asked to its end first. A sample lost to a killed worker is retried by the scheduler
(``distributed.scheduler.allowed-failures``) and then resubmitted up to
:data:`RESUBMIT` times; a trial is never told from fewer samples than it has.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import signal
import time
import tomllib
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from .. import parallel
from ..studies.run import RUNS as STUDY_RUNS
from ..studies.run import WarmUp, run_study
from ..studies.spec import _SYSTEM_PARAMETERS, RunSpec, load_study, plan_reference, run_spec
from ..studies.store import RunStore, read_runs
from .spec import Tuning

__all__ = [
    "BEST",
    "JOURNAL",
    "RESUBMIT",
    "TRIALS",
    "LostSample",
    "TuningOutcome",
    "open_study",
    "run_tuning",
    "trial_list",
]

TRIALS = "trials.parquet"
JOURNAL = "optuna.journal"
SPEC_FILE = "tuning.toml"
START = "start.toml"
BEST = "best.toml"
VALIDATION = "validation"
VALIDATION_FILE = "validation.toml"
#: Resubmissions of a sample lost beyond the scheduler's own retries.
RESUBMIT = 3
_FLUSH_S = 5.0


class LostSample(RuntimeError):
    """A sample could not be run (its workers kept dying); the trial stays open and
    ``--resume`` runs it again."""


@dataclasses.dataclass(frozen=True)
class TuningOutcome:
    """What one call of :func:`run_tuning` did.

    Attributes
    ----------
    out_dir : Path
    told : int
        Trials told by this call.
    complete : int
        Told trials in the study (of ``tuning.trials``).
    best_number : int or None
    best_value : float
    interrupted : bool
    wall_time_s : float
    """

    out_dir: Path
    told: int
    complete: int
    best_number: int | None
    best_value: float
    interrupted: bool
    wall_time_s: float


def _optuna() -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


def open_study(out_dir: str | os.PathLike[str], name: str) -> Any:
    """The Optuna study of the tuning folder ``out_dir`` (created if missing)."""
    optuna = _optuna()
    from optuna.storages.journal import JournalFileBackend, JournalStorage

    storage = JournalStorage(JournalFileBackend(str(Path(out_dir) / JOURNAL)))
    return optuna.create_study(
        storage=storage, study_name=name, direction="minimize", load_if_exists=True
    )


def trial_list(study: Any) -> list[tuple[int, str, dict[str, float], float | None]]:
    """``(number, state, params, value)`` of every trial, by number."""
    return [
        (t.number, t.state.name, dict(t.params), t.value)
        for t in sorted(study.get_trials(deepcopy=False), key=lambda t: t.number)
    ]


def _sampler(kind: str, seed: int, k: int) -> Any:
    """A fresh sampler for the ``k``-th ask, seeded from ``(seed, k)`` (module docstring)."""
    optuna = _optuna()
    s = int(np.random.SeedSequence([seed, k]).generate_state(1)[0])
    if kind == "cmaes":
        return optuna.samplers.CmaEsSampler(seed=s, warn_independent_sampling=False)
    return optuna.samplers.TPESampler(seed=s)


def _distributions(tuning: Tuning) -> dict[str, Any]:
    from optuna.distributions import FloatDistribution

    return {n: FloatDistribution(p.low, p.high, log=p.log) for p in tuning.params for n in p.names}


def _case_text(tuning: Tuning) -> dict[str, Any]:
    return tomllib.loads(tuning.case.dumps())


def _check_out(out: Path, tuning: Tuning, resume: bool) -> None:
    """Refuse a folder that holds something else, or (resume) another tuning."""
    spec, start = out / SPEC_FILE, out / START
    if resume:
        if not spec.is_file():
            raise ValueError(f"{out}: no {SPEC_FILE} here, nothing to resume")
        if tomllib.loads(spec.read_text(encoding="utf-8")) != tomllib.loads(tuning.text):
            raise ValueError(
                f"{spec} differs from {tuning.source}; a resumed tuning must be the same "
                "tuning (use another --out for a new one)"
            )
        if not start.is_file() or tomllib.loads(start.read_text("utf-8")) != _case_text(tuning):
            raise ValueError(
                f"{start} differs from the case {tuning.case.name} as it loads now; a resumed "
                "tuning must tune the same case"
            )
    elif os.path.lexists(out) and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(
            f"{out} already exists and is not empty; pass --resume to finish the tuning in "
            "it, or choose another --out"
        )


def _write_spec(out: Path, tuning: Tuning) -> None:
    out.mkdir(parents=True, exist_ok=True)
    if not (out / SPEC_FILE).is_file():
        (out / START).write_text(tuning.case.dumps(), encoding="utf-8")
        (out / SPEC_FILE).write_text(tuning.text, encoding="utf-8")


def _method(number: int) -> str:
    return f"trial-{number:04d}"


class _Bar:
    """Trials told / total and the best value so far."""

    def __init__(self, tuning: Tuning, complete: int, best: float, console: Console) -> None:
        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn(
                "trials {task.completed:.0f}/{task.total:.0f}, samples {task.fields[samples]}, "
                "best {task.fields[best]}"
            ),
            TimeElapsedColumn(),
            console=console,
        )
        self.samples = 0
        self.task = self.progress.add_task(
            tuning.name, total=tuning.trials, completed=complete, samples=0, best=_fmt(best)
        )

    def sample(self) -> None:
        self.samples += 1
        self.progress.update(self.task, samples=self.samples)

    def told(self, complete: int, best: float) -> None:
        self.progress.update(self.task, completed=complete, best=_fmt(best))


def _fmt(x: float) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.4g}"


def _best(study: Any, trials: int) -> tuple[int | None, float]:
    """Number and value of the best told trial (lowest value, then lowest number)."""
    from optuna.trial import TrialState

    done = [
        t
        for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
        if t.number < trials
    ]
    if not done:
        return None, math.inf
    t = min(done, key=lambda t: (t.value, t.number))
    return t.number, float(t.value)


class _Scorer:
    """Runs the samples of open trials on Dask, tells each trial when its samples are in."""

    def __init__(
        self,
        tuning: Tuning,
        study: Any,
        client: Any,
        store: RunStore,
        bar: _Bar,
        on_trial: Callable[[int, float], None] | None,
        on_row: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.tuning, self.study, self.client = tuning, study, client
        self.store, self.bar, self.on_trial, self.on_row = store, bar, on_trial, on_row
        self.buffer: list[dict[str, Any]] = []
        self.last = time.monotonic()
        self.flush_s = float(os.environ.get("SPACECOOP_STUDY_FLUSH_S", _FLUSH_S))
        self.tag = uuid.uuid4().hex[:8]
        self.told = 0
        self.ref: Any = None
        case = tuning.case
        perturbed = any(p.name in _SYSTEM_PARAMETERS for p in tuning.perturbations)
        if not (case.reference["plan_on"] == "plant" and perturbed):  # one reference for all
            self.ref = client.submit(
                plan_reference, case, tuning.duration, key=f"plan-{tuning.name}-{self.tag}"
            )
        self.stored: dict[str, dict[int, dict[str, Any]]] = {}
        for row in read_runs(store.path).to_pylist():
            self.stored.setdefault(str(row["method"]), {})[int(row["index"])] = row

    def flush(self) -> None:
        self.store.append(self.buffer)
        self.buffer, self.last = [], time.monotonic()

    def _spec(self, number: int, params: dict[str, float], index: int) -> RunSpec:
        t = self.tuning
        cols = (("trial", number), *((f"param.{k}", v) for k, v in sorted(params.items())))
        return RunSpec(t.name, _method(number), t.seed, index, cols, t.perturbations, t.duration)

    def _submit(self, spec: RunSpec, case: Any, attempt: int) -> Any:
        key = f"tune-{spec.method}-{spec.index}-{self.tag}-{attempt}"
        return self.client.submit(run_spec, spec, case, self.ref, key=key, pure=False)

    def score(self, trials: list[Any]) -> None:
        """Run every missing sample of the open ``trials`` (frozen, by number) and tell each."""
        from distributed import as_completed

        t = self.tuning
        rows: dict[int, dict[int, dict[str, Any]]] = {}
        pending: dict[str, tuple[int, RunSpec, Any, int]] = {}
        futures = []
        for trial in trials:
            n = trial.number
            case = t.case_for(trial.params, name=f"{t.name}-trial{n}")
            rows[n] = dict(self.stored.get(_method(n), {}))
            for i in range(t.samples):
                if i in rows[n]:
                    continue
                spec = self._spec(n, dict(trial.params), i)
                fut = self._submit(spec, case, 0)
                pending[fut.key] = (n, spec, case, 0)
                futures.append(fut)
        for n in sorted(rows):  # trials whose samples were all stored already
            if len(rows[n]) == t.samples:
                self._tell(n, rows[n])
        if not futures:
            return
        done = as_completed(futures)
        try:
            for fut in done:
                n, spec, case, attempt = pending.pop(fut.key)
                try:
                    row = fut.result()
                except Exception as exc:  # lost beyond the scheduler's retries
                    fut.release()
                    if attempt >= RESUBMIT:
                        raise LostSample(
                            f"{t.name}: sample {spec.index} of trial {n} was lost "
                            f"{attempt + 1} times ({type(exc).__name__}: {exc}); the trial is "
                            "open, --resume runs it again"
                        ) from None
                    again = self._submit(spec, case, attempt + 1)
                    pending[again.key] = (n, spec, case, attempt + 1)
                    done.add(again)
                    continue
                fut.release()
                self.buffer.append(row)
                self.bar.sample()
                if self.on_row is not None:
                    self.on_row(row)
                rows[n][spec.index] = row
                if len(rows[n]) == t.samples:
                    self.flush()  # a trial's rows are on disk before it is told
                    self._tell(n, rows[n])
                elif time.monotonic() - self.last >= self.flush_s:
                    self.flush()
        finally:
            self.client.cancel([f for f in futures if not f.done()])

    def _tell(self, number: int, rows: dict[int, dict[str, Any]]) -> None:
        value = self.tuning.score([rows[i] for i in sorted(rows)])
        with _journal_write():
            self.study.tell(number, value)
        self.told += 1
        self.bar.told(*self._complete())
        if self.on_trial is not None:
            self.on_trial(number, value)

    def _complete(self) -> tuple[int, float]:
        from optuna.trial import TrialState

        n = len(self.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
        return n, _best(self.study, self.tuning.trials)[1]


@contextlib.contextmanager
def _journal_write() -> Iterator[None]:
    """Ctrl-C and SIGTERM held back while Optuna writes its journal: an interrupt inside the
    journal's file lock leaves the lock behind (the next write then fails on its rename);
    a signal that arrives meanwhile is delivered when the write is done."""
    if not hasattr(signal, "pthread_sigmask"):  # no signal masks on this platform
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _step(tuning: Tuning, study: Any, dists: dict[str, Any]) -> list[Any]:
    """Ask what the current batch still needs; return its open trials (module docstring)."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    started = sum(t.state != TrialState.WAITING for t in trials)
    running = any(t.state == TrialState.RUNNING for t in trials)
    k = tuning.batch
    if started % k:
        target = min(tuning.trials, -(-started // k) * k)  # a batch cut short while asking
    elif running:
        target = started
    else:
        target = min(tuning.trials, started + k)
    for ask in range(started, target):
        study.sampler = _sampler(tuning.sampler, tuning.sampler_seed, ask)
        with _journal_write():
            study.ask(dists)
    return sorted(
        study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)), key=lambda t: t.number
    )


def run_tuning(
    tuning: Tuning,
    out_dir: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    client: Any = None,
    console: Console | None = None,
    on_trial: Callable[[int, float], None] | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
    validate: bool = True,
) -> TuningOutcome:
    """Run the trials of ``tuning`` not yet told in ``out_dir``, then (``validate``) write
    ``best.toml``, the validation and the report (module docstring).

    Parameters
    ----------
    tuning : Tuning
    out_dir : path-like
        The tuning folder: new or empty, or (``resume``) one this tuning started.
    scheduler, workers
        A running dask scheduler's address, or the LocalCluster's worker processes.
    resume : bool, default False
    client : distributed.Client, optional
        Use this client instead of making one; it is left open.
    console : rich.console.Console, optional
    on_trial : callable, optional
        Called in the client with ``(number, value)`` after each tell.
    on_row : callable, optional
        Called in the client with every new sample row.
    validate : bool, default True
        Run the validation and write the report once every trial is told.

    Raises
    ------
    FileExistsError
        ``out_dir`` is not empty and ``resume`` is False.
    ValueError
        ``resume`` of a folder holding another tuning or none.
    LostSample
        A sample kept losing its worker (the trial stays open for ``resume``).
    """
    console = console or Console()
    out = Path(out_dir).resolve()
    _check_out(out, tuning, resume)
    _write_spec(out, tuning)
    study = open_study(out, tuning.name)
    if not study.get_trials(deepcopy=False):
        with _journal_write():
            study.enqueue_trial(tuning.start_params())  # trial 0: the case's own gains
    dists = _distributions(tuning)
    store = RunStore(out / TRIALS)
    own = client is None
    cluster = None
    interrupted = False
    t0 = time.perf_counter()
    n0, best0 = len([t for t in trial_list(study) if t[1] == "COMPLETE"]), _best(study, 10**9)[1]
    bar = _Bar(tuning, n0, best0, console)
    scorer: _Scorer | None = None
    try:
        while True:
            open_trials = _step(tuning, study, dists)
            if not open_trials:
                break
            if scorer is None:
                if own:
                    client, cluster = parallel.dask_client(scheduler, workers, dashboard=True)
                client.register_plugin(WarmUp())
                t0 = time.perf_counter()
                scorer = _Scorer(tuning, study, client, store, bar, on_trial, on_row)
                bar.progress.start()
            scorer.score(open_trials)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.progress.stop()
        if scorer is not None:
            scorer.flush()
            scorer.ref = None  # the shared reference's future: no longer needed
        store.compact()
        wall = time.perf_counter() - t0
        if own and client is not None and (interrupted or not validate):
            parallel.close_client(client, cluster)
    number, value = _best(study, tuning.trials)
    complete = sum(1 for t in trial_list(study) if t[1] == "COMPLETE")
    outcome = TuningOutcome(out, scorer.told if scorer else 0, complete, number, value,
                            interrupted, wall)  # fmt: skip
    state = "interrupted" if interrupted else "trials done"
    console.print(
        f"{tuning.name}: {state}; {outcome.told} trials told in {wall:.1f} s, "
        f"{complete}/{tuning.trials} in {out / JOURNAL}; best: trial {number}, value {_fmt(value)}"
    )
    if interrupted:
        console.print(f"resume with: spacecoop tune {tuning.source} --out {out} --resume")
        return outcome
    if validate:
        try:  # on the tuning's own cluster, if it made one
            write_best(tuning, out, study)
            validate_best(tuning, out, scheduler=scheduler, workers=workers, client=client,
                          console=console)  # fmt: skip
        finally:
            if own and client is not None:
                parallel.close_client(client, cluster)
        from .report import write_tuning_report

        md, html = write_tuning_report(out, tuning)
        console.print(f"report: {md}, {html}")
    return outcome


def write_best(tuning: Tuning, out: Path, study: Any | None = None) -> Path:
    """Write ``out/best.toml``: the case with the best trial's values, its provenance in the
    header and the description."""
    study = study if study is not None else open_study(out, tuning.name)
    number, value = _best(study, tuning.trials)
    if number is None:
        raise ValueError(f"{out}: no trial is told yet; nothing to write to {BEST}")
    params = next(t.params for t in study.get_trials(deepcopy=False) if t.number == number)
    name = f"{tuning.name}-tuned"
    case = tuning.case.derive(
        {
            **tuning.changes(params),
            "description": f"{tuning.case.description} [tuned: {tuning.name}, trial {number}]",
        },
        name=name,
    )
    head = (
        f"# {name}: the case {tuning.case.name} with the gains of trial {number} of the "
        f"tuning {tuning.name}\n# tuning file: {tuning.source.resolve()} (copied to "
        f"{out / SPEC_FILE})\n# trial {number}: {tuning.metric}, quantile {tuning.quantile:g} "
        f"over {tuning.samples} samples (seed {tuning.seed}) = {value!r}\n"
        f"# tuned keys: {', '.join(p.key for p in tuning.params)}\n"
    )
    path = out / BEST
    path.write_text(head + case.dumps(), encoding="utf-8")
    return path


def _validation_text(tuning: Tuning) -> str:
    mc: dict[str, Any] = {"samples": tuning.validation_samples}
    for p in tuning.perturbations:
        mc[p.name] = {"spread": p.spread, "mode": p.mode, "distribution": p.distribution}
    data: dict[str, Any] = {
        "name": f"{tuning.name}-validation",
        "description": (
            f"tuning {tuning.name}: the best trial against the starting gains on held-out "
            f"plants (seed {tuning.validation_seed}, {tuning.validation_samples} samples)"
        ),
        "seed": tuning.validation_seed,
    }
    if tuning.duration is not None:
        data["duration_s"] = tuning.duration
    data["methods"] = {"start": START, "tuned": BEST}
    data["monte_carlo"] = mc
    data["report"] = {"metric": next(iter(tuning.weights))}
    return "# written by spacecoop tune\n" + tomli_w.dumps(data)


def validate_best(
    tuning: Tuning,
    out: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    client: Any = None,
    console: Console | None = None,
) -> Path:
    """Run the validation study (``out/validation.toml`` into ``out/validation/``): the best
    and the starting gains on the held-out plants, paired; resumes one cut short."""
    path = out / VALIDATION_FILE
    text = _validation_text(tuning)
    folder = out / VALIDATION
    if path.is_file() and path.read_text(encoding="utf-8") != text:
        raise ValueError(f"{path} differs from what {tuning.source} asks for")
    path.write_text(text, encoding="utf-8")
    study = load_study(path)
    have = folder.is_dir() and any(folder.iterdir())
    outcome = run_study(study, folder, scheduler=scheduler, workers=workers, resume=have,
                        client=client, console=console)  # fmt: skip
    if outcome.interrupted:
        raise KeyboardInterrupt
    return folder / STUDY_RUNS

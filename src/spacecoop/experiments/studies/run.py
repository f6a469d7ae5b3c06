"""Execute a study on ``dask.distributed``: a LocalCluster by default, any cluster by address.

``run_study(study, DIR)`` writes

``DIR/study.toml``, ``DIR/cases/<method>.toml``
    The study file as given and every method's case as resolved; ``--resume`` checks that
    both still match, so a resumed study never mixes two definitions.
``DIR/runs.parquet/``
    One row per run (:mod:`.store`), appended every :data:`FLUSH_S` seconds as runs
    finish and once more when the study stops for any reason; then merged into one file.
``DIR/results/<method>/<index>.h5``
    Only with ``keep_results`` (the folder must then be reachable by every worker).

Each method's reference is planned once, as a Dask task whose result every run of that
method depends on: the scheduler ships it to each worker once and recomputes it if the
worker holding it dies. Workers load the compiled kernels once, at start-up
(:class:`WarmUp`). A worker that dies is replaced (LocalCluster's nanny) and its runs are
retried by the scheduler (``distributed.scheduler.allowed-failures``, 3 by default); the
client collects exactly one row per run.
"""

from __future__ import annotations

import dataclasses
import os
import time
import tomllib
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from distributed import WorkerPlugin
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from .. import parallel
from ..cases import Case
from .spec import RunSpec, Study, key_row, plan_reference, run_spec
from .store import RunStore

__all__ = ["FLUSH_S", "RUNS", "StudyOutcome", "WarmUp", "run_study"]

RUNS = "runs.parquet"
SPEC_FILE = "study.toml"
CASE_DIR = "cases"
RESULT_DIR = "results"
#: Longest time finished rows wait in the client before they are written [s]; the
#: environment variable ``SPACECOOP_STUDY_FLUSH_S`` overrides it.
FLUSH_S = 5.0
_FLUSH_ROWS = 500


@dataclasses.dataclass(frozen=True)
class StudyOutcome:
    """What one call of :func:`run_study` did.

    Attributes
    ----------
    out_dir : Path
    total : int
        Runs of the study.
    skipped : int
        Runs already in ``runs.parquet`` (resume).
    ran, failed : int
        Runs finished by this call, and how many of them failed or diverged.
    interrupted : bool
        Stopped by Ctrl-C; the finished rows are saved, ``resume`` runs the rest.
    wall_time_s : float
        From the first submission to the last row [s] (cluster start-up excluded).
    """

    out_dir: Path
    total: int
    skipped: int
    ran: int
    failed: int
    interrupted: bool
    wall_time_s: float

    @property
    def rate(self) -> float:
        """Runs per second of this call."""
        return self.ran / self.wall_time_s if self.wall_time_s > 0 else 0.0


def _warm_up() -> None:
    """Load the compiled kernels of a closed-loop run (numba's disk cache) in this process."""
    from ...sim.loop import simulate
    from ..cases import load_case

    case = load_case("A-afismc-none")
    plant, controller, _, _, kwargs = case.build(3 * case.run["control_period_s"])
    simulate(plant, controller, **kwargs)


class WarmUp(WorkerPlugin):  # type: ignore[misc]
    """Worker plugin: import spacecoop and load its kernels when a worker starts, so the
    first runs do not pay for it (and a replaced worker warms up the same way)."""

    name = "spacecoop-warm-up"

    def setup(self, worker: Any) -> None:
        try:
            _warm_up()
        except Exception as exc:  # a failed warm-up only costs time; the runs report errors
            print(f"spacecoop warm-up failed on {worker.address}: {exc!r}")


def _cases_text(study: Study) -> dict[str, dict[str, Any]]:
    return {label: c.to_dict(absolute_paths=True) for label, c in study.methods.items()}


def _check_out(out: Path, study: Study, resume: bool) -> None:
    """Refuse a folder that holds something else, or (resume) another study."""
    spec, cases = out / SPEC_FILE, out / CASE_DIR
    if resume:
        if not spec.is_file():
            raise ValueError(f"{out}: no {SPEC_FILE} here, nothing to resume")
        old = tomllib.loads(spec.read_text(encoding="utf-8"))
        if old != tomllib.loads(study.text):
            raise ValueError(
                f"{out}/{SPEC_FILE} differs from {study.source}; a resumed study "
                "must be the same study (use another --out for a new one)"
            )
        for label, now in _cases_text(study).items():
            path = cases / f"{label}.toml"
            if not path.is_file() or tomllib.loads(path.read_text(encoding="utf-8")) != now:
                raise ValueError(
                    f"{path} differs from the case {study.methods[label].name} as "
                    "it loads now; a resumed study must run the same cases"
                )
    elif os.path.lexists(out) and (not out.is_dir() or any(out.iterdir())):
        raise FileExistsError(
            f"{out} already exists and is not empty; pass --resume to finish "
            "the study in it, or choose another --out"
        )


def _write_spec(out: Path, study: Study) -> None:
    spec, cases = out / SPEC_FILE, out / CASE_DIR
    if spec.is_file():
        return
    cases.mkdir(parents=True, exist_ok=True)
    spec.write_text(study.text, encoding="utf-8")
    for label, case in study.methods.items():
        (cases / f"{label}.toml").write_text(case.dumps(), encoding="utf-8")


class _Bar:
    """One progress bar: done / failed / remaining and the rate."""

    def __init__(self, total: int, skipped: int, console: Console) -> None:
        self.progress = Progress(
            TextColumn("{task.description}"),
            BarColumn(),
            TextColumn(
                "done {task.fields[done]}, failed {task.fields[failed]}, "
                "remaining {task.fields[remaining]}, {task.fields[rate]:.2f} runs/s"
            ),
            TimeElapsedColumn(),
            console=console,
        )
        self.t0 = time.perf_counter()
        self.done = self.failed = 0
        self.total = total
        self.task = self.progress.add_task(
            "study",
            total=total,
            completed=skipped,
            done=skipped,
            failed=0,
            remaining=total - skipped,
            rate=0.0,
        )
        self.skipped = skipped

    def add(self, ok: bool) -> None:
        self.done += 1
        self.failed += 0 if ok else 1
        rate = self.done / max(time.perf_counter() - self.t0, 1e-9)
        left = self.total - self.skipped - self.done
        self.progress.update(
            self.task,
            completed=self.skipped + self.done,
            done=self.skipped + self.done,
            failed=self.failed,
            remaining=left,
            rate=rate,
        )


def _failed_row(spec: RunSpec, case: Case, exc: BaseException) -> dict[str, Any]:
    row = key_row(spec, case)
    row.update(status="failed", message=f"{type(exc).__name__}: {exc}")
    return row


def _submit(
    client: Any, study: Study, specs: list[RunSpec]
) -> tuple[list[Any], dict[str, tuple[RunSpec, Case]]]:
    """Submit every run of ``specs``, each method's shared reference planned once as a task
    the runs depend on; returns the futures and, by future key, the run and its case."""
    tag = uuid.uuid4().hex[:8]
    refs: dict[Any, Any] = {}
    futures: dict[str, tuple[RunSpec, Case]] = {}
    submitted = []
    for spec in specs:
        case = study.case_for(spec.method, spec.index)
        ref = None
        if study.shares_reference(spec.method):
            rk = (
                case.planning_system(),
                case.trajectory,
                case.run["control_period_s"],
                case.run["duration_s"],
            )
            if rk not in refs:
                refs[rk] = client.submit(
                    plan_reference,
                    case,
                    study.duration,
                    key=f"plan-{study.name}-{len(refs)}-{tag}",
                )
            ref = refs[rk]
        key = f"run-{study.name}-{spec.method}-{spec.seed}-{spec.index}-{tag}"
        submitted.append(client.submit(run_spec, spec, case, ref, key=key, pure=False))
        futures[key] = (spec, case)
    return submitted, futures


class _Rows:
    """Finished rows on their way to the store: counted on the bar, handed to ``on_row``,
    written every ``flush_s`` seconds or :data:`_FLUSH_ROWS` rows, and by :meth:`flush`."""

    def __init__(
        self, store: RunStore, bar: _Bar, on_row: Callable[[dict[str, Any]], None] | None
    ) -> None:
        self.store, self.bar, self.on_row = store, bar, on_row
        self.buffer: list[dict[str, Any]] = []
        self.last = time.monotonic()
        self.flush_s = float(os.environ.get("SPACECOOP_STUDY_FLUSH_S", FLUSH_S))

    def add(self, row: dict[str, Any]) -> None:
        self.buffer.append(row)
        self.bar.add(row["status"] == "ok")
        if self.on_row is not None:
            self.on_row(row)
        if len(self.buffer) >= _FLUSH_ROWS or time.monotonic() - self.last >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        self.store.append(self.buffer)
        self.buffer, self.last = [], time.monotonic()


def _collect(submitted: list[Any], futures: dict[str, tuple[RunSpec, Case]], rows: _Rows) -> None:
    """Every run's row as its future completes (a lost run's row says why it failed)."""
    from distributed import as_completed

    for fut in as_completed(submitted):
        spec, case = futures.pop(fut.key)
        try:
            row = fut.result()
        except Exception as exc:  # lost beyond retries (KilledWorker), or cancelled
            row = _failed_row(spec, case, exc)
        fut.release()
        rows.add(row)


def run_study(
    study: Study,
    out_dir: str | os.PathLike[str],
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    keep_results: bool = False,
    resume: bool = False,
    client: Any = None,
    console: Console | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> StudyOutcome:
    """Run every run of ``study`` not yet in ``out_dir/runs.parquet`` (module docstring).

    Parameters
    ----------
    study : Study
    out_dir : path-like
        The study folder: new or empty, or (``resume``) one this study started.
    scheduler : str, optional
        Address of a running dask scheduler; default a LocalCluster of processes.
    workers : int, optional
        Worker processes of the LocalCluster (default one per core).
    keep_results : bool, default False
        Also write every run's ``result.h5`` under ``out_dir/results/``.
    resume : bool, default False
        Continue a study in ``out_dir``: only missing ``(seed, index, method)`` rows run.
    client : distributed.Client, optional
        Use this client (and its cluster) instead of making one; it is left open.
    console : rich.console.Console, optional
    on_row : callable, optional
        Called in the client with every new row, after it is counted.

    Raises
    ------
    FileExistsError
        ``out_dir`` is not empty and ``resume`` is False.
    ValueError
        ``resume`` of a folder holding another study or none; bad ``workers``.
    """
    console = console or Console()
    out = Path(out_dir).resolve()
    _check_out(out, study, resume)
    store = RunStore(out / RUNS)
    have = store.keys() if resume else set()
    keep = str(out / RESULT_DIR) if keep_results else None
    specs = [s for s in study.specs(keep) if s.key not in have]
    total = study.n_points * len(study.methods)
    if not specs:
        store.compact()
        console.print(f"{study.name}: all {total} runs are in {out / RUNS}")
        return StudyOutcome(out, total, total, 0, 0, False, 0.0)
    own = client is None
    cluster = None
    if own:
        client, cluster = parallel.dask_client(scheduler, workers, dashboard=True)
    _write_spec(out, study)
    bar = _Bar(total, total - len(specs), console)
    rows = _Rows(store, bar, on_row)
    interrupted = False
    t0 = time.perf_counter()
    try:
        client.register_plugin(WarmUp())
        t0 = time.perf_counter()
        submitted, futures = _submit(client, study, specs)
        with bar.progress:
            _collect(submitted, futures, rows)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        rows.flush()  # whatever stops the loop, finished rows are kept
        store.compact()
        wall = time.perf_counter() - t0
        if own:
            parallel.close_client(client, cluster)
    outcome = StudyOutcome(out, total, total - len(specs), bar.done, bar.failed, interrupted, wall)
    state = "interrupted" if interrupted else "finished"
    console.print(
        f"{study.name}: {state}; {outcome.ran} runs in {wall:.1f} s "
        f"({outcome.rate:.2f} runs/s), {outcome.failed} failed or diverged; "
        f"rows in {out / RUNS}"
    )
    if interrupted:
        console.print(f"resume with: spacecoop study {study.source} --out {out} --resume")
    return outcome

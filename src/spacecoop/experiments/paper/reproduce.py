"""Reproduce Section 4: every registered case in parallel, then figures, metrics and report.

``reproduce(DIR)`` writes

``DIR/<case name>/``
    One run folder per registered case of the groups "paper" (the 27 runs behind Tables
    4-11) and "beyond" (spacecoop's own controllers on the paper's cases), :mod:`..run.runner`.
``DIR/long/<case name>/``, ``DIR/long/windows.csv``, ``DIR/long/figures/<code>_windows.png``
    The long-horizon cases (group "long", 300 s): their run folders, every 10-s window of
    each (:func:`~spacecoop.experiments.analysis.windows.summarise_runs`, ``result.h5`` read
    window by window) and the per-window RMS curves; a run that diverges is an outcome
    (status "diverged", its time in the report), not a failure.
``DIR/phi_sweep/<A-ismc_sat-none-phi...>/``
    Case A with the sat law over the boundary layers :data:`PHI_SWEEP` (the paper gives no
    Φ); their RMS errors form an extra section of the report.
``DIR/figures/<code>_*.png``
    :func:`~spacecoop.experiments.viz.figures.case_figures` over the methods of each case code.
``DIR/metrics.csv``
    Every registered run's two Eq. 51 rows (long runs included, codes "LA", "LB"), columns
    ``case,stat,method,friction,x,...,rz``.
``DIR/figures/<code>_animation.gif``
    The 3-D scene of one run per case
    (:data:`~spacecoop.experiments.paper.outputs.GIF_METHOD`).
``DIR/report.md``, ``DIR/report.html``
    :func:`~spacecoop.experiments.paper.report.write_report` and, the same content with
    interactive figures, :func:`~spacecoop.experiments.paper.html_report.write_html_report`.

Runs execute in worker processes (``spawn``: each imports spacecoop once and loads the
numba kernels from the on-disk cache, which the main process fills first) or on a
``dask.distributed`` cluster (:mod:`~spacecoop.experiments.parallel`); they report
progress through a queue to one rich progress display. A failing run never stops the others.
The files written beside the run folders are :mod:`.outputs`. ``groups`` selects case groups
(:func:`parse_groups`, all three by default), ``cases`` registered cases by glob
(:func:`select_cases`); ``resume`` keeps the complete run folders of the same case text and
runs the others. Ctrl-C sets an event that each local worker checks at its next progress
call (its run then leaves no folder), and :class:`Interrupted` carries what finished and the
command that resumes.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import math
import os
import shlex
import shutil
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from ..._jit import COMPILE_SECONDS, cache_ready
from ...sim.plant import Plant
from .. import parallel
from ..cases import BEYOND_ENV, Case, case_names, load_case
from ..run.budget import check_budget
from ..run.runfolder import (
    RECORD_FILE,
    check_out,
    config_sha256,
    describe_incomplete,
    read_record,
    stale_partials,
)
from ..run.runner import (
    RunOutcome,
    move_aside,
    read_outcome,
    run_case,
    warm_up,
    write_failure,
)
from . import outputs
from .outputs import FIGURE_DIR, LONG_DIR, PHI_DIR

__all__ = [
    "DEFAULT_GROUPS",
    "EXECUTORS",
    "LONG_DIR",
    "PHI_BASE",
    "PHI_SWEEP",
    "Interrupted",
    "parse_groups",
    "phi_variants",
    "rebuild_report",
    "reproduce",
    "select_cases",
]

#: Boundary layers Φ [rad/s] of the sat-law sweep, and the case it varies.
PHI_SWEEP = (0.005, 0.01, 0.05, 0.1)
PHI_BASE = "A-ismc_sat-none"
EXECUTORS = ("local", "dask")
#: What a local worker imports at start-up: the whole run stack, whose numba kernels then load
#: from the disk cache before its first run.
_WORKER_MODULE = "spacecoop.experiments.run.runner"
#: The case groups :func:`reproduce` runs by default, in report order; the long group's runs
#: go to ``outputs.LONG_DIR`` (they have no row in the paper's tables, and their 300-s
#: results are only ever read window by window).
DEFAULT_GROUPS = ("paper", "beyond", "robots", "long")


@dataclasses.dataclass(frozen=True)
class Job:
    """One run to execute: ``case`` into ``parent/<case.name>``."""

    key: str
    case: Case
    parent: Path
    duration: float | None


def phi_variants(base: Case) -> list[Case]:
    """``base`` with ``controller.gains.Phi`` set to each of :data:`PHI_SWEEP`."""
    return [
        base.derive(
            {
                "controller.gains.Phi": phi,
                "description": f"{base.description}; sweep of the boundary layer, Phi = {phi:g}",
            },
            name=f"{base.name}-phi{phi:g}",
        )  # fmt: skip
        for phi in PHI_SWEEP
    ]


def execute_job(job: Job, queue: Any = None, stop: Any = None) -> RunOutcome | None:
    """Run one job (in a worker); progress goes to ``queue`` as ``(key, fraction)``.

    Returns None if the reproduction was interrupted (``stop``, an event with ``is_set``,
    is set) before or while it ran (the run then leaves no folder behind). Without
    ``queue`` and ``stop`` the worker's own are used
    (:func:`~spacecoop.experiments.parallel.init_worker`).
    """
    t0 = time.perf_counter()
    progress, queue, stop = parallel.progress_callback(job.key, queue, stop)
    if stop is not None and stop.is_set():
        return None
    try:
        outcome = run_case(
            job.case, job.parent, duration=job.duration, overwrite=True, progress=progress
        )
    except parallel.Stopped:
        return None
    except Exception as exc:  # any error is this run's failure, never the whole reproduction
        outcome = write_failure(job.case, job.parent, exc, time.perf_counter() - t0, job.duration)
    # the run folder is complete by now: report it even if a Ctrl-C arrived meanwhile
    if queue is not None:
        queue.put((job.key, 1.0))
    return outcome


class _Display:
    """Overall bar plus one row per running run."""

    def __init__(self, jobs: Sequence[Job], console: Console) -> None:
        self.progress = Progress(
            TextColumn("{task.description:<32}"), BarColumn(), TaskProgressColumn(),
            TimeElapsedColumn(), console=console,
        )  # fmt: skip
        self.overall = self.progress.add_task(f"all {len(jobs)} runs", total=len(jobs))
        self.rows = {j.key: self.progress.add_task(j.key, total=1.0, start=False, visible=False)
                     for j in jobs}  # fmt: skip
        self.done: dict[str, float] = {j.key: 0.0 for j in jobs}

    def update(self, key: str, fraction: float) -> None:
        task = self.rows.get(key)
        if task is None or (self.done[key] >= 1.0 and fraction < 1.0):
            return
        if not self.progress.tasks[task].started:
            self.progress.start_task(task)
        self.progress.update(task, completed=fraction, visible=True)
        self.done[key] = max(self.done[key], fraction)
        self.progress.update(self.overall, completed=sum(self.done.values()))

    def finish(self, key: str, outcome: RunOutcome) -> None:
        self.update(key, 1.0)
        self.done[key] = 1.0
        self.progress.update(self.rows[key], visible=False)
        self.progress.update(self.overall, completed=sum(self.done.values()))


def _handlers(display: _Display) -> dict[str, Any]:
    """What :func:`~spacecoop.experiments.parallel.watch` does with progress, outcomes and
    the job of a worker that died."""

    def failed(job: Job, exc: Exception) -> RunOutcome:
        return write_failure(job.case, job.parent, exc, math.nan, job.duration)

    return {
        "on_progress": display.update,
        "on_result": lambda job, outcome: display.finish(job.key, outcome),
        "failed": failed,
    }


def _run_local(
    jobs: Sequence[Job], workers: int, display: _Display
) -> tuple[dict[str, RunOutcome], bool]:
    return parallel.run_local(jobs, execute_job, workers, module=_WORKER_MODULE,
                              **_handlers(display))  # fmt: skip


def _run_dask(
    jobs: Sequence[Job], workers: int, scheduler: str | None, display: _Display
) -> tuple[dict[str, RunOutcome], bool]:
    return parallel.run_dask(jobs, execute_job, workers, scheduler, **_handlers(display))


def _summary(outcomes: Sequence[RunOutcome], total: float, console: Console) -> None:
    table = Table(title="spacecoop reproduce")
    for col, kw in (
        ("run", {}),
        ("status", {}),
        ("simulation [s]", {"justify": "right"}),
        ("total [s]", {"justify": "right"}),
        ("message", {"overflow": "fold"}),
    ):
        table.add_column(col, **kw)  # type: ignore[arg-type]  # fmt: skip
    style = {"ok": "green", "diverged": "yellow", "failed": "red"}
    for o in outcomes:
        table.add_row(o.name, f"[{style.get(o.status, 'red')}]{o.status}",
                      f"{o.wall_time_s:.2f}", f"{o.total_time_s:.2f}", o.message[:200])  # fmt: skip
    console.print(table)
    console.print(f"total wall time {total:.1f} s for {len(outcomes)} runs")


class Interrupted(Exception):  # noqa: N818 - the reproduction was stopped, not broken
    """Ctrl-C stopped :func:`reproduce`; the complete runs are kept.

    Attributes
    ----------
    finished : list of str
        Run keys whose folders are complete (kept from before, or written in this call).
    missing : list of str
        Run keys without a complete folder.
    command : str
        The command line that resumes the reproduction.
    """

    def __init__(self, finished: list[str], missing: list[str], command: str) -> None:
        super().__init__(
            f"interrupted: {len(finished)} run(s) complete, {len(missing)} missing; resume with "
            f"{command}"
        )
        self.finished, self.missing, self.command = finished, missing, command


def parse_groups(groups: str | Sequence[str] | None) -> tuple[str, ...]:
    """Case groups to run: a sequence or one comma-separated string (``"paper,beyond"``), in
    :data:`DEFAULT_GROUPS` order without repeats; all of them if None.

    Raises ValueError naming ``--groups``, the value and the allowed values.
    """
    allowed = ", ".join(DEFAULT_GROUPS)
    if groups is None:
        return DEFAULT_GROUPS
    items = groups.split(",") if isinstance(groups, str) else list(groups)
    wanted = [str(g).strip() for g in items if str(g).strip()]
    if not wanted:
        raise ValueError(f"--groups needs at least one of {allowed} (comma-separated, e.g. "
                         f"'paper,beyond'); got {groups!r}")  # fmt: skip
    for g in wanted:
        if g not in DEFAULT_GROUPS:
            raise ValueError(f"--groups: unknown group {g!r}; allowed values: {allowed} "
                             "(comma-separated, e.g. 'paper,beyond')")  # fmt: skip
    return tuple(g for g in DEFAULT_GROUPS if g in wanted)


def _group_names(groups: Sequence[str]) -> list[str]:
    """Registered case names of ``groups``, group by group (in registry order within each)."""
    return [n for g in groups for n in case_names(g)]


def select_cases(
    patterns: str | Sequence[str] | None, groups: str | Sequence[str] | None = None
) -> list[str]:
    """Registered case names of ``groups`` (:func:`parse_groups`, default all) matching any
    of ``patterns`` (shell globs, or one string of comma-separated globs:
    ``"A-*,B-afismc-*"``), in registry order; all of those groups' cases if None.

    Raises ValueError naming a pattern that matches no registered case of those groups.
    """
    chosen = parse_groups(groups)
    names = _group_names(chosen)
    if patterns is None:
        return names
    if isinstance(patterns, str):
        patterns = [p.strip() for p in patterns.split(",") if p.strip()]
    if not patterns:
        raise ValueError("--cases needs at least one pattern, e.g. 'A-*,B-afismc-*'")
    for pat in patterns:
        if not fnmatch.filter(names, pat):
            raise ValueError(
                f"--cases: pattern {pat!r} matches no registered case of the group(s) "
                f"{', '.join(chosen)} (--groups); registered cases: {', '.join(names)}"
            )
    return [n for n in names if any(fnmatch.fnmatchcase(n, pat) for pat in patterns)]


def _done(job: Job) -> RunOutcome | None:
    """The outcome of ``job``'s complete folder if it ran exactly this case (``--resume``)."""
    run_dir = job.parent / job.case.run_name
    record = read_record(run_dir)
    if record is None or record.get("status") not in ("ok", "diverged"):
        return None
    if record.get("config_sha256") != config_sha256(job.case.dumps(job.duration)):
        return None
    return read_outcome(run_dir)


def _resume_command(
    out: Path, patterns: Any, duration: float | None, jobs: int, groups: Sequence[str]
) -> str:
    parts = ["spacecoop", "reproduce", "--out", shlex.quote(str(out)), "--resume"]
    if tuple(groups) != DEFAULT_GROUPS:
        parts += ["--groups", ",".join(groups)]
    for folder in filter(None, os.environ.get(BEYOND_ENV, "").split(os.pathsep)):
        parts += ["--beyond", shlex.quote(folder)]
    if patterns is not None:
        text = patterns if isinstance(patterns, str) else ",".join(patterns)
        parts += ["--cases", shlex.quote(text)]
    if duration is not None:
        parts += ["--duration", f"{duration:g}"]
    if jobs != 2:
        parts += ["--jobs", str(jobs)]
    return " ".join(parts)


def prepare_kernels(case: Case, console: Console) -> None:
    """Compile the kernels once in this process (with a spinner saying so) before workers
    start, so that each worker loads them from the disk cache."""
    compiling = not cache_ready()
    what = (f"compiling kernels, once per install, about {COMPILE_SECONDS} s" if compiling
            else "loading compiled kernels")  # fmt: skip
    t0 = time.perf_counter()
    with console.status(what):
        warm_up(Plant(case.plant_system), case.run["control_period_s"])
    if compiling:
        console.print(f"compiled kernels in {time.perf_counter() - t0:.0f} s (once per install)")


def reproduce(
    out_dir: str | os.PathLike[str],
    *,
    jobs: int = 2,
    force: bool = False,
    resume: bool = False,
    duration: float | None = None,
    names: Sequence[str] | None = None,
    cases: str | Sequence[str] | None = None,
    groups: str | Sequence[str] | None = None,
    executor: str = "local",
    scheduler: str | None = None,
    console: Console | None = None,
) -> Path:
    """Run the registered cases of ``groups`` (and the Φ sweep) into ``out_dir``; see the
    module docstring.

    Parameters
    ----------
    out_dir : path-like
        Output folder. If it exists it is refused unless ``resume`` or ``force``.
    jobs : int, default 2
        Parallel worker processes (local pool, or the LocalCluster's workers).
    force : bool, default False
        Regenerate an existing ``out_dir``: its previous contents are moved aside to
        ``<out_dir>.old-<timestamp>`` (nothing deleted).
    resume : bool, default False
        Keep the complete run folders of ``out_dir`` that ran exactly the same case (same
        case text, duration included, compared by SHA-256) and run only the others; their
        incomplete or different folders are moved aside when the new run completes.
    duration : float, optional
        Override every case's duration [s] (e.g. 0.05 for a smoke test).
    names : sequence of str, optional
        Registered case names to run (default: all of ``groups``); the Φ sweep runs with
        ``PHI_BASE``.
    cases : str or sequence of str, optional
        Glob patterns selecting registered cases of ``groups`` (:func:`select_cases`); with
        ``names``, the names must match too.
    groups : str or sequence of str, optional
        Case groups (:func:`parse_groups`): "paper", "beyond", "long"; default all three.
    executor : {"local", "dask"}
        ``concurrent.futures`` process pool, or a ``dask.distributed`` client (needs the
        ``dask`` extra; the out folder must be reachable by the workers).
    scheduler : str, optional
        Address of a running dask scheduler (``executor="dask"``); default a LocalCluster.
    console : rich.console.Console, optional

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    FileExistsError
        ``out_dir`` exists and neither ``resume`` nor ``force``.
    ValueError
        Unknown case name, pattern or group, bad ``jobs``, ``duration`` or ``executor``.
    Interrupted
        Ctrl-C: the workers were stopped; complete runs are kept, nothing else is written.
    """
    console = console or Console()
    out = check_out(out_dir)
    _check_options(jobs, executor, scheduler, force, resume)
    chosen_groups = parse_groups(groups)
    runs = _Runs.load(names, cases, chosen_groups, duration)
    duration = runs.duration
    runs.check_budget(out, jobs)
    _prepare_out(out, force, resume, console)
    root = out.resolve()
    job_list = runs.jobs(root)
    kept = _kept(job_list) if resume else {}
    # longest first (stable): a 300-s run started last would keep one worker busy alone
    todo = sorted((j for j in job_list if j.key not in kept),
                  key=lambda j: -(j.duration or j.case.run["duration_s"]))  # fmt: skip
    if kept:
        console.print(f"resuming: {len(kept)} complete run(s) kept, {len(todo)} to run")
    t0 = time.perf_counter()
    done: dict[str, RunOutcome] = dict(kept)
    ran, interrupted = _execute(todo, jobs, executor, scheduler, console)
    done.update(ran)
    total = time.perf_counter() - t0
    if interrupted:
        # a run may have completed its folder after the stop, unseen by the executor
        complete = {j.key for j in job_list if j.key in done or _done(j) is not None}
        finished = [j.key for j in job_list if j.key in complete]
        missing = [j.key for j in job_list if j.key not in complete]
        command = _resume_command(out, cases or names, duration, jobs, chosen_groups)
        raise Interrupted(finished, missing, command)
    ordered = [done[j.key] for j in job_list]
    _summary(ordered, total, console)
    path = runs.write_outputs(root, ordered, console)
    console.print(f"report: {path}")
    return out


def _check_options(
    jobs: Any, executor: str, scheduler: str | None, force: bool, resume: bool
) -> None:
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a whole number >= 1; got {jobs!r}")
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}; got {executor!r}")
    if scheduler and executor != "dask":
        raise ValueError(f"a scheduler address ({scheduler}) needs executor 'dask'")
    if force and resume:
        raise ValueError("force and resume exclude each other (regenerate, or keep and resume)")


@dataclasses.dataclass(frozen=True)
class _Runs:
    """The cases one :func:`reproduce` runs: the paper and beyond groups' (``main``), the Φ
    sweep of :data:`PHI_BASE` and the long group's, with the duration that overrides
    theirs (checked against each case)."""

    main: list[Case]
    sweep: list[Case]
    long: list[Case]
    duration: float | None

    @classmethod
    def load(
        cls,
        names: Sequence[str] | None,
        cases: str | Sequence[str] | None,
        groups: Sequence[str],
        duration: float | None,
    ) -> _Runs:
        selected = select_cases(cases, groups)
        pool = _group_names(groups) if names is None else list(names)
        chosen = [n for n in pool if cases is None or n in selected]
        long_names = set(case_names("long"))
        main = [load_case(n) for n in chosen if n not in long_names]
        long = [load_case(n) for n in chosen if n in long_names]
        sweep = next((phi_variants(c) for c in main if c.name == PHI_BASE), [])
        if duration is not None:
            for c in [*main, *long]:
                duration = c.check_duration(duration)
        return cls(main, sweep, long, duration)

    def check_budget(self, out: Path, jobs: int) -> None:
        """Refuse runs whose files would not fit on ``out``'s disk or in memory; the
        registered runs share one system size, so the longest of a set bounds it."""
        for runs, extra in ((self.main, len(self.sweep)), (self.long, 0)):
            if runs:
                longest = max(runs, key=lambda c: self.duration or c.run["duration_s"])
                check_budget(longest, self.duration, out, runs=len(runs) + extra,
                             parallel=min(jobs, len(runs)))  # fmt: skip

    def jobs(self, root: Path) -> list[Job]:
        """The jobs in report order: main runs, the Φ sweep, the long runs."""
        d = self.duration
        job_list = [Job(c.name, c, root, d) for c in self.main]
        job_list += [Job(f"{PHI_DIR}/{c.name}", c, root / PHI_DIR, d) for c in self.sweep]
        job_list += [Job(f"{LONG_DIR}/{c.name}", c, root / LONG_DIR, d) for c in self.long]
        return job_list

    def write_outputs(self, root: Path, ordered: Sequence[RunOutcome], console: Console) -> Path:
        """Figures, GIFs, ``metrics.csv`` and the reports from the outcomes of
        :meth:`jobs`, in that order; returns the path of ``report.md``."""
        n_main, n_sweep = len(self.main), len(self.sweep)
        main, sweep = ordered[:n_main], ordered[n_main : n_main + n_sweep]
        long_runs = ordered[n_main + n_sweep :]
        return outputs.write_outputs(root, main, sweep, long_runs, self.duration, PHI_BASE,
                                     console)  # fmt: skip


def _prepare_out(out: Path, force: bool, resume: bool, console: Console) -> None:
    """Create ``out``: refused if it exists, unless ``resume`` (kept) or ``force`` (its
    contents moved aside first)."""
    if os.path.lexists(out) and not resume:
        if not force:
            raise FileExistsError(
                f"{out} already exists; pass --resume to run only the runs it lacks, or "
                f"--force to regenerate it (its contents are then moved aside to "
                f"{out.name}.old-<timestamp>)"
            )
        moved = move_aside(out)
        if moved is not None:
            console.print(f"previous contents of {out} moved to {moved}")
    out.mkdir(parents=True, exist_ok=resume)


def _kept(job_list: Sequence[Job]) -> dict[str, RunOutcome]:
    """``--resume``: the outcomes of the jobs whose folders are complete for this case;
    the partial folders a killed run left (no complete run inside) are removed."""
    kept = {j.key: o for j in job_list if (o := _done(j)) is not None}
    for parent in {j.parent for j in job_list}:
        for stale in stale_partials(parent):
            shutil.rmtree(stale, ignore_errors=True)
    return kept


def _execute(
    todo: Sequence[Job], jobs: int, executor: str, scheduler: str | None, console: Console
) -> tuple[dict[str, RunOutcome], bool]:
    """Run ``todo`` on the executor under one progress display, the kernels compiled here
    first; returns the outcomes and whether Ctrl-C stopped them."""
    if not todo:
        return {}, False
    prepare_kernels(todo[0].case, console)
    display = _Display(todo, console)
    with display.progress:
        if executor == "dask":
            return _run_dask(todo, jobs, scheduler, display)
        return _run_local(todo, jobs, display)


def rebuild_report(out_dir: str | os.PathLike[str]) -> Path:
    """Rewrite ``out_dir/report.md`` and ``report.html`` from the complete run folders
    (``complete.toml``, ``metrics.csv``, ``result.h5``) of a previous :func:`reproduce` (or of
    ``spacecoop run`` into one folder); folders that hold no complete run are listed in a
    section of their own.

    Case figures already in ``out_dir/figures`` are linked, not redrawn; ``metrics.csv`` of
    the folder is left as it is.
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise FileNotFoundError(f"{out} is not a folder")
    skip = {PHI_DIR, FIGURE_DIR, LONG_DIR}
    main = [o for d in sorted(out.iterdir()) if d.is_dir() and ".old-" not in d.name
            and d.name not in skip and (o := read_outcome(d)) is not None]  # fmt: skip
    sweep_dir = out / PHI_DIR
    sweep = [o for d in sorted(sweep_dir.iterdir()) if d.is_dir()
             and (o := read_outcome(d)) is not None] if sweep_dir.is_dir() else []  # fmt: skip
    long_dir = out / LONG_DIR
    long_runs = [o for d in sorted(long_dir.iterdir()) if d.is_dir() and ".old-" not in d.name
                 and d.name != FIGURE_DIR and (o := read_outcome(d)) is not None
                 ] if long_dir.is_dir() else []  # fmt: skip
    incomplete = [n for n in describe_incomplete(out) if n not in skip]
    incomplete += [f"{PHI_DIR}/{n}" for n in describe_incomplete(sweep_dir)]
    incomplete += [f"{LONG_DIR}/{n}" for n in describe_incomplete(long_dir) if n != FIGURE_DIR]
    if not main and not long_runs:
        raise ValueError(
            f"{out} holds no complete run folders (<name>/{RECORD_FILE})"
            + (f"; incomplete: {', '.join(incomplete)}" if incomplete else "")
        )
    case_figs: dict[str, list[Path]] = {}
    for code in sorted({o.case for o in main}):
        paths = sorted((out / FIGURE_DIR).glob(f"{code}_*.png"), key=outputs.figure_order)
        paths = sorted((out / FIGURE_DIR).glob(f"{code}_animation.gif")) + paths
        if paths:
            case_figs[code] = [Path(os.path.relpath(p, out)) for p in paths]
    extra = outputs.long_section(out, long_runs, Console())
    extra += [outputs.rms_section(sweep, None, PHI_BASE)] if sweep else []
    if incomplete:
        extra.append(
            "## Incomplete run folders\n\nThese folders hold no complete run (no "
            f"`{RECORD_FILE}`: interrupted, or written by an older spacecoop) and are left out "
            "of this report; `spacecoop reproduce --out DIR --resume` runs them again:\n\n"
            + "\n".join(f"- `{n}`" for n in incomplete)
        )
    return outputs.write_reports(
        out, [*main, *long_runs], extra, case_figs, outputs.case_results(main)
    )

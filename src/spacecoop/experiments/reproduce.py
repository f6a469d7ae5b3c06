"""Reproduce Section 4: every registered case in parallel, then figures, metrics and report.

``reproduce(DIR)`` writes

``DIR/<case name>/``
    One run folder per registered case of the groups "paper" (the 27 runs behind Tables
    4-11) and "beyond" (spacecoop's own controllers on the paper's cases), :mod:`.runner`.
``DIR/long/<case name>/``, ``DIR/long/windows.csv``, ``DIR/long/figures/<code>_windows.png``
    The long-horizon cases (group "long", 300 s): their run folders, every 10-s window of
    each (:func:`~spacecoop.experiments.windows.summarise_runs`, ``result.h5`` read window by
    window) and the per-window RMS curves; a run that diverges is an outcome (status
    "diverged", its time in the report), not a failure.
``DIR/phi_sweep/<A-ismc_sat-none-phi...>/``
    Case A with the sat law over the boundary layers :data:`PHI_SWEEP` (the paper gives no
    Φ); their RMS errors form an extra section of the report.
``DIR/figures/<code>_*.png``
    :func:`~spacecoop.experiments.figures.case_figures` over the methods of each case code.
``DIR/metrics.csv``
    Every registered run's two Eq. 51 rows (long runs included, codes "LA", "LB"), columns
    ``case,stat,method,friction,x,...,rz``.
``DIR/figures/<code>_animation.gif``
    The 3-D scene of one run per case (:data:`GIF_METHOD`), :mod:`.viz.animate`.
``DIR/report.md``, ``DIR/report.html``
    :func:`~spacecoop.experiments.report.write_report` and, the same content with
    interactive figures, :func:`~spacecoop.experiments.viz.html_report.write_html_report`.

Runs execute in worker processes (``spawn``: each imports spacecoop once and loads the
numba kernels from the on-disk cache, which the main process fills first) or on a
``dask.distributed`` cluster; they report progress through a queue to one rich progress
display. A failing run never stops the others. ``groups`` selects case groups
(:func:`parse_groups`, all three by default), ``cases`` registered cases by glob
(:func:`select_cases`); ``resume`` keeps the complete run folders of the same case text and
runs the others. Ctrl-C sets an event that each local worker checks at its next progress
call (its run then leaves no folder), and :class:`Interrupted` carries what finished and the
command that resumes.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import logging
import math
import multiprocessing
import os
import queue as queue_mod
import shlex
import shutil
import signal
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TaskProgressColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from .._jit import COMPILE_SECONDS, cache_ready
from ..sim.plant import Plant
from ..sim.result import SimulationResult
from . import figures, metrics, report, windows
from .cases import Case, case_names, load_case
from .paper import AXES
from .runfolder import (
    RECORD_FILE,
    check_out,
    config_sha256,
    describe_incomplete,
    read_record,
    stale_partials,
)
from .runner import (
    RESULT_FILE,
    RunOutcome,
    check_budget,
    move_aside,
    read_outcome,
    run_case,
    warm_up,
    write_failure,
)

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
PHI_DIR = "phi_sweep"
FIGURE_DIR = "figures"
EXECUTORS = ("local", "dask")
#: The case groups :func:`reproduce` runs by default, in report order; the long group's runs
#: go to ``LONG_DIR`` (they have no row in the paper's tables, and their 300-s results are
#: only ever read window by window).
DEFAULT_GROUPS = ("paper", "beyond", "robots", "long")
LONG_DIR = "long"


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


class Stopped(BaseException):  # noqa: N818 - like KeyboardInterrupt, not an error of the run
    """Raised in a worker's progress callback when the reproduction was interrupted."""


_WORKER: dict[str, Any] = {}  # the progress queue and stop event of this worker process


def execute_job(job: Job, queue: Any = None, stop: Any = None) -> RunOutcome | None:
    """Run one job (in a worker); progress goes to ``queue`` as ``(key, fraction)``.

    Returns None if the reproduction was interrupted (``stop``, an event with ``is_set``,
    is set) before or while it ran (the run then leaves no folder behind).
    """
    t0 = time.perf_counter()
    queue = queue if queue is not None else _WORKER.get("queue")
    stop = stop if stop is not None else _WORKER.get("stop")
    if stop is not None and stop.is_set():
        return None

    def progress(fraction: float) -> None:
        if stop is not None and stop.is_set():
            raise Stopped
        if queue is not None:
            queue.put((job.key, fraction))

    try:
        outcome = run_case(
            job.case, job.parent, duration=job.duration, overwrite=True, progress=progress
        )
    except Stopped:
        return None
    except Exception as exc:  # any error is this run's failure, never the whole reproduction
        outcome = write_failure(job.case, job.parent, exc, time.perf_counter() - t0, job.duration)
    # the run folder is complete by now: report it even if a Ctrl-C arrived meanwhile
    if queue is not None:
        queue.put((job.key, 1.0))
    return outcome


def _init_worker(queue: Any = None, stop: Any = None) -> None:
    """Worker start-up: ignore Ctrl-C (the main process stops the workers through ``stop``),
    import the stack once (numba kernels then load from the disk cache)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER.update(queue=queue, stop=stop)
    from . import runner  # noqa: F401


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


def _watch(
    futures: Mapping[Any, Job],
    drain: Callable[[], Iterable[Any]],
    display: _Display,
    stop: Callable[[], None],
    cancel: bool = True,
) -> tuple[dict[str, RunOutcome], bool]:
    """Poll the futures and the progress queue until every job has an outcome or, after
    Ctrl-C (``stop`` is then called once and, with ``cancel``, the futures not done are
    cancelled), every running job has stopped. Returns the outcomes and whether the
    reproduction was interrupted."""
    out: dict[str, RunOutcome] = {}
    finished: set[str] = set()
    interrupted = False
    while len(finished) < len(futures):
        try:
            for item in drain():
                key, fraction = item
                display.update(str(key), float(fraction))
            for fut, job in futures.items():
                if job.key in finished or not fut.done():
                    continue
                finished.add(job.key)
                if fut.cancelled():
                    continue
                try:
                    outcome = fut.result()
                except Stopped:  # stopped by the Ctrl-C: it left no folder
                    outcome = None
                except Exception as exc:  # the worker itself died
                    outcome = write_failure(job.case, job.parent, exc, math.nan, job.duration)
                if outcome is not None:
                    out[job.key] = outcome
                    display.finish(job.key, outcome)
            time.sleep(0.05)
        except KeyboardInterrupt:
            if interrupted:  # a second Ctrl-C: stop waiting for the running runs
                break
            interrupted = True
            for fut in futures if cancel else ():
                if not fut.done():  # a finished run keeps its outcome
                    fut.cancel()
            stop()
    return out, interrupted


def _run_local(
    jobs: Sequence[Job], workers: int, display: _Display
) -> tuple[dict[str, RunOutcome], bool]:
    ctx = multiprocessing.get_context("spawn")
    q, stop = ctx.Queue(), ctx.Event()

    def drain() -> list[Any]:
        items = []
        while True:
            try:
                items.append(q.get_nowait())
            except queue_mod.Empty:
                return items

    with ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_init_worker, initargs=(q, stop)
    ) as pool:
        futures = {pool.submit(execute_job, job): job for job in jobs}
        try:
            return _watch(futures, drain, display, stop.set)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


#: Loggers of the client's event loop, quiet while a Ctrl-C stops a dask reproduction.
_DASK_LOGGERS = ("distributed", "tornado", "asyncio")


def _stop_dask(stop: Any) -> Callable[[], None]:
    """Set ``stop`` and quiet the client's event-loop loggers until the returned function
    restores them: a Ctrl-C that lands inside a call the loop is still serving leaves that
    call's callback to fail later, and its traceback would be logged; the user asked to
    stop, and what was stopped is reported by :class:`Interrupted`."""
    loggers = [logging.getLogger(name) for name in _DASK_LOGGERS]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    stop.set()

    def restore() -> None:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)

    return restore


def _run_dask(
    jobs: Sequence[Job], workers: int, scheduler: str | None, display: _Display
) -> tuple[dict[str, RunOutcome], bool]:
    try:
        from distributed import Client, Event, LocalCluster, Queue
    except ImportError as exc:
        raise ValueError(
            "executor 'dask' needs dask.distributed (pip install 'spacecoop[dask]')"
        ) from exc
    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        # The workers are this process's children, in its process group: a Ctrl-C in the
        # terminal reaches them too, and each would die with a KeyboardInterrupt traceback.
        # Spawned with SIGINT ignored they keep it ignored (Python leaves an ignored SIGINT
        # alone), and closing the cluster stops them. No dashboard; the scheduler's HTTP
        # routes on a free port (8787 may be taken by another cluster).
        sigint = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            cluster = LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                dashboard_address=None, scheduler_kwargs={"dashboard_address": ":0"},
            )  # fmt: skip
        finally:
            signal.signal(signal.SIGINT, sigint)
        client = Client(cluster)
    futures: dict[Any, Job] = {}
    stopping: list[Callable[[], None]] = []
    try:
        q = Queue(f"spacecoop-progress-{uuid.uuid4().hex}", client=client)
        stop = Event(f"spacecoop-stop-{uuid.uuid4().hex}", client=client)

        def drain() -> list[Any]:
            return list(q.get(batch=True)) if q.qsize() else []

        futures = {client.submit(execute_job, job, q, stop, key=f"{job.key}-{uuid.uuid4().hex}",
                                 pure=False): job for job in jobs}  # fmt: skip
        # Ctrl-C sets the stop event, as for the local pool: a running run stops at its next
        # progress call and leaves no folder, a queued one returns at once. Nothing is
        # cancelled on a worker (its event loop would log the cancelled task). A second
        # Ctrl-C stops waiting; closing a LocalCluster then stops its workers (their
        # unfinished run folders stay partial siblings, removed by the next --resume).
        return _watch(futures, drain, display, lambda: stopping.append(_stop_dask(stop)),
                      cancel=False)  # fmt: skip
    finally:
        client.cancel(list(futures))  # release the finished tasks' results before closing
        if cluster is not None:  # scheduler and workers first: the client then has nothing
            cluster.close()  # left to hear about (no "closed comm" reports)
        client.close()
        for restore in stopping:
            restore()


def _rms_section(outcomes: Sequence[RunOutcome], duration: float | None) -> str:
    head = "| Φ (rad/s) | run | " + " | ".join(
        f"{a} ({'m' if len(a) == 1 else 'rad'})" for a in AXES
    )
    lines = [
        "## Case A, TDE + ISMC (sat): boundary layer Φ",
        "",
        "The paper does not give Φ, the width of sat(s/Φ); the case files use 0.05 rad/s. "
        f"RMS pose errors (Eq. 51b) of `{PHI_BASE}` over Φ"
        + ("" if duration is None else f", {duration:g} s runs")
        + ":",
        "",
        head + " |",
        "|---:|---|" + "---:|" * len(AXES),
    ]
    for o in sorted(outcomes, key=lambda o: (o.phi is None, o.phi or 0.0)):
        rms = next((r for r in o.rows if r.get("stat") == "rms"), None)
        cells = [f"{float(rms[a]):.2e}" for a in AXES] if rms else ["–"] * len(AXES)
        mark = report.MARKS.get(o.status, o.status)
        phi = "?" if o.phi is None else f"{o.phi:g}"
        run = f"`{o.name}` {mark}".strip()
        lines.append(f"| {phi} | {run} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _method_key(outcome: RunOutcome) -> str:
    """Legend key of a run among its case's runs: the method, plus the friction model when it
    is not the case's usual one ("afismc", "afismc-stribeck")."""
    if outcome.friction in ("none", "linear"):
        return outcome.method
    return f"{outcome.method}-{outcome.friction}"


def _case_results(main: Sequence[RunOutcome]) -> dict[str, dict[str, SimulationResult]]:
    """Per case code, the saved result of each of its runs by method key."""
    by_code: dict[str, dict[str, SimulationResult]] = {}
    for o in main:
        h5 = o.directory / RESULT_FILE
        if h5.is_file():
            by_code.setdefault(o.case, {})[_method_key(o)] = SimulationResult.load(
                h5, max_samples=figures.FIGURE_SAMPLES
            )
    return by_code


def _case_figures(
    by_code: Mapping[str, Mapping[str, SimulationResult]], out: Path, console: Console
) -> dict[str, list[Path]]:
    written: dict[str, list[Path]] = {}
    for code, results in by_code.items():
        try:
            paths = figures.case_figures(results, out / FIGURE_DIR, case_code=code)
        except Exception as exc:  # keep the report even if one figure cannot be drawn
            console.print(f"[red]case {code}: figures failed: {exc!r}")
            continue
        written[code] = [Path(os.path.relpath(p, out)) for p in paths]
    return written


#: Method whose run animates each case in the reports (else the case's first run).
GIF_METHOD = "afismc"
#: The reports' GIFs: small, without axes, 2.5x real time at 8 frames/s (a 10 s run gives 33
#: frames), so that seven of them add seconds, not minutes, to a reproduction.
GIF_FPS, GIF_SPEED, GIF_SIZE = 8, 2.5, (420, 360)


def _case_gifs(
    by_code: Mapping[str, Mapping[str, SimulationResult]], out: Path, console: Console
) -> dict[str, Path]:
    """``figures/<code>_animation.gif`` of each case (paths relative to ``out``)."""
    from .viz.animate import render_animation
    from .viz.scene import build_scene

    written: dict[str, Path] = {}
    for code, results in by_code.items():
        key = GIF_METHOD if GIF_METHOD in results else next(iter(results))
        result = results[key]
        path = out / FIGURE_DIR / f"{code}_animation.gif"
        try:
            if result.n_samples == 0:
                continue
            duration = float(result.t[-1] - result.t[0])
            frames = max(2, int(round(duration / GIF_SPEED * GIF_FPS)) + 1)
            scene = build_scene(result, frames=frames, name=f"case {code}: {key}")
            path.parent.mkdir(parents=True, exist_ok=True)
            render_animation(scene, path, fps=GIF_FPS, size_px=GIF_SIZE, axes=False)
        except Exception as exc:  # a missing animation must not lose the report
            console.print(f"[red]case {code}: animation failed: {exc!r}")
            continue
        written[code] = Path(os.path.relpath(path, out))
    return written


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


def _long_section(out: Path, long_runs: Sequence[RunOutcome], console: Console) -> list[str]:
    """The long-horizon section of the reports (none without long runs); writes
    ``long/windows.csv`` and the figures ``long/figures/<code>_windows.png``."""
    if not long_runs:
        return []
    try:
        summaries = windows.summarise_runs([o.directory for o in long_runs])
        csv_path = windows.write_windows_csv(summaries, out / LONG_DIR / "windows.csv")
    except Exception as exc:  # the run folders stay; the rest of the report must not be lost
        console.print(f"[red]long-horizon summary failed: {exc!r}")
        return [f"## Long horizon: per-window RMS over minutes\n\nThe long runs in "
                f"`{LONG_DIR}/` could not be summarised: {exc!r}"]  # fmt: skip
    try:
        drawn = figures.long_figures(summaries, out / LONG_DIR / FIGURE_DIR, overwrite=True)
    except Exception as exc:  # keep the section (its table) even if the figure cannot be drawn
        console.print(f"[red]long-horizon figures failed: {exc!r}")
        drawn = {}
    rel = {code: os.path.relpath(p, out) for code, p in drawn.items()}
    return [report.long_section(summaries, rel, windows_csv=os.path.relpath(csv_path, out))]


def _write_outputs(
    out: Path,
    main: Sequence[RunOutcome],
    sweep: Sequence[RunOutcome],
    long_runs: Sequence[RunOutcome],
    duration: float | None,
    case_figs: Mapping[str, Sequence[Path]],
    by_code: Mapping[str, Mapping[str, SimulationResult]],
    console: Console,
) -> Path:
    rows = [row for o in [*main, *long_runs] for row in o.rows]
    metrics.write_metrics_csv(rows, out / "metrics.csv", overwrite=True)
    extra = _long_section(out, long_runs, console)
    extra += [_rms_section(sweep, duration)] if sweep else []
    return _write_reports(out, [*main, *long_runs], extra, case_figs, by_code)


def _write_reports(
    out: Path,
    runs: Sequence[RunOutcome],
    extra: list[str],
    case_figs: Mapping[str, Sequence[Path]],
    by_code: Mapping[str, Mapping[str, SimulationResult]],
) -> Path:
    """``report.md`` and ``report.html`` (same sections, the latter with interactive figures)."""
    from .viz.html_report import write_html_report

    records = [o.record(out) for o in runs]
    path = report.write_report(out, records, overwrite=True, extra_sections=extra,
                               case_figures=case_figs)  # fmt: skip
    write_html_report(out, records, by_code, extra_sections=extra, case_figures=case_figs,
                      overwrite=True)  # fmt: skip
    return path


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
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f"jobs must be a whole number >= 1; got {jobs!r}")
    if executor not in EXECUTORS:
        raise ValueError(f"executor must be one of {', '.join(EXECUTORS)}; got {executor!r}")
    if scheduler and executor != "dask":
        raise ValueError(f"a scheduler address ({scheduler}) needs executor 'dask'")
    if force and resume:
        raise ValueError("force and resume exclude each other (regenerate, or keep and resume)")
    chosen_groups = parse_groups(groups)
    selected = select_cases(cases, chosen_groups)
    pool = _group_names(chosen_groups) if names is None else list(names)
    chosen = [n for n in pool if cases is None or n in selected]
    long_names = set(case_names("long"))
    case_list = [load_case(n) for n in chosen if n not in long_names]
    long_list = [load_case(n) for n in chosen if n in long_names]
    sweep_cases = next((phi_variants(c) for c in case_list if c.name == PHI_BASE), [])
    if duration is not None:
        for c in [*case_list, *long_list]:
            duration = c.check_duration(duration)
    # the registered runs share one system size: the longest duration of a set bounds it
    for runs, extra in ((case_list, len(sweep_cases)), (long_list, 0)):
        if runs:
            longest = max(runs, key=lambda c: duration or c.run["duration_s"])
            check_budget(longest, duration, out, runs=len(runs) + extra,
                         parallel=min(jobs, len(runs)))  # fmt: skip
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
    root = out.resolve()
    job_list = [Job(c.name, c, root, duration) for c in case_list]
    job_list += [Job(f"{PHI_DIR}/{c.name}", c, root / PHI_DIR, duration) for c in sweep_cases]
    job_list += [Job(f"{LONG_DIR}/{c.name}", c, root / LONG_DIR, duration) for c in long_list]
    kept = {j.key: o for j in job_list if resume and (o := _done(j)) is not None}
    for parent in {j.parent for j in job_list} if resume else ():
        for stale in stale_partials(parent):  # left by a killed run: no complete run inside
            shutil.rmtree(stale, ignore_errors=True)
    # longest first (stable): a 300-s run started last would keep one worker busy alone
    todo = sorted((j for j in job_list if j.key not in kept),
                  key=lambda j: -(j.duration or j.case.run["duration_s"]))  # fmt: skip
    if kept:
        console.print(f"resuming: {len(kept)} complete run(s) kept, {len(todo)} to run")
    t0 = time.perf_counter()
    done: dict[str, RunOutcome] = dict(kept)
    interrupted = False
    if todo:
        prepare_kernels(todo[0].case, console)
        display = _Display(todo, console)
        with display.progress:
            if executor == "dask":
                ran, interrupted = _run_dask(todo, jobs, scheduler, display)
            else:
                ran, interrupted = _run_local(todo, jobs, display)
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
    n_main, n_sweep = len(case_list), len(sweep_cases)
    main, sweep = ordered[:n_main], ordered[n_main : n_main + n_sweep]
    long_runs = ordered[n_main + n_sweep :]
    by_code = _case_results(main)
    case_figs = _case_figures(by_code, root, console)
    for code, gif in _case_gifs(by_code, root, console).items():
        case_figs.setdefault(code, []).insert(0, gif)
    path = _write_outputs(root, main, sweep, long_runs, duration, case_figs, by_code, console)
    console.print(f"report: {path}")
    return out


_FIGURE_ORDER = ("trajectory", "pose_errors", "internal_force", "internal_force_fft", "torques")


def _figure_order(path: Path) -> tuple[int, str]:
    """Case figures in the order ``case_figures`` writes them (others after, by name)."""
    kind = path.stem.split("_", 1)[-1]
    return (_FIGURE_ORDER.index(kind) if kind in _FIGURE_ORDER else len(_FIGURE_ORDER), path.name)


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
        paths = sorted((out / FIGURE_DIR).glob(f"{code}_*.png"), key=_figure_order)
        paths = sorted((out / FIGURE_DIR).glob(f"{code}_animation.gif")) + paths
        if paths:
            case_figs[code] = [Path(os.path.relpath(p, out)) for p in paths]
    extra = _long_section(out, long_runs, Console())
    extra += [_rms_section(sweep, None)] if sweep else []
    if incomplete:
        extra.append(
            "## Incomplete run folders\n\nThese folders hold no complete run (no "
            f"`{RECORD_FILE}`: interrupted, or written by an older spacecoop) and are left out "
            "of this report; `spacecoop reproduce --out DIR --resume` runs them again:\n\n"
            + "\n".join(f"- `{n}`" for n in incomplete)
        )
    return _write_reports(out, [*main, *long_runs], extra, case_figs, _case_results(main))

"""Jobs on worker processes: a local process pool or a ``dask.distributed`` cluster, and Ctrl-C.

Used by the paper's reproduction (:mod:`.paper.reproduce`, long runs with progress) and by
the studies (:mod:`.studies.run`, many short runs on Dask). What both need from Ctrl-C:

* A worker never sees it. The local pool's workers ignore SIGINT from the start
  (:func:`init_worker`); a LocalCluster's workers are this process's children, in its
  process group, so a Ctrl-C in the terminal would reach them too and each would die with a
  KeyboardInterrupt traceback: :func:`local_cluster` starts them with SIGINT ignored, which
  they keep (Python leaves an ignored SIGINT alone), and closing the cluster stops them.
* The main process stops the workers through an event (a ``multiprocessing`` event, or a
  ``distributed.Event`` on Dask): a job's progress callback (:func:`progress_callback`)
  raises :class:`Stopped` at its next call once the event is set, so a run stops within
  2 % of its progress and leaves no folder; a queued job returns at once.
* A second Ctrl-C stops waiting for the running jobs (:func:`watch`).
"""

from __future__ import annotations

import importlib
import logging
import multiprocessing
import os
import queue as queue_mod
import signal
import time
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Protocol, TypeVar

__all__ = [
    "Stopped",
    "close_client",
    "dask_client",
    "init_worker",
    "local_cluster",
    "progress_callback",
    "run_dask",
    "run_local",
    "watch",
]


class Stopped(BaseException):  # noqa: N818 - like KeyboardInterrupt, not an error of the run
    """Raised in a worker's progress callback when the main process asked the workers to
    stop (Ctrl-C)."""


class Job(Protocol):
    """What :func:`watch` needs of a job: a key unique among the jobs of one call."""

    @property
    def key(self) -> str: ...


J = TypeVar("J", bound=Job)
R = TypeVar("R")

_WORKER: dict[str, Any] = {}  # the progress queue and stop event of this worker process


def init_worker(queue: Any = None, stop: Any = None, module: str | None = None) -> None:
    """Worker start-up: ignore Ctrl-C (the main process stops the workers through ``stop``),
    keep ``queue`` and ``stop`` for :func:`progress_callback` and import ``module`` once (so
    that the numba kernels load from the disk cache before the first job)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER.update(queue=queue, stop=stop)
    if module is not None:
        importlib.import_module(module)


def progress_callback(
    key: str, queue: Any = None, stop: Any = None
) -> tuple[Callable[[float], None], Any, Any]:
    """The progress callback of job ``key``, and the queue and stop event it uses (those
    given, else this worker's, :func:`init_worker`; either may be None).

    The callback puts ``(key, fraction)`` on the queue and raises :class:`Stopped` once the
    stop event (anything with ``is_set``) is set.
    """
    queue = queue if queue is not None else _WORKER.get("queue")
    stop = stop if stop is not None else _WORKER.get("stop")

    def progress(fraction: float) -> None:
        if stop is not None and stop.is_set():
            raise Stopped
        if queue is not None:
            queue.put((key, fraction))

    return progress, queue, stop


def watch(
    futures: Mapping[Any, J],
    drain: Callable[[], Iterable[Any]],
    stop: Callable[[], None],
    *,
    on_progress: Callable[[str, float], None],
    on_result: Callable[[J, R], None],
    failed: Callable[[J, Exception], R],
    cancel: bool = True,
) -> tuple[dict[str, R], bool]:
    """Poll ``futures`` (future -> job) and the progress queue (``drain`` returns the
    ``(key, fraction)`` items that arrived) until every job has a result or, after Ctrl-C,
    every running job has stopped.

    On the first Ctrl-C ``stop`` is called once and, with ``cancel``, the futures not yet
    done are cancelled (a finished job keeps its result); a second Ctrl-C stops waiting. A
    job whose future raises :class:`Stopped` or returns None has no result; one whose worker
    died gets ``failed(job, exc)``. ``on_result`` sees every result as it arrives.

    Returns
    -------
    results : dict
        Job key -> result.
    interrupted : bool
        Whether Ctrl-C stopped the jobs.
    """
    out: dict[str, R] = {}
    finished: set[str] = set()
    interrupted = False
    while len(finished) < len(futures):
        try:
            for key, fraction in drain():
                on_progress(str(key), float(fraction))
            for fut, job in futures.items():
                if job.key in finished or not fut.done():
                    continue
                finished.add(job.key)
                if fut.cancelled():
                    continue
                try:
                    result = fut.result()
                except Stopped:  # stopped by the Ctrl-C: it left nothing behind
                    result = None
                except Exception as exc:  # the worker itself died
                    result = failed(job, exc)
                if result is not None:
                    out[job.key] = result
                    on_result(job, result)
            time.sleep(0.05)
        except KeyboardInterrupt:
            if interrupted:  # a second Ctrl-C: stop waiting for the running jobs
                break
            interrupted = True
            for fut in futures if cancel else ():
                if not fut.done():
                    fut.cancel()
            stop()
    return out, interrupted


def run_local(
    jobs: Sequence[J],
    fn: Callable[[J], R | None],
    workers: int,
    *,
    module: str | None = None,
    **handlers: Any,
) -> tuple[dict[str, R], bool]:
    """Run ``fn(job)`` for every job on a pool of ``workers`` spawned processes (each
    imports ``module`` first, :func:`init_worker`); ``handlers`` as for :func:`watch`.

    ``spawn``: each worker imports spacecoop once and loads the numba kernels from the disk
    cache, which the caller fills first (a forked worker would inherit a half-initialised
    numba and the caller's threads).
    """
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
        workers, mp_context=ctx, initializer=init_worker, initargs=(q, stop, module)
    ) as pool:
        futures = {pool.submit(fn, job): job for job in jobs}
        try:
            return watch(futures, drain, stop.set, **handlers)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise ValueError(
            "executor 'dask' needs dask.distributed (pip install 'spacecoop[dask]')"
        ) from exc
    return distributed


def local_cluster(workers: int, *, dashboard: bool = False) -> Any:
    """A LocalCluster of ``workers`` single-threaded processes, started with Ctrl-C ignored
    (module docstring); closing it stops them.

    ``dashboard``: serve the dashboard on a free port; otherwise none, and only the
    scheduler's HTTP routes on a free port (8787 may be taken by another cluster).
    """
    distributed = _distributed()
    ports: dict[str, Any] = {"dashboard_address": ":0"}
    if not dashboard:
        ports = {"dashboard_address": None, "scheduler_kwargs": ports}
    sigint = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        return distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, **ports
        )
    finally:
        signal.signal(signal.SIGINT, sigint)


def dask_client(
    scheduler: str | None, workers: int | None, *, dashboard: bool = False
) -> tuple[Any, Any]:
    """A client of the scheduler at ``scheduler``, or of a new :func:`local_cluster` of
    ``workers`` processes (default one per core); returns ``(client, cluster or None)``.

    Raises ValueError for ``workers`` with a ``scheduler`` (that cluster has its own) and for
    a ``workers`` that is not a whole number >= 1.
    """
    distributed = _distributed()
    if scheduler:
        if workers is not None:
            raise ValueError(
                f"--workers sizes the local cluster; the cluster at {scheduler} has its own workers"
            )
        return distributed.Client(scheduler), None
    n = workers if workers is not None else (os.cpu_count() or 1)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"workers must be a whole number >= 1; got {n!r}")
    cluster = local_cluster(n, dashboard=dashboard)
    return distributed.Client(cluster), cluster


def close_client(client: Any, cluster: Any = None, futures: Iterable[Any] = ()) -> None:
    """Release ``futures`` (the finished tasks' results), close ``cluster`` (scheduler and
    workers first: the client then has nothing left to hear about, no "closed comm" reports)
    and then ``client``."""
    futures = list(futures)
    if futures:
        client.cancel(futures)
    if cluster is not None:
        cluster.close()
    client.close()


#: Loggers of the client's event loop, quiet while a Ctrl-C stops the jobs on Dask.
_DASK_LOGGERS = ("distributed", "tornado", "asyncio")


def _stop_dask(stop: Any) -> Callable[[], None]:
    """Set ``stop`` and quiet the client's event-loop loggers until the returned function
    restores them: a Ctrl-C that lands inside a call the loop is still serving leaves that
    call's callback to fail later, and its traceback would be logged; the user asked to
    stop, and the caller reports what was stopped."""
    loggers = [logging.getLogger(name) for name in _DASK_LOGGERS]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    stop.set()

    def restore() -> None:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)

    return restore


def run_dask(
    jobs: Sequence[J],
    fn: Callable[[J, Any, Any], R | None],
    workers: int,
    scheduler: str | None,
    **handlers: Any,
) -> tuple[dict[str, R], bool]:
    """Run ``fn(job, queue, stop)`` for every job on the dask scheduler at ``scheduler``, or
    on a :func:`local_cluster` of ``workers`` processes; ``handlers`` as for :func:`watch`.

    Ctrl-C sets the stop event, as for the local pool: a running job stops at its next
    progress call, a queued one returns at once. Nothing is cancelled on a worker (its event
    loop would log the cancelled task). After a second Ctrl-C, closing a LocalCluster stops
    its workers.
    """
    distributed = _distributed()
    client, cluster = dask_client(scheduler, None if scheduler else workers)
    futures: dict[Any, J] = {}
    stopping: list[Callable[[], None]] = []
    try:
        q = distributed.Queue(f"spacecoop-progress-{uuid.uuid4().hex}", client=client)
        stop = distributed.Event(f"spacecoop-stop-{uuid.uuid4().hex}", client=client)

        def drain() -> list[Any]:
            return list(q.get(batch=True)) if q.qsize() else []

        futures = {client.submit(fn, job, q, stop, key=f"{job.key}-{uuid.uuid4().hex}",
                                 pure=False): job for job in jobs}  # fmt: skip
        return watch(futures, drain, lambda: stopping.append(_stop_dask(stop)), cancel=False,
                     **handlers)  # fmt: skip
    finally:
        close_client(client, cluster, futures)
        for restore in stopping:
            restore()

"""Fixtures shared by the test modules, and how ``make test`` spreads them over two
processes (pytest-xdist, ``-n 2 --dist loadgroup --no-loadscope-reorder``):

* each test module is one xdist group, so a module's fixtures are built once, on one worker;
  ``test_registered_metrics`` and ``test_reproduction`` form one group ("paper_runs"), as
  they share the session's 31 full-length paper runs;
* the heaviest groups are scheduled first (:data:`HEAVY_FIRST`), so that no long module
  starts last while the other worker idles;
* before the workers start, pairs of processes compile the plant, the planner and the
  registered control laws' run loops into the numba disk cache (:data:`WARM_UP`), so that
  the workers and the processes the tests start load them instead of each compiling the
  same kernels (an empty cache is the CI case: the cache folder is named after a hash of
  the sources).
"""

from __future__ import annotations

import multiprocessing
import os
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import pytest
from _helpers import paper_run, registered_cases
from hypothesis import settings

from spacecoop.model.presets import load_preset
from spacecoop.model.system import System
from spacecoop.sim import Plant

# Every property test draws the same examples on every run and machine (derandomize: examples
# derived from the test itself, no example database), so a failure in CI reproduces locally.
settings.register_profile("spacecoop", derandomize=True, database=None)
settings.load_profile("spacecoop")

#: xdist groups of modules that share a session fixture (others: their module's name).
SHARED_GROUPS = {"test_registered_metrics": "paper_runs", "test_reproduction": "paper_runs"}
#: The groups in decreasing run time (``--durations``, warm cache, 2-core machine: test_cli
#: ~170 s, test_runs ~230 s, the paper runs, test_docs 60-90 s (the site and its
#: tutorials), test_study, test_tune, test_malformed_inputs, test_browser ~20-40 s each, ...);
#: the other modules follow in collection order. Only the schedule depends on it.
HEAVY_FIRST = (
    "test_runs", "test_cli", "paper_runs", "test_docs", "test_study", "test_tune",
    "test_malformed_inputs", "test_browser",
    "test_report", "test_tsismc", "test_pismc", "test_report_long", "test_viz",
)  # fmt: skip
#: What the warm-up compiles, in stages of two processes each (a stage starts when the one
#: before it has finished, so that it loads what that one compiled instead of compiling it
#: again): first the plant's kernels (a joint-PD run, ``runner.warm_up``) beside the
#: planner's (``Case.build``), then 0.01 s of one registered case per compiled law, two laws
#: per process. Measured into an empty cache on the shared 2-core machine: the two law
#: pairs side by side, each compiling the shared kernels too, 225 s (load average ~3.7); one
#: process doing everything 114 s and these stages 118 s (both at ~2.3). On two free cores
#: the stages should gain; on the shared machine they only match one process.
WARM_UP = (
    (("plant",), ("build:A-afismc-none",)),
    (("A-afismc-none", "A-ismc_sign-none"), ("A-pismc-none", "A-tsismc-none")),
)
_WARM_CODE = """
import sys
from spacecoop.experiments.cases import load_case
from spacecoop.experiments.run.runner import simulate_case, warm_up
from spacecoop.model.presets import load_preset
from spacecoop.sim import Plant
for task in sys.argv[1:]:
    if task == "plant":
        warm_up(Plant(load_preset("paper")), 1e-3)
    elif task.startswith("build:"):
        load_case(task.removeprefix("build:")).build(0.01)
    else:
        case = load_case(task)
        simulate_case(case, 0.01)
"""


def _group(item: pytest.Item) -> str:
    module = item.path.stem
    return SHARED_GROUPS.get(module, module)


@pytest.hookimpl(tryfirst=True)  # before xdist's own, which starts the workers
def pytest_sessionstart(session: pytest.Session) -> None:
    """On the xdist controller (``-n N``), fill the numba disk cache before the workers
    start. Without xdist, tests compile what they use as they go."""
    config = session.config
    if hasattr(config, "workerinput") or not getattr(config.option, "numprocesses", None):
        return
    t0, codes = time.perf_counter(), []
    for stage in WARM_UP:
        procs = [subprocess.Popen([sys.executable, "-c", _WARM_CODE, *tasks]) for tasks in stage]
        codes += [proc.wait() for proc in procs]
    # a failing warm-up is not an error here: the tests that use those kernels fail themselves
    reporter = config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None:
        reporter.write_line(f"numba cache warm-up: {time.perf_counter() - t0:.0f} s, "
                            f"exit codes {codes}")  # fmt: skip


#: ``@pytest.mark.long`` tests (the 300-s runs behind docs/long_horizon.md's figures) run only
#: with this set: ``make test-long`` sets it and selects them (``-m long``); ``make test``
#: skips them. One switch for every opt-in test (test_pose_loop's used to read it itself).
LONG = os.environ.get("SPACECOOP_LONG_TESTS") == "1"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    rank = {group: k for k, group in enumerate(HEAVY_FIRST)}
    skip_long = pytest.mark.skip(reason="a 300-s run: make test-long (SPACECOOP_LONG_TESTS=1)")
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_group(item)))
        if not LONG and item.get_closest_marker("long") is not None:
            item.add_marker(skip_long)
    items.sort(key=lambda item: rank.get(_group(item), len(rank)))  # stable


@pytest.fixture(scope="module")
def client() -> Any:
    """A Dask client on a LocalCluster of 2 worker processes (one per module that uses it).

    ``distributed`` is a test dependency (``.[test]``): without it the tests that use this
    fixture fail (ImportError) instead of skipping, so a broken install cannot pass."""
    import distributed

    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    )
    cl = distributed.Client(cluster)
    yield cl
    cl.close()
    cluster.close()


@pytest.fixture(scope="module")
def system() -> System:
    """The paper's nominal system (Tables 1-2)."""
    return load_preset("paper")


@pytest.fixture(scope="module")
def plant(system: System) -> Plant:
    """The paper system as a frictionless, undisturbed plant."""
    return Plant(system)


@pytest.fixture(scope="session")
def paper_runs() -> dict[str, tuple[str, str, list[dict[str, Any]], Any]]:
    """Every registered paper run and the Phi sweep, each simulated once for its full 10 s:
    name -> (status, message, Eq. 51 rows, RMS pose errors), see :func:`_helpers.paper_run`.

    ``test_registered_metrics`` and ``test_reproduction`` assert on the same 31 runs (the
    runs are deterministic), which each simulated on its own before. Two spawned worker
    processes (the CI machine has 2 cores); each worker compiles the laws or loads them from
    the disk cache, a compile state the registered-metrics tolerance covers.
    """
    cases = registered_cases()
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx) as pool:
        runs = list(pool.map(paper_run, cases))
    return {case.name: run for case, run in zip(cases, runs, strict=True)}

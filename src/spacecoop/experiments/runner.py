"""Run one case into its folder: ``result.h5`` (with the reference), ``metrics.csv``, figures.

A run folder ``<out_dir>/<case name>/`` holds

``result.h5``
    The :class:`~spacecoop.sim.result.SimulationResult`, partial if the run diverged, with
    ``reference/{target_position, target_quaternion, q, qd, internal_force}``.
``metrics.csv``
    The two Eq. 51 rows of :func:`~spacecoop.experiments.metrics.metrics_rows`.
``*.png``
    :func:`~spacecoop.experiments.figures.run_figures`.
``case.toml``
    The case as run (system paths absolute): ``spacecoop run <folder>/case.toml`` repeats it.
``error.txt``
    Only if the run failed with an error (first line: the message; then the traceback).
"""

from __future__ import annotations

import csv
import dataclasses
import datetime
import math
import os
import time
import tomllib
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..planning import JointReference
from ..sim.loop import SimulationDiverged, simulate
from ..sim.result import SimulationResult
from . import figures, metrics
from .cases import Case, case_code
from .report import RunRecord

__all__ = [
    "REFERENCE_UNITS",
    "RunOutcome",
    "move_aside",
    "read_outcome",
    "run_case",
    "with_reference",
    "write_failure",
]

RESULT_FILE = "result.h5"
METRICS_FILE = "metrics.csv"
CASE_FILE = "case.toml"
ERROR_FILE = "error.txt"
#: Units of the reference signals stored with every result.
REFERENCE_UNITS = {"target_position": "m", "target_quaternion": "1", "q": "rad",
                   "qd": "rad/s", "internal_force": "N, N m"}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class RunOutcome:
    """How one run went (picklable: workers return it).

    Attributes
    ----------
    name, case, method, friction : str
        Case name, case code (``Case.code``, e.g. "BN") and the paper's method and friction.
    status : {"ok", "diverged", "failed"}
    message : str
        Why the run stopped early or failed; empty if ok.
    rows : list of dict
        The Eq. 51 metrics rows (empty if the run failed).
    wall_time_s : float
        Wall time of the simulation loop [s] (NaN if it did not run).
    total_time_s : float
        Wall time of the whole run: planning, simulation, files, figures [s].
    directory : Path
        The run folder.
    figures : list of Path
    config : str
        The result's run configuration (TOML), or the case as TOML if the run failed.
    phi : float or None
        ``controller.gains.Phi`` if set.
    """

    name: str
    case: str
    method: str
    friction: str
    status: str
    message: str
    rows: list[dict[str, Any]]
    wall_time_s: float
    total_time_s: float
    directory: Path
    figures: list[Path]
    config: str
    phi: float | None

    def record(self, report_dir: str | os.PathLike[str]) -> RunRecord:
        """The report's :class:`~spacecoop.experiments.report.RunRecord`, figure paths relative
        to ``report_dir``."""
        figs: list[str | Path] = [Path(os.path.relpath(p, report_dir)) for p in self.figures]
        case_file = self.directory / CASE_FILE
        linked = Path(os.path.relpath(case_file, report_dir)) if case_file.is_file() else None
        return RunRecord(
            name=self.name, case=self.case, method=self.method, friction=self.friction,
            status=self.status, message=self.message, rows=list(self.rows),
            wall_time_s=self.wall_time_s, figures=figs, config=self.config, phi=self.phi,
            case_file=linked,
        )  # fmt: skip


def with_reference(
    result: SimulationResult, reference: JointReference, f_Id: np.ndarray
) -> SimulationResult:
    """``result`` with the reference signals of its samples (see :data:`REFERENCE_UNITS`).

    ``internal_force`` is ``f_Id`` (6m,) tiled over the samples.
    """
    K = result.n_samples
    ref = {
        "target_position": reference.target_position[:K],
        "target_quaternion": reference.target_quaternion[:K],
        "q": reference.q[:K],
        "qd": reference.qd[:K],
        "internal_force": np.tile(np.asarray(f_Id, dtype=float), (K, 1)),
    }
    ref = {k: np.array(v, dtype=np.float64) for k, v in ref.items()}
    units = {**result.units, **{f"reference/{k}": u for k, u in REFERENCE_UNITS.items()}}
    return dataclasses.replace(result, reference={**result.reference, **ref}, units=units)


def _check_free(run_dir: Path) -> None:
    if run_dir.is_dir() and any(run_dir.iterdir()):
        raise FileExistsError(
            f"{run_dir} already exists and is not empty; pass overwrite=True (command line: "
            "--force) to replace it"
        )
    if os.path.lexists(run_dir) and not run_dir.is_dir():
        raise FileExistsError(f"{run_dir} exists and is not a folder")


def run_case(
    case: Case,
    out_dir: str | os.PathLike[str],
    *,
    duration: float | None = None,
    overwrite: bool = False,
    progress: Callable[[float], None] | None = None,
) -> RunOutcome:
    """Simulate ``case`` and write its run folder ``out_dir/<case.name>/``.

    A run that diverges keeps its partial result (status "diverged", metrics over the
    samples it has). Figures that cannot be drawn do not lose the run: the message says so.

    Parameters
    ----------
    case : Case
    out_dir : path-like
        Parent of the run folder (created if missing).
    duration : float, optional
        Override the case's ``run.duration_s`` [s].
    overwrite : bool, default False
        Replace files of a previous run; otherwise a non-empty run folder is refused.
    progress : callable, optional
        Called with the fraction of the simulation done.

    Raises
    ------
    FileExistsError
        If the run folder exists, is not empty and ``overwrite`` is False.
    ValueError
        If the case cannot be built (bad controller keys, bad duration).
    """
    run_dir = Path(out_dir) / case.name
    if not overwrite:
        _check_free(run_dir)
    t0 = time.perf_counter()
    plant, controller, reference, _, kwargs = case.build(duration)
    try:
        result = simulate(plant, controller, progress=progress, **kwargs)
    except SimulationDiverged as exc:
        result = exc.result
    result = with_reference(result, reference, case.f_Id)
    result.meta = {**result.meta, "case": case.name, "case_code": case.code}
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / CASE_FILE).write_text(case.dumps(), encoding="utf-8")
    result.save(run_dir / RESULT_FILE, overwrite=overwrite)
    rows = metrics.metrics_rows(result, case=case.code, method=case.method, friction=case.friction)
    metrics.write_metrics_csv(rows, run_dir / METRICS_FILE, overwrite=overwrite)
    message = result.message
    try:
        figs = figures.run_figures(result, run_dir, title=case.name, overwrite=overwrite)
    except Exception as exc:  # a figure must not lose the run; the message records it
        figs = []
        message = "; ".join(filter(None, [message, f"figures failed: {exc!r}"]))
    return RunOutcome(
        name=case.name, case=case.code, method=case.method, friction=case.friction,
        status=result.status, message=message, rows=rows,
        wall_time_s=float(result.meta.get("wall_time_s", math.nan)),
        total_time_s=time.perf_counter() - t0, directory=run_dir, figures=list(figs),
        config=result.config, phi=case.phi,
    )  # fmt: skip


def write_failure(
    case: Case, out_dir: str | os.PathLike[str], exc: BaseException, total_time_s: float
) -> RunOutcome:
    """Record a run that raised ``exc``: ``case.toml`` and ``error.txt`` in its folder."""
    run_dir = Path(out_dir) / case.name
    message = f"{type(exc).__name__}: {exc}"
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / CASE_FILE).write_text(case.dumps(), encoding="utf-8")
        tb = "".join(traceback.format_exception(exc))
        (run_dir / ERROR_FILE).write_text(f"{message}\n\n{tb}", encoding="utf-8")
    except OSError as err:
        message += f" (and the error could not be written: {err})"
    return RunOutcome(
        name=case.name, case=case.code, method=case.method, friction=case.friction,
        status="failed", message=message, rows=[], wall_time_s=math.nan,
        total_time_s=total_time_s, directory=run_dir, figures=[], config=case.dumps(),
        phi=case.phi,
    )  # fmt: skip


def _read_rows(path: Path) -> list[dict[str, Any]]:
    with path.open(encoding="utf-8", newline="") as fh:
        rows: list[dict[str, Any]] = list(csv.DictReader(fh))
    for row in rows:
        for axis in metrics.METRIC_COLUMNS[4:]:
            row[axis] = float(row[axis])
    return rows


_FIGURE_ORDER = ("torques", "internal_force", "internal_force_error", "pose_errors")


def _figure_order(path: Path) -> tuple[int, str]:
    """Run figures in the order ``run_figures`` writes them (others after, by name)."""
    kinds = [i for i, k in enumerate(_FIGURE_ORDER) if path.stem.endswith(f"_{k}")]
    return (max(kinds) if kinds else len(_FIGURE_ORDER), path.name)


def read_outcome(run_dir: str | os.PathLike[str]) -> RunOutcome | None:
    """The outcome of a finished run folder, rebuilt from its files (None if it holds no run).

    Metrics come from ``metrics.csv`` if present, else are recomputed from ``result.h5``;
    ``wall_time_s`` is the simulation time stored in the result, ``total_time_s`` NaN.
    """
    run_dir = Path(run_dir)
    h5, err = run_dir / RESULT_FILE, run_dir / ERROR_FILE
    if h5.is_file():
        result = SimulationResult.load(h5)
        config = result.config
        case = result.config_dict().get("case", {})
    elif err.is_file() and (run_dir / CASE_FILE).is_file():
        result = None
        config = (run_dir / CASE_FILE).read_text(encoding="utf-8")
        case = tomllib.loads(config)
    else:
        return None
    paper = case.get("paper", {})
    code = case.get("code") or case_code(
        paper.get("case", run_dir.name), case.get("reference", {}).get("plan_on", "plant")
    )
    method, friction = paper.get("method", "?"), paper.get("friction", "?")
    phi = case.get("controller", {}).get("gains", {}).get("Phi")
    phi = float(phi) if isinstance(phi, (int, float)) else None
    name = str(case.get("name", run_dir.name))
    if result is None:
        message = err.read_text(encoding="utf-8").splitlines()[0]
        return RunOutcome(name, code, method, friction, "failed", message, [], math.nan,
                          math.nan, run_dir, [], config, phi)  # fmt: skip
    csv_path = run_dir / METRICS_FILE
    if csv_path.is_file():
        rows = _read_rows(csv_path)
    else:
        rows = metrics.metrics_rows(result, case=code, method=method, friction=friction)
    return RunOutcome(
        name=name, case=code, method=method, friction=friction, status=result.status,
        message=result.message, rows=rows,
        wall_time_s=float(result.meta.get("wall_time_s", math.nan)), total_time_s=math.nan,
        directory=run_dir, figures=sorted(run_dir.glob("*.png"), key=_figure_order), config=config,
        phi=phi,
    )  # fmt: skip


def move_aside(path: str | os.PathLike[str]) -> Path | None:
    """Rename an existing ``path`` to ``<path>.old-<YYYYmmdd-HHMMSS>`` (never deletes data).

    An empty folder is simply removed. Returns the new name, or None if nothing was moved.
    """
    path = Path(path)
    if not os.path.lexists(path):
        return None
    if path.is_dir() and not path.is_symlink() and not any(path.iterdir()):
        path.rmdir()
        return None
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    target = path.with_name(f"{path.name}.old-{stamp}")
    i = 1
    while os.path.lexists(target):
        target = path.with_name(f"{path.name}.old-{stamp}-{i}")
        i += 1
    os.rename(path, target)
    return target

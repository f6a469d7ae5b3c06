"""Run one case into its folder: ``result.h5`` (with the reference), ``metrics.csv``, figures.

A run folder ``<out_dir>/<run name>/`` (the case's name, or for an edited copy of a
registered case its file's name or ``<name>-modified``, see ``Case.run_name``) is complete
or absent (:mod:`.runfolder`) and holds

``result.h5``
    The :class:`~spacecoop.sim.result.SimulationResult`, partial if the run diverged, with
    ``reference/{target_position, target_quaternion, q, qd, internal_force}``. Its
    ``config`` attribute is ``case.toml``'s text.
``metrics.csv``
    The two Eq. 51 rows of :func:`~spacecoop.experiments.analysis.metrics.metrics_rows`.
``*.png``
    :func:`~spacecoop.experiments.viz.figures.run_figures`.
``case.toml``
    The case as run (duration included, custom systems embedded): ``spacecoop run
    <folder>/case.toml`` repeats the run bit for bit.
``complete.toml``
    The completion record, written last (status, versions, wall times, host, files).
``error.txt``
    Only if the run failed with an error (first line: the message; then the traceback).
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import time
import tomllib
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ...control import JointPD
from ...planning import JointReference, ReferencePlan
from ...sim.loop import SimulationDiverged, simulate
from ...sim.plant import Plant
from ...sim.recorder import ResultWriter
from ...sim.result import SimulationResult
from ..analysis import metrics
from ..cases import Case, modified_from_paper
from ..paper.report import RunRecord
from ..viz import figures
from .budget import check_budget
from .runfolder import Transaction, config_sha256, move_aside, read_record

Built = tuple[Any, Any, Any, Any, dict[str, Any]]

__all__ = [
    "F_ID_LOG",
    "REFERENCE_DOCS",
    "REFERENCE_UNITS",
    "RunOutcome",
    "force_reference",
    "move_aside",
    "read_outcome",
    "run_case",
    "warm_up",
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
#: What each reference signal of a result file holds (the documentation site's result-file
#: reference is generated from it and :data:`REFERENCE_UNITS`).
REFERENCE_DOCS = {
    "target_position": "the planned target position (Eq. 50 from the start pose)",
    "target_quaternion": "the planned target attitude (w, x, y, z)",
    "q": "the planned joint angles (Eq. 8-9)",
    "qd": "the planned joint rates",
    "internal_force": "the internal-force reference of each sample: f_Id repeated, or with "
    "frame = 'target' the turned reference the controller used (its log controller/f_Id); "
    "metrics, windows and figures measure the error against it",
}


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
        """The report's :class:`~spacecoop.experiments.paper.report.RunRecord`, figure paths
        relative to ``report_dir``."""
        figs: list[str | Path] = [Path(os.path.relpath(p, report_dir)) for p in self.figures]
        case_file = self.directory / CASE_FILE
        linked = Path(os.path.relpath(case_file, report_dir)) if case_file.is_file() else None
        return RunRecord(
            name=self.name, case=self.case, method=self.method, friction=self.friction,
            status=self.status, message=self.message, rows=list(self.rows),
            wall_time_s=self.wall_time_s, figures=figs, config=self.config, phi=self.phi,
            case_file=linked, modified=modified_from_paper(self.config),
        )  # fmt: skip


_REFERENCE_PATHS = {f"reference/{k}": u for k, u in REFERENCE_UNITS.items()}


#: The controller log that holds the internal-force reference used at each sample when it
#: turns with the target (``controller.internal_force.frame = "target"``).
F_ID_LOG = "f_Id"


def _signals(reference: JointReference, f: np.ndarray | None, K: int) -> dict[str, Any]:
    """The first ``K`` rows of the stored reference signals, views of ``reference``
    (``internal_force`` only with ``f``)."""
    rows = {
        "target_position": reference.target_position[:K],
        "target_quaternion": reference.target_quaternion[:K],
        "q": reference.q[:K],
        "qd": reference.qd[:K],
    }
    if f is not None:
        rows["internal_force"] = np.broadcast_to(f, (K, f.size))
    return rows


@dataclasses.dataclass(frozen=True)
class PlanSignals:
    """The reference signals of a run whose reference is planned window by window
    (:class:`~spacecoop.planning.ReferencePlan`), made block by block for the
    :class:`~spacecoop.sim.recorder.ResultWriter` (a
    :class:`~spacecoop.sim.recorder.ReferenceRows`)."""

    plan: ReferencePlan
    f_Id: np.ndarray | None

    @property
    def shapes(self) -> dict[str, tuple[int, ...]]:
        n = self.plan.rows(0, 1).q.shape[1]
        shapes: dict[str, tuple[int, ...]] = {
            "target_position": (3,),
            "target_quaternion": (4,),
            "q": (n,),
            "qd": (n,),
        }
        if self.f_Id is not None:
            shapes["internal_force"] = (self.f_Id.size,)
        return shapes

    def rows(self, k0: int, k: int) -> dict[str, Any]:
        return _signals(self.plan.rows(k0, k), self.f_Id, k)


def reference_signals(
    reference: JointReference | ReferencePlan, f_Id: np.ndarray | None, K: int
) -> dict[str, Any] | PlanSignals:
    """The reference signals stored with a run of ``K`` samples (:data:`REFERENCE_UNITS`):
    views of ``reference``, or for a plan the :class:`PlanSignals` that make them block by
    block; ``internal_force`` is ``f_Id`` (6m,) broadcast over the samples (left out with
    ``f_Id = None``: a target-frame run stores the reference its controller logged)."""
    f = None if f_Id is None else np.asarray(f_Id, dtype=np.float64)
    if isinstance(reference, ReferencePlan):
        return PlanSignals(reference, f)
    return _signals(reference, f, K)


def force_reference(case: Case, result: SimulationResult) -> np.ndarray:
    """The internal-force reference of ``result``'s samples for ``case``: ``case.f_Id``
    (6m,) in the inertial frame, or the reference the controller used at each sample (K, 6m)
    (its log :data:`F_ID_LOG`) when it turns with the target."""
    if case.f_Id_frame != "target":
        return case.f_Id
    if F_ID_LOG not in result.controller:
        raise ValueError(
            f"{case.source}: controller.internal_force.frame = 'target' but the run did not "
            f"log the reference it used (controller/{F_ID_LOG}); run it compiled"
        )
    return result.controller[F_ID_LOG]


def with_reference(
    result: SimulationResult, reference: JointReference, f_Id: np.ndarray
) -> SimulationResult:
    """``result`` with the reference signals of its samples (see :data:`REFERENCE_UNITS`).

    ``internal_force`` is ``f_Id``: (6m,) tiled over the samples, or (K, 6m) per sample
    (:func:`force_reference`).
    """
    K = result.n_samples
    f = np.asarray(f_Id, dtype=float)
    ref = {
        "target_position": reference.target_position[:K],
        "target_quaternion": reference.target_quaternion[:K],
        "q": reference.q[:K],
        "qd": reference.qd[:K],
        "internal_force": np.tile(f, (K, 1)) if f.ndim == 1 else f[:K],
    }
    ref = {k: np.array(v, dtype=np.float64) for k, v in ref.items()}
    units = {**result.units, **{f"reference/{k}": u for k, u in REFERENCE_UNITS.items()}}
    return dataclasses.replace(result, reference={**result.reference, **ref}, units=units)


def simulate_case(
    case: Case,
    duration: float | None = None,
    *,
    built: Built | None = None,
) -> SimulationResult:
    """Run ``case`` in memory (no files) and return its result with the reference signals.

    ``built`` is what :meth:`Case.build` returned, for a caller that adjusts it first (a
    study's initial-state error); by default the case is built for ``duration``. A run that
    diverges is returned as its partial result (``status = "diverged"``), not raised.

    Parameters
    ----------
    case : Case
        A loaded case (:func:`~spacecoop.experiments.cases.load_case`).
    duration : float, optional
        Simulated time [s] instead of the case's ``run.duration_s``.
    built : tuple, optional
        What :meth:`Case.build` returned.
    """
    plant, controller, reference, _, kwargs = built or case.build(duration)
    try:
        result = simulate(plant, controller, **kwargs)
    except SimulationDiverged as exc:
        result = exc.result
    if isinstance(reference, ReferencePlan):
        reference = reference.whole()
    return with_reference(result, reference, force_reference(case, result))


def warm_up(plant: Plant, dt: float) -> float:
    """Compile the run kernels (or load them from the disk cache) with three control periods
    of a zero-gain joint PD on ``plant``, so that a run's reported simulation time excludes
    compilation. Returns the wall time taken [s].

    Parameters
    ----------
    plant : Plant
        The plant to compile for.
    dt : float
        Control period [s].
    """
    t0 = time.perf_counter()
    simulate(plant, JointPD(kp=0.0, kd=0.0), duration=3 * dt, dt_control=dt)
    return time.perf_counter() - t0


def _check_free(run_dir: Path) -> None:
    if os.path.lexists(run_dir) and not run_dir.is_dir():
        raise FileExistsError(f"{run_dir} exists and is not a folder")
    if run_dir.is_dir() and any(run_dir.iterdir()):
        raise FileExistsError(
            f"{run_dir} already exists and is not empty; pass overwrite=True to move it aside "
            "and run again"
        )


def run_case(
    case: Case,
    out_dir: str | os.PathLike[str],
    *,
    duration: float | None = None,
    overwrite: bool = False,
    progress: Callable[[float], None] | None = None,
    built: Built | None = None,
) -> RunOutcome:
    """Simulate ``case`` and write its run folder ``out_dir/<case.run_name>/``.

    The folder is written as a :class:`~spacecoop.experiments.run.runfolder.Transaction`: it
    appears only when the result, metrics, figures and the completion record are all
    written. A run that diverges keeps its partial result (status "diverged", metrics over
    the samples it has). Figures that cannot be drawn (other than for a write error) do not
    lose the run: the message says so.

    Parameters
    ----------
    case : Case
    out_dir : path-like
        Parent of the run folder (created if missing).
    duration : float, optional
        Override the case's ``run.duration_s`` [s].
    overwrite : bool, default False
        Move an existing run folder aside (``<name>.old-<time>``) when the new one is
        complete; otherwise a non-empty run folder is refused before any work.
    progress : callable, optional
        Called with the fraction of the simulation done.
    built : tuple, optional
        ``case.build(duration)`` if the caller already built it (to validate before a
        progress display starts).

    Raises
    ------
    FileExistsError
        If the run folder exists, is not empty and ``overwrite`` is False.
    ValueError
        If the case cannot be built (bad controller keys, bad duration).
    RunFolderError
        If the run folder cannot be written (disk full, permissions): nothing is left
        under its name.
    """
    run_dir = Path(out_dir) / case.run_name
    if not overwrite:
        _check_free(run_dir)
    if built is None:
        check_budget(case, duration, out_dir)
    t0 = time.perf_counter()
    plant, controller, reference, _, kwargs = built or case.build(duration, stream=True)
    text = case.dumps(duration)
    warm_up(plant, kwargs["dt_control"])
    with Transaction(run_dir, replace=overwrite) as tx:
        law_record = write_case(case, tx.path, text)
        n, m = plant.model.n_joints, plant.model.n_arms
        K = int(round(kwargs["duration"] / kwargs["dt_control"]))
        logged: dict[str, str] = {}
        f_Id: np.ndarray | None = case.f_Id
        if case.f_Id_frame == "target":  # the reference the controller turned, per sample
            logged, f_Id = {"internal_force": F_ID_LOG}, None
        signals = reference_signals(reference, f_Id, K)
        every = case.run["record_every"]
        # the metrics see every sample as it is made, whatever the file keeps
        sums = metrics.PoseErrorSums()
        with ResultWriter(tx.path / RESULT_FILE, n, m, reference=signals,
                          units=_REFERENCE_PATHS, logged_reference=logged,
                          compression=case.run["compression"], record_every=every,
                          observe=sums.observe) as writer:  # fmt: skip
            try:
                end = simulate(plant, controller, progress=progress, sink=writer, **kwargs)
            except SimulationDiverged as exc:
                end = exc.result
            meta = {
                **end.meta, "case": case.run_name, "case_code": case.code,
                "source": str(case.source.resolve()), "resolved_config": end.config,
            }  # fmt: skip
            writer.finish(config=text, status=end.status, message=end.message, meta=meta)
            samples = writer.samples
        # figures from a decimated read: the memory does not grow with the duration
        h5 = tx.path / RESULT_FILE
        rows = sums.rows(case=case.code, method=case.method, friction=case.friction)
        metrics.write_metrics_csv(rows, tx.path / METRICS_FILE)
        message = end.message
        try:
            view = SimulationResult.load(h5, max_samples=figures.FIGURE_SAMPLES)
            figs = figures.run_figures(view, tx.path, title=case.run_name)
        except OSError:
            raise
        except Exception as exc:  # a figure must not lose the run; the message records it
            figs = []
            message = "; ".join(filter(None, [message, f"figures failed: {exc!r}"]))
        wall = float(end.meta.get("wall_time_s", math.nan))
        total = time.perf_counter() - t0
        tx.commit({
            "status": end.status, "message": message, "case": case.run_name,
            "code": case.code, "registered": case.registered, "source": str(case.source),
            "config_sha256": config_sha256(text), "samples": samples, "record_every": every,
            "simulation_time_s": wall, "total_time_s": total, **law_record,
        })  # fmt: skip
    return RunOutcome(
        name=case.run_name, case=case.code, method=case.method, friction=case.friction,
        status=end.status, message=message, rows=rows, wall_time_s=wall, total_time_s=total,
        directory=run_dir, figures=[run_dir / p.name for p in figs], config=text, phi=case.phi,
    )  # fmt: skip


def write_case(case: Case, folder: Path, text: str) -> dict[str, str]:
    """``case.toml`` (``text``) and the copy of a law file into a run's ``folder``; returns
    what the completion record says of the law: its file and SHA-256 (none for a built-in
    law), so that the saved case re-runs after the original file changed or was deleted."""
    (folder / CASE_FILE).write_text(text, encoding="utf-8")
    for rel, body in case.law_files().items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(body, encoding="utf-8")
    src = case.law.source
    if src is None:
        return {}
    return {"law_file": next(iter(case.law_files())), "law_sha256": src.sha256,
            "law_origin": src.origin}  # fmt: skip


def write_failure(
    case: Case,
    out_dir: str | os.PathLike[str],
    exc: BaseException,
    total_time_s: float,
    duration: float | None = None,
) -> RunOutcome:
    """Record a run that raised ``exc``: a complete run folder of status "failed" holding
    ``case.toml`` and ``error.txt`` (an existing folder is moved aside)."""
    run_dir = Path(out_dir) / case.run_name
    message = f"{type(exc).__name__}: {exc}"
    try:
        text = case.dumps(duration)
    except ValueError:
        text = case.dumps()
    try:
        with Transaction(run_dir, replace=True) as tx:
            law_record = write_case(case, tx.path, text)
            tb = "".join(traceback.format_exception(exc))
            (tx.path / ERROR_FILE).write_text(f"{message}\n\n{tb}", encoding="utf-8")
            tx.commit({"status": "failed", "message": message, "case": case.run_name,
                       "code": case.code, "registered": case.registered,
                       "source": str(case.source), "config_sha256": config_sha256(text),
                       "total_time_s": total_time_s, **law_record})  # fmt: skip
    except OSError as err:
        message += f" (and the error could not be written: {err})"
    return RunOutcome(
        name=case.run_name, case=case.code, method=case.method, friction=case.friction,
        status="failed", message=message, rows=[], wall_time_s=math.nan,
        total_time_s=total_time_s, directory=run_dir, figures=[], config=text, phi=case.phi,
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
    """The outcome of a complete run folder, rebuilt from its files; None if the folder
    holds no complete run (no completion record: an interrupted or older run).

    Metrics come from ``metrics.csv``; ``wall_time_s`` and ``total_time_s`` from the
    completion record.
    """
    run_dir = Path(run_dir)
    record = read_record(run_dir)
    if record is None or not (run_dir / CASE_FILE).is_file():
        return None
    config = (run_dir / CASE_FILE).read_text(encoding="utf-8")
    case = tomllib.loads(config)
    paper = case.get("paper", {})
    method, friction = str(paper.get("method", "?")), str(paper.get("friction", "?"))
    phi = case.get("controller", {}).get("gains", {}).get("Phi")
    phi = float(phi) if isinstance(phi, (int, float)) else None
    status = str(record.get("status", "failed"))
    rows = [] if status == "failed" else _read_rows(run_dir / METRICS_FILE)
    return RunOutcome(
        name=str(record.get("case", run_dir.name)), case=str(record.get("code", run_dir.name)),
        method=method, friction=friction, status=status, message=str(record.get("message", "")),
        rows=rows, wall_time_s=float(record.get("simulation_time_s", math.nan)),
        total_time_s=float(record.get("total_time_s", math.nan)), directory=run_dir,
        figures=sorted(run_dir.glob("*.png"), key=_figure_order), config=config, phi=phi,
    )  # fmt: skip

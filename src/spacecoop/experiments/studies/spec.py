"""Studies: many runs of registered cases, over a grid of case keys or Monte Carlo samples.

A study file (TOML; registered ones in ``spacecoop/experiments/studies/registered/``, or any path)::

    name = "delay"
    description = "TDE delay 1..8 ms, three methods"
    seed = 0                       # Monte Carlo seed (and the seed column of a grid)
    duration_s = 10.0              # optional: every run's duration instead of the case's

    [methods]                      # label = registered case name or case .toml path
    afismc = "C3-afismc-linear"
    ismc_sat = "C3-ismc_sat-linear"

    [set]                          # optional: the same changes to every method's case
    "reference.plan_on" = "controller"

    [grid]                         # every combination of the axes is run for every method
    "controller.delay_steps" = [1, 2, 3, 4, 5, 6, 7, 8]
    [grid.width]                   # a named axis that sets different keys per method
    values = [0.005, 0.05, 0.5]
    keys = { ismc_sat = "controller.gains.Phi", afismc = { "controller.fuzzy.width" = 0.5 } }

    [monte_carlo]                  # instead of [grid]: samples of the plant
    samples = 1000
    mass = { spread = 0.2 }        # relative uniform +-20 %; mode, distribution optional
    friction = 0.2                 # shorthand for { spread = 0.2 }

    [report]
    heatmap = ["controller.delay_steps", "width"]   # grid axes of the heat maps
    metric = "rms_position"                         # the headline metric

A named axis's ``keys`` give per method one key, a list of keys, or a table key = factor
(the key is set to factor x value). A scalar grid value for a key whose case value is a
list (per-joint gains) is applied to every entry. Monte Carlo quantities are listed in
:data:`~spacecoop.experiments.studies.schema.MC_PARAMETERS`; each is drawn from
``(seed, index)`` alone (:mod:`.samples`), so every method sees the same samples and the
comparison between methods can be paired.

:func:`run_spec` runs one (method, index) to a row of metrics with no files
(:func:`run_metrics`); :mod:`.run` executes a study on Dask.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ...planning import JointReference, perturbed_start
from ...sim.plant import Plant
from ...sim.result import SimulationResult
from .._toml_checks import load_named
from ..analysis import metrics
from ..cases import Case, load_case, planned_reference
from ..paper.values import AXES
from ..run.runner import simulate_case
from .samples import sample_plant
from .schema import GridAxis, Perturbation, parse_study

__all__ = [
    "METRICS",
    "RunSpec",
    "Study",
    "key_row",
    "load_study",
    "plan_reference",
    "run_metrics",
    "run_spec",
    "study_names",
]

#: Metric columns of a row (besides ``mean_<axis>`` and ``rms_<axis>`` of Eq. 51).
METRICS = (
    "rms_position",
    "rms_attitude",
    "max_position",
    "max_attitude",
    "rms_force",
    "rms_moment",
    "chattering",
    "max_torque",
)
#: Quantities that change the plant's system (a reference planned on the plant then differs
#: from sample to sample).
_SYSTEM_PARAMETERS = {"mass", "com", "inertia", "grasp_offset"}


def _study_dir() -> Path:
    return Path(
        str(resources.files(__package__ or "spacecoop.experiments.studies").joinpath("registered"))
    )


def study_names() -> list[str]:
    """Names of the registered studies, sorted."""
    return sorted(p.stem for p in _study_dir().glob("*.toml"))


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of a study: what a worker needs besides the case and the shared reference.

    Attributes
    ----------
    study, method : str
        Study name and method label.
    seed, index : int
        Study seed; Monte Carlo sample or grid point (row-major over the axes).
    params : tuple of (str, value)
        The grid axis values of this point (the row's parameter columns).
    perturbations : tuple of Perturbation
        Monte Carlo quantities (empty for a grid).
    duration : float or None
        Run duration override [s].
    keep_dir : str or None
        Folder (as the worker sees it) for ``<method>/<index>.h5``; None keeps no file.
    """

    study: str
    method: str
    seed: int
    index: int
    params: tuple[tuple[str, Any], ...] = ()
    perturbations: tuple[Perturbation, ...] = ()
    duration: float | None = None
    keep_dir: str | None = None

    @property
    def key(self) -> tuple[int, int, str]:
        """``(seed, index, method)``, the row's key in ``runs.parquet``."""
        return (self.seed, self.index, self.method)


@dataclasses.dataclass(frozen=True, eq=False)
class Study:
    """A validated study file (see the module docstring).

    Attributes
    ----------
    name, description : str
    seed : int
    duration : float or None
    source : Path
    text : str
        The study file as written (stored with the results; a resume must match it).
    methods : mapping of str to Case
        Each method's case with ``[set]`` applied.
    grid : tuple of GridAxis
    samples : int
        Monte Carlo samples (0 for a grid).
    perturbations : tuple of Perturbation
    heatmap : (str, str) or None
    metric : str
        The report's headline metric.
    """

    name: str
    description: str
    seed: int
    duration: float | None
    source: Path
    text: str
    methods: Mapping[str, Case]
    grid: tuple[GridAxis, ...]
    samples: int
    perturbations: tuple[Perturbation, ...]
    heatmap: tuple[str, str] | None
    metric: str

    @property
    def kind(self) -> str:
        """ "grid", "monte_carlo" or "single" (one run per method)."""
        return "grid" if self.grid else "monte_carlo" if self.samples else "single"

    @property
    def n_points(self) -> int:
        """Runs per method."""
        return self.samples if self.samples else math.prod(len(a.values) for a in self.grid)

    def point(self, index: int) -> dict[str, Any]:
        """Grid axis values of point ``index`` (row-major over the axes in file order)."""
        if not self.grid:
            return {}
        where = np.unravel_index(index, tuple(len(a.values) for a in self.grid))
        return {a.name: a.values[int(i)] for a, i in zip(self.grid, where, strict=True)}

    def case_for(self, method: str, index: int) -> Case:
        """The case run for ``method`` at grid point ``index`` (the method's case for a
        Monte Carlo study)."""
        case = self.methods[method]
        if not self.grid:
            return case
        changes: dict[str, Any] = {}
        point = self.point(index)
        for axis in self.grid:
            for key, factor in axis.keys[method]:
                changes[key] = _broadcast(case, key, _scaled(point[axis.name], factor))
        return case.derive(changes)

    def specs(self, keep_dir: str | None = None) -> list[RunSpec]:
        """Every run, sample by sample and within a sample method by method: the order they
        are submitted in, so that a study stopped half-way holds paired samples."""
        out = []
        for i in range(self.n_points):
            params = tuple(self.point(i).items())
            for method in self.methods:
                out.append(
                    RunSpec(
                        self.name,
                        method,
                        self.seed,
                        i,
                        params,
                        self.perturbations,
                        self.duration,
                        keep_dir,
                    )
                )
        return out

    def shares_reference(self, method: str) -> bool:
        """Whether one reference serves every run of ``method`` (False: each Monte Carlo
        sample plans on its own perturbed plant)."""
        case = self.methods[method]
        perturbed = any(p.name in _SYSTEM_PARAMETERS for p in self.perturbations)
        return not (case.reference["plan_on"] == "plant" and perturbed)


def _lookup(case: Case, dotted: str) -> Any:
    node: Any = case.to_dict()
    for part in dotted.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def _scaled(value: Any, factor: float) -> Any:
    return value if factor == 1.0 else factor * value


def _broadcast(case: Case, key: str, value: Any) -> Any:
    current = _lookup(case, key)
    if isinstance(current, list) and not isinstance(value, list):
        return [value] * len(current)
    return value


def load_study(name_or_path: str | os.PathLike[str]) -> Study:
    """Load and validate a study by registered name or from a ``.toml`` file.

    Every method's case is loaded, the ``[set]`` changes and every grid value are applied
    once, and the first Monte Carlo sample is drawn, so that a bad key or value fails here
    (naming the study file and the key) rather than in a worker.

    Parameters
    ----------
    name_or_path : str or path-like
        A registered study's name or a study .toml file.

    Raises
    ------
    ValueError
        Unknown study name, invalid TOML, bad keys or values.
    FileNotFoundError
        A path that does not exist.
    """
    path, text, data = load_named(
        name_or_path, study_names, _study_dir(), ("study", "registered studies")
    )
    src = str(path)
    f = parse_study(data, src)
    methods: dict[str, Case] = {}
    for label, ref in f["methods"].items():
        case_ref = ref if ref.endswith(".toml") and not Path(ref).is_absolute() else None
        target = path.parent / case_ref if case_ref else ref
        try:
            case = load_case(target)
            if f["fixed"]:
                case = case.derive(f["fixed"])
            if f["duration"] is not None:
                case.check_duration(f["duration"])
        except (ValueError, FileNotFoundError) as exc:
            raise ValueError(f"{src}: methods.{label} = {ref!r}: {exc}") from None
        methods[label] = case
    study = Study(
        name=f["name"],
        description=f["description"],
        seed=f["seed"],
        duration=f["duration"],
        source=path,
        text=text,
        methods=methods,
        grid=f["grid"],
        samples=f["samples"],
        perturbations=f["perturbations"],
        heatmap=f["heatmap"],
        metric=f["metric"],
    )
    _check(study, src)
    return study


def _check(study: Study, src: str) -> None:
    for label, case in study.methods.items():
        for axis in study.grid:
            for value in axis.values:
                for key, factor in axis.keys[label]:
                    try:
                        case.derive({key: _broadcast(case, key, _scaled(value, factor))})
                    except ValueError as exc:
                        raise ValueError(
                            f"{src}: grid {axis.name} = {value!r} (case key "
                            f"{key!r} of methods.{label}): {exc}"
                        ) from None
        if study.perturbations:
            try:
                sample_plant(
                    case.plant_system,
                    case.friction_model(),
                    case.disturbance_model(),
                    study.perturbations,
                    study.seed,
                    0,
                )
            except ValueError as exc:
                raise ValueError(f"{src}: methods.{label}: {exc}") from None
    if study.metric not in METRICS and study.metric.split("_", 1)[-1] not in AXES:
        raise ValueError(
            f"{src}: report.metric must be one of {', '.join(METRICS)} or "
            f"rms_<axis>/mean_<axis>; got {study.metric!r}"
        )


def plan_reference(case: Case, duration: float | None) -> JointReference:
    """The reference of ``case`` planned on its planning system (shared by a study's runs).

    Parameters
    ----------
    case : Case
        One method's case.
    duration : float, optional
        Simulated time [s]; default the case's.
    """
    run = case.run
    d = run["duration_s"] if duration is None else case.check_duration(duration)
    n = int(round(d / run["control_period_s"]))
    return planned_reference(case.planning_system(), n, run["control_period_s"], case.trajectory)


def run_metrics(result: SimulationResult, f_Id: np.ndarray) -> dict[str, float]:
    """Metrics of one run with its reference (NaN for a run with no sample).

    ``mean_<axis>`` and ``rms_<axis>`` are Eq. 51a-b per pose axis; ``rms_position`` and
    ``rms_attitude`` the RMS of the position [m] and rotation-vector [rad] error norms,
    ``max_*`` their largest values; ``rms_force`` [N] and ``rms_moment`` [N m] the RMS of
    the internal force error components (all arms); ``chattering`` the mean over joints of
    :func:`~spacecoop.experiments.analysis.metrics.chattering_index` [N m per step]; ``max_torque``
    the largest joint torque [N m].

    Parameters
    ----------
    result : SimulationResult
        The run, with its reference signals.
    f_Id : ndarray, shape (6m,)
        The internal-force reference.
    """
    K = result.n_samples
    out: dict[str, float] = {}
    if K == 0:
        out.update({f"{s}_{a}": math.nan for s in ("mean", "rms") for a in AXES})
        out.update(dict.fromkeys(METRICS, math.nan))
        return out
    e = metrics.pose_errors(result)
    stats = metrics.summary(e)
    for s in ("mean", "rms"):
        out.update({f"{s}_{a}": float(v) for a, v in zip(AXES, stats[s], strict=True)})
    pos, att = np.linalg.norm(e[:, :3], axis=1), np.linalg.norm(e[:, 3:], axis=1)
    fe = metrics.internal_force_errors(result, f_Id)["error"].reshape(K, -1, 6)
    chat = metrics.chattering_index(result.tau)
    out.update(
        rms_position=float(np.sqrt(np.mean(pos**2))),
        rms_attitude=float(np.sqrt(np.mean(att**2))),
        max_position=float(pos.max()),
        max_attitude=float(att.max()),
        rms_force=float(np.sqrt(np.mean(fe[:, :, :3] ** 2))),
        rms_moment=float(np.sqrt(np.mean(fe[:, :, 3:] ** 2))),
        chattering=float(np.mean(chat)) if K > 1 else math.nan,
        max_torque=float(np.max(np.abs(result.tau))),
    )
    return out


def key_row(spec: RunSpec, case: Case) -> dict[str, Any]:
    """The columns of a row that do not depend on how the run went: keys and parameters.

    Parameters
    ----------
    spec : RunSpec
        The run.
    case : Case
        Its case, as resolved for the run.
    """
    row: dict[str, Any] = {"study": spec.study, "method": spec.method, "seed": spec.seed,
                           "index": spec.index, "case": case.name}  # fmt: skip
    row.update(dict(spec.params))
    return row


def run_spec(spec: RunSpec, case: Case, reference: JointReference | None = None) -> dict[str, Any]:
    """Run one study run to its row: keys, parameters, status, message and metrics.

    Any error becomes a row with status "failed" and the message; a run that diverges keeps
    status "diverged" with the metrics of the samples it has. Nothing is written unless
    ``spec.keep_dir`` is set.

    Parameters
    ----------
    spec : RunSpec
        The run.
    case : Case
        Its case, as resolved for the run.
    reference : JointReference, optional
        The reference planned once for the study; default planned here.
    """
    t0 = time.perf_counter()
    row = key_row(spec, case)
    status, message = "failed", ""
    values: dict[str, Any] = {}
    try:
        plant, rate = None, None
        if spec.perturbations:
            s = sample_plant(
                case.plant_system,
                case.friction_model(),
                case.disturbance_model(),
                spec.perturbations,
                spec.seed,
                spec.index,
            )
            row.update(s.params)
            plant, rate = (
                Plant(s.system, friction=s.friction, disturbance=s.disturbance),
                s.rate_error,
            )
        built = case.build(spec.duration, plant=plant, reference=reference)
        plant, _, _, x0, kwargs = built
        if rate is not None and np.any(rate):
            kwargs["x0"] = perturbed_start(plant.model, x0, rate)
        result = simulate_case(case, built=built)
        status, message = result.status, result.message
        values = run_metrics(result, result.reference["internal_force"])
        values["samples"] = result.n_samples
        values["sim_time_s"] = float(result.meta.get("wall_time_s", math.nan))
        if spec.keep_dir is not None:
            result.meta = {
                **result.meta,
                "study": spec.study,
                "method": spec.method,
                "seed": spec.seed,
                "index": spec.index,
            }
            folder = Path(spec.keep_dir) / spec.method
            folder.mkdir(parents=True, exist_ok=True)
            # a rerun (resume, retried worker) writes the same deterministic result
            result.save(folder / f"{spec.index:06d}.h5", overwrite=True)
    except Exception as exc:  # one run's failure is a row, never the study's end
        status, message = "failed", f"{type(exc).__name__}: {exc}"
    row.update(status=status, message=message)
    row.update(values)
    row["run_time_s"] = time.perf_counter() - t0
    return row

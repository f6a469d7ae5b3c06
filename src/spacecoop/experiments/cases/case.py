"""Experiment cases: one validated TOML file per simulation run (data, not scripts).

Registered cases live in ``spacecoop/experiments/cases/<group>/<name>.toml`` (a user may copy one,
edit it and run it by path). Tables and keys, defaults in brackets::

    name, description [""]
    [paper]      case [name], method [controller.kind], friction [plant.friction]
    [plant]      system (preset or .toml relative to the case file), friction ["none"]:
                 none | linear (Eq. 52a) | stribeck (Eq. 52b), disturbance ["none"]: none | paper
    [controller] kind: a built-in law, "path/to/law.py:name" (a file of the user's own,
                 relative to the case file: the case runs that file's code) or an installed
                 law's entry point; model [plant.system]; and the law's own keys, declared by
                 the law (spacecoop.control.law.Law; ``spacecoop show <kind>`` lists them)
    [reference]  trajectory ["paper_helix"] (Eq. 50): paper_helix | figure_eight |
                 point_to_point | hold, frame ["inertial"]: inertial | base, the kind's own
                 keys (paper_helix: amplitude [0.1], omega [2.0], rate [0.01]; figure_eight:
                 amplitude [0.1], omega [1.0]; point_to_point: displacement [0 0 0], rotation
                 [0 0 0], duration_s; see spacecoop.planning.trajectories), plan_on
                 ["controller"]: plant | controller (the controller's model by default: what a
                 real robot can plan on)
    [run]        duration_s, control_period_s [0.001], integrator ["rk4"]: rk4 | heun,
                 integrator_step_s [control_period_s], record_every [1] (store every N-th
                 sample in result.h5; the metrics see every sample), compression ["lz4"]:
                 lz4 | gzip | none (see spacecoop.sim.result.COMPRESSIONS)

Every error names the file, the key, the expected form and the value given.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import numbers
import os
import re
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import tomli_w

from ... import __version__, planning
from ...control import Controller, Law, Values
from ...control.lawfile import RUN_LAW_DIR, LawSource
from ...dynamics import end_effector_poses
from ...dynamics.closed_chain import internal_part
from ...model.io import dumps_system, parse_toml, read_text
from ...model.presets import preset_names
from ...model.system import System
from ...planning.trajectories import Trajectory, describe, local_pose
from ...sim.forces import Friction, SinusoidalDisturbance
from ...sim.plant import Plant
from .schema import _NAME, FRICTIONS, _duration, parse_tables
from .schema import _SCHEMA as _SCHEMA  # re-exported: the tests read the schema
from .schema import DISTURBANCES as DISTURBANCES
from .schema import PLAN_ON as PLAN_ON
from .trajectory_schema import trajectory_of

__all__ = [
    "Case",
    "case_code",
    "case_names",
    "case_path",
    "load_case",
    "modified_from_paper",
    "planned_reference",
]


def _case_dir(group: str = "paper") -> Path:
    return Path(str(resources.files(__package__ or "spacecoop.experiments.cases"))) / GROUPS[group]


#: Groups of registered cases and their sub-folder of this package: the paper's runs, the
#: 300-s long-horizon runs, "beyond": spacecoop's own controllers on the paper's 10-s cases
#: (no paper row to compare with) and "robots": the shipped example robots (presets paper3,
#: ur5_pair, panda_pair) on the paper's helix. ``reproduce`` runs them all by default
#: (``--groups`` selects); :func:`spacecoop.experiments.analysis.windows.run_long` the long
#: ones alone.
GROUPS = {"paper": "paper", "long": "long", "beyond": "beyond", "robots": "robots"}
#: Environment variable naming more folders of group "beyond" (``os.pathsep``-separated):
#: case files outside the package that ``reproduce`` runs and reports beside the paper's
#: laws, e.g. ``make reproduce``'s ``examples/laws/cases`` (a law of the user's own). Set by
#: ``spacecoop reproduce --beyond DIR``; the processes it starts inherit it.
BEYOND_ENV = "SPACECOOP_BEYOND"


def _case_dirs(group: str) -> list[Path]:
    dirs = [_case_dir(group)]
    if group == "beyond":
        extra = os.environ.get(BEYOND_ENV, "")
        dirs += [Path(d).resolve() for d in extra.split(os.pathsep) if d]
    return dirs


def case_names(group: str = "paper") -> list[str]:
    """Names of the registered cases of ``group`` ("paper", "long", "beyond", "robots" or
    "all"), sorted.

    Parameters
    ----------
    group : str
        "paper", "long", "beyond" or "all".

    Returns
    -------
    list of str
    """
    if group == "all":
        return sorted(n for g in GROUPS for n in case_names(g))
    if group not in GROUPS:
        raise ValueError(f"group must be one of {', '.join(map(repr, [*GROUPS, 'all']))}; "
                         f"got {group!r}")  # fmt: skip
    return sorted({p.stem for d in _case_dirs(group) for p in d.glob("*.toml")})


def case_path(name: str) -> Path:
    """File of the registered case ``name``, any group (ValueError listing the names).

    Parameters
    ----------
    name : str
        A registered case name.
    """
    for group in GROUPS:
        for folder in _case_dirs(group):
            if (folder / f"{name}.toml").is_file():
                return folder / f"{name}.toml"
    raise ValueError(
        f"unknown case {name!r}; registered cases: {', '.join(case_names('all'))} "
        "(or give the path of a case .toml file)"
    )


def _freeze(value: Any) -> Any:
    if isinstance(value, Mapping):
        return MappingProxyType({k: _freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    return value


def _thaw(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _thaw(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_thaw(v) for v in value]
    return value


@dataclasses.dataclass(frozen=True, eq=False)
class Case:
    """One simulation run described by a case file (see the module docstring).

    Built by :func:`load_case`; the tables are read-only and fully resolved (defaults filled
    in). Pickles by value (re-validated on unpickling), so it can be sent to workers.

    Attributes
    ----------
    name, description : str
    paper, plant, controller, reference, run : mapping
        The file's tables.
    source : Path
        The case file; relative system paths are resolved against its folder.
    plant_system, controller_system : System
        The loaded ``plant.system`` and ``controller.model``.
    law : Law
        The law of ``controller.kind`` (its ``source`` is the code of a law file).
    values : Values
        The law's validated keys, from which the controller is built.
    """

    name: str
    description: str
    paper: Mapping[str, Any]
    plant: Mapping[str, Any]
    controller: Mapping[str, Any]
    reference: Mapping[str, Any]
    run: Mapping[str, Any]
    source: Path
    plant_system: System = dataclasses.field(repr=False)
    controller_system: System = dataclasses.field(repr=False)
    law: Law = dataclasses.field(repr=False)
    values: Values = dataclasses.field(repr=False)

    def __repr__(self) -> str:
        return f"Case({self.name!r}, kind={self.controller['kind']!r}, source={str(self.source)!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        # a law file's code goes with the case: a worker loads it from the text, not the file
        return _parse, (self.to_dict(), str(self.source), self.law.source)

    def law_files(self) -> dict[str, str]:
        """The files a run folder keeps beside its ``case.toml`` to repeat the run: the law
        file's copy (``law/<stem>.py``: its text) for a law of the user's own, else none."""
        src: LawSource | None = self.law.source
        return {} if src is None else {f"{RUN_LAW_DIR}/{src.stem}.py": src.text}

    @functools.cached_property
    def registered(self) -> bool:
        """Whether this is the registered case of its name, with its settings (the duration
        may differ: a run records the duration it ran). Descriptions are not compared. Any
        group counts: a "beyond" run on case A's plant keeps code "A" (its own method's rows
        in the paper's tables), an edited copy of it does not."""
        if self.name not in case_names("all"):
            return False
        reg = load_case(self.name)
        mine, theirs = self.to_dict(), reg.to_dict()
        for d in (mine, theirs):
            d.pop("description")
            for key in ("duration_s", "record_every", "compression"):  # not the physics
                d["run"].pop(key)
            d["plant"].pop("system")
            d["controller"].pop("model")
        return (
            mine == theirs
            and self.plant_system == reg.plant_system
            and self.controller_system == reg.controller_system
        )

    @property
    def run_name(self) -> str:
        """Name of the run (its folder): ``name``, unless the case carries a registered name
        but other settings; then the case file's name if that is free, else
        ``<name>-modified``, so an edited copy is never taken for the paper's run."""
        if self.name not in case_names("all") or self.registered:
            return self.name
        stem = self.source.stem
        if stem != self.name and _NAME.fullmatch(stem) and stem not in case_names("all"):
            return stem
        return f"{self.name}-modified"

    @property
    def code(self) -> str:
        """Case code of the metrics and figures, see :func:`case_code` ("B" -> "BN").

        Only the registered runs carry the paper's codes (and so enter the paper's tables):
        any other case with a paper code in ``paper.case`` gets its :attr:`run_name`.
        """
        code = case_code(self.paper["case"], self.reference["plan_on"])
        if code in PAPER_CODES and not self.registered:
            return self.run_name
        return code

    @property
    def trajectory(self) -> Trajectory:
        """The target trajectory of ``[reference]`` (:mod:`spacecoop.planning.trajectories`)."""
        return trajectory_of(self.reference, str(self.source))

    @property
    def method(self) -> str:
        """``paper.method``."""
        return str(self.paper["method"])

    @property
    def friction(self) -> str:
        """``paper.friction``."""
        return str(self.paper["friction"])

    @property
    def phi(self) -> float | None:
        """``controller.gains.Phi`` (the sat boundary layer) if the case sets one."""
        gains = self.controller.get("gains", {})
        phi = gains.get("Phi") if isinstance(gains, Mapping) else None
        return float(phi) if isinstance(phi, numbers.Real) else None

    @property
    def f_Id(self) -> np.ndarray:
        """Internal-force reference (6m,) [N, N m]: ``controller.internal_force.f_Id``, or zeros
        when the controller has no internal-force loop."""
        table = self.controller.get("internal_force", {})
        f = table.get("f_Id") if isinstance(table, Mapping) else None
        if f is None:
            return np.zeros(6 * self.plant_system.n_arms)
        return np.broadcast_to(np.asarray(f, dtype=float), (6 * self.plant_system.n_arms,)).copy()

    @property
    def f_Id_frame(self) -> str:
        """``controller.internal_force.frame``: "inertial" (default) or "target" (``f_Id`` is
        the t = 0 reference and turns with the target, :class:`~spacecoop.control.
        internal_force.InternalForcePI`); the run then logs the reference it used per sample
        as ``controller/f_Id``."""
        table = self.controller.get("internal_force", {})
        frame = table.get("frame") if isinstance(table, Mapping) else None
        return "inertial" if frame is None else str(frame)

    def with_run(self, **changes: Any) -> Case:
        """This case with the ``run`` keys ``changes`` (e.g. ``record_every=10``), validated
        as in a case file."""
        data = self.to_dict()
        data["run"].update(changes)
        return _parse(data, str(self.source), self.law.source)

    def to_dict(self, *, absolute_paths: bool = False) -> dict[str, Any]:
        """The case as plain nested dicts and lists (what the file would hold).

        Parameters
        ----------
        absolute_paths : bool, default False
            Write system paths as absolute paths (for a copy stored elsewhere).
        """
        out: dict[str, Any] = {"name": self.name, "description": self.description}
        for table in ("paper", "plant", "controller", "reference", "run"):
            out[table] = _thaw(getattr(self, table))
        if absolute_paths:
            for table, key in (("plant", "system"), ("controller", "model")):
                if out[table][key] not in preset_names():
                    out[table][key] = str((self.source.parent / out[table][key]).resolve())
        return out

    def dumps(self, duration: float | None = None) -> str:
        """The case as run, a case file that repeats the run from any folder.

        Named :attr:`run_name`, with ``duration`` [s] (if given) as ``run.duration_s``;
        systems that are not presets are embedded as tables (their full parameters, as in
        their system file), so the text depends on no other file.
        """
        data = self.to_dict()
        data["name"] = self.run_name
        if self.law.source is not None:  # the run folder's copy (:meth:`law_files`)
            data["controller"]["kind"] = self.law.source.run_kind
        if duration is not None:
            data["run"]["duration_s"] = self.check_duration(duration)
        for table, key, system in (("plant", "system", self.plant_system),
                                   ("controller", "model", self.controller_system)):  # fmt: skip
            if not (isinstance(data[table][key], str) and data[table][key] in preset_names()):
                data[table][key] = tomllib.loads(dumps_system(system))
        head = (f"# spacecoop case {self.run_name} as run (spacecoop {__version__}); "
                "`spacecoop run` this file to repeat the run\n\n")  # fmt: skip
        return head + tomli_w.dumps(data)

    def derive(self, changes: Mapping[str, Any], *, name: str | None = None) -> Case:
        """A validated copy with ``changes`` applied, keys dotted (``"controller.gains.Phi"``).

        The copy keeps ``source`` (relative paths still resolve); ``name`` renames it.
        """
        data = self.to_dict()
        for dotted, value in changes.items():
            *path, last = dotted.split(".")
            node = data
            for part in path:
                node = node.setdefault(part, {})
            node[last] = copy.deepcopy(value)
        if name is not None:
            data["name"] = name
        return _parse(data, str(self.source), self.law.source)

    def _check_f_Id(self, plant: Plant) -> None:
        """Refuse an ``f_Id`` with a net wrench on the target: the controller could only hold
        its internal part (Eq. 17-19, at the initial configuration), which the result would
        then not match."""
        table = self.controller.get("internal_force", {})
        if not (isinstance(table, Mapping) and "f_Id" in table):
            return
        f = self.f_Id
        model = plant.model
        q0 = model.initial_configuration()
        pe = np.array([T[:3, 3] for T in end_effector_poses(model, q0)])
        internal = internal_part(f.reshape(-1, 6), pe, model.target_pose0[:3, 3]).ravel()
        if np.max(np.abs(f - internal)) > 1e-9 * max(1.0, float(np.max(np.abs(f)))):
            held = [round(float(v), 9) + 0.0 for v in internal]
            raise ValueError(
                f"{self.source}: controller.internal_force.f_Id = {list(table['f_Id'])} is not "
                "an internal force: its net wrench on the target is not zero, and the "
                f"controller would hold only its internal part {held} [N, N m] (Eq. 17-19, "
                "at the initial configuration); give an internal f_Id, e.g. that part"
            )

    def friction_model(self) -> Friction:
        """``plant.friction`` with the paper's constants (Eq. 52)."""
        return FRICTIONS[self.plant["friction"]]()

    def disturbance_model(self) -> SinusoidalDisturbance:
        """``plant.disturbance`` (Eq. 53, or none)."""
        return _disturbance(self.plant["disturbance"], self.plant_system.n_arms)

    def nominal_plant(self) -> Plant:
        """The plant of the ``[plant]`` table: system, friction (Eq. 52), disturbance (Eq. 53)."""
        return Plant(self.plant_system, friction=self.friction_model(),
                     disturbance=self.disturbance_model())  # fmt: skip

    def planning_system(self, plant_system: System | None = None) -> System:
        """The system the references are planned on (``reference.plan_on``): the controller's
        model, or the plant's (``plant_system`` if given, e.g. a perturbed one)."""
        if self.reference["plan_on"] == "plant":
            return self.plant_system if plant_system is None else plant_system
        return self.controller_system

    def check_duration(self, duration: Any) -> float:
        """``duration`` [s] as a float if this case can run for it (ValueError otherwise)."""
        return _duration(duration, self.run["control_period_s"], "duration", "")

    def build(
        self,
        duration: float | None = None,
        *,
        plant: Plant | None = None,
        reference: planning.JointReference | None = None,
        stream: bool = False,
    ) -> tuple[
        Plant,
        Controller,
        planning.JointReference | planning.ReferencePlan,
        np.ndarray,
        dict[str, Any],
    ]:
        """Everything :func:`~spacecoop.sim.simulate` needs for this run.

        Parameters
        ----------
        duration : float, optional
            Override ``run.duration_s`` [s] (a whole number of control periods, at least 3).
        plant : Plant, optional
            Simulate this plant instead of the case's (a Monte Carlo sample of it); it must
            have the case system's joints and arms.
        reference : JointReference, optional
            Use this reference (planned elsewhere, e.g. once for a whole study) instead of
            planning one; it must have the run's samples at the control period.
        stream : bool, default False
            Plan the reference window by window as the run asks for it (a
            :class:`~spacecoop.planning.ReferencePlan`, bit for bit the same rows), so that
            memory does not grow with the duration. Only its first window is planned here;
            a singularity later stops the run there (status "diverged", the planner's
            message). Controllers that cannot take a plan get the whole reference.

        Returns
        -------
        plant : Plant
        controller : Controller
            The case's law on ``controller.model`` (:meth:`~spacecoop.control.Law.controller`).
        reference : JointReference or ReferencePlan
            Planned on the plant's system or the controller's model (``reference.plan_on``),
            at ``arange(K) * control_period_s``; planning is cached in-process (a plan, with
            ``stream``, is not).
        x0 : ndarray
            :func:`~spacecoop.planning.initial_state` of the plant on the reference.
        run_kwargs : dict
            ``duration, dt_control, dt_integrator, integrator, x0, config`` for ``simulate``;
            ``config = {"case": ...}`` puts this case (with the duration run) in the result.
        """
        run = dict(self.run)
        dt = run["control_period_s"]
        if duration is not None:
            run["duration_s"] = self.check_duration(duration)
        n_samples = int(round(run["duration_s"] / dt))
        plant = self._plant(plant)
        ref, first = self._reference(plant, reference, n_samples, dt, stream)
        controller, ref = self._controller(plant, ref, dt)
        self._check_f_Id(plant)
        x0 = planning.initial_state(plant.model, first)
        config = self.to_dict()
        config["run"] = run
        config.update(source=str(self.source.resolve()), code=self.code)
        kwargs = {
            "duration": run["duration_s"], "dt_control": dt,
            "dt_integrator": run["integrator_step_s"], "integrator": run["integrator"],
            "x0": x0, "config": {"case": config},
        }  # fmt: skip
        return plant, controller, ref, x0, kwargs

    def _plant(self, plant: Plant | None) -> Plant:
        """The case's plant, or ``plant`` if it has the case system's joints and arms."""
        if plant is None:
            return self.nominal_plant()
        ps = self.plant_system
        if (plant.system.n_joints, plant.system.n_arms) != (ps.n_joints, ps.n_arms):
            raise ValueError(f"{self.source}: the plant given has {plant.system.n_joints} joints "
                             f"on {plant.system.n_arms} arms, unlike plant.system")  # fmt: skip
        return plant

    def _reference(
        self,
        plant: Plant,
        reference: planning.JointReference | None,
        n_samples: int,
        dt: float,
        stream: bool,
    ) -> tuple[planning.JointReference | planning.ReferencePlan, planning.JointReference]:
        """The run's reference (given, planned, or a plan planned window by window) and its
        first rows, from which the start state is made."""  # fmt: skip
        if reference is not None:
            if reference.q.shape[0] != n_samples:
                raise ValueError(
                    f"{self.source}: the reference given has "
                    f"{reference.q.shape[0]} samples; the run needs {n_samples}"
                )
            return reference, reference
        on = self.planning_system(plant.system)
        trajectory = self.trajectory

        def explain(exc: planning.SingularReference) -> str:
            return f"{self.source}: {_where(trajectory, exc)}"

        try:
            if stream:
                plan = planning.ReferencePlan(on, n_samples, dt, trajectory, explain=explain)
                return plan, plan.rows(0, 1)  # a singular start is refused now, as unstreamed
            whole = planned_reference(on, n_samples, dt, trajectory)
            return whole, whole
        except planning.SingularReference as exc:
            if stream:
                raise
            raise planning.SingularReference(explain(exc)) from None

    def _controller(self, plant: Plant, ref: Any, dt: float) -> tuple[Controller, Any]:
        """The case's law on ``controller.model`` tracking ``ref``, checked against the plant
        and the period (the keys were validated when the case was loaded); a Python-path
        controller gets the whole reference instead of a plan."""
        try:
            controller = self.law.controller(self.controller_system, ref, self.values)
            if isinstance(ref, planning.ReferencePlan) and not hasattr(controller, "compiled"):
                ref = ref.whole()  # a Python-path controller indexes the whole reference
                controller = self.law.controller(self.controller_system, ref, self.values)
            check = getattr(controller, "check", None)
            if check is not None:
                check(plant.model, dt)
        except ValueError as exc:
            raise ValueError(f"{self.source}: {exc}") from None
        return controller, ref


def modified_from_paper(case_text: str) -> str:
    """How a run of a registered paper case differs from the paper's run of it, from the
    case file as run (``case.toml``): ``"duration 3 s"`` for another duration than the
    registered case's (the only setting a run may change and keep the registered name, see
    :attr:`Case.run_name`); ``""`` if none, or if the run is not of a registered paper case
    (an edited copy is renamed, so its name is not registered).

    Parameters
    ----------
    case_text : str
        The text of a run's ``case.toml``.
    """
    try:
        data = tomllib.loads(case_text)
    except tomllib.TOMLDecodeError:
        return ""
    name = data.get("name")
    if not isinstance(name, str) or name not in case_names():
        return ""
    ran = data.get("run", {}).get("duration_s") if isinstance(data.get("run"), dict) else None
    paper = load_case(name).run["duration_s"]
    if isinstance(ran, numbers.Real) and float(ran) != float(paper):
        return f"duration {float(ran):g} s"
    return ""


#: The paper's case codes; only these get the "N" suffix (a user's case keeps its own code).
PAPER_CASES = ("A", "B", "C3", "C5")
#: The codes of the registered runs (the paper's cases and their nominal-planned twins).
PAPER_CODES = (*PAPER_CASES, *(f"{c}N" for c in PAPER_CASES))


def case_code(paper_case: str, plan_on: str) -> str:
    """``paper_case``, plus "N" when a paper case's references are planned on the
    controller's (nominal) model: the code of metrics rows and figures ("B", "controller" ->
    "BN"). Codes other than the paper's are returned unchanged.

    Parameters
    ----------
    paper_case : str
        The case's ``paper.case`` label.
    plan_on : str
        Its ``reference.plan_on``.
    """
    return f"{paper_case}N" if plan_on == "controller" and paper_case in PAPER_CASES else paper_case


def load_case(name_or_path: str | Path) -> Case:
    """Load and validate a case by registered name or from a ``.toml`` file.

    Parameters
    ----------
    name_or_path : str or Path
        One of :func:`case_names`, or a path (anything ending in ``.toml`` or naming an
        existing file).

    Raises
    ------
    ValueError
        Unknown case name, invalid TOML, unknown or missing keys, bad values; the message
        names the file and the key.
    FileNotFoundError
        If a path is given and does not exist.
    """
    p = Path(name_or_path)
    if isinstance(name_or_path, Path) or p.suffix == ".toml" or p.is_file():
        path = p
    else:
        path = case_path(str(name_or_path))
    data = parse_toml(read_text(path), str(path))
    return _parse(data, str(path))


def _parse(data: Mapping[str, Any], source: str, law_source: LawSource | None = None) -> Case:
    src = str(source)
    fields = parse_tables(data, src, law_source)
    for table in ("paper", "plant", "controller", "reference", "run"):
        fields[table] = _freeze(fields[table])
    return Case(**fields, source=Path(src))


def _disturbance(kind: str, n_arms: int) -> SinusoidalDisturbance:
    return SinusoidalDisturbance.paper(n_arms) if kind == "paper" else SinusoidalDisturbance()


# ----------------------------------------------------------------------------- references


@functools.lru_cache(maxsize=4)
def _planned(
    system: System, trajectory: Trajectory, n_samples: int, dt: float
) -> planning.JointReference:
    t = np.arange(n_samples) * dt
    return planning.plan_joint_reference(system, t, trajectory)


def planned_reference(
    system: System, n_samples: int, dt: float, trajectory: Trajectory | str = "paper_helix"
) -> planning.JointReference:
    """The joint reference of ``trajectory`` on ``system`` at ``arange(n_samples) * dt``.

    ``trajectory`` is a trajectory object or the name of a kind with its default parameters.

    Planned once per process for each (system, trajectory, samples, period): the cache is
    keyed by the system itself (hashed and compared by content, name included). Every call
    returns fresh copies of the arrays, so a caller may modify its reference.

    Parameters
    ----------
    system : System
        The model the references are planned on.
    n_samples : int
        Number of samples.
    dt : float
        Sample period [s].
    trajectory : Trajectory or str
        The target's motion, or a kind's name.
    """
    if isinstance(trajectory, str):
        trajectory = trajectory_of({"trajectory": trajectory}, "planned_reference")
    ref = _planned(system, trajectory, int(n_samples), float(dt))
    arrays = {f.name: getattr(ref, f.name).copy() for f in dataclasses.fields(ref)
              if isinstance(getattr(ref, f.name), np.ndarray)}  # fmt: skip
    return dataclasses.replace(ref, **arrays)


def _where(trajectory: Trajectory, exc: planning.SingularReference) -> str:
    """The planner's message, plus where the desired target is at the time it names."""
    found = re.search(r"at t = ([-+0-9.eE]+) s", str(exc))
    if found is None:
        return f"{describe(trajectory)} cannot be planned: {exc}"
    t = float(found.group(1))
    d, phi = local_pose(trajectory, t)
    frame = "the base frame" if trajectory.frame == "base" else "the inertial frame"
    return (
        f"{describe(trajectory)} leaves the workspace: {exc}; there the desired target is "
        f"displaced by {np.round(d, 4).tolist()} m and rotated by {np.round(phi, 4).tolist()} "
        f"rad from its start pose ({frame})"
    )

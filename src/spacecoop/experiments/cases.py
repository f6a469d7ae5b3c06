"""Experiment cases: one validated TOML file per simulation run (data, not scripts).

Registered cases live in ``spacecoop/experiments/cases/<name>.toml`` (a user may copy one,
edit it and run it by path). Tables and keys, defaults in brackets::

    name, description [""]
    [paper]      case [name], method [controller.kind], friction [plant.friction]
    [plant]      system (preset or .toml relative to the case file), friction ["none"]:
                 none | linear (Eq. 52a) | stribeck (Eq. 52b), disturbance ["none"]: none | paper
    [controller] kind, model [plant.system], and the kind's own keys, checked by
                 spacecoop.control.registry.build_controller (lists in [controller.gains]:
                 one entry per joint; Kp, Ki, f_Id of [controller.internal_force]: 6 per arm)
    [reference]  trajectory ["paper_helix"] (Eq. 50), plan_on ["controller"]: plant | controller
                 (the controller's model by default: what a real robot can plan on)
    [run]        duration_s, control_period_s [0.001], integrator ["rk4"]: rk4 | heun,
                 integrator_step_s [control_period_s]

Every error names the file, the key, the expected form and the value given.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import numbers
import tomllib
from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import tomli_w

from ..control.base import Controller
from ..control.registry import build_controller
from ..model.presets import preset_names
from ..model.system import System
from ..planning import JointReference, initial_state, plan_joint_reference
from ..sim.forces import SinusoidalDisturbance
from ..sim.plant import Plant
from ._case_schema import _SCHEMA as _SCHEMA  # re-exported: the tests read the schema
from ._case_schema import DISTURBANCES as DISTURBANCES
from ._case_schema import FRICTIONS, TRAJECTORIES, _duration, parse_tables
from ._case_schema import PLAN_ON as PLAN_ON

__all__ = ["Case", "case_code", "case_names", "case_path", "load_case", "planned_reference"]


def _case_dir() -> Path:
    return Path(str(resources.files(__package__ or "spacecoop.experiments").joinpath("cases")))


def case_names() -> list[str]:
    """Names of the registered cases, sorted.

    Returns
    -------
    list of str
    """
    return sorted(p.stem for p in _case_dir().glob("*.toml"))


def case_path(name: str) -> Path:
    """File of the registered case ``name`` (ValueError listing the names if unknown)."""
    if name not in case_names():
        raise ValueError(
            f"unknown case {name!r}; registered cases: {', '.join(case_names())} "
            "(or give the path of a case .toml file)"
        )
    return _case_dir() / f"{name}.toml"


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

    def __repr__(self) -> str:
        return f"Case({self.name!r}, kind={self.controller['kind']!r}, source={str(self.source)!r})"

    def __reduce__(self) -> tuple[Any, ...]:
        return _parse, (self.to_dict(), str(self.source))

    @property
    def code(self) -> str:
        """Case code of the metrics and figures, see :func:`case_code` ("B" -> "BN")."""
        return case_code(self.paper["case"], self.reference["plan_on"])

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

    def dumps(self) -> str:
        """The case as TOML text, system paths absolute (loadable from any folder)."""
        head = f"# spacecoop case {self.name}, resolved from {self.source}\n\n"
        return head + tomli_w.dumps(self.to_dict(absolute_paths=True))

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
        return _parse(data, str(self.source))

    def check_duration(self, duration: Any) -> float:
        """``duration`` [s] as a float if this case can run for it (ValueError otherwise)."""
        return _duration(duration, self.run["control_period_s"], "duration", "")

    def build(
        self, duration: float | None = None
    ) -> tuple[Plant, Controller, JointReference, np.ndarray, dict[str, Any]]:
        """Everything :func:`~spacecoop.sim.simulate` needs for this run.

        Parameters
        ----------
        duration : float, optional
            Override ``run.duration_s`` [s] (a whole number of control periods, at least 3).

        Returns
        -------
        plant : Plant
        controller : Controller
            From :func:`~spacecoop.control.registry.build_controller`.
        reference : JointReference
            Planned on the plant's system or the controller's model (``reference.plan_on``),
            at ``arange(K) * control_period_s``; planning is cached in-process.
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
        plant = Plant(
            self.plant_system,
            friction=FRICTIONS[self.plant["friction"]](),
            disturbance=_disturbance(self.plant["disturbance"], self.plant_system.n_arms),
        )
        on = self.plant_system if self.reference["plan_on"] == "plant" else self.controller_system
        reference = planned_reference(on, n_samples, dt, self.reference["trajectory"])
        # the frozen table goes to the builder as it is (tuples for lists): no thaw round trip
        spec = {k: v for k, v in self.controller.items() if k != "model"}
        try:
            controller = build_controller(spec, self.controller_system, reference)
        except ValueError as exc:
            raise ValueError(f"{self.source}: {exc}") from None
        x0 = initial_state(plant.model, reference)
        config = self.to_dict()
        config["run"] = run
        config.update(source=str(self.source.resolve()), code=self.code)
        kwargs = {
            "duration": run["duration_s"], "dt_control": dt,
            "dt_integrator": run["integrator_step_s"], "integrator": run["integrator"],
            "x0": x0, "config": {"case": config},
        }  # fmt: skip
        return plant, controller, reference, x0, kwargs


#: The paper's case codes; only these get the "N" suffix (a user's case keeps its own code).
PAPER_CASES = ("A", "B", "C3", "C5")


def case_code(paper_case: str, plan_on: str) -> str:
    """``paper_case``, plus "N" when a paper case's references are planned on the
    controller's (nominal) model: the code of metrics rows and figures ("B", "controller" ->
    "BN"). Codes other than the paper's are returned unchanged."""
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
    text = path.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: not valid TOML: {exc}") from None
    return _parse(data, str(path))


def _parse(data: Mapping[str, Any], source: str) -> Case:
    src = str(source)
    fields = parse_tables(data, src)
    for table in ("paper", "plant", "controller", "reference", "run"):
        fields[table] = _freeze(fields[table])
    return Case(**fields, source=Path(src))


def _disturbance(kind: str, n_arms: int) -> SinusoidalDisturbance:
    return SinusoidalDisturbance.paper(n_arms) if kind == "paper" else SinusoidalDisturbance()


# ----------------------------------------------------------------------------- references


@functools.lru_cache(maxsize=4)
def _planned(system: System, trajectory: str, n_samples: int, dt: float) -> JointReference:
    t = np.arange(n_samples) * dt
    return plan_joint_reference(system, t, TRAJECTORIES[trajectory]())


def planned_reference(
    system: System, n_samples: int, dt: float, trajectory: str = "paper_helix"
) -> JointReference:
    """The joint reference of ``trajectory`` on ``system`` at ``arange(n_samples) * dt``.

    Planned once per process for each (system, trajectory, samples, period): the cache is
    keyed by the system itself (hashed and compared by content, name included). Every call
    returns fresh copies of the arrays, so a caller may modify its reference.
    """
    ref = _planned(system, trajectory, int(n_samples), float(dt))
    arrays = {f.name: getattr(ref, f.name).copy() for f in dataclasses.fields(ref)
              if isinstance(getattr(ref, f.name), np.ndarray)}  # fmt: skip
    return dataclasses.replace(ref, **arrays)

"""A control law declared once (:class:`Law`), and the controller built from it.

A law module declares, in one :class:`Law`: its name (the case file's
``controller.kind``), its case keys (:mod:`.keys`: shape, unit, default, bounds), how its
parameter and state bundles are made from the validated values, and its compiled function.
Everything else is derived: the case-file check and its error messages, the defaults shown by
``spacecoop show``, the dispatch of the compiled loop (:func:`.loop.register_law`) and
the controller, :class:`LawController`, which binds the law to a model, a reference and the
loop around every law (the internal-force PI of Eq. 39, torque limits: :data:`FORCE_KEYS`).

A new built-in law is a module of :mod:`spacecoop.control.laws` (and its case files); a law
of the user's own is a Python file named by the case (:mod:`.lawfile`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._jit import LAW_MODULE_PREFIX
from ..dynamics import layout as L
from ..dynamics.closed_chain import closed_chain_inverse_dynamics
from ..dynamics.closed_chain_kernels import internal_force
from ..dynamics.compiled import CompiledModel, compile_system
from ..dynamics.kernels import views
from ..model.system import System
from ..planning.joint_reference import JointReference, ReferencePlan
from ..sim.protocol import Measurement
from .compiled_law import CompiledLaw
from .internal_force import FRAMES, MODES, PI_ALGEBRAIC, PI_CAUSAL, PI_OFF, paper_f_id, pi_update
from .internal_force import InternalForcePI as InternalForcePI
from .keys import Choice, Key, PerJoint, PerWrench, Values, validate
from .loop import (
    ControlData,
    ForcePI,
    ForcePIState,
    Ref,
    feed_applied,
    force_reference,
    law_step,
    register_law,
)

#: A law's logged internals: name -> (first column of the log row, shape per sample, unit).
LogLayout = dict[str, tuple[int, tuple[int, ...], str]]

#: Keys of the loop around every law that takes ``internal_force``: the PI of Eq. 39 in
#: ``[controller.internal_force]`` (Table 3: K_p = 10, K_i = 100; case C 5 and 200).
FORCE_KEYS: dict[str, Key] = {
    "internal_force.mode": Choice(("algebraic", "causal", "off"), "algebraic", doc=(
        "algebraic: the rigid-grasp loop solved within the step; causal: the previous "
        "sample's wrench (stable only for Kp < 1); off")),
    "internal_force.Kp": PerWrench("1", 10.0, low=0.0, strict=False, doc="K_p of Eq. 39"),
    "internal_force.Ki": PerWrench("1/s", 100.0, low=0.0, strict=False, doc="K_i of Eq. 39"),
    "internal_force.f_Id": PerWrench("N, N m", lambda n, m: paper_f_id(m), doc=(
        "internal-force reference f_Id, stacked per arm (Section 4: +-20 N along x)")),
    "internal_force.frame": Choice(FRAMES, "inertial", doc=(
        "the frame f_Id is held in: inertial, or target (turns with the target)")),
}  # fmt: skip


def effort_limits(model: System, name: str, want: str) -> list[float]:
    """``torque_limit = "urdf"``: the effort limits of ``model``'s joints, arm by arm
    (ValueError naming ``name`` and the first joint without one)."""
    out = []
    for arm in model.arms:
        for k, joint in enumerate(arm.joints):
            if not math.isfinite(joint.effort):
                label = joint.name or f"joint {k + 1}"
                raise ValueError(
                    f"{name}: got 'urdf', but {label!r} of arm {arm.name!r} in "
                    f"{model.name!r} has no effort limit; want {want}"
                )
            out.append(float(joint.effort))
    return out


#: Torque limits, a key of every :class:`LawController` law: per joint, or "urdf" for the
#: effort limits of the controller's model (a URDF arm's ``<limit effort>``).
LIMIT_KEYS: dict[str, Key] = {
    "torque_limit": PerJoint(
        "N m", None, doc="clip |tau| to this per joint (off when absent)",
        named=(("urdf", "the effort limits of the controller's model", effort_limits),),
    ),
}  # fmt: skip
#: What the TDE history of Eq. 25 holds: the law's own torque tau_p ("planned", the paper's
#: Eq. 25) or the torque applied, tau_p + tau_I after the limit ("applied"); a key of the
#: laws with an applied-torque hook.
TDE_TORQUES = ("planned", "applied")
APPLIED_KEYS: dict[str, Key] = {
    "tde_torque": Choice(TDE_TORQUES, "planned", doc=(
        "what the TDE history holds: tau_p (planned, Eq. 25) or the applied torque")),
}  # fmt: skip
#: What a law tracks: the planned joint reference, the same plus the target's planned pose
#: and twist (``Ref.x_p``, ``x_r``, ``x_v``), a fixed posture, or nothing.
REFERENCES = ("joint", "task", "posture", "none")


def _force_checks(values: dict[str, Any]) -> None:
    if values["internal_force.frame"] == "target" and values["internal_force.mode"] == "off":
        raise ValueError(
            "controller.internal_force.frame: 'target' turns the reference of the "
            "internal-force loop, which mode = 'off' switches off; use 'inertial' or turn the "
            "loop on ('algebraic' or 'causal')"
        )


@dataclass(frozen=True, eq=False)
class Law:
    """One control law, declared once (see the module docstring).

    Attributes
    ----------
    name : str
        The case file's ``controller.kind``.
    function : numba dispatcher
        ``law(c, k, kg, x, ref, tau, log) -> status`` (:mod:`.loop`), ``@exact`` to be
        compiled into the loop, ``@kernel`` if it allocates.
    params_type : type
        The NamedTuple class of its parameter bundle: the loop finds the law by it.
    keys : mapping of str to Key
        Its own case keys, dotted below ``[controller]`` (``"gains.K1"``).
    params : callable
        ``params(values) -> bundle`` from the validated :class:`~.keys.Values` (built once
        per controller).
    state : callable
        ``state(values) -> (bundle, warm)``: a fresh state bundle and the number of first
        samples whose reference rows carry the nominal torques (TDE warm start).
    logs : callable
        ``logs(values) -> LogLayout``.
    applied : numba dispatcher, optional
        The hook of the TDE applied-torque option (:func:`.loop.register_law`); its
        presence adds the ``tde_torque`` key.
    fills_gjm : bool
        The law leaves the GJM at the measured state in ``c.Jg`` (:func:`.loop.register_law`).
    reference : str or callable
        What it tracks, one of :data:`REFERENCES`, or ``reference(values)`` giving one (a
        law whose options decide it).
    internal_force : bool
        Whether the PI of Eq. 39 runs around it (adds :data:`FORCE_KEYS`).
    refuse : callable, optional
        ``refuse(n, m, model) -> reason or ""``: systems the law cannot run on; ``model`` is
        the controller's :class:`~spacecoop.model.system.System` when known (its arms, one
        by one), else None.
    factory : callable, optional
        ``factory(law, model, reference, values) -> controller`` when the law is not run by
        :class:`LawController` (the posture PD and zero torque: Python controllers).
    doc : str
        One line: what the law is, with its equations.
    source : LawSource, optional
        Where a law of the user's own was loaded from (:mod:`.lawfile`).
    """

    name: str
    function: Any
    params_type: type
    keys: Mapping[str, Key]
    params: Callable[[Values], Any]
    state: Callable[[Values], tuple[Any, int]]
    logs: Callable[[Values], LogLayout]
    applied: Any = None
    fills_gjm: bool = False
    reference: str | Callable[[Values], str] = "joint"
    internal_force: bool = True
    refuse: Callable[[int, int, System | None], str] | None = None
    factory: Callable[..., Any] | None = None
    doc: str = ""
    source: Any = None

    def __repr__(self) -> str:
        where = f", from {self.source.origin}" if self.source is not None else ""
        return f"Law({self.name!r}{where})"

    def __post_init__(self) -> None:
        if not callable(self.reference) and self.reference not in REFERENCES:
            raise ValueError(f"Law {self.name!r}: reference must be one of {REFERENCES}")
        module = getattr(self.params_type, "__module__", "")
        if not module.startswith(("spacecoop.", LAW_MODULE_PREFIX)):
            # numba's cache keys the compiled loop by the bundle classes' module and name: a
            # module outside the package and the law store may change (stale machine code)
            # or be missing in the next process (an index that does not unpickle)
            raise ValueError(
                f"Law {self.name!r} is declared in module {module!r}: a law of your own must "
                "be loaded from its file, as a case names it (controller.kind = "
                "'path/to/file.py:name') or with spacecoop.control.load_law(path, name)"
            )
        register_law(self.params_type, self.function, self.applied, fills_gjm=self.fills_gjm)

    @property
    def all_keys(self) -> dict[str, Key]:
        """Every case key of the law: its own and those of the loop around it."""
        out = dict(self.keys)
        if self.factory is None:
            out.update(LIMIT_KEYS)
        if self.applied is not None:
            out.update(APPLIED_KEYS)
        if self.internal_force:
            out.update(FORCE_KEYS)
        return out

    def reference_of(self, values: Values) -> str:
        """What the law tracks with ``values`` (one of :data:`REFERENCES`)."""
        return self.reference(values) if callable(self.reference) else self.reference

    def validate(
        self, table: Mapping[str, Any], n: int, m: int, model: System | None = None
    ) -> Values:
        """The values of a ``[controller]`` table for ``n`` joints on ``m`` arms (ValueError
        naming the key, ``controller.gains.K1: ...``); ``model``, the controller's model,
        for the keys that read it (``torque_limit = "urdf"``) and the law's refusals."""
        if self.refuse is not None:
            why = self.refuse(n, m, model)
            if why:
                raise ValueError(f"controller.kind: {self.name!r} {why}")
        return validate(self.all_keys, table, n, m, model=model,
                        checks=_force_checks if self.internal_force else None)  # fmt: skip

    def controller(
        self,
        model: System,
        reference: JointReference | ReferencePlan | None = None,
        values: Values | None = None,
        **table: Any,
    ) -> Any:
        """This law on ``model`` tracking ``reference``, with ``values`` or the keys of a
        ``[controller]`` table (``gains={"K1": 20.0}``, ``delay_steps=3``; defaults for the
        rest)."""
        if values is None:
            values = self.validate(table, model.n_joints, model.n_arms, model)
        if self.reference_of(values) in ("joint", "task") and reference is None:
            raise ValueError(f"controller {self.name} needs a reference")
        if self.factory is not None:
            return self.factory(self, model, reference, values)
        return LawController(self, model, reference, values)

    def describe(self, n: int, m: int) -> list[tuple[str, str, str, str]]:
        """``(key, default, unit, meaning)`` of every key, for ``n`` joints on ``m`` arms."""
        rows = []
        for name, key in self.all_keys.items():
            d = key.default_for(n, m)
            text = "-" if d is None else (str(list(d)) if isinstance(d, (list, tuple)) else str(d))
            rows.append((f"controller.{name}", text, key.unit, key.doc))
        return rows


def force_pi(values: Values) -> InternalForcePI:
    """The internal-force PI of validated values (off for a law without the keys)."""
    if "internal_force.mode" not in values:
        return InternalForcePI(mode="off")
    return InternalForcePI(
        kp=tuple(values["internal_force.Kp"]), ki=tuple(values["internal_force.Ki"]),
        f_id=tuple(values["internal_force.f_Id"]), mode=values["internal_force.mode"],
        frame=values["internal_force.frame"],
    )  # fmt: skip


def reference_rows(ref: JointReference, t: np.ndarray, model: CompiledModel, warm: int) -> Ref:
    """:class:`.loop.Ref` rows of ``ref`` at the sample times ``t``.

    ``tau_ff`` (the nominal model's closed-chain inverse dynamics on the reference) is
    filled for the first ``warm`` samples only: it warm-starts the TDE before delta of
    history exists.
    """
    n = ref.q.shape[1]
    K_ = t.size
    if ref.t.size < K_ or not np.allclose(ref.t[:K_], t, rtol=0, atol=1e-12):
        raise ValueError("the reference must be sampled at the run's control samples")
    tau_ff = np.zeros((K_, n))
    for k in range(min(warm, K_)):
        tau_ff[k] = closed_chain_inverse_dynamics(
            model, ref.configuration(k), ref.velocity(k), ref.qdd[k]
        )
    # copies: the law's rows are its own (a caller may edit them without touching ``ref``);
    # no task-space rows (zero-width, one per sample: a law that needs them adds them)
    z = np.zeros((K_, 0))
    return Ref(ref.q[:K_].copy(), ref.qd[:K_].copy(), ref.qdd[:K_].copy(), tau_ff, z, z, z)


def control_data(params: Any, state: Any, force: ForcePI, model: CompiledModel,
                 dt: float) -> ControlData:  # fmt: skip
    """A :class:`.loop.ControlData` with a fresh force-loop state and scratch on ``model``."""
    n, m = model.n_joints, model.n_arms
    z = [np.zeros(6 * m) for _ in range(4)]
    fs = ForcePIState(z[0], z[1], np.zeros(1), z[2], z[3], np.zeros((3, 3)))
    return ControlData(
        params, state, force, fs, model.arrays, views(n, m, model.new_workspace()),
        np.zeros((6 * m, n)), np.zeros((6, 6)), np.zeros((6, n)), np.zeros((6, n)), float(dt),
    )  # fmt: skip


def open_loop(n: int, m: int) -> ForcePI:
    """A :class:`.loop.ForcePI` with the internal-force loop and torque limits off."""
    z = np.zeros(6 * m)
    return ForcePI(PI_OFF, z, z, z, False, np.zeros(n), False, -1, -1, False, False, -1)


@dataclass
class LawController:
    """A declared :class:`Law` on a model and a reference: the controller of the simulator's
    protocol (``reset``/``step`` from Python, ``compiled`` for the compiled loop).

    Built by :meth:`Law.controller` (or from a case, :func:`.registry.build_controller`).
    The parameter bundle is built once, here; each run gets a fresh state bundle.

    Attributes
    ----------
    law : Law
    model : System
        The controller's model of the robot (may differ from the plant: model uncertainty).
    reference : JointReference or ReferencePlan or None
        The planned motion (a plan is planned window by window as the run asks).
    values : Values
        The validated case values.
    """

    law: Law
    model: System
    reference: JointReference | ReferencePlan | None
    values: Values
    _law: CompiledLaw | None = field(default=None, init=False, repr=False)
    _k: int = field(default=0, init=False, repr=False)
    _geom: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False)
    _cm: CompiledModel | None = field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        cm = self._model()
        n, m = cm.n_joints, cm.n_arms
        if (self.values.n, self.values.m) != (n, m):
            raise ValueError(
                f"controller {self.law.name}: values for {self.values.n} joints on "
                f"{self.values.m} arms, but the model has {n} on {m}"
            )
        self.internal = force_pi(self.values)
        self.internal.arrays(m)
        self._params = self.law.params(self.values)

    def config(self) -> dict[str, Any]:
        """The law and its values (the result's ``config``)."""
        return {"class": type(self).__name__, "law": self.law.name, **self.values.given()}

    @property
    def tau_max(self) -> np.ndarray | None:
        """The torque limits (``controller.torque_limit``) [N m], None when off."""
        return self.values.get("torque_limit")

    @property
    def tde_torque(self) -> str:
        """``controller.tde_torque`` ("planned" for a law without TDE history)."""
        return str(self.values.get("tde_torque") or "planned")

    def _model(self) -> CompiledModel:
        """The controller's model compiled once (again if ``model`` was replaced)."""
        if self._cm is None or self._cm.system is not self.model:
            self._cm = compile_system(self.model)
        return self._cm

    def check(self, plant: CompiledModel, dt: float) -> CompiledModel:
        """Check this controller against ``plant`` and the control period ``dt`` [s] (joints
        and arms, the causal internal-force loop's stability bound) without packing a run;
        returns the controller's compiled model."""
        cm = self._model()
        n, m = cm.n_joints, cm.n_arms
        if (n, m) != (plant.n_joints, plant.n_arms):
            raise ValueError(
                f"controller model {self.model.name!r} has {n} joints / {m} arms but the plant "
                f"has {plant.n_joints} / {plant.n_arms}"
            )
        self._force(plant, cm, dt)
        return cm

    def _force(self, plant: CompiledModel, cm: CompiledModel, dt: float) -> ForcePI:
        n, m = cm.n_joints, cm.n_arms
        kp, ki, fd = self.internal.arrays(m, dt)
        mode = MODES[self.internal.mode]
        limit = self.tau_max is not None
        tmax = np.array(self.tau_max, dtype=float) if limit else np.zeros(n)
        reuse = mode == PI_ALGEBRAIC and same_kinematics(plant, cm) and not limit
        logs = self.logs()
        o_ti = logs["tau_I"][0] if "tau_I" in logs else -1
        o_ef = logs["e_f"][0] if "e_f" in logs else -1
        o_fd = logs["f_Id"][0] if "f_Id" in logs else -1
        applied = self.tde_torque == "applied"
        target = self.internal.frame == "target"
        return ForcePI(mode, kp, ki, fd, limit, tmax, reuse, o_ti, o_ef, applied, target, o_fd)

    def logs(self) -> LogLayout:
        """The law's logs, plus ``f_Id`` (6m,) after them when the internal-force reference
        turns with the target (``internal_force.frame = "target"``): the reference the PI
        used at each sample, which the experiments store as ``reference/internal_force``."""
        logs = self.law.logs(self.values)
        if self.internal.frame != "target":
            return logs
        end = max((o + int(np.prod(s)) for o, s, _ in logs.values()), default=0)
        return {**logs, "f_Id": (end, (6 * self.values.m,), "N, N m")}

    def compiled(self, plant: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        """The law and its bundles for the compiled loop (see :mod:`.loop`)."""
        cm = self.check(plant, dt)
        state, warm = self.law.state(self.values)
        c = control_data(self._params, state, self._force(plant, cm, dt), cm, dt)
        plan = self.reference
        assert plan is not None  # Law.controller refuses a tracking law without one
        task = self.law.reference_of(self.values) == "task"
        if isinstance(plan, ReferencePlan):  # planned window by window as the run asks
            if t.size > plan.n_samples or (t.size and abs(t[-1] - (t.size - 1) * plan.dt) > 1e-9):
                raise ValueError("the reference must be sampled at the run's control samples")

            def rows(k0: int, count: int) -> Ref:
                seg = plan.rows(k0, count)
                joint = reference_rows(seg, seg.t, cm, max(0, warm - k0))
                return task_rows(joint, seg, cm) if task else joint

            law = CompiledLaw(c, None, cm, log=self.logs(), rows=rows)
        else:
            ref = reference_rows(plan, t, cm, warm)
            if task:
                ref = task_rows(ref, plan, cm, np.asarray(t).size)
            law = CompiledLaw(c, ref, cm, log=self.logs())
        self._law = law
        return law

    # Python path: the same compiled law called one sample at a time
    def reset(self, model: CompiledModel, dt: float) -> None:
        if self.internal.mode == "algebraic":
            raise ValueError(
                "the 'algebraic' internal-force loop needs the plant inside the step: run this "
                "controller compiled (simulate(..., compiled=True), the default) or set "
                "controller.internal_force.mode = 'causal'"
            )
        assert self.reference is not None
        self._dt = dt
        self.compiled(model, dt, self.reference.t)
        self._k = 0
        self._geom = None

    def step(self, meas: Measurement) -> np.ndarray:
        law = self._law
        assert law is not None, "call reset() first"
        c = law.bundle
        cm = law.model
        n, m = cm.n_joints, cm.n_arms
        x = np.concatenate(
            [meas.base_position, meas.base_quaternion, meas.q, meas.base_twist, meas.qd]
        )
        tau = np.zeros(n)
        log = np.zeros(law.log_size)
        if law.ref is not None:
            s = law_step(c, self._k, self._k, x, law.ref, tau, log)
        else:  # a reference planned window by window: this sample's row
            s = law_step(c, 0, self._k, x, law.segment(self._k, 1), tau, log)
        if s != 0:
            raise RuntimeError(f"control law failed with code {s}")
        if c.force.pi_mode == PI_CAUSAL:
            # the wrenches were measured at the previous sample: split them with that
            # sample's geometry, as the compiled loop does
            geom = _ee_and_target(cm, x[: cm.nq])
            pe, pt = self._geom if self._geom is not None else geom
            self._geom = geom
            wi = np.zeros((m, 6))
            internal_force(np.ascontiguousarray(meas.wrenches), pe, pt, wi)
            u = np.zeros(6 * m)
            ef = np.zeros(6 * m)
            if c.force.target_frame:
                force_reference(c, self._k)
            fd = c.fstate.fd if c.force.target_frame else c.force.f_d
            if c.force.log_f_d >= 0:
                log[c.force.log_f_d : c.force.log_f_d + fd.size] = fd
            pi_update(c.force, c.fstate, fd, wi.ravel(), self._dt, u, ef)
            tau = tau + c.Jg.T @ u
        if c.force.tde_applied:
            feed_applied(c, self._k, tau)
        self._k += 1
        return tau


def task_rows(
    joint: Ref, ref: JointReference, model: CompiledModel, count: int | None = None
) -> Ref:
    """``joint`` with the task-space rows of the first ``count`` samples of ``ref`` (all of
    them by default): the target pose and twist of the planned motion, inertial whatever
    the trajectory's frame (:func:`.laws.tsismc.target_motion`)."""
    from .laws.tsismc import target_motion

    K_ = ref.t.size if count is None else count
    X = np.concatenate([ref.base[:K_], ref.q[:K_], ref.base_twist[:K_], ref.qd[:K_]], axis=1)
    _, _, V = target_motion(model, X)
    R = _rotations(np.asarray(ref.target_quaternion[:K_], dtype=float))
    return joint._replace(
        x_p=np.ascontiguousarray(ref.target_position[:K_], dtype=float),
        x_r=np.ascontiguousarray(R), x_v=V,
    )  # fmt: skip


def _rotations(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices, row by row (K, 9), of unit quaternions (K, 4) (w, x, y, z):
    vectorised over the samples (a per-sample Python loop made the task rows cost ~20 % of
    a 10-s run), elementwise the same operations as the scalar formula."""
    w, x, y, z = quat.T
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], axis=1)  # fmt: skip


def same_kinematics(a: CompiledModel, b: CompiledModel) -> bool:
    """True if two compiled models have the same joint frames, end effectors and grasps
    (they may differ in masses and inertias)."""
    if (a.n_joints, a.n_arms) != (b.n_joints, b.n_arms) or not np.array_equal(a.mi, b.mi):
        return False
    for k in range(a.n_joints):
        o = L.link_offset(k)
        for lo, hi in ((L.L_RTREE, L.L_MASS), (L.L_RLINK, L.LINK_SIZE)):
            if not np.allclose(a.mf[o + lo : o + hi], b.mf[o + lo : o + hi], rtol=0, atol=1e-12):
                return False
    o, e = L.arm_offset(a.n_joints, 0), L.target_offset(a.n_joints, a.n_arms)
    return bool(
        np.allclose(a.mf[o:e], b.mf[o:e], rtol=0, atol=1e-12)
        and np.allclose(a.clf, b.clf, rtol=0, atol=1e-12)
        and np.allclose(a.grasps, b.grasps, rtol=0, atol=1e-12)
    )


def _ee_and_target(cm: CompiledModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from ..dynamics.kinematics import end_effector_poses

    ee = end_effector_poses(cm, q)
    T = ee[0] @ cm.grasps[0]
    return np.ascontiguousarray(ee[:, :3, 3]), np.ascontiguousarray(T[:3, 3])

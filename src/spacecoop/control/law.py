"""Common machinery of the built-in compiled controllers: model, reference, internal-force
loop, and the bundles of :mod:`.closed_loop` they hand to the simulator.

A subclass names its compiled law (``law``, a kernel of its own module) and builds the
law's parameter and state bundles in ``_bundles``; everything else -- the closed loop, the
reference rows, the Python-path ``step`` -- is here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dynamics import layout as L
from ..dynamics.closed_chain import closed_chain_inverse_dynamics
from ..dynamics.closed_chain_kernels import internal_force
from ..dynamics.compiled import CompiledModel, compile_system
from ..dynamics.kernels import views
from ..model.system import System
from ..planning.joint_reference import JointReference, ReferencePlan
from .base import CompiledLaw, Measurement
from .closed_loop import (
    Ctl,
    Loop,
    LoopState,
    Ref,
    feed_applied,
    force_reference,
    law_step,
    takes_applied_torque,
)
from .gains import per_joint
from .internal_force import MODES, PI_ALGEBRAIC, PI_CAUSAL, PI_OFF, InternalForcePI, pi_update


def reference_rows(ref: JointReference, t: np.ndarray, model: CompiledModel, warm: int) -> Ref:
    """:class:`.closed_loop.Ref` rows of ``ref`` at the sample times ``t``.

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


def reference_source(
    plan: ReferencePlan, model: CompiledModel, warm: int
) -> Callable[[int, int], Ref]:
    """``rows(k0, count)``: the :class:`.closed_loop.Ref` rows of run samples ``k0 .. k0 +
    count`` of ``plan``, planned when asked (see :func:`reference_rows`; ``tau_ff`` filled for
    the run's first ``warm`` samples)."""

    def rows(k0: int, count: int) -> Ref:
        seg = plan.rows(k0, count)
        return reference_rows(seg, seg.t, model, max(0, warm - k0))

    return rows


def controller_bundle(params: Any, state: Any, loop: Loop, model: CompiledModel, dt: float) -> Ctl:
    """A :class:`.closed_loop.Ctl` with fresh loop state and scratch on ``model``."""
    n, m = model.n_joints, model.n_arms
    z = [np.zeros(6 * m) for _ in range(4)]
    ls = LoopState(z[0], z[1], np.zeros(1), z[2], z[3], np.zeros((3, 3)))
    return Ctl(
        params, state, loop, ls, model.arrays, views(n, m, model.new_workspace()),
        np.zeros((6 * m, n)), np.zeros((6, 6)), np.zeros((6, n)), np.zeros((6, n)), float(dt),
    )  # fmt: skip


def open_loop(n: int, m: int) -> Loop:
    """A :class:`.closed_loop.Loop` with the internal-force loop and torque limits off."""
    z = np.zeros(6 * m)
    return Loop(PI_OFF, z, z, z, False, np.zeros(n), False, -1, -1, False, False, -1)


#: What the TDE history of Eq. 25 holds: the law's own torque tau_p ("planned", the paper's
#: Eq. 25) or the torque applied, tau_p + tau_I after the limit ("applied").
TDE_TORQUES = ("planned", "applied")


@dataclass
class PackedController:
    """Base of the compiled controllers: holds the model, reference and internal-force loop.

    Subclasses define :meth:`_bundles` returning their law's parameter and state bundles
    (the law is registered for the parameters' type) and the number of warm-start rows.

    ``tde_torque`` (one of :data:`TDE_TORQUES`) is what a TDE law's history of Eq. 25 holds:
    "planned" (default) is the paper's ``tau_p(t - delta)``; "applied" is the torque the
    plant received, ``tau_p + tau_I`` after the torque limit, so that ``N_hat`` no longer
    integrates the internal-force loop's torques (``docs/long_horizon.md``, part 1, stage 2).
    Only laws that registered an applied-torque hook (:func:`.closed_loop.register_law`)
    accept "applied".
    """

    model: System
    reference: JointReference | ReferencePlan
    internal: InternalForcePI = field(default_factory=InternalForcePI)
    tde_torque: str = "planned"
    _law: CompiledLaw | None = field(default=None, init=False, repr=False)
    _k: int = field(default=0, init=False, repr=False)
    _geom: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False)
    _cm: CompiledModel | None = field(default=None, init=False, repr=False, compare=False)

    tau_max: Any = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        """Validate every gain now, with the joints and arms of the controller's model: a
        bad value fails at construction, naming the gain, not when a run is packed. What
        depends on the plant and the control period is checked by :meth:`check`."""
        cm = self._model()
        n, m = cm.n_joints, cm.n_arms
        params, _, _ = self._bundles(n, m)
        if self.tde_torque not in TDE_TORQUES:
            raise ValueError(
                f"controller.tde_torque must be one of {list(TDE_TORQUES)}; got {self.tde_torque!r}"
            )
        if self.tde_torque == "applied" and not takes_applied_torque(type(params)):
            raise ValueError(
                f"controller.tde_torque = 'applied' needs a TDE law; {type(self).__name__} "
                "has no TDE history to feed (use 'planned')"
            )
        self.internal.arrays(m)
        if self.tau_max is not None:
            per_joint(self.tau_max, n, "tau_max")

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
        self._loop(plant, cm, dt)
        return cm

    def _bundles(self, n: int, m: int) -> tuple[Any, Any, int]:
        raise NotImplementedError

    def _logs(self, n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
        raise NotImplementedError

    def _loop(self, plant: CompiledModel, cm: CompiledModel, dt: float) -> Loop:
        n, m = cm.n_joints, cm.n_arms
        kp, ki, fd = self.internal.arrays(m, dt)
        mode = MODES[self.internal.mode]
        limit = self.tau_max is not None
        tmax = per_joint(self.tau_max, n, "tau_max") if limit else np.zeros(n)
        reuse = mode == PI_ALGEBRAIC and same_kinematics(plant, cm) and not limit
        logs = self._all_logs(n, m)
        o_ti = logs["tau_I"][0] if "tau_I" in logs else -1
        o_ef = logs["e_f"][0] if "e_f" in logs else -1
        o_fd = logs["f_Id"][0] if "f_Id" in logs else -1
        applied = self.tde_torque == "applied"
        target = self.internal.frame == "target"
        return Loop(mode, kp, ki, fd, limit, tmax, reuse, o_ti, o_ef, applied, target, o_fd)

    def _all_logs(self, n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
        """The law's logs, plus ``f_Id`` (6m,) after them when the internal-force reference
        turns with the target (``internal.frame = "target"``): the reference the PI used at
        each sample, which the experiments store as ``reference/internal_force``."""
        logs = self._logs(n, m)
        if self.internal.frame != "target":
            return logs
        end = max((o + int(np.prod(s)) for o, s, _ in logs.values()), default=0)
        return {**logs, "f_Id": (end, (6 * m,), "N, N m")}

    def compiled(self, plant: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        """The law and its bundles for the compiled loop (see :mod:`.closed_loop`)."""
        cm = self.check(plant, dt)
        n, m = cm.n_joints, cm.n_arms
        params, state, warm = self._bundles(n, m)
        loop = self._loop(plant, cm, dt)
        c = controller_bundle(params, state, loop, cm, dt)
        plan = self.reference
        if isinstance(plan, ReferencePlan):  # planned window by window as the run asks
            if t.size > plan.n_samples or (t.size and abs(t[-1] - (t.size - 1) * plan.dt) > 1e-9):
                raise ValueError("the reference must be sampled at the run's control samples")
            rows = reference_source(plan, cm, warm)
            law = CompiledLaw(c, None, cm, log=self._all_logs(n, m), rows=rows)
        else:
            ref = reference_rows(plan, t, cm, warm)
            law = CompiledLaw(c, ref, cm, log=self._all_logs(n, m))
        self._law = law
        return law

    # Python path: the same compiled law called one sample at a time
    def reset(self, model: CompiledModel, dt: float) -> None:
        if self.internal.mode == "algebraic":
            raise ValueError(
                "the 'algebraic' internal-force loop needs the plant inside the step: run this "
                "controller compiled (simulate(..., compiled=True), the default) or use "
                "InternalForcePI(mode='causal')"
            )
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
        if c.loop.pi_mode == PI_CAUSAL:
            # the wrenches were measured at the previous sample: split them with that
            # sample's geometry, as the compiled loop does
            geom = _ee_and_target(cm, x[: cm.nq])
            pe, pt = self._geom if self._geom is not None else geom
            self._geom = geom
            wi = np.zeros((m, 6))
            internal_force(np.ascontiguousarray(meas.wrenches), pe, pt, wi)
            u = np.zeros(6 * m)
            ef = np.zeros(6 * m)
            if c.loop.target_frame:
                force_reference(c, self._k)
            fd = c.lstate.fd if c.loop.target_frame else c.loop.f_d
            if c.loop.log_f_d >= 0:
                log[c.loop.log_f_d : c.loop.log_f_d + fd.size] = fd
            pi_update(c.loop, c.lstate, fd, wi.ravel(), self._dt, u, ef)
            tau = tau + c.Jg.T @ u
        if c.loop.tde_applied:
            feed_applied(c, self._k, tau)
        self._k += 1
        return tau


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

"""Common machinery of the controllers that run as the compiled "packed" law family."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..dynamics.closed_chain import closed_chain_inverse_dynamics
from ..dynamics.compiled import CompiledModel, compile_system
from ..model.system import System
from ..planning.joint_reference import JointReference
from . import kernels as K
from .base import CompiledLaw, Measurement
from .internal_force import MODES, InternalForcePI


def reference_table(
    ref: JointReference, t: np.ndarray, model: CompiledModel, warm: int
) -> np.ndarray:
    """Rows ``[theta_d, theta_dot_d, theta_ddot_d, tau_ff]`` at the sample times ``t``.

    ``tau_ff`` (the nominal model's closed-chain inverse dynamics on the reference) is
    filled for the first ``warm`` samples only: it warm-starts the TDE before delta of
    history exists.
    """
    n = ref.q.shape[1]
    K_ = t.size
    if ref.t.size < K_ or not np.allclose(ref.t[:K_], t, rtol=0, atol=1e-12):
        raise ValueError("the reference must be sampled at the run's control samples")
    tab = np.zeros((K_, 4 * n))
    tab[:, :n] = ref.q[:K_]
    tab[:, n : 2 * n] = ref.qd[:K_]
    tab[:, 2 * n : 3 * n] = ref.qdd[:K_]
    for k in range(min(warm, K_)):
        tab[k, 3 * n :] = closed_chain_inverse_dynamics(
            model, ref.configuration(k), ref.velocity(k), ref.qdd[k]
        )
    return tab


@dataclass
class PackedController:
    """Base of the compiled controllers: holds the model, reference and internal-force loop.

    Subclasses define :meth:`_pack` returning the law's packed parameters and state.
    """

    model: System
    reference: JointReference
    internal: InternalForcePI = field(default_factory=InternalForcePI)
    _law: CompiledLaw | None = field(default=None, init=False, repr=False)
    _k: int = field(default=0, init=False, repr=False)
    _geom: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False)

    def _pack(self, n: int, m: int, dt: float) -> tuple[np.ndarray, np.ndarray, int]:
        raise NotImplementedError

    def _logs(self, n: int, m: int, p: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
        return K.log_layout(n, p, m)

    def compiled(self, plant: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        """The law packed for the compiled loop (see :mod:`.kernels`)."""
        cm = compile_system(self.model)
        n, m = cm.n_joints, cm.n_arms
        if (n, m) != (plant.n_joints, plant.n_arms):
            raise ValueError(
                f"controller model {self.model.name!r} has {n} joints / {m} arms but the plant "
                f"has {plant.n_joints} / {plant.n_arms}"
            )
        cp, cs, warm = self._pack(n, m, dt)
        cp[11] = 1.0 if same_kinematics(plant, cm) else 0.0
        p = int(cp[6])
        ref = reference_table(self.reference, t, cm, warm)
        law = CompiledLaw(
            K.KIND_PACKED, cm, cp, cs, ref, log=self._logs(n, m, p), width=K.log_width(n, p, m)
        )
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
        self._t = self.reference.t
        self.compiled(model, dt, self.reference.t)
        self._k = 0
        self._geom = None

    def step(self, meas: Measurement) -> np.ndarray:
        law = self._law
        assert law is not None, "call reset() first"
        cm = law.model
        n, m = cm.n_joints, cm.n_arms
        x = np.concatenate(
            [meas.base_position, meas.base_quaternion, meas.q, meas.base_twist, meas.qd]
        )
        tau = np.zeros(n)
        log = np.zeros(law.log_size)
        Jg = np.zeros((6 * m, n))
        s = K.control_law(
            law.kind, cm.mf, cm.mi, cm.clf, law.params, law.state, self._k, meas.t, self._dt,
            x, law.ref, _views(cm), Jg, np.zeros((6, 6)), np.zeros((6, n)), np.zeros((6, n)),
            tau, log,
        )  # fmt: skip
        if s != 0:
            raise RuntimeError(f"control law failed with code {s}")
        if int(law.params[5]) == K.PI_CAUSAL:
            from ..dynamics.closed_chain_kernels import internal_force

            # the wrenches were measured at the previous sample: split them with that
            # sample's geometry, as the compiled loop does
            geom = _ee_and_target(cm, x[: cm.nq])
            pe, pt = self._geom if self._geom is not None else geom
            self._geom = geom
            wi = np.zeros((m, 6))
            internal_force(np.ascontiguousarray(meas.wrenches), pe, pt, wi)
            u = np.zeros(6 * m)
            ef = np.zeros(6 * m)
            K.pi_update(law.params, law.state, wi.ravel(), self._dt, u, ef)
            tau = tau + Jg.T @ u
        self._k += 1
        return tau


def same_kinematics(a: CompiledModel, b: CompiledModel) -> bool:
    """True if two compiled models have the same joint frames, end effectors and grasps
    (they may differ in masses and inertias)."""
    from ..dynamics import layout as L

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


def _views(cm: CompiledModel) -> Any:
    from ..dynamics.kernels import views

    return views(cm.n_joints, cm.n_arms, cm.ws)


def _ee_and_target(cm: CompiledModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from ..dynamics.kinematics import end_effector_poses

    ee = end_effector_poses(cm, q)
    T = ee[0] @ cm.grasps[0]
    return np.ascontiguousarray(ee[:, :3, 3]), np.ascontiguousarray(T[:3, 3])


def pi_arrays(internal: InternalForcePI, m: int, dt: float) -> dict[str, Any]:
    """Packed-law keywords of the internal-force loop."""
    kp, ki, fd = internal.arrays(m, dt)
    return {"pi_mode": MODES[internal.mode], "kp_f": kp, "ki_f": ki, "f_d": fd}

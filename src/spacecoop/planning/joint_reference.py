"""Joint references from the target trajectory through the GJM (Eq. 8-9), and the
consistent initial state of a run."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics.compiled import CompiledModel, compile_system
from ..dynamics.kinematics import base_pose, gjm, target_pose
from ..dynamics.rotations import rot_to_quat
from ..model.system import System
from . import kernels as K
from .trajectories import Trajectory, sample
from .trajectory import PaperHelix

#: Closed-loop correction gain of the planner [1/s]. The resolved rates alone drift by
#: the integration error only (~1e-13 per step with RK4 at 1 ms); the correction keeps the
#: planned end effectors on the grasp-consistent poses over long horizons without
#: changing the rates by more than that drift times the gain.
CLIK_GAIN = 20.0
#: J_g is declared singular below this ratio of smallest to largest singular value
#: (the paper's motion stays above 1e-2; the planner loses the trajectory near 1e-4).
SINGULAR_RATIO = 1e-3
#: Largest end-effector position error [m] the planned motion may show before it is
#: declared lost (a singularity the rates cannot pass).
POSE_TOLERANCE = 1e-6


class SingularReference(RuntimeError):
    """The GJM became (near) singular along the planned motion."""


@dataclass(frozen=True)
class JointReference:
    """Planned motion at the control samples (SI, inertial frame).

    Attributes
    ----------
    t : (K,) s
    q, qd, qdd : (K, n)
        Joint angle, rate and acceleration references.
    base : (K, 7)
        Base position and quaternion (w x y z) that the planned motion implies.
    base_twist : (K, 6)
        ``J_bm theta_dot``: [v of the base origin; w] at zero momentum.
    target_position, target_quaternion : (K, 3), (K, 4)
        Desired target pose; ``target_velocity``, ``target_acceleration`` (K, 3) its rates
        (the attitude is constant).
    planned_on : str
        Name of the system the reference was planned on.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    base: np.ndarray
    base_twist: np.ndarray
    target_position: np.ndarray
    target_quaternion: np.ndarray
    target_velocity: np.ndarray
    target_acceleration: np.ndarray
    planned_on: str

    def configuration(self, k: int) -> np.ndarray:
        """Full configuration [base pose; joints] at sample k."""
        return np.concatenate([self.base[k], self.q[k]])

    def velocity(self, k: int) -> np.ndarray:
        """Full velocity [base twist; joint rates] at sample k."""
        return np.concatenate([self.base_twist[k], self.qd[k]])


def _quat(R: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    rot_to_quat(np.ascontiguousarray(R), out)
    return out


def plan_joint_reference(
    system: System | CompiledModel,
    t: np.ndarray,
    trajectory: Trajectory | None = None,
    *,
    clik_gain: float = CLIK_GAIN,
    substeps: int = 1,
) -> JointReference:
    """Plan the joint references of ``trajectory`` on ``system`` at sample times ``t``.

    ``theta_dot_d = J_g^-1 (J_te V_t,d + K e)`` (Eq. 8-9, all arms stacked; ``e`` is the
    end-effector pose error w.r.t. the grasp-consistent pose, gain ``clik_gain``), integrated
    by RK4 together with the base pose it implies (``nu_b = J_bm theta_dot``), so the
    reference is consistent with zero total momentum. ``theta_ddot_d`` is the derivative of
    the rates along the planned flow, ``d/dt theta_dot(q(t), t)``, by a central difference
    of +-1e-6 s (error ~1e-9 rad/s^2, checked against a finer grid in the tests).

    Raises
    ------
    SingularReference
        If J_g is singular or near singular (ratio of singular values below
        ``SINGULAR_RATIO``, checked every 10 samples) or the planned end effectors leave
        their trajectory by more than ``POSE_TOLERANCE``; the message names the time and
        joint angles.
    """
    model = system if isinstance(system, CompiledModel) else compile_system(system)
    traj: Trajectory = PaperHelix() if trajectory is None else trajectory
    t = np.ascontiguousarray(t, dtype=float)
    if t.ndim != 1 or t.size < 1 or np.any(np.diff(t) <= 0):
        raise ValueError("t must be an increasing 1-D array of sample times")
    if not (np.isfinite(clik_gain) and clik_gain >= 0):
        raise ValueError(f"clik_gain must be >= 0; got {clik_gain!r}")
    q0 = model.initial_configuration()
    T0 = target_pose(model, q0)
    Tb0 = base_pose(q0)
    hp = traj.pack(Tb0[:3, :3].T @ (T0[:3, 3] - Tb0[:3, 3]), Tb0[:3, :3].T @ T0[:3, :3])
    K_ = t.size
    # NaN until the kernel writes a row: an early stop leaves rows unwritten, and the error
    # message must name a configuration the motion really reached.
    Q = np.full((K_, model.nq), np.nan)
    QD = np.zeros((K_, model.n_joints))
    QDD = np.zeros((K_, model.n_joints))
    VB = np.zeros((K_, 6))
    smin = np.ones(K_)
    pm = K.PlanModel(
        model.arrays, hp, T0[:3, 3].copy(), T0[:3, :3].copy(),
        np.ascontiguousarray(model.grasps), float(clik_gain), int(substeps), 10, POSE_TOLERANCE,
    )  # fmt: skip
    data = K.plan_data(model.n_joints, model.n_arms, model.new_workspace())
    done, status = K.plan(pm, data, q0, t, (Q, QD, QDD, VB, smin))
    bad = np.flatnonzero(smin[: done + 1] < SINGULAR_RATIO)
    if status != K.OK or bad.size:
        if bad.size:  # a checked sample, always written
            k, q_k = int(bad[0]), Q[int(bad[0])]
        else:  # the last sample written before the stop (q0 if none was)
            written = np.flatnonzero(np.isfinite(Q[: min(done, K_ - 1) + 1, 0]))
            k = int(written[-1]) if written.size else 0
            q_k = Q[k] if written.size else q0
        raise SingularReference(
            f"the GJM of {model.system.name!r} is singular at t = {t[k]:.6g} s "
            f"(joint angles {np.round(q_k[7:], 4).tolist()} rad); the reference cannot be "
            "planned through it"
        )
    P, R, V, W, A = target_motion(hp, t, Q, T0)
    return JointReference(
        t=t,
        q=Q[:, 7:].copy(),
        qd=QD,
        qdd=QDD,
        base=Q[:, :7].copy(),
        base_twist=VB,
        target_position=P,
        target_quaternion=np.array([_quat(Rk) for Rk in R])
        if np.ptp(R, axis=0).any()
        else np.tile(_quat(R[0]), (K_, 1)),
        target_velocity=V,
        target_acceleration=A,
        planned_on=model.system.name,
    )


def target_motion(
    hp: np.ndarray, t: np.ndarray, Q: np.ndarray, T0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Desired target position (K, 3), attitude (K, 3, 3), velocity, angular velocity and
    acceleration (K, 3) of the packed trajectory ``hp`` at the times ``t``, from the start
    pose ``T0`` (4x4) or, in the base frame, relative to the planned base poses ``Q[:, :7]``
    (velocities relative to the base, inertial axes)."""
    K_ = t.size
    P, V, W, A = (np.zeros((K_, 3)) for _ in range(4))
    R = np.zeros((K_, 3, 3))
    sample(hp, t, np.ascontiguousarray(Q), T0[:3, 3].copy(), T0[:3, :3].copy(), P, R, V, W, A)
    return P, R, V, W, A


def initial_state(plant: CompiledModel, ref: JointReference) -> np.ndarray:
    """State ``[q; nu]`` on the reference at its first sample with zero total momentum.

    The joints start at ``ref.q[0]`` with rates ``ref.qd[0]``; the base twist is the plant's
    own ``J_bm theta_dot`` (the physical base reacts with the plant's inertias, whatever
    model the reference was planned on).
    """
    q = ref.configuration(0)
    Jbm = gjm(plant, q)["Jbm"]
    return np.concatenate([q, Jbm @ ref.qd[0], ref.qd[0]])

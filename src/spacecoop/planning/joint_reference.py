"""Joint references from the target trajectory through the GJM (Eq. 8-9), and the
consistent initial state of a run."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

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
#: Gain [1/s] of the null-space pull to the start posture for redundant arms (more joints
#: than the 6 m task rows): a time constant of 0.5 s, slow against the paper's helix
#: (2 rad/s) so that it shapes the self-motion without fighting the task.
POSTURE_GAIN = 2.0


class JointLimitError(ValueError):
    """The planned motion leaves a joint's position or velocity limits."""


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
    :class:`ReferencePlan` plans the same motion window by window (bit for bit).

    With more joints than the 6 m task rows (7-joint arms) the rates are the least-norm
    solution plus a pull to the start posture in the null space of J_g (gain
    ``POSTURE_GAIN``), which leaves the end-effector motion unchanged.

    Parameters
    ----------
    system : System or CompiledModel
        The model the references are planned on (the plant's or the controller's).
    t : ndarray, shape (K,)
        Increasing sample times [s].
    trajectory : Trajectory, optional
        The target's desired motion; default the paper's helix (Eq. 50).
    clik_gain : float
        Gain of the end-effector pose correction [1/s].
    substeps : int
        RK4 steps per sample interval.

    Raises
    ------
    SingularReference
        If J_g is singular or near singular (ratio of singular values below
        ``SINGULAR_RATIO``, checked every 10 samples) or the planned end effectors leave
        their trajectory by more than ``POSE_TOLERANCE``; the message names the time and
        joint angles.
    JointLimitError
        If a planned joint angle or rate leaves the joint's limits (a URDF arm's
        ``<limit>``); the message names the joint, the time and by how much.
    """
    t = np.ascontiguousarray(t, dtype=float)
    if t.ndim != 1 or t.size < 1 or np.any(np.diff(t) <= 0):
        raise ValueError("t must be an increasing 1-D array of sample times")
    planner = _Planner(system, trajectory, clik_gain, substeps)
    return planner.reference(t, *planner.segment(planner.q0, 0, t))


class _Planner:
    """The compiled planner's constants and scratch for one (system, trajectory)."""

    def __init__(
        self,
        system: System | CompiledModel,
        trajectory: Trajectory | None,
        clik_gain: float,
        substeps: int,
    ) -> None:
        model = system if isinstance(system, CompiledModel) else compile_system(system)
        traj: Trajectory = PaperHelix() if trajectory is None else trajectory
        if not (np.isfinite(clik_gain) and clik_gain >= 0):
            raise ValueError(f"clik_gain must be >= 0; got {clik_gain!r}")
        self.model = model
        self.q0 = model.initial_configuration()
        self.T0 = target_pose(model, self.q0)
        Tb0 = base_pose(self.q0)
        R0 = Tb0[:3, :3]
        self.hp = traj.pack(R0.T @ (self.T0[:3, 3] - Tb0[:3, 3]), R0.T @ self.T0[:3, :3])
        self.pm = K.PlanModel(
            model.arrays, self.hp, self.T0[:3, 3].copy(), self.T0[:3, :3].copy(),
            np.ascontiguousarray(model.grasps), float(clik_gain), int(substeps), 10,
            POSE_TOLERANCE, np.ascontiguousarray(self.q0[7:]), POSTURE_GAIN,
        )  # fmt: skip
        joints = [(arm.name, j) for arm in model.system.arms for j in arm.joints]
        self.names = [f"{a}/{j.name}" if j.name else f"{a} joint {k + 1}"
                      for k, (a, j) in enumerate(joints)]  # fmt: skip
        self.lower = np.array([j.lower for _, j in joints])
        self.upper = np.array([j.upper for _, j in joints])
        self.speed = np.array([j.velocity for _, j in joints])
        self.data = K.plan_data(model.n_joints, model.n_arms, model.new_workspace())

    def segment(
        self, q0: np.ndarray, k0: int, t: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Q (K, nq), QD, QDD (K, n), VB (K, 6) from ``q0`` at ``t[0]``, run sample ``k0``."""
        model = self.model
        K_ = t.size
        # NaN until the kernel writes a row: an early stop leaves rows unwritten, and the
        # error message must name a configuration the motion really reached.
        Q = np.full((K_, model.nq), np.nan)
        QD = np.zeros((K_, model.n_joints))
        QDD = np.zeros((K_, model.n_joints))
        VB = np.zeros((K_, 6))
        smin = np.ones(K_)
        done, status = K.plan(self.pm, self.data, q0, int(k0), t, (Q, QD, QDD, VB, smin))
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
        self._check_limits(t, Q[:, 7:], QD)
        return Q, QD, QDD, VB

    def _check_limits(self, t: np.ndarray, q: np.ndarray, qd: np.ndarray) -> None:
        """JointLimitError at the first sample where a joint leaves its limits."""
        over = np.maximum(q - self.upper, self.lower - q)
        fast = np.abs(qd) - self.speed
        bad = (over > 0.0) | (fast > 0.0)
        if not bad.any():
            return
        k, j = np.argwhere(bad)[0]
        name = self.model.system.name
        if over[k, j] > 0.0:
            what = (f"position limits [{self.lower[j]:.6g}, {self.upper[j]:.6g}] rad by "
                    f"{over[k, j]:.3g} rad (q = {q[k, j]:.6g} rad)")  # fmt: skip
        else:
            what = (f"velocity limit {self.speed[j]:.6g} rad/s by {fast[k, j]:.3g} rad/s "
                    f"(q_dot = {qd[k, j]:.6g} rad/s)")  # fmt: skip
        raise JointLimitError(
            f"the reference planned on {name!r} leaves joint {self.names[j]!r} (q[{j}]) "
            f"{what} at t = {t[k]:.6g} s"
        )

    def reference(
        self, t: np.ndarray, Q: np.ndarray, QD: np.ndarray, QDD: np.ndarray, VB: np.ndarray
    ) -> JointReference:
        """The :class:`JointReference` of planned rows at the times ``t``."""
        K_ = t.size
        P, R, V, W, A = target_motion(self.hp, t, Q, self.T0)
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
            planned_on=self.model.system.name,
        )


#: Samples per window of :class:`ReferencePlan` (as the result file's chunks, so that a
#: streamed run's block of samples is one window).
PLAN_WINDOW = 4096


class ReferencePlan:
    """The joint reference of a run of ``n_samples`` at ``arange(n_samples) * dt``, planned
    window by window when asked, so that its memory does not grow with the duration.

    The planner's ODE state (the configuration at the next window's first sample) is carried
    from one window to the next; each window is planned up to and including the next
    window's first sample, whose configuration starts the next window. The rows are bit for
    bit those of :func:`plan_joint_reference` over the whole run (the same operations on the
    same numbers; tested). The last few windows are kept, so the controller and the result
    writer can read the same samples; a request for rows before them re-plans from t = 0.

    Parameters
    ----------
    system, trajectory, clik_gain, substeps
        As :func:`plan_joint_reference`.
    n_samples : int
        Samples of the run (>= 1).
    dt : float
        Sample period [s].
    window : int, default PLAN_WINDOW
        Samples planned at a time.
    explain : callable, optional
        Turns a :class:`SingularReference` into the message to raise (e.g. naming the case
        file and where the desired target is).

    Raises
    ------
    SingularReference
        From :meth:`rows`, when the motion cannot be planned through a window.
    """

    #: Windows kept in memory.
    KEEP = 3

    def __init__(
        self,
        system: System | CompiledModel,
        n_samples: int,
        dt: float,
        trajectory: Trajectory | None = None,
        *,
        clik_gain: float = CLIK_GAIN,
        substeps: int = 1,
        window: int = PLAN_WINDOW,
        explain: Callable[[SingularReference], str] | None = None,
    ) -> None:
        if isinstance(n_samples, bool) or int(n_samples) != n_samples or n_samples < 1:
            raise ValueError(f"n_samples must be a whole number >= 1; got {n_samples!r}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds; got {dt!r}")
        if isinstance(window, bool) or int(window) != window or window < 1:
            raise ValueError(f"window must be a whole number >= 1; got {window!r}")
        self._planner = _Planner(system, trajectory, clik_gain, substeps)
        self.n_samples, self.dt, self.window = int(n_samples), float(dt), int(window)
        self.planned_on = self._planner.model.system.name
        self._explain = explain
        self._windows: dict[int, JointReference] = {}
        self._next = 0  # the window the planner integrates next
        self._q = self._planner.q0.copy()  # the planner's state at that window's start

    @property
    def t(self) -> np.ndarray:
        """All sample times [s] (for callers that need the whole run, e.g. the Python path)."""
        return np.arange(self.n_samples) * self.dt

    def _plan_window(self) -> None:
        w, size = self._next, self.window
        a = w * size
        b = min(a + size, self.n_samples)
        stop = min(b + 1, self.n_samples)  # one sample more: the next window's start state
        t = np.arange(a, stop) * self.dt
        try:
            Q, QD, QDD, VB = self._planner.segment(self._q, a, t)
        except SingularReference as exc:
            if self._explain is None:
                raise
            raise SingularReference(self._explain(exc)) from None
        rows = b - a
        if stop > b:
            self._q = Q[rows].copy()
        self._windows[w] = self._planner.reference(
            t[:rows], Q[:rows], QD[:rows].copy(), QDD[:rows].copy(), VB[:rows].copy()
        )
        self._next = w + 1
        for old in [k for k in self._windows if k <= w - self.KEEP]:
            del self._windows[old]

    def _get(self, w: int) -> JointReference:
        if w not in self._windows and w < self._next:  # before the kept windows: start over
            self._windows.clear()
            self._next, self._q = 0, self._planner.q0.copy()
        while w not in self._windows:
            self._plan_window()
        return self._windows[w]

    def rows(self, k0: int, count: int) -> JointReference:
        """The reference of run samples ``k0 .. k0 + count`` (``0 <= k0``, ``k0 + count <=
        n_samples``, ``count >= 1``)."""
        k0, count = int(k0), int(count)
        if not (0 <= k0 and count >= 1 and k0 + count <= self.n_samples):
            raise ValueError(
                f"rows {k0} .. {k0 + count} are outside the run's {self.n_samples} samples"
            )
        first, last = k0 // self.window, (k0 + count - 1) // self.window
        parts = []
        for w in range(first, last + 1):
            ref = self._get(w)
            lo = max(k0 - w * self.window, 0)
            hi = min(k0 + count - w * self.window, ref.t.size)
            parts.append((ref, lo, hi))
        if len(parts) == 1:
            ref, lo, hi = parts[0]
            return _slice(ref, lo, hi)
        return _concat([_slice(ref, lo, hi) for ref, lo, hi in parts])

    def whole(self) -> JointReference:
        """The reference of the whole run (memory grows with the duration)."""
        return self.rows(0, self.n_samples)


def _arrays(ref: JointReference) -> list[str]:
    return [f.name for f in dataclasses.fields(ref) if isinstance(getattr(ref, f.name), np.ndarray)]


def _slice(ref: JointReference, lo: int, hi: int) -> JointReference:
    """Rows ``lo .. hi`` of ``ref`` (views)."""
    rows: dict[str, Any] = {k: getattr(ref, k)[lo:hi] for k in _arrays(ref)}
    return dataclasses.replace(ref, **rows)


def _concat(parts: list[JointReference]) -> JointReference:
    rows: dict[str, Any] = {k: np.concatenate([getattr(p, k) for p in parts])
                            for k in _arrays(parts[0])}  # fmt: skip
    return dataclasses.replace(parts[0], **rows)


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

    Parameters
    ----------
    plant : CompiledModel
        The plant's model (its J_bm gives the base twist).
    ref : JointReference
        The planned reference.
    """
    q = ref.configuration(0)
    Jbm = gjm(plant, q)["Jbm"]
    return np.concatenate([q, Jbm @ ref.qd[0], ref.qd[0]])

"""Projected TDE + adaptive fuzzy integral sliding mode (``pismc``): a Python prototype.

The paper's surface (Eq. 29) puts one integral sliding variable on each of the n joints, but
the closed chain has only n - 6 (m - 1) degrees of freedom: the part of ``s`` outside the
null space of the closure Jacobian ``C`` (:mod:`spacecoop.dynamics.closure`) can never be
removed by the plant, and it grows (``docs/long_horizon.md``). This law keeps every signal in
the realisable subspace instead. With ``N = E - B B^T`` the projector onto ``null(C)`` at the
measured configuration (the controller's model):

    e = N (theta_d - theta),  e_dot = N (theta_dot_d - theta_dot),
    z_k = N (z_{k-1} + h (e_k + e_{k-1}) / 2),          (int e, re-projected every sample)
    s = N (e_dot + K1 e + K2 z - c0)                     (c0 makes s(0) = 0, Eq. 29)
    tau_p = N [Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat + Lambda1 f_hat(s | r) + Lambda2 s]
    r_i' = s_i P_i(s_i)                                  (Eq. 37 / 38b on the projected s)

``N_hat = tau_p(t - delta) - Hbar theta_ddot(t - delta)`` (Eq. 25, velocity estimator as in
:class:`~spacecoop.control.tde.TDE`). The torque projection matters as much as the surface's:
``range(B) = J_g^T (internal wrenches)`` are exactly the torques that move nothing, so
``tau_p`` carries no internal force and the TDE has nothing to integrate along them (the
growth mechanism of ``docs/long_horizon.md``, part 1, stage 2).

Internal force (replaces Eq. 39's loop): ``tau_I = J_g^T u`` with u projected onto the
internal wrenches at the measured geometry, ``u_k = f_Id - X_k + K_p e_f + K_i int e_f`` where
``X_k = f_I,meas(k-1) - u_{k-1}`` is the internal force not due to u (friction reaction,
velocity terms) seen at the previous sample and ``e_f = f_Id - f_I,meas(k-1)``. The wrist
sensors are read one sample late, so the loop is ``E_k = dX_k - K_p E_{k-1} + K_i z_k``:
stable for ``|K_p| < 1`` and ``K_i h < 2 (1 - K_p)`` (defaults K_p = 0, K_i = 100; Table 3's
K_p = 10 needs the algebraic loop of the compiled laws).

Lyapunov argument (replaces the paper's Eq. 40-48, which assumes every component of s can be
driven by tau). Project the reduced dynamics Eq. 21 with N: ``N J_g^T f_I = 0``, so
``N (H theta_ddot + N_) = N (tau_p + tau_I - tau_f - tau_d)`` and ``N tau_I = 0``. With the
TDE, ``N (H_bar theta_ddot) = N (H_bar theta_ddot* ) + N eps`` where ``eps`` is the TDE error
(bounded for delta small, as in Eq. 26-28), so along the motion
``N H_bar s_dot = -N (Lambda1 f_hat + Lambda2 s) + N eps + w``, ``w = H_bar N_dot (...)``
the drift of the subspace, bounded by ``|theta_dot|`` times the signals. Take
``V = 1/2 s^T Hbar s + Lambda1 / 2 sum_i r~_i^T r~_i`` with ``r~ = r* - r`` and ``r*`` the
optimal consequents of Eq. 43. Since s lies in ``null(C)``, ``s^T N = s^T``, and the paper's
steps (Eq. 44-48) go through on the 6-D subspace: ``V_dot <= -Lambda2 |s|^2 + |s| (|eps| +
|w| + Lambda1 |f_hat(s | r*) - f*|)``, negative outside a ball whose radius is the bound of
the TDE error, the subspace drift and the fuzzy approximation error over Lambda2. The
paper's argument fails for the per-joint surface precisely because ``B^T s_dot`` does not
depend on tau: ``V_dot`` has a term ``(B^T s)^T B^T s_dot`` that no gain can make negative.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..dynamics.closed_chain import closed_chain_inverse_dynamics
from ..dynamics.closed_chain_kernels import internal_force
from ..dynamics.closure import closure_basis
from ..dynamics.compiled import CompiledModel, compile_system
from ..dynamics.kinematics import end_effector_poses, gjm
from ..model.system import System
from ..planning.joint_reference import JointReference
from .afismc import LAMBDA2_PAPER, FuzzySets
from .base import Measurement
from .gains import per_joint
from .internal_force import paper_f_id
from .tde import HBAR_PAPER, K1_PAPER, K2_PAPER

#: Case B's Lambda1 (Section 4.2) on every joint.
LAMBDA1_B = 400.0


@dataclass
class ProjectedISMC:
    """TDE + projected adaptive fuzzy integral sliding mode (see the module docstring).

    Parameters
    ----------
    model : System
        The controller's model of the robot.
    reference : JointReference
        The planned motion (joint references on the control samples).
    hbar, k1, k2, lambda1, lambda2 : float or sequence of n floats
        As Table 3 / Section 4.2 (Lambda1 = 400 by default).
    fuzzy : FuzzySets
        Eq. 34-36, the defaults of :class:`~spacecoop.control.afismc.FuzzySets`.
    delay_steps : int
        TDE delay in control periods.
    kp_f, ki_f : float
        Internal-force loop gains (stable for ``|kp_f| < 1``, ``ki_f h < 2 (1 - kp_f)``).
    f_id : sequence of 6m floats, optional
        Internal-force reference [N, N m] (default: Section 4's).
    """

    model: System
    reference: JointReference
    hbar: float | tuple[float, ...] = HBAR_PAPER
    k1: float | tuple[float, ...] = K1_PAPER
    k2: float | tuple[float, ...] = K2_PAPER
    lambda1: float | tuple[float, ...] = LAMBDA1_B
    lambda2: float | tuple[float, ...] = LAMBDA2_PAPER
    fuzzy: FuzzySets = field(default_factory=FuzzySets)
    delay_steps: int = 1
    kp_f: float = 0.0
    ki_f: float = 100.0
    f_id: tuple[float, ...] | None = None
    #: per-sample log: the projected s (n,) and the internal-force error e_f (6m,)
    log: dict[str, list[np.ndarray]] = field(default_factory=dict, init=False, repr=False)

    def reset(self, model: CompiledModel, dt: float) -> None:
        cm = compile_system(self.model)
        n, m = cm.n_joints, cm.n_arms
        if (n, m) != (model.n_joints, model.n_arms):
            raise ValueError("the controller's model and the plant differ in joints or arms")
        if not (abs(self.kp_f) < 1.0 and 0.0 <= self.ki_f * dt < 2.0 * (1.0 - self.kp_f)):
            raise ValueError(
                "ProjectedISMC: the one-sample-delayed internal-force loop needs |kp_f| < 1 and "
                f"0 <= ki_f * dt < 2 (1 - kp_f); got kp_f = {self.kp_f}, ki_f = {self.ki_f}"
            )
        self._cm, self._dt, self._n, self._m = cm, dt, n, m
        self._hbar = per_joint(self.hbar, n, "hbar")
        self._k1 = per_joint(self.k1, n, "K1")
        self._k2 = per_joint(self.k2, n, "K2")
        self._l1 = per_joint(self.lambda1, n, "Lambda1")
        self._l2 = per_joint(self.lambda2, n, "Lambda2")
        self._c = self.fuzzy.centres()
        self._r = np.full((n, self.fuzzy.sets), float(self.fuzzy.r0))
        fd = np.asarray(self.f_id if self.f_id is not None else paper_f_id(m), dtype=float)
        if fd.shape != (6 * m,):
            raise ValueError(f"f_id must be {6 * m} numbers; got {self.f_id!r}")
        self._fd = fd
        self._k = 0
        self._z = np.zeros(n)
        self._e_prev = np.zeros(n)
        self._c0: np.ndarray | None = None
        self._u_prev = np.zeros(6 * m)
        self._zf = np.zeros(6 * m)
        self._geom: tuple[np.ndarray, np.ndarray] | None = None
        D = self.delay_steps + 1
        self._qd_hist = np.zeros((D, n))
        self._tau_hist = np.zeros((D, n))
        ref = self.reference
        self._tau0 = closed_chain_inverse_dynamics(cm, ref.configuration(0), ref.velocity(0),
                                                   ref.qdd[0])  # fmt: skip
        self.log = {"s": [], "e_f": []}

    def step(self, meas: Measurement) -> np.ndarray:
        cm, m, dt, k = self._cm, self._m, self._dt, self._k
        ref = self.reference
        q = np.concatenate([meas.base_position, meas.base_quaternion, meas.q])
        Jg = gjm(cm, q)["Jg"]
        B = closure_basis(cm, q, Jg)

        def proj(v: np.ndarray) -> np.ndarray:
            return np.asarray(v - B @ (B.T @ v))

        e = proj(ref.q[k] - meas.q)
        ed = proj(ref.qd[k] - meas.qd)
        if k == 0:
            self._z[:] = 0.0
            self._c0 = ed + self._k1 * e
        else:
            self._z = proj(self._z + 0.5 * dt * (e + self._e_prev))
        self._e_prev = e
        assert self._c0 is not None
        s = proj(ed + self._k1 * e + self._k2 * self._z - self._c0)
        # TDE, Eq. 25, forward velocity difference paired with the torque that acted
        d = self.delay_steps
        D = d + 1
        self._qd_hist[k % D] = meas.qd
        if k >= d:
            acc = (self._qd_hist[(k - d + 1) % D] - self._qd_hist[(k - d) % D]) / dt
            nhat = self._tau_hist[(k - d) % D] - self._hbar * acc
        else:
            nhat = self._tau0 - self._hbar * ref.qdd[k]
        # fuzzy robust term, Eq. 35-38, on the projected s
        z2 = 0.5 * ((s[:, None] - self._c[None, :]) / self.fuzzy.width) ** 2
        mu = np.exp(-(z2 - z2.min(axis=1, keepdims=True)))
        P = mu / mu.sum(axis=1, keepdims=True)
        fhat = np.sum(self._r * P, axis=1)
        self._r += dt * s[:, None] * P
        tau_p = proj(
            self._hbar * (ref.qdd[k] + self._k1 * ed + self._k2 * e)
            + nhat + self._l1 * fhat + self._l2 * s
        )  # fmt: skip
        self._tau_hist[k % D] = tau_p
        # internal force, one sample late from the wrist sensors
        ee = end_effector_poses(cm, q)
        geom = (
            np.ascontiguousarray(ee[:, :3, 3]),
            np.ascontiguousarray((ee[0] @ cm.grasps[0])[:3, 3]),
        )
        pe_prev, pt_prev = self._geom if self._geom is not None else geom
        self._geom = geom
        wi = np.zeros((m, 6))
        internal_force(np.ascontiguousarray(meas.wrenches), pe_prev, pt_prev, wi)
        f_meas = wi.ravel()
        if k == 0:
            x_hat = np.zeros(6 * m)
            ef = np.zeros(6 * m)
        else:
            x_hat = f_meas - self._u_prev
            ef = self._fd - f_meas
        self._zf += dt * ef
        u = self._fd - x_hat + self.kp_f * ef + self.ki_f * self._zf
        ui = np.zeros((m, 6))
        internal_force(np.ascontiguousarray(u.reshape(m, 6)), geom[0], geom[1], ui)
        u = ui.ravel()
        self._u_prev = u
        self.log["s"].append(s)
        self.log["e_f"].append(ef)
        self._k += 1
        return np.asarray(tau_p + Jg.T @ u)

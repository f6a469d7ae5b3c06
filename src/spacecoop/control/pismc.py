"""Projected TDE + adaptive fuzzy integral sliding mode control (``pismc``).

The paper's surface (Eq. 29) puts one integral sliding variable on each of the n joints, but
the closed chain has only n - 6 (m - 1) degrees of freedom: the part of ``s`` outside the
null space of the closure Jacobian ``C = (E - J_te J_te^+) J_g`` (:mod:`spacecoop.dynamics.
closure`) can never be removed by the plant, and it grows (``docs/long_horizon.md``). This
law keeps every signal in the realisable subspace instead. With ``N = E - B^T B`` the
projector onto ``null(C)`` at the measured configuration (the controller's model; ``B`` the
orthonormal basis of ``range(C^T)``, rebuilt every control period by
:func:`~spacecoop.dynamics.closure.closure_basis_into`):

    e = N (theta_d - theta),  e_dot = N (theta_dot_d - theta_dot),
    z_k = N (z_{k-1} + h (e_k + e_{k-1}) / 2),          (int e, re-projected every sample)
    s = N (e_dot + K1 e + K2 z - c0)                     (c0 makes s(0) = 0, Eq. 29)
    tau_p = N [Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat + Lambda1 f_hat(s | r) + Lambda2 s]
    r_i' = s_i P_i(s_i)                                  (Eq. 37 / 38b on the projected s)

``N_hat = tau(t - delta) - Hbar theta_ddot(t - delta)`` is Eq. 25 with the velocity or
position estimator of :class:`~spacecoop.control.tde.TDE`, ``tau`` the law's ``tau_p``
("planned") or the applied torque ("applied", ``controller.tde_torque``). The torque
projection matters as much as the surface's: ``range(B^T) = J_g^T (internal wrenches)`` are
exactly the torques that move nothing, so ``tau_p`` carries no internal force and the TDE
has nothing to integrate along them (the growth mechanism of ``docs/long_horizon.md``,
part 1, stage 2).

Optional slow outer loop (``pose_loop``, :mod:`.pose_loop`; off by default): the measured
target error of Eq. 51 shifts the reference, ``theta_d + dtheta`` and ``theta_dot_d +
dtheta_dot`` in place of ``theta_d``, ``theta_dot_d`` above, ``dtheta_dot = J_g^-1 J_te K_x
e_x``; the shifted errors are projected like the planned ones. It removes the drift of the
target that the free base's geometric phase causes and that no joint-space error shows
(``docs/long_horizon.md``, part 7).

Internal force: the closed loop's PI of Eq. 39 (:mod:`.internal_force`), in the "algebraic"
mode of the paper's cases (Table 3's K_p = 10, K_i = 100): ``tau = tau_p + J_g^T u`` with
``u`` solved against the internal force ``tau_p`` produces at this instant. With ``tau_p``
projected by ``N`` that internal force holds only what no joint torque commands (velocity
terms, friction and disturbance reactions, the model error), so the PI has no
law-generated ramp to chase.

Lyapunov argument (replaces the paper's Eq. 40-48, which assumes every component of s can be
driven by tau). Project the reduced dynamics Eq. 21 with N: ``N J_g^T f_I = 0``, so
``N (H theta_ddot + N_) = N (tau_p + tau_I - tau_f - tau_d)`` and ``N tau_I = 0``. With the
TDE, ``N (Hbar theta_ddot) = N (Hbar theta_ddot*) + N eps`` where ``eps`` is the TDE error
(bounded for delta small, as in Eq. 26-28), so along the motion ``N Hbar s_dot = -N
(Lambda1 f_hat + Lambda2 s) + N eps + w`` with ``w = Hbar N_dot (...)`` the drift of the
subspace, bounded by ``|theta_dot|`` times the signals. Take ``V = 1/2 s^T Hbar s +
Lambda1 / 2 sum_i r~_i^T r~_i`` with ``r~ = r* - r`` and ``r*`` the optimal consequents of
Eq. 43. Since s lies in ``null(C)``, ``s^T N = s^T``, and the paper's steps (Eq. 44-48) go
through on the realisable subspace: ``V_dot <= -Lambda2 |s|^2 + |s| (|eps| + |w| + Lambda1
|f_hat(s | r*) - f*|)``, negative outside a ball whose radius is the bound of the TDE error,
the subspace drift and the fuzzy approximation error over Lambda2. (As in the paper,
Hbar and the gains are diagonal, so ``Hbar`` does not commute with N: the step ``s^T Hbar
N = s^T Hbar`` holds only to the extent Hbar is close to a multiple of E on null(C); the
residual enters ``w``.) The argument fails for the per-joint surface precisely because
``B s_dot`` does not depend on tau: ``V_dot`` has a term ``(B s)^T B s_dot`` that no gain
can make negative.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .._jit import exact
from ..dynamics.closure import closure_basis_into, project_out
from ..dynamics.compiled import CompiledModel
from ..dynamics.entry import gjm_into, prepare_views
from ..dynamics.layout import joint_angle, joint_rate, nq_of
from .afismc import TDEAFISMC, AFISMCParams, AFISMCState, fuzzy_term
from .base import CompiledLaw
from .closed_loop import SINGULAR_GJM, register_law
from .pose_loop import (
    PoseLoop,
    PoseLoopParams,
    PoseLoopState,
    pose_loop_bundles,
    pose_shift,
    with_pose_rows,
)
from .tde import tde_joint, tde_sample, tde_store, tde_store_applied


class PISMCParams(NamedTuple):
    """Compiled parameters of TDE + projected AFISMC: those of AFISMC (gains, fuzzy sets,
    TDE), under their own type so that the closed loop finds :func:`pismc_law`, and the
    outer loop's."""

    base: AFISMCParams
    pose: PoseLoopParams


class PISMCState(NamedTuple):
    """Compiled state of TDE + projected AFISMC: AFISMC's (TDE history, consequents r)
    plus the projected integral and fixed-size scratch (no allocation in the loop)."""

    base: AFISMCState
    z: np.ndarray  # (n,) projected trapezoidal integral of e [rad s]
    c0: np.ndarray  # (n,) e_dot(0) + K1 e(0), so that s(0) = 0
    e_prev: np.ndarray  # (n,) projected e at the previous sample
    B: np.ndarray  # (r, n) scratch: orthonormal basis of range(C^T), r = 6 (m - 1)
    pe: np.ndarray  # (m, 3) scratch: end-effector origins
    y: np.ndarray  # (r,) scratch: coefficients of a projection
    e: np.ndarray  # (n,) scratch: projected e
    ed: np.ndarray  # (n,) scratch: projected e_dot
    s: np.ndarray  # (n,) scratch: projected s
    w: np.ndarray  # (n,) scratch: tau_p before its projection
    nhat: np.ndarray  # (n,) scratch: N_hat
    pose: PoseLoopState  # the outer loop's shift of the reference (empty when it is off)


@exact
def pismc_law(c, k, kg, x, ref, tau, log):
    """``tau_p`` of the projected law (module docstring); leaves the GJM in ``c.Jg``."""
    p = c.params.base
    st = c.state
    ab = st.base
    tp = p.tde
    n = tau.shape[0]
    nq = nq_of(n)
    dt = c.dt
    B, y, e, ed, s, w, nhat, z = st.B, st.y, st.e, st.ed, st.s, st.w, st.nhat, st.z
    mf, mi, _ = c.model
    q = x[:nq]
    prepare_views(mf, mi, q, c.vw)
    if not gjm_into(mf, mi, q, c.vw, c.H1, c.H2, c.Jbm, c.Jg):
        return SINGULAR_GJM
    if not closure_basis_into(mf, mi, c.vw, c.Jg, B, st.pe):
        return SINGULAR_GJM
    tde_sample(ab.tde, kg, x)
    pp = c.params.pose
    if pp.on:
        ps = st.pose
        if not pose_shift(pp, ps, c, ref, k, kg, log):
            return SINGULAR_GJM
        for j in range(n):
            e[j] = (ref.q[k, j] + ps.dq[j]) - joint_angle(x, j)
            ed[j] = (ref.qd[k, j] + ps.dqd[j]) - joint_rate(x, n, j)
    else:
        for j in range(n):
            e[j] = ref.q[k, j] - joint_angle(x, j)
            ed[j] = ref.qd[k, j] - joint_rate(x, n, j)
    project_out(B, e, y)
    project_out(B, ed, y)
    if kg == 0:
        for j in range(n):
            z[j] = 0.0
            st.c0[j] = ed[j] + tp.k1[j] * e[j]
    else:
        for j in range(n):
            z[j] += 0.5 * dt * (e[j] + st.e_prev[j])
        # re-projected every sample: the subspace turns with the configuration, and the
        # part of z it leaves behind is exactly what the per-joint surface accumulates
        project_out(B, z, y)
    for j in range(n):
        st.e_prev[j] = e[j]
        s[j] = ed[j] + tp.k1[j] * e[j] + tp.k2[j] * z[j] - st.c0[j]
    project_out(B, s, y)
    for j in range(n):
        # only N_hat (Eq. 25) of the per-joint TDE: its s and equivalent torque are the
        # unprojected ones of Eq. 29-30
        _, nh, _ = tde_joint(tp, ab.tde, k, kg, dt, x, ref, j)
        nhat[j] = nh
        w[j] = tp.hbar[j] * (ref.qdd[k, j] + tp.k1[j] * ed[j] + tp.k2[j] * e[j]) + nh
        w[j] += fuzzy_term(p, ab, j, s[j], dt, log)
    project_out(B, w, y)
    for j in range(n):
        tde_store(ab.tde, kg, j, s[j], nhat[j], w[j], tau, log)
    return 0


@exact
def pismc_applied(c, kg, tau):
    """Applied-torque hook (:func:`.closed_loop.register_law`) on the TDE part of the state."""
    tde_store_applied(c.state.base.tde, kg, tau)


register_law(PISMCParams, pismc_law, pismc_applied, fills_gjm=True)


@dataclass
class TDEPISMC(TDEAFISMC):
    """TDE + projected adaptive fuzzy integral sliding mode (module docstring): AFISMC's
    gains, fuzzy sets and TDE (Eq. 25, 29, 34-38) with ``e``, ``int e``, ``s`` and
    ``tau_p`` projected onto the loop-consistent joint motions; plus the PI internal-force
    loop (Eq. 39), ``tau = tau_p + tau_I``. Logs as :class:`~.afismc.TDEAFISMC` (``s`` is
    the projected one), plus ``dtheta`` (n,) [rad] with the outer loop on.

    Parameters
    ----------
    pose_loop : PoseLoop, optional
        The slow outer loop on the measured target pose (:mod:`.pose_loop`); None (default):
        off, the law of the module docstring without it.
    """

    pose_loop: PoseLoop | None = None

    def _bundles(self, n: int, m: int) -> tuple[Any, Any, int]:
        params, state, warm = super()._bundles(n, m)
        r = 6 * (m - 1)
        z = [np.zeros(n) for _ in range(8)]
        log_dq = self._logs(n, m)["dtheta"][0] if self.pose_loop is not None else -1
        pp, ps = pose_loop_bundles(self.pose_loop, n, m, log_dq)
        return PISMCParams(params, pp), PISMCState(
            state, z[0], z[1], z[2], np.zeros((r, n)), np.zeros((m, 3)), np.zeros(r), z[3], z[4],
            z[5], z[6], z[7], ps,
        ), warm  # fmt: skip

    def _logs(self, n: int, m: int) -> dict[str, tuple[int, tuple[int, ...], str]]:
        logs = super()._logs(n, m)
        if self.pose_loop is None:
            return logs
        end = max(o + int(np.prod(s)) for o, s, _ in logs.values())
        return {**logs, "dtheta": (end, (n,), "rad")}

    def compiled(self, plant: CompiledModel, dt: float, t: np.ndarray) -> CompiledLaw:
        """The law, with the target pose rows of the reference when the outer loop is on."""
        law = super().compiled(plant, dt, t)
        return law if self.pose_loop is None else with_pose_rows(law, self.reference)

"""Projected TDE + adaptive fuzzy integral sliding mode control (``pismc``, spacecoop's own).

The paper's surface (Eq. 29) puts one integral sliding variable on each of the n joints, but
the closed chain has only n - 6 (m - 1) degrees of freedom: the part of ``s`` outside the
null space of the closure Jacobian ``C = (E - J_te J_te^+) J_g`` (:mod:`spacecoop.dynamics.
closure`) can never be removed by the plant, and it grows (``docs/long_horizon.md``). This
law keeps every signal in the realisable subspace instead. With ``N = E - B^T B`` the
projector onto ``null(C)`` at the measured configuration (``B`` the orthonormal basis of
``range(C^T)``, rebuilt every control period by
:func:`~spacecoop.dynamics.closure.closure_basis_into`):

    e = N (theta_d - theta),  e_dot = N (theta_dot_d - theta_dot),
    z_k = N (z_{k-1} + h (e_k + e_{k-1}) / 2),          (int e, re-projected every sample)
    s = N (e_dot + K1 e + K2 z - c0)                     (c0 makes s(0) = 0, Eq. 29)
    tau_p = N [Hbar (theta_ddot_d + K1 e_dot + K2 e) + N_hat + Lambda1 f_hat(s | r) + Lambda2 s]
    r_i' = s_i P_i(s_i)                                  (Eq. 37 / 38b on the projected s)

with AFISMC's keys (:mod:`.afismc`) and the PI of Eq. 39 around it. Why the torque is
projected too, and the Lyapunov argument that replaces the paper's Eq. 40-48:
``docs/laws/pismc.md``.

Optional slow outer loop (``[controller.pose_loop]``, :mod:`.pose_loop`; off by default): the
measured target error of Eq. 51 shifts the reference, ``theta_d + dtheta`` and
``theta_dot_d + dtheta_dot`` in place of ``theta_d``, ``theta_dot_d`` above, ``dtheta_dot =
J_g^-1 J_te K_x e_x``; the shifted errors are projected like the planned ones. It removes the
drift of the target that the free base's geometric phase causes and that no joint-space
error shows (``docs/long_horizon.md``, part 7).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..._jit import exact
from ...dynamics.closure import closure_basis_into, project_out
from ...dynamics.entry import gjm_into, prepare_views
from ...dynamics.layout import joint_angle, joint_rate, nq_of
from ...sim.kernels import SINGULAR_GJM
from ..keys import Values
from ..law import Law, LogLayout
from .afismc import (
    AFISMC_KEYS,
    AFISMCParams,
    AFISMCState,
    afismc_logs,
    afismc_params,
    afismc_state,
    fuzzy_term,
)
from .pose_loop import POSE_LOOP_KEYS, PoseLoopParams, PoseLoopState, pose_loop_bundles, pose_shift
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
    prepare_views(mf, mi, q, c.kin)
    if not gjm_into(mf, mi, q, c.kin, c.H1, c.H2, c.Jbm, c.Jg):
        return SINGULAR_GJM
    if not closure_basis_into(mf, mi, c.kin, c.Jg, B, st.pe):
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
    """Applied-torque hook (:func:`..loop.register_law`) on the TDE part of the state."""
    tde_store_applied(c.state.base.tde, kg, tau)


def pismc_logs(v: Values) -> LogLayout:
    """AFISMC's logs (``s`` is the projected one), and ``dtheta`` (n,) [rad] after them with
    the outer loop on."""
    logs = afismc_logs(v)
    if v["pose_loop.Kx"] is None:
        return logs
    end = max(o + int(np.prod(s)) for o, s, _ in logs.values())
    return {**logs, "dtheta": (end, (v.n,), "rad")}


def pismc_params(v: Values) -> PISMCParams:
    """AFISMC's parameters and the outer loop's (off without ``pose_loop.Kx``)."""
    logs = pismc_logs(v)
    log_dq = logs["dtheta"][0] if "dtheta" in logs else -1
    pp, _ = pose_loop_bundles(v["pose_loop.Kx"], v.n, v.m, log_dq)
    return PISMCParams(afismc_params(v), pp)


def pismc_state(v: Values) -> tuple[PISMCState, int]:
    """AFISMC's state, the projected integral, the fixed-size scratch and the outer loop's."""
    state, warm = afismc_state(v)
    n, r = v.n, 6 * (v.m - 1)
    z = [np.zeros(n) for _ in range(8)]
    _, ps = pose_loop_bundles(v["pose_loop.Kx"], n, v.m, -1)
    return PISMCState(
        state, z[0], z[1], z[2], np.zeros((r, n)), np.zeros((v.m, 3)), np.zeros(r), z[3], z[4],
        z[5], z[6], z[7], ps,
    ), warm  # fmt: skip


#: TDE + projected adaptive fuzzy integral sliding mode (module docstring): AFISMC's gains,
#: fuzzy sets and TDE with ``e``, ``int e``, ``s`` and ``tau_p`` projected onto the
#: loop-consistent joint motions; logs as AFISMC (``s`` is the projected one), plus
#: ``dtheta`` with the outer loop on, which tracks the target pose rows of the reference.
PISMC = Law(
    name="pismc", function=pismc_law, params_type=PISMCParams,
    keys={**AFISMC_KEYS, **POSE_LOOP_KEYS}, params=pismc_params, state=pismc_state,
    logs=pismc_logs, applied=pismc_applied, fills_gjm=True,
    reference=lambda v: "joint" if v["pose_loop.Kx"] is None else "task",
    doc="TDE + AFISMC projected onto the loop-consistent motions (docs/laws/pismc.md)",
)  # fmt: skip

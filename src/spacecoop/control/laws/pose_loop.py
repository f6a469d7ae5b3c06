"""A slow outer loop on the measured target pose for the joint-space laws (``pose_loop``).

A joint-space law tracks the planned joint motion ``theta_d``. The planner drew it along the
base motion the zero-momentum model predicts; the measured base departs from that by a
geometric phase: the small periodic joint error turns the free base a little more on every
cycle of a closed joint path, so its attitude error grows linearly (``docs/long_horizon.md``,
part 7: 8.6e-9 rad/s on LA). The joints keep the planned angles, so the target, carried by
the turned base, creeps away from its inertial reference while the joint error stays flat.
This loop closes that gap the way the planner's own correction would, online and on the
measured base: the Eq. 51 target error ``e_x`` at the measured state shifts the joint
reference,

    e_x = [p_d - p_t; log(R_d R_t^T)]                        (Eq. 51, measured target)
    dtheta_dot = J_g^-1 J_te K_x e_x                         (J_te: grasp map, Eq. 16)
    dtheta_k = dtheta_{k-1} + h dtheta_dot_{k-1},  dtheta_0 = 0
    theta_d <- theta_d + dtheta,   theta_dot_d <- theta_dot_d + dtheta_dot

with ``J_g`` the GJM (Eq. 9) of the controller's model at the measured state. ``J_g^-1 J_te
v`` is a joint motion of the closed chain (the closure Jacobian ``(E - J_te J_te^+) J_g``
maps it to zero) that moves the target with the twist ``v``, base reaction included, so the
shift is one the plant can follow; a projected law (:mod:`.pismc`) projects the shifted
errors as it does the planned ones. ``K_x`` [1/s] per task axis sits an order below the
slowest root of the joint surface (``l^2 + K1 l + K2 = 0``: -1.34 1/s for Table 3's K1 = 20,
K2 = 25; -1.22 1/s for joint 2's 30, 35), so the fast surface keeps its role and the outer
loop sees only what is slow: a drift of rate ``r`` leaves ``r / K_x`` of target error, and a
periodic error at the trajectory's frequency ``w`` is fed back attenuated by ``K_x / w``.

Needs a square GJM (6 joints per arm) and the task-space reference rows ``Ref.x_p``,
``Ref.x_r`` (a law using it tracks a ``"task"`` reference, :class:`~..law.Law`), which the
laws that do not use this loop leave zero-width.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..._jit import exact
from ...dynamics.closed_chain_kernels import target_rotation
from ...dynamics.dense import lu_factor, lu_solve
from ...dynamics.kernels import ee_origin, target_origin
from ..keys import Key, PerAxis
from .tsismc import attitude_error_into, rigid_twist_rates

#: K_x [1/s] on every task axis: 13x below the joint surface's slowest root (1.34 1/s for
#: K1 = 20, K2 = 25), so the outer loop leaves the fast joint loop alone; the drift it
#: removes (~1e-8 rad/s of base attitude on LA, LB) then leaves ~1e-7 of target error, a
#: fifth of the periodic tracking error (README, Choices).
KX_DEFAULT = 0.1


#: The case key of the outer loop: ``[controller.pose_loop] Kx`` per task axis; the loop is off
#: when the table is absent and runs at :data:`KX_DEFAULT` when the table is given without it.
POSE_LOOP_KEYS: dict[str, Key] = {
    "pose_loop.Kx": PerAxis("1/s", None, in_table=KX_DEFAULT, doc=(
        "outer loop on the measured target pose: K_x of dtheta_dot = J_g^-1 J_te K_x e_x "
        "(off when absent)")),
}  # fmt: skip


class PoseLoopParams(NamedTuple):
    """Compiled parameters of the outer loop."""

    on: bool  # off: the law's arithmetic is the one without the loop, bit for bit
    kx: np.ndarray  # (6,) K_x [1/s]
    log_dq: int  # log column of dtheta (n,), -1: not logged


class PoseLoopState(NamedTuple):
    """Compiled state of the outer loop, and its fixed-size scratch (no allocation)."""

    dq: np.ndarray  # (n,) dtheta, the shift of theta_d [rad]
    dqd: np.ndarray  # (n,) dtheta_dot, the shift of theta_dot_d [rad/s]
    ex: np.ndarray  # (6,) scratch: K_x e_x
    pt: np.ndarray  # (3,) scratch: target origin
    rt: np.ndarray  # (3, 3) scratch: target attitude
    pe: np.ndarray  # (m, 3) scratch: end-effector origins
    w: np.ndarray  # (6m,) scratch: J_te K_x e_x, then dtheta_dot
    lu: np.ndarray  # (n, n) scratch: LU factors of J_g
    piv: np.ndarray  # (n,) int scratch: row swaps of the LU


def pose_loop_bundles(
    kx: np.ndarray | None, n: int, m: int, log_dq: int
) -> tuple[PoseLoopParams, PoseLoopState]:
    """The compiled bundles for ``n`` joints on ``m`` arms at ``K_x`` = ``kx`` (6,) [1/s];
    None: off (the state's arrays are then empty). ValueError if the loop is on and the GJM
    is not square."""
    on = kx is not None
    if on and n != 6 * m:
        raise ValueError(
            "controller.pose_loop needs 6 joints per arm (a square GJM, J_g^-1 J_te); the "
            f"model has {n} joints on {m} arms"
        )
    a, b = (n, m) if on else (0, 0)
    z = np.zeros
    state = PoseLoopState(
        dq=z(a), dqd=z(a), ex=z(6), pt=z(3), rt=z((3, 3)), pe=z((b, 3)), w=z(6 * b),
        lu=z((a, a)), piv=np.zeros(a, dtype=np.int64),
    )  # fmt: skip
    gains = np.array(kx, dtype=float) if kx is not None else np.zeros(6)
    return PoseLoopParams(on, gains, log_dq if on else -1), state


@exact
def pose_shift(p, st, c, ref, k, kg, log):
    """``dtheta`` and ``dtheta_dot`` of sample ``k`` (run sample ``kg``) into ``st.dq`` and
    ``st.dqd`` (module docstring); ``dtheta`` into the log row. ``c`` is the law's
    :class:`~..loop.ControlData` bundle, whose ``kin`` holds the controller model's
    kinematics at the measured state and ``Jg`` its GJM there. False if ``J_g`` is singular."""
    mf, mi, _ = c.model
    kdata, Jg, dt = c.kin, c.Jg, c.dt
    n = st.dq.shape[0]
    na = st.pe.shape[0]
    pt, pe, ex, w, lu = st.pt, st.pe, st.ex, st.w, st.lu
    Rw, pw = kdata.Rw, kdata.pw
    for a in range(na):
        ee_origin(mf, mi, Rw, pw, a, pe[a])
    target_origin(mf, mi, Rw, pw, pt)
    target_rotation(mf, mi, Rw, st.rt)
    for i in range(3):
        ex[i] = ref.x_p[k, i] - pt[i]
    attitude_error_into(ref.x_r[k].reshape((3, 3)), st.rt, ex)
    for i in range(6):
        ex[i] *= p.kx[i]
    rigid_twist_rates(ex, pe, pt, w)  # J_te (K_x e_x)
    for i in range(n):
        for j in range(n):
            lu[i, j] = Jg[i, j]
    if not lu_factor(lu, st.piv):
        return False
    lu_solve(lu, st.piv, w, False)
    for j in range(n):
        # explicit Euler: the shift of this sample integrates the rates of the periods before
        st.dq[j] = 0.0 if kg == 0 else st.dq[j] + dt * st.dqd[j]
        st.dqd[j] = w[j]
        if p.log_dq >= 0:
            log[p.log_dq + j] = st.dq[j]
    return True

"""The loop-closure structure of the joint motions: which joint rates the closed chain can
realise, and which joint torques only load the grasp.

At zero total momentum (the free base moves with ``J_bm theta_dot``) the end-effector twists
are ``J_g theta_dot`` (Eq. 8-9); they are those of one rigid target only if they lie in the
range of the grasp map ``J_te`` (``V_e = J_te V_t``, Eq. 16). The *closure Jacobian of the
joint motions* is

    C = (E - J_te J_te^+) J_g,          (6m x n, rank 6 (m - 1))

whose null space holds the realisable joint rates. Its row space ``range(C^T) =
J_g^T range(E - J_te J_te^+)`` is also the set of torques ``J_g^T f_I`` of internal wrenches
(``J_te^T f_I = 0``, Eq. 17-19): torques along it load the grasp and move nothing. With the
orthonormal basis ``B`` of the row space, ``E - B B^T`` projects joint rates onto the
realisable ones and torques onto those that carry no internal force.

:func:`closure_basis` (Python, an SVD of ``C``) is the reference; :func:`closure_basis_into`
builds the same subspace inside compiled code, once per control period, from an explicit
basis of the internal wrenches and a Gram-Schmidt orthonormalisation with fixed-size
scratch; :func:`project_out` applies ``E - B B^T``.
"""

from __future__ import annotations

import numpy as np

from .._jit import exact
from .closed_chain_kernels import ee_origins
from .compiled import CompiledModel
from .kinematics import end_effector_poses, gjm, skew
from .layout import MI_NA

__all__ = ["closure_basis", "closure_basis_into", "grasp_map", "project_out"]

#: A Gram-Schmidt column shorter than this fraction of its length before orthogonalisation
#: means ``J_g^T`` maps an internal wrench to (nearly) zero torque: a kinematic singularity.
RANK_TOL = 1e-10


def grasp_map(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """``J_te`` (6m x 6): end-effector twists of a rigid target moving with twist ``V_t``.

    ``v_e = v_t + w_t x (p_e - p_t)``, ``w_e = w_t`` (twists ``[v; w]`` of the frames' origins,
    inertial axes; the target origin from arm 1's grasp).
    """
    ee = end_effector_poses(model, q)
    pt = (ee[0] @ model.grasps[0])[:3, 3]
    m = model.n_arms
    J = np.zeros((6 * m, 6))
    for a in range(m):
        J[6 * a : 6 * a + 6] = np.eye(6)
        J[6 * a : 6 * a + 3, 3:] = -skew(ee[a, :3, 3] - pt)
    return J


def closure_basis(model: CompiledModel, q: np.ndarray, Jg: np.ndarray | None = None) -> np.ndarray:
    """Orthonormal basis ``B`` (n x 6 (m - 1)) of the row space of ``C`` at configuration ``q``:
    the joint rates the closed chain cannot realise, and the torques that only load the grasp.

    ``Jg`` may pass the GJM at ``q`` if the caller already has it.
    """
    if Jg is None:
        Jg = gjm(model, q)["Jg"]
    Q, _ = np.linalg.qr(grasp_map(model, q))
    C = Jg - Q @ (Q.T @ Jg)
    r = 6 * (model.n_arms - 1)
    _, _, Vt = np.linalg.svd(C)
    return np.asarray(Vt[:r].T)


@exact
def closure_basis_into(mf, mi, kdata, Jg, B, pe):
    """Orthonormal basis of ``range(C^T)`` (the rows of ``B``, shape (6 (m - 1), n)) at the
    configuration whose forward kinematics is in ``kdata`` and whose GJM is ``Jg``.

    ``range(C^T) = J_g^T (internal wrenches)``. The internal wrenches have an explicit basis
    that needs only the end-effector origins (``pe``, (m, 3) scratch, filled here): for arm
    ``a >= 2`` and axis ``i``, a unit force (or moment) at end effector ``a`` and the opposite
    wrench transferred to end effector 1, ``-(e_i, (p_a - p_1) x e_i)`` (``-(0, e_i)``), so
    the net wrench on the target is zero (Eq. 17-19; no target point enters). Mapped through
    ``J_g^T`` these 6 (m - 1) torques span the row space; modified Gram-Schmidt, applied
    twice ("twice is enough": orthogonal to round-off whatever the conditioning short of
    singular), makes them orthonormal. About 2 r^2 n + 6 r n flops (r = 6 (m - 1)), no
    allocation. Returns False if a column collapses (relative norm below
    :data:`RANK_TOL`): the GJM has lost rank on the internal wrenches.
    """
    na = mi[MI_NA]
    ee_origins(mf, mi, kdata.Rw, kdata.pw, pe)
    n = B.shape[1]
    for a in range(1, na):
        dx = pe[a, 0] - pe[0, 0]
        dy = pe[a, 1] - pe[0, 1]
        dz = pe[a, 2] - pe[0, 2]
        for i in range(6):
            c = 6 * (a - 1) + i
            r = 6 * a + i
            for k in range(n):
                v = Jg[r, k] - Jg[i, k]
                # the transferred moment d x e_i of a unit force along axis i
                if i == 0:
                    v -= dz * Jg[4, k] - dy * Jg[5, k]
                elif i == 1:
                    v -= dx * Jg[5, k] - dz * Jg[3, k]
                elif i == 2:
                    v -= dy * Jg[3, k] - dx * Jg[4, k]
                B[c, k] = v
    for c in range(B.shape[0]):
        n0 = 0.0
        for k in range(n):
            n0 += B[c, k] * B[c, k]
        for _ in range(2):
            for b in range(c):
                d = 0.0
                for k in range(n):
                    d += B[b, k] * B[c, k]
                for k in range(n):
                    B[c, k] -= d * B[b, k]
        n1 = 0.0
        for k in range(n):
            n1 += B[c, k] * B[c, k]
        if not n1 > (RANK_TOL * RANK_TOL) * n0:
            return False
        inv = 1.0 / n1**0.5
        for k in range(n):
            B[c, k] *= inv
    return True


@exact
def project_out(B, v, y):
    """``v <- (E - B^T B) v`` for orthonormal rows ``B``; ``y`` (rows of B) is scratch.

    The coefficients are taken before any is subtracted, so this is the linear projector
    (``N v``), not a further Gram-Schmidt pass.
    """
    r, n = B.shape
    for c in range(r):
        d = 0.0
        for k in range(n):
            d += B[c, k] * v[k]
        y[c] = d
    for c in range(r):
        d = y[c]
        for k in range(n):
            v[k] -= d * B[c, k]

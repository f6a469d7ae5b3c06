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
"""

from __future__ import annotations

import numpy as np

from .compiled import CompiledModel
from .kinematics import end_effector_poses, gjm, skew

__all__ = ["closure_basis", "grasp_map"]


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

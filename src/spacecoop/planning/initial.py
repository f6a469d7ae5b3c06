"""A start state perturbed off the reference, kept on the closed chain with zero momentum.

:func:`~spacecoop.planning.initial_state` puts the plant on the reference; a study's Monte
Carlo run (and a test of a law's recovery) starts it with a joint-rate error instead. Only
the part of that error that keeps every grasp closed can be applied
(:func:`consistent_rate_error`), and the free base must react to it so that the momentum
stays zero (:func:`perturbed_start`, Eq. 8).
"""

from __future__ import annotations

import numpy as np

from ..dynamics import CompiledModel, end_effector_poses, gjm
from ..dynamics.kinematics import skew

__all__ = ["consistent_rate_error", "perturbed_start"]


def consistent_rate_error(model: CompiledModel, q: np.ndarray, error: np.ndarray) -> np.ndarray:
    """The part of a joint-rate error that keeps the grasps closed (least-squares projection).

    With zero momentum the end-effector twists are ``J_g theta_dot`` (Eq. 9). A rigid target
    held by every arm needs equal angular rates and ``v_a = v_1 + w_1 x (p_a - p_1)`` for
    each arm a; ``error`` is projected onto the null space of those 6(m - 1) rows, so the
    perturbed start neither opens the loops nor leaves zero momentum.

    Parameters
    ----------
    model : CompiledModel
        The plant.
    q : ndarray, shape (nq,)
        Configuration.
    error : ndarray, shape (n,)
        Drawn joint-rate error [rad/s].
    """
    Jg = gjm(model, q)["Jg"]
    p = end_effector_poses(model, q)[:, :3, 3]
    rows = []
    J1 = Jg[:6]
    for a in range(1, model.n_arms):
        Ja = Jg[6 * a : 6 * a + 6]
        rows.append(np.vstack([Ja[:3] - J1[:3] + skew(p[a] - p[0]) @ J1[3:], Ja[3:] - J1[3:]]))
    if not rows:
        return np.array(error, dtype=float)
    C = np.vstack(rows)
    e = np.asarray(error, dtype=float)
    return e - np.linalg.lstsq(C, C @ e, rcond=None)[0]


def perturbed_start(model: CompiledModel, x0: np.ndarray, error: np.ndarray) -> np.ndarray:
    """A copy of the start state ``x0`` with the joint-rate error ``error`` [rad/s] applied:
    its :func:`consistent_rate_error` part added to the joint rates and the base twist given
    the reaction ``J_bm d`` (Eq. 8) that keeps the momentum zero.

    Parameters
    ----------
    model : CompiledModel
        The plant's model.
    x0 : ndarray, shape (nq + nv,)
        The start state ``[q; nu]`` on the reference.
    error : ndarray, shape (n,)
        The joint-rate error to apply [rad/s].
    """
    nq = model.nq
    d = consistent_rate_error(model, x0[:nq], error)
    x = np.array(x0, dtype=float)
    x[nq : nq + 6] += gjm(model, x0[:nq])["Jbm"] @ d
    x[nq + 6 :] += d
    return x

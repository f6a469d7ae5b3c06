"""Kinematics of the free-floating system: poses, Jacobians, momentum and the GJM.

Twists are ``[v; w]`` in the inertial frame, ``v`` the velocity of the frame's origin
(paper Section 2). See :mod:`.tree` for the state layout.
"""

from __future__ import annotations

import numpy as np

from ..model.dh import homogeneous as _hom
from . import entry, percall
from . import layout as L
from .compiled import CompiledModel, as_vector, scratch
from .kernels import quat_to_rot


def skew(p: np.ndarray) -> np.ndarray:
    """Cross-product matrix ``[p]x`` (``[p]x u = p x u``)."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def _kernel_state(model: CompiledModel, q: np.ndarray):
    n1 = model.n_joints + 1
    Rw = np.empty((n1, 3, 3))
    pw = np.empty((n1, 3))
    S = np.empty((n1, 6))
    entry.kinematics_entry(
        model.mf, model.mi, as_vector(q, model.nq, "q"), Rw, pw, S, scratch(model)
    )
    return Rw, pw, S


def _block(mf: np.ndarray, o_rot: int, o_pos: int) -> np.ndarray:
    """The transform stored as a row-major rotation at ``o_rot`` and a translation at
    ``o_pos`` of ``mf`` (offsets from :mod:`.layout`)."""
    return _hom(mf[o_rot : o_rot + L.MAT3].reshape(3, 3), mf[o_pos : o_pos + L.VEC3])


def base_pose(q: np.ndarray) -> np.ndarray:
    """Base frame in the inertial frame (4x4)."""
    Rw = np.empty((1, 3, 3))
    quat_to_rot(*q[L.Q_QUAT : L.Q_QUAT + 4], Rw[0])
    return _hom(Rw[0], np.asarray(q[:3]))


def link_poses(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """DH frame of every link in the inertial frame, shape (n, 4, 4), arm 1 first.

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    """
    Rw, pw, _ = _kernel_state(model, q)
    out = np.empty((model.n_joints, 4, 4))
    for k in range(model.n_joints):
        o = L.link_offset(k)
        out[k] = _hom(Rw[k + 1], pw[k + 1]) @ _block(model.mf, o + L.L_RLINK, o + L.L_PLINK)
    return out


def _ee_from(model: CompiledModel, Rw: np.ndarray, pw: np.ndarray) -> np.ndarray:
    out = np.empty((model.n_arms, 4, 4))
    for a in range(model.n_arms):
        last = model.arm_joints(a).stop
        o = L.arm_offset(model.n_joints, a)
        out[a] = _hom(Rw[last], pw[last]) @ _block(model.mf, o + L.A_REE, o + L.A_PEE)
    return out


def end_effector_poses(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """End-effector frames in the inertial frame, shape (m, 4, 4).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    """
    Rw, pw, _ = _kernel_state(model, q)
    return _ee_from(model, Rw, pw)


def target_pose(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """Target frame in the inertial frame from arm 1's grasp (4x4).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    """
    return end_effector_poses(model, q)[0] @ model.grasps[0]


def jacobians(model: CompiledModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-arm end-effector Jacobians ``J_o`` (m, 6, 6) and ``J_m`` (m, 6, n).

    The end-effector twist of arm a is ``V_e = J_o[a] nu_b + J_m[a] theta_dot`` (Eq. 8).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    """
    Rw, pw, S = _kernel_state(model, q)
    ee = _ee_from(model, Rw, pw)
    n = model.n_joints
    Jo = np.zeros((model.n_arms, 6, 6))
    Jm = np.zeros((model.n_arms, 6, n))
    for a in range(model.n_arms):
        pe = ee[a, :3, 3]
        Jo[a] = np.eye(6)
        Jo[a, :3, 3:] = -skew(pe - q[:3])
        for k in range(model.arm_joints(a).start, model.arm_joints(a).stop):
            s = S[k + 1]
            Jm[a, :3, k] = s[:3] + np.cross(s[3:], pe)
            Jm[a, 3:, k] = s[3:]
    return Jo, Jm


def momentum(model: CompiledModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Total momentum ``[P; L_O]``: linear, then angular about the inertial origin.

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    v : ndarray, shape (nv,)
        Velocity ``[v_base, w_base, theta_dot]`` (inertial frame).
    """
    out = np.empty(6)
    entry.momentum_entry(
        model.mf,
        model.mi,
        as_vector(q, model.nq, "q"),
        as_vector(v, model.nv, "v"),
        out,
        scratch(model),
    )
    return out


def gjm(model: CompiledModel, q: np.ndarray) -> dict[str, np.ndarray]:
    """Momentum matrices and generalized Jacobian, Eq. 1-9, in one compiled call.

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.

    Returns
    -------
    dict
        ``H1`` (6, 6) and ``H2`` (6, n): momentum about the inertial origin is
        ``H1 nu_b + H2 theta_dot`` (Eq. 7); ``Jbm`` (6, n) ``= -H1^-1 H2``, the base twist
        under zero momentum; ``Jg`` (6m, n) ``= J_m - J_o H1^-1 H2``, stacked per arm
        (Eq. 9). J_bm does not depend on the reference point of the angular momentum, so
        taking it about the inertial origin (rather than the system CoM) changes nothing.
    """
    d = percall.thread_data(model)
    percall.gjm(model, d, as_vector(q, model.nq, "q"))
    return {"H1": d.H1.copy(), "H2": d.H2.copy(), "Jbm": d.Jbm.copy(), "Jg": d.Jg.copy()}


def momentum_matrices(model: CompiledModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``H1`` (6x6) and ``H2`` (6xn) with momentum ``= H1 nu_b + H2 theta_dot`` (Eq. 7).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    """
    out = gjm(model, q)
    return out["H1"], out["H2"]


def generalized_jacobian(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """GJM ``J_g`` (6m x n), Eq. 9: end-effector twists ``= J_g theta_dot`` at zero momentum.

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    """
    return gjm(model, q)["Jg"]

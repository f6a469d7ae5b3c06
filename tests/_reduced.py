"""Reduced joint-space model of the closed chain, paper Eq. 20-21, and its exact counterpart.

A test helper (a cross-check of the closed chain): the simulation never uses this model,
:mod:`spacecoop.dynamics.closed_chain` solves the full KKT system.
The reduced model is what a model-based controller (the nominal ``H̄`` of TDE, Eq. 23-30)
works with, so it is built here from the same compiled models, in plain numpy (not hot), in
two forms whose difference is the paper's approximation. See :func:`reduced_model`.
"""

from __future__ import annotations

import numpy as np

from spacecoop.dynamics.compiled import CompiledModel, as_vector
from spacecoop.dynamics.kernels import accelerations, velocities
from spacecoop.dynamics.kinematics import _kernel_state, end_effector_poses, gjm, skew
from spacecoop.dynamics.tree import bias_forces, mass_matrix

__all__ = ["reduced_model", "solve_reduced"]

_THETA = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])


def _same_robot(open_model: CompiledModel, model: CompiledModel) -> None:
    if open_model.with_target:
        raise ValueError("open_model must be compiled without the target (target=False)")
    if not model.with_target:
        raise ValueError("model must be compiled with the target (target=True)")
    a, b = open_model.system, model.system
    if a.base != b.base or a.arms != b.arms:
        raise ValueError("open_model and model must describe the same base and arms")


def _ee_motion(model: CompiledModel, q: np.ndarray, v: np.ndarray, nu_dot: np.ndarray):
    """EE twists and classical accelerations (stacked, 6m each) and the target twist.

    The kernels' body accelerations are spatial (at the inertial origin O); the classical
    acceleration of a body point p is ``a_O + dw x p + w x v_p``.
    """
    nb, na = model.n_joints, model.n_arms
    _, _, S = _kernel_state(model, q)
    V = np.zeros((nb + 1, 6))
    Ab = np.zeros((nb + 1, 6))
    A = np.zeros((nb + 1, 6))
    velocities(model.mi, q, v, S, V, Ab)
    accelerations(model.mi, q, nu_dot, S, Ab, A)
    ee = end_effector_poses(model, q)
    twist = np.empty(6 * na)
    acc = np.empty(6 * na)
    for a in range(na):
        body = model.arm_joints(a).stop  # body index of the arm's last link
        p = ee[a, :3, 3]
        w, dw = V[body, 3:], A[body, 3:]
        vp = V[body, :3] + np.cross(w, p)
        twist[6 * a : 6 * a + 6] = np.r_[vp, w]
        acc[6 * a : 6 * a + 6] = np.r_[A[body, :3] + np.cross(dw, p) + np.cross(w, vp), dw]
    # the target is part of arm 1's last body
    Tt = ee[0] @ model.grasps[0]
    body0 = model.arm_joints(0).stop
    wt = V[body0, 3:]
    Vt = np.r_[V[body0, :3] + np.cross(wt, Tt[:3, 3]), wt]
    return ee[:, :3, 3].copy(), Tt, twist, acc, Vt


def _target_terms(model: CompiledModel, Tt: np.ndarray, Vt: np.ndarray):
    """``M_t`` and ``b_t`` of Eq. 16 at the target origin, inertial axes.

    ``M_t A_t + b_t`` is the wrench (force; moment about the target origin) that gives the
    target the classical acceleration ``A_t = [a_t; dw]`` of its origin: with the CoM offset
    ``c = R_t com`` and ``I_c = R_t I R_t^T``, ``F = m (a_t + dw x c + w x (w x c))`` and
    ``N = I_c dw + w x I_c w + c x F``.
    """
    tgt = model.system.target
    assert tgt is not None  # guaranteed by model.with_target
    R = Tt[:3, :3]
    m = tgt.mass
    c = R @ np.asarray(tgt.com)
    Ic = R @ np.asarray(tgt.inertia) @ R.T
    cx = skew(c)
    Mt = np.block([[m * np.eye(3), -m * cx], [m * cx, Ic - m * cx @ cx]])
    w = Vt[3:]
    fc = m * np.cross(w, np.cross(w, c))
    bt = np.r_[fc, np.cross(c, fc) + np.cross(w, Ic @ w)]
    return Mt, bt


def reduced_model(
    open_model: CompiledModel, model: CompiledModel, q: np.ndarray, v: np.ndarray
) -> dict[str, np.ndarray]:
    r"""Joint-space model of the closed chain, Eq. 20-21, in the paper's and the exact form.

    Both forms read ``H theta_ddot + N = tau - J^T f_I`` (friction and model error of Eq. 20
    left out), with ``tau`` the joint torques (the base is free) and ``f_I`` the internal part
    of the end-effector wrenches on the target (Eq. 17-19).

    **Exact form.** Write the base + arms *without* the target as the open tree of
    :mod:`.tree`, loaded at each end effector by minus the wrench ``f_a`` it applies to the
    target (Eq. 10-13; ``J_o``, ``J_m`` of Eq. 6 map ``[nu_b; theta_dot]`` to the EE twists)::

        M_bb nu_b' + M_bt theta'' + C_b = -J_o^T f
        M_tb nu_b' + M_tt theta'' + C_t = tau - J_m^T f

    The base rows are the momentum balance of base + arms. Eliminating ``nu_b'`` (Schur
    complement of ``M_bb``) gives Eq. 14 exactly::

        I theta'' + C = tau - J_g°^T f,     I = M_tt - M_tb M_bb^-1 M_bt,
                                           C = C_t - M_tb M_bb^-1 C_b,
                                           J_g° = J_m - J_o M_bb^-1 M_bt.

    Because the base rows of ``M`` are the momentum in base coordinates,
    ``M_bb^-1 M_bt = H1°^-1 H2°``: the force map ``J_g°`` is the GJM (Eq. 9) of base + arms
    *without* the target. The motion, in contrast, obeys conservation of the *total* momentum
    (the grasp forces are internal to base + arms + target; Eq. 7), so the end-effector
    accelerations are ``J_g theta'' + Jdot_g theta_dot`` with the GJM ``J_g`` that includes
    the target. Rigid grasps give Eq. 15, ``J_g theta'' + Jdot_g theta_dot = J_te A_t + a_t``,
    hence with the left inverse ``J_te^+ = (J_te^{T+})^T`` (``J_te^+ J_te = E``)::

        A_t = J_te^+ (J_g theta'' + Jdot_g theta_dot - a_t).

    Eq. 16-19 split ``f = f_E + f_I`` with ``f_E = J_te^{T+} (M_t A_t + b_t)``. Substituting::

        H_exact = I + J_g°^T J_te^{T+} M_t J_te^+ J_g
        N_exact = C + J_g°^T J_te^{T+} (M_t J_te^+ (Jdot_g theta_dot - a_t) + b_t)
        H_exact theta'' + N_exact = tau - J_g°^T f_I.

    This holds to round-off along any motion that keeps the grasps closed, at any momentum
    (``Jdot_g theta_dot`` below is the EE acceleration at ``theta'' = 0`` with the base
    acceleration from conservation of total momentum, which is the paper's term when the
    momentum is zero).

    **Paper's form (Eq. 20-21).** The paper uses one GJM, the one with the target, both as
    the velocity map and as the force map::

        H = I + J_g^T J_te^{T+} M_t J_te^+ J_g                                 (Eq. 21a)
        N = C + J_g^T J_te^{T+} (M_t J_te^+ Jdot_g theta_dot - M_t J_te^+ a_t + b_t)  (Eq. 21b)
        H theta'' + N = tau - J_g^T f_I                                         (Eq. 20)

    ``J_g - J_g° = J_o (J_bm - J_bm°)`` and ``J_o^T f_I = 0`` for an internal wrench (zero net
    force and moment about any point), so the internal-force terms agree:
    ``J_g^T f_I = J_g°^T f_I``. The forms differ by ``(J_g - J_g°)^T f_E``: the base's response
    to the target's share of the momentum, of relative size about ``m_t / m_total``.

    Parameters
    ----------
    open_model : CompiledModel
        Base + arms, compiled with ``target=False``.
    model : CompiledModel
        The same system compiled with the target, as passed to
        :func:`.closed_chain.closed_chain_dynamics`.
    q, v : ndarray
        State (see :mod:`.tree`); ``v`` should keep the grasps closed.

    Returns
    -------
    dict of ndarray
        ``H``, ``N`` (n, n), (n,): the paper's form. ``H_exact``, ``N_exact``: the exact form.
        ``I``, ``C``: Eq. 14's inertia and bias (base eliminated, target excluded).
        ``Jg`` (6m, n): GJM with the target; ``Jg_open``: without it (the exact force map).
        ``Jte`` (6m, 6), ``JteT_pinv`` (6m, 6): ``J_te`` and ``J_te^{T+}`` (Eq. 19).
        ``Mt`` (6, 6), ``bt`` (6,): target inertia and bias at its origin (Eq. 16).
        ``Jg_dot_qd`` (6m,): EE accelerations at ``theta'' = 0``. ``at`` (6m,): ``Jdot_te V_t``
        (Eq. 15). ``internal_basis`` (6m, 6(m-1)): orthonormal basis of the internal wrenches
        (null space of ``J_te^T``). ``ee_positions`` (m, 3), ``target_position`` (3,),
        ``target_twist`` (6,).
    """
    _same_robot(open_model, model)
    q = as_vector(q, model.nq, "q")
    v = as_vector(v, model.nv, "v")
    n, m = model.n_joints, model.n_arms

    # Eq. 14 exactly: base + arms without the target, base eliminated by its rows.
    Mo = mass_matrix(open_model, q)
    Co = bias_forces(open_model, q, v)
    X = np.linalg.solve(Mo[:6, :6], np.column_stack([Mo[:6, 6:], Co[:6]]))
    I = Mo[6:, 6:] - Mo[6:, :6] @ X[:, :n]
    C = Co[6:] - Mo[6:, :6] @ X[:, n]
    Jg_open = gjm(open_model, q)["Jg"]

    # Motion under total-momentum conservation (Eq. 7-9). The base rows of the tree with the
    # target merged carry no grasp force (the loop Jacobian has no base columns), so they give
    # the base acceleration nu_b' = J_bm theta'' + beta_b exactly.
    Jg = gjm(model, q)["Jg"]
    Mw = mass_matrix(model, q)
    Cw = bias_forces(model, q, v)
    beta_b = -np.linalg.solve(Mw[:6, :6], Cw[:6])
    pe, Tt, ee_twist, Jg_dot_qd, Vt = _ee_motion(model, q, v, np.r_[beta_b, np.zeros(n)])

    # Eq. 5 and 17-19: J_te, the Xi-weighted right inverse of J_te^T, and J_te^+.
    pt = Tt[:3, 3]
    Jte = np.zeros((6 * m, 6))
    at = np.zeros(6 * m)
    for a in range(m):
        Jte[6 * a : 6 * a + 6] = np.eye(6)
        Jte[6 * a : 6 * a + 3, 3:] = -skew(pe[a] - pt)
        # Eq. 15's a_t = Jdot_te V_t: d/dt(-[r_a]x) w_t with r_a' the relative velocity
        at[6 * a : 6 * a + 3] = np.cross(Vt[3:], ee_twist[6 * a : 6 * a + 3] - Vt[:3])
    Xi = np.kron(np.eye(m), _THETA)
    JteT_pinv = Xi @ Jte @ np.linalg.inv(Jte.T @ Xi @ Jte)
    Jte_pinv = JteT_pinv.T
    Mt, bt = _target_terms(model, Tt, Vt)

    # Eq. 21: target acceleration A_t = J_te^+ (J_g theta'' + Jdot_g theta_dot - a_t).
    w0 = Mt @ Jte_pinv @ (Jg_dot_qd - at) + bt  # target wrench at theta'' = 0
    K = JteT_pinv @ Mt @ Jte_pinv @ Jg
    H = I + Jg.T @ K
    N = C + Jg.T @ JteT_pinv @ w0
    H_exact = I + Jg_open.T @ K
    N_exact = C + Jg_open.T @ JteT_pinv @ w0

    # internal wrenches: null space of J_te^T (rank 6 for a non-degenerate grasp)
    _, _, Vh = np.linalg.svd(Jte.T)
    basis = Vh[6:].T.copy()
    return {
        "H": H,
        "N": N,
        "H_exact": H_exact,
        "N_exact": N_exact,
        "I": I,
        "C": C,
        "Jg": Jg,
        "Jg_open": Jg_open,
        "Jte": Jte,
        "JteT_pinv": JteT_pinv,
        "Mt": Mt,
        "bt": bt,
        "Jg_dot_qd": Jg_dot_qd,
        "at": at,
        "internal_basis": basis,
        "ee_positions": pe,
        "target_position": pt.copy(),
        "target_twist": Vt,
    }


def solve_reduced(
    red: dict[str, np.ndarray], tau: np.ndarray, *, exact: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Joint accelerations and internal force from the reduced model and the grasp closure.

    Eq. 20 gives n equations for ``theta''`` and ``f_I``; the closed grasps add the
    acceleration constraint of Eq. 15, ``J_g theta'' + Jdot_g theta_dot - a_t`` in the range
    of ``J_te``, i.e. orthogonal to the internal wrenches ``B``. With ``f_I = B y``::

        [ H        J^T B ] [theta'']   [tau - N                      ]
        [ B^T J_g  0     ] [  y    ] = [-B^T (Jdot_g theta_dot - a_t)]

    Parameters
    ----------
    red : dict
        Output of :func:`reduced_model`.
    tau : ndarray, shape (n,)
        Joint torques.
    exact : bool
        Use the exact form (``H_exact``, ``N_exact``, force map ``J_g°``) instead of Eq. 20-21.

    Returns
    -------
    theta_ddot : ndarray, shape (n,)
    f_I : ndarray, shape (m, 6)
        Internal wrenches [force; moment about the EE origin], inertial frame.
    """
    H, N = (red["H_exact"], red["N_exact"]) if exact else (red["H"], red["N"])
    Jf = red["Jg_open"] if exact else red["Jg"]
    Jg, B = red["Jg"], red["internal_basis"]
    n, k = H.shape[0], B.shape[1]
    K = np.zeros((n + k, n + k))
    K[:n, :n] = H
    K[:n, n:] = Jf.T @ B
    K[n:, :n] = B.T @ Jg
    rhs = np.r_[as_vector(tau, n, "tau") - N, -B.T @ (red["Jg_dot_qd"] - red["at"])]
    x = np.linalg.solve(K, rhs)
    return x[:n], (B @ x[n:]).reshape(-1, 6)

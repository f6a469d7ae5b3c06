"""Closed-chain dynamics (target held by every arm) and the reduced model of Eq. 20-21.

References used here, each independent of the code under test:

* Pinocchio's ``constraintDynamics`` with one 6-D ``RigidConstraintModel`` per extra grasp
  (arm a's EE frame against the matching placement on arm 1's last joint, LOCAL), on the
  Pinocchio twin of ``tests/_pinocchio.py``. ``lambda_c`` is the wrench the target applies to
  EE a in EE a's frame, so our ``wrenches[a]`` (EE on target, inertial) is ``-R_a lambda_a``.
* The open tree of base + arms without the target, loaded by minus the grasp wrenches.
* Eq. 17-19 written out with numpy (the Xi-weighted pseudo-inverse).
* The target's own Newton-Euler equation, with its acceleration by central differences.

States keep the grasps closed: joint angles near ``q0`` are pulled back onto the loop
closure by Gauss-Newton (the grasp is fixed at ``q0`` by ``compile_system``), then the base
pose is randomised (the loops only involve joint angles). Velocities are projected onto the
null space of the loop Jacobian written with spatial velocities at the inertial origin (the
EE twists at their own points do not difference to a loop velocity), and the base velocity is
either random or the zero-momentum one ``J_bm theta_dot`` (the paper's assumption 2).

Errors are ``max|ours - ref| / max(max|ref|, 1)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import _pinocchio as P
import numpy as np
import pinocchio as pin
import pytest
from _helpers import loop_jacobian, rel_err
from _reduced import reduced_model, solve_reduced
from _systems import random_system

from spacecoop.dynamics import (
    CompiledModel,
    compile_system,
    end_effector_poses,
    gjm,
    inverse_dynamics,
    jacobians,
    mass_matrix,
    target_pose,
)
from spacecoop.dynamics.closed_chain import closed_chain_dynamics
from spacecoop.dynamics.kinematics import skew
from spacecoop.model.presets import load_preset
from spacecoop.model.system import System

N_PIN = 50  # states compared with Pinocchio per system
N_STATES = 12  # states for the other checks
THETA = np.block([[np.zeros((3, 3)), np.eye(3)], [np.eye(3), np.zeros((3, 3))]])


# ----------------------------------------------------------------------------- states


def x_shift(r: np.ndarray) -> np.ndarray:
    """Twist at point p -> twist at p + r: ``v = v_p + w x r``."""
    X = np.eye(6)
    X[:3, 3:] = -skew(r)
    return X


def loop_residual(model: CompiledModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Grasp-closure error (target frame via arm a minus via arm 1) and its joint Jacobian."""
    ee = end_effector_poses(model, q)
    _, Jm = jacobians(model, q)
    T = [ee[a] @ model.grasps[a] for a in range(model.n_arms)]
    # velocity of the target origin carried by arm a's last body, and its angular velocity
    Jp = [Jm[a][:3] - skew(T[a][:3, 3] - ee[a, :3, 3]) @ Jm[a][3:] for a in range(model.n_arms)]
    e, J = [], []
    for a in range(1, model.n_arms):
        e.append(np.r_[T[a][:3, 3] - T[0][:3, 3], pin.log3(T[a][:3, :3] @ T[0][:3, :3].T)])
        J.append(np.vstack([Jp[a] - Jp[0], Jm[a][3:] - Jm[0][3:]]))
    return np.concatenate(e), np.vstack(J)


def close_loops(model: CompiledModel, theta: np.ndarray) -> np.ndarray:
    """Joint angles near ``theta`` that close every grasp (Gauss-Newton, base at identity)."""
    q = model.initial_configuration()
    q[7:] = theta
    for _ in range(50):
        e, J = loop_residual(model, q)
        if np.max(np.abs(e)) < 1e-14:
            return q
        q[7:] -= np.linalg.lstsq(J, e, rcond=None)[0]
    raise AssertionError(f"loop closure did not converge: |e| = {np.max(np.abs(e)):.3g}")


def random_state(
    model: CompiledModel, rng: np.random.Generator, spread: float, zero_momentum: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-loop configuration, loop-consistent velocity, random joint torques."""
    q = close_loops(model, model.system.q0 + rng.uniform(-spread, spread, model.n_joints))
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    Jc = loop_jacobian(model, q)
    assert np.max(np.abs(Jc[:, :6])) < 1e-12  # base columns cancel at O
    Jth = Jc[:, 6:]
    qd = rng.normal(scale=0.5, size=model.n_joints)
    qd -= np.linalg.pinv(Jth) @ (Jth @ qd)
    if zero_momentum:
        vb = gjm(model, q)["Jbm"] @ qd
    else:
        vb = np.r_[rng.normal(scale=0.2, size=3), rng.normal(scale=0.1, size=3)]
    tau = np.r_[np.zeros(6), rng.normal(scale=5.0, size=model.n_joints)]
    return q, np.r_[vb, qd], tau


# ----------------------------------------------------------------------------- systems


@dataclass
class Rig:
    """A system with its target, its open twin, a Pinocchio twin and sampled states."""

    name: str
    system: System
    model: CompiledModel
    open_model: CompiledModel
    spread: float
    pmodel: pin.Model = field(repr=False)
    pdata: pin.Data = field(repr=False)
    ee_frames: list[int] = field(repr=False)
    cms: object = field(repr=False)
    cds: object = field(repr=False)
    _states: dict = field(default_factory=dict, repr=False)

    def states(self, n: int, seed: int, zero_momentum: bool = False):
        key = (n, seed, zero_momentum)
        if key not in self._states:
            rng = np.random.default_rng(seed)
            self._states[key] = [
                random_state(self.model, rng, self.spread, zero_momentum) for _ in range(n)
            ]
        return self._states[key]


def _make_rig(name: str) -> Rig:
    if name == "paper":
        system, spread = load_preset("paper"), 0.3
    else:
        # three unequal 6-link arms, a target with off-centre CoM and a full inertia tensor
        system, spread = random_system(np.random.default_rng(11), 3, 6, "modified"), 0.2
    model = compile_system(system)
    open_model = compile_system(system, target=False)
    pm, _, ef, lj = P.build(system, with_target=True, target_in_ee1=model.grasps[0])
    pd = pm.createData()
    # the grasp closes at q0 (compile_system takes it from there): place each EE frame on
    # arm 1's last joint at q0
    pin.framesForwardKinematics(pm, pd, P.q_to_pin(model.initial_configuration()))
    cms = pin.StdVec_RigidConstraintModel()
    cds = pin.StdVec_RigidConstraintData()
    for a in range(1, model.n_arms):
        fr = pm.frames[ef[a]].placement
        on_arm1 = pd.oMi[lj[0]].inverse() * pd.oMi[lj[a]] * fr
        cm = pin.RigidConstraintModel(
            pin.ContactType.CONTACT_6D, pm, lj[a], fr, lj[0], on_arm1, pin.ReferenceFrame.LOCAL
        )
        cms.append(cm)
        cds.append(cm.createData())
    pin.initConstraintDynamics(pm, pd, cms, cds)
    return Rig(name, system, model, open_model, spread, pm, pd, ef, cms, cds)


_RIGS: dict[str, Rig] = {}


@pytest.fixture(scope="module", params=["paper", "random3"])
def rig(request) -> Rig:
    if request.param not in _RIGS:
        _RIGS[request.param] = _make_rig(request.param)
    return _RIGS[request.param]


def grasp_map(pe: np.ndarray, pt: np.ndarray) -> np.ndarray:
    """``J_te`` (6m, 6) of Eq. 5: EE twists from the target twist, ``[[E, -[r_a]x], [0, E]]``."""
    return np.vstack([x_shift(p - pt) for p in pe])


def internal_projector(Jte: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``J_te^{T+} = Xi J_te (J_te^T Xi J_te)^-1`` (Eq. 19) and ``E - J_te^{T+} J_te^T``."""
    Xi = np.kron(np.eye(Jte.shape[0] // 6), THETA)
    pinv = Xi @ Jte @ np.linalg.inv(Jte.T @ Xi @ Jte)
    return pinv, np.eye(Jte.shape[0]) - pinv @ Jte.T


# ----------------------------------------------------------------------------- 1 (a)


def test_states_are_closed_and_consistent(rig: Rig):
    for q, v, _ in rig.states(N_PIN, 1):
        assert np.max(np.abs(loop_residual(rig.model, q)[0])) < 1e-13
        assert np.max(np.abs(loop_jacobian(rig.model, q) @ v)) < 1e-12


def test_matches_pinocchio_constraint_dynamics(rig: Rig):
    """Accelerations and grasp wrenches against ``pin.constraintDynamics`` (6-D, LOCAL)."""
    m, nv = rig.model.n_arms, rig.model.nv
    prox = pin.ProximalSettings(1e-14, 1e-12, 5)
    worst_a = worst_f = 0.0
    for q, v, tau in rig.states(N_PIN, 1):
        s = closed_chain_dynamics(rig.model, q, v, tau, baumgarte=(0.0, 0.0))
        qp, T = P.q_to_pin(q), P.velocity_map(q, nv)
        vp = T.T @ v  # T is orthogonal
        ap = pin.constraintDynamics(
            rig.pmodel, rig.pdata, qp, vp, T.T @ tau, rig.cms, rig.cds, prox
        )
        worst_a = max(worst_a, rel_err(s.nu_dot, T @ ap + P.accel_offset(q, vp)))
        lam = rig.pdata.lambda_c.reshape(m - 1, 6)
        pin.framesForwardKinematics(rig.pmodel, rig.pdata, qp)
        ref = np.empty((m - 1, 6))
        for a in range(1, m):
            R = rig.pdata.oMf[rig.ee_frames[a]].rotation
            ref[a - 1] = np.r_[-R @ lam[a - 1, :3], -R @ lam[a - 1, 3:]]
        worst_f = max(worst_f, rel_err(s.wrenches[1:], ref))
    print(f"\n{rig.name}: vs Pinocchio, accelerations {worst_a:.2e}, wrenches {worst_f:.2e}")
    # measured 1.2e-13 (paper), 6.9e-14 (random3): 100x above the worst
    assert worst_a <= 1e-11
    assert worst_f <= 1e-11


def test_wrenches_balance_the_open_tree(rig: Rig):
    """Base + arms without the target, loaded by ``-wrenches``, move with ``nu_dot``.

    Pinocchio only sees the loop forces; this also checks arm 1's wrench, which the kernel
    gets from the target's Newton-Euler equation.
    """
    for q, v, tau in rig.states(N_STATES, 2):
        s = closed_chain_dynamics(rig.model, q, v, tau, baumgarte=(0.0, 0.0))
        Jo, Jm = jacobians(rig.open_model, q)
        load = sum(np.hstack([Jo[a], Jm[a]]).T @ s.wrenches[a] for a in range(rig.model.n_arms))
        # measured 1.2e-13 at worst (random3)
        assert rel_err(inverse_dynamics(rig.open_model, q, v, s.nu_dot) + load, tau) < 1e-11


# ----------------------------------------------------------------------------- 1 (b)


def test_internal_force_eq17_19(rig: Rig):
    """``J_te^T f_I = 0``, ``f_E + f_I = f``, and Eq. 18-19 written out give the kernel's f_I."""
    for q, v, tau in rig.states(N_STATES, 3):
        s = closed_chain_dynamics(rig.model, q, v, tau)
        ee = end_effector_poses(rig.model, q)
        assert rel_err(s.ee_positions, ee[:, :3, 3]) < 1e-12
        assert rel_err(s.target_position, target_pose(rig.model, q)[:3, 3]) < 1e-12
        Jte = grasp_map(s.ee_positions, s.target_position)
        pinv, proj = internal_projector(Jte)
        f = s.wrenches.ravel()
        scale = max(float(np.max(np.abs(f))), 1.0)
        fI, fE = s.internal.ravel(), pinv @ (Jte.T @ f)
        assert np.max(np.abs(Jte.T @ fI)) / scale < 1e-12
        assert np.max(np.abs(fE + fI - f)) / scale < 1e-12
        assert np.max(np.abs(proj @ f - fI)) / scale < 1e-12
        assert np.max(np.abs(Jte.T @ pinv - np.eye(6))) < 1e-12  # a right inverse of J_te^T


# ----------------------------------------------------------------------------- 1 (c)


def test_internal_torque_shifts_internal_force(rig: Rig):
    """``tau_I = J_g^T u`` with u internal: f_I changes by u, accelerations do not."""
    m = rig.model.n_arms
    rng = np.random.default_rng(4)
    for q, v, tau in rig.states(N_STATES, 4):
        s0 = closed_chain_dynamics(rig.model, q, v, tau)
        if m == 2:
            u0 = np.r_[20.0, 0, 0, 0, 0, 0, -20.0, 0, 0, 0, 0, 0]  # the paper's f_Id
        else:
            u0 = rng.normal(scale=20.0, size=6 * m)
        _, proj = internal_projector(grasp_map(s0.ee_positions, s0.target_position))
        u = proj @ u0
        Jg = gjm(rig.model, q)["Jg"]
        # J_o^T u = 0 for an internal wrench, so J_g^T u = J_m^T u (NOTES.md)
        Jm = np.vstack(jacobians(rig.model, q)[1])
        assert np.max(np.abs(Jg.T @ u - Jm.T @ u)) < 1e-10
        s1 = closed_chain_dynamics(rig.model, q, v, tau + np.r_[np.zeros(6), Jg.T @ u])
        assert np.max(np.abs(s1.internal.ravel() - s0.internal.ravel() - u)) < 1e-9
        assert rel_err(s1.nu_dot, s0.nu_dot) < 4e-12  # measured 3.8e-14 (paper)


# ----------------------------------------------------------------------------- 1 (d)


def _advance(q: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
    """Configuration after a step ``h`` along ``v`` (base rotated by exp(h [w]x))."""
    out = q.copy()
    out[:3] += h * v[:3]
    R = pin.exp3(h * v[3:6]) @ P.rotation(q)
    x, y, z, w = pin.Quaternion(R).coeffs()
    out[3:7] = [w, x, y, z]
    out[7:] += h * v[6:]
    return out


def _target_twist(model: CompiledModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Target twist from arm 1's EE twist (Eq. 6) shifted to the target origin."""
    Jo, Jm = jacobians(model, q)
    pe = end_effector_poses(model, q)[0, :3, 3]
    return x_shift(target_pose(model, q)[:3, 3] - pe) @ (Jo[0] @ v[:6] + Jm[0] @ v[6:])


def test_target_newton_euler(rig: Rig):
    """Sum of EE wrenches about the target origin = the target's own ``M_t A_t + b_t``.

    ``A_t`` by central differences along ``(v, nu_dot)``: the second-order terms of the state
    path cancel in a central difference, so first-order state steps suffice (error O(h^2)).
    """
    tgt = rig.system.target
    assert tgt is not None
    h = 1e-5
    for q, v, tau in rig.states(N_STATES, 5):
        s = closed_chain_dynamics(rig.model, q, v, tau)
        a = s.nu_dot
        Vt = _target_twist(rig.model, q, v)
        assert rel_err(s.target_twist, Vt) < 1e-12
        At = (
            _target_twist(rig.model, _advance(q, v, h), v + h * a)
            - _target_twist(rig.model, _advance(q, v, -h), v - h * a)
        ) / (2 * h)
        # Newton-Euler about the CoM, moved to the target origin
        R = target_pose(rig.model, q)[:3, :3]
        c, Ic, w, dw = R @ tgt.com, R @ tgt.inertia @ R.T, Vt[3:], At[3:]
        F = tgt.mass * (At[:3] + np.cross(dw, c) + np.cross(w, np.cross(w, c)))
        ref = np.r_[F, Ic @ dw + np.cross(w, Ic @ w) + np.cross(c, F)]
        r = s.ee_positions - s.target_position
        W = s.wrenches
        net = np.r_[W[:, :3].sum(0), (W[:, 3:] + np.cross(r, W[:, :3])).sum(0)]
        assert rel_err(net, ref) < 1e-8


# ----------------------------------------------------------------------------- 2


def test_reduced_building_blocks(rig: Rig):
    """Pieces of the derivation in :func:`reduced_model`, checked one by one."""
    model, om = rig.model, rig.open_model
    tol = 1e-11  # the relative errors below measure 7.4e-14 at worst (paper)
    for q, v, _ in rig.states(4, 6, zero_momentum=True):
        red = reduced_model(om, model, q, v)
        Mo, Mw = mass_matrix(om, q), mass_matrix(model, q)
        # the base rows are the momentum: M_bb^-1 M_bt = H1^-1 H2, with and without target
        assert rel_err(-np.linalg.solve(Mo[:6, :6], Mo[:6, 6:]), gjm(om, q)["Jbm"]) < tol
        assert rel_err(-np.linalg.solve(Mw[:6, :6], Mw[:6, 6:]), gjm(model, q)["Jbm"]) < tol
        # M_t at the target origin: the merged tree is the open tree plus J_t^T M_t J_t
        Jo, Jm = jacobians(model, q)
        pe = end_effector_poses(model, q)[0, :3, 3]
        Jt = x_shift(red["target_position"] - pe) @ np.hstack([Jo[0], Jm[0]])
        assert rel_err(Jt.T @ red["Mt"] @ Jt, Mw - Mo) < tol
        # at zero momentum the EE twists are J_g theta_dot = J_te V_t (Eq. 8)
        V = red["Jg"] @ v[6:]
        assert rel_err(V, red["Jte"] @ red["target_twist"]) < tol
        # internal basis: orthonormal, J_te^T B = 0, and J_g^T, J_g°^T agree on it
        B = red["internal_basis"]
        assert np.max(np.abs(B.T @ B - np.eye(B.shape[1]))) < 1e-12
        assert np.max(np.abs(red["Jte"].T @ B)) < 1e-12
        assert rel_err(red["Jg_open"].T @ B, red["Jg"].T @ B) < tol


@pytest.mark.parametrize("zero_momentum", [True, False], ids=["P=0", "P!=0"])
def test_reduced_exact_identity(rig: Rig, zero_momentum: bool):
    """The exact form reproduces the full solve's joint accelerations and internal force."""
    tol = 2e-11  # measured 1.5e-13 at worst (paper, P = 0)
    for q, v, tau in rig.states(N_STATES, 7, zero_momentum):
        s = closed_chain_dynamics(rig.model, q, v, tau, baumgarte=(0.0, 0.0))
        red = reduced_model(rig.open_model, rig.model, q, v)
        th, fI = s.nu_dot[6:], s.internal
        lhs = red["H_exact"] @ th + red["N_exact"]
        assert rel_err(lhs, tau[6:] - red["Jg_open"].T @ fI.ravel()) < tol
        th_r, fI_r = solve_reduced(red, tau[6:], exact=True)
        assert rel_err(th_r, th) < tol
        assert rel_err(fI_r, fI) < tol


def test_paper_form_deviation(rig: Rig):
    """Measure how far Eq. 20-21 (one J_g, with the target) is from the exact model.

    Expected of order ``m_t / m_total``; the forms differ only by ``(J_g - J_g°)^T f_E``.
    Measured (max over 12 zero-momentum states; theta_ddot and f_I relative to the largest
    exact entry, the Eq. 20 residual at the exact motion relative to max|tau|):

    =======  ===========  ==========  =======  ======================  ===============
    system   m_t/m_total  theta_ddot  f_I      ||J_g-J_g°|| / ||J_g||  Eq. 20 residual
    =======  ===========  ==========  =======  ======================  ===============
    paper    5.41e-3      1.27e-3     7.87e-3  4.77e-3                 5.94e-3
    random3  1.09e-2      4.54e-4     1.24e-3  7.62e-3                 5.96e-3
    =======  ===========  ==========  =======  ======================  ===============
    """
    sysm = rig.system
    assert sysm.target is not None
    m_arms = sum(arm.mass for arm in sysm.arms)
    ratio = sysm.target.mass / (sysm.base.mass + m_arms + sysm.target.mass)
    e_acc = e_f = e_j = e_res = 0.0
    for q, v, tau in rig.states(N_STATES, 8, zero_momentum=True):
        red = reduced_model(rig.open_model, rig.model, q, v)
        th_x, fI_x = solve_reduced(red, tau[6:], exact=True)
        th_p, fI_p = solve_reduced(red, tau[6:])
        e_acc = max(e_acc, rel_err(th_p, th_x))
        e_f = max(e_f, rel_err(fI_p, fI_x))
        e_j = max(
            e_j, float(np.linalg.norm(red["Jg"] - red["Jg_open"]) / np.linalg.norm(red["Jg"]))
        )
        # residual of Eq. 20 at the true motion, relative to the joint torques
        res = red["H"] @ th_x + red["N"] - tau[6:] + red["Jg"].T @ fI_x.ravel()
        e_res = max(e_res, float(np.max(np.abs(res)) / np.max(np.abs(tau[6:]))))
    print(
        f"\n{rig.name}: m_t/m_total {ratio:.2e}; paper form vs exact: theta_ddot {e_acc:.2e}, "
        f"f_I {e_f:.2e}, |J_g - J_g°|/|J_g| {e_j:.2e}, Eq. 20 residual / |tau| {e_res:.2e}"
    )
    # loose sanity bounds only: the approximation is small but not round-off
    assert 1e-8 < e_acc < 50 * ratio
    assert e_f < 50 * ratio

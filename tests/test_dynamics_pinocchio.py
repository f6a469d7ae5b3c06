"""spacecoop's kinematics and dynamics against Pinocchio, an independent implementation.

Reference: Pinocchio (Carpentier et al., "The Pinocchio C++ library", SII 2019), driven through
``tests/_pinocchio.py``, which builds the model straight from the DH rows (not from
spacecoop's packed kernel frames), so a packing mistake in ``compile_system`` shows up here.

Convention conversions (derived in ``tests/_pinocchio.py``):

* configuration: Pinocchio's quaternion is ``(x, y, z, w)``, ours ``(w, x, y, z)``;
* velocity: Pinocchio's free flyer uses the base twist in the base frame, ours in the
  inertial frame, ``nu = T nu_pin`` with ``T = blockdiag(R, R, E)``;
* acceleration: Pinocchio's base acceleration is the derivative of the body-frame twist, ours
  the classical one, ``nu_dot = T a_pin + [R (w_loc x v_loc); 0]``;
* generalized force: power ``tau . nu = tau_pin . nu_pin`` gives ``tau = T^-T tau_pin``;
* momentum: Pinocchio's centroidal momentum is about the CoM, ours about the inertial
  origin O, ``L_O = L_G + c x P``;
* gravity: zero in the Pinocchio model (a free-floating system in orbit).

Every comparison uses the relative error ``max|ours - ref| / max(max|ref|, 1)``: relative to
the largest entry of the reference, with a floor of 1 so that a reference that is zero (or
tiny) is compared in absolute terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import _pinocchio as P
import numpy as np
import pinocchio as pin
import pytest
from _helpers import rel_err
from _systems import random_state, random_system

from spacecoop.dynamics import (
    CompiledModel,
    bias_forces,
    compile_system,
    end_effector_poses,
    forward_dynamics,
    gjm,
    inverse_dynamics,
    jacobians,
    link_poses,
    mass_matrix,
    momentum,
    momentum_matrices,
    percall,
    target_pose,
)
from spacecoop.model.presets import load_preset

#: Worst measured over all systems and quantities: 1.9e-13 (forward dynamics, paper system);
RTOL = 2e-11
N_STATES = 50
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class Case:
    """A compiled spacecoop model, its Pinocchio twin and a fixed sample of states."""

    name: str
    model: CompiledModel
    pmodel: pin.Model
    pdata: pin.Data
    link_frames: list[int]
    ee_frames: list[int]
    states: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]  # (q, v, tau, a)

    def pin_state(self, q: np.ndarray, v: np.ndarray):
        """Pinocchio configuration, velocity map ``T`` and its inverse, Pinocchio velocity."""
        T = P.velocity_map(q, self.model.nv)
        Ti = T.T  # T is orthogonal (blockdiag of rotations and E)
        return P.q_to_pin(q), T, Ti, Ti @ v


def _make_case(name: str, seed: int) -> Case:
    rng = np.random.default_rng(seed)
    if name.startswith("paper"):
        system = load_preset("paper")
        with_target = name == "paper-target"
    else:
        # random-<convention>[-target]: 3 arms of unequal length, fixed seed
        _, convention, *rest = name.split("-")
        with_target = bool(rest)
        system = random_system(rng, 3, (6, 4, 7), convention, target=with_target)
    model = compile_system(system, target=with_target)
    assert model.with_target == with_target
    if with_target:
        pm, lf, ef, _ = P.build(system, with_target=True, target_in_ee1=model.grasps[0])
    else:
        pm, lf, ef, _ = P.build(system)
    # The kernels model a system in orbit; a nonzero Pinocchio gravity would enter every
    # dynamics reference through the bias term.
    assert np.all(pm.gravity.vector == 0.0)
    states = []
    for _ in range(N_STATES):
        q, v = random_state(rng, model.nq, model.nv)
        states.append((q, v, rng.normal(size=model.nv), rng.normal(size=model.nv)))
    return Case(name, model, pm, pm.createData(), lf, ef, states)


CASES = {
    "paper-open": 1,
    "paper-target": 2,
    "random-standard": 3,
    "random-modified": 4,
    # the paper's target has its CoM at its frame and an isotropic inertia, which would hide a
    # wrong grasp rotation; a random target does not
    "random-modified-target": 5,
    "random-standard-target": 6,
}


@pytest.fixture(scope="module", params=list(CASES))
def case(request) -> Case:
    return _make_case(request.param, CASES[request.param])


def _frame_jacobian(c: Case, qp: np.ndarray, fid: int, Ti: np.ndarray) -> np.ndarray:
    """Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian, in spacecoop's velocity coordinates."""
    return pin.computeFrameJacobian(c.pmodel, c.pdata, qp, fid, LWA) @ Ti


def _momentum_map_at_origin(c: Case, qp: np.ndarray, Ti: np.ndarray) -> np.ndarray:
    """``[H1 H2]`` from Pinocchio's centroidal map, shifted from the CoM to the origin."""
    Ag = pin.computeCentroidalMap(c.pmodel, c.pdata, qp).copy()
    com = c.pdata.com[0].copy()
    X = np.eye(6)
    X[3:, :3] = np.array([[0.0, -com[2], com[1]], [com[2], 0.0, -com[0]], [-com[1], com[0], 0.0]])
    return X @ Ag @ Ti


def test_link_and_end_effector_poses(case: Case) -> None:
    """Link DH frames, EE frames and the target frame against Pinocchio's ``oMf``."""
    c = case
    for q, *_ in c.states:
        pin.framesForwardKinematics(c.pmodel, c.pdata, P.q_to_pin(q))
        ours = link_poses(c.model, q)
        ref = np.array([c.pdata.oMf[f].homogeneous for f in c.link_frames])
        assert rel_err(ours, ref) <= RTOL
        ours = end_effector_poses(c.model, q)
        ref = np.array([c.pdata.oMf[f].homogeneous for f in c.ee_frames])
        assert rel_err(ours, ref) <= RTOL
        assert rel_err(target_pose(c.model, q), ref[0] @ c.model.grasps[0]) <= RTOL


def test_jacobians(case: Case) -> None:
    """``J_o``, ``J_m`` against ``computeFrameJacobian(..., LOCAL_WORLD_ALIGNED)``."""
    c = case
    for q, *_ in c.states:
        qp, _, Ti, _ = c.pin_state(q, np.zeros(c.model.nv))
        Jo, Jm = jacobians(c.model, q)
        for a, fid in enumerate(c.ee_frames):
            J = _frame_jacobian(c, qp, fid, Ti)
            assert rel_err(Jo[a], J[:, :6]) <= RTOL
            # J_m covers all joints; the other arms' columns are zero in both
            assert rel_err(Jm[a], J[:, 6:]) <= RTOL


def test_mass_matrix(case: Case) -> None:
    """``M`` against ``crba``; equal kinetic energies give ``M = T^-T M_pin T^-1``."""
    c = case
    for q, *_ in c.states:
        qp, _, Ti, _ = c.pin_state(q, np.zeros(c.model.nv))
        Mp = pin.crba(c.pmodel, c.pdata, qp)
        # crba's contract is the upper triangle only
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        assert rel_err(mass_matrix(c.model, q), Ti.T @ Mp @ Ti) <= RTOL


def test_bias_forces(case: Case) -> None:
    """``C(q, nu)`` against ``rnea`` at the Pinocchio acceleration for ``nu_dot = 0``.

    ``nu_dot = T a_pin + [R (w_loc x v_loc); 0] = 0`` gives ``a_pin = [-(w_loc x v_loc); 0]``.
    """
    c = case
    for q, v, *_ in c.states:
        qp, T, _, vp = c.pin_state(q, v)
        a0 = np.zeros(c.model.nv)
        a0[:3] = -np.cross(vp[3:6], vp[:3])
        ref = T @ pin.rnea(c.pmodel, c.pdata, qp, vp, a0)  # T^-T = T
        assert rel_err(bias_forces(c.model, q, v), ref) <= RTOL


def test_forward_dynamics(case: Case) -> None:
    """``nu_dot`` against ``aba`` with ``tau_pin = T^T tau``, converted back to ``nu_dot``."""
    c = case
    for q, v, tau, _ in c.states:
        qp, T, _, vp = c.pin_state(q, v)
        ap = pin.aba(c.pmodel, c.pdata, qp, vp, T.T @ tau)
        ref = T @ ap + P.accel_offset(q, vp)
        assert rel_err(forward_dynamics(c.model, q, v, tau), ref) <= RTOL


def test_percall_against_pinocchio(case: Case) -> None:
    """The per-call API (:mod:`spacecoop.dynamics.percall`) against Pinocchio: forward
    dynamics by the articulated-body algorithm against ``aba``, the mass matrix against
    ``crba``, inverse dynamics against ``rnea``; the GJM and the bias equal the typed
    wrappers' (the same kernels, checked against Pinocchio above) bit for bit."""
    c = case
    data = percall.create_data(c.model)
    for q, v, tau, a in c.states:
        qp, T, Ti, vp = c.pin_state(q, v)
        ref = T @ pin.aba(c.pmodel, c.pdata, qp, vp, T.T @ tau) + P.accel_offset(q, vp)
        assert rel_err(percall.forward_dynamics(c.model, data, q, v, tau), ref) <= RTOL
        Mp = pin.crba(c.pmodel, c.pdata, qp)
        Mp = np.triu(Mp) + np.triu(Mp, 1).T
        assert rel_err(percall.mass_matrix(c.model, data, q), T @ Mp @ T.T) <= RTOL
        ap = Ti @ (a - P.accel_offset(q, vp))
        ref = T @ pin.rnea(c.pmodel, c.pdata, qp, vp, ap)
        assert rel_err(percall.inverse_dynamics(c.model, data, q, v, a), ref) <= RTOL
        assert np.array_equal(percall.bias(c.model, data, q, v), bias_forces(c.model, q, v))
        assert np.array_equal(percall.gjm(c.model, data, q), gjm(c.model, q)["Jg"])


def test_inverse_dynamics(case: Case) -> None:
    """``tau`` against ``rnea`` at ``a_pin = T^-1 (nu_dot - offset)``, ``tau = T^-T tau_pin``."""
    c = case
    for q, v, _, a in c.states:
        qp, T, Ti, vp = c.pin_state(q, v)
        ap = Ti @ (a - P.accel_offset(q, vp))
        ref = T @ pin.rnea(c.pmodel, c.pdata, qp, vp, ap)
        assert rel_err(inverse_dynamics(c.model, q, v, a), ref) <= RTOL


def test_momentum(case: Case) -> None:
    """``[P; L_O]`` against ``computeCentroidalMomentum``, moved to O by ``L_O = L_G + c x P``."""
    c = case
    for q, v, *_ in c.states:
        qp, _, _, vp = c.pin_state(q, v)
        hg = pin.computeCentroidalMomentum(c.pmodel, c.pdata, qp, vp)
        com = c.pdata.com[0]
        ref = np.r_[hg.linear, hg.angular + np.cross(com, hg.linear)]
        assert rel_err(momentum(c.model, q, v), ref) <= RTOL


def test_momentum_matrices(case: Case) -> None:
    """``H1``, ``H2`` (Eq. 7) against Pinocchio's centroidal map shifted to O.

    Also the identity ``momentum = H1 nu_b + H2 theta_dot`` against Pinocchio's momentum.
    """
    c = case
    for q, v, *_ in c.states:
        qp, _, Ti, vp = c.pin_state(q, v)
        H1, H2 = momentum_matrices(c.model, q)
        H = _momentum_map_at_origin(c, qp, Ti)
        assert rel_err(H1, H[:, :6]) <= RTOL
        assert rel_err(H2, H[:, 6:]) <= RTOL
        hg = pin.computeCentroidalMomentum(c.pmodel, c.pdata, qp, vp)
        ref = np.r_[hg.linear, hg.angular + np.cross(c.pdata.com[0], hg.linear)]
        assert rel_err(H1 @ v[:6] + H2 @ v[6:], ref) <= RTOL


def test_gjm(case: Case) -> None:
    """``J_bm``, ``J_g`` (Eq. 8-9) against their assembly from Pinocchio, and their meaning.

    * ``J_bm = -H1^-1 H2`` and ``J_g = J_m - J_o H1^-1 H2`` from Pinocchio's centroidal map
      and frame Jacobians;
    * the base twist ``J_bm theta_dot`` gives zero momentum (Pinocchio's momentum), relative
      to the manipulators' own momentum ``H2 theta_dot``;
    * ``J_g theta_dot`` is the EE twist of that zero-momentum motion (Pinocchio's frame
      Jacobians), and equals ``J_o J_bm theta_dot + J_m theta_dot`` with spacecoop's own
      ``J_o``, ``J_m``.
    """
    c = case
    m = c.model.n_arms
    for q, v, *_ in c.states:
        qp, T, Ti, _ = c.pin_state(q, v)
        out = gjm(c.model, q)
        H = _momentum_map_at_origin(c, qp, Ti)
        assert rel_err(out["H1"], H[:, :6]) <= RTOL
        assert rel_err(out["H2"], H[:, 6:]) <= RTOL
        Jbm_ref = -np.linalg.solve(H[:, :6], H[:, 6:])
        assert rel_err(out["Jbm"], Jbm_ref) <= RTOL
        J = np.array([_frame_jacobian(c, qp, f, Ti) for f in c.ee_frames])
        Jg_ref = np.concatenate([J[a, :, 6:] + J[a, :, :6] @ Jbm_ref for a in range(m)])
        assert rel_err(out["Jg"], Jg_ref) <= RTOL

        thd = v[6:]
        nu = np.r_[out["Jbm"] @ thd, thd]
        vp = Ti @ nu
        hg = pin.computeCentroidalMomentum(c.pmodel, c.pdata, qp, vp)
        h = np.r_[hg.linear, hg.angular + np.cross(c.pdata.com[0], hg.linear)]
        assert np.max(np.abs(h)) <= RTOL * max(float(np.max(np.abs(H[:, 6:] @ thd))), 1.0)
        assert rel_err(out["Jg"] @ thd, np.concatenate([Ja @ nu for Ja in J])) <= RTOL
        Jo, Jm = jacobians(c.model, q)
        twists = np.concatenate([Jo[a] @ nu[:6] + Jm[a] @ thd for a in range(m)])
        assert rel_err(out["Jg"] @ thd, twists) <= RTOL

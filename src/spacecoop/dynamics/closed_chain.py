"""Closed-chain dynamics of the target held by all arms: typed layer.

See :mod:`.closed_chain_kernels` for the formulation (target merged into arm 1's last body,
one 6-D loop per other grasp, Schur-complement KKT solve, Baumgarte stabilisation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import kernel
from .closed_chain_kernels import constrained_dynamics, grasp_wrenches, internal_force
from .compiled import CompiledModel, as_vector, scratch
from .entry import prepare

#: Default Baumgarte gains (alpha [1/s], beta [1/s]): critically damped constraint-error
#: dynamics e'' + 2 alpha e' + beta^2 e = 0 with a 20 ms time constant, slow against the
#: 1 ms step (RK4 stays far inside its stability region) and fast against the motion.
BAUMGARTE = (50.0, 50.0)


class ConstraintSingular(np.linalg.LinAlgError):
    """The grasp constraints are dependent at this configuration (J_c M^-1 J_c^T singular)."""


@dataclass(frozen=True)
class ClosedChainState:
    """Result of one closed-chain dynamics evaluation (SI, inertial frame).

    Attributes
    ----------
    nu_dot : ndarray, shape (nv,)
        Generalized accelerations ``[dv_b/dt; dw/dt; theta_ddot]``.
    wrenches : ndarray, shape (m, 6)
        Wrench each end effector applies to the target: force [N], moment about the
        end-effector origin [N m].
    internal : ndarray, shape (m, 6)
        Internal part of ``wrenches`` (Eq. 17-19).
    ee_positions : ndarray, shape (m, 3)
        End-effector origins [m].
    target_position : ndarray, shape (3,)
        Target frame origin [m].
    target_twist : ndarray, shape (6,)
        ``[v of the target origin; w]``.
    loop_forces : ndarray, shape (6 (m-1),)
        Lagrange multipliers of the loops (force at the inertial origin on arm a's last body).
    """

    nu_dot: np.ndarray
    wrenches: np.ndarray
    internal: np.ndarray
    ee_positions: np.ndarray
    target_position: np.ndarray
    target_twist: np.ndarray
    loop_forces: np.ndarray


@kernel
def _closed_chain_entry(model, q, v, tau, alpha, beta, ws, out):
    """Eq. 14-19 at one state: ``out = (nu_dot, lam, W, WI, pe, pt, Vt)`` filled."""
    a, lam, W, WI, pe, pt, Vt = out
    mf, mi, _ = model
    kdata = prepare(mf, mi, q, ws)
    status = constrained_dynamics(model, q, v, tau, alpha, beta, kdata, a, lam)
    if status != 0:
        return status
    grasp_wrenches(mf, mi, q, a, lam, kdata, W, pe, pt, Vt)
    internal_force(W, pe, pt, WI)
    return 0


def closed_chain_dynamics(
    model: CompiledModel,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    *,
    baumgarte: tuple[float, float] = BAUMGARTE,
) -> ClosedChainState:
    """Accelerations and grasp wrenches of the closed chain under generalized forces ``tau``.

    Parameters
    ----------
    model : CompiledModel
        Compiled with the target (``compile_system(system, target=True)``).
    q, v : ndarray
        State (see :mod:`.tree`); ``v`` should satisfy the loop constraints.
    tau : ndarray, shape (nv,)
        Generalized forces: base force and moment (zero for a free-floating base), then joint
        torques.
    baumgarte : (float, float)
        Constraint stabilisation gains; (0, 0) gives the exact index-3 solution.

    Raises
    ------
    ConstraintSingular
        If the grasp constraints are singular at ``q``.
    """
    nv, m = model.nv, model.n_arms
    a = np.empty(nv)
    lam = np.zeros(6 * max(m - 1, 0))
    W = np.empty((m, 6))
    WI = np.empty((m, 6))
    pe = np.empty((m, 3))
    pt = np.empty(3)
    Vt = np.empty(6)
    status = _closed_chain_entry(
        model.arrays, as_vector(q, model.nq, "q"), as_vector(v, nv, "v"), as_vector(tau, nv, "tau"),
        float(baumgarte[0]), float(baumgarte[1]), scratch(model), (a, lam, W, WI, pe, pt, Vt),
    )  # fmt: skip
    if status == 1:
        raise np.linalg.LinAlgError("mass matrix is not positive definite")
    if status == 2:
        raise ConstraintSingular(
            f"grasp constraints are singular at joint angles {np.round(q[7:], 6).tolist()} rad"
        )
    return ClosedChainState(a, W, WI, pe, pt, Vt, lam)


def closed_chain_inverse_dynamics(
    model: CompiledModel, q: np.ndarray, v: np.ndarray, qdd: np.ndarray
) -> np.ndarray:
    """Smallest joint torques whose closed-chain motion best matches joint accelerations
    ``qdd`` (least squares; exact when ``qdd`` is consistent with the loops).

    The joint accelerations are affine in the torques, ``qdd = A tau + b``; ``A`` has the
    internal-force directions as its null space, so the minimum-norm solution carries no
    internal force. Costs n + 1 closed-chain solves (used for warm starts and baselines,
    not in the hot loop).
    """
    n = model.n_joints
    tau = np.zeros(model.nv)
    b = closed_chain_dynamics(model, q, v, tau, baumgarte=(0.0, 0.0)).nu_dot[6:]
    A = np.empty((n, n))
    for j in range(n):
        tau[:] = 0.0
        tau[6 + j] = 1.0
        A[:, j] = closed_chain_dynamics(model, q, v, tau, baumgarte=(0.0, 0.0)).nu_dot[6:] - b
    sol, *_ = np.linalg.lstsq(A, np.asarray(qdd, dtype=float) - b, rcond=1e-10)
    return np.asarray(sol)


def internal_part(W: np.ndarray, pe: np.ndarray, pt: np.ndarray) -> np.ndarray:
    """Internal part (Eq. 17-19) of end-effector wrenches ``W`` (m, 6) at EE origins ``pe``
    (m, 3) and target origin ``pt`` (3,) [N, N m]."""
    out = np.zeros_like(W, dtype=float)
    internal_force(np.ascontiguousarray(W, dtype=float), pe, np.asarray(pt, dtype=float), out)
    return out

"""Dynamics of the open free-floating tree (base 6 DOF + all joints), typed layer.

Generalized coordinates ``q = [p_b (3), quaternion w x y z (4), theta (n)]`` and velocities
``nu = [v_b (3), w (3), theta_dot (n)]``, with ``v_b`` the velocity of the base frame
origin and ``w`` the base angular velocity, both in the inertial frame. The equations of
motion are ``M(q) nu_dot + C(q, nu) = tau`` (paper Eq. 14 before the base is eliminated);
``tau`` holds the force and moment about the base origin (inertial frame) first, then the
joint torques.
"""

from __future__ import annotations

import numpy as np

from . import entry
from .compiled import CompiledModel, scratch


def _vec(x: np.ndarray, n: int, name: str) -> np.ndarray:
    a = np.ascontiguousarray(x, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},); got {a.shape}")
    return a


def mass_matrix(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """Joint-space mass matrix ``M(q)`` (nv x nv), by the composite-rigid-body algorithm."""
    out = np.empty((model.nv, model.nv))
    entry.mass_matrix_entry(model.mf, model.mi, _vec(q, model.nq, "q"), out, scratch(model))
    return out


def bias_forces(model: CompiledModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Coriolis and centrifugal forces ``C(q, nu)`` (recursive Newton-Euler, zero accel.)."""
    out = np.empty(model.nv)
    entry.bias_entry(
        model.mf, model.mi, _vec(q, model.nq, "q"), _vec(v, model.nv, "v"), out, scratch(model)
    )
    return out


def inverse_dynamics(
    model: CompiledModel, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> np.ndarray:
    """Generalized forces ``M a + C`` that produce acceleration ``a`` (RNEA)."""
    out = np.empty(model.nv)
    entry.inverse_dynamics_entry(
        model.mf,
        model.mi,
        _vec(q, model.nq, "q"),
        _vec(v, model.nv, "v"),
        _vec(a, model.nv, "a"),
        out,
        scratch(model),
    )
    return out


def forward_dynamics(
    model: CompiledModel, q: np.ndarray, v: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """Accelerations ``nu_dot`` of the open tree under ``tau`` (articulated-body algorithm,
    :mod:`.aba`; :func:`.entry.forward_dynamics_entry` is the mass-matrix route).

    Allocates its result; :func:`.percall.forward_dynamics` writes into preallocated data.

    Raises
    ------
    numpy.linalg.LinAlgError
        If the inertia is not positive definite (a malformed model).
    """
    out = np.empty(model.nv)
    ok = entry.aba_entry(
        model.mf,
        model.mi,
        _vec(q, model.nq, "q"),
        _vec(v, model.nv, "v"),
        _vec(tau, model.nv, "tau"),
        out,
        scratch(model),
    )
    if not ok:
        raise np.linalg.LinAlgError("the inertia is not positive definite")
    return out

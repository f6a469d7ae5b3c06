"""Dynamics of the open free-floating tree (base 6 DOF + all joints), typed layer.

Generalized coordinates ``q = [p_b (3), quaternion w x y z (4), theta (n)]`` and velocities
``nu = [v_b (3), w (3), theta_dot (n)]``, with ``v_b`` the velocity of the base frame
origin and ``w`` the base angular velocity, both in the inertial frame. The equations of
motion are ``M(q) nu_dot + C(q, nu) = tau`` (paper Eq. 14 before the base is eliminated);
``tau`` holds the force and moment about the base origin (inertial frame) first, then the
joint torques.

These wrappers accept any array-like, check its shape and return a new array; they run the
per-call functions of :mod:`.percall` on this thread's data (``percall.thread_data``),
which is what a loop that wants no allocation calls directly.
"""

from __future__ import annotations

import numpy as np

from . import percall
from .compiled import CompiledModel, as_vector


def mass_matrix(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """Joint-space mass matrix ``M(q)`` (nv x nv), by the composite-rigid-body algorithm.

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    """
    d = percall.thread_data(model)
    return percall.mass_matrix(model, d, as_vector(q, model.nq, "q")).copy()


def bias_forces(model: CompiledModel, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Coriolis and centrifugal forces ``C(q, nu)`` (recursive Newton-Euler, zero accel.).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    v : ndarray, shape (nv,)
        Velocity ``[v_base, w_base, theta_dot]`` (inertial frame).
    """
    d = percall.thread_data(model)
    q, v = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v")
    return percall.bias(model, d, q, v).copy()


def inverse_dynamics(
    model: CompiledModel, q: np.ndarray, v: np.ndarray, a: np.ndarray
) -> np.ndarray:
    """Generalized forces ``M a + C`` that produce acceleration ``a`` (RNEA).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    v : ndarray, shape (nv,)
        Velocity ``[v_base, w_base, theta_dot]`` (inertial frame).
    a : ndarray, shape (nv,)
        Generalized acceleration.
    """
    d = percall.thread_data(model)
    q, v = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v")
    return percall.inverse_dynamics(model, d, q, v, as_vector(a, model.nv, "a")).copy()


def forward_dynamics(
    model: CompiledModel, q: np.ndarray, v: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """Accelerations ``nu_dot`` of the open tree under ``tau`` (articulated-body algorithm,
    :mod:`.aba`; :func:`.entry.forward_dynamics_entry` is the mass-matrix route).

    Parameters
    ----------
    model : CompiledModel
        The system packed by :func:`~spacecoop.dynamics.compile_system`.
    q : ndarray, shape (nq,)
        Configuration ``[p_base, quat_base (w, x, y, z), theta]``.
    v : ndarray, shape (nv,)
        Velocity ``[v_base, w_base, theta_dot]`` (inertial frame).
    tau : ndarray, shape (nv,)
        Generalized forces: base wrench (zero for a free base), then joint torques [N m].

    Raises
    ------
    numpy.linalg.LinAlgError
        If the inertia is not positive definite (a malformed model).
    """
    d = percall.thread_data(model)
    q, v = as_vector(q, model.nq, "q"), as_vector(v, model.nv, "v")
    return percall.forward_dynamics(model, d, q, v, as_vector(tau, model.nv, "tau")).copy()

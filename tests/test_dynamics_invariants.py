"""Physical invariants of the free-floating dynamics, checked without a reference library.

* The generalized Jacobian (paper Eq. 9) is the derivative of the end-effector poses along the
  zero-momentum motion: compared with a central finite difference of that motion, integrated.
* A passive (``tau = 0``) free-floating system conserves its momentum (no external force or
  moment) and its kinetic energy (no gravity, no dissipation): checked over 10 s of RK4.
* Structural identities over random systems (hypothesis): ``M`` symmetric positive definite,
  inverse dynamics undoes forward dynamics, ``momentum = H1 nu_b + H2 theta_dot`` (Eq. 7).

State layout (see :mod:`spacecoop.dynamics.tree`): ``q = [p_b, (w, x, y, z), theta]``,
``nu = [v_b, w, theta_dot]`` with the base twist in the inertial frame.
"""

from __future__ import annotations

import numpy as np
import pytest
from _helpers import rel_err
from _systems import random_state, random_system
from hypothesis import given, settings
from hypothesis import strategies as st

from spacecoop.dynamics import (
    CompiledModel,
    compile_system,
    end_effector_poses,
    forward_dynamics,
    gjm,
    inverse_dynamics,
    mass_matrix,
    momentum,
    momentum_matrices,
)
from spacecoop.model.presets import load_preset


def quat_rate(quat: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``0.5 [0, w] (x) quat``: quaternion rate for the angular velocity ``w`` (inertial frame).

    ``quat`` is scalar-first and maps base to inertial coordinates, so ``R' = [w]x R``, which
    is the left product with the pure quaternion ``w``.
    """
    qw, qx, qy, qz = quat
    wx, wy, wz = w
    return 0.5 * np.array(
        [
            -wx * qx - wy * qy - wz * qz,
            wx * qw + wy * qz - wz * qy,
            wy * qw + wz * qx - wx * qz,
            wz * qw + wx * qy - wy * qx,
        ]
    )


def config_rate(q: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """``dq/dt`` for the generalized velocity ``nu``: ``p_b' = v_b``, quaternion, joints."""
    qd = np.empty_like(q)
    qd[:3] = nu[:3]
    qd[3:7] = quat_rate(q[3:7], nu[3:6])
    qd[7:] = nu[6:]
    return qd


def log_so3(R: np.ndarray) -> np.ndarray:
    """Rotation vector of ``R``; via ``atan2(sin, cos)``, accurate for small angles too."""
    s = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    sn = float(np.linalg.norm(s))
    if sn == 0.0:
        return s
    return s * (np.arctan2(sn, 0.5 * (np.trace(R) - 1.0)) / sn)


# --------------------------------------------------------------------------- (a) GJM


def _zero_momentum_step(model: CompiledModel, q: np.ndarray, thd: np.ndarray, h: float):
    """One RK4 step of the zero-momentum motion: constant joint rates, base ``J_bm theta_dot``."""

    def f(x: np.ndarray) -> np.ndarray:
        return config_rate(x, np.r_[gjm(model, x)["Jbm"] @ thd, thd])

    k1 = f(q)
    k2 = f(q + 0.5 * h * k1)
    k3 = f(q + 0.5 * h * k2)
    k4 = f(q + h * k3)
    return q + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


@pytest.mark.parametrize(
    ("name", "convention", "seed"),
    [("paper", None, 11), ("random", "standard", 12), ("random", "modified", 13)],
)
def test_gjm_is_derivative_of_zero_momentum_motion(name, convention, seed) -> None:
    """``J_g theta_dot`` equals the finite-difference EE twist of the zero-momentum motion.

    Invariant: Eq. 9, ``V_e = J_g theta_dot`` when the base moves so that the total momentum
    stays zero (``nu_b = J_bm theta_dot``). The motion is integrated from ``q`` over
    ``t = +-h`` (one RK4 step each way, exact to O(h^5)) and differentiated centrally:
    ``v_e = (p_e(h) - p_e(-h)) / 2h`` and ``w_e = log(R_e(h) R_e(-h)^T) / 2h``.

    Tolerance 3e-9 (relative, floor 1): the central difference has a truncation error
    ``h^2 |x'''| / 6 ~ 1e-12`` for h = 1e-6 and rates of order 1, but the differences of
    poses of order 1 lose ``eps / h ~ 1e-10`` to rounding (measured: 3.0e-10, the largest
    over these cases and seeds 1-2 of both conventions, by running this body and printing
    ``rel_err``). 3e-9 is 10x that noise, while any modelling error (wrong term in ``J_bm``,
    wrong EE point) shows up at order 1e-3 or larger.
    """
    rng = np.random.default_rng(seed)
    if name == "paper":
        model = compile_system(load_preset("paper"), target=True)
    else:
        model = compile_system(random_system(rng, 3, (6, 4, 7), convention), target=True)
    h = 1e-6
    for _ in range(10):
        q, v = random_state(rng, model.nq, model.nv)
        thd = v[6:]
        ep = end_effector_poses(model, _zero_momentum_step(model, q, thd, h))
        em = end_effector_poses(model, _zero_momentum_step(model, q, thd, -h))
        fd = np.concatenate(
            [
                np.r_[
                    (ep[a, :3, 3] - em[a, :3, 3]) / (2 * h),
                    log_so3(ep[a, :3, :3] @ em[a, :3, :3].T) / (2 * h),
                ]
                for a in range(model.n_arms)
            ]
        )
        assert rel_err(gjm(model, q)["Jg"] @ thd, fd) <= 3e-9


# --------------------------------------------------------------------------- (b) passive motion


def _rk4_passive(model: CompiledModel, q: np.ndarray, v: np.ndarray, dt: float, n_steps: int):
    """Fixed-step RK4 of ``M nu_dot + C = 0``; yields ``(q, v)`` after every step.

    The quaternion is renormalised after each step (the kernels normalise on the fly, so this
    only keeps its norm from drifting; it does not change the attitude).
    """
    tau = np.zeros(model.nv)

    def f(x: np.ndarray, y: np.ndarray):
        return config_rate(x, y), forward_dynamics(model, x, y, tau)

    for _ in range(n_steps):
        k1q, k1v = f(q, v)
        k2q, k2v = f(q + 0.5 * dt * k1q, v + 0.5 * dt * k1v)
        k3q, k3v = f(q + 0.5 * dt * k2q, v + 0.5 * dt * k2v)
        k4q, k4v = f(q + dt * k3q, v + dt * k3v)
        q = q + dt / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q)
        v = v + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        q[3:7] /= np.linalg.norm(q[3:7])
        yield q, v


def _passive_drift(dt: float, t_end: float = 10.0) -> tuple[float, float]:
    """Largest relative drift of momentum and kinetic energy over ``t_end`` s of passive motion.

    Paper system with the target merged (open tree: the grasp of arm 2 is not enforced). The
    initial state is fixed: a random base pose, the paper's joint angles, a base twist of a
    few cm/s and deg/s, and random joint rates of about 1 rad/s; its momentum is nonzero.
    """
    model = compile_system(load_preset("paper"), target=True)
    rng = np.random.default_rng(2024)
    q = model.initial_configuration()
    q[:3] = rng.uniform(-1.0, 1.0, 3)
    quat = rng.normal(size=4)
    q[3:7] = quat / np.linalg.norm(quat)
    v = np.r_[
        rng.normal(scale=0.05, size=3),
        rng.normal(scale=0.02, size=3),
        rng.normal(scale=1.0, size=model.n_joints),
    ]
    h0 = momentum(model, q, v)
    e0 = 0.5 * v @ mass_matrix(model, q) @ v
    dh = de = 0.0
    for qk, vk in _rk4_passive(model, q, v, dt, round(t_end / dt)):
        dh = max(dh, rel_err(momentum(model, qk, vk), h0))
        de = max(de, abs(0.5 * vk @ mass_matrix(model, qk) @ vk - e0) / e0)
    return dh, de


@pytest.fixture(scope="module")
def drift_1ms() -> tuple[float, float]:
    return _passive_drift(1e-3)


def test_passive_motion_conserves_momentum(drift_1ms) -> None:
    """Momentum ``[P; L_O]`` stays at its initial value to 3e-11 over 10 s (dt = 1 ms).

    Invariant: with ``tau = 0`` and no gravity no external force or moment acts, so the
    linear momentum and the angular momentum about the (fixed) inertial origin are constant.
    RK4 conserves neither exactly (the momentum is not linear in ``q``), but its O(dt^4)
    error is ~1e-11 here (measured 8.55e-12 by printing ``_passive_drift(1e-3)``; the run is
    deterministic). 1e-9 is the bound asked of the dynamics; the test holds 3e-11, 3.5x the
    measured truncation, so that a change of the integrator or the momentum shows.
    """
    assert drift_1ms[0] <= 3e-11


def test_passive_motion_conserves_energy(drift_1ms) -> None:
    """Kinetic energy ``0.5 nu^T M nu`` is conserved to 4e-11 (relative) over 10 s.

    Invariant: no gravity, no dissipation and ``tau = 0``: the generalized forces do no work,
    so ``d/dt (0.5 nu^T M nu) = 0``. It holds only if ``C`` is consistent with ``M``
    (``nu^T C = 0.5 nu^T M' nu``), so a wrong Coriolis term shows up as a drift that does not
    shrink with dt. What is left is RK4's truncation error, of order
    ``(dt / t_c)^4 (t / t_c)`` with a motion time scale ``t_c ~ 1 s`` for joint rates of
    ~1 rad/s: ``(1e-3)^4 * 10 = 1e-11`` (measured 1.28e-11). The tolerance 4e-11 is 3x the
    measured value; :func:`test_energy_drift_is_rk4_truncation` checks that the drift really
    is truncation error.
    """
    assert drift_1ms[1] <= 4e-11


def test_energy_drift_is_rk4_truncation(drift_1ms) -> None:
    """Doubling dt multiplies the energy and momentum drift by ~16 (RK4 is fourth order).

    Invariant: if ``C`` and ``M`` were inconsistent, the energy would drift by an amount that
    does not shrink with dt; a fourth-order shrink proves the drift is numerical only.
    Accepted: a ratio of 12 to 20 (observed 16.0 for both, so dt = 1 ms is in the asymptotic
    regime and the drift is far above the accumulated rounding of ~1e-14).
    """
    dh2, de2 = _passive_drift(2e-3)
    assert 12.0 <= de2 / drift_1ms[1] <= 20.0
    assert 12.0 <= dh2 / drift_1ms[0] <= 20.0


# --------------------------------------------------------------------------- properties


@st.composite
def systems_and_states(draw):
    """A random system (1-3 arms of 1-7 links, either DH convention, with or without a
    target) compiled with its target, and a random state and generalized force."""
    n_arms = draw(st.integers(1, 3))
    links = tuple(draw(st.lists(st.integers(1, 7), min_size=n_arms, max_size=n_arms)))
    convention = draw(st.sampled_from(["standard", "modified"]))
    target = draw(st.booleans())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    model = compile_system(random_system(rng, n_arms, links, convention, target), target=target)
    q, v = random_state(rng, model.nq, model.nv)
    return model, q, v, rng.normal(size=model.nv)


PROPERTY = settings(derandomize=True, max_examples=100, deadline=None)


@PROPERTY
@given(systems_and_states())
def test_mass_matrix_symmetric_positive_definite(sample) -> None:
    """``M(q)`` is symmetric positive definite (it is the kinetic-energy metric)."""
    model, q, _, _ = sample
    M = mass_matrix(model, q)
    # the base block is assembled column by column, so symmetry holds to rounding only
    assert np.max(np.abs(M - M.T)) <= 1e-12 * np.max(np.abs(M))
    assert np.linalg.eigvalsh(0.5 * (M + M.T))[0] > 0.0
    np.linalg.cholesky(M)


@PROPERTY
@given(systems_and_states())
def test_inverse_dynamics_undoes_forward_dynamics(sample) -> None:
    """``inverse_dynamics(q, nu, forward_dynamics(q, nu, tau)) == tau`` (same equations
    ``M nu_dot + C = tau``, solved once by CRBA + L^T L and evaluated once by RNEA)."""
    model, q, v, tau = sample
    a = forward_dynamics(model, q, v, tau)
    # measured 4.6e-13 at most over the 100 examples (max of rel_err over a run of this
    # strategy): the bound is ~100x that round-off
    assert rel_err(inverse_dynamics(model, q, v, a), tau) <= 5e-11


@PROPERTY
@given(systems_and_states())
def test_momentum_is_linear_in_velocity(sample) -> None:
    """``momentum(q, nu) == H1 nu_b + H2 theta_dot`` (Eq. 7; the RNEA-style sum of body
    momenta against the composite-inertia matrices)."""
    model, q, v, _ = sample
    H1, H2 = momentum_matrices(model, q)
    # measured 7.2e-16 at most over the 100 examples (max of rel_err over a run of this
    # strategy): the bound is ~100x that round-off
    assert rel_err(momentum(model, q, v), H1 @ v[:6] + H2 @ v[6:]) <= 7e-14

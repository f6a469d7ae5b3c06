"""The controllers of Section 3 (``spacecoop.control``), checked against their equations.

* Each compiled law (``kernels.control_law``) against a value computed here in numpy from its
  equation: TDE + ISMC with sgn / sat (Eq. 30), TDE + AFISMC (Eq. 35-38), the TDE itself
  (Eq. 25, both acceleration estimators), the integral sliding surface (Eq. 29), computed
  torque (``theta_ddot = A tau + b``), the internal-force PI (Eq. 39, both modes).
* The fuzzy basis (Eq. 35-36): a partition of unity, smooth, one-hot far out, never NaN.
* Closed loop on the paper system: tracking accuracy of case A, the internal-force loop's
  stability statements of NOTES.md, the TDE pairing at delta = 5 ms, the warm start.
* Eq. 43 on a one-joint plant written here; random gains never produce NaN and invalid
  gains are refused by name; torque limits; compiled and Python paths.

Every run starts on the reference (``initial_state``); the plant is the ``paper`` preset
without friction or disturbance unless stated.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _helpers import quat_to_rot, rotvec
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spacecoop.control import LawController, ZeroTorque
from spacecoop.control.internal_force import (
    PI_ALGEBRAIC,
    PI_CAUSAL,
    paper_f_id,
    pi_update,
)
from spacecoop.control.laws.afismc import AFISMC, fuzzy_basis, fuzzy_centres
from spacecoop.control.laws.ctc import CTC
from spacecoop.control.laws.ismc import ISMC_SAT, ISMC_SIGN
from spacecoop.control.laws.pd import PD_TRACK
from spacecoop.control.laws.tde import HBAR_PAPER, K1_PAPER, K2_PAPER
from spacecoop.control.loop import ForcePI, ForcePIState, law_step
from spacecoop.control.registry import build_controller
from spacecoop.dynamics import gjm, jacobians
from spacecoop.dynamics.closed_chain import closed_chain_dynamics, closed_chain_inverse_dynamics
from spacecoop.dynamics.closed_chain_kernels import internal_force
from spacecoop.model.presets import load_preset
from spacecoop.planning import initial_state, plan_joint_reference
from spacecoop.sim import Plant, SimulationDiverged, simulate
from spacecoop.sim.loop import REASONS

DT = 1e-3
N_SAMPLES = 10_000  # 10 s at 1 kHz (Section 4)
F_ID = np.array(paper_f_id(2))
N = 12  # joints of the paper system

# ----------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def ref(system):
    """The Eq. 50 reference planned on the nominal model over 10 s."""
    return plan_joint_reference(system, np.arange(N_SAMPLES) * DT)


@pytest.fixture(scope="module")
def x0(plant, ref):
    return initial_state(plant.model, ref)


@pytest.fixture(scope="module")
def nominal_run(system, plant, ref, x0):
    """Case A: TDE + AFISMC with Table 3's gains and the algebraic PI loop, 10 s."""
    return simulate(plant, AFISMC.controller(system, ref), duration=10.0, x0=x0)


# ----------------------------------------------------------------------------- helpers


def pose_errors(res, ref) -> tuple[np.ndarray, np.ndarray]:
    """Target position error (K, 3) and rotation vector of ``R_d R^T`` (K, 3)."""
    k = res.t.size
    ep = ref.target_position[:k] - res.target_position
    er = np.array(
        [
            rotvec(quat_to_rot(qd) @ quat_to_rot(q).T)
            for qd, q in zip(ref.target_quaternion[:k], res.target_quaternion, strict=True)
        ]
    )
    return ep, er


def rms(a: np.ndarray, axis=None) -> np.ndarray:
    return np.sqrt(np.mean(np.square(a), axis=axis))


def call_law(law, kg: int, x: np.ndarray, dt: float = DT):
    """One call of the compiled law (as ``LawController.step`` makes it)."""
    tau = np.zeros(law.model.n_joints)
    log = np.zeros(law.log_size)
    status = law_step(law.bundle, kg, kg, x, law.ref, tau, log)
    assert status == 0
    return tau, log, law.bundle.Jg.copy()


GRID = 2.0**-30  # dyadic grid: differences and small-integer multiples are exact


def on_grid(a: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(a) / GRID) * GRID


def make_states(ref, count: int, seed: int, scale: float = 1.0) -> list[np.ndarray]:
    """States near the reference (joints perturbed by ``scale`` x 2 mrad, 20 mrad/s), joint
    parts on the dyadic grid."""
    rng = np.random.default_rng(seed)
    nq = 7 + N
    out = []
    for k in range(count):
        x = np.concatenate([ref.configuration(k), ref.velocity(k)])
        x[7:nq] = on_grid(x[7:nq] + rng.normal(0.0, 2e-3 * scale, N))
        x[nq + 6 :] = on_grid(x[nq + 6 :] + rng.normal(0.0, 2e-2 * scale, N))
        out.append(x)
    return out


def gridded(law):
    """Put the law's reference angles and rates on the dyadic grid (e exact in floats)."""
    law.ref.q[:] = on_grid(law.ref.q)
    law.ref.qd[:] = on_grid(law.ref.qd)
    return law


def fuzzy_basis_np(s: float, centres: np.ndarray, sigma: float) -> np.ndarray:
    """Eq. 35-36 as implemented: ``mu_l = exp(-(s - c_l)^2 / (2 sigma^2))``, normalised
    (each mu divided by the largest first, which leaves P unchanged and avoids 0 / 0)."""
    q = (s - centres) ** 2 / (2.0 * sigma**2)
    mu = np.exp(-(q - q.min()))
    return mu / mu.sum()


def tde_oracle(g: dict, X: list[np.ndarray], table: np.ndarray, dt: float) -> list[dict]:
    """The TDE family written from the equations, one dict per sample of ``X``.

    Eq. 29 with the trapezoidal integral of e (the kernel's quadrature), written as
    ``s = (e_dot - e_dot(0)) + K1 (e - e(0)) + K2 int e`` so that ``s(0) = 0`` exactly.
    Eq. 25 ``N_hat = tau_p(k - d) - Hbar theta_ddot(k - d)`` with the forward difference of
    the rates (or the centred second difference of the angles paired with the mean of the
    two torques around it); before that history exists, the warm start
    ``N_hat = tau_ff - Hbar theta_ddot_d``. Eq. 30 / 38 for ``tau_p``; Eq. 37 by explicit
    Euler, the weights used in Eq. 38 being those before the update.
    """
    n = N
    nq = 7 + n
    d = g["delay"]
    r = np.full((n, len(g.get("centres", [0.0]))), g.get("r0", 0.0))
    out: list[dict] = []
    integ = np.zeros(n)
    taus: list[np.ndarray] = []
    for k, x in enumerate(X):
        th, thd = x[7:nq], x[nq + 6 :]
        e = table[k, :n] - th
        ed = table[k, n : 2 * n] - thd
        qdd = table[k, 2 * n : 3 * n]
        if k == 0:
            e0, ed0 = e, ed
        else:
            e_prev = table[k - 1, :n] - X[k - 1][7:nq]
            integ = integ + 0.5 * dt * (e + e_prev)
        s = (ed - ed0) + g["k1"] * (e - e0) + g["k2"] * integ
        if g["estimator"] == "velocity" and k >= d:
            acc = (X[k - d + 1][nq + 6 :] - X[k - d][nq + 6 :]) / dt
            nhat = taus[k - d] - g["hbar"] * acc
        elif g["estimator"] == "position" and k >= d + 1:
            acc = (X[k - d + 1][7:nq] - 2.0 * X[k - d][7:nq] + X[k - d - 1][7:nq]) / dt**2
            nhat = 0.5 * (taus[k - d - 1] + taus[k - d]) - g["hbar"] * acc
        else:
            nhat = table[k, 3 * n :] - g["hbar"] * qdd
        u = g["hbar"] * (qdd + g["k1"] * ed + g["k2"] * e) + nhat
        r_used = r.copy()
        if g["switching"] == "sign":
            u = u + g["g"] * np.sign(s)
        elif g["switching"] == "sat":
            u = u + g["g"] * np.clip(s / g["phi"], -1.0, 1.0)
        elif g["switching"] == "fuzzy":
            P = np.array([fuzzy_basis_np(s[j], g["centres"], g["sigma"]) for j in range(n)])
            u = u + g["lambda1"] * np.sum(r * P, axis=1) + g["lambda2"] * s
            r = r + dt * s[:, None] * P
        taus.append(u)
        out.append({"s": s, "nhat": nhat, "tau": u, "r_used": r_used, "r": r.copy()})
    return out


def random_gains(seed: int) -> dict:
    """Different gains on every joint; K1 on a 1/16 grid, so that with the states on the
    dyadic grid every operation of Eq. 29 at kg = 0 is exact in floating point."""
    rng = np.random.default_rng(seed)
    return {
        "hbar": rng.uniform(0.02, 0.6, N),
        "k1": np.round(rng.uniform(5.0, 40.0, N) * 16) / 16,
        "k2": rng.uniform(5.0, 40.0, N),
        "g": rng.uniform(0.5, 5.0, N),
        "lambda1": rng.uniform(50.0, 400.0, N),
        "lambda2": rng.uniform(0.5, 5.0, N),
    }


def law_of(controller, plant, count: int = 50):
    law = controller.compiled(plant.model, DT, np.arange(count) * DT)
    return gridded(law)


# ----------------------------------------------------------------------------- 1. laws


SWITCHING = [
    pytest.param("sign", "velocity", 1, id="ismc-sign-Eq30"),
    pytest.param("sat", "velocity", 2, id="ismc-sat-Eq30"),
    pytest.param("fuzzy", "velocity", 1, id="afismc-Eq38"),
    pytest.param("fuzzy", "position", 2, id="afismc-position-estimator"),
    pytest.param("sat", "position", 3, id="ismc-sat-position-estimator"),
]


@pytest.mark.parametrize(("switching", "estimator", "delay"), SWITCHING)
def test_tde_family_matches_equations(system, plant, ref, switching, estimator, delay):
    """Eq. 25 + 29 + 30/38 at kg = 0 (warm start, s = 0) and at every later sample up to a
    filled TDE history, against :func:`tde_oracle`; per-joint gains all different, so an
    index slip in the packing would show."""
    g = random_gains(7)
    g.update(delay=delay, estimator=estimator, switching=switching)
    gains = {"Hbar": list(g["hbar"]), "K1": list(g["k1"]), "K2": list(g["k2"])}
    table = {"delay_steps": delay, "estimator": estimator}
    if switching == "fuzzy":
        fz = {"sets": 5, "spacing": 0.004, "width": 0.003, "r0": 0.01}
        gains.update(Lambda1=list(g["lambda1"]), Lambda2=list(g["lambda2"]))
        ctrl = AFISMC.controller(system, ref, gains=gains, fuzzy=fz, **table)
        g.update(centres=fuzzy_centres(ctrl.values), sigma=fz["width"], r0=fz["r0"])
    else:
        g["phi"] = 0.02
        gains["G"] = list(g["g"])
        law = ISMC_SAT if switching == "sat" else ISMC_SIGN
        if switching == "sat":
            gains["Phi"] = g["phi"]
        ctrl = law.controller(system, ref, gains=gains, **table)
    law = law_of(ctrl, plant)
    count = delay + 6
    # fuzzy: small errors, so that s moves across the sets (P not one-hot)
    X = make_states(ref, count, seed=3, scale=0.05 if switching == "fuzzy" else 1.0)
    table = np.hstack(law.ref)  # [theta_d, theta_dot_d, theta_ddot_d, tau_ff] per row
    expect = tde_oracle(g, X, table, DT)
    lay = law.log
    for k, x in enumerate(X):
        tau, log, Jg = call_law(law, k, x)
        ex = expect[k]
        np.testing.assert_allclose(log[:N], ex["s"], rtol=1e-9, atol=1e-13, err_msg=f"s, k={k}")
        np.testing.assert_allclose(log[N : 2 * N], ex["nhat"], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(tau, ex["tau"], rtol=1e-9, atol=1e-9, err_msg=f"tau k={k}")
        np.testing.assert_array_equal(log[2 * N : 3 * N], tau)  # logged tau_p
        if switching == "fuzzy":
            r_state = law.bundle.state.r
            p = r_state.shape[1]
            np.testing.assert_allclose(r_state, ex["r"], rtol=1e-12, atol=1e-15)
            o = lay["r"][0]
            np.testing.assert_array_equal(log[o : o + N * p].reshape(N, p), r_state)
            if k > 0:  # the update did something, and P was not one-hot
                assert np.abs(ex["r"] - ex["r_used"]).max() > 0
                P = [fuzzy_basis_np(sj, g["centres"], g["sigma"]) for sj in ex["s"]]
                assert min(np.max(Pj) for Pj in P) < 0.99
        if k == 0:
            # Eq. 29: s(0) = 0 (no reaching phase); sgn(0) = 0, f_hat = r(0)^T P(0) = r0
            np.testing.assert_array_equal(log[:N], 0.0)
            warm = table[0, 3 * N :] + g["hbar"] * (g["k1"] * (table[0, N : 2 * N] - x[25:]))
            warm = warm + g["hbar"] * g["k2"] * (table[0, :N] - x[7:19])
            if switching == "fuzzy":
                warm = warm + g["lambda1"] * g["r0"]
            np.testing.assert_allclose(tau, warm, rtol=1e-12, atol=1e-12)
            # with the PI loop on, the controller model's GJM is left in Jg
            np.testing.assert_allclose(Jg, gjm(law.model, x[:19])["Jg"], atol=1e-12)
    if switching == "sat":  # both branches of sat(s / Phi) were exercised
        y = np.abs(np.concatenate([ex["s"] for ex in expect[1:]])) / g["phi"]
        assert np.any(y < 1.0) and np.any(y > 1.0)
    # the delayed estimate is in use by the end (not the warm start any more)
    last = expect[-1]["nhat"]
    warm_last = table[count - 1, 3 * N :] - g["hbar"] * table[count - 1, 2 * N : 3 * N]
    assert np.abs(last - warm_last).max() > 1e-3


def test_sliding_surface_zero_at_start_to_roundoff(system, plant, ref):
    """Eq. 29 at kg = 0 on states off the floating-point grid: |s(0)| at round-off."""
    ctrl = AFISMC.controller(system, ref)
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(50):
        law = ctrl.compiled(plant.model, DT, np.arange(5) * DT)
        x = np.concatenate([ref.configuration(0), ref.velocity(0)])
        x[7:19] += rng.normal(0.0, 1e-3, N)
        x[25:] += rng.normal(0.0, 1e-2, N)
        _, log, _ = call_law(law, 0, x)
        worst = max(worst, np.abs(log[:N]).max())
    assert worst <= 1e-15


def test_sliding_surface_exactly_zero_at_start(system, plant, ref):
    """Eq. 29: s(0) = 0 exactly for any initial error (so sgn(s(0)) = 0)."""
    ctrl = ISMC_SIGN.controller(system, ref)
    rng = np.random.default_rng(12)
    for _ in range(50):
        law = ctrl.compiled(plant.model, DT, np.arange(5) * DT)
        x = np.concatenate([ref.configuration(0), ref.velocity(0)])
        x[7:19] += rng.normal(0.0, 1e-3, N)
        x[25:] += rng.normal(0.0, 1e-2, N)
        _, log, _ = call_law(law, 0, x)
        np.testing.assert_array_equal(log[:N], 0.0)


def test_ctc_reproduces_loop_consistent_acceleration(system, plant, ref):
    """CTC: ``theta_ddot* = theta_ddot_d + Kd e_dot + Kp e``; the closed chain's joint
    accelerations are affine in the torques, ``theta_ddot = A tau + b``. When theta_ddot* is
    loop-consistent (here: A tau0 + b for some tau0), the law's torque reproduces it, and it
    is the minimum-norm one (no component along A's null space, the internal-force
    directions)."""
    kp, kd = 100.0, 20.0
    ctrl = CTC.controller(system, ref, gains={"Kp": kp, "Kd": kd})
    law = ctrl.compiled(plant.model, DT, np.arange(50) * DT)
    model = plant.model
    rng = np.random.default_rng(5)
    for k in (0, 17):
        q, v = ref.configuration(k), ref.velocity(k)  # loop-consistent state
        x = np.concatenate([q, v])
        zero = np.zeros(model.nv)
        b = closed_chain_dynamics(model, q, v, zero, baumgarte=(0.0, 0.0)).nu_dot[6:]
        A = np.empty((N, N))
        for j in range(N):
            unit = zero.copy()
            unit[6 + j] = 1.0
            A[:, j] = closed_chain_dynamics(model, q, v, unit, baumgarte=(0.0, 0.0)).nu_dot[6:] - b
        target = A @ rng.normal(0.0, 2.0, N) + b
        e = rng.normal(0.0, 1e-3, N)
        ed = rng.normal(0.0, 1e-2, N)
        law.ref.q[k] = q[7:] + e
        law.ref.qd[k] = v[6:] + ed
        law.ref.qdd[k] = target - kd * (law.ref.qd[k] - v[6:]) - kp * (law.ref.q[k] - q[7:])
        tau, _, _ = call_law(law, k, x)
        np.testing.assert_allclose(A @ tau + b, target, atol=1e-8 * np.abs(target).max())
        U, sv, Vt = np.linalg.svd(A)
        null = Vt[sv < 1e-8 * sv[0]]
        assert null.shape[0] == 6  # one internal wrench of 6 components for two arms
        assert np.abs(null @ tau).max() < 1e-8 * np.linalg.norm(tau)


def test_warm_start_torque_is_nominal_inverse_dynamics(system, plant, ref):
    """On the reference at kg = 0 (e = e_dot = 0, s = 0, r(0) = 0) the warm-started law
    returns ``tau_ff``, the nominal closed-chain inverse dynamics of the reference, which
    does produce theta_ddot_d(0) on the nominal plant."""
    ctrl = AFISMC.controller(system, ref)
    law = ctrl.compiled(plant.model, DT, np.arange(50) * DT)
    x = np.concatenate([ref.configuration(0), ref.velocity(0)])
    tau, _, _ = call_law(law, 0, x)
    ff = closed_chain_inverse_dynamics(
        plant.model, ref.configuration(0), ref.velocity(0), ref.qdd[0]
    )
    np.testing.assert_allclose(tau, ff, rtol=1e-12, atol=1e-12)
    acc = closed_chain_dynamics(
        plant.model, x[:19], x[19:], np.r_[np.zeros(6), tau], baumgarte=(0.0, 0.0)
    ).nu_dot[6:]
    # to the loop inconsistency of theta_ddot_d(0) (a one-sided difference, ~1e-6 rad/s^2)
    np.testing.assert_allclose(acc, ref.qdd[0], atol=1e-5)


def _pi_params(mode: int, kp, ki, dt=DT):
    """The closed loop's PI bundles for two arms, and the state's integral z."""
    kp = np.broadcast_to(np.asarray(kp, dtype=float), 12).copy()
    ki = np.broadcast_to(np.asarray(ki, dtype=float), 12).copy()
    loop = ForcePI(
        mode, kp, ki, np.asarray(F_ID, dtype=float), False, np.zeros(N), False, -1, -1, False,
        False, -1,
    )  # fmt: skip
    ls = ForcePIState(np.zeros(12), np.zeros(12), np.zeros(1), np.zeros(12), np.zeros(12),
                   np.zeros((3, 3)))  # fmt: skip
    return loop, ls


def test_pi_algebraic_closed_form():
    """Eq. 39 with f_I = g + u (rigid grasp: the internal wrench adds instantly):
    ``u = f_Id + Kp e + Ki z``, ``e = f_Id - (g + u)``, ``z' = e`` (backward Euler) --
    the implicit equations hold to round-off at every step, for changing g."""
    rng = np.random.default_rng(2)
    kp = rng.uniform(1.0, 20.0, 12)
    ki = rng.uniform(10.0, 300.0, 12)
    loop, ls = _pi_params(PI_ALGEBRAIC, kp, ki)
    z = np.zeros(12)
    for _ in range(20):
        g = F_ID + rng.normal(0.0, 5.0, 12)
        u = np.zeros(12)
        ef = np.zeros(12)
        pi_update(loop, ls, loop.f_d, g, DT, u, ef)
        e = F_ID - (g + u)
        z = z + DT * e
        np.testing.assert_allclose(ef, e, atol=1e-12)
        np.testing.assert_allclose(ls.z, z, atol=1e-14)
        np.testing.assert_allclose(u, F_ID + kp * e + ki * z, atol=1e-11)
    # the integral is nonzero (the test exercised it)
    assert np.abs(z).max() > 1e-4


def test_pi_causal_form():
    """Causal Eq. 39: ``e = f_Id - f_I(previous)``, ``z += h e``, ``u = f_Id + Kp e + Ki z``."""
    rng = np.random.default_rng(3)
    kp, ki = 0.5, 50.0
    loop, ls = _pi_params(PI_CAUSAL, kp, ki)
    z = np.zeros(12)
    for _ in range(10):
        g = F_ID + rng.normal(0.0, 5.0, 12)
        u = np.zeros(12)
        ef = np.zeros(12)
        pi_update(loop, ls, loop.f_d, g, DT, u, ef)
        e = F_ID - g
        z = z + DT * e
        np.testing.assert_allclose(ef, e, atol=1e-13)
        np.testing.assert_allclose(ls.z, z, atol=1e-15)
        np.testing.assert_allclose(u, F_ID + kp * e + ki * z, atol=1e-12)


def test_internal_wrench_adds_instantly(plant, ref):
    """NOTES.md: with a rigid grasp an internal wrench u applied through tau_I = J_g^T u adds
    to the internal force at once and leaves the motion alone; J_g^T u = J_m^T u
    (J_o^T u = 0). This is what the algebraic loop (f_I = g + u) relies on."""
    model = plant.model
    rng = np.random.default_rng(4)
    k = 700
    q, v = ref.configuration(k), ref.velocity(k)
    tau0 = np.r_[np.zeros(6), rng.normal(0.0, 1.0, N)]
    st0 = closed_chain_dynamics(model, q, v, tau0)
    u2 = np.zeros((2, 6))
    internal_force(rng.normal(0.0, 10.0, (2, 6)), st0.ee_positions, st0.target_position, u2)
    u = u2.ravel()
    Jg = gjm(model, q)["Jg"]
    Jo, Jm = jacobians(model, q)
    np.testing.assert_allclose(Jo[0].T @ u[:6] + Jo[1].T @ u[6:], 0.0, atol=1e-12)
    np.testing.assert_allclose(Jg.T @ u, Jm[0].T @ u[:6] + Jm[1].T @ u[6:], atol=1e-12)
    st1 = closed_chain_dynamics(model, q, v, tau0 + np.r_[np.zeros(6), Jg.T @ u])
    np.testing.assert_allclose(st1.internal.ravel() - st0.internal.ravel(), u, atol=1e-10)
    np.testing.assert_allclose(st1.nu_dot, st0.nu_dot, atol=1e-10)


def test_algebraic_loop_on_the_plant(nominal_run):
    """The logged e_f of the algebraic loop is the error the plant then shows, to 1e-3 N.

    Not to round-off: f_Id = [20, 0, ...; -20, 0, ...] is constant in the inertial frame, so
    once the target's attitude is off by ~1e-6 rad it has a non-internal part of ~1e-5 N m;
    the loop takes u = f_Id + ... as internal, and that part moves the target instead of
    adding to f_I (measured residual up to ~3e-4 N over 10 s; projecting f_Id or u on the
    internal subspace would remove it)."""
    ef = nominal_run.controller["e_f"]
    gap = np.abs(ef - (F_ID - nominal_run.internal_force)).max()
    print(f"\nalgebraic loop: |logged e_f - (f_Id - f_I)| max {gap:.2e} N")
    assert gap < 1e-3


# ----------------------------------------------------------------------------- 2. fuzzy basis


@pytest.mark.parametrize("sets", [1, 2, 5, 9])
def test_fuzzy_basis_properties(sets):
    """Eq. 35-36: P(s) sums to 1, matches the formula, is Lipschitz with the analytic bound
    ``|dP_l/ds| = P_l |c_l - c_bar| / sigma^2 <= (c_max - c_min) / sigma^2``, tends to the
    outermost set far outside and is never NaN up to |s| = 1e6.

    Note: the kernel's Gaussian is ``exp(-(s - c)^2 / (2 sigma^2))``; the paper's Eq. 35
    reads ``exp(-(s - mu0)^2 / sigma^2)`` in the extracted text (sigma_paper = sqrt(2) sigma),
    a reparametrisation of an unspecified width.
    """
    v = AFISMC.validate({"fuzzy": {"sets": sets}}, N, 2)
    c = fuzzy_centres(v)
    sigma = v["fuzzy.width"]
    out = np.zeros(sets)
    grid = np.linspace(-0.2, 0.2, 40001)
    h = grid[1] - grid[0]
    Ps = np.empty((grid.size, sets))
    for i, s in enumerate(grid):
        fuzzy_basis(s, c, sigma, out)
        Ps[i] = out
    np.testing.assert_allclose(Ps.sum(axis=1), 1.0, atol=1e-14)
    assert np.all(Ps >= 0.0)
    for s in (-0.013, 0.0, 0.004, 0.02):
        fuzzy_basis(s, c, sigma, out)
        np.testing.assert_allclose(out, fuzzy_basis_np(s, c, sigma), rtol=1e-12, atol=1e-300)
    bound = (c.max() - c.min()) / sigma**2
    jumps = np.abs(np.diff(Ps, axis=0)).max()
    assert jumps <= bound * h * (1 + 1e-6) + 1e-15
    if sets > 1:
        # derivative vs the analytic one (smooth: no kinks), at a few points
        for s in (-0.011, 0.003, 0.017):
            fuzzy_basis(s, c, sigma, out)
            analytic = out * (c - out @ c) / sigma**2
            p1, p2 = np.zeros(sets), np.zeros(sets)
            fuzzy_basis(s + 1e-7, c, sigma, p1)
            fuzzy_basis(s - 1e-7, c, sigma, p2)
            np.testing.assert_allclose((p1 - p2) / 2e-7, analytic, rtol=1e-5, atol=1e-3)
    for s in (1.0, 1e3, 1e6):
        fuzzy_basis(s, c, sigma, out)
        assert np.all(np.isfinite(out)) and out[-1] > 1 - 1e-12
        fuzzy_basis(-s, c, sigma, out)
        assert np.all(np.isfinite(out)) and out[0] > 1 - 1e-12


# ----------------------------------------------------------------------------- 3. case A


def test_nominal_afismc_tracks_reference(nominal_run, ref):
    """Case A (nominal plant = controller model, delta = 1 ms, no friction): 10 s of Eq. 50
    with target pose RMS errors within 3x of those measured (x, y, z: 1.3e-6, 1.6e-6,
    5.6e-6 m; rx, ry, rz: 2.6e-5, 4.9e-6, 5.0e-6 rad; the README's table) and internal-force
    error RMS below 1 N after the first second (f_Id of Section 4)."""
    res = nominal_run
    assert res.status == "ok" and res.t.size == N_SAMPLES
    ep, er = pose_errors(res, ref)
    rp, rr = rms(ep, axis=0), rms(er, axis=0)
    ef = res.internal_force[1000:] - F_ID
    rf = rms(ef)
    print(f"\ncase A AFISMC: position RMS {rp} m, rotation RMS {rr} rad, f_I RMS {rf:.3g} N")
    assert np.all(rp < 3 * np.array([1.3e-6, 1.6e-6, 5.6e-6]))
    assert np.all(rr < 3 * np.array([2.6e-5, 4.9e-6, 5.0e-6]))
    assert rf < 1.0
    assert res.loop_closure.max() < 1e-9


def test_tracking_pd_is_the_joint_pd_law(system, plant, ref, x0):
    """``pd_track`` (Kp = 200, Kd = 20): the applied torque is exactly
    Kp (theta_d - theta) + Kd (theta_dot_d - theta_dot) at every sample with the internal-force
    loop off; it keeps the target within a few mm of the helix over 1 s (zero torque drifts
    13 cm); with the algebraic PI loop tau_p is the same law and f_I,x reaches f_Id = 20 N."""
    zero = simulate(plant, ZeroTorque(), duration=1.0, x0=x0)
    drift = np.abs(ref.target_position[:1000] - zero.target_position).max()
    for mode in ("off", "algebraic"):
        ctrl = build_controller({"kind": "pd_track", "internal_force": {"mode": mode}}, system, ref)
        assert isinstance(ctrl, LawController) and ctrl.law is PD_TRACK
        res = simulate(plant, ctrl, duration=1.0, x0=x0)
        assert res.status == "ok"
        law = 200.0 * (ref.q[:1000] - res.q) + 20.0 * (ref.qd[:1000] - res.qd)
        np.testing.assert_allclose(res.controller["tau_p"], law, rtol=1e-12, atol=1e-12)
        err = np.abs(ref.target_position[:1000] - res.target_position).max()
        print(f"\npd_track ({mode}): target error {err:.2e} m, zero torque {drift:.2e} m")
        assert err < drift / 50  # measured 1.1e-3 m against 0.13 m
        if mode == "off":
            np.testing.assert_array_equal(res.tau, res.controller["tau_p"])
        else:
            assert abs(res.internal_force[-1, 0] - F_ID[0]) < 0.1  # measured 19.998 N


# ----------------------------------------------------------------------------- 4. PI loop


class _CausalKp10(LawController):
    """Causal loop with K_p = 10 written into the packed parameters (bypassing the check)."""

    def compiled(self, plant, dt, t):
        law = super().compiled(plant, dt, t)
        law.bundle.force.kp[:] = 10.0
        return law


def _afismc(system, ref, cls=LawController, **table):
    """AFISMC with the keys of a ``[controller]`` table, as ``cls``."""
    return cls(AFISMC, system, ref, AFISMC.validate(table, system.n_joints, system.n_arms))


def test_causal_pi_refuses_unstable_gain(system, plant, ref):
    """NOTES.md: the one-sample-delayed loop has a pole at -K_p; K_p = 10 is refused."""
    ctrl = _afismc(system, ref, internal_force={"mode": "causal", "Kp": 10.0, "Ki": 100.0})
    with pytest.raises(ValueError, match=r"stable only for kp < 1 and ki \* dt < 2 \(1 - kp\)"):
        ctrl.compiled(plant.model, DT, np.arange(10) * DT)
    spec = {"kind": "afismc", "internal_force": {"mode": "causal", "Kp": 10.0}}
    with pytest.raises(ValueError, match="kp < 1"):
        build_controller(spec, system, ref).compiled(plant.model, DT, np.arange(10) * DT)


def test_causal_pi_kp10_diverges_by_ten_per_step(system, plant, ref, x0):
    """Bypassing the check, causal K_p = 10 diverges within milliseconds, the internal-force
    error multiplied by about -K_p every step (pole at -K_p)."""
    ctrl = _afismc(system, ref, _CausalKp10,
                   internal_force={"mode": "causal", "Kp": 0.5, "Ki": 100.0})  # fmt: skip
    with pytest.raises(SimulationDiverged) as info:
        simulate(plant, ctrl, duration=0.05, x0=x0)
    res = info.value.result
    assert res.t.size <= 10  # within 10 ms
    ex = res.internal_force[:, 0] - F_ID[0]
    ratios = ex[1:] / ex[:-1]
    print(f"\ncausal K_p = 10: e_f,x = {ex}, ratios {ratios}")
    assert ratios.size >= 4
    np.testing.assert_allclose(ratios, -10.0, rtol=0.05)
    assert np.abs(ex[-1]) > 1e5


def test_algebraic_pi_kp10_converges(nominal_run):
    """The same K_p = 10 (Table 3) with the algebraic loop: error below 0.1 N from the
    first sample on and below 1 N RMS over the run."""
    ef = nominal_run.internal_force - F_ID
    assert np.abs(ef[:100]).max() < 0.1
    assert rms(ef) < 1.0


def test_causal_pi_small_gain_converges(system, plant, ref, x0):
    """Causal loop with K_p = 0.5, K_i = 50 (inside the bound) converges."""
    ctrl = _afismc(system, ref, internal_force={"mode": "causal", "Kp": 0.5, "Ki": 50.0})
    res = simulate(plant, ctrl, duration=2.0, x0=x0)
    ef = res.internal_force - F_ID
    early, late = np.abs(ef[:10]).max(), rms(ef[1000:])
    print(f"\ncausal K_p 0.5 K_i 50: first 10 ms max {early:.3g} N, RMS over [1, 2] s {late:.3g} N")
    assert late < 0.2
    assert np.abs(ef[1000:]).max() < early / 10


# ----------------------------------------------------------------------------- 5. TDE pairing


def _case_c5(system, ref, estimator):
    gains = {"K1": [3 * k for k in K1_PAPER], "K2": [3 * k for k in K2_PAPER],
             "Lambda1": 60.0, "Lambda2": 0.5}  # fmt: skip
    return AFISMC.controller(system, ref, gains=gains, delay_steps=5, estimator=estimator,
                             internal_force={"Kp": 5.0, "Ki": 200.0})  # fmt: skip


def test_delay5_forward_difference_and_position_estimator(system, plant, ref, x0):
    """delta = 5 steps with case C5's gains (K1, K2 x3, Lambda1 60, Lambda2 0.5, Kp 5,
    Ki 200), nominal plant, 2 s.

    The forward-difference estimator (tau_p(t - delta) paired with the mean acceleration
    over the period it acted) runs without diverging, pose RMS of a few 1e-6.

    The position estimator (centred second difference of the angles at t - delta, paired
    with the mean of the two torques that acted around that sample) is a consistent pairing
    as well: measured, it also runs stably at delta = 5 ms, with errors within ~10 % of the
    forward difference's (NOTES.md's diverging variants -- the backward pairing and a
    difference over the whole delta window -- are not implemented).
    """
    out = {}
    for est in ("velocity", "position"):
        res = simulate(plant, _case_c5(system, ref, est), duration=2.0, x0=x0)
        ep, _ = pose_errors(res, ref)
        out[est] = rms(ep, axis=0)
        s_max = np.abs(res.controller["s"]).max()
        print(f"\ndelta 5 ms, {est}: position RMS {out[est]} m, max |s| {s_max:.3g}")
        assert res.t.size == 2000
        assert np.all(out[est] < 1e-4)
        assert s_max < 0.05
    assert np.all(out["position"] < 1.5 * out["velocity"])


# ----------------------------------------------------------------------------- 6. warm start


class _Cold(LawController):
    """The same law with the warm start removed (tau_ff column of the table zeroed)."""

    def compiled(self, plant, dt, t):
        law = super().compiled(plant, dt, t)
        law.ref.tau_ff[:] = 0.0
        return law


def test_warm_start(system, plant, ref, x0):
    """With the nominal warm start the internal-force error RMS over the first second is
    below 1 N, and the pose error over the first second is several times smaller than
    without it (tau_ff zeroed).

    NOTES.md says that without the warm start the internal-force error costs several N over
    the first second. Not here: with the algebraic PI loop (and with the causal one) the
    loop cancels whatever internal force tau_p makes, and the TDE replaces the warm start
    after delta samples, so both runs show ~0.02 N; the start shows in the pose instead.
    """
    out = {}
    for name, cls in (("warm", LawController), ("cold", _Cold)):
        res = simulate(plant, _afismc(system, ref, cls), duration=1.0, x0=x0)
        ep, _ = pose_errors(res, ref)
        out[name] = (rms(res.internal_force - F_ID), rms(ep))
        print(f"\n{name}: f_I RMS (first s) {out[name][0]:.3g} N, pose RMS {out[name][1]:.3g} m")
    assert out["warm"][0] < 1.0
    assert out["warm"][1] < out["cold"][1] / 3


# ----------------------------------------------------------------------------- 7. Lyapunov


def _one_joint(r0: np.ndarray, h: float, *, exact: bool, T: float = 2.0):
    """``I theta'' = tau + d(t)`` under the AFISMC law (Eq. 38 with this file's TDE or an
    exact estimate), RK4 at ``h`` with tau held over the step. Returns s, r per sample."""
    inertia, hbar, k1, k2, l1, l2 = 0.3, 0.26, 20.0, 25.0, 360.0, 3.0
    v = AFISMC.validate({}, N, 2)
    c, sigma = fuzzy_centres(v), v["fuzzy.width"]

    def dist(t):  # bounded smooth disturbance [N m]
        return 0.2 + 0.5 * math.sin(2 * math.pi * t) + 0.3 * math.cos(3 * t)

    def des(t):
        return 0.3 * math.sin(t), 0.3 * math.cos(t), -0.3 * math.sin(t)

    th, w = des(0)[0] - 0.01, des(0)[1] + 0.05
    r = np.array(r0, dtype=float)
    P = np.zeros(c.size)
    z = 0.0
    S, R = [], []
    tau_prev = w_prev = e_prev = e0 = ed0 = 0.0
    steps = int(round(T / h))
    for k in range(steps):
        t = k * h
        a, b, acc_d = des(t)
        e, ed = a - th, b - w
        if k == 0:
            e0, ed0 = e, ed
        else:
            z += 0.5 * h * (e + e_prev)
        e_prev = e
        s = (ed - ed0) + k1 * (e - e0) + k2 * z
        fuzzy_basis(s, c, sigma, P)
        fhat = r @ P
        v = acc_d + k1 * ed + k2 * e
        if exact:  # N_hat = N_bar exactly: Hbar theta'' + N_bar = tau with the true plant
            tau = inertia * (v + (l1 * fhat + l2 * s) / hbar) - dist(t)
        else:
            if k == 0:  # warm start from the true model
                nhat = (inertia - hbar) * acc_d - dist(t)
            else:  # Eq. 25, forward difference of the rate
                nhat = tau_prev - hbar * (w - w_prev) / h
            tau = hbar * v + nhat + l1 * fhat + l2 * s
        S.append(s)
        R.append(r.copy())
        r = r + h * s * P  # Eq. 37
        tau_prev, w_prev = tau, w

        def f(tt, y, tau=tau):
            return np.array([y[1], (tau + dist(tt)) / inertia])

        y = np.array([th, w])
        q1 = f(t, y)
        q2 = f(t + h / 2, y + h / 2 * q1)
        q3 = f(t + h / 2, y + h / 2 * q2)
        q4 = f(t + h, y + h * q3)
        th, w = y + h / 6 * (q1 + 2 * q2 + 2 * q3 + q4)
    return np.array(S), np.array(R), {"hbar": hbar, "l1": l1, "l2": l2}


def test_lyapunov_eq43_one_joint():
    """Eq. 43-48 on ``I theta'' = tau + d(t)``.

    The paper's V = 1/2 e_f^2 + 1/2 s^2 + 1/2 Lambda1/Hbar (r_d - r)^2 needs the unknown
    ideal weights r_d. With no TDE error (exact estimate of N_bar) the ideal weights are
    r_d = 0 (Delta = 0 satisfies Eq. 47 with zeta = 0), so V = 1/2 s^2 + 1/2 Lambda1/Hbar
    |r|^2 is computable, and Eq. 46 gives V' = -Lambda2/Hbar s^2. Checked with r(0) != 0
    (with r(0) = 0 and no error s stays at 0 and there is nothing to see):

    * V is non-increasing up to the discretisation (ZOH torque, Euler update of r): the
      largest one-step increase shrinks by ~4 when h halves (O(h^2));
    * the decrease V(0) - V(T) matches the dissipation integral Lambda2/Hbar int s^2 (to
      O(h));
    * the weights stay in the ball V bounds: |r|^2 <= 2 V(0) Hbar / Lambda1;
    * V2 = 1/2 s^2 alone is not monotone (r(0)^T P pushes s off zero first): V3 is needed.

    With the real TDE (one-step delay, disturbance), s and r stay bounded and small.
    """
    r0 = np.array([0.02, -0.01, 0.03, 0.0, -0.02])
    rises, gaps = [], []
    for h in (1e-3, 5e-4):
        S, R, g = _one_joint(r0, h, exact=True)
        V = 0.5 * S**2 + 0.5 * g["l1"] / g["hbar"] * np.sum(R**2, axis=1)
        rises.append(np.diff(V).max())
        diss = g["l2"] / g["hbar"] * np.sum(S[:-1] ** 2) * h
        gaps.append(abs((V[0] - V[-1]) - diss) / diss)
        assert V[-1] < V[0]
        assert rises[-1] < 1e-3 * V[0]
        ball = np.sqrt(2 * V[0] * g["hbar"] / g["l1"])
        assert np.sqrt(np.sum(R**2, axis=1)).max() <= ball * (1 + 1e-3)
        assert (0.5 * S**2).max() > 1e-3  # V2 alone rises from 0
    print(f"\nEq. 43: max one-step rise of V {rises}, balance gaps {gaps}")
    assert rises[0] / rises[1] > 3.0
    assert gaps[1] < gaps[0] < 0.2
    # real TDE, r(0) = 0: bounded
    S, R, _ = _one_joint(np.zeros(5), 1e-3, exact=False, T=3.0)
    assert np.abs(S).max() < 1e-3 and np.abs(R).max() < 1e-4


# ----------------------------------------------------------------------------- 8. gains


_ref_cache: dict = {}


def _short_setup():
    if not _ref_cache:
        s = load_preset("paper")
        p = Plant(s)
        r = plan_joint_reference(s, np.arange(200) * DT)
        _ref_cache.update(system=s, plant=p, ref=r, x0=initial_state(p.model, r))
    return _ref_cache


def _gain(lo, hi):
    return st.one_of(
        st.floats(lo, hi), st.lists(st.floats(lo, hi), min_size=N, max_size=N).map(tuple)
    )


#: Of the 30 derandomised random-gain runs below none diverges within 0.2 s; 3 are allowed,
#: so that the finiteness check holds on full runs and a law that stops working shows. (With
#: H-bar drawn on its own in [0.01, 1], 22 of 30 diverged: a loop opened within 0.15 s.)
MAX_DIVERGED = 3


def test_random_valid_gains_never_nan():
    """0.2 s on the paper system with random valid gains: a run may diverge
    (SimulationDiverged, with one of the loop's reasons) but every sample reported is finite,
    and at most MAX_DIVERGED of the 30 runs do."""
    outcomes: list[str] = []

    @settings(
        derandomize=True, max_examples=30, deadline=None, database=None,
        suppress_health_check=[HealthCheck.too_slow],
    )  # fmt: skip
    @given(
        kind=st.sampled_from(["afismc", "ismc_sign", "ismc_sat"]),
        hbar=_gain(0.3, 1.5), k1=_gain(1.0, 60.0), k2=_gain(1.0, 100.0),
        lambda1=_gain(1.0, 500.0), lambda2=_gain(0.1, 5.0), g=_gain(0.1, 5.0),
        phi=st.floats(0.005, 0.5), sets=st.integers(1, 9), delay=st.integers(1, 5),
    )  # fmt: skip
    def one_run(kind, hbar, k1, k2, lambda1, lambda2, g, phi, sets, delay):
        c = _short_setup()
        # H-bar as a factor on Table 3's: the TDE needs ||I - M^-1 H-bar|| < 1, and Table 3
        # puts 0.02 on the wrist joints; an H-bar drawn on its own up to 1 mostly measures
        # that instability rather than the laws
        scale = np.broadcast_to(np.asarray(hbar, dtype=float), (N,))
        gains = {"Hbar": tuple(float(v) for v in scale * np.array(HBAR_PAPER)), "K1": k1, "K2": k2}
        spec: dict = {"kind": kind, "delay_steps": delay}
        if kind == "afismc":
            gains.update(Lambda1=lambda1, Lambda2=lambda2)
            spec["fuzzy"] = {"sets": sets}
        else:
            gains["G"] = g
            if kind == "ismc_sat":
                gains["Phi"] = phi
        spec["gains"] = {k: list(v) if isinstance(v, tuple) else v for k, v in gains.items()}
        ctrl = build_controller(spec, c["system"], c["ref"])
        try:
            res = simulate(c["plant"], ctrl, duration=0.2, x0=c["x0"])
        except SimulationDiverged as exc:
            res = exc.result
            assert any(exc.args[0].startswith(r) for r in REASONS.values()), exc.args[0]
        else:
            assert res.n_samples == 200
        outcomes.append(res.status)
        for name in ("q", "qd", "tau", "target_position", "internal_force", "base_twist"):
            assert np.all(np.isfinite(getattr(res, name))), name
        for name, arr in res.controller.items():
            assert np.all(np.isfinite(arr)), name

    one_run()
    diverged = outcomes.count("diverged")
    print(f"\nrandom gains: {diverged} of {len(outcomes)} runs diverged")
    assert len(outcomes) == 30 and set(outcomes) <= {"ok", "diverged"}
    assert diverged <= MAX_DIVERGED


BAD = [
    ({"gains": {"Hbar": -0.1}}, "controller.gains.Hbar: got -0.1; want a finite number > 0"),
    (
        {"gains": {"Hbar": [0.1] * 11}},
        "controller.gains.Hbar: 11 values; want a finite number "
        "> 0 or a list of 12 (one per joint, 12 (2 arms x 6 joints))",
    ),
    ({"gains": {"K1": float("nan")}}, "controller.gains.K1: got nan"),
    ({"gains": {"K2": 0.0}}, "controller.gains.K2: got 0.0"),
    ({"gains": {"K2": float("inf")}}, "controller.gains.K2: got inf"),
    ({"gains": {"Lambda1": -360.0}}, "controller.gains.Lambda1: got -360.0"),
    ({"gains": {"Lambda1": [360.0] * 13}}, "controller.gains.Lambda1: 13 values"),
    ({"gains": {"Lambda2": 0.0}}, "controller.gains.Lambda2: got 0.0"),
    ({"gains": {"Lambda2": "three"}}, "controller.gains.Lambda2: got 'three'"),
    ({"delay_steps": 1.5}, "controller.delay_steps: got 1.5; want a whole number >= 1"),
    ({"delay_steps": 0}, "controller.delay_steps: got 0"),
    ({"fuzzy": {"sets": 0}}, "controller.fuzzy.sets: got 0"),
    ({"fuzzy": {"sets": 2.5}}, "controller.fuzzy.sets: got 2.5"),
    ({"fuzzy": {"width": 0.0}}, "controller.fuzzy.width: got 0.0"),
    ({"fuzzy": {"spacing": -1.0}}, "controller.fuzzy.spacing: got -1.0"),
    ({"fuzzy": {"r0": math.inf}}, "controller.fuzzy.r0: got inf"),
    ({"internal_force": {"Kp": -1.0}}, "controller.internal_force.Kp: got -1.0"),
    (
        {"internal_force": {"Ki": [1.0] * 5}},
        "controller.internal_force.Ki: 5 values; want a "
        "finite number >= 0 or a list of 12 (one per internal-force component, 6 per arm, 12 (2 "
        "arms))",
    ),
    ({"internal_force": {"f_Id": [0.0] * 11}}, "controller.internal_force.f_Id: 11 values"),
    (
        {"internal_force": {"mode": "x"}},
        "controller.internal_force.mode: got 'x'; want one of 'algebraic', 'causal', 'off'",
    ),
    ({"torque_limit": -1.0}, "controller.torque_limit: got -1.0"),
    ({"estimator": "x"}, "controller.estimator: got 'x'; want one of 'velocity', 'position'"),
    (
        {"gains": {"G": 3.0}},
        "controller.gains.G: unknown key; allowed in [controller.gains]: "
        "Hbar, K1, K2, Lambda1, Lambda2",
    ),
    (
        {"fuzz": {}},
        "controller.fuzz: unknown key; allowed in [controller]: delay_steps, "
        "estimator, fuzzy, gains, internal_force, kind, model, tde_torque, torque_limit",
    ),
]


@pytest.mark.parametrize(("extra", "message"), BAD)
def test_invalid_gains_refused_by_name(system, ref, extra, message):
    """Invalid keys (negative, zero where > 0 is required, wrong length, not finite, not a
    number, non-integer delay, unknown) raise a ValueError when the controller is built, whose
    message starts with the case key and the expected form (the law's declaration)."""
    with pytest.raises(ValueError) as info:
        build_controller({"kind": "afismc", **extra}, system, ref)
    assert str(info.value).startswith(message), str(info.value)


@pytest.mark.parametrize(
    ("kind", "extra", "message"),
    [
        ("ismc_sign", {"gains": {"G": 0.0}}, "controller.gains.G: got 0.0"),
        ("ismc_sign", {"gains": {"G": [3.0] * 3}}, "controller.gains.G: 3 values"),
        (
            "ismc_sat",
            {"gains": {"Phi": 0.0}},
            "controller.gains.Phi: got 0.0; want a finite number > 0",
        ),
        ("ismc_sat", {"gains": {"Phi": float("nan")}}, "controller.gains.Phi: got nan"),
        ("ismc_sign", {"gains": {"Phi": 0.05}}, "controller.gains.Phi: unknown key"),
        ("ctc", {"gains": {"Kp": -1.0}}, "controller.gains.Kp: got -1.0"),
        (
            "tsismc",
            {"gains": {"K1": [20.0] * 12}},
            "controller.gains.K1: 12 values; want a "
            "finite number > 0 or a list of 6 (one per task axis x, y, z, rx, ry, rz)",
        ),
        ("no_such_law", {}, "controller.kind: got 'no_such_law'; want one of"),
    ],
)
def test_invalid_keys_of_other_laws(system, ref, kind, extra, message):
    """Each law's declared keys: the message names the case key and the expected form."""
    with pytest.raises(ValueError) as info:
        build_controller({"kind": kind, **extra}, system, ref)
    assert str(info.value).startswith(message), str(info.value)


# ----------------------------------------------------------------------------- 9. torque limit


def test_torque_limit(system, plant, ref, x0):
    """With tau_max every applied |tau| <= tau_max and the state's hit counter counts the
    clipped samples; off by default (no counting, larger torques pass). The limited run
    must finish its 0.2 s (a limit that makes it diverge fails here: measured, 139 of the
    200 samples clipped and no divergence; the free run peaks at 1.65 and 3.16 N m there)."""
    tmax = np.full(N, 10.0)
    tmax[[0, 8]] = 1.2, 3.05  # within the range these joints need: some samples clipped
    ctrl = AFISMC.controller(system, ref, torque_limit=list(tmax))
    res = simulate(plant, ctrl, duration=0.2, x0=x0)  # SimulationDiverged fails the test
    assert res.status == "ok" and res.t.size == 200
    law = ctrl._law
    assert np.all(np.abs(res.tau) <= tmax + 1e-12)
    clipped = np.any(np.abs(np.abs(res.tau) - tmax) < 1e-12, axis=1).sum()
    hits = law.bundle.fstate.hits[0]
    print(f"\ntorque limit: {hits:.0f} clipped samples of {res.t.size}")
    assert 0 < hits < res.t.size and hits == clipped
    free = AFISMC.controller(system, ref)
    res2 = simulate(plant, free, duration=0.2, x0=x0)
    assert not free._law.bundle.force.limit and free._law.bundle.fstate.hits[0] == 0.0
    assert np.any(np.abs(res2.tau) > tmax)


# ----------------------------------------------------------------------------- 10. paths


def _causal(system, ref, frame="inertial"):
    pi = {"mode": "causal", "Kp": 0.5, "Ki": 50, "frame": frame}
    return AFISMC.controller(system, ref, internal_force=pi)


FIELDS = ("q", "qd", "tau", "internal_force", "target_position", "base_twist")


@pytest.mark.parametrize("frame", ["inertial", "target"])
def test_compiled_matches_python_path(system, plant, ref, x0, frame):
    """simulate(..., compiled=False) gives the compiled result to 1e-9 (causal PI), with the
    internal-force reference fixed or turned with the target."""
    r1 = simulate(plant, _causal(system, ref, frame=frame), duration=0.3, x0=x0)
    r2 = simulate(plant, _causal(system, ref, frame=frame), duration=0.3, x0=x0, compiled=False)
    assert ("f_Id" in r1.controller) == (frame == "target")
    for f in FIELDS:
        np.testing.assert_allclose(getattr(r2, f), getattr(r1, f), atol=1e-9, err_msg=f)


def test_hbar_paper_is_table3():
    assert HBAR_PAPER[:6] == (0.26, 0.57, 0.15, 0.25, 0.02, 0.02) and len(HBAR_PAPER) == N


@pytest.mark.parametrize("name", ["A-afismc-none", "B-ismc_sat-linear"])
def test_tde_applied_torque_option(name):
    """``tde_torque = "applied"``: Eq. 25's history holds the torque the plant received
    (tau_p + tau_I, the recorded ``joints/tau``), so ``N_hat(k) + Hbar theta_ddot(k-1) =
    tau(k-1)``; the default "planned" holds tau_p (the paper's Eq. 25), which differs from
    tau by tau_I = J_g^T u (f_Id = 20 N keeps u away from zero)."""
    from spacecoop.experiments.cases import load_case
    from spacecoop.experiments.run.runner import simulate_case

    hbar = np.asarray(HBAR_PAPER)
    case = load_case(name)
    for mode, torque in (("applied", "tau"), ("planned", "tau_p")):
        res = simulate_case(case.derive({"controller.tde_torque": mode}), 0.05)
        assert res.status == "ok"
        acc = np.diff(res.qd, axis=0) / DT  # forward difference over the period tau acted
        held = res.tau if torque == "tau" else res.controller["tau_p"]
        lhs = res.controller["N_hat"][1:] + hbar * acc
        # sample 0 is the warm start (no history yet); from sample 1 on the identity holds
        np.testing.assert_allclose(lhs, held[:-1], rtol=0, atol=1e-9)
        tau_i = np.abs(res.controller["tau_I"][1:]).max()
        assert tau_i > 1e-3, tau_i
    with pytest.raises(ValueError, match="tde_torque"):
        case.derive({"controller.tde_torque": "measured"}).build(0.01)


def test_tde_applied_torque_refused_without_tde(system, plant, ref):
    # refused when the controller is built (where its gains are validated), before any run
    with pytest.raises(ValueError, match=r"controller\.tde_torque: unknown key"):
        CTC.controller(system, ref, tde_torque="applied")

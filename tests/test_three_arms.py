"""Three arms beyond statics: a 3-arm closed chain simulated and tracked.

* A random 3-arm system (three unequal 6-link arms, the ``random3`` rig of
  test_closed_chain) in passive motion: our RK4 run against the same RK4 scheme stepped in
  Python on Pinocchio's ``constraintDynamics`` (independent dynamics) over 0.5 s.
* The same system under joint PD for 2 s: momentum and loop closure hold.
* A symmetric 3-arm system (the paper's two arms and a copy of arm 1 turned 90 degrees
  about the base z axis) tracking the Eq. 50 helix under TDE + AFISMC + PI, with the
  18-component internal-force loop (f_Id: the paper's 20 N squeeze between arms 1 and 2).
"""

from __future__ import annotations

import _pinocchio as P
import numpy as np
import pinocchio as pin
import pytest
from test_closed_chain import _make_rig
from test_plant import joint_momentum_scale, momentum_drift, moving_state, states

from spacecoop.control import JointPD, ZeroTorque
from spacecoop.control.laws.afismc import AFISMC, LAMBDA1_PAPER
from spacecoop.control.laws.tde import HBAR_PAPER, K1_PAPER, K2_PAPER
from spacecoop.experiments.analysis.metrics import pose_errors, summary
from spacecoop.experiments.run.runner import with_reference
from spacecoop.model.presets import load_preset
from spacecoop.model.system import System, rigid_transform
from spacecoop.planning import initial_state, plan_joint_reference
from spacecoop.sim import Plant, simulate

DT = 1e-3
#: Largest state difference from the Pinocchio run over 0.5 s (measured 2.8e-14 in the
#: configuration, 9.2e-14 in the velocity; 100x)
DQ, DV = 3e-12, 1e-11


@pytest.fixture(scope="module")
def rig():
    return _make_rig("random3")


def _pin_rk4(rig, x0: np.ndarray, n_steps: int) -> np.ndarray:
    """Passive closed-chain motion by classic RK4 at DT on Pinocchio's constraintDynamics,
    in spacecoop's coordinates (quaternion w x y z renormalised after every step, as the
    plant does). Returns the states (n_steps, nq + nv) at the samples."""
    model = rig.model
    nq, nv = model.nq, model.nv
    prox = pin.ProximalSettings(1e-14, 1e-12, 5)

    def f(x: np.ndarray) -> np.ndarray:
        q, v = x[:nq], x[nq:]
        T = P.velocity_map(q, nv)
        vp = T.T @ v  # T is orthogonal
        ap = pin.constraintDynamics(
            rig.pmodel, rig.pdata, P.q_to_pin(q), vp, np.zeros(nv), rig.cms, rig.cds, prox
        )
        w, quat = v[3:6], q[3:7]
        qdot = np.concatenate([
            v[:3],
            0.5 * np.r_[-w @ quat[1:], quat[0] * w + np.cross(w, quat[1:])],
            v[6:],
        ])  # fmt: skip
        return np.concatenate([qdot, T @ ap + P.accel_offset(q, vp)])

    X = np.empty((n_steps, x0.size))
    x = x0.copy()
    for k in range(n_steps):
        X[k] = x
        k1 = f(x)
        k2 = f(x + 0.5 * DT * k1)
        k3 = f(x + 0.5 * DT * k2)
        k4 = f(x + DT * k3)
        x = x + DT / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        x[3:7] /= np.linalg.norm(x[3:7])
    return X


def test_three_arm_passive_motion_matches_pinocchio(rig) -> None:
    # Baumgarte off on our side too: constraintDynamics solves the index-3 problem without
    # stabilisation, so both integrate the same ODE with the same scheme
    plant = Plant(rig.system, baumgarte=(0.0, 0.0))
    model = plant.model
    assert model.n_arms == 3 and model.n_joints == 18
    x0 = moving_state(model, seed=3, joint_scale=1.0, base_scale=0.1)
    r = simulate(plant, ZeroTorque(), duration=0.5, x0=x0)
    Q, V = states(r)
    X = _pin_rk4(rig, x0, r.n_samples)
    dq = np.abs(Q - X[:, : model.nq]).max()
    dv = np.abs(V - X[:, model.nq :]).max()
    moved = np.abs(Q[-1, 7:] - Q[0, 7:]).max()
    print(f"\n3 arms, 0.5 s vs Pinocchio: configuration {dq:.2e}, velocity {dv:.2e}; "
          f"joints moved {moved:.3f} rad")  # fmt: skip
    assert moved > 0.1
    assert dq < DQ and dv < DV


def test_three_arm_pd_run_holds_momentum_and_loops(rig) -> None:
    plant = Plant(rig.system)
    model = plant.model
    posture = tuple(model.initial_configuration()[7:] + 0.05)
    r = simulate(plant, JointPD(kp=50.0, kd=10.0, posture=posture), duration=2.0)
    assert r.status == "ok" and r.ee_wrench.shape == (2000, 3, 6)
    assert r.internal_force.shape == (2000, 18)
    scale = joint_momentum_scale(model, r)
    rel = momentum_drift(r) / scale
    print(f"\n3 arms, PD 2 s: momentum drift {rel:.2e} of {scale:.3g}, "
          f"loops {r.loop_closure.max():.2e} m")  # fmt: skip
    assert scale > 1e-2 and np.abs(r.momentum[0]).max() < 1e-14
    assert rel < 1e-9  # measured 7.5e-12
    assert r.loop_closure.max() < 1e-10  # measured 1.0e-12 m


def _three_arm_paper() -> System:
    paper = load_preset("paper")
    arm1 = paper.arms[0]
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    mount = rigid_transform(Rz @ arm1.mount[:3, :3], Rz @ arm1.mount[:3, 3])
    return paper.replace(name="paper3", arms=(*paper.arms, arm1.replace(name="arm3", mount=mount)))


def _thrice(gains: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(gains[:6]) * 3


def three_arm_table(f_id: np.ndarray) -> dict:
    """The ``[controller]`` keys of the paper's TDE gains on three arms and ``f_id``."""
    gains = {"Hbar": _thrice(HBAR_PAPER), "K1": _thrice(K1_PAPER), "K2": _thrice(K2_PAPER),
             "Lambda1": _thrice(LAMBDA1_PAPER)}  # fmt: skip
    return {"gains": gains, "internal_force": {"f_Id": list(f_id)}}


def test_three_arm_afismc_tracks_with_the_18_component_loop() -> None:
    """2 s of the helix: pose RMS of the paper's order (1e-6), the 18-component internal
    force on f_Id after the first second; zero torque leaves the helix by ~0.45 m."""
    system = _three_arm_paper()
    plant = Plant(system)
    ref = plan_joint_reference(system, np.arange(2000) * DT)
    x0 = initial_state(plant.model, ref)
    f_id = np.zeros(18)
    f_id[0], f_id[6] = 20.0, -20.0  # collinear and opposite: internal
    ctrl = AFISMC.controller(system, ref, **three_arm_table(f_id))
    r = simulate(plant, ctrl, duration=2.0, x0=x0)
    assert r.status == "ok" and r.internal_force.shape == (2000, 18)
    rms = summary(pose_errors(with_reference(r, ref, f_id)))["rms"]
    ef = r.internal_force[1000:] - f_id
    rf = np.sqrt(np.mean(ef**2))
    print(f"\n3 arms AFISMC: pose RMS {np.round(rms, 9)}, f_I error RMS {rf:.3g} N")
    # measured: position RMS <= 6.6e-7 m, attitude <= 7.6e-7 rad, f_I error RMS 0.028 N
    assert np.all(rms[:3] < 2e-6) and np.all(rms[3:] < 2.5e-6)
    assert rf < 0.1
    assert np.abs(r.internal_force[-1] - f_id).max() < 0.5
    assert r.loop_closure.max() < 1e-9

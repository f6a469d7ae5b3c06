"""The shipped robots (presets paper3, ur5_pair, panda_pair) over 10 s: invariants hold.

Each runs 10 s of joint PD towards a posture 0.05 rad from q0 (the closed chain pulls
against it, so the arms, the target and the base all move) in the plant with Baumgarte
stabilisation as every case runs it. From rest the total momentum is zero and must stay
so: its drift is measured against the momentum the joint motion carries, max |H2 theta_dot|
(test_plant.joint_momentum_scale); the grasp loops must stay closed.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_plant import joint_momentum_scale, momentum_drift

from spacecoop.control import JointPD
from spacecoop.model.presets import load_preset
from spacecoop.sim import Plant, simulate

ROBOTS = {"paper3": (3, 18), "ur5_pair": (2, 12), "panda_pair": (2, 14)}


@pytest.mark.parametrize("name", list(ROBOTS))
def test_ten_seconds_hold_momentum_and_loops(name: str) -> None:
    plant = Plant(load_preset(name))
    model = plant.model
    assert (model.n_arms, model.n_joints) == ROBOTS[name]
    posture = tuple(model.initial_configuration()[7:] + 0.05)
    r = simulate(plant, JointPD(kp=50.0, kd=10.0, posture=posture), duration=10.0)
    assert r.status == "ok", r.message
    scale = joint_momentum_scale(model, r)
    rel = momentum_drift(r) / scale
    moved = float(np.abs(r.q[-1] - r.q[0]).max())
    print(f"\n{name}, PD 10 s: joints moved {moved:.3f} rad, momentum drift {rel:.2e} of "
          f"{scale:.3g}, loops {r.loop_closure.max():.2e} m")  # fmt: skip
    assert moved > 1e-3 and scale > 1e-3
    assert np.abs(r.momentum[0]).max() < 1e-14
    # measured: momentum drift 3.8e-14 (paper3), 1.9e-12 (ur5_pair), 2.8e-13 (panda_pair);
    # loops 2.3e-14, 5.2e-13, 1.3e-12 m
    assert rel < 1e-9
    assert r.loop_closure.max() < 1e-10


def test_one_arm_without_target_follows_its_end_effector() -> None:
    """A single UR5 on a free base, no payload: no loop; the "target" frame the planner and
    the metrics follow is carried by the end effector (the kernels read its placement)."""
    from spacecoop.dynamics import compile_system, end_effector_poses, target_pose
    from spacecoop.dynamics.closed_chain import closed_chain_dynamics
    from spacecoop.planning import plan_joint_reference

    pair = load_preset("ur5_pair")
    one = pair.replace(name="one_ur5", arms=pair.arms[:1], target=None)
    model = compile_system(one)
    assert model.n_arms == 1 and not model.with_target
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = model.initial_configuration()
        q[7:] += rng.uniform(-0.3, 0.3, 6)
        s = closed_chain_dynamics(model, q, np.zeros(model.nv), np.zeros(model.nv))
        T = target_pose(model, q)
        np.testing.assert_allclose(s.target_position, T[:3, 3], rtol=0, atol=1e-14)
        ee = end_effector_poses(model, q)[0]
        np.testing.assert_allclose(T, ee @ model.grasps[0], rtol=0, atol=1e-14)
    ref = plan_joint_reference(one, np.arange(1000) * 1e-3)
    assert np.isfinite(ref.q).all()
    r = simulate(Plant(one), JointPD(kp=50.0, kd=10.0, posture=tuple(one.q0 + 0.05)),
                 duration=2.0)  # fmt: skip
    assert r.status == "ok" and np.abs(r.momentum - r.momentum[0]).max() < 1e-12
    np.testing.assert_allclose(
        r.target_position[0], target_pose(model, model.initial_configuration())[:3, 3], atol=1e-14
    )

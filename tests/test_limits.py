"""Joint limits: the planner refuses references that leave them, the case key
``controller.torque_limit = "urdf"`` takes the effort limits, and 7-joint arms are planned
with the null-space posture term."""

from __future__ import annotations

import numpy as np
import pytest

from spacecoop.control.registry import build_controller
from spacecoop.dynamics import compile_system, end_effector_poses
from spacecoop.model.presets import load_preset
from spacecoop.planning import JointLimitError, plan_joint_reference
from spacecoop.planning import joint_reference as jr

T = np.arange(2000) * 1e-3  # 2 s of the paper's helix


def _narrowed(name: str, arm: int, joint: int, **limits: float):
    s = load_preset(name)
    a = s.arms[arm]
    links = list(a.links)
    links[joint] = links[joint].replace(joint=links[joint].joint.replace(**limits))
    arms = list(s.arms)
    arms[arm] = a.replace(links=tuple(links))
    return s.replace(arms=tuple(arms))


def test_reference_inside_the_limits_is_planned() -> None:
    ref = plan_joint_reference(load_preset("ur5_pair"), T)
    assert np.isfinite(ref.q).all()


def test_position_limit_refusal_names_joint_time_and_excess() -> None:
    s = load_preset("ur5_pair")
    q0 = s.arms[1].q0[2]
    # elbow of the right arm: the helix moves it by ~0.7 rad; allow 0.05 rad either way
    bad = _narrowed("ur5_pair", 1, 2, lower=q0 - 0.05, upper=q0 + 0.05)
    with pytest.raises(JointLimitError) as info:
        plan_joint_reference(bad, T)
    msg = str(info.value)
    assert msg.startswith("the reference planned on 'ur5_pair' leaves joint 'right/elbow_joint'")
    assert "(q[8]) position limits [" in msg and " rad by " in msg and " at t = " in msg


def test_velocity_limit_refusal() -> None:
    bad = _narrowed("ur5_pair", 0, 1, velocity=0.05)
    with pytest.raises(
        JointLimitError,
        match=r"leaves joint 'left/shoulder_lift_joint' \(q\[1\]\) "
        r"velocity limit 0\.05 rad/s by [0-9.e-]+ rad/s \(q_dot = .*\) at t = ",
    ):
        plan_joint_reference(bad, T)


def test_dh_systems_have_no_limits_to_leave() -> None:
    ref = plan_joint_reference(load_preset("paper"), T[:200])
    assert np.isfinite(ref.q).all()


def test_torque_limit_urdf_takes_the_effort_limits() -> None:
    s = load_preset("ur5_pair")
    ref = plan_joint_reference(s, T[:10])
    spec = {"kind": "afismc", "torque_limit": "urdf"}
    ctl = build_controller(spec, s, ref)
    efforts = tuple(j.effort for a in s.arms for j in a.joints)
    assert tuple(ctl.tau_max) == efforts and efforts[:6] == (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
    with pytest.raises(
        ValueError,
        match=r"^controller\.torque_limit: got 'urdf', but 'joint 1' of arm 'arm1' in "
        r"'paper' has no effort limit; want a finite number > 0 or a list of 12 .* or 'urdf'",
    ):
        build_controller(
            spec, load_preset("paper"), plan_joint_reference(load_preset("paper"), T[:10])
        )


def test_tsismc_refuses_seven_joint_arms() -> None:
    s = load_preset("panda_pair")
    with pytest.raises(
        ValueError,
        match=r"^controller\.kind: 'tsismc' needs 6 joints per arm .* arm 'left' of "
        r"'panda_pair' has 7: use a joint-space law",
    ):
        build_controller({"kind": "tsismc"}, s, object())


def test_seven_joint_plan_tracks_and_the_posture_term_holds_the_posture(monkeypatch) -> None:
    s = load_preset("panda_pair")
    model = compile_system(s)
    ref = plan_joint_reference(s, T)
    # the end effectors follow the grasp-consistent target path either way
    for k in (0, 999, 1999):
        q = ref.configuration(k)
        ee = end_effector_poses(model, q)
        tgt = ee[0] @ model.grasps[0]
        assert np.abs(tgt[:3, 3] - ref.target_position[k]).max() < 1e-6
        assert np.abs((ee[1] @ model.grasps[1])[:3, 3] - tgt[:3, 3]).max() < 1e-6
    monkeypatch.setattr(jr, "POSTURE_GAIN", 0.0)
    free = plan_joint_reference(s, T)
    drift = np.abs(ref.q - s.q0).max()
    drift_free = np.abs(free.q - s.q0).max()
    print(
        f"\npanda_pair 2 s: largest |q - q0| {drift:.3f} rad with the posture term, "
        f"{drift_free:.3f} rad without"
    )
    assert drift < drift_free
    np.testing.assert_allclose(free.target_position, ref.target_position, atol=1e-6)


def test_torque_limit_urdf_in_a_case_file_names_the_file_and_key(tmp_path) -> None:
    from spacecoop.experiments.cases import case_path, load_case

    text = case_path("UR5-afismc-none").read_text()
    assert "torque_limit" not in text
    good = tmp_path / "ur5.toml"
    good.write_text(text.replace('estimator = "velocity"\n', 'estimator = "velocity"\n'
                                 'torque_limit = "urdf"\n', 1))  # fmt: skip
    case = load_case(good)
    efforts = [j.effort for a in load_preset("ur5_pair").arms for j in a.joints]
    assert list(case.values["torque_limit"]) == efforts
    # the paper's arms have no effort limits: the file, the key and the joint are named
    text = case_path("A-afismc-none").read_text()
    bad = tmp_path / "paper.toml"
    bad.write_text(text.replace("[controller]\n", '[controller]\ntorque_limit = "urdf"\n', 1))
    with pytest.raises(ValueError) as info:
        load_case(bad)
    msg = str(info.value)
    assert msg.startswith(f"{bad}: controller.torque_limit: got 'urdf', but 'joint 1'"), msg
    # any other word is refused with the allowed forms
    bad.write_text(text.replace("[controller]\n", '[controller]\ntorque_limit = "max"\n', 1))
    with pytest.raises(ValueError, match=r"controller\.torque_limit: got 'max'; want .*'urdf'"):
        load_case(bad)

"""Trajectories as data (planning/trajectories.py, the case file's [reference] table).

* The compiled evaluator's rates are the derivatives of its poses (central differences).
* The helix kernel reproduces PaperHelix's closed form; rate = 0 closes the circle.
* Point to point: rest to rest, the planned end effectors reach the commanded end pose
  (position and attitude) and hold it.
* Hold keeps the joints still; in the base frame a circle gives periodic joint motion
  while the free base turns (the inertial circle's joint motion drifts).
* The [reference] keys are validated on load (file and key named); a reference leaving the
  workspace is refused before the run with when and where.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from spacecoop.dynamics.compiled import compile_system
from spacecoop.dynamics.kinematics import target_pose
from spacecoop.experiments.cases import load_case
from spacecoop.planning import PaperHelix, SingularReference, plan_joint_reference
from spacecoop.planning.trajectories import (
    FigureEight,
    Hold,
    PointToPoint,
    local_motion,
    local_pose,
)

DT = 1e-3
HELIX = "paper_helix"


def _motion(traj, t):
    hp = traj.pack(np.zeros(3), np.eye(3))
    out = [np.zeros(3) for _ in range(5)]
    local_motion(hp, t, *out)
    return out


@pytest.mark.parametrize(
    "traj",
    [PaperHelix(0.3, 1.3, -0.02), FigureEight(0.2, 0.7),
     PointToPoint((0.1, -0.2, 0.05), (0.3, -0.1, 0.2), 2.0)],
)  # fmt: skip
@pytest.mark.parametrize("t", [0.37, 1.1, 1.9])
def test_rates_are_derivatives_of_poses(traj, t: float) -> None:
    eps = 1e-5
    d, dd, ddd, phi, w = _motion(traj, t)
    dp, ddp, _, php, _ = _motion(traj, t + eps)
    dm, ddm, _, phm, _ = _motion(traj, t - eps)
    np.testing.assert_allclose(dd, (dp - dm) / (2 * eps), atol=1e-8)
    np.testing.assert_allclose(ddd, (ddp - ddm) / (2 * eps), atol=1e-7)
    # fixed rotation axis: the rotation vector's rate is the angular velocity
    np.testing.assert_allclose(w, (php - phm) / (2 * eps), atol=1e-8)


def test_helix_kernel_is_papers_closed_form() -> None:
    h = PaperHelix(0.3, 1.3, -0.02)
    for t in (0.0, 0.5, 3.0):
        d, dd, ddd, _, _ = _motion(h, t)
        np.testing.assert_array_equal(d, h.displacement(t))
        np.testing.assert_allclose(dd, h.velocity(t), rtol=0, atol=1e-16)
        np.testing.assert_allclose(ddd, h.acceleration(t), rtol=0, atol=1e-16)
    circle = PaperHelix(rate=0.0)
    np.testing.assert_allclose(local_pose(circle, math.pi)[0], 0.0, atol=1e-15)  # closed


def test_point_to_point_is_rest_to_rest_and_reaches_the_pose(system) -> None:
    disp, rot, T = (0.05, 0.02, -0.03), (0.0, 0.0, 0.2), 1.5
    t = np.arange(2001) * DT
    ref = plan_joint_reference(system, t, PointToPoint(disp, rot, T))
    model = compile_system(system)
    for k in (0, 1500, 2000):
        assert np.abs(ref.target_velocity[k]).max() < 1e-12
    assert np.abs(ref.qd[0]).max() < 1e-9 and np.abs(ref.qd[-1]).max() < 1e-6
    T0 = target_pose(model, ref.configuration(0))
    Tend = target_pose(model, ref.configuration(2000))
    np.testing.assert_allclose(Tend[:3, 3] - T0[:3, 3], disp, atol=1e-7)
    # R_end = Exp(rot) R_0: the rotation taking R_0 to R_end is rot
    dR = Tend[:3, :3] @ T0[:3, :3].T
    angle = math.acos((np.trace(dR) - 1) / 2)
    axis = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
    np.testing.assert_allclose(axis / (2 * math.sin(angle)) * angle, rot, atol=1e-7)


def test_hold_keeps_the_joints_still(system) -> None:
    ref = plan_joint_reference(system, np.arange(500) * DT, Hold())
    assert np.abs(ref.qd).max() < 1e-12
    np.testing.assert_allclose(ref.q, np.broadcast_to(ref.q[0], ref.q.shape), atol=1e-12)


def test_base_frame_circle_is_periodic_in_the_joints(system) -> None:
    """Over 3 periods (pi s each at omega = 2), the base-relative circle brings the joints back
    to their start to 5e-7 rad while the base attitude keeps changing; the inertial circle's
    joints do not come back (the free base turns a little every cycle).

    Measured (printing ``gap``): 1.49e-7 rad for the base-relative circle, most of it the
    linear interpolation to t = 3 pi between 1-ms samples (``q'' dt^2 / 8``); 4.5e-2 rad
    for the inertial one. The bounds: 3x the first, 1/1000 of the second."""
    period = math.pi  # 2 pi / omega [s]
    n = 3
    t = np.arange(0, int(round(n * period / DT)) + 1) * DT
    base = plan_joint_reference(system, t, PaperHelix(rate=0.0, frame="base"))
    inertial = plan_joint_reference(system, t, PaperHelix(rate=0.0))
    # sample closest to each full period; compare against the same phase by interpolation
    for ref, closes in ((base, True), (inertial, False)):
        q_end = np.array([np.interp(n * period, t, ref.q[:, j]) for j in range(12)])
        gap = np.abs(q_end - ref.q[0]).max()
        if closes:
            assert gap < 5e-7, gap
        else:
            assert gap > 4.5e-5, gap
    # the base turned in both (it has no attitude control): the planned base quaternion moved
    assert np.abs(base.base[-1, 3:] - base.base[0, 3:]).max() > 1e-6
    # the base-frame reference follows the planned base: target relative to the base = circle
    model = compile_system(system)
    for k in (0, 1234, t.size - 1):
        q = base.configuration(k)
        Rb = _quat_rot(q[3:7])
        rel = Rb.T @ (target_pose(model, q)[:3, 3] - q[:3])
        rel0 = _quat_rot(base.base[0, 3:]).T @ (base.target_position[0] - base.base[0, :3])
        np.testing.assert_allclose(rel - rel0, local_pose(PaperHelix(rate=0.0), t[k])[0], atol=1e-7)


def _quat_rot(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def _write(tmp_path: Path, reference: dict) -> Path:
    data = load_case("A-ismc_sat-none").to_dict(absolute_paths=True)
    data["reference"] = reference
    path = tmp_path / "edited.toml"
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("reference", "words"),
    [
        ({"trajectory": HELIX, "duration_s": 2.0}, ["reference.duration_s", "'paper_helix'"]),
        ({"trajectory": HELIX, "frame": "target"}, ["reference.frame", "'base'", "'target'"]),
        ({"trajectory": HELIX, "rate": "fast"}, ["reference.rate", "'fast'"]),
        ({"trajectory": "point_to_point"}, ["reference.duration_s", "missing"]),
        ({"trajectory": "point_to_point", "duration_s": 1.0, "displacement": [1, 2]},
         ["reference.displacement", "3 finite numbers"]),
        ({"trajectory": "point_to_point", "duration_s": -1.0}, ["reference.duration_s", "-1.0"]),
        ({"trajectory": "spiral"}, ["reference.trajectory", "'figure_eight'", "'spiral'"]),
    ],
)  # fmt: skip
def test_bad_reference_tables_name_file_and_key(tmp_path: Path, reference, words) -> None:
    path = _write(tmp_path, reference)
    with pytest.raises(ValueError) as info:
        load_case(path)
    msg = str(info.value)
    assert str(path) in msg
    for w in words:
        assert w in msg, msg


def test_reference_tables_load_into_trajectories(tmp_path: Path) -> None:
    case = load_case(_write(tmp_path, {"trajectory": "paper_helix", "rate": 0.0, "frame": "base"}))
    assert case.trajectory == PaperHelix(rate=0.0, frame="base")
    assert load_case("A-afismc-none").trajectory == PaperHelix()
    p2p = {"trajectory": "point_to_point", "duration_s": 2, "rotation": [0, 0, 0.1]}
    assert load_case(_write(tmp_path, p2p)).trajectory == PointToPoint(
        rotation=(0.0, 0.0, 0.1), duration=2.0
    )


def test_unreachable_reference_is_refused_before_the_run(tmp_path: Path) -> None:
    """A 1.5 m move cannot be reached by 0.6 m arms: the case refuses to build, saying when
    and where (the planner's message names the joint angles)."""
    ref = {"trajectory": "point_to_point", "displacement": [1.5, 0.0, 0.0], "duration_s": 1.0}
    case = load_case(_write(tmp_path, ref))
    with pytest.raises(SingularReference) as info:
        case.build(duration=1.2)
    msg = str(info.value)
    print(f"\n{msg}")
    assert str(case.source) in msg and "leaves the workspace" in msg
    assert "t = " in msg and "displaced by [" in msg and "inertial frame" in msg

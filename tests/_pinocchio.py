"""An independent Pinocchio model of a :class:`System`, built from its joint placements.

Nothing here uses spacecoop's packed kernel frames (joints turned so that z is the axis):
each joint is a Pinocchio revolute joint about its own axis, so a mistake in
``compile_system`` shows up as a mismatch.
Pinocchio's free flyer uses body-frame velocities ``[R^T v_b; R^T w]`` and quaternions
``(x, y, z, w)``; the converters below map between the two conventions.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from spacecoop.model.system import System


def _se3(T):
    return pin.SE3(np.asarray(T)[:3, :3].copy(), np.asarray(T)[:3, 3].copy())


def _revolute(axis: np.ndarray):
    if np.array_equal(axis, [0.0, 0.0, 1.0]):
        return pin.JointModelRZ()
    u = np.asarray(axis, dtype=float)
    return pin.JointModelRevoluteUnaligned(u / np.linalg.norm(u))


def build(system: System, with_target: bool = False, target_in_ee1: np.ndarray | None = None):
    """Pinocchio model: free-flyer base + revolute chains, one frame per link and EE.

    Each joint is placed by its :class:`~spacecoop.model.system.Joint` (placement on the
    parent link, the arm's mount for the first) and turns about its own axis, as Pinocchio
    places URDF joints; an arm's root body is appended to the base at the mount.
    With ``with_target``, the target's inertia is appended to arm 1's last joint at
    ``target_in_ee1`` (target frame in arm 1's end-effector frame).
    Returns (model, link_frame_ids, ee_frame_ids, last_joint_ids).
    """
    model = pin.Model()
    model.gravity = pin.Motion.Zero()  # free-floating in orbit: no gravity
    b = system.base
    base_id = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    model.appendBodyToJoint(
        base_id, pin.Inertia(b.mass, np.array(b.com), np.array(b.inertia)), pin.SE3.Identity()
    )
    link_frames, ee_frames, last_joints = [], [], []
    for arm in system.arms:
        parent = base_id
        if arm.root is not None:
            r = arm.root
            model.appendBodyToJoint(
                base_id, pin.Inertia(r.mass, np.array(r.com), np.array(r.inertia)), _se3(arm.mount)
            )
        for k, link in enumerate(arm.links):
            placement = _se3(link.joint.placement)
            if k == 0:
                placement = _se3(arm.mount) * placement
            jid = model.addJoint(
                parent, _revolute(link.joint.axis), placement, f"{arm.name}_j{k + 1}"
            )
            inertia = pin.Inertia(link.mass, np.array(link.com), np.array(link.inertia))
            model.appendBodyToJoint(jid, inertia, pin.SE3.Identity())
            fid = model.addFrame(
                pin.Frame(f"{arm.name}_l{k + 1}", jid, pin.SE3.Identity(), pin.FrameType.OP_FRAME)
            )
            link_frames.append(fid)
            parent = jid
        ee = _se3(arm.ee)
        ee_frames.append(
            model.addFrame(pin.Frame(f"{arm.name}_ee", parent, ee, pin.FrameType.OP_FRAME))
        )
        last_joints.append(parent)
        if with_target and len(last_joints) == 1:
            t = system.target
            assert t is not None and target_in_ee1 is not None
            place = ee * _se3(target_in_ee1)
            model.appendBodyToJoint(
                parent,
                place.act(pin.Inertia(t.mass, np.array(t.com), np.array(t.inertia))),
                pin.SE3.Identity(),
            )
    return model, link_frames, ee_frames, last_joints


def q_to_pin(q: np.ndarray) -> np.ndarray:
    """spacecoop (p, w x y z, theta) -> Pinocchio (p, x y z w, theta)."""
    out = np.array(q, dtype=float)
    out[3:6] = q[4:7]
    out[6] = q[3]
    return out


def rotation(q: np.ndarray) -> np.ndarray:
    return pin.Quaternion(q[3], q[4], q[5], q[6]).normalized().matrix()


def velocity_map(q: np.ndarray, nv: int) -> np.ndarray:
    """T with nu_spacecoop = T nu_pin (base block rotated to the inertial frame)."""
    T = np.eye(nv)
    R = rotation(q)
    T[:3, :3] = R
    T[3:6, 3:6] = R
    return T


def accel_offset(q: np.ndarray, v_pin: np.ndarray) -> np.ndarray:
    """nu_dot_spacecoop = T a_pin + offset: the classical acceleration of the base origin."""
    off = np.zeros(v_pin.shape[0])
    off[:3] = rotation(q) @ np.cross(v_pin[3:6], v_pin[:3])
    return off

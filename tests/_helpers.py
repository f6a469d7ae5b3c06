"""Small numeric helpers the test modules share (written out with numpy, independent of the
code under test)."""

from __future__ import annotations

import math

import numpy as np


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion (w, x, y, z), normalised first."""
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle) of a rotation matrix."""
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = np.linalg.norm(v)
    angle = math.atan2(s, 0.5 * (np.trace(R) - 1.0))
    return v if s < 1e-300 else v * (angle / s)


def rotation_angle(R: np.ndarray) -> float:
    """Angle of a rotation, accurate near zero (atan2 of the skew and symmetric parts)."""
    s = 0.5 * np.linalg.norm([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(np.arctan2(s, 0.5 * (np.trace(R) - 1.0)))


def skew(p: np.ndarray) -> np.ndarray:
    """``[p]x``, the cross-product matrix."""
    return np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])


def rel_err(ours: np.ndarray, ref: np.ndarray) -> float:
    """``max|ours - ref| / max(max|ref|, 1)``: relative to the reference's largest entry,
    absolute when that is below 1."""
    ours, ref = np.asarray(ours), np.asarray(ref)
    assert ours.shape == ref.shape, (ours.shape, ref.shape)
    return float(np.max(np.abs(ours - ref)) / max(float(np.max(np.abs(ref))), 1.0))


def case_rms(name: str, duration: float) -> tuple[str, str, np.ndarray]:
    """Run the registered case ``name`` for ``duration`` s through the public API (no files)
    and return its status, message and Eq. 51b RMS pose errors (x, y, z, rx, ry, rz). A
    module-level function so that a spawned worker process can import it."""
    from spacecoop.experiments.cases import load_case
    from spacecoop.experiments.metrics import pose_errors, summary
    from spacecoop.experiments.runner import with_reference
    from spacecoop.sim import SimulationDiverged, simulate

    case = load_case(name)
    plant, controller, reference, _, kwargs = case.build(duration)
    try:
        result = simulate(plant, controller, **kwargs)
    except SimulationDiverged as exc:
        result = exc.result
    result = with_reference(result, reference, case.f_Id)
    return result.status, result.message, summary(pose_errors(result))["rms"]

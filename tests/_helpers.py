"""Helpers the test modules share: rotations and errors written out with numpy, the loop
Jacobian from the typed kinematics, and one registered run for worker processes."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from spacecoop.dynamics import end_effector_poses, jacobians
from spacecoop.dynamics.compiled import CompiledModel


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


def loop_jacobian(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """``J_c`` (6 (m-1), nv) of the loop constraints ``J_c nu = V_a - V_1 = 0``.

    Each row block is the spatial velocity at the inertial origin of arm a's last body minus
    arm 1's (the end effector is fixed on the last body, so its twist serves): the EE twist
    ``[v_e; w] = J_o nu_b + J_m theta_dot`` (Eq. 8) moves to the origin as
    ``v_O = v_e + p_e x w``.
    """
    Jo, Jm = jacobians(model, q)
    ee = end_effector_poses(model, q)

    def at_origin(a: int) -> np.ndarray:
        X = np.eye(6)
        X[:3, 3:] = skew(ee[a, :3, 3])
        return X @ np.hstack([Jo[a], Jm[a]])

    return np.vstack([at_origin(a) - at_origin(0) for a in range(1, model.n_arms)])


def paper_run(case: Any) -> tuple[str, str, list[dict[str, Any]], np.ndarray]:
    """Run ``case`` for its own duration through the public API (no files) and return its
    status, message, its two Eq. 51 rows (named, as the runner computes them) and its Eq. 51b
    RMS pose errors (x, y, z, rx, ry, rz). A module-level function so that a spawned worker
    process can import it."""
    from spacecoop.experiments.analysis.metrics import metrics_rows, pose_errors, summary
    from spacecoop.experiments.run.runner import simulate_case

    result = simulate_case(case)
    rows = metrics_rows(result, case=case.code, method=case.method, friction=case.friction)
    named = [{"name": case.name, **row} for row in rows]
    return result.status, result.message, named, summary(pose_errors(result))["rms"]


def registered_cases() -> list[Any]:
    """The 27 registered paper runs and the 4-run Phi sweep, in the order of ``reproduce``."""
    from spacecoop.experiments.cases import case_names, load_case
    from spacecoop.experiments.paper.reproduce import PHI_BASE, phi_variants

    return [load_case(name) for name in case_names()] + phi_variants(load_case(PHI_BASE))


def long_run(name: str, tmp_path: Any) -> tuple[Any, Any, Any, float]:
    """Run the registered long case ``name`` into a run folder under ``tmp_path`` (streamed:
    memory flat in the duration) and read it back: its 10-s windows from t = 0 and from
    t = 1 s (:func:`~spacecoop.experiments.analysis.windows.window_metrics`, every 1000th
    sample for the base-relative part) and its largest loop closure error [m]."""
    import h5py

    from spacecoop.dynamics.compiled import compile_system
    from spacecoop.experiments.analysis.windows import window_metrics
    from spacecoop.experiments.cases import load_case
    from spacecoop.experiments.run.runner import run_case

    case = load_case(name)
    outcome = run_case(case, tmp_path)
    assert outcome.status == "ok", outcome.message
    h5 = tmp_path / name / "result.h5"
    model = compile_system(case.plant_system)
    wm = window_metrics(h5, model, stride=1000)
    early = window_metrics(h5, model, offset=1.0, stride=1000)
    with h5py.File(h5, "r") as f:
        loops = float(np.max(f["invariants/loop_closure"][()]))
    return case, wm, early, loops

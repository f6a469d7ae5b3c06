"""Long-horizon diagnostics: the closure-inconsistent part of a joint-space vector, and
metrics per time window (pose RMS, internal-force RMS, inconsistent part of s).

The closed chain of m arms holding one rigid target has n joints but only n - 6 (m - 1)
degrees of freedom: at zero total momentum (the free base moves with ``J_bm theta_dot``)
the end-effector twists are ``J_g theta_dot`` (Eq. 8-9), and they are those of one rigid
target only when ``J_g theta_dot`` lies in the range of the grasp map ``J_te`` (Eq. 16,
``V_e = J_te V_t``). The *closure Jacobian of the joint motions* is therefore

    C = (E - J_te J_te^+) J_g,          (6m x n, rank 6 (m - 1))

its null space holds the joint rates the closed chain can realise, and the orthogonal
complement (the row space of C) the joint rates it cannot. A joint-space vector ``s``
(the sliding variable of Eq. 29, in rad/s) splits into a realisable part and an
inconsistent part ``C^+ C s``; the plant cannot remove the latter by moving, so a law
driving every joint's ``s`` to zero (Eq. 29-38, one surface per joint) pushes against the
grasp along those directions. Nothing here runs a simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..dynamics.compiled import CompiledModel
from ..dynamics.kinematics import end_effector_poses, gjm, skew
from ..sim.result import SimulationResult
from .metrics import pose_errors

__all__ = [
    "WindowMetrics",
    "closure_basis",
    "inconsistent_norms",
    "window_metrics",
]


def grasp_map(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """``J_te`` (6m x 6): end-effector twists of a rigid target moving with twist ``V_t``.

    ``v_e = v_t + w_t x (p_e - p_t)``, ``w_e = w_t`` (twists ``[v; w]`` of the frames' origins,
    inertial axes; the target origin from arm 1's grasp).
    """
    ee = end_effector_poses(model, q)
    pt = (ee[0] @ model.grasps[0])[:3, 3]
    m = model.n_arms
    J = np.zeros((6 * m, 6))
    for a in range(m):
        J[6 * a : 6 * a + 6] = np.eye(6)
        J[6 * a : 6 * a + 3, 3:] = -skew(ee[a, :3, 3] - pt)
    return J


def closure_basis(model: CompiledModel, q: np.ndarray) -> np.ndarray:
    """Orthonormal basis (n x 6 (m - 1)) of the joint rates the closed chain cannot realise.

    The leading right singular vectors of ``C = (E - J_te J_te^+) J_g`` at configuration
    ``q`` (see the module docstring); ``B B^T`` is the projector onto the inconsistent part.
    """
    Jg = gjm(model, q)["Jg"]
    Jte = grasp_map(model, q)
    Q, _ = np.linalg.qr(Jte)
    C = Jg - Q @ (Q.T @ Jg)
    r = 6 * (model.n_arms - 1)
    _, _, Vt = np.linalg.svd(C)
    return np.asarray(Vt[:r].T)


def inconsistent_norms(
    model: CompiledModel, q_full: np.ndarray, vectors: np.ndarray, stride: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """Norm of the closure-inconsistent part of joint-space vectors, sample by sample.

    Parameters
    ----------
    model : CompiledModel
        The plant's model (with the target: the base reaction depends on the masses).
    q_full : ndarray, shape (K, 7 + n)
        Configurations ``[p_base, quat_base, theta]``.
    vectors : ndarray, shape (K, n) or (K, c, n)
        Joint-space vectors per sample (``c`` of them share one basis).
    stride : int
        Evaluate every ``stride``-th sample (the basis costs one GJM and one SVD).

    Returns
    -------
    index : ndarray, shape (K',)
        Sample indices evaluated.
    norms : ndarray, shape (K',) or (K', c)
        ``|B^T v|`` for each vector.
    """
    if stride < 1:
        raise ValueError(f"stride must be a positive integer; got {stride!r}")
    v = np.asarray(vectors, dtype=float)
    idx = np.arange(0, v.shape[0], stride)
    out = np.empty((idx.size, *v.shape[1:-1]))
    for i, k in enumerate(idx):
        B = closure_basis(model, q_full[k])
        out[i] = np.linalg.norm(v[k] @ B, axis=-1)
    return idx, out


@dataclass(frozen=True)
class WindowMetrics:
    """Per-window metrics of one run (windows ``[t0, t0 + width)``; the last may be short).

    Attributes
    ----------
    t0 : (W,) s
        Window starts.
    pose_rms : (W, 6)
        RMS of the Eq. 51 target pose error per axis x, y, z [m], rx, ry, rz [rad].
    force_rms : (W,)
        RMS over the window of the norm of the internal-force error ``f_Id - f_I`` [N, N m
        mixed, as Eq. 39 stacks them].
    s_rms, s_inconsistent_rms : (W,)
        RMS of ``|s|`` and of its closure-inconsistent part [rad/s] (NaN without ``s``).
    divergence_time : float or None
        Time of the last sample if the run stopped early, else None.
    """

    t0: np.ndarray
    pose_rms: np.ndarray
    force_rms: np.ndarray
    s_rms: np.ndarray
    s_inconsistent_rms: np.ndarray
    divergence_time: float | None


def _rms(x: np.ndarray, axis: int = 0) -> np.ndarray:
    return np.sqrt(np.mean(np.square(x), axis=axis))


def window_metrics(
    result: SimulationResult,
    model: CompiledModel,
    *,
    width: float = 10.0,
    stride: int = 10,
) -> WindowMetrics:
    """Metrics of ``result`` per ``width``-second window.

    Needs ``result.reference`` (``target_position``, ``target_quaternion``,
    ``internal_force``), see :func:`~spacecoop.experiments.runner.with_reference`; the
    inconsistent part of ``controller/s`` is evaluated every ``stride`` samples on ``model``.
    """
    if not (np.isfinite(width) and width > 0):
        raise ValueError(f"width must be a positive number of seconds; got {width!r}")
    K = result.n_samples
    t = result.t
    e = pose_errors(result)
    ef = np.asarray(result.reference["internal_force"]) - result.internal_force
    fe = np.linalg.norm(ef, axis=1)
    s = result.controller.get("s")
    if s is not None:
        q_full = np.concatenate([result.base_position, result.base_quaternion, result.q], axis=1)
        idx, sin = inconsistent_norms(model, q_full, s, stride)
        sn = np.linalg.norm(s[idx], axis=1)
    else:
        idx, sin, sn = np.zeros(0, int), np.zeros(0), np.zeros(0)
    starts = np.arange(0.0, t[-1] + 0.5 * (t[1] - t[0]) if K > 1 else 1e-12, width)
    pose, force, srms, sinc = [], [], [], []
    for a in starts:
        sel = (t >= a - 1e-12) & (t < a + width - 1e-12)
        pose.append(_rms(e[sel]))
        force.append(float(_rms(fe[sel])))
        ssel = (t[idx] >= a - 1e-12) & (t[idx] < a + width - 1e-12) if idx.size else idx
        srms.append(float(_rms(sn[ssel])) if np.any(ssel) else np.nan)
        sinc.append(float(_rms(sin[ssel])) if np.any(ssel) else np.nan)
    div = float(t[-1]) if result.status != "ok" else None
    return WindowMetrics(
        t0=starts, pose_rms=np.array(pose), force_rms=np.array(force), s_rms=np.array(srms),
        s_inconsistent_rms=np.array(sinc), divergence_time=div,
    )  # fmt: skip

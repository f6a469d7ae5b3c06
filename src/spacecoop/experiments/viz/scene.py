"""The 3-D scene of a saved run: geometry per frame, computed from ``result.h5`` alone.

Shared by the interactive viewer (:mod:`.viewer`) and the headless animation
(:mod:`.animate`). The plant system is found from the run configuration stored in the
result (``case.plant.system``: a preset name, or a system file resolved against the case
file); link and end-effector frames come from the kinematics
(:func:`~spacecoop.dynamics.link_poses`, Eq. 1-9 of the paper) at the stored base pose and
joint angles, the target frame is the stored one.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ...dynamics import compile_system, end_effector_poses, link_poses
from ...dynamics.kinematics import base_pose
from ...model.io import load_system
from ...model.presets import load_preset, preset_names
from ...model.system import Base, System, Target
from ...sim.result import SimulationResult
from ..analysis.metrics import pose_errors

__all__ = ["DEFAULT_FRAMES", "Scene", "body_box", "box_corners", "build_scene", "find_system"]

#: Frames a scene samples from a run by default: smooth enough to scrub 10 s, small enough
#: that a page with every frame stays a few MB.
DEFAULT_FRAMES = 200
_FloatArray = NDArray[np.float64]
#: Longest drawn force / moment arrow [m]; the stated scale is rounded to 1-2-5 from it.
ARROW_LENGTH_M = 0.3


def find_system(result: SimulationResult, system: str | os.PathLike[str] | None = None) -> System:
    """The plant system a result was simulated on.

    Parameters
    ----------
    result : SimulationResult
        Its ``config`` names the plant (``case.plant.system`` or ``plant.system``): a preset
        name, an absolute system file, or one relative to ``case.source``'s folder.
    system : path-like or str, optional
        A preset name or system file to use instead (e.g. when the file has moved).

    Raises
    ------
    ValueError
        If the configuration names no system, the file cannot be found, or the system's
        joints and arms do not match the result's.
    """
    cfg = result.config_dict()
    case = cfg.get("case", {}) if isinstance(cfg.get("case"), dict) else {}
    if system is None:
        named = case.get("plant", {}).get("system") or cfg.get("plant", {}).get("system")
        if not isinstance(named, str) or not named:
            raise ValueError(
                "the result's config names no plant system (expected case.plant.system or "
                "plant.system); pass the system (a preset name or a .toml file) explicitly"
            )
        candidates = [Path(named)]
        if not Path(named).is_absolute() and isinstance(case.get("source"), str):
            candidates.insert(0, Path(case["source"]).parent / named)
    else:
        named = str(system)
        candidates = [Path(named)]
    if named in preset_names():
        found = load_preset(named)
    else:
        path = next((p for p in candidates if p.is_file()), None)
        if path is None:
            tried = ", ".join(str(p) for p in candidates)
            raise ValueError(
                f"plant system {named!r} is neither a preset ({', '.join(preset_names())}) nor "
                f"a file (tried {tried}); pass the system file explicitly (--system FILE)"
            )
        found = load_system(path)
    n = sum(len(a.links) for a in found.arms)
    if (n, found.n_arms) != (result.n_joints, result.n_arms):
        raise ValueError(
            f"system {found.name!r} has {n} joints on {found.n_arms} arms but the result has "
            f"{result.n_joints} joints on {result.n_arms} arms"
        )
    return found


def body_box(body: Base | Target) -> tuple[_FloatArray, _FloatArray]:
    """Edge lengths (3,) [m] and orientation (3, 3) in the body frame of the drawn box.

    ``body.box`` if given (body-frame axes); otherwise the uniform solid box of the same
    mass and principal inertias, along the principal axes: for edges (a, b, c),
    ``I_1 = m (b^2 + c^2) / 12`` and cyclically, so ``a^2 = 6 (I_2 + I_3 - I_1) / m``.
    """
    if body.box is not None:
        return np.array(body.box, dtype=np.float64), np.eye(3)
    moments, axes = np.linalg.eigh(np.asarray(body.inertia, dtype=np.float64))
    total = moments.sum()
    # triangle inequality holds for a valid inertia; the floor keeps a flat body visible
    squares = np.maximum(6.0 * (total - 2.0 * moments) / body.mass, 1e-6 * total / body.mass)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1.0
    return np.sqrt(squares), axes


def box_corners(
    T: _FloatArray, centre: _FloatArray, size: _FloatArray, R: _FloatArray
) -> _FloatArray:
    """The 8 corners (8, 3) of a box of edges ``size`` along ``R``'s columns, centred at
    ``centre`` in the frame ``T`` (4x4, in the inertial frame). Corner ``i`` has the signs of
    bits 0, 1, 2 of ``i`` along x, y, z."""
    signs = np.array([[1.0 if i >> b & 1 else -1.0 for b in range(3)] for i in range(8)])
    local = centre + (signs * (0.5 * size)) @ R.T
    return local @ T[:3, :3].T + T[:3, 3]


def _nice(x: float) -> float:
    """The largest 1-2-5 number not above ``x`` (> 0)."""
    exp = math.floor(math.log10(x))
    for m in (5.0, 2.0, 1.0):
        if m * 10.0**exp <= x:
            return m * 10.0**exp
    return 10.0**exp


def arrow_scale(magnitudes: _FloatArray, length: float = ARROW_LENGTH_M) -> float:
    """Arrow length per unit [m per N or per N m]: a 1-2-5 number such that the largest
    magnitude draws at most ``length`` (1.0 if every magnitude is zero or non-finite)."""
    finite = magnitudes[np.isfinite(magnitudes)]
    peak = float(finite.max()) if finite.size else 0.0
    return _nice(length / peak) if peak > 0.0 else 1.0


@dataclasses.dataclass(frozen=True)
class Scene:
    """Geometry of a run at F frames (a subset of its K samples), inertial frame, m.

    Attributes
    ----------
    name : str
        Run name (``case.name`` of the config, else the folder name).
    status, message : str
        How the run ended (``message`` says where a diverged run stopped).
    index : ndarray of int, shape (F,)
        Sample of each frame; the last frame is the last stored sample.
    t : ndarray, shape (F,)
        Frame times [s].
    arms : ndarray, shape (F, m, p, 3)
        Per arm the drawn chain: mount origin, joint frame origins base to tip, end-effector
        origin (p = joints per arm + 2).
    base, target : ndarray, shape (F, 8, 3)
        Box corners (see :func:`box_corners`); ``target`` is NaN if the system has none.
    ee : ndarray, shape (F, m, 3)
        End-effector origins.
    force, moment : ndarray, shape (F, m, 3)
        The wrench each end effector applies to the target [N], [N m].
    force_scale, moment_scale : float
        Drawn arrow length per N [m/N] and per N m [m/(N m)].
    target_path, planned_path : ndarray, shape (K, 3)
        Actual target origin at every sample; planned one (NaN if the result has no
        ``reference/target_position``).
    sample_t : ndarray, shape (K,)
        Time of every sample [s].
    pose_error : ndarray, shape (K, 6) or None
        Eq. 51 target pose errors (x, y, z [m], rx, ry, rz [rad]), if the reference is stored.
    force_error : ndarray, shape (K, 6m) or None
        Internal-force error f_Id - f_I [N, N m], if ``reference/internal_force`` is stored.
    """

    name: str
    status: str
    message: str
    index: NDArray[np.int64]
    t: _FloatArray
    arms: _FloatArray
    base: _FloatArray
    target: _FloatArray
    ee: _FloatArray
    force: _FloatArray
    moment: _FloatArray
    force_scale: float
    moment_scale: float
    target_path: _FloatArray
    planned_path: _FloatArray
    sample_t: _FloatArray
    pose_error: _FloatArray | None
    force_error: _FloatArray | None

    @property
    def n_frames(self) -> int:
        """F."""
        return int(self.t.size)

    def bounds(self) -> tuple[_FloatArray, _FloatArray]:
        """Lower and upper corner (3,) of a cube holding every drawn point, with a margin."""
        pts = [
            self.arms.reshape(-1, 3),
            self.base.reshape(-1, 3),
            self.target_path,
            self.planned_path,
            self.target.reshape(-1, 3),
        ]
        allp = np.concatenate(pts)
        allp = allp[np.isfinite(allp).all(axis=1)]
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        centre, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max()) * 1.1 + 0.05
        return centre - half, centre + half


def frame_indices(n_samples: int, frames: int) -> NDArray[np.int64]:
    """``frames`` sample indices spread evenly over ``[0, n_samples)``, first and last
    included (all samples if there are fewer)."""
    if frames < 2:
        raise ValueError(f"frames must be at least 2; got {frames}")
    if n_samples <= frames:
        return np.arange(n_samples, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n_samples - 1, frames)).astype(np.int64))


def build_scene(
    result: SimulationResult,
    *,
    system: System | None = None,
    frames: int = DEFAULT_FRAMES,
    name: str | None = None,
    force_scale: float | None = None,
    moment_scale: float | None = None,
) -> Scene:
    """The scene of ``result`` at ``frames`` evenly spread samples.

    Parameters
    ----------
    result : SimulationResult
        A saved run (may be partial: a diverged run is drawn up to its last sample).
    system : System, optional
        Default :func:`find_system` of the result.
    frames : int, default :data:`DEFAULT_FRAMES`
    name : str, optional
        Default the config's ``case.name``.
    force_scale, moment_scale : float, optional
        Arrow length per N [m/N] and per N m; default :func:`arrow_scale` of the run's
        largest end-effector force / moment.

    Raises
    ------
    ValueError
        If the result has no samples, or see :func:`find_system`.
    """
    if result.n_samples == 0:
        raise ValueError("the result has no samples to draw")
    system = find_system(result) if system is None else system
    model = compile_system(system, target=False)
    idx = frame_indices(result.n_samples, frames)
    F, m = idx.size, result.n_arms
    per_arm = [len(a.links) for a in system.arms]
    p = max(per_arm) + 2
    arms = np.full((F, m, p, 3), np.nan)
    base = np.empty((F, 8, 3))
    target = np.full((F, 8, 3), np.nan)
    ee = np.empty((F, m, 3))
    b_size, b_rot = body_box(system.base)
    t_box = body_box(system.target) if system.target is not None else None
    for f, k in enumerate(idx):
        q = np.concatenate([result.base_position[k], result.base_quaternion[k], result.q[k]])
        T_b = base_pose(q)
        links = link_poses(model, q)
        ees = end_effector_poses(model, q)
        start = 0
        for a, arm in enumerate(system.arms):
            n_a = per_arm[a]
            arms[f, a, 0] = (T_b @ arm.mount)[:3, 3]
            arms[f, a, 1 : n_a + 1] = links[start : start + n_a, :3, 3]
            arms[f, a, n_a + 1] = ees[a, :3, 3]
            arms[f, a, n_a + 2 :] = ees[a, :3, 3]  # shorter arms repeat their tip
            start += n_a
        ee[f] = ees[:, :3, 3]
        base[f] = box_corners(T_b, np.asarray(system.base.com), b_size, b_rot)
        if t_box is not None and system.target is not None:
            # base_pose reads a free-body pose [p; quat]: the target's is one too
            T_t = base_pose(
                np.concatenate([result.target_position[k], result.target_quaternion[k]])
            )
            target[f] = box_corners(T_t, np.asarray(system.target.com), *t_box)
    wrench = result.ee_wrench
    f_scale = force_scale or arrow_scale(np.linalg.norm(wrench[:, :, :3], axis=2).ravel())
    n_scale = moment_scale or arrow_scale(np.linalg.norm(wrench[:, :, 3:], axis=2).ravel())
    has_pose = {"target_position", "target_quaternion"} <= result.reference.keys()
    planned = result.reference.get("target_position")
    f_Id = result.reference.get("internal_force")
    cfg = result.config_dict()
    case = cfg.get("case") if isinstance(cfg.get("case"), dict) else {}
    return Scene(
        name=name or str((case or {}).get("name", "run")),
        status=result.status,
        message=result.message,
        index=idx,
        t=result.t[idx],
        arms=arms,
        base=base,
        target=target,
        ee=ee,
        force=wrench[idx, :, :3].copy(),
        moment=wrench[idx, :, 3:].copy(),
        force_scale=f_scale,
        moment_scale=n_scale,
        target_path=result.target_position.copy(),
        planned_path=np.full((result.n_samples, 3), np.nan)
        if planned is None
        else np.asarray(planned, dtype=np.float64).copy(),
        sample_t=result.t.copy(),
        pose_error=pose_errors(result) if has_pose else None,
        force_error=None if f_Id is None else np.asarray(f_Id) - result.internal_force,
    )


def arrow_segments(
    origins: _FloatArray, vectors: _FloatArray, scale: float, head: float = 0.25
) -> _FloatArray:
    """Polyline points (with NaN breaks) drawing one arrow per row: shaft from ``origins``
    (N, 3) along ``vectors * scale`` and a two-stroke head of ``head`` times the length."""
    out = []
    for o, v in zip(origins, vectors * scale, strict=True):
        length = float(np.linalg.norm(v))
        if not np.isfinite(length) or length < 1e-9:
            continue
        d = v / length
        side = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
        side /= np.linalg.norm(side)
        tip = o + v
        back = tip - head * length * d
        w = 0.5 * head * length * side
        out += [o, tip, [np.nan] * 3, back + w, tip, back - w, [np.nan] * 3]
    return np.array(out, dtype=np.float64).reshape(-1, 3)

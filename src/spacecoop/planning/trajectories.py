"""Target trajectories as data: a kind code and a flat parameter array, evaluated in compiled
code by the planner (and sampled here for the metrics).

Kinds (``KIND_*``) and their parameters, all relative to the target's start pose:

``helix``
    The spiral of Eq. 50, ``d(t) = [A sin(w t), c t, A (cos(w t) - 1)]`` (x, y, z), constant
    attitude; ``rate`` c = 0 gives the closed circle of radius A in the x-z plane.
``figure_eight``
    ``d(t) = [A sin(w t), (A / 2) sin(2 w t), 0]``: a lemniscate of Gerono in the x-y plane,
    period 2 pi / w, constant attitude. (Not in the helix's x-z plane: the paper's start
    configuration is within about 4 cm of the top of the workspace, so a curve rising by A / 2
    = 5 cm is singular at once.)
``point_to_point``
    Rest to rest in ``T`` seconds: ``d(t) = sigma(t) d_1`` and attitude ``Exp(sigma(t) r) R_0``
    with the quintic time law ``sigma = 10 u^3 - 15 u^4 + 6 u^5``, ``u = min(t / T, 1)``
    (zero velocity and acceleration at both ends); then holds the end pose.
``hold``
    The start pose, for ever.

Frames: ``inertial`` (the paper's reading: the target moves along the curve in the inertial
frame, whatever the free base does) or ``base`` (the curve is drawn in the base frame: the
desired target pose is ``T_base(t) T_rel(t)``, so the arms' motion is periodic with the curve
however the base turns). In the base frame the planner solves ``J_m theta_dot = J_te V_rel``
(arm Jacobians with the base held, Eq. 8 without its ``J_o`` term) instead of the GJM
equation: the joint motion depends on the relative pose only.

The packed array (length :data:`PACKED`): ``[kind, frame, p_0..p_7, p_rel0 (3), R_rel0 (9)]``,
``p_rel0, R_rel0`` the target's start pose in the base frame (used by the base frame); the
offsets are the ``TP_*`` constants, the parameters of a kind ``p_0, p_1, ...`` in the order
listed above (point to point: ``d_1`` (3), ``r`` (3), ``T``: offsets ``P2P_*``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from .._jit import kernel
from ..dynamics.kernels import quat_to_rot
from ..dynamics.layout import base_quaternion

KIND_HELIX, KIND_FIGURE_EIGHT, KIND_POINT_TO_POINT, KIND_HOLD = 0, 1, 2, 3
FRAME_INERTIAL, FRAME_BASE = 0, 1
FRAMES = {"inertial": FRAME_INERTIAL, "base": FRAME_BASE}
#: Offsets in a packed trajectory: kind, frame, the kind's (up to 8) parameters, the relative
#: start position (3) and attitude (9, row-major); its length.
TP_KIND, TP_FRAME, TP_PARAMS, TP_P_REL, TP_R_REL, PACKED = 0, 1, 2, 10, 13, 22
#: Offsets of point to point's parameters after TP_PARAMS: displacement, rotation, duration.
P2P_DISPLACEMENT, P2P_ROTATION, P2P_DURATION = 0, 3, 6


def _finite(owner: str, name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)):
        raise ValueError(f"{owner}.{name} must be a finite number; got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} must be finite; got {value!r}")
    return float(value)


def check_frame(owner: str, frame: str) -> None:
    """ValueError naming ``owner.frame`` unless ``frame`` is one of :data:`FRAMES`."""
    if frame not in FRAMES:
        allowed = ", ".join(map(repr, FRAMES))
        raise ValueError(f"{owner}.frame must be one of {allowed}; got {frame!r}")


class Trajectory(Protocol):
    """What the planner needs of a trajectory: its frame and packed parameters (hashable:
    planned references are cached per trajectory)."""

    @property
    def frame(self) -> str:
        """ "inertial" or "base"."""
        ...

    def __hash__(self) -> int: ...

    def pack(self, p_rel0: np.ndarray, R_rel0: np.ndarray) -> np.ndarray:
        """The packed array (see the module docstring)."""
        ...


def _pack(kind: int, frame: str, params: list[float], p_rel0: np.ndarray, R_rel0: np.ndarray):
    out = np.zeros(PACKED)
    out[TP_KIND] = kind
    out[TP_FRAME] = FRAMES[frame]
    out[TP_PARAMS : TP_PARAMS + len(params)] = params
    out[TP_P_REL:TP_R_REL] = np.asarray(p_rel0, dtype=float).reshape(3)
    out[TP_R_REL:PACKED] = np.asarray(R_rel0, dtype=float).reshape(9)
    return out


@dataclass(frozen=True)
class FigureEight:
    """Lemniscate ``[A sin(w t), (A / 2) sin(2 w t), 0]`` in the x-y plane, constant attitude.

    Parameters
    ----------
    amplitude : float
        Half-width A [m] (the height is A / 2).
    omega : float
        w [rad/s]; period 2 pi / w.
    frame : {"inertial", "base"}
    """

    amplitude: float = 0.1
    omega: float = 1.0
    frame: str = "inertial"

    def __post_init__(self) -> None:
        _finite("FigureEight", "amplitude", self.amplitude)
        _finite("FigureEight", "omega", self.omega)
        check_frame("FigureEight", self.frame)

    def pack(self, p_rel0: np.ndarray, R_rel0: np.ndarray) -> np.ndarray:
        return _pack(KIND_FIGURE_EIGHT, self.frame, [self.amplitude, self.omega], p_rel0, R_rel0)


@dataclass(frozen=True)
class PointToPoint:
    """Rest-to-rest move by ``displacement`` and ``rotation`` in ``duration`` seconds (quintic).

    Parameters
    ----------
    displacement : (3,) m
        End position minus start position (in the trajectory's frame).
    rotation : (3,) rad
        Rotation vector of the end attitude relative to the start (axis * angle, in the
        trajectory's frame, applied on the left: ``R_end = Exp(rotation) R_0``).
    duration : float
        Move time T [s] (> 0); the pose is held after it.
    frame : {"inertial", "base"}
    """

    displacement: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    duration: float = 5.0
    frame: str = "inertial"

    def __post_init__(self) -> None:
        for name in ("displacement", "rotation"):
            v = getattr(self, name)
            if not isinstance(v, (list, tuple, np.ndarray)) or len(v) != 3:
                raise ValueError(f"PointToPoint.{name} must be 3 finite numbers; got {v!r}")
            object.__setattr__(self, name, tuple(_finite("PointToPoint", name, x) for x in v))
        d = _finite("PointToPoint", "duration", self.duration)
        if d <= 0:
            raise ValueError(f"PointToPoint.duration must be > 0 s; got {self.duration!r}")
        check_frame("PointToPoint", self.frame)

    def pack(self, p_rel0: np.ndarray, R_rel0: np.ndarray) -> np.ndarray:
        par = [*self.displacement, *self.rotation, self.duration]
        return _pack(KIND_POINT_TO_POINT, self.frame, par, p_rel0, R_rel0)


@dataclass(frozen=True)
class Hold:
    """Hold the start pose (frame "base": hold it relative to the base)."""

    frame: str = "inertial"

    def __post_init__(self) -> None:
        check_frame("Hold", self.frame)

    def pack(self, p_rel0: np.ndarray, R_rel0: np.ndarray) -> np.ndarray:
        return _pack(KIND_HOLD, self.frame, [], p_rel0, R_rel0)


def describe(trajectory: Trajectory) -> str:
    """One-line description, e.g. ``PaperHelix(amplitude=0.1, omega=2.0, ...)``."""
    return repr(trajectory)


def local_pose(trajectory: Trajectory, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Displacement [m] and rotation vector [rad] from the start pose at time ``t``, in the
    trajectory's frame."""
    hp = trajectory.pack(np.zeros(3), np.eye(3))
    d, dd, ddd, phi, w = (np.zeros(3) for _ in range(5))
    local_motion(hp, float(t), d, dd, ddd, phi, w)
    return d, phi


# ----------------------------------------------------------------------------- compiled


@kernel
def _exp_times(rx, ry, rz, R, out):
    """``out = Exp([r]x) R`` (Rodrigues); ``out = R`` exactly when r = 0."""
    th = math.sqrt(rx * rx + ry * ry + rz * rz)
    if th == 0.0:
        for i in range(3):
            for j in range(3):
                out[i, j] = R[i, j]
        return
    kx, ky, kz = rx / th, ry / th, rz / th
    c, s = math.cos(th), math.sin(th)
    v = 1.0 - c
    E = np.empty((3, 3))
    E[0, 0] = c + kx * kx * v
    E[0, 1] = kx * ky * v - kz * s
    E[0, 2] = kx * kz * v + ky * s
    E[1, 0] = ky * kx * v + kz * s
    E[1, 1] = c + ky * ky * v
    E[1, 2] = ky * kz * v - kx * s
    E[2, 0] = kz * kx * v - ky * s
    E[2, 1] = kz * ky * v + kx * s
    E[2, 2] = c + kz * kz * v
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(3):
                acc += E[i, k] * R[k, j]
            out[i, j] = acc


@kernel
def local_motion(hp, t, d, dd, ddd, phi, w):
    """Displacement ``d``, its rate ``dd`` and acceleration ``ddd``, the rotation vector
    ``phi`` of the attitude change and the angular velocity ``w`` at time ``t``, in the
    trajectory's own frame (see the module docstring)."""
    kind = int(hp[TP_KIND])
    par = hp[TP_PARAMS:TP_P_REL]
    for i in range(3):
        d[i] = dd[i] = ddd[i] = phi[i] = w[i] = 0.0
    if kind == KIND_HELIX:
        A, om, c = par[0], par[1], par[2]
        # same operations, in the same order, as the planner's original helix (bit for bit)
        d[0] = A * math.sin(om * t)
        d[1] = c * t
        d[2] = A * (math.cos(om * t) - 1.0)
        dd[0] = A * om * math.cos(om * t)
        dd[1] = c
        dd[2] = -A * om * math.sin(om * t)
        ddd[0] = -A * om * om * math.sin(om * t)
        ddd[2] = -A * om * om * math.cos(om * t)
    elif kind == KIND_FIGURE_EIGHT:
        A, om = par[0], par[1]
        d[0] = A * math.sin(om * t)
        d[1] = 0.5 * A * math.sin(2.0 * om * t)
        dd[0] = A * om * math.cos(om * t)
        dd[1] = A * om * math.cos(2.0 * om * t)
        ddd[0] = -A * om * om * math.sin(om * t)
        ddd[1] = -2.0 * A * om * om * math.sin(2.0 * om * t)
    elif kind == KIND_POINT_TO_POINT:
        T = par[P2P_DURATION]
        u = min(max(t / T, 0.0), 1.0)
        sg = u * u * u * (10.0 + u * (-15.0 + 6.0 * u))
        sd = 0.0
        sdd = 0.0
        if 0.0 < t / T < 1.0:
            sd = 30.0 * u * u * (1.0 - u) * (1.0 - u) / T
            sdd = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T)
        for i in range(3):
            d[i] = sg * par[P2P_DISPLACEMENT + i]
            dd[i] = sd * par[P2P_DISPLACEMENT + i]
            ddd[i] = sdd * par[P2P_DISPLACEMENT + i]
            phi[i] = sg * par[P2P_ROTATION + i]
            w[i] = sd * par[P2P_ROTATION + i]


@kernel
def desired_pose(hp, t, q, p0, R0, pd, Rd, vd, wd):
    """Desired target pose ``(pd, Rd)`` at time ``t`` and the feedforward twist ``(vd, wd)``
    of the target relative to what the planner's equation holds fixed: the inertial frame
    (``frame`` inertial: ``p0, R0`` the start pose) or the base at configuration ``q``
    (``frame`` base: the twist is the motion relative to the base, inertial axes)."""
    d = np.empty(3)
    dd = np.empty(3)
    ddd = np.empty(3)
    phi = np.empty(3)
    w = np.empty(3)
    local_motion(hp, t, d, dd, ddd, phi, w)
    if int(hp[TP_FRAME]) == FRAME_INERTIAL:
        for i in range(3):
            pd[i] = p0[i] + d[i]
            vd[i] = dd[i]
            wd[i] = w[i]
        _exp_times(phi[0], phi[1], phi[2], R0, Rd)
        return
    Rb = np.empty((1, 3, 3))
    quat_to_rot(*base_quaternion(q), Rb[0])
    Rr = np.empty((3, 3))
    _exp_times(phi[0], phi[1], phi[2], hp[TP_R_REL:PACKED].reshape((3, 3)), Rr)
    for i in range(3):
        acc = q[i]
        av = 0.0
        aw = 0.0
        for k in range(3):
            acc += Rb[0, i, k] * (hp[TP_P_REL + k] + d[k])
            av += Rb[0, i, k] * dd[k]
            aw += Rb[0, i, k] * w[k]
        pd[i] = acc
        vd[i] = av
        wd[i] = aw
        for j in range(3):
            a2 = 0.0
            for k in range(3):
                a2 += Rb[0, i, k] * Rr[k, j]
            Rd[i, j] = a2


@kernel
def base_held_jacobian(Jg, Jbm, row, pe, pb):
    """Rows ``row .. row + 5`` of ``J_g`` turned into the arm Jacobian with the base held,
    ``J_m = J_g - J_o J_bm`` (Eq. 8-9; ``J_o V_b = [v_b + w_b x (p_e - p_b); w_b]``)."""
    n = Jg.shape[1]
    rx, ry, rz = pe[0] - pb[0], pe[1] - pb[1], pe[2] - pb[2]
    for j in range(n):
        wx, wy, wz = Jbm[3, j], Jbm[4, j], Jbm[5, j]
        Jg[row, j] -= Jbm[0, j] + (wy * rz - wz * ry)
        Jg[row + 1, j] -= Jbm[1, j] + (wz * rx - wx * rz)
        Jg[row + 2, j] -= Jbm[2, j] + (wx * ry - wy * rx)
        Jg[row + 3, j] -= wx
        Jg[row + 4, j] -= wy
        Jg[row + 5, j] -= wz


@kernel
def sample(hp, t, Q, p0, R0, P, R, V, W, A):
    """Desired target pose, feedforward twist and local acceleration at the times ``t``
    (base poses from the planned configurations ``Q``): P (K, 3), R (K, 3, 3), V, W, A (K, 3).
    ``A`` is the curve's acceleration (frame "base": relative to the base, inertial axes)."""
    d = np.empty(3)
    dd = np.empty(3)
    ddd = np.empty(3)
    phi = np.empty(3)
    w = np.empty(3)
    Rb = np.empty((1, 3, 3))
    for k in range(t.shape[0]):
        desired_pose(hp, t[k], Q[k], p0, R0, P[k], R[k], V[k], W[k])
        local_motion(hp, t[k], d, dd, ddd, phi, w)
        if int(hp[TP_FRAME]) == FRAME_INERTIAL:
            for i in range(3):
                A[k, i] = ddd[i]
        else:
            quat_to_rot(*base_quaternion(Q[k]), Rb[0])
            for i in range(3):
                acc = 0.0
                for j in range(3):
                    acc += Rb[0, i, j] * ddd[j]
                A[k, i] = acc

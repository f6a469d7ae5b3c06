"""Rotation helpers of the kernels: quaternion <-> matrix, and the small-angle rotation error.

Quaternions are scalar first ``(w, x, y, z)``. :func:`quat_to_rot` and :func:`rot_to_quat` are
compiled functions of their own (``@borrowing``); :func:`rotation_error` is compiled into each
caller (numba IR inlining), so that it takes its caller's floating-point options: the plant's
loop-closure error fuses multiply-adds (``contract``), the planner's pose correction does not,
and each keeps the arithmetic it had when both were written out in place.
"""

from __future__ import annotations

import math

from .._jit import borrowing, inlined
from .layout import Q_QUAT, base_quaternion


@borrowing
def quat_to_rot(qw, qx, qy, qz, R):
    """Rotation matrix of the quaternion (w, x, y, z), normalised on the fly, into ``R``."""
    s = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    R[0, 0] = 1.0 - s * (qy * qy + qz * qz)
    R[0, 1] = s * (qx * qy - qw * qz)
    R[0, 2] = s * (qx * qz + qw * qy)
    R[1, 0] = s * (qx * qy + qw * qz)
    R[1, 1] = 1.0 - s * (qx * qx + qz * qz)
    R[1, 2] = s * (qy * qz - qw * qx)
    R[2, 0] = s * (qx * qz - qw * qy)
    R[2, 1] = s * (qy * qz + qw * qx)
    R[2, 2] = 1.0 - s * (qx * qx + qy * qy)


@borrowing
def rot_to_quat(R, out):
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method), w >= 0."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x, y, z = (
            0.25 * s,
            (R[2, 1] - R[1, 2]) / s,
            (R[0, 2] - R[2, 0]) / s,
            (R[1, 0] - R[0, 1]) / s,
        )
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (
            (R[2, 1] - R[1, 2]) / s,
            0.25 * s,
            (R[0, 1] + R[1, 0]) / s,
            (R[0, 2] + R[2, 0]) / s,
        )
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (
            (R[0, 2] - R[2, 0]) / s,
            (R[0, 1] + R[1, 0]) / s,
            0.25 * s,
            (R[1, 2] + R[2, 1]) / s,
        )
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (
            (R[1, 0] - R[0, 1]) / s,
            (R[0, 2] + R[2, 0]) / s,
            (R[1, 2] + R[2, 1]) / s,
            0.25 * s,
        )
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    out[0], out[1], out[2], out[3] = w, x, y, z


@inlined
def rotation_error(A, B):
    """Small-angle rotation vector of ``A B^T``: the vee of its skew part,
    ``0.5 (r21 - r12, r02 - r20, r10 - r01)`` with ``r = A B^T`` (exact to first order in the
    angle; zero iff ``A B^T`` is symmetric). Used for the loop-closure error (Eq. 14-16's
    Baumgarte term) and the planner's end-effector pose correction (Eq. 8-9)."""
    r01 = r02 = r10 = r12 = r20 = r21 = 0.0
    for i in range(3):
        for j in range(3):
            if i == j:
                continue
            acc = 0.0
            for c in range(3):
                acc += A[i, c] * B[j, c]
            if i == 0 and j == 1:
                r01 = acc
            elif i == 0 and j == 2:
                r02 = acc
            elif i == 1 and j == 0:
                r10 = acc
            elif i == 1 and j == 2:
                r12 = acc
            elif i == 2 and j == 0:
                r20 = acc
            else:
                r21 = acc
    return 0.5 * (r21 - r12), 0.5 * (r02 - r20), 0.5 * (r10 - r01)


@inlined
def normalise_base_quaternion(x):
    """Divide the base quaternion of the configuration or state ``x`` by its norm, in place
    (after an integration step, which does not preserve it); the caller's arithmetic."""
    qw, qx, qy, qz = base_quaternion(x)
    nrm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    for i in range(Q_QUAT, Q_QUAT + 4):
        x[i] /= nrm

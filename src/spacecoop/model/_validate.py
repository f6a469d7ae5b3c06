"""Validation helpers shared by the model records (private).

Each helper takes the ``owner`` being built (e.g. ``"Link"`` or ``"Arm 'left'"``) and the
field ``name``, and raises :class:`ValidationError` naming the field, the expected form and
the value given.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["ValidationError"]

_SYM_RTOL = 1e-9  # asymmetry allowed in an inertia tensor, relative to its Frobenius norm
_TRIANGLE_RTOL = 1e-9  # slack in the triangle inequality, relative to the trace
_ROT_TOL = 1e-9  # orthonormality and determinant tolerance of rotation blocks


class ValidationError(ValueError):
    """Invalid model data.

    Parameters
    ----------
    owner : str
        What was being built, e.g. ``"Link"`` or ``"Arm 'left'"``.
    detail : str
        What is wrong, naming the field, the expected form and the value given.
    """

    def __init__(self, owner: str, detail: str) -> None:
        super().__init__(f"{owner}: {detail}")
        self.owner = owner
        self.detail = detail


# Public home and name of the class are spacecoop.model.system / spacecoop.model.
ValidationError.__module__ = "spacecoop.model.system"


def _fmt(value: Any) -> str:
    """Short text form of a value for error messages."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return repr(value)
    if arr.ndim == 0:
        return repr(float(arr))
    return np.array2string(arr, precision=6, separator=", ", threshold=32)


def _fmt_tuple(values: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in values) + ")"


def _scalar(owner: str, name: str, value: Any) -> float:
    if isinstance(value, bool):
        raise ValidationError(owner, f"{name} must be a real number; got {value!r}")
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValidationError(owner, f"{name} must be a real number; got {value!r}") from None
    if not math.isfinite(x):
        raise ValidationError(owner, f"{name} must be finite; got {x!r}")
    return x + 0.0  # -0.0 -> 0.0


def _array(owner: str, name: str, value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """Validated float64 read-only copy of ``value`` with the given shape."""
    try:
        arr = np.array(value, dtype=np.float64)  # always a copy
    except (TypeError, ValueError):
        raise ValidationError(owner, f"{name} must be {what}; got {value!r}") from None
    if arr.shape != shape:
        raise ValidationError(owner, f"{name} must be {what}; got shape {arr.shape}: {_fmt(arr)}")
    if not np.all(np.isfinite(arr)):
        raise ValidationError(owner, f"{name} must be finite; got {_fmt(arr)}")
    arr = arr + 0.0  # -0.0 -> 0.0; a fresh array
    arr.setflags(write=False)
    return arr


def _positive(owner: str, name: str, value: Any) -> float:
    x = _scalar(owner, name, value)
    if x <= 0.0:
        raise ValidationError(owner, f"{name} must be > 0 kg; got {x!r}")
    return x


def _inertia(owner: str, name: str, value: Any) -> np.ndarray:
    """Validated inertia tensor: symmetric, positive definite, physically realisable."""
    inertia = _array(owner, name, value, (3, 3), "a (3, 3) array in kg m^2")
    scale = float(np.linalg.norm(inertia))
    asym = float(np.linalg.norm(inertia - inertia.T))
    if asym > _SYM_RTOL * scale:
        raise ValidationError(
            owner,
            f"{name} must be symmetric (|I - I^T| <= {_SYM_RTOL:g} |I|); "
            f"got |I - I^T| / |I| = {asym / scale:.3g}: {_fmt(inertia)}",
        )
    eig = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
    if eig[0] <= 0.0:
        raise ValidationError(
            owner, f"{name} must be positive definite; eigenvalues {_fmt_tuple(eig)}"
        )
    if eig[2] > eig[0] + eig[1] + _TRIANGLE_RTOL * float(eig.sum()):
        raise ValidationError(
            owner,
            f"{name} must satisfy the triangle inequality of principal moments "
            f"(each <= sum of the other two); eigenvalues {_fmt_tuple(eig)}",
        )
    return inertia


def _transform(owner: str, name: str, value: Any) -> np.ndarray:
    """Validated (4, 4) rigid homogeneous transform."""
    what = "a (4, 4) rigid transform"
    mat = _array(owner, name, value, (4, 4), what)
    if not np.array_equal(mat[3], [0.0, 0.0, 0.0, 1.0]):
        raise ValidationError(
            owner, f"{name} must be {what} with last row [0, 0, 0, 1]; got {_fmt(mat[3])}"
        )
    _check_rotation(owner, f"{name} rotation block", mat[:3, :3])
    return mat


def _check_rotation(owner: str, name: str, rot: np.ndarray) -> None:
    err = float(np.max(np.abs(rot.T @ rot - np.eye(3))))
    if err > _ROT_TOL:
        raise ValidationError(
            owner,
            f"{name} must be orthonormal (max |R^T R - I| <= {_ROT_TOL:g}); "
            f"got max error {err:.3g}: {_fmt(rot)}",
        )
    det = float(np.linalg.det(rot))
    if abs(det - 1.0) > _ROT_TOL:
        raise ValidationError(owner, f"{name} must have det +1 (proper rotation); got {det:.6g}")


def _name(owner: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise ValidationError(owner, f"name must be a non-empty string; got {value!r}")
    return value

"""Validation of gains: the one place a gain from a case file or a constructor is checked."""

from __future__ import annotations

from typing import Any

import numpy as np


def per_joint(value: Any, n: int, name: str, *, positive: bool = True) -> np.ndarray:
    """A gain as an (n,) array from a scalar or a sequence, validated.

    Raises
    ------
    ValueError
        Naming the gain, if it has the wrong length, is not finite, or is not > 0
        (``positive``) / >= 0.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} must be a number or a list of {n} numbers; got {value!r}"
        ) from None
    if arr.ndim > 1 or (arr.ndim == 1 and arr.size != n):
        raise ValueError(f"{name} must be a number or a list of {n} numbers; got {value!r}")
    arr = np.broadcast_to(arr, (n,)).astype(float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite; got {arr.tolist()}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"{name} must be > 0 on every joint; got {arr.tolist()}")
    if not positive and np.any(arr < 0):
        raise ValueError(f"{name} must be >= 0 on every joint; got {arr.tolist()}")
    return arr


def positive_scalar(value: Any, name: str) -> float:
    """A finite positive float, or a ValueError naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number; got {value!r}") from None
    if not (np.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive number; got {value!r}")
    return v

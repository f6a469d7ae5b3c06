"""Validation of gains and packing of the TDE-family laws for the compiled loop."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import kernels as K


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


def pack(
    *,
    n: int,
    m: int,
    family: int,
    switching: int = K.SW_NONE,
    phi: float = 1.0,
    delay: int = 1,
    estimator: int = 0,
    pi_mode: int = K.PI_OFF,
    hbar: np.ndarray | None = None,
    k1: np.ndarray | None = None,
    k2: np.ndarray | None = None,
    g: np.ndarray | None = None,
    lambda1: np.ndarray | None = None,
    lambda2: np.ndarray | None = None,
    tau_max: np.ndarray | None = None,
    centres: np.ndarray | None = None,
    sigma: float = 1.0,
    kp_f: np.ndarray | None = None,
    ki_f: np.ndarray | None = None,
    f_d: np.ndarray | None = None,
    r0: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Parameters ``cp`` and initial state ``cs`` of the packed family (see :mod:`.kernels`)."""
    zn = np.zeros(n)
    c = np.zeros(1) if centres is None else np.asarray(centres, dtype=float)
    p = c.size
    nm = 6 * m
    head = np.zeros(K.HEADER)
    head[:11] = [n, switching, phi, delay, estimator, pi_mode, p, sigma, m,
                 0.0 if tau_max is None else 1.0, family]  # fmt: skip
    blocks = [head]
    for arr in (hbar, k1, k2, g, lambda1, lambda2, tau_max):
        blocks.append(zn if arr is None else np.asarray(arr, dtype=float))
    blocks.append(c)
    for arr in (kp_f, ki_f, f_d):
        blocks.append(np.zeros(nm) if arr is None else np.asarray(arr, dtype=float))
    cp = np.concatenate(blocks)
    cs = np.zeros(K.state_size(n, p, m, delay))
    o_r = 4 * n
    cs[o_r : o_r + n * p] = r0
    return cp, cs

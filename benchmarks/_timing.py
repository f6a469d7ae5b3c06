"""Timing helper shared by the benchmarks (run as scripts from this folder)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np


def per_call(
    loop: Callable[..., Any],
    *args: Any,
    target_s: float = 0.05,
    repeats: int = 5,
    start: int = 10,
) -> float:
    """Best-of-``repeats`` seconds per iteration of ``loop(count, *args)``, with ``count``
    grown from ``start`` until one timing lasts about ``target_s`` (the first call compiles
    and warms)."""
    loop(start, *args)
    count = start
    while True:
        t0 = time.perf_counter()
        loop(count, *args)
        dt = time.perf_counter() - t0
        if dt > 0.2 * target_s:
            break
        count *= 10
    count = max(start, int(count * target_s / dt))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        loop(count, *args)
        best = min(best, (time.perf_counter() - t0) / count)
    return float(best)

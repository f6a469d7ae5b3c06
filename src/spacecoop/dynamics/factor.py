"""Sparse ``L^T L`` factorisation of the tree's mass matrix and its triangular solves.

Featherstone's sparse factorisation (R. Featherstone, "Efficient factorization of the
joint-space inertia matrix for branched kinematic trees", IJRR 24(6), 2005): in the
factor ``M = L^T L`` of a tree's joint-space inertia matrix, row ``i`` of ``L`` is nonzero
only at ``i``'s ancestors, so the factorisation and the solves touch no fill-in.

Here the tree has a fixed shape: a base chain of six coordinates (``nu_b``, see
:mod:`.kernels`) carrying one serial chain per arm. The ancestors of an arm coordinate are
therefore the earlier coordinates of its own arm -- a contiguous range, see
:func:`chain_start` -- plus all six base ones, and the kernels loop over contiguous ranges
instead of chasing parent pointers. Numba ``nopython`` code on the packed model ``mi`` (see
:mod:`.layout`); nothing allocates.
"""

from __future__ import annotations

import math

from .._jit import borrowing
from .layout import MI_NA, arm_end, arm_first, parent


@borrowing
def dof_parent(mi, d):
    """Parent of generalized coordinate ``d`` in the tree (-1 for the first base DOF)."""
    if d < 6:
        return d - 1
    par = parent(mi, d - 6)
    return 5 if par == 0 else 5 + par


@borrowing
def chain_start(mi, d):
    """First generalized coordinate of the chain holding ``d``.

    The tree is a base chain (coordinates 0-5) carrying one serial chain per arm, so the
    ancestors of ``d`` are the contiguous range ``[chain_start(d), d)`` plus, for an arm
    coordinate, all six base coordinates. Loops over contiguous ranges replace the
    parent-pointer chase of the general algorithm (dependent loads, no vectorisation).
    """
    if d < 6:
        return 0
    k = d - 6
    for a in range(mi[MI_NA]):
        if arm_first(mi, a) <= k < arm_end(mi, a):
            return 6 + arm_first(mi, a)
    return 6


@borrowing
def ltl(mi, M):
    """In-place sparse factorisation ``M = L^T L`` exploiting the tree (Featherstone 2005).

    Only entries of ancestors are touched (see :func:`chain_start`). Returns False if the
    matrix is not positive definite.

    Dot-product (left-looking) form, rows from the last coordinate up: ``L[i, j]`` is
    ``(M[i, j] - sum_k L[k, i] L[k, j]) / L[i, i]`` over the descendants ``k`` of ``i``,
    summed in decreasing ``k`` -- the order in which the right-looking rank-1 updates
    subtract them, so the result is bit-identical to that form. A row's six base entries
    accumulate in registers (one load of ``L[k, i]`` for six products, no stores in the
    ``k`` loop). Indices are clamped non-negative so numba drops its wraparound checks.
    """
    n = M.shape[0]
    na = mi[MI_NA]
    for arm in range(na - 1, -1, -1):
        c = max(6 + arm_first(mi, arm), 6)
        e = max(6 + arm_end(mi, arm), c)
        for i in range(e - 1, c - 1, -1):
            i = max(i, 0)
            row = M[i]
            d = row[i]
            # deliberately unrolled over the six base columns (registers), as in the base
            # chain's loop below: `duplicates` pairs the two, by design
            b0, b1, b2, b3, b4, b5 = row[0], row[1], row[2], row[3], row[4], row[5]
            for k in range(e - 1, i, -1):
                rk = M[max(k, 0)]
                lki = rk[i]
                d -= lki * lki
                b0 -= lki * rk[0]
                b1 -= lki * rk[1]
                b2 -= lki * rk[2]
                b3 -= lki * rk[3]
                b4 -= lki * rk[4]
                b5 -= lki * rk[5]
            if not d > 0.0:
                return False
            a = math.sqrt(d)
            row[i] = a
            for j in range(c, i):
                acc = row[j]
                for k in range(e - 1, i, -1):
                    k = max(k, 0)
                    acc -= M[k, i] * M[k, j]
                row[j] = acc / a
            row[0] = b0 / a
            row[1] = b1 / a
            row[2] = b2 / a
            row[3] = b3 / a
            row[4] = b4 / a
            row[5] = b5 / a
    # the base chain: every arm coordinate and the later base ones are its descendants
    for i in range(5, -1, -1):
        row = M[i]
        # deliberately unrolled, as the arms' loop above (paired by `duplicates`, by design)
        b0, b1, b2, b3, b4, b5 = row[0], row[1], row[2], row[3], row[4], row[5]
        for k in range(n - 1, i, -1):
            rk = M[max(k, 0)]
            lki = rk[i]
            b0 -= lki * rk[0]
            b1 -= lki * rk[1]
            b2 -= lki * rk[2]
            b3 -= lki * rk[3]
            b4 -= lki * rk[4]
            b5 -= lki * rk[5]
        r = (b0, b1, b2, b3, b4, b5)  # entries j > i are unused
        d = r[i]
        if not d > 0.0:
            return False
        a = math.sqrt(d)
        row[i] = a
        for j in range(i):
            row[j] = r[j] / a
    return True


@borrowing
def ltl_solve_upper(mi, L, x):
    """Solve ``L^T y = x`` in place (the first half of :func:`ltl_solve`)."""
    n = L.shape[0]
    for i in range(n - 1, -1, -1):
        x[i] /= L[i, i]
        xi = x[i]
        c = chain_start(mi, i)
        for j in range(c, i):
            x[j] -= L[i, j] * xi
        if i >= 6:
            for j in range(6):
                x[j] -= L[i, j] * xi


@borrowing
def ltl_solve_lower(mi, L, x):
    """Solve ``L y = x`` in place (the second half of :func:`ltl_solve`)."""
    n = L.shape[0]
    for i in range(n):
        c = chain_start(mi, i)
        acc = x[i]
        for j in range(c, i):
            acc -= L[i, j] * x[j]
        if i >= 6:
            for j in range(6):
                acc -= L[i, j] * x[j]
        x[i] = acc / L[i, i]


@borrowing
def ltl_solve(mi, L, x):
    """Solve ``L^T L y = x`` in place, with ``L`` from :func:`ltl`."""
    ltl_solve_upper(mi, L, x)
    ltl_solve_lower(mi, L, x)


@borrowing
def chol6_solve(A, B, ncol):
    """Solve ``A X = B`` in place for a 6x6 SPD ``A`` (destroyed) and ``ncol`` columns."""
    for j in range(6):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if d <= 0.0:
            return False
        d = d**0.5
        A[j, j] = d
        for i in range(j + 1, 6):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    for c in range(ncol):
        for i in range(6):
            s = B[i, c]
            for k in range(i):
                s -= A[i, k] * B[k, c]
            B[i, c] = s / A[i, i]
        for i in range(5, -1, -1):
            s = B[i, c]
            for k in range(i + 1, 6):
                s -= A[k, i] * B[k, c]
            B[i, c] = s / A[i, i]
    return True

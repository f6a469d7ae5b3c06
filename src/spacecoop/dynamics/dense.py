"""Dense factorisations of small matrices in compiled code: Cholesky and LU solves.

For matrices with no tree structure to exploit (the tree's own mass matrix has the sparse
``L^T L`` of :mod:`.factor`): the Schur complement of the closed chain's loop constraints
(:mod:`.closed_chain_kernels`, symmetric positive definite) and the square GJM of the
task-space law (:mod:`spacecoop.control.laws.tsismc`). Every routine works in place, allocates
nothing and reports a singular matrix by its return value. The triangular solves are
:data:`.._jit.inlined`, so each caller keeps its own arithmetic options (FMA contraction or
none) and the results of the registered runs stay bit for bit what they were when each
caller had its own copy.
"""

from __future__ import annotations

import math

from .._jit import borrowing, exact, inlined


@inlined
def solve_lower(A, b, transposed, unit):
    """``b <- T^-1 b`` in place for the lower triangle ``T`` of ``A`` (``transposed``: of
    ``A^T``, i.e. ``A``'s upper triangle read transposed); ``unit``: ``T`` has a unit diagonal
    that ``A`` does not store (LU's L)."""
    n = A.shape[0]
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= (A[j, i] if transposed else A[i, j]) * b[j]
        b[i] = acc if unit else acc / A[i, i]


@inlined
def solve_upper(A, b, transposed, unit):
    """``b <- T^-1 b`` in place for the upper triangle ``T`` of ``A`` (``transposed``: of
    ``A^T``, i.e. ``A``'s lower triangle read transposed); ``unit`` as :func:`solve_lower`."""
    n = A.shape[0]
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= (A[j, i] if transposed else A[i, j]) * b[j]
        b[i] = acc if unit else acc / A[i, i]


@borrowing
def cholesky_solve(A, b):
    """Solve ``A x = b`` in place in ``b`` for a symmetric positive definite ``A``, which is
    overwritten by its Cholesky factor ``L`` (lower, ``A = L L^T``). False if a pivot is not
    above 1e-300 (not positive definite to working precision)."""
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        if not d > 1e-300:
            return False
        d = math.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = s / d
    solve_lower(A, b, False, False)  # L z = b
    solve_upper(A, b, True, False)  # L^T x = z
    return True


@exact
def lu_factor(A, piv):
    """``A`` (square) overwritten by its LU factors with partial pivoting (LAPACK's getrf
    convention: row ``k`` swapped with ``piv[k]``, unit lower L). False if singular."""
    n = A.shape[0]
    for k in range(n):
        p = k
        big = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > big:
                big = abs(A[i, k])
                p = i
        if big == 0.0:
            return False
        piv[k] = p
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            li = A[i, k] * inv
            A[i, k] = li
            for j in range(k + 1, n):
                A[i, j] -= li * A[k, j]
    return True


@inlined
def _swap(b, k, p):
    if p != k:
        t = b[k]
        b[k] = b[p]
        b[p] = t


@exact
def lu_solve(A, piv, b, transpose):
    """Solve ``M x = b`` (``transpose``: ``M^T x = b``) in place in ``b``, with ``A, piv``
    the factors of ``M`` from :func:`lu_factor`."""
    n = A.shape[0]
    if not transpose:
        for k in range(n):
            _swap(b, k, piv[k])
        solve_lower(A, b, False, True)  # L y = P b
        solve_upper(A, b, False, False)  # U x = y
        return
    # M = P^T L U, so M^T x = b is U^T z = b, L^T y = z, x = P^T y
    solve_lower(A, b, True, False)
    solve_upper(A, b, True, True)
    for k in range(n - 1, -1, -1):
        _swap(b, k, piv[k])

"""A compiled linear solve for policy evaluation: ``(I - gamma P_pi) V = r``.

For a proper policy (or gamma < 1) the matrix A = I - gamma P_pi, with the rows of fixed
states (terminal, unknown pairs) replaced by identity rows, is a nonsingular M-matrix
(P_pi is substochastic with spectral radius < 1). Gaussian elimination *without pivoting*
is then well defined and stable (every pivot is positive; Plemmons 1977), so it can follow
the matrix's sparsity: grid worlds numbered row by row have a band of width ~ the number of
columns, and a "skyline" elimination costs O(n b^2) instead of LAPACK's dense O(n^3) --
about 20x faster on the 9x9 maze, which matters because RAM-Rmax and Rmax solve after
nearly every step (Algorithm 1, lines 11-17).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["solve_mmatrix", "solve_mmatrix_profile"]


@numba.njit(cache=True, error_model="numpy")
def solve_mmatrix(A, b):
    """Solve A x = b in place for a nonsingular M-matrix A (n, n); returns x (in b).

    A is overwritten. A (numerically) singular A gives non-finite entries instead of
    raising: callers check the result (a proper policy can still have an astronomically
    long horizon, e.g. a random walk against a drift, and then A is singular to working
    precision). Elimination skips the zeros below each pivot and only updates the columns
    up to the pivot row's last nonzero (tracking fill-in), so banded matrices cost
    O(n b^2).
    """
    n = A.shape[0]
    hi = np.empty(n, np.int64)      # last nonzero column of each row
    lo = np.empty(n, np.int64)      # last nonzero row of each column (below the diagonal)
    for i in range(n):
        h = i
        for j in range(n - 1, i, -1):
            if A[i, j] != 0.0:
                h = j
                break
        hi[i] = h
    for j in range(n):
        r = j
        for i in range(n - 1, j, -1):
            if A[i, j] != 0.0:
                r = i
                break
        lo[j] = r
    return solve_mmatrix_profile(A, b, hi, lo)


@numba.njit(cache=True, error_model="numpy")
def solve_mmatrix_profile(A, b, hi, lo):
    """:func:`solve_mmatrix` given the nonzero profile, for callers that built A and know
    it: ``hi[i]`` >= the last nonzero column of row i (>= i), ``lo[j]`` >= the last nonzero
    row of column j (>= j). Both are updated in place with the fill-in."""
    n = A.shape[0]
    for k in range(n):
        pivot = A[k, k]
        hk = hi[k]
        for i in range(k + 1, lo[k] + 1):
            a_ik = A[i, k]
            if a_ik == 0.0:
                continue
            f = a_ik / pivot
            A[i, k] = 0.0
            for j in range(k + 1, hk + 1):
                A[i, j] -= f * A[k, j]
            b[i] -= f * b[k]
            if hk > hi[i]:
                hi[i] = hk
            for j in range(k + 1, hk + 1):
                if i > lo[j]:
                    lo[j] = i
    for k in range(n - 1, -1, -1):
        acc = b[k]
        for j in range(k + 1, hi[k] + 1):
            acc -= A[k, j] * b[j]
        b[k] = acc / A[k, k]
    return b

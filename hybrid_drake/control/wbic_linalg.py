"""The WBIC's small dense linear algebra as kernels (hybrid_drake/model/jit.py): Cholesky factor and
inverse of the mass matrix, the (weighted) pseudo-inverses of Eq. 3.12/3.14 and the rotation log of
the orientation error. Arrays in, results written into caller-owned arrays (no allocation but the
eigen-decomposition's own copy inside numba's LAPACK wrapper).

Pseudo-inverses are stored transposed, (k, n) row blocks of C-ordered scratch, so that a task of k
rows uses the first k rows of a fixed buffer: every slice stays C-contiguous.
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.model.jit import kernel
from hybrid_drake.model.linalg_kernels import cholesky_into

EPS = float(np.finfo(float).eps)
LOG3_PREC = EPS ** (1.0 / 3.0)  # pinocchio's TaylorSeriesExpansion precision<2>, the log3 branch point


@kernel
def spd_inverse_into(A: np.ndarray, L: np.ndarray, X: np.ndarray, Ainv: np.ndarray) -> bool:
    """A^-1 = L^-T L^-1 from the Cholesky factor (X = L^-1 by forward substitution), exactly symmetric;
    False when A is not positive definite. L, X: (n, n) scratch."""
    n = A.shape[0]
    if not cholesky_into(A, L):
        return False
    for c in range(n):  # column c of L^-1: L x = e_c, zero above the diagonal
        for i in range(c):
            X[i, c] = 0.0
        X[c, c] = 1.0 / L[c, c]
        for i in range(c + 1, n):
            s = 0.0
            for k in range(c, i):
                s -= L[i, k] * X[k, c]
            X[i, c] = s / L[i, i]
    for i in range(n):  # row i of X^T X as a sum of rows of X (axpy: vectorisable without reordering)
        Ainv[i] = 0.0
        for k in range(i, n):  # X[k, i] = 0 for k < i; the order over k is that of (j, i): exactly symmetric
            c = X[k, i]
            for j in range(n):
                Ainv[i, j] += c * X[k, j]
    return True


@kernel
def cholesky_solve_into(A: np.ndarray, b: np.ndarray, L: np.ndarray, x: np.ndarray) -> bool:
    """x = A^-1 b for a symmetric positive definite A (Cholesky, two triangular solves); False when A
    is not positive definite."""
    n = A.shape[0]
    if not cholesky_into(A, L):
        return False
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return True


@kernel
def _inverse_if_well_conditioned(G: np.ndarray, k: int, t2: float, L: np.ndarray, X: np.ndarray) -> bool:
    """G[:k, :k] replaced by its inverse when it is positive definite with 1 / trace(G^-1) > t2 (so
    every eigenvalue exceeds t2); False (G untouched) otherwise. L, X: scratch (>= k, >= k)."""
    if not cholesky_into(G[:k, :k], L[:k, :k]):  # G = L L^T
        return False
    trace = 0.0
    for c in range(k):  # X = L^-1 (lower); trace(G^-1) = |X|_F^2
        X[c, c] = 1.0 / L[c, c]
        trace += X[c, c] * X[c, c]
        for i in range(c + 1, k):
            s = 0.0
            for m in range(c, i):
                s -= L[i, m] * X[m, c]
            X[i, c] = s / L[i, i]
            trace += X[i, c] * X[i, c]
    if not 1.0 / trace > t2:
        return False
    for a in range(k):  # G^-1 = X^T X, exactly symmetric (X[m, a] = 0 for m < a)
        for b in range(a, k):
            s = 0.0
            for m in range(b, k):
                s += X[m, a] * X[m, b]
            G[a, b] = s
            G[b, a] = s
    return True


@kernel
def pinv_t_into(J: np.ndarray, Winv: np.ndarray, weighted: bool, threshold: float, WJ: np.ndarray,
                G: np.ndarray, PT: np.ndarray) -> None:
    """PT (k, n) = (W^-1 J^T (J W^-1 J^T)^+)^T of J (k, n): the SVD-based pseudo-inverse for W = I
    (Eq. 3.12, `weighted` False, Winv unused), the dynamically consistent inverse J-bar for W = A
    (Eq. 3.14, Winv = A^-1 symmetric). Singular values of J (square roots of the eigenvalues of the
    k x k product G = J W^-1 J^T) below `threshold` are dropped.

    Structured solve first: when G = L L^T exists and 1 / trace(G^-1) > threshold^2, every eigenvalue
    of G is above threshold^2 (trace(G^-1) = sum 1 / lambda_i >= 1 / lambda_min), nothing would be
    dropped and G^+ = G^-1 = L^-T L^-1 (a Cholesky of k <= 12). Otherwise one symmetric
    eigen-decomposition of G (LAPACK), the eigenvalues at or below threshold^2 dropped; no SVD.
    WJ (>= k, n) and G (3, >= k, >= k) are scratch; PT's first k rows are written."""
    k, n = J.shape
    if weighted:
        for a in range(k):  # rows of J W^-1 = columns of W^-1 J^T (loops ordered as axpy, see matmul_into)
            WJ[a] = 0.0
            for m in range(n):
                c = J[a, m]
                for j in range(n):
                    WJ[a, j] += c * Winv[m, j]
    else:
        for a in range(k):
            for j in range(n):
                WJ[a, j] = J[a, j]
    Gm, L, X = G[0], G[1], G[2]
    for a in range(k):  # J W^-1 J^T, symmetric by construction
        for b in range(a, k):
            s = 0.0
            for m in range(n):
                s += J[a, m] * WJ[b, m]
            Gm[a, b] = s
            Gm[b, a] = s
    t2 = threshold * threshold
    if not _inverse_if_well_conditioned(Gm, k, t2, L, X):
        lam, V = np.linalg.eigh(Gm[:k, :k])
        for a in range(k):  # G^+ = V_kept diag(1/lam) V_kept^T, written into G's upper-left block
            for b in range(a, k):
                s = 0.0
                for m in range(k):
                    if lam[m] > t2:
                        s += V[a, m] / lam[m] * V[b, m]
                Gm[a, b] = s
                Gm[b, a] = s
    for a in range(k):  # PT = G^+ (J W^-1)
        PT[a] = 0.0
        for b in range(k):
            c = Gm[a, b]
            for j in range(n):
                PT[a, j] += c * WJ[b, j]


@kernel
def matmul_into(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> None:
    """C = A B, loops ordered i, k, j: the innermost is an axpy over C's row (vectorised without
    fastmath, as a dot product's reduction could not be), each entry summed over k in order."""
    n, m = A.shape
    p = B.shape[1]
    for i in range(n):
        C[i] = 0.0
        for k in range(m):
            c = A[i, k]
            for j in range(p):
                C[i, j] += c * B[k, j]


@kernel
def log3_into(R: np.ndarray, Rn: np.ndarray, out: np.ndarray) -> None:
    """The rotation vector of R (log of SO(3)) into out (3,), as pinocchio 4's log3: R renormalised
    (into the scratch Rn), the antisymmetric part scaled by theta / sin(theta) (Taylor series near 0),
    the diagonal-based axis near theta = pi."""
    n0 = math.sqrt(R[0, 0] ** 2 + R[1, 0] ** 2 + R[2, 0] ** 2)
    n1 = math.sqrt(R[0, 1] ** 2 + R[1, 1] ** 2 + R[2, 1] ** 2)
    for i in range(3):
        Rn[i, 0] = R[i, 0] / n0
        Rn[i, 1] = R[i, 1] / n1
    c2 = _cross3(Rn[0, 0], Rn[1, 0], Rn[2, 0], Rn[0, 1], Rn[1, 1], Rn[2, 1])
    c0 = _cross3(Rn[0, 1], Rn[1, 1], Rn[2, 1], c2[0], c2[1], c2[2])
    for i in range(3):
        Rn[i, 2] = c2[i]
        Rn[i, 0] = c0[i]
    tr = Rn[0, 0] + Rn[1, 1] + Rn[2, 2]
    cos_value = (tr - 1.0) / 2.0
    prec = LOG3_PREC
    if cos_value < -1.0 + prec:  # theta near pi: the axis from the largest diagonal entry
        val0 = 2.0 * Rn[0, 0] - tr + 1.0
        val1 = 2.0 * Rn[1, 1] - tr + 1.0
        val2 = 2.0 * Rn[2, 2] - tr + 1.0
        if val0 >= val1:
            i0 = 0 if val0 >= val2 else 2
        else:
            i0 = 1 if val1 >= val2 else 2
        val = (val0, val1, val2)[i0]
        i1, i2 = (i0 + 1) % 3, (i0 + 2) % 3
        s = math.sqrt(val + EPS + EPS * EPS) * (1.0 if Rn[i2, i1] >= Rn[i1, i2] else -1.0)
        out[i0] = s / 2.0  # the axis first, scaled below
        out[i1] = 1.0 / (2.0 * s) * (Rn[i1, i0] + Rn[i0, i1])
        out[i2] = 1.0 / (2.0 * s) * (Rn[i2, i0] + Rn[i0, i2])
        w = 1.0 / (2.0 * s) * (Rn[i2, i1] - Rn[i1, i2])
        norm = math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2)
        theta = 2.0 * math.atan2(norm, w)
        for i in range(3):
            out[i] = theta * (out[i] / norm)
        return
    acos_expansion = math.sqrt(2.0 * (1.0 - cos_value) + EPS * EPS)
    if tr <= 3.0 - prec:
        theta = math.acos(cos_value) if tr >= -1.0 + prec else math.pi - acos_expansion
    else:
        theta = acos_expansion
    a0 = 0.5 * (Rn[2, 1] - Rn[1, 2])
    a1 = 0.5 * (Rn[0, 2] - Rn[2, 0])
    a2 = 0.5 * (Rn[1, 0] - Rn[0, 1])
    if theta >= prec:
        t = theta / math.sin(theta)
    else:
        n2 = a0 * a0 + a1 * a1 + a2 * a2
        t = 1.0 + n2 / 6.0 + n2 * n2 * 3.0 / 40.0
    out[0], out[1], out[2] = t * a0, t * a1, t * a2


@kernel
def _cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0

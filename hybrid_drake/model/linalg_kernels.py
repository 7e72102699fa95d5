"""Small dense linear algebra shared by the controller's kernels (hybrid_drake/model/jit.py): the
Cholesky factor used by the WBIC (control/wbic_linalg.py) and the estimator (estimation/kalman_kernels.py)."""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.model.jit import kernel


@kernel
def cholesky_into(A: np.ndarray, L: np.ndarray) -> bool:
    """L L^T = A (L lower, zeros above) from A's lower triangle; False when A is not positive definite
    (a pivot <= 0 or NaN), L then partly written."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j):
            L[i, j] = 0.0
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / d
    return True

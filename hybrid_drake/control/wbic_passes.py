"""The two prioritised passes of the WBIC (thesis 3.2.1) as kernels: the kinematic pass of
Eq. 3.12/3.13 and the dynamic pass of Eq. 3.14/3.17, both starting from the contact null space
N_0 = I - J_c^+ J_c (Eq. 3.15, 3.16), with the projections N_i = N_{i-1} (I - J_pre^+ J_pre).

Tasks arrive stacked row-wise (wbic_task_stack.stack_tasks: T_J, errors, velocities, drifts,
accelerations, task t in rows bounds[t]:bounds[t + 1]); the contact Jacobian has 3 n_c rows (none in
flight). `Work` holds the scratch of both passes, allocated once per solver.
"""

from __future__ import annotations

import numpy as np

from hybrid_drake.control.wbic_linalg import matmul_into, pinv_t_into
from hybrid_drake.model.jit import kernel


class Work:
    """Scratch arrays of the passes for nv coordinates and up to `rows` task rows (C-ordered)."""

    def __init__(self, nv: int, rows: int):
        self.N = np.zeros((nv, nv))
        self.Js, self.Jpre, self.PT, self.WJ = (np.zeros((rows, nv)) for _ in range(4))
        self.G = np.zeros((3, rows, rows))  # J W^-1 J^T, its Cholesky factor and the factor's inverse
        self.Pm = np.zeros((nv, rows))  # the pseudo-inverse itself (nv, k), PT transposed
        self.NP = np.zeros((nv, rows))
        self.r, self.t = np.zeros(rows), np.zeros(nv)

    def args(self) -> tuple[np.ndarray, ...]:
        return self.N, self.Js, self.Jpre, self.PT, self.WJ, self.G, self.Pm, self.NP, self.r, self.t


@kernel
def _project_out(N: np.ndarray, PT: np.ndarray, Jpre: np.ndarray, k: int, Pm: np.ndarray, NP: np.ndarray,
                 t: np.ndarray) -> None:
    """N -= (N P) J_pre with P = PT^T (nv, k): Eq. 3.13/3.17's null-space update."""
    n = N.shape[0]
    for j in range(n):
        for a in range(k):
            Pm[j, a] = PT[a, j]
    for i in range(n):  # NP = N P (axpy rows)
        for a in range(k):
            NP[i, a] = 0.0
        for j in range(n):
            c = N[i, j]
            for a in range(k):
                NP[i, a] += c * Pm[j, a]
    for i in range(n):  # N -= NP J_pre, the product formed before the subtraction
        t[:] = 0.0
        for a in range(k):
            c = NP[i, a]
            for j in range(n):
                t[j] += c * Jpre[a, j]
        for j in range(n):
            N[i, j] -= t[j]


@kernel
def _add_pinv_times(PT: np.ndarray, k: int, r: np.ndarray, t: np.ndarray, x: np.ndarray) -> None:
    """x += P r for P = PT^T (nv, k), r (k,)."""
    t[:] = 0.0
    for a in range(k):
        c = r[a]
        for j in range(x.shape[0]):
            t[j] += PT[a, j] * c
    for j in range(x.shape[0]):
        x[j] += t[j]


@kernel
def _identity(N: np.ndarray) -> None:
    N[:] = 0.0
    for i in range(N.shape[0]):
        N[i, i] = 1.0


@kernel
def kinematic_pass_into(Jc: np.ndarray, T_J: np.ndarray, T_err: np.ndarray, T_vel: np.ndarray, bounds: np.ndarray,
                        n_tasks: int, S: np.ndarray, threshold: float, N: np.ndarray, Js: np.ndarray,
                        Jpre: np.ndarray, PT: np.ndarray, WJ: np.ndarray, G: np.ndarray, Pm: np.ndarray,
                        NP: np.ndarray, r: np.ndarray, t: np.ndarray, dq: np.ndarray, qd: np.ndarray) -> None:
    """(delta_q, qdot_cmd) of Eq. 3.12/3.13 from N_0 = I - J_c^+ J_c, in the coordinates scaled by
    S (`wheel_motion_scale` on the wheel columns, qdot = S z): a weighted minimum-norm solution.
    Jc (3 n_c, nv) may have no rows."""
    n = S.shape[0]
    _identity(N)
    nc3 = Jc.shape[0]
    if nc3 > 0:
        for a in range(nc3):
            for j in range(n):
                Js[a, j] = Jc[a, j] * S[j]
        pinv_t_into(Js[:nc3], N, False, threshold, WJ, G, PT)
        for i in range(n):  # N -= J_cs^+ J_cs
            t[:] = 0.0
            for a in range(nc3):
                c = PT[a, i]
                for j in range(n):
                    t[j] += c * Js[a, j]
            for j in range(n):
                N[i, j] -= t[j]
    dq[:] = 0.0
    qd[:] = 0.0
    for task in range(n_tasks):
        r0, r1 = bounds[task], bounds[task + 1]
        k = r1 - r0
        for a in range(k):
            for j in range(n):
                Js[a, j] = T_J[r0 + a, j] * S[j]
        matmul_into(Js[:k], N, Jpre[:k])
        pinv_t_into(Jpre[:k], N, False, threshold, WJ, G, PT)
        for a in range(k):  # Eq. 3.12: delta_q += J_pre^+ (e - J delta_q_prev)
            s = 0.0
            for j in range(n):
                s += Js[a, j] * dq[j]
            r[a] = T_err[r0 + a] - s
        _add_pinv_times(PT, k, r, t, dq)
        for a in range(k):  # Eq. 3.13: qdot += J_pre^+ (v_des - J qdot_prev)
            s = 0.0
            for j in range(n):
                s += Js[a, j] * qd[j]
            r[a] = T_vel[r0 + a] - s
        _add_pinv_times(PT, k, r, t, qd)
        _project_out(N, PT, Jpre, k, Pm, NP, t)
    for j in range(n):
        dq[j] *= S[j]
        qd[j] *= S[j]


@kernel
def dynamic_pass_into(Ainv: np.ndarray, Jc: np.ndarray, dc: np.ndarray, T_J: np.ndarray, T_drift: np.ndarray,
                      T_acc: np.ndarray, bounds: np.ndarray, n_tasks: int, threshold: float, N: np.ndarray,
                      Js: np.ndarray, Jpre: np.ndarray, PT: np.ndarray, WJ: np.ndarray, G: np.ndarray,
                      Pm: np.ndarray, NP: np.ndarray, r: np.ndarray, t: np.ndarray, qdd: np.ndarray) -> None:
    """qddot_cmd of Eq. 3.14/3.17 with dynamically consistent inverses J-bar = A^-1 J^T (J A^-1 J^T)^+;
    the contact rows first (qddot_0 = J_c-bar (-J_c_dot v), Eq. 3.17). Js is unused scratch."""
    n = Ainv.shape[0]
    _identity(N)
    qdd[:] = 0.0
    nc3 = Jc.shape[0]
    if nc3 > 0:
        pinv_t_into(Jc, Ainv, True, threshold, WJ, G, PT)
        for a in range(nc3):
            r[a] = -dc[a]
        _add_pinv_times(PT, nc3, r, t, qdd)
        for i in range(n):  # N -= J_c-bar J_c
            t[:] = 0.0
            for a in range(nc3):
                c = PT[a, i]
                for j in range(n):
                    t[j] += c * Jc[a, j]
            for j in range(n):
                N[i, j] -= t[j]
    for task in range(n_tasks):
        r0, r1 = bounds[task], bounds[task + 1]
        k = r1 - r0
        matmul_into(T_J[r0:r1], N, Jpre[:k])
        pinv_t_into(Jpre[:k], Ainv, True, threshold, WJ, G, PT)
        for a in range(k):  # Eq. 3.14: qddot += J-bar (a_cmd - J_dot v - J qddot_prev)
            s = 0.0
            for j in range(n):
                s += T_J[r0 + a, j] * qdd[j]
            r[a] = T_acc[r0 + a] - T_drift[r0 + a] - s
        _add_pinv_times(PT, k, r, t, qdd)
        _project_out(N, PT, Jpre, k, Pm, NP, t)

"""The relaxation QP of the WBIC (Eq. 3.19), OSQP used directly, one problem per number of
contacts, set up once and updated in place every tick.

Decision x = (delta_f (6): floating-base acceleration relaxation, delta_fr (3 n_c): reaction-force
changes, in G, stance legs in leg order). With qddot = qddot_cmd + [delta_f; 0] and
f_r = f_cmd + delta_fr, the floating-base rows of Eq. 3.11 are linear equalities:

    A_ff delta_f - J_cf^T delta_fr = J_cf^T f_cmd - S_f (A qddot_cmd + b + g)

and the friction pyramid |f_x|, |f_y| <= mu f_z with 0 <= f_z <= f_max (W f_r >= 0) bounds on
delta_fr. Ground normal is G's z (flat ground, as the MPC assumes).
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from hybrid_drake.model.jit import kernel

N_BASE = 6
INFINITY = 1e30  # OSQP_INFTY: the bound OSQP treats as none
SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)


def friction_rows(mu: float) -> np.ndarray:
    """W of one contact (5, 3): four pyramid faces (<= 0) and the normal force row (Eq. 3.19)."""
    return np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu], [0.0, -1.0, -mu], [0.0, 0.0, 1.0]])


@kernel
def qp_data_into(A: np.ndarray, Jc: np.ndarray, rhs: np.ndarray, f: np.ndarray, W: np.ndarray, w_lo: np.ndarray,
                 w_hi: np.ndarray, at_A: np.ndarray, at_J: np.ndarray, Ax: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> None:
    """Eq. 3.19's data in place, by index sets: the dynamics entries of the constraint matrix's CSC
    values, [A_ff, -J_cf^T] column by column (A_ff = A[:6, :6], J_cf = Jc[:, :6] of the 3 n_c stance
    rows), and the bounds: rhs on the dynamics rows, w_lo - W f <= W delta_fr <= w_hi - W f."""
    for c in range(N_BASE):
        for r in range(N_BASE):
            Ax[at_A[c * N_BASE + r]] = A[r, c]
    for a in range(Jc.shape[0]):
        for r in range(N_BASE):
            Ax[at_J[a * N_BASE + r]] = -Jc[a, r]
    for r in range(N_BASE):
        lo[r] = rhs[r]
        hi[r] = rhs[r]
    for i in range(W.shape[0]):
        s = 0.0
        for j in range(W.shape[1]):
            s += W[i, j] * f[j]
        lo[N_BASE + i] = w_lo[i] - s
        hi[N_BASE + i] = w_hi[i] - s


class ReactionForceQp:
    """Eq. 3.19 for a fixed number of contacts n_c >= 1 (a flight phase needs no QP).

    `solve` returns (delta_f (6), delta_fr (3 n_c), ok). The sparsity pattern is fixed at set-up:
    the dynamics rows are dense (every entry stored, zero or not) and the pyramid rows constant,
    so each tick updates only the dynamics block of A and the bounds.
    """

    def __init__(self, n_contacts: int, mu: float, f_max: float, eps: float, max_iter: int):
        if n_contacts < 1:
            raise ValueError("the QP needs at least one contact")
        self.nc = n_contacts
        n = N_BASE + 3 * n_contacts
        m = N_BASE + 5 * n_contacts
        self.W = np.kron(np.eye(n_contacts), friction_rows(mu))  # (5 n_c, 3 n_c)
        self.w_lo = np.tile([-INFINITY] * 4 + [0.0], n_contacts).astype(float)
        self.w_hi = np.tile([0.0] * 4 + [f_max], n_contacts).astype(float)
        dense = np.zeros((m, n))
        dense[:N_BASE, :] = 1.0  # pattern placeholders, overwritten by every update
        dense[N_BASE:, N_BASE:] = self.W
        mask = dense != 0.0
        mask[:N_BASE, :] = True
        ci, ri = np.nonzero(mask.T)  # column-major order = the CSC data order
        A = sp.csc_matrix((dense[ri, ci], (ri, ci)), shape=(m, n))
        A.sort_indices()
        assert np.array_equal(A.indices, ri), "CSC order differs from the column-major pattern"
        dyn = ri < N_BASE  # the CSC entries of the dynamics rows
        # Every column holds its 6 dynamics rows first (they are dense), so the dynamics entries in
        # CSC order are [A_ff, -J_cf^T] read column by column: A_ff's columns, then -J_cf's rows.
        assert np.array_equal(ri[dyn], np.tile(np.arange(N_BASE), n))
        assert np.array_equal(ci[dyn], np.repeat(np.arange(n), N_BASE))
        at = np.flatnonzero(dyn).astype(np.int64)
        self._at_A, self._at_J = at[:N_BASE * N_BASE].copy(), at[N_BASE * N_BASE:].copy()
        self._Ax = A.data.copy()
        self._weights = (1.0, 1.0)
        self._px = np.ones(N_BASE + 3 * n_contacts)
        self.l, self.u = np.zeros(m), np.zeros(m)
        self._A, self._n = A, n
        # Cold starts: warm-started iterates of a solution at delta = 0 decay into subnormal floats
        # (1e-323 measured), which made each solve 20x slower; the solve takes 25 iterations either way.
        self._settings = dict(verbose=False, eps_abs=eps, eps_rel=eps, max_iter=max_iter, polishing=False,
                              warm_starting=False)
        # Set up on the first solve, with real data: OSQP scales the problem once, at set-up, and a
        # placeholder matrix there left every later solve ~20x slower (measured).
        self._prob: osqp.OSQP | None = None

    def set_weights(self, q_base: float, q_force: float) -> None:
        """Q (floating base) and Q_r (forces) of Eq. 3.19, both diagonal; a no-op when unchanged."""
        if self._weights == (q_base, q_force):
            return
        self._weights = (q_base, q_force)
        self._px = np.concatenate([np.full(N_BASE, 2.0 * q_base), np.full(3 * self.nc, 2.0 * q_force)])
        if self._prob is not None:
            self._solver.update_data_mat(P_x=self._px, P_i=None, A_x=None, A_i=None)

    def data_args(self) -> tuple[np.ndarray, ...]:
        """(W, w_lo, w_hi, at_A, at_J, Ax, l, u): what `qp_data_into` reads and fills for this problem."""
        return self.W, self.w_lo, self.w_hi, self._at_A, self._at_J, self._Ax, self.l, self.u

    def solve(self, A_ff: np.ndarray, Jcf_T: np.ndarray, rhs: np.ndarray,
              f_cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """A_ff (6, 6), J_cf^T (6, 3 n_c), the equality's right side (6,), f_cmd (3 n_c,) in G."""
        qp_data_into(np.ascontiguousarray(A_ff, dtype=float), np.ascontiguousarray(np.transpose(Jcf_T), dtype=float),
                     np.ascontiguousarray(rhs, dtype=float), np.ascontiguousarray(f_cmd, dtype=float),
                     *self.data_args())
        x = self.solve_prepared()
        if x is None:
            return np.zeros(N_BASE), np.zeros(3 * self.nc), False
        return x[:N_BASE], x[N_BASE:], True

    def solve_prepared(self) -> np.ndarray | None:
        """Solves with the data `qp_data_into` wrote; the solution x = (delta_f, delta_fr), or None
        when OSQP did not solve it (or gave a non-finite x)."""
        if self._prob is None:
            self._A.data[:] = self._Ax
            self._prob = osqp.OSQP()
            self._prob.setup(sp.diags(self._px, format="csc"), np.zeros(self._n), self._A, self.l, self.u,
                             **self._settings)
            # The extension's solver object directly: the Python wrapper's update/solve add ~50 us of
            # argument handling and result copying per tick (osqp 1.x; setup and settings stay public).
            self._solver = self._prob._solver
        else:
            self._solver.update_data_vec(q=None, l=self.l, u=self.u)
            self._solver.update_data_mat(P_x=None, P_i=None, A_x=self._Ax, A_i=None)
        self._solver.solve()
        x = self._solver.solution.x
        if self._solver.info.status_val != SOLVED or x is None or not np.isfinite(x).all():
            return None
        return x

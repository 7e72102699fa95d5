"""The MPC tick's math of thesis 5.4.2/5.4.3, compiled (hybrid_drake/model/jit.py): the discrete
single-rigid-body dynamics, condensing (Eq. 3.7), the QP cost (Eq. 3.9) and the prediction; the
whole-body model of 5.4.1 that feeds them is control/mpc_whole_body.py. These are the one
implementation; tests/test_mpc_kernels.py checks them against scipy's matrix exponential, finite
differences of the rigid-body dynamics, brute-force rolls of the discrete dynamics and the tracking
cost evaluated directly.

Why compiled: written as numpy these are ~60 small calls a tick on 3x3-to-60x60 arrays; in one
compiled pass each they cost a few microseconds (issue 10). Everything is batched over the N steps
of the horizon, indexing as in control/mpc.py.
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.model.constants import GRAVITY
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.plan_ports import STATE_SIZE

# The MPC's state x (Eq. 5.48): the body state of plan_ports (STATE_SIZE, as X_ref carries it: theta =
# roll, pitch, yaw; p; omega in G; pdot, in G), then the gravity state g_z. Each name is the first of
# its three rows; the input u is the four legs' 3D forces, leg-major (FR, FL, HR, HL).
THETA, POS, OMEGA, VEL = 0, 3, 6, 9
YAW = THETA + 2
G_Z = STATE_SIZE
NX = STATE_SIZE + 1
NU = 12
GRAVITY_STATE = -GRAVITY  # the value of the 13th state: A's (vz, g_z) entry is +1 (Eq. 5.48)


@kernel
def matmul3(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a @ b for 3 x 3 (out must not alias a or b): loops, since a BLAS call per 3 x 3 costs more
    than the product."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@kernel
def discrete_dynamics(theta: np.ndarray, R: np.ndarray, inertia_B: np.ndarray, com_B: np.ndarray,
                      mass: np.ndarray, p_feet: np.ndarray, dt: float):
    """(Ad (N, 13, 13), Bd (N, 13, 12)) of x_{k+1} = Ad_k x_k + Bd_k u_k (Eq. 5.52) for step k's model:
    theta (N, 3) the orientation it is linearised about, R (N, 3, 3) = rotation_rpy(theta), inertia_B
    (N, 3, 3) and com_B (N, 3) in B, mass (N,), p_feet (N, 4, 3) in R (whole_body's outputs).

    Continuous (Eq. 5.43-5.48): moment arms r^i = p^i - R p^CoM (Eq. 5.43), G_I = R B_I R^T (Eq. 5.46),
    A_t with Eq. 5.45's R~(theta) in the (theta, omega) block, I in (p, pdot) and +1 at (vz, g_z); B_t
    with G_I^{-1} [r^i]x in the omega rows (Eq. 5.44, I omega_dot = sum r x f, solved for omega_dot:
    Eq. 5.47 prints the inertia without its inverse) and I/m in the pdot rows.

    Exact zero-order hold (Eq. 5.50/5.51): M = [[A, B], [0, 0]] is nilpotent with M^3 = 0 (u drives omega
    and pdot, omega drives theta, pdot drives p, g_z drives vz, and nothing drives u, omega or g_z: the
    longest chain, u -> omega -> theta, has two links), so the series of exp(dt M) ends after the
    square: A^ = I + dt A + dt^2/2 A^2, B^ = dt B + dt^2/2 A B."""
    n = theta.shape[0]
    half = 0.5 * dt * dt
    Ad = np.zeros((n, NX, NX))
    Bd = np.zeros((n, NX, NU))
    tmp, IG, inv_I = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    for k in range(n):
        sp, cp = math.sin(theta[k, 1]), math.cos(theta[k, 1])
        sy, cy = math.sin(theta[k, 2]), math.cos(theta[k, 2])
        A = np.zeros((NX, NX))
        # Eq. 5.45's R~(theta) = R'^{-1} of Eq. 4.3 (pitch and yaw only; singular at |pitch| = pi/2,
        # which the planners never command)
        A[THETA, OMEGA], A[THETA, OMEGA + 1] = cy / cp, sy / cp
        A[THETA + 1, OMEGA], A[THETA + 1, OMEGA + 1] = -sy, cy
        A[THETA + 2, OMEGA], A[THETA + 2, OMEGA + 1], A[THETA + 2, OMEGA + 2] = cy * sp / cp, sy * sp / cp, 1.0
        A[POS, VEL] = A[POS + 1, VEL + 1] = A[POS + 2, VEL + 2] = 1.0
        A[VEL + 2, G_Z] = 1.0
        Rk = R[k]
        matmul3(Rk, inertia_B[k], tmp)
        for i in range(3):  # G_I = R B_I R^T (Eq. 5.46)
            for j in range(3):
                IG[i, j] = tmp[i, 0] * Rk[j, 0] + tmp[i, 1] * Rk[j, 1] + tmp[i, 2] * Rk[j, 2]
        _inverse3(IG, inv_I)
        com_G = rotate3(Rk, com_B[k])
        B = np.zeros((NX, NU))
        inv_m = 1.0 / mass[k]
        for leg in range(4):
            rx = p_feet[k, leg, 0] - com_G[0]
            ry = p_feet[k, leg, 1] - com_G[1]
            rz = p_feet[k, leg, 2] - com_G[2]
            for i in range(3):  # G_I^{-1} [r]x
                a0, a1, a2 = inv_I[i, 0], inv_I[i, 1], inv_I[i, 2]
                B[OMEGA + i, 3 * leg] = a1 * rz - a2 * ry
                B[OMEGA + i, 3 * leg + 1] = -a0 * rz + a2 * rx
                B[OMEGA + i, 3 * leg + 2] = a0 * ry - a1 * rx
            B[VEL, 3 * leg] = B[VEL + 1, 3 * leg + 1] = B[VEL + 2, 3 * leg + 2] = inv_m
        AA = _sparse_left(A, A)
        AB = _sparse_left(A, B)
        for i in range(NX):
            for j in range(NX):
                Ad[k, i, j] = (1.0 if i == j else 0.0) + dt * A[i, j] + half * AA[i, j]
            for j in range(NU):
                Bd[k, i, j] = dt * B[i, j] + half * AB[i, j]
    return Ad, Bd


@kernel
def rotate3(R: np.ndarray, v: np.ndarray) -> tuple[float, float, float]:
    """R v for 3 x 3 R, as three floats."""
    return (R[0, 0] * v[0] + R[0, 1] * v[1] + R[0, 2] * v[2], R[1, 0] * v[0] + R[1, 1] * v[1] + R[1, 2] * v[2],
            R[2, 0] * v[0] + R[2, 1] * v[1] + R[2, 2] * v[2])


@kernel
def _inverse3(a: np.ndarray, out: np.ndarray) -> None:
    """out = a^{-1} for 3 x 3 a by cofactors (an inertia: symmetric positive definite, well conditioned)."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    inv_det = 1.0 / (a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02)
    out[0, 0], out[1, 0], out[2, 0] = c00 * inv_det, c01 * inv_det, c02 * inv_det
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * inv_det
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * inv_det
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * inv_det
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * inv_det
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * inv_det
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) * inv_det


@kernel
def _sparse_left(A: np.ndarray, X: np.ndarray) -> np.ndarray:
    """A @ X, skipping A's zeros (A_t of Eq. 5.48 has 13 non-zeros of 169)."""
    out = np.zeros((A.shape[0], X.shape[1]))
    for i in range(A.shape[0]):
        for m in range(A.shape[1]):
            a = A[i, m]
            if a != 0.0:
                for j in range(X.shape[1]):
                    out[i, j] += a * X[m, j]
    return out


@kernel
def condense(Ad: np.ndarray, Bd: np.ndarray, x0: np.ndarray, cols: np.ndarray, offsets: np.ndarray,
             Su: np.ndarray) -> np.ndarray:
    """X = Su U + free (Eq. 3.7, the thesis's C-bar and A-hat x_0) for x_{k+1} = Ad_k x_k + Bd_k u_k
    (Eq. 5.52), X = (x_1..x_N), U the kept inputs (the stance legs' force components) stacked over the
    steps. Fills Su (N, 13, n_u) in place, block lower triangular (Su[k] block j = Ad_k..Ad_{j+1} Bd_j;
    above the block diagonal stays as passed, zeros), and returns free (N, 13) = Ad_k..Ad_0 x0.
    cols (n_u,) int64: each kept input's column among the step's 12; offsets (N + 1,) int64: where each
    step's kept inputs start in U."""
    n = Ad.shape[0]
    free = np.empty((n, NX))
    x = x0.copy()
    for k in range(n):
        lo, hi = offsets[k], offsets[k + 1]
        if k:
            for i in range(NX):
                for j in range(lo):
                    acc = 0.0
                    for m in range(NX):
                        acc += Ad[k, i, m] * Su[k - 1, m, j]
                    Su[k, i, j] = acc
        for i in range(NX):
            for j in range(lo, hi):
                Su[k, i, j] = Bd[k, i, cols[j]]
        x = Ad[k] @ x
        free[k] = x
    return free


@kernel
def qp_cost(Su: np.ndarray, free: np.ndarray, x_ref: np.ndarray, q_weights: np.ndarray, r_weight: float,
            offsets: np.ndarray):
    """(H, g, scale) of the condensed QP min 1/2 U^T H U + g^T U (Eq. 3.8/3.9, tracking form): the cost
    sum_k (x_k - x_ref_k)^T Q (x_k - x_ref_k) + r |U|^2 with X = Su U + free is, up to a constant,
    U^T (Su^T Q Su + R) U + 2 (free - X_ref)^T Q Su U, so H = 2 (Su^T Q Su + R) and g = 2 Su^T Q
    (free - X_ref), Q = diag(q_weights) on every step (13 weights, the 13th on g_z normally 0) and
    R = r_weight I; both multiplied by scale = 1 / max(diag H), the same minimiser with OSQP's
    tolerances kept meaningful. Rows of zero weight are skipped; step k's rows of Su are zero past
    column offsets[k + 1] (block lower triangular), so only those columns are summed."""
    n, n_u = Su.shape[0], Su.shape[2]
    H = np.zeros((n_u, n_u))
    g = np.zeros(n_u)
    w = np.empty(n_u)
    for k in range(n):
        hi = offsets[k + 1]
        for row in range(NX):
            qw = q_weights[row]
            if qw == 0.0:
                continue
            sq = math.sqrt(qw)
            for j in range(hi):
                w[j] = Su[k, row, j] * sq
            e = (free[k, row] - x_ref[k, row]) * sq
            for i in range(hi):
                a = w[i]
                g[i] += a * e
                for j in range(i, hi):
                    H[i, j] += a * w[j]
    big = 0.0
    for i in range(n_u):
        H[i, i] += r_weight
        big = max(big, 2.0 * H[i, i])
    scale = 1.0 / big
    for i in range(n_u):
        g[i] *= 2.0 * scale
        for j in range(i, n_u):
            H[i, j] *= 2.0 * scale
            H[j, i] = H[i, j]
    return H, g, scale


@kernel
def predict(Su: np.ndarray, free: np.ndarray, U: np.ndarray) -> np.ndarray:
    """x_1..x_N = free + Su U (Eq. 3.7)."""
    out = free.copy()
    for k in range(Su.shape[0]):
        for i in range(NX):
            acc = 0.0
            for j in range(Su.shape[2]):
                acc += Su[k, i, j] * U[j]
            out[k, i] += acc
    return out


def warm_up_kernels() -> None:
    """Compiles (or loads from the cache) this module's kernels with the tick's signatures."""
    n = 2
    warm_up((discrete_dynamics, (np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1)), np.tile(np.eye(3), (n, 1, 1)),
                                 np.zeros((n, 3)), np.ones(n), np.zeros((n, 4, 3)), 0.01)),
            (condense, (np.zeros((n, NX, NX)), np.zeros((n, NX, NU)), np.zeros(NX), np.zeros(1, dtype=np.int64),
                        np.array([0, 1, 1], dtype=np.int64), np.zeros((n, NX, 1)))),
            (qp_cost, (np.zeros((n, NX, 1)), np.zeros((n, NX)), np.zeros((n, NX)), np.ones(NX), 1.0,
                       np.array([0, 1, 1], dtype=np.int64))),
            (predict, (np.zeros((n, NX, 1)), np.zeros((n, NX)), np.zeros(1))))

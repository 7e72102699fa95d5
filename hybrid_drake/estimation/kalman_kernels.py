"""The Kalman filter's tick as kernels (hybrid_drake/model/jit.py): validation, prediction (Eq. 4.16-4.21),
measurement (Eq. 4.22), correction (Eq. 4.23-4.27) with its steady-state gain, and the estimate.

The filter state is one float64 vector (`state_offsets` gives its layout); `filter_step` reads the
prior and writes the posterior into another vector, so a LeafSystem keeps both in its discrete
state and a Python caller keeps them in `kalman.FilterState`. The constants are packed once by
`kalman.KalmanEstimator` (`cfg` in the C_* layout, F, H, the noise figures, the leg geometry).

Per axis of G: every block of F, B, H, Q and R is a multiple of I3 (the baseline's foot height
aside, which only the z axis measures), so x is kept as (n, 3) -- x.ravel() is the state vector of
Eq. 4.12 -- and P as (3, n, n), the per-axis blocks of Eq. 4.13 (see kalman.KalmanEstimator).
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.estimation.contact_probability import N_PARAMS, noise_gains
from hybrid_drake.model.contact_velocity import wheel_aware_columns, wheel_centre_columns
from hybrid_drake.model.estimated_state import LEGS, EstimatedState
from hybrid_drake.model.jit import kernel
from hybrid_drake.model.layout import field_indices
from hybrid_drake.model.linalg_kernels import cholesky_into
from hybrid_drake.model.rotations import quaternion_to_rotation

WHEEL_AWARE, BASELINE = 0, 1  # cfg[C_VARIANT]: the measurement model
# cfg layout: scalars, then the contact-probability parameters (contact_probability.PARAM_ORDER).
C_VARIANT, C_N, C_M, C_DT, C_MAX_STEP, C_MAX_SPEED, C_GRAVITY, C_KAPPA, C_LEAD, C_CONTACT = range(10)
CFG_SIZE = C_CONTACT + N_PARAMS
# estimator_diagnostics output: rejected sample counts by cause, then their total.
REJECTION_CAUSES = ("non_finite", "stale_imu", "wheel_jump")
D_TOTAL = len(REJECTION_CAUSES)
DIAGNOSTICS_SIZE = D_TOTAL + 1
# meta block of the state: flags (1/0) then the rejection counts by REJECTION_CAUSES.
M_INITIALIZED, M_HAS_IMU, M_HAS_WHEEL, M_HAS_GAIN, M_HAS_GAIN_XI, M_BAD, M_STALE, M_JUMP = range(8)
META_SIZE = 8
# The last accepted IMU sample in the state: orientation (w, x, y, z), gyro, accelerometer.
I_QUAT, I_GYRO, I_ACCEL, IMU_SIZE = 0, 4, 7, 10
N_LEGS = len(LEGS)
# Rows of x shared by both measurement models (kalman.WheelAwareModel.rows, WheelCentreModel.rows):
# p and pdot first, the wheel-aware model's p_w next; the contact rows are the last N_LEGS of x.
X_P, X_PDOT, X_PW = 0, 1, 2
# Rows of the measurement z (Eq. 4.22): blocks of one row per leg, p_rel, then v_kin (the baseline's
# v_rel), then v_drive (the baseline's foot height); row Z_* + leg.
Z_REL, Z_VEL, Z_DRIVE = 0, N_LEGS, 2 * N_LEGS
E = field_indices(EstimatedState)  # the estimate's layout (model/estimated_state.py)


@kernel
def state_offsets(n: int, m: int):
    """Offsets in the state vector of x (n, 3), P (3, n, n), the last good quaternion (4) and gyro (3),
    the last accepted IMU sample (10), the last finite wheel angles (4), the gain K^T (3, m, n), the
    noise gains xi it is steady for (4), the meta block (META_SIZE); and the vector's size."""
    x = 0
    p = x + 3 * n
    quat = p + 3 * n * n
    gyro = quat + 4
    imu = gyro + 3
    wheel = imu + IMU_SIZE
    gain = wheel + N_LEGS
    gain_xi = gain + 3 * m * n
    meta = gain_xi + N_LEGS
    return x, p, quat, gyro, imu, wheel, gain, gain_xi, meta, meta + META_SIZE


@kernel
def measure_columns(variant: int, legs: np.ndarray, R: np.ndarray, w_B: np.ndarray, q: np.ndarray,
                    qd: np.ndarray, wheel_rate: np.ndarray) -> np.ndarray:
    """The measurement z of Eq. 4.22 as (3, 12), one row per axis of G. Wheel-aware: p_rel, v_kin,
    v_drive of each leg; baseline: the wheel centre's p_rel and v_rel, then 0 (feet on the ground)."""
    if variant == WHEEL_AWARE:
        return wheel_aware_columns(legs, R, w_B, q, qd, wheel_rate)
    out = np.zeros((3, 3 * N_LEGS))
    out[:, Z_REL:Z_DRIVE] = wheel_centre_columns(legs, R, w_B, q, qd)
    return out


@kernel
def _solve_spd(S: np.ndarray, B: np.ndarray) -> np.ndarray:
    """S^-1 B for a symmetric positive definite S (m, m) by Cholesky, B (m, k); all NaN otherwise."""
    m, k = B.shape
    L = np.zeros((m, m))
    if not cholesky_into(S, L):  # not positive definite: a NaN result, the poisoned-state rule's case
        return np.full((m, k), np.nan)
    X = B.copy()  # row operations on all k right-hand sides at once
    for i in range(m):  # L Y = B
        for c in range(i):
            f = L[i, c]
            for col in range(k):
                X[i, col] -= f * X[c, col]
        for col in range(k):
            X[i, col] /= L[i, i]
    for i in range(m - 1, -1, -1):  # L^T X = Y
        for c in range(i + 1, m):
            f = L[c, i]
            for col in range(k):
                X[i, col] -= f * X[c, col]
        for col in range(k):
            X[i, col] /= L[i, i]
    return X


@kernel
def _same(A: np.ndarray, B: np.ndarray) -> bool:
    """A and B equal entry for entry (same shape)."""
    a, b = A.ravel(), B.ravel()
    for i in range(a.shape[0]):
        if a[i] != b[i]:
            return False
    return True


@kernel
def _all_finite(a: np.ndarray) -> bool:
    for v in a.ravel():
        if not math.isfinite(v):
            return False
    return True


@kernel
def filter_step(cfg: np.ndarray, F: np.ndarray, H: np.ndarray, q_dt: np.ndarray, r_base: np.ndarray,
                p0: np.ndarray, legs: np.ndarray, prior: np.ndarray, imu_q: np.ndarray, imu_w: np.ndarray,
                imu_a: np.ndarray, q: np.ndarray, qd: np.ndarray, wheel_pos: np.ndarray,
                wheel_vel: np.ndarray, schedule: np.ndarray, post: np.ndarray) -> None:
    """One filter tick from `prior` into `post` (both state vectors): validate, predict with the IMU
    (Eq. 4.16-4.21), correct with the legs and wheels (Eq. 4.22-4.27). See KalmanEstimator.step for
    the rejections; F (n, n) is Eq. 4.19 per axis, H (3, m, n) Eq. 4.22 per axis."""
    n, m = int(cfg[C_N]), int(cfg[C_M])
    ox, op, oq, og, oi, ow, ok, oxi, om, _ = state_offsets(n, m)
    post[:] = prior
    n_bad, n_stale, n_jump = prior[om + M_BAD], prior[om + M_STALE], prior[om + M_JUMP]
    # -- the IMU: finite and unit, and not a repeat of the last accepted sample
    norm2 = imu_q[0] * imu_q[0] + imu_q[1] * imu_q[1] + imu_q[2] * imu_q[2] + imu_q[3] * imu_q[3]
    imu_ok = abs(norm2 - 1.0) < 0.02 and _all_finite(imu_q) and _all_finite(imu_w) and _all_finite(imu_a)
    if not imu_ok:
        n_bad += 1.0
    elif prior[om + M_HAS_IMU] != 0.0:
        last = prior[oi:oi + IMU_SIZE]
        same = True
        for j in range(4):
            same = same and imu_q[j] == last[I_QUAT + j]
        for j in range(3):
            same = same and imu_w[j] == last[I_GYRO + j] and imu_a[j] == last[I_ACCEL + j]
        if same:
            n_stale += 1.0
            imu_ok = False
    # -- the encoders: finite, no wheel step or speed beyond what the wheels can do
    measured = _all_finite(q) and _all_finite(qd) and _all_finite(wheel_pos) and _all_finite(wheel_vel)
    if not measured:
        n_bad += 1.0
    else:
        step, speed = 0.0, 0.0
        for j in range(N_LEGS):
            if prior[om + M_HAS_WHEEL] != 0.0:
                step = max(step, abs(wheel_pos[j] - prior[ow + j]))
            speed = max(speed, abs(wheel_vel[j]))
        if step > cfg[C_MAX_STEP] or speed > cfg[C_MAX_SPEED]:
            n_jump += 1.0
            measured = False
        post[ow:ow + N_LEGS] = wheel_pos
        post[om + M_HAS_WHEEL] = 1.0
    if imu_ok:
        scale = math.sqrt(norm2)
        for j in range(4):
            post[oq + j] = imu_q[j] / scale
            post[oi + I_QUAT + j] = imu_q[j]
        for j in range(3):
            post[og + j] = imu_w[j]
            post[oi + I_GYRO + j] = imu_w[j]
            post[oi + I_ACCEL + j] = imu_a[j]
        post[om + M_HAS_IMU] = 1.0
    post[om + M_BAD], post[om + M_STALE], post[om + M_JUMP] = n_bad, n_stale, n_jump
    quat, w_B = post[oq:oq + 4].copy(), post[og:og + 3].copy()
    R = quaternion_to_rotation(quat)
    variant, cs = int(cfg[C_VARIANT]), n - N_LEGS  # the contact rows are the last N_LEGS of x
    x = post[ox:ox + 3 * n].reshape((n, 3))
    P = post[op:op + 3 * n * n].reshape((3, n, n))
    if prior[om + M_INITIALIZED] == 0.0:
        post[om + M_HAS_GAIN] = 0.0
        post[om + M_HAS_GAIN_XI] = 0.0
        if imu_ok and measured:  # first good sample: contact points on the ground, G's origin under the body
            Z = measure_columns(variant, legs, R, w_B, q, qd, wheel_vel)
            x[:] = 0.0
            x[X_P, 2] = -(Z[2, Z_REL] + Z[2, Z_REL + 1] + Z[2, Z_REL + 2] + Z[2, Z_REL + 3]) / 4.0
            for i in range(N_LEGS):
                for a in range(3):
                    x[cs + i, a] = x[X_P, a] + Z[a, Z_REL + i]
            P[:] = 0.0
            for a in range(3):
                for r in range(n):
                    P[a, r, r] = p0[r]
            post[om + M_INITIALIZED] = 1.0
        return
    xi = noise_gains(schedule, cfg[C_CONTACT:C_CONTACT + N_PARAMS], cfg[C_KAPPA])
    u = np.zeros(3)  # Eq. 4.16: the acceleration in G; without the IMU, constant velocity
    if imu_ok:
        for a in range(3):
            u[a] = R[a, 0] * imu_a[0] + R[a, 1] * imu_a[1] + R[a, 2] * imu_a[2]
        u[2] -= cfg[C_GRAVITY]
    x0 = prior[ox:ox + 3 * n].reshape((n, 3))
    for r in range(n):  # Eq. 4.17: x = F x + B u (B: dt on the velocity row)
        for a in range(3):
            v = 0.0
            for c in range(n):
                v += F[r, c] * x0[c, a]
            x[r, a] = v
    for a in range(3):
        x[X_PDOT, a] += cfg[C_DT] * u[a]
    steady = measured and prior[om + M_HAS_GAIN_XI] != 0.0
    for i in range(N_LEGS):
        steady = steady and xi[i] == prior[oxi + i]
    KT = post[ok:ok + 3 * m * n].reshape((3, m, n))
    if steady:  # P and K settled for these noise gains: x += K (z - H x) with the held gain
        Z = measure_columns(variant, legs, R, w_B, q, qd, wheel_vel)
        _update_mean(x, KT, H, Z)
    else:
        P0 = prior[op:op + 3 * n * n].reshape((3, n, n))
        q_proc = q_dt.copy()  # Eq. 4.21: the contact rows' process noise scaled by xi
        for i in range(N_LEGS):
            q_proc[cs + i] *= xi[i]
        # The axes share F, Q and R (and, but for the baseline's foot height on z, H): an axis whose
        # prior P is bit for bit the previous axis's gets that axis's results, the same bits.
        shared = np.zeros(3, dtype=np.bool_)
        for a in range(1, 3):
            shared[a] = _same(P0[a], P0[a - 1])
        for a in range(3):
            if shared[a]:
                P[a] = P[a - 1]
            else:
                _predict_covariance(F, P0[a], q_proc, P[a])
        post[om + M_HAS_GAIN_XI] = 0.0
        post[om + M_HAS_GAIN] = 0.0
        if measured:
            Z = measure_columns(variant, legs, R, w_B, q, qd, wheel_vel)
            r_diag = np.empty(m)
            for j in range(m):
                r_diag[j] = r_base[j] * xi[j % N_LEGS]  # row j measures leg j % N_LEGS
            for a in range(3):
                if shared[a] and _same(H[a], H[a - 1]):
                    P[a] = P[a - 1]
                    KT[a] = KT[a - 1]
                else:
                    _correct_covariance(H[a], r_diag, P[a], KT[a])
            _update_mean(x, KT, H, Z)
            post[om + M_HAS_GAIN] = 1.0
            if prior[om + M_HAS_GAIN] != 0.0:  # steady once the gain stops changing
                KT0 = prior[ok:ok + 3 * m * n]
                change, size = 0.0, 0.0
                for j, v in enumerate(post[ok:ok + 3 * m * n]):
                    change = max(change, abs(v - KT0[j]))
                    size = max(size, abs(v))
                if change < 1e-9 * size:
                    post[oxi:oxi + N_LEGS] = xi
                    post[om + M_HAS_GAIN_XI] = 1.0
    if not (_all_finite(x) and _all_finite(P)):  # never publish a poisoned state
        post[ox:oq] = prior[ox:oq]  # x and P as they were; the sensor memory as updated
        post[om + M_HAS_GAIN] = 0.0
        post[om + M_HAS_GAIN_XI] = 0.0
        post[om + M_BAD] = n_bad + 1.0


@kernel
def _nonzeros(A: np.ndarray):
    """(count per row, column indices per row) of A's non-zero entries: F and H are mostly zeros."""
    m, n = A.shape
    nnz = np.zeros(m, dtype=np.int64)
    cols = np.empty((m, n), dtype=np.int64)
    for j in range(m):
        for k in range(n):
            if A[j, k] != 0.0:
                cols[j, nnz[j]] = k
                nnz[j] += 1
    return nnz, cols


@kernel
def _predict_covariance(F: np.ndarray, P0: np.ndarray, q: np.ndarray, P: np.ndarray) -> None:
    """Eq. 4.18 for one axis: P = F P0 F^T + diag(q), written into P."""
    n = F.shape[0]
    nnz, cols = _nonzeros(F)
    FP = np.zeros((n, n))
    for r in range(n):
        for e in range(nnz[r]):
            k = cols[r, e]
            f = F[r, k]
            for c in range(n):
                FP[r, c] += f * P0[k, c]
    for r in range(n):
        for c in range(n):
            v = 0.0
            for e in range(nnz[c]):
                k = cols[c, e]
                v += FP[r, k] * F[c, k]
            P[r, c] = v
        P[r, r] += q[r]


@kernel
def _correct_covariance(H: np.ndarray, r_diag: np.ndarray, P: np.ndarray, KT: np.ndarray) -> None:
    """Eq. 4.24, 4.25 and 4.27 for one axis: S = H P H^T + R, K^T = S^-1 H P (S and P symmetric),
    P = P - K H P, symmetrised; writes K^T (m, n) and P (n, n)."""
    m, n = H.shape
    nnz, cols = _nonzeros(H)
    HP = np.zeros((m, n))
    for j in range(m):
        for e in range(nnz[j]):
            k = cols[j, e]
            h = H[j, k]
            for c in range(n):
                HP[j, c] += h * P[k, c]
    S = np.empty((m, m))
    for j in range(m):
        for i in range(m):
            v = 0.0
            for e in range(nnz[i]):
                k = cols[i, e]
                v += HP[j, k] * H[i, k]
            S[j, i] = v
        S[j, j] += r_diag[j]
    KT[:] = _solve_spd(S, HP)
    for j in range(m):
        for r in range(n):
            f = HP[j, r]
            for c in range(n):
                P[r, c] -= f * KT[j, c]
    for r in range(n):
        for c in range(r + 1, n):
            v = 0.5 * (P[r, c] + P[c, r])
            P[r, c] = v
            P[c, r] = v


@kernel
def _update_mean(x: np.ndarray, KT: np.ndarray, H: np.ndarray, Z: np.ndarray) -> None:
    """Eq. 4.23 and 4.26 per axis: x += K (z - H x), K^T given, z as (3, m) rows per axis."""
    n, m = x.shape[0], KT.shape[1]
    for a in range(3):
        y = np.empty(m)
        for j in range(m):
            v = Z[a, j]
            for c in range(n):
                v -= H[a, j, c] * x[c, a]
            y[j] = v
        for r in range(n):
            v = 0.0
            for j in range(m):
                v += KT[a, j, r] * y[j]
            x[r, a] += v


@kernel
def filter_outputs(cfg: np.ndarray, state: np.ndarray, estimate: np.ndarray, diagnostics: np.ndarray) -> None:
    """The estimated_state vector (layout of model/estimated_state.py) and the diagnostics (rejections by
    cause, then their total) of a state vector, written in place."""
    n, m = int(cfg[C_N]), int(cfg[C_M])
    ox, _, oq, og, _, _, _, _, om, _ = state_offsets(n, m)
    estimate[:] = 0.0
    quat = state[oq:oq + 4].copy()
    estimate[E.qw:E.qw + 4] = quat
    R = quaternion_to_rotation(quat)
    estimate[E.roll] = math.atan2(R[2, 1], R[2, 2])  # Eq. 4.1: R = Rz(yaw) Ry(pitch) Rx(roll)
    estimate[E.pitch] = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    estimate[E.yaw] = math.atan2(R[1, 0], R[0, 0])
    for j in range(D_TOTAL):
        diagnostics[j] = state[om + M_BAD + j]
    diagnostics[D_TOTAL] = diagnostics[0] + diagnostics[1] + diagnostics[2]
    if state[om + M_INITIALIZED] == 0.0:
        return
    x = state[ox:ox + 3 * n].reshape((n, 3))
    lead = cfg[C_LEAD]
    wheel_aware = int(cfg[C_VARIANT]) == WHEEL_AWARE
    cs = n - N_LEGS
    for a in range(3):
        estimate[E.x + a] = x[X_P, a] + x[X_PDOT, a] * lead
        estimate[E.vx + a] = x[X_PDOT, a]
        estimate[E.wx_G + a] = R[a, 0] * state[og] + R[a, 1] * state[og + 1] + R[a, 2] * state[og + 2]
        estimate[E.wx_B + a] = state[og + a]
        for i in range(N_LEGS):  # wheel-aware: leg-fixed points plus the driving displacement p_w
            estimate[E.cp_FR_x + 3 * i + a] = x[cs + i, a] + x[X_PW, a] if wheel_aware else x[cs + i, a]

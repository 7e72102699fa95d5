"""The MPC tick's math (thesis 5.4), compiled (hybrid_drake/model/jit.py): the whole-body model of
5.4.1, the discrete single-rigid-body dynamics of 5.4.2/5.4.3, condensing (Eq. 3.7) and the QP cost
(Eq. 3.9). This is the one implementation; tests/test_mpc_kernels.py checks it against pinocchio,
scipy's matrix exponential, finite differences of the rigid-body dynamics and brute-force rolls of
the discrete dynamics.

Why compiled: written as numpy these are ~60 small calls a tick on 3x3-to-60x60 arrays plus ten
pinocchio calls; in one compiled pass each they cost a few microseconds (issue 10). Everything is
batched over the N steps of the horizon, indexing as in control/mpc.py.

`WholeBodyKernel` packs, once, what the whole-body kernel reads from the pinocchio model: for each of
our legs (FR, FL, HR, HL) its four links (abad, hip, knee, wheel) as joint placement, joint axis and
spatial inertia, and the base's inertia. The kernel then does the forward kinematics itself and sums
the links' inertias (the composite rigid body of 5.4.1) instead of calling pinocchio per step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.plan_ports import STATE_SIZE
from hybrid_drake.model.robot_model import RobotModel

# The MPC's state x (Eq. 5.48): the body state of plan_ports (STATE_SIZE, as X_ref carries it: theta =
# roll, pitch, yaw; p; omega in G; pdot, in G), then the gravity state g_z. Each name is the first of
# its three rows; the input u is the four legs' 3D forces, leg-major (FR, FL, HR, HL).
THETA, POS, OMEGA, VEL = 0, 3, 6, 9
YAW = THETA + 2
G_Z = STATE_SIZE
NX = STATE_SIZE + 1
NU = 12
GRAVITY = 9.81  # m/s^2
GRAVITY_STATE = -GRAVITY  # the value of the 13th state: A's (vz, g_z) entry is +1 (Eq. 5.48)
LINKS = 4  # abad, hip, knee, wheel (the wheel last: left out for a leg in contact, 5.4.1)


@dataclass
class BodyModel:
    """The whole-body model over the horizon (5.4.1), arrays over the N steps."""

    mass: np.ndarray  # (N,) effective mass m_k, kg
    com: np.ndarray  # (N, 3) CoM offset from the body origin in B, m
    inertia: np.ndarray  # (N, 3, 3) composite inertia about the CoM in B, kg m^2
    q: np.ndarray  # (N, 4, 3) leg joint angles from the inverse kinematics, rad
    reachable: np.ndarray  # (N, 4) False where a planned foot was out of reach (clamped)
    R: np.ndarray  # (N, 3, 3) G_R_B of the planned orientations (Eq. 4.1), reused by the dynamics


@kernel
def _axis_rotation(axis: np.ndarray, angle: float, out: np.ndarray) -> None:
    """Rodrigues into out (3, 3): the rotation by `angle` about the unit `axis` (a revolute joint)."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    out[0, 0], out[0, 1], out[0, 2] = c + x * x * t, x * y * t - z * s, x * z * t + y * s
    out[1, 0], out[1, 1], out[1, 2] = y * x * t + z * s, c + y * y * t, y * z * t - x * s
    out[2, 0], out[2, 1], out[2, 2] = z * x * t - y * s, z * y * t + x * s, c + z * z * t


@kernel
def _matmul3(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = a @ b for 3 x 3 (out must not alias a or b): loops, since a BLAS call per 3 x 3 costs more
    than the product."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]


@kernel
def leg_ik(p: np.ndarray, l1: float, l2: float, l3: float, r: float, b_end: float) -> tuple[float, float, float, bool]:
    """Inverse of Eq. 4.4 for one leg, hip-frame point p (3): (q1, q2, q3, reachable), the scalar form
    of model/kinematics.py `inverse_kinematics` (same knee branch, same clamping)."""
    y, zp = p[1], p[2] + b_end
    h_sq = y * y + zp * zp - l1 * l1
    ok = h_sq > (r + 1e-6) ** 2
    h = math.sqrt(max(h_sq, (r + 1e-6) ** 2))
    q1 = math.atan2(zp, y) - math.atan2(-h, l1)
    q1 = (q1 + np.pi) % (2 * np.pi) - np.pi
    x, d = p[0], h - r
    cos3 = (x * x + d * d - l2 * l2 - l3 * l3) / (2 * l2 * l3)
    ok = ok and abs(cos3) <= 1.0
    q3 = math.acos(min(max(cos3, -1.0), 1.0))
    q2 = math.atan2(x, d) - math.atan2(l3 * math.sin(q3), l2 + l3 * math.cos(q3))
    return q1, q2, q3, ok


@kernel
def whole_body(theta: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray, geom: np.ndarray, link_rot: np.ndarray,
               link_pos: np.ndarray, link_axis: np.ndarray, link_inertia: np.ndarray, base_inertia: np.ndarray):
    """5.4.1 at every step: (R (N, 3, 3), q (N, 4, 3), reachable (N, 4) as 1/0, mass (N,), com (N, 3) in B,
    inertia (N, 3, 3) about the CoM in B). theta (N, 3), p_ref (N, 4, 3) feet in R, s_ref (N, 4).

    R = rotation_rpy(theta_k) (Eq. 4.1); feet into B (p_B = R^T p_ref) and each hip frame; the inverse
    of Eq. 4.4 (`leg_ik`); forward kinematics of the links with the base at identity; the links'
    inertias summed about the base origin and shifted to the CoM (parallel axes), the wheels of legs
    in contact left out. geom (4, 8): hip offset (3), l1, l2, l3, r, b_end per leg; link_rot (4, 4, 3, 3)
    / link_pos (4, 4, 3) / link_axis (4, 4, 3): joint placement in the parent and joint axis;
    link_inertia (4, 4, 10) and base_inertia (10): mass, CoM in the link frame (3), inertia about the
    CoM (xx, xy, yy, xz, yz, zz)."""
    n = theta.shape[0]
    R = np.empty((n, 3, 3))
    q = np.empty((n, 4, 3))
    ok = np.empty((n, 4))
    mass = np.empty(n)
    com = np.empty((n, 3))
    inertia = np.empty((n, 3, 3))
    rot, tmp, joint = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    pos, p_hip, h = np.empty(3), np.empty(3), np.empty(3)
    Io = np.empty((3, 3))
    angles = np.zeros(LINKS)  # the wheel stays at zero angle (its inertia is symmetric)
    for k in range(n):
        cr, sr = math.cos(theta[k, 0]), math.sin(theta[k, 0])
        cp, sp = math.cos(theta[k, 1]), math.sin(theta[k, 1])
        cy, sy = math.cos(theta[k, 2]), math.sin(theta[k, 2])
        Rk = R[k]
        Rk[0, 0], Rk[0, 1], Rk[0, 2] = cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr
        Rk[1, 0], Rk[1, 1], Rk[1, 2] = sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr
        Rk[2, 0], Rk[2, 1], Rk[2, 2] = -sp, cp * sr, cp * cr
        h[:] = 0.0
        Io[:, :] = 0.0
        rot[:, :] = 0.0
        rot[0, 0] = rot[1, 1] = rot[2, 2] = 1.0
        pos[:] = 0.0
        m_tot = _add_body(base_inertia, rot, pos, h, Io)
        for leg in range(4):
            for i in range(3):  # R^T p_ref, relative to the hip
                p_hip[i] = Rk[0, i] * p_ref[k, leg, 0] + Rk[1, i] * p_ref[k, leg, 1] + Rk[2, i] * p_ref[k, leg, 2] \
                    - geom[leg, i]
            q1, q2, q3, reach = leg_ik(p_hip, geom[leg, 3], geom[leg, 4], geom[leg, 5], geom[leg, 6], geom[leg, 7])
            q[k, leg, 0], q[k, leg, 1], q[k, leg, 2] = q1, q2, q3
            ok[k, leg] = 1.0 if reach else 0.0
            angles[0], angles[1], angles[2] = q1, q2, q3
            links = LINKS - 1 if s_ref[k, leg] > 0.5 else LINKS
            rot[:, :] = 0.0
            rot[0, 0] = rot[1, 1] = rot[2, 2] = 1.0
            pos[:] = 0.0
            for i in range(links):
                lp = link_pos[leg, i]
                for a in range(3):
                    pos[a] += rot[a, 0] * lp[0] + rot[a, 1] * lp[1] + rot[a, 2] * lp[2]
                _matmul3(rot, link_rot[leg, i], tmp)
                _axis_rotation(link_axis[leg, i], angles[i], joint)
                _matmul3(tmp, joint, rot)
                m_tot += _add_body(link_inertia[leg, i], rot, pos, h, Io)
        mass[k] = m_tot
        c0, c1, c2 = h[0] / m_tot, h[1] / m_tot, h[2] / m_tot
        com[k, 0], com[k, 1], com[k, 2] = c0, c1, c2
        cc = c0 * c0 + c1 * c1 + c2 * c2
        for a in range(3):  # I_com = I_origin - m (|c|^2 I - c c^T)
            for b in range(3):
                inertia[k, a, b] = Io[a, b] - m_tot * ((cc if a == b else 0.0) - com[k, a] * com[k, b])
    return R, q, ok, mass, com, inertia


@kernel
def _add_body(inertial: np.ndarray, rot: np.ndarray, pos: np.ndarray, h: np.ndarray, Io: np.ndarray) -> float:
    """Adds one body at pose (rot, pos) in B to h (sum of m c) and Io (inertia about the origin,
    parallel-axis theorem); returns its mass. inertial: mass, CoM in the body frame (3), inertia
    about the CoM (xx, xy, yy, xz, yz, zz)."""
    m = inertial[0]
    r0, r1, r2 = _rotate(rot, inertial[1:4])
    c = (pos[0] + r0, pos[1] + r1, pos[2] + r2)
    for a in range(3):
        h[a] += m * c[a]
    xx, xy, yy, xz, yz, zz = inertial[4], inertial[5], inertial[6], inertial[7], inertial[8], inertial[9]
    cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
    for a in range(3):
        # (rot L)[a, :] with L the local inertia, then times rot^T
        r0 = rot[a, 0] * xx + rot[a, 1] * xy + rot[a, 2] * xz
        r1 = rot[a, 0] * xy + rot[a, 1] * yy + rot[a, 2] * yz
        r2 = rot[a, 0] * xz + rot[a, 1] * yz + rot[a, 2] * zz
        for b in range(3):
            Io[a, b] += r0 * rot[b, 0] + r1 * rot[b, 1] + r2 * rot[b, 2] \
                + m * ((cc if a == b else 0.0) - c[a] * c[b])
    return m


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
        _matmul3(Rk, inertia_B[k], tmp)
        for i in range(3):  # G_I = R B_I R^T (Eq. 5.46)
            for j in range(3):
                IG[i, j] = tmp[i, 0] * Rk[j, 0] + tmp[i, 1] * Rk[j, 1] + tmp[i, 2] * Rk[j, 2]
        _inverse3(IG, inv_I)
        com_G = _rotate(Rk, com_B[k])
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
def _rotate(R: np.ndarray, v: np.ndarray) -> tuple[float, float, float]:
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


class WholeBodyKernel:
    """The pinocchio model's leg links packed for `whole_body` (see the module docstring)."""

    def __init__(self, robot: RobotModel):
        model = robot.pin_model
        geom = robot.leg_geometry
        self.geom = np.ascontiguousarray(np.column_stack([geom.hip_offsets, geom.l1, geom.l2, geom.l3,
                                                          np.full(4, geom.r), np.full(4, geom.b_end)]))
        self.link_rot = np.zeros((4, LINKS, 3, 3))
        self.link_pos = np.zeros((4, LINKS, 3))
        self.link_axis = np.zeros((4, LINKS, 3))
        self.link_inertia = np.zeros((4, LINKS, 10))
        names = np.reshape(robot.leg_joint_names, (4, 3))
        for leg in range(4):
            joints = [model.getJointId(n) for n in names[leg]] + [model.getJointId(robot.wheel_joint_names[leg])]
            for i, jid in enumerate(joints):
                assert model.parents[jid] == (1 if i == 0 else joints[i - 1]), "a leg is a chain off the base"
                placement = model.jointPlacements[jid]
                self.link_rot[leg, i] = placement.rotation
                self.link_pos[leg, i] = placement.translation
                self.link_axis[leg, i] = _joint_axis(model, jid)
                self.link_inertia[leg, i] = _pack_inertia(model.inertias[jid])
        self.base_inertia = _pack_inertia(model.inertias[1])
        n = 2
        warm_up((whole_body, (np.zeros((n, 3)), np.zeros((n, 4, 3)) + [0.0, 0.0, -0.3], np.ones((n, 4)),
                              *self.constants())),
                (discrete_dynamics, (np.zeros((n, 3)), np.tile(np.eye(3), (n, 1, 1)), np.tile(np.eye(3), (n, 1, 1)),
                                     np.zeros((n, 3)), np.ones(n), np.zeros((n, 4, 3)), 0.01)),
                (condense, (np.zeros((n, NX, NX)), np.zeros((n, NX, NU)), np.zeros(NX), np.zeros(1, dtype=np.int64),
                            np.array([0, 1, 1], dtype=np.int64), np.zeros((n, NX, 1)))),
                (qp_cost, (np.zeros((n, NX, 1)), np.zeros((n, NX)), np.zeros((n, NX)), np.ones(NX), 1.0,
                           np.array([0, 1, 1], dtype=np.int64))),
                (predict, (np.zeros((n, NX, 1)), np.zeros((n, NX)), np.zeros(1))))

    def constants(self) -> tuple[np.ndarray, ...]:
        """The packed model arguments of `whole_body`, after theta, p_ref and s_ref."""
        return self.geom, self.link_rot, self.link_pos, self.link_axis, self.link_inertia, self.base_inertia

    def compute(self, theta: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray) -> BodyModel:
        """The model of 5.4.1 at each step (`whole_body`): theta (N, 3) the planned orientations, p_ref
        (N, 4, 3) feet in R, s_ref (N, 4) contact (1) or swing (0); float64 C-contiguous writeable
        arrays (anything else is another compiled signature)."""
        R, q, ok, mass, com, inertia = whole_body(theta, p_ref, s_ref, *self.constants())
        return BodyModel(mass, com, inertia, q, ok > 0.5, R)


def _joint_axis(model: pin.Model, jid: int) -> np.ndarray:
    """A revolute joint's unit axis in its own frame, from pinocchio's forward kinematics with that
    joint at 1 rad (any revolute type: RX, unaligned, unbounded)."""
    joint = model.joints[jid]
    q = pin.neutral(model)
    if joint.nq == 2:  # unbounded revolute: (cos, sin)
        q[joint.idx_q:joint.idx_q + 2] = math.cos(1.0), math.sin(1.0)
    else:
        q[joint.idx_q] = 1.0
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    placement = model.jointPlacements[jid]
    motion = placement.actInv(data.liMi[jid])
    axis = pin.log3(motion.rotation)
    assert joint.nv == 1 and abs(np.linalg.norm(axis) - 1.0) < 1e-9 and np.allclose(motion.translation, 0.0)
    return axis


def _pack_inertia(inertia: pin.Inertia) -> np.ndarray:
    """mass, lever (3), inertia about the CoM (xx, xy, yy, xz, yz, zz) of a pinocchio inertia."""
    i = inertia.inertia
    return np.array([inertia.mass, *inertia.lever, i[0, 0], i[0, 1], i[1, 1], i[0, 2], i[1, 2], i[2, 2]])

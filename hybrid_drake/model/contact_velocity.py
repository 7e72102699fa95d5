"""Contact-point position and comprehensive contact-point velocity (thesis 4.3.2, Eq. 4.10, 4.11).

These are the per-leg measurements of the state estimator, all expressed in the world frame
G, relative to the body origin (the IMU sits there):

* ``p_rel``: touch-down point of Eq. 4.4 (hip frame + hip offset), rotated into G.
* ``v_kin``: its velocity relative to the body, ``R (w x p_cp + J qdot)`` (Eq. 4.5 with the
  body-rotation term of the Mini Cheetah estimator).
* ``v_drive``: the driving contribution of Eq. 4.10, the velocity in G of that point when the
  wheel rolls without slipping, so that the body velocity is ``v_drive - v_kin`` (Eq. 4.11).

Signs in our axes. Hip, knee and wheel rotate about the leg's -y axis (URDF axis 0 -1 0);
the body's pitch rate is about +y. A positive wheel velocity moves the bottom of the wheel
towards +x relative to its axle, so on the ground it drives the robot backwards: a robot
driving forwards reads negative wheel velocities (checked against pinocchio in the tests).
With the wheel's spin about -y, sigma = q2dot + q3dot + q4dot, Eq. 4.10 becomes, for a level
body (components along the body's x and y)::

    v_drive = [ -sigma * r_eff,  -qdot1 * b_end,  0 ],   r_eff = r + b_end cos(q1 + roll)

The thesis prints ``(theta_dot C1 + q2dot + q3dot + q4dot) r_eff``: there the body pitch rate is
counted in the driving term, here it is already in ``v_kin`` through ``w x p_cp`` (counting it
twice would be wrong by ``a_end * pitch rate``); and the thesis's r_eff = a_end - b_end sin(q1 + roll)
(Eq. 4.7) is replaced by the rolling radius of the torus tire, r + b_end cos(q1 + roll), which
the two share at zero tilt. In general (any body tilt) the driving term is computed exactly
from the no-slip condition at the true lowest point of the tire, see `wheel_aware_measurements`.

The baseline (the open Mini Cheetah estimator) takes the wheel centre as the contact point and
knows nothing of the wheel's rotation: `wheel_centre_measurements`.
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.model.jit import kernel
from hybrid_drake.model.kinematics import PACKED_SIZE, LegConstants, LegGeometry, wheel_centre_leg


def _vec(a) -> np.ndarray:
    """A float64 C-contiguous 1-D array of a's values (one compiled signature for the kernels)."""
    return np.ascontiguousarray(a, dtype=np.float64).reshape(-1)


@kernel
def rotate_columns(R: np.ndarray, body: np.ndarray) -> np.ndarray:
    """R @ body for a (3, k) block of vectors in B: their components in G."""
    out = np.empty_like(body)
    for j in range(body.shape[1]):
        x, y, z = body[0, j], body[1, j], body[2, j]
        for a in range(3):
            out[a, j] = R[a, 0] * x + R[a, 1] * y + R[a, 2] * z
    return out


@kernel
def wheel_aware_columns(legs: np.ndarray, R_WB: np.ndarray, w_B: np.ndarray, q: np.ndarray, qd: np.ndarray,
                        wheel_rate: np.ndarray) -> np.ndarray:
    """(3, 12) in G, columns [p_rel (4 legs) | v_kin (4) | v_drive (4)] (Eq. 4.4, 4.5, 4.10, 4.11): the
    kernel of `wheel_aware_matrix`. legs: `LegConstants.packed`; q, qd: 12 values, leg-major."""
    wx, wy, wz = w_B[0], w_B[1], w_B[2]
    dx, dy, dz = -R_WB[2, 0], -R_WB[2, 1], -R_WB[2, 2]  # gravity direction in B
    r, b = legs[PACKED_SIZE - 2], legs[PACKED_SIZE - 1]
    out = np.empty((3, 12))
    for i in range(4):
        cx, cy, cz, vx, vy, vz, s1, c1 = wheel_centre_leg(legs, i, q, qd)
        qd1 = qd[3 * i]
        # Eq. 4.4 (body level): p_cp = c + r (0, s1, -c1) - b z; d p_cp / dt = cdot + r qdot1 (0, c1, s1)
        px, py, pz = cx, cy + r * s1, cz - r * c1 - b
        ay, az = r * qd1 * c1, r * qd1 * s1
        # v_kin = w x p_cp + J qdot (Eq. 4.5)
        kx = wy * pz - wz * py + vx
        ky = wz * px - wx * pz + vy + ay
        kz = wx * py - wy * px + vz + az
        # True lowest point of the torus: c + off, off = r u + b down, u = in-plane downward unit vector
        da = dy * c1 + dz * s1
        ux, uy, uz = dx, dy - da * c1, dz - da * s1
        n = r / math.sqrt(ux * ux + uy * uy + uz * uz)
        fx, fy, fz = n * ux + b * dx, n * uy + b * dy, n * uz + b * dz
        ex, ey, ez = px - cx - fx, py - cy - fy, pz - cz - fz  # p_cp - true contact
        # Wheel angular velocity relative to B: qdot1 x - sigma axis, sigma = spin about the leg's -y
        sg = qd[3 * i + 1] + qd[3 * i + 2] + wheel_rate[i]
        Ox, Oy, Oz = qd1, -sg * c1, -sg * s1
        # v_drive = w x (p_cp - true contact) + r qdot1 axis - Omega_rel x off (no slip at the true contact)
        out[0, i], out[1, i], out[2, i] = px, py, pz
        out[0, 4 + i], out[1, 4 + i], out[2, 4 + i] = kx, ky, kz
        out[0, 8 + i] = wy * ez - wz * ey - (Oy * fz - Oz * fy)
        out[1, 8 + i] = wz * ex - wx * ez + ay - (Oz * fx - Ox * fz)
        out[2, 8 + i] = wx * ey - wy * ex + az - (Ox * fy - Oy * fx)
    return rotate_columns(R_WB, out)


@kernel
def wheel_centre_columns(legs: np.ndarray, R_WB: np.ndarray, w_B: np.ndarray, q: np.ndarray,
                         qd: np.ndarray) -> np.ndarray:
    """(3, 8) in G, columns [p_rel (4 legs) | v_rel (4)]: the kernel of `wheel_centre_matrix`."""
    wx, wy, wz = w_B[0], w_B[1], w_B[2]
    out = np.empty((3, 8))
    for i in range(4):
        cx, cy, cz, vx, vy, vz, _, _ = wheel_centre_leg(legs, i, q, qd)
        out[0, i], out[1, i], out[2, i] = cx, cy, cz
        out[0, 4 + i] = wy * cz - wz * cy + vx
        out[1, 4 + i] = wz * cx - wx * cz + vy
        out[2, 4 + i] = wx * cy - wy * cx + vz
    return rotate_columns(R_WB, out)


def wheel_aware_matrix(k: LegConstants, R_WB: np.ndarray, w_B, q, qd, wheel_rate) -> np.ndarray:
    """(3, 12) in G, columns [p_rel (4 legs) | v_kin (4) | v_drive (4)]: `wheel_aware_measurements`
    laid out component-major for the estimator (one row per axis). q, qd: 12 values, leg-major.
    Any sequences of floats; the work is `wheel_aware_columns`."""
    return wheel_aware_columns(k.packed, np.ascontiguousarray(R_WB, dtype=np.float64), _vec(w_B), _vec(q),
                               _vec(qd), _vec(wheel_rate))


def wheel_centre_matrix(k: LegConstants, R_WB: np.ndarray, w_B, q, qd) -> np.ndarray:
    """(3, 8) in G, columns [p_rel (4 legs) | v_rel (4)]: `wheel_centre_measurements` component-major."""
    return wheel_centre_columns(k.packed, np.ascontiguousarray(R_WB, dtype=np.float64), _vec(w_B), _vec(q),
                                _vec(qd))


def wheel_aware_measurements(geom: LegGeometry, R_WB: np.ndarray, w_B: np.ndarray, q: np.ndarray,
                             qd: np.ndarray, wheel_rate: np.ndarray):
    """(p_rel, v_kin, v_drive), each (4, 3) in G, for the wheel-aware filter (Eq. 4.4, 4.5, 4.10, 4.11).

    R_WB: body orientation; w_B: body angular velocity in B; q, qd: (4, 3) leg joint angles and
    rates; wheel_rate: (4,) wheel joint velocities q4dot.

    p_cp (Eq. 4.4) is a point fixed in the leg: hip offset + touchdown_point(q). ``v_kin`` is
    its velocity relative to the body, ``w x p_cp + J qdot`` (J of Eq. 4.6 = d p_cp / dq). The
    material point of the tire at the true contact (the tire's lowest point along gravity,
    which leaves p_cp when the body tilts) has zero velocity; solving that for the body
    velocity v and setting ``v_drive = v + v_kin`` gives the velocity in G of p_cp while rolling.
    """
    m = wheel_aware_matrix(LegConstants(geom), R_WB, w_B, np.ravel(q), np.ravel(qd), wheel_rate)
    return m[:, 0:4].T, m[:, 4:8].T, m[:, 8:12].T


def wheel_centre_measurements(geom: LegGeometry, R_WB: np.ndarray, w_B: np.ndarray, q: np.ndarray,
                              qd: np.ndarray):
    """(p_rel, v_rel), each (4, 3) in G: the baseline's contact point, the wheel centre.

    The open Mini Cheetah estimator: foot position relative to the body and its velocity
    relative to the body, ``R (w x p + J qdot)``, with the end effector taken as a point
    (Eq. 4.4 and 4.6 with a_end = b_end = 0) and no wheel rotation.
    """
    m = wheel_centre_matrix(LegConstants(geom), R_WB, w_B, np.ravel(q), np.ravel(qd))
    return m[:, 0:4].T, m[:, 4:8].T


def rolling_radius(geom: LegGeometry, q1: np.ndarray, roll: float) -> np.ndarray:
    """Rolling radius of the torus tire at tilt q1 + roll: r + b_end cos(q1 + roll) (our r_eff of Eq. 4.10)."""
    return geom.r + geom.b_end * np.cos(np.asarray(q1) + roll)

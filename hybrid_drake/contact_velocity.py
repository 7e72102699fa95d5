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

import numpy as np

from hybrid_drake.kinematics import LegGeometry


def _trig(q: np.ndarray):
    q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2]
    s1, c1 = np.sin(q1), np.cos(q1)
    s2, c2 = np.sin(q2), np.cos(q2)
    s23, c23 = np.sin(q2 + q3), np.cos(q2 + q3)
    return s1, c1, s2, c2, s23, c23


def _centre_and_jacobian(geom: LegGeometry, q: np.ndarray):
    """Wheel centre in the body frame (4, 3) and the wheel-centre Jacobian (4, 3, 3), Eq. 4.6 with r = 0."""
    s1, c1, s2, c2, s23, c23 = _trig(q)
    l1, l2, l3 = geom.l1, geom.l2, geom.l3
    h = l3 * c23 + l2 * c2
    dh2 = -l3 * s23 - l2 * s2
    dh3 = -l3 * s23
    x = l3 * s23 + l2 * s2
    c = np.empty((4, 3))
    c[:, 0] = x
    c[:, 1] = l1 * c1 + h * s1
    c[:, 2] = l1 * s1 - h * c1
    c += geom.hip_offsets
    J = np.zeros((4, 3, 3))
    J[:, 0, 1] = h
    J[:, 0, 2] = l3 * c23
    J[:, 1, 0] = -l1 * s1 + h * c1
    J[:, 1, 1] = dh2 * s1
    J[:, 1, 2] = dh3 * s1
    J[:, 2, 0] = l1 * c1 + h * s1
    J[:, 2, 1] = -dh2 * c1
    J[:, 2, 2] = -dh3 * c1
    return c, J, s1, c1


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
    r, b = geom.r, geom.b_end
    c_B, Jc, s1, c1 = _centre_and_jacobian(geom, q)
    axis = np.zeros((4, 3))  # wheel spin axis (+y of the leg after the abad rotation)
    axis[:, 1] = c1
    axis[:, 2] = s1
    down = -R_WB[2]  # gravity direction in B
    # Eq. 4.4 (body level): p_cp = c + r * (0, s1, -c1) - b z
    p_cp = c_B.copy()
    p_cp[:, 1] += r * s1
    p_cp[:, 2] -= r * c1 + b
    # True lowest point of the torus for this tilt: c + r u + b down, u = in-plane downward unit vector.
    u = down - (axis @ down)[:, None] * axis
    u /= np.sqrt(np.einsum("ij,ij->i", u, u))[:, None]
    off_true = r * u + b * down  # true contact - centre
    qd1 = qd[:, 0]
    sigma = qd[:, 1] + qd[:, 2] + wheel_rate  # wheel spin about the leg's -y axis, relative to B
    Jq = np.einsum("lij,lj->li", Jc, qd)  # wheel-centre velocity relative to B
    Jq_cp = Jq + (r * qd1)[:, None] * axis  # d p_cp / dt = J qdot (the r terms of Eq. 4.6)
    omega_rel = -sigma[:, None] * axis  # wheel angular velocity relative to B
    omega_rel[:, 0] += qd1
    v_kin_B = np.cross(w_B, p_cp) + Jq_cp
    p_true = c_B + off_true
    v_drive_B = np.cross(w_B, p_cp - p_true) + Jq_cp - Jq - np.cross(omega_rel, off_true)
    RT = R_WB.T
    return p_cp @ RT, v_kin_B @ RT, v_drive_B @ RT


def wheel_centre_measurements(geom: LegGeometry, R_WB: np.ndarray, w_B: np.ndarray, q: np.ndarray,
                              qd: np.ndarray):
    """(p_rel, v_rel), each (4, 3) in G: the baseline's contact point, the wheel centre.

    The open Mini Cheetah estimator: foot position relative to the body and its velocity
    relative to the body, ``R (w x p + J qdot)``, with the end effector taken as a point
    (Eq. 4.4 and 4.6 with a_end = b_end = 0) and no wheel rotation.
    """
    c_B, Jc, _, _ = _centre_and_jacobian(geom, q)
    v_B = np.cross(w_B, c_B) + np.einsum("lij,lj->li", Jc, qd)
    RT = R_WB.T
    return c_B @ RT, v_B @ RT


def rolling_radius(geom: LegGeometry, q1: np.ndarray, roll: float) -> np.ndarray:
    """Rolling radius of the torus tire at tilt q1 + roll: r + b_end cos(q1 + roll) (our r_eff of Eq. 4.10)."""
    return geom.r + geom.b_end * np.cos(np.asarray(q1) + roll)

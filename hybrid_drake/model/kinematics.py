"""Leg kinematics with the wheel as end effector (thesis 4.2), all four legs at once.

Arrays are per leg in the order FR, FL, HR, HL: joint angles `q` are (4, 3) as
(abad q1, hip q2, knee q3); points are (4, 3) in the hip frame, i.e. relative to the abad
joint with the body's axes (the thesis's relative frame when the body is level).
Axis convention (the URDF's): abad about +x, hip and knee about -y, so that Eq. 4.4 holds
with the joint angles as they are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hybrid_drake.model.jit import kernel


@dataclass(frozen=True)
class LegGeometry:
    """Leg dimensions, read from the URDF by `robot_model` (never typed in)."""

    hip_offsets: np.ndarray  # (4, 3) abad joint positions in the body frame, m
    l1: np.ndarray  # (4,) signed lateral offset abad -> wheel plane (+ left), m
    l2: np.ndarray  # (4,) thigh length, m
    l3: np.ndarray  # (4,) shank length (knee -> wheel centre), m
    a_end: float  # wheel radius, m
    b_end: float  # tire rim radius, m

    @property
    def r(self) -> float:
        """Last link of the chain to the touch-down point, r = a_end - b_end (Eq. 4.4)."""
        return self.a_end - self.b_end


def _trig(q: np.ndarray):
    q1, q2, q3 = q[:, 0], q[:, 1], q[:, 2]
    return np.sin(q1), np.cos(q1), np.sin(q2), np.cos(q2), np.sin(q2 + q3), np.cos(q2 + q3)


def touchdown_point(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Touch-down point p_cp of each wheel on flat ground, hip frame (Eq. 4.4)."""
    s1, c1, s2, c2, s23, c23 = _trig(q)
    l1, l2, l3, r = geom.l1, geom.l2, geom.l3, geom.r
    h = l3 * c23 + l2 * c2 + r  # leg length in the wheel plane, down to the tire-circle centre
    return np.stack([l3 * s23 + l2 * s2, l1 * c1 + h * s1, l1 * s1 - h * c1 - geom.b_end], axis=1)


def wheel_center(geom: LegGeometry, q: np.ndarray) -> np.ndarray:
    """Wheel centre in the hip frame: Eq. 4.4 with a_end = b_end = 0 (the baseline's contact point)."""
    s1, c1, s2, c2, s23, c23 = _trig(q)
    h = geom.l3 * c23 + geom.l2 * c2
    return np.stack([geom.l3 * s23 + geom.l2 * s2, geom.l1 * c1 + h * s1, geom.l1 * s1 - h * c1], axis=1)


def jacobian(geom: LegGeometry, q: np.ndarray, r: float | None = None) -> np.ndarray:
    """d p_cp / d q for each leg, (4, 3, 3) (Eq. 4.6).

    As printed, Eq. 4.6 puts the end-effector terms r C1 and r S1 in the first row; the
    derivative of Eq. 4.4 has them in the first column (d/dq1 of the y and z rows), which is
    what this returns and what the finite-difference test checks. `r=0` gives the
    wheel-centre Jacobian of the baseline.
    """
    s1, c1, s2, c2, s23, c23 = _trig(q)
    l1, l2, l3 = geom.l1, geom.l2, geom.l3
    r = geom.r if r is None else r
    h = l3 * c23 + l2 * c2 + r
    dh2 = -l3 * s23 - l2 * s2
    dh3 = -l3 * s23
    J = np.zeros((q.shape[0], 3, 3))
    J[:, 0, 1] = l3 * c23 + l2 * c2
    J[:, 0, 2] = l3 * c23
    J[:, 1, 0] = -l1 * s1 + h * c1
    J[:, 1, 1] = dh2 * s1
    J[:, 1, 2] = dh3 * s1
    J[:, 2, 0] = l1 * c1 + h * s1
    J[:, 2, 1] = -dh2 * c1
    J[:, 2, 2] = -dh3 * c1
    return J


def inverse_kinematics(geom: LegGeometry, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles putting each touch-down point at p (4, 3), hip frame; inverse of Eq. 4.4.

    Returns (q (4, 3), reachable (4,) bool). The knee branch is q3 > 0 (knee bends
    backwards, as on the robot). A target out of reach is clamped to the nearest reachable
    leg length and flagged; the result is never NaN.
    """
    p = np.asarray(p, dtype=float)
    l1, l2, l3, r = geom.l1, geom.l2, geom.l3, geom.r
    y, zp = p[:, 1], p[:, 2] + geom.b_end
    reachable = np.ones(p.shape[0], dtype=bool)
    # (y, z') is (l1, -h) rotated by q1 about x.
    h_sq = y**2 + zp**2 - l1**2
    reachable &= h_sq > (r + 1e-6) ** 2
    h = np.sqrt(np.maximum(h_sq, (r + 1e-6) ** 2))
    q1 = np.arctan2(zp, y) - np.arctan2(-h, l1)
    q1 = (q1 + np.pi) % (2 * np.pi) - np.pi
    # Planar two-link problem in the wheel plane, angles measured from -z towards +x.
    x, d = p[:, 0], h - r
    dist_sq = x**2 + d**2
    cos3 = (dist_sq - l2**2 - l3**2) / (2 * l2 * l3)
    reachable &= np.abs(cos3) <= 1.0
    q3 = np.arccos(np.clip(cos3, -1.0, 1.0))
    q2 = np.arctan2(x, d) - np.arctan2(l3 * np.sin(q3), l2 + l3 * np.cos(q3))
    return np.stack([q1, q2, q3], axis=1), reachable


# Layout of `LegConstants.packed`: per leg (hip offset x, y, z, l1, l2, l3), then r and b_end.
LEG_STRIDE = 6
PACKED_SIZE = 4 * LEG_STRIDE + 2


class LegConstants:
    """The leg geometry packed once per estimator for the per-tick kernels: `packed` (PACKED_SIZE,)
    float64, and the same figures as plain floats (hip, l1, l2, l3, r, b)."""

    def __init__(self, geom: LegGeometry):
        self.hip = [tuple(float(v) for v in row) for row in geom.hip_offsets]
        self.l1, self.l2, self.l3 = (tuple(float(v) for v in a) for a in (geom.l1, geom.l2, geom.l3))
        self.r, self.b = float(geom.r), float(geom.b_end)
        legs = [[*self.hip[i], self.l1[i], self.l2[i], self.l3[i]] for i in range(4)]
        self.packed = np.array([v for leg in legs for v in leg] + [self.r, self.b])


@kernel
def wheel_centre_leg(legs: np.ndarray, i: int, q: np.ndarray, qd: np.ndarray):
    """Leg i's wheel centre c in B and its velocity relative to B, J_c qdot (Eq. 4.4 / 4.6 with
    r = 0), with sin q1, cos q1: (cx, cy, cz, vx, vy, vz, s1, c1). legs: `LegConstants.packed`;
    q, qd: 12 values, leg-major."""
    q1, q2, q3 = q[3 * i], q[3 * i + 1], q[3 * i + 2]
    qd1, qd2, qd3 = qd[3 * i], qd[3 * i + 1], qd[3 * i + 2]
    q23, qd23 = q2 + q3, qd2 + qd3
    s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
    s23, c23 = math.sin(q23), math.cos(q23)
    o = LEG_STRIDE * i
    hx, hy, hz, l1, l2, l3 = legs[o], legs[o + 1], legs[o + 2], legs[o + 3], legs[o + 4], legs[o + 5]
    h = l3 * c23 + l2 * c2  # leg length in the wheel plane
    hd = -(l3 * s23 * qd23 + l2 * s2 * qd2)
    return (l3 * s23 + l2 * s2 + hx, l1 * c1 + h * s1 + hy, l1 * s1 - h * c1 + hz,
            l3 * c23 * qd23 + l2 * c2 * qd2, (h * c1 - l1 * s1) * qd1 + hd * s1, (l1 * c1 + h * s1) * qd1 - hd * c1,
            s1, c1)


def wheel_centre_scalar(k: LegConstants, i: int, q, qd):
    """Wheel centre c in B and its velocity relative to B, J_c qdot (Eq. 4.4 / 4.6 with r = 0), leg i,
    as ((cx, cy, cz), (vx, vy, vz), s1, c1): `wheel_centre_leg` from Python (q, qd: 12 values); a
    test keeps it equal to `wheel_center` and `jacobian(r=0)`."""
    cx, cy, cz, vx, vy, vz, s1, c1 = wheel_centre_leg(k.packed, int(i), np.ascontiguousarray(q, dtype=float),
                                                      np.ascontiguousarray(qd, dtype=float))
    return (cx, cy, cz), (vx, vy, vz), s1, c1

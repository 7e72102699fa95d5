"""The `estimated_state` contract: what the StateEstimator (thesis 4.3) publishes and every later
block of Figure 5.1 reads, instead of the plant's state. Frames and units are stated here once.

Layout (31 numbers, `EstimatedState` namedview):
  x, y, z            position of the body origin in G, m
  vx, vy, vz         its velocity in G, m/s
  qw, qx, qy, qz     orientation of B in G as a unit quaternion (w first)
  roll, pitch, yaw   the same orientation as the thesis's Euler angles, G_R_B = Rz(yaw) Ry(pitch) Rx(roll)
                     (Eq. 4.1), rad; pitch in [-pi/2, pi/2]
  wx_G, wy_G, wz_G   angular velocity of B in G, expressed in G, rad/s (omega of Eq. 4.2)
  wx_B, wy_B, wz_B   the same angular velocity expressed in B (the gyroscope's frame), rad/s
  cp_<leg>_x/y/z     contact point of each wheel (FR, FL, HR, HL) in G, m (Eq. 4.4 mapped to G)
All zero but qw = 1 until the estimator's first valid sample.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.containers import namedview

LEGS = ("FR", "FL", "HR", "HL")
ESTIMATED_STATE_FIELDS = (["x", "y", "z", "vx", "vy", "vz", "qw", "qx", "qy", "qz", "roll", "pitch", "yaw",
                           "wx_G", "wy_G", "wz_G", "wx_B", "wy_B", "wz_B"]
                          + [f"cp_{leg}_{a}" for leg in LEGS for a in "xyz"])
ESTIMATE_SIZE = len(ESTIMATED_STATE_FIELDS)
EstimatedState = namedview("EstimatedState", ESTIMATED_STATE_FIELDS)

POSITION = slice(0, 3)
VELOCITY = slice(3, 6)
QUATERNION = slice(6, 10)
RPY = slice(10, 13)
ANGULAR_VELOCITY_G = slice(13, 16)
ANGULAR_VELOCITY_B = slice(16, 19)
CONTACT_POINTS = slice(19, 31)
assert CONTACT_POINTS.stop == ESTIMATE_SIZE


def rpy_from_rotation(R: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw with R = Rz(yaw) Ry(pitch) Rx(roll) (Eq. 4.1)."""
    pitch = math.asin(max(-1.0, min(1.0, -float(R[2, 0]))))
    roll = math.atan2(float(R[2, 1]), float(R[2, 2]))
    yaw = math.atan2(float(R[1, 0]), float(R[0, 0]))
    return np.array([roll, pitch, yaw])


def initial_estimate() -> np.ndarray:
    """What is published before the first valid sample: at the origin, level, still."""
    out = np.zeros(ESTIMATE_SIZE)
    out[QUATERNION.start] = 1.0
    return out

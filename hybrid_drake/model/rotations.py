"""Rotations of the thesis's conventions, in one place: G_R_B from the Euler angles of Eq. 4.1
(a scalar form for the per-tick paths, a batched one for the horizon) and from the estimator's
(w, x, y, z) quaternion. The scalar forms are kernels (hybrid_drake/model/jit.py), callable from Python
and from other kernels (float64 arrays, or tuples of floats)."""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.model.jit import kernel


@kernel
def rotation_rpy(rpy: np.ndarray) -> np.ndarray:
    """G_R_B = R_z(yaw) R_y(pitch) R_x(roll) (Eq. 4.1)."""
    cr, sr = math.cos(rpy[0]), math.sin(rpy[0])
    cp, sp = math.cos(rpy[1]), math.sin(rpy[1])
    cy, sy = math.cos(rpy[2]), math.sin(rpy[2])
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def rotation_rpy_batch(theta: np.ndarray) -> np.ndarray:
    """G_R_B = Rz(yaw) Ry(pitch) Rx(roll) (Eq. 4.1) for each row of theta (..., 3) -> (..., 3, 3)."""
    theta = np.asarray(theta, dtype=float)
    sr, cr = np.sin(theta[..., 0]), np.cos(theta[..., 0])
    sp, cp = np.sin(theta[..., 1]), np.cos(theta[..., 1])
    sy, cy = np.sin(theta[..., 2]), np.cos(theta[..., 2])
    R = np.empty(theta.shape[:-1] + (3, 3))
    R[..., 0, 0] = cy * cp
    R[..., 0, 1] = cy * sp * sr - sy * cr
    R[..., 0, 2] = cy * sp * cr + sy * sr
    R[..., 1, 0] = sy * cp
    R[..., 1, 1] = sy * sp * sr + cy * cr
    R[..., 1, 2] = sy * sp * cr - cy * sr
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * sr
    R[..., 2, 2] = cp * cr
    return R


@kernel
def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """R_WB from a unit quaternion (w, x, y, z)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])

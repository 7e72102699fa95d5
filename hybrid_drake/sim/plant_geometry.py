"""Ground truth from the plant's logged state, for evaluation only (never for the controller)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hybrid_drake.model.kinematics import LegGeometry


def rotation_from_quaternion(q_wxyz: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices of unit quaternions (w, x, y, z)."""
    q = q_wxyz / np.linalg.norm(q_wxyz, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], axis=1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], axis=1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)], axis=1)


def feet_in_world(geom: LegGeometry, q_plant: np.ndarray,
                  touchdown: Callable[[LegGeometry, np.ndarray], np.ndarray]) -> np.ndarray:
    """(N, 4, 3) touch-down points in G from plant positions (N, 7 + 16: quaternion, xyz, joints in
    RobotModel order, 4 per leg with the wheel last)."""
    R = rotation_from_quaternion(q_plant[:, :4])
    legs = q_plant[:, 7:].reshape(-1, 4, 4)[:, :, :3]
    out = np.empty((len(q_plant), 4, 3))
    for k in range(len(q_plant)):
        out[k] = (touchdown(geom, legs[k]) + geom.hip_offsets) @ R[k].T + q_plant[k, 4:7]
    return out

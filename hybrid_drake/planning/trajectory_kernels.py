"""The state trajectory X_ref of the trajectory planner (thesis 5.1.2, Eq. 5.11-5.14) as a compiled
kernel (hybrid_drake/jit.py, issue 10): trajectory_planner.state_trajectory's arithmetic, which stays
the reference the tests hold it to (tests/test_planning_kernels.py)."""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.jit import kernel


@kernel
def state_trajectory_k(theta0: np.ndarray, p0: np.ndarray, theta_dot_pose: np.ndarray, p_dot_pose: np.ndarray,
                       v_yaw: np.ndarray, heading0: float, yaw_rate: float, n: int, dt: float) -> np.ndarray:
    """X_ref (n, 12) of Eq. 5.7 by Eq. 5.11-5.14 (trajectory_planner.state_trajectory): each step the
    velocity integrated exactly over dt along the arc of the yaw rate, omega = R'(theta) theta_dot (Eq. 4.2)."""
    theta_dot = theta_dot_pose.copy()
    theta_dot[2] += yaw_rate  # Eq. 5.11
    x = np.empty((n, 12))
    p = p0.copy()
    a = yaw_rate * dt
    if abs(a) < 1e-9:  # trajectory_planner._arc_increment
        sa, ca = dt, 0.5 * a * dt
    else:
        sa, ca = math.sin(a) / yaw_rate, (1.0 - math.cos(a)) / yaw_rate
    l0, l1 = sa * v_yaw[0] - ca * v_yaw[1], ca * v_yaw[0] + sa * v_yaw[1]
    for k in range(n):
        heading = heading0 + yaw_rate * k * dt
        c, s = math.cos(heading), math.sin(heading)
        inc = (c * l0 - s * l1, s * l0 + c * l1, 0.0)
        for j in range(3):
            p[j] = p[j] + inc[j] + p_dot_pose[j] * dt  # Eq. 5.13, exact
            x[k, j] = theta0[j] + theta_dot[j] * ((k + 1) * dt)
            x[k, 3 + j] = p[j]
        cp, sp = math.cos(x[k, 1]), math.sin(x[k, 1])
        cy, sy = math.cos(x[k, 2]), math.sin(x[k, 2])
        x[k, 6] = cp * cy * theta_dot[0] + -sy * theta_dot[1] + 0.0 * theta_dot[2]
        x[k, 7] = cp * sy * theta_dot[0] + cy * theta_dot[1] + 0.0 * theta_dot[2]
        x[k, 8] = -sp * theta_dot[0] + 0.0 * theta_dot[1] + 1.0 * theta_dot[2]
        c, s = math.cos(heading + yaw_rate * dt), math.sin(heading + yaw_rate * dt)  # Eq. 5.12 at t_{k+1}
        x[k, 9] = p_dot_pose[0] + (c * v_yaw[0] - s * v_yaw[1])
        x[k, 10] = p_dot_pose[1] + (s * v_yaw[0] + c * v_yaw[1])
        x[k, 11] = p_dot_pose[2] + 0.0
    return x

"""State trajectory and state command of the driving-stepping behaviour (thesis 5.1.2).

Angles are the thesis's roll, pitch, yaw (Eq. 4.1); positions and velocities in G. The input
modifier's velocities are in the yaw frame; Eq. 5.2's rotation R_z(psi) into G is applied here
with the tracked heading psi (the direction of travel, without the yaw pose offset), step by
step along the horizon, so a yaw rate bends the planned path into an arc.

Two places differ from the equations as printed, both on purpose:
- Eq. 5.14 starts x_0 with zero velocities, so Eq. 5.13 would give p_1 = p_0 and delay the whole
  trajectory by one step. Here x_0 carries the velocities of Eq. 5.11/5.12 at k = 0, and each step
  integrates the velocity exactly over dt (also along the arc of a constant yaw rate), so
  X_ref[k] is the pose at t + (k + 1) dt.
- Eq. 4.2's R' as printed lacks the -sin(pitch) entry of the exact map from Euler rates to omega;
  euler_rate_matrix has it (the two agree for a level body).
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.config.locomotion_config import PlannerConfig


def rot_z(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def euler_rate_matrix(rpy: np.ndarray) -> np.ndarray:
    """R' of Eq. 4.2: omega (in G) = R' (roll, pitch, yaw)_dot, with the exact -sin(pitch) entry."""
    cp, sp = math.cos(rpy[1]), math.sin(rpy[1])
    cy, sy = math.cos(rpy[2]), math.sin(rpy[2])
    return np.array([[cp * cy, -sy, 0.0], [cp * sy, cy, 0.0], [-sp, 0.0, 1.0]])


def yaw_to_global(v_yaw: np.ndarray, heading: float) -> np.ndarray:
    """Eq. 5.2: a yaw-frame xy vector (2,) as a G vector (3,), z = 0."""
    c, s = math.cos(heading), math.sin(heading)
    return np.array([c * v_yaw[0] - s * v_yaw[1], s * v_yaw[0] + c * v_yaw[1], 0.0])


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def update_track(cfg: PlannerConfig, p_track: np.ndarray, heading: float, v_xy: np.ndarray, yaw_rate: float,
                 p_est: np.ndarray, yaw_est: float, yaw_off: float, dt: float) -> tuple[np.ndarray, float]:
    """Eq. 5.9: integrate the commanded velocity (G, xy) and yaw rate, clamped to the estimate.

    p_track stays within track_distance (xy, Euclidean) of the estimated position. The heading
    (direction of travel) plus the yaw pose offset is the planned body yaw; it stays within
    track_angle of the estimated yaw, and is returned next to the estimate's branch of the
    angle (never 2 pi away from it).
    """
    p = p_track + v_xy * dt
    err = p - p_est
    dist = float(np.hypot(*err))
    if dist > cfg.track_distance:
        p = p_est + err * (cfg.track_distance / dist)
    e = wrap_angle(heading + yaw_rate * dt + yaw_off - yaw_est)
    e = min(cfg.track_angle, max(-cfg.track_angle, e))
    return p, yaw_est + e - yaw_off


def update_compensation(cfg: PlannerConfig, integral: np.ndarray, rp_desired: np.ndarray, rp_est: np.ndarray,
                        dt: float) -> np.ndarray:
    """Leaky integral (phi^int, theta^int) of the roll/pitch error, for Eq. 5.10."""
    leak = math.exp(-dt / cfg.comp_time_constant)
    return leak * integral + cfg.comp_gain * (rp_desired - rp_est) * dt


def compensation(cfg: PlannerConfig, integral: np.ndarray, v_cmd: np.ndarray) -> np.ndarray:
    """Eq. 5.10: theta^comp = alpha (phi^int, theta^int, 0), alpha = |v_d + v_g| / comp_speed, bounded."""
    alpha = float(np.linalg.norm(v_cmd)) / cfg.comp_speed
    rp = np.clip(alpha * integral, -cfg.comp_max, cfg.comp_max)
    return np.array([rp[0], rp[1], 0.0])


def _arc_increment(v_yaw: np.ndarray, heading: float, yaw_rate: float, dt: float) -> np.ndarray:
    """Integral over [0, dt] of R_z(heading + yaw_rate s) v ds (G, z = 0): exact on an arc."""
    a = yaw_rate * dt
    if abs(a) < 1e-9:
        sa, ca = dt, 0.5 * a * dt
    else:
        sa, ca = math.sin(a) / yaw_rate, (1.0 - math.cos(a)) / yaw_rate
    local = np.array([sa * v_yaw[0] - ca * v_yaw[1], ca * v_yaw[0] + sa * v_yaw[1]])
    return yaw_to_global(local, heading)


def state_trajectory(theta0: np.ndarray, p0: np.ndarray, theta_dot_pose: np.ndarray, p_dot_pose: np.ndarray,
                     v_yaw: np.ndarray, heading0: float, yaw_rate: float, n: int, dt: float) -> np.ndarray:
    """X_ref (n, 12) of Eq. 5.7 by Eq. 5.11-5.14: rows (theta, p, omega in G, p_dot) at t + (k + 1) dt.

    theta0, p0: x_0 of Eq. 5.14 (track + pose + compensation). theta_dot_pose, p_dot_pose: pose
    rates (held over the horizon, as Eq. 5.4/5.5 do while the offset moves). v_yaw: v_g + v_d in the
    yaw frame (2,); heading0: the tracked heading that rotates it (Eq. 5.2) and turns at yaw_rate.
    """
    theta_dot = theta_dot_pose + np.array([0.0, 0.0, yaw_rate])  # Eq. 5.11
    x = np.empty((n, 12))
    p = np.array(p0, dtype=float)
    for k in range(n):
        heading = heading0 + yaw_rate * k * dt
        p = p + _arc_increment(v_yaw, heading, yaw_rate, dt) + p_dot_pose * dt  # Eq. 5.13, exact
        theta = theta0 + theta_dot * ((k + 1) * dt)
        x[k, 0:3] = theta
        x[k, 3:6] = p
        x[k, 6:9] = euler_rate_matrix(theta) @ theta_dot
        x[k, 9:12] = p_dot_pose + yaw_to_global(v_yaw, heading + yaw_rate * dt)  # Eq. 5.12 at t_{k+1}
    return x


def state_command(theta0: np.ndarray, p0: np.ndarray, theta_dot: np.ndarray, p_dot: np.ndarray, a_yaw: float,
                  a_cmd: np.ndarray, dt: float) -> np.ndarray:
    """x_cmd of Eq. 5.15 (18): (theta, p, theta_dot, p_dot, theta_ddot, p_ddot) one step dt ahead.

    theta0, p0 exclude the compensation (as printed); a_cmd = a_g^cmd + a_d^cmd in G (Eq. 5.2).
    """
    return np.concatenate([theta0 + theta_dot * dt, p0 + p_dot * dt, theta_dot, p_dot, [0.0, 0.0, a_yaw], a_cmd])

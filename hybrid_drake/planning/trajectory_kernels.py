"""The trajectory planner's driving-stepping plan (thesis 5.1.2, Eq. 5.9-5.15) as compiled kernels
(hybrid_drake/model/jit.py, issue 10), which trajectory_contact_system.planner_tick calls: the arithmetic of
trajectory_planner.py's numpy functions, the reference the tests hold these to (tests/
test_planning_kernels.py rebuilds planner_tick's driving-stepping part from them). PlannerConfig's
values packed once by `pack_track_config`."""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.config.locomotion_config import PlannerConfig
from hybrid_drake.model.jit import kernel
from hybrid_drake.planning.gait_kernels import contact_trajectory_k, leg_phases_k

# pack_track_config's layout.
_TRACK_DIST, _TRACK_ANGLE, _COMP_TC, _COMP_GAIN, _COMP_SPEED, _COMP_MAX = range(6)
# planner state (trajectory_contact_system's layout) and ModifiedCommand fields read here.
_S_TRACK, _S_HEADING, _S_INTEGRAL, _S_GROUND, _S_GAIT = 1, 3, 4, 6, 7
_A_DRIVE, _A_STEP, _A_YAW, _V_DRIVE, _V_STEP, _V_YAW, _RPY_OFF, _H_OFF, _RPY_RATE, _H_RATE = 0, 2, 4, 5, 7, 9, 10, 13, \
    14, 17


def pack_track_config(cfg: PlannerConfig) -> np.ndarray:
    return np.array([cfg.track_distance, cfg.track_angle, cfg.comp_time_constant, cfg.comp_gain, cfg.comp_speed,
                     cfg.comp_max], dtype=float)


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


@kernel
def _yaw_to_global(x: float, y: float, heading: float, out: np.ndarray) -> None:
    """Eq. 5.2 (trajectory_planner.yaw_to_global) into out (3)."""
    c, s = math.cos(heading), math.sin(heading)
    out[0], out[1], out[2] = c * x - s * y, s * x + c * y, 0.0


@kernel
def driving_plan_k(pk: np.ndarray, gc: np.ndarray, state: np.ndarray, new: np.ndarray, cmd: np.ndarray,
                   est: np.ndarray, target: np.ndarray, default_height: float, low: float, low_rate: float, n: int,
                   dt_tick: float, t: float, settling: bool, behavior: float) -> tuple[np.ndarray, np.ndarray]:
    """planner_tick's driving-stepping plan: (new planner state, packed BodyPlan) from the previous state,
    the new one with its gait already advanced, the modified command (finite) and the estimate.
    Eq. 5.9 track and heading, Eq. 5.10 compensation, the ground under the contact wheels, S_ref,
    X_ref (Eq. 5.11-5.14) and x_cmd (Eq. 5.15). low, low_rate: the jump's lowered pose (planner_tick)."""
    new = new.copy()
    heading = new[_S_HEADING]
    if not state[0] < 0.5:
        # Eq. 5.9 (trajectory_planner.update_track) with v_g + v_d in G.
        v1, v2 = np.empty(3), np.empty(3)
        _yaw_to_global(cmd[_V_STEP], cmd[_V_STEP + 1], heading, v1)
        _yaw_to_global(cmd[_V_DRIVE], cmd[_V_DRIVE + 1], heading, v2)
        px = state[_S_TRACK] + (v1[0] + v2[0]) * dt_tick
        py = state[_S_TRACK + 1] + (v1[1] + v2[1]) * dt_tick
        ex, ey = px - est[0], py - est[1]
        dist = math.hypot(ex, ey)
        if dist > pk[_TRACK_DIST]:
            px, py = est[0] + ex * (pk[_TRACK_DIST] / dist), est[1] + ey * (pk[_TRACK_DIST] / dist)
        e = (heading + cmd[_V_YAW] * dt_tick + cmd[_RPY_OFF + 2] - est[12] + math.pi) % (2.0 * math.pi) - math.pi
        e = min(pk[_TRACK_ANGLE], max(-pk[_TRACK_ANGLE], e))
        new[_S_TRACK], new[_S_TRACK + 1], new[_S_HEADING] = px, py, est[12] + e - cmd[_RPY_OFF + 2]
        heading = new[_S_HEADING]
        leak = math.exp(-dt_tick / pk[_COMP_TC])  # trajectory_planner.update_compensation
        for j in range(2):
            new[_S_INTEGRAL + j] = leak * state[_S_INTEGRAL + j] + pk[_COMP_GAIN] * (cmd[_RPY_OFF + j] - est[10 + j]) \
                * dt_tick
    gait = new[_S_GAIT:_S_GAIT + 10].copy()
    contact, sub, stance_s, swing_s = leg_phases_k(gait)
    # Flat ground under the rolling wheels; not while settling from a flight with the wheels maybe
    # still in the air (falling faster than 0.3 m/s).
    landed = not settling or abs(est[5]) < 0.3
    if not state[0] < 0.5 and landed:
        total, count = 0.0, 0
        for i in range(4):
            if contact[i] > 0.5:
                total += est[19 + 3 * i + 2]
                count += 1
        if count > 0:
            new[_S_GROUND] = total / count
    s_ref, dt = contact_trajectory_k(gc, gait, target, n)
    v_step, v_drive, a_step, a_drive = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    _yaw_to_global(cmd[_V_STEP], cmd[_V_STEP + 1], heading, v_step)
    _yaw_to_global(cmd[_V_DRIVE], cmd[_V_DRIVE + 1], heading, v_drive)
    _yaw_to_global(cmd[_A_STEP], cmd[_A_STEP + 1], heading, a_step)
    _yaw_to_global(cmd[_A_DRIVE], cmd[_A_DRIVE + 1], heading, a_drive)
    theta_pose = cmd[_RPY_OFF:_RPY_OFF + 3].copy()  # Eq. 5.3 with theta_def = 0, on the track heading
    theta_pose[2] += heading
    p_pose = np.array([new[_S_TRACK], new[_S_TRACK + 1], new[_S_GROUND] + default_height + cmd[_H_OFF] + low])
    p_dot_pose = np.array([0.0, 0.0, cmd[_H_RATE] + low_rate])
    rpy_rate = cmd[_RPY_RATE:_RPY_RATE + 3].copy()
    # Eq. 5.10 (trajectory_planner.compensation): alpha = |v_d + v_g| / comp_speed, bounded.
    vs = v_step + v_drive
    alpha = math.sqrt(vs[0] * vs[0] + vs[1] * vs[1] + vs[2] * vs[2]) / pk[_COMP_SPEED]
    theta0 = theta_pose.copy()
    for j in range(2):
        theta0[j] += min(max(alpha * new[_S_INTEGRAL + j], -pk[_COMP_MAX]), pk[_COMP_MAX])
    v_yaw = np.array([cmd[_V_STEP] + cmd[_V_DRIVE], cmd[_V_STEP + 1] + cmd[_V_DRIVE + 1]])
    x_ref = state_trajectory_k(theta0, p_pose, rpy_rate, p_dot_pose, v_yaw, heading, cmd[_V_YAW], n, dt)
    size = n * 16 + 1 + 18 + 12 + 16 + 2
    out = np.empty(size)
    out[:n * 12] = x_ref.ravel()
    out[n * 12:n * 16] = s_ref.ravel()
    at = n * 16
    out[at] = dt
    x = out[at + 1:at + 19]  # x_cmd of Eq. 5.15 (trajectory_planner.state_command)
    for j in range(3):
        theta_dot = rpy_rate[j] + (cmd[_V_YAW] if j == 2 else 0.0)  # Eq. 5.11
        p_dot = p_dot_pose[j] + v_step[j] + v_drive[j]  # Eq. 5.12
        x[j], x[3 + j] = theta_pose[j] + theta_dot * dt, p_pose[j] + p_dot * dt
        x[6 + j], x[9 + j], x[12 + j], x[15 + j] = theta_dot, p_dot, 0.0, a_step[j] + a_drive[j]
    x[14] = cmd[_A_YAW]
    at += 19
    for part in (v_drive, a_drive, v_step, a_step):
        out[at:at + 3] = part
        at += 3
    for part in (contact, sub, stance_s, swing_s):
        out[at:at + 4] = part
        at += 4
    out[at], out[at + 1] = behavior, t
    return new, out


@kernel
def contact_schedule_k(plan: np.ndarray, n: int) -> np.ndarray:
    """The contact_schedule output (8) from a packed BodyPlan: s_phi per leg, then the sub-phase or -1
    for legs that never swing (contact_planner.schedule_phase)."""
    at = n * 16 + 1 + 18 + 12  # the plan's contact, then phase, stance_s, swing_s
    out = np.empty(8)
    for i in range(4):
        c, swing_s = plan[at + i], plan[at + 12 + i]
        out[i] = c
        out[4 + i] = -1.0 if swing_s <= 0.0 and c > 0.5 else plan[at + 4 + i]
    return out


def warm_up_planner(gc: np.ndarray, gaits: np.ndarray, pk: np.ndarray, n: int) -> None:
    """Compile (or load) driving_plan_k with the loop's signature (the previous state read-only, as
    Drake's get_value() hands it over) and contact_schedule_k."""
    from hybrid_drake.model.jit import warm_up
    from hybrid_drake.planning.gait_kernels import gait_target_k

    state = np.zeros(24)
    state[0] = 1.0
    frozen = np.array(state)
    frozen.flags.writeable = False
    target = gait_target_k(gc, gaits, 1.0, 0.5)
    state[12:16] = 0.5
    state[16] = target[8]
    warm_up((driving_plan_k, (pk, gc, frozen, state, np.zeros(23), np.zeros(31), target, 0.3, 0.0, 0.0, n, 0.0125,
                              0.0, False, 0.0)),
            (contact_schedule_k, (np.zeros(n * 16 + 1 + 18 + 12 + 16 + 2), n)))

"""State trajectory and state command of the driving-stepping behaviour (thesis 5.1.2, Eq. 5.9-5.15),
as compiled kernels (model/jit.py) that `trajectory_contact_system.planner_tick` calls.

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

The planner's state (PlannerState, PLANNER_STATE_SIZE numbers) is laid out here, the driving part
and the jump's (trajectory_contact_system.py); PlannerConfig's values are packed once by
`pack_track_config` (TrackParam).
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from hybrid_drake.config.locomotion_config import PlannerConfig
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.estimated_state import ESTIMATE_SIZE, EstimatedState
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.layout import field_indices
from hybrid_drake.model.plan_ports import (
    CMD_P,
    CMD_P_DDOT,
    CMD_P_DOT,
    CMD_THETA,
    CMD_THETA_DDOT,
    CMD_THETA_DOT,
    COMMAND_SIZE,
    P_A_DRIVE,
    P_A_STEP,
    P_BEHAVIOR,
    P_CONTACT,
    P_DT,
    P_PHASE,
    P_STANCE,
    P_SWING,
    P_T_PLAN,
    P_V_DRIVE,
    P_V_STEP,
    P_X_CMD,
    PLAN_STEP,
    STATE_SIZE,
    X_OMEGA,
    X_P,
    X_P_DOT,
    X_THETA,
    BodyPlan,
)
from hybrid_drake.model.robot_interface import CONTACT_SCHEDULE_SIZE
from hybrid_drake.planning.contact_planner import (
    GAIT_STATE_SIZE,
    GaitState,
    GaitTarget,
    contact_trajectory,
    gait_target,
    leg_phases,
)

M = field_indices(ModifiedCommand)
E = field_indices(EstimatedState)
# The planner state: started flag, tracked xy and heading (Eq. 5.9), roll/pitch leaky integrals (Eq. 5.10),
# the ground height under the contact wheels, the gait state (contact_planner.GaitState), then the jump's
# (trajectory_contact_system.py): phase, its start time, the newest request handled, h_J, h_J^cmd, heading
# and the last vertical velocity.
PlannerState = IntEnum("PlannerState", {
    "started": 0, "track": 1, "heading": 3, "integral": 4, "ground": 6, "gait": 7,
    "jump_phase": 7 + GAIT_STATE_SIZE, "jump_t0": 8 + GAIT_STATE_SIZE, "jump_seen": 9 + GAIT_STATE_SIZE,
    "jump_h": 10 + GAIT_STATE_SIZE, "jump_h_cmd": 11 + GAIT_STATE_SIZE, "jump_yaw": 12 + GAIT_STATE_SIZE,
    "jump_vz": 13 + GAIT_STATE_SIZE})
PLANNER_STATE_SIZE = 14 + GAIT_STATE_SIZE
Q = PlannerState
_SCHEDULE_PHASE = CONTACT_SCHEDULE_SIZE // 2  # contact_schedule: s_phi per leg, then the phase
# pack_track_config's layout.
TrackParam = IntEnum("TrackParam", ["track_distance", "track_angle", "comp_time_constant", "comp_gain",
                                    "comp_speed", "comp_max"], start=0)
K = TrackParam
assert E.cp_HL_z - E.cp_FR_z == 9 and E.roll + 1 == E.pitch  # driving_plan indexes the runs from their first
assert M.pitch_off - M.roll_off == M.pitch_rate - M.roll_rate == 1


def pack_track_config(cfg: PlannerConfig) -> np.ndarray:
    """The PlannerConfig's track and compensation values in TrackParam's order."""
    return np.array([cfg.track_distance, cfg.track_angle, cfg.comp_time_constant, cfg.comp_gain, cfg.comp_speed,
                     cfg.comp_max], dtype=float)


def euler_rate_matrix(rpy: np.ndarray) -> np.ndarray:
    """R' of Eq. 4.2: omega (in G) = R' (roll, pitch, yaw)_dot, with the exact -sin(pitch) entry
    (the jump plan's; state_trajectory writes the same product out)."""
    cp, sp = math.cos(rpy[1]), math.sin(rpy[1])
    cy, sy = math.cos(rpy[2]), math.sin(rpy[2])
    return np.array([[cp * cy, -sy, 0.0], [cp * sy, cy, 0.0], [-sp, 0.0, 1.0]])


@kernel
def yaw_to_global(x: float, y: float, heading: float) -> np.ndarray:
    """Eq. 5.2: a yaw-frame xy vector as a G vector (3,), z = 0."""
    c, s = math.cos(heading), math.sin(heading)
    out = np.empty(3)
    out[0], out[1], out[2] = c * x - s * y, s * x + c * y, 0.0
    return out


@kernel
def state_trajectory(theta0: np.ndarray, p0: np.ndarray, theta_dot_pose: np.ndarray, p_dot_pose: np.ndarray,
                     v_yaw: np.ndarray, heading0: float, yaw_rate: float, n: int, dt: float) -> np.ndarray:
    """X_ref (n, 12) of Eq. 5.7 by Eq. 5.11-5.14: rows (theta, p, omega in G, p_dot) at t + (k + 1) dt.

    theta0, p0: x_0 of Eq. 5.14 (track + pose + compensation). theta_dot_pose, p_dot_pose: pose
    rates (held over the horizon, as Eq. 5.4/5.5 do while the offset moves). v_yaw: v_g + v_d in the
    yaw frame (2,); heading0: the tracked heading that rotates it (Eq. 5.2) and turns at yaw_rate.
    Each step integrates the velocity exactly over dt, along the arc of the yaw rate (the integral
    over [0, dt] of R_z(heading + yaw_rate s) v ds); omega = R'(theta) theta_dot (Eq. 4.2).
    """
    theta_dot = theta_dot_pose.copy()
    theta_dot[2] += yaw_rate  # Eq. 5.11
    x = np.empty((n, STATE_SIZE))
    p = p0.copy()
    a = yaw_rate * dt
    if abs(a) < 1e-9:  # the arc's integral, straight in the limit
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
            x[k, X_THETA + j] = theta0[j] + theta_dot[j] * ((k + 1) * dt)
            x[k, X_P + j] = p[j]
        cp, sp = math.cos(x[k, X_THETA + 1]), math.sin(x[k, X_THETA + 1])
        cy, sy = math.cos(x[k, X_THETA + 2]), math.sin(x[k, X_THETA + 2])
        x[k, X_OMEGA] = cp * cy * theta_dot[0] + -sy * theta_dot[1] + 0.0 * theta_dot[2]
        x[k, X_OMEGA + 1] = cp * sy * theta_dot[0] + cy * theta_dot[1] + 0.0 * theta_dot[2]
        x[k, X_OMEGA + 2] = -sp * theta_dot[0] + 0.0 * theta_dot[1] + 1.0 * theta_dot[2]
        c, s = math.cos(heading + yaw_rate * dt), math.sin(heading + yaw_rate * dt)  # Eq. 5.12 at t_{k+1}
        x[k, X_P_DOT] = p_dot_pose[0] + (c * v_yaw[0] - s * v_yaw[1])
        x[k, X_P_DOT + 1] = p_dot_pose[1] + (s * v_yaw[0] + c * v_yaw[1])
        x[k, X_P_DOT + 2] = p_dot_pose[2] + 0.0
    return x


@kernel
def driving_plan(pk: np.ndarray, gc: np.ndarray, state: np.ndarray, new: np.ndarray, cmd: np.ndarray,
                 est: np.ndarray, target: np.ndarray, default_height: float, low: float, low_rate: float, n: int,
                 dt_tick: float, t: float, settling: bool, behavior: float) -> tuple[np.ndarray, np.ndarray]:
    """planner_tick's driving-stepping plan: (new planner state, packed BodyPlan) from the previous state,
    the new one with its gait already advanced, the modified command (finite) and the estimate.
    low, low_rate: the jump's lowered pose (planner_tick).

    Eq. 5.9: the track integrates v_g + v_d (in G) and the heading the yaw rate, clamped to within
    track_distance (xy) and track_angle of the estimate; the heading plus the yaw pose offset is the
    planned body yaw, returned on the estimate's branch of the angle. Eq. 5.10: the roll/pitch error's
    leaky integral (leak exp(-dt / comp_time_constant)), theta^comp = alpha (phi^int, theta^int, 0) with
    alpha = |v_d + v_g| / comp_speed, bounded by comp_max. The ground under the contact wheels, S_ref
    (contact_planner), X_ref (Eq. 5.11-5.14, `state_trajectory`) and x_cmd (Eq. 5.15: (theta, p,
    theta_dot, p_dot, theta_ddot, p_ddot) one step dt ahead, without the compensation, as printed).
    """
    new = new.copy()
    heading = new[Q.heading]
    if not state[Q.started] < 0.5:
        # Eq. 5.9 with v_g + v_d in G.
        v1 = yaw_to_global(cmd[M.v_step_x], cmd[M.v_step_y], heading)
        v2 = yaw_to_global(cmd[M.v_drive_x], cmd[M.v_drive_y], heading)
        px = state[Q.track] + (v1[0] + v2[0]) * dt_tick
        py = state[Q.track + 1] + (v1[1] + v2[1]) * dt_tick
        ex, ey = px - est[E.x], py - est[E.y]
        dist = math.hypot(ex, ey)
        if dist > pk[K.track_distance]:
            px, py = est[E.x] + ex * (pk[K.track_distance] / dist), est[E.y] + ey * (pk[K.track_distance] / dist)
        e = (heading + cmd[M.v_yaw] * dt_tick + cmd[M.yaw_off] - est[E.yaw] + math.pi) % (2.0 * math.pi) - math.pi
        e = min(pk[K.track_angle], max(-pk[K.track_angle], e))
        new[Q.track], new[Q.track + 1], new[Q.heading] = px, py, est[E.yaw] + e - cmd[M.yaw_off]
        heading = new[Q.heading]
        leak = math.exp(-dt_tick / pk[K.comp_time_constant])  # Eq. 5.10's integral
        for j in range(2):
            new[Q.integral + j] = leak * state[Q.integral + j] + pk[K.comp_gain] * (
                cmd[M.roll_off + j] - est[E.roll + j]) * dt_tick
    gait = new[Q.gait:Q.gait + GAIT_STATE_SIZE].copy()
    contact, sub, stance_s, swing_s = leg_phases(gait)
    # Flat ground under the rolling wheels; not while settling from a flight with the wheels maybe
    # still in the air (falling faster than 0.3 m/s).
    landed = not settling or abs(est[E.vz]) < 0.3
    if not state[Q.started] < 0.5 and landed:
        total, count = 0.0, 0
        for i in range(4):
            if contact[i] > 0.5:
                total += est[E.cp_FR_z + 3 * i]
                count += 1
        if count > 0:
            new[Q.ground] = total / count
    s_ref, dt = contact_trajectory(gc, gait, target, n)
    v_step = yaw_to_global(cmd[M.v_step_x], cmd[M.v_step_y], heading)
    v_drive = yaw_to_global(cmd[M.v_drive_x], cmd[M.v_drive_y], heading)
    a_step = yaw_to_global(cmd[M.a_step_x], cmd[M.a_step_y], heading)
    a_drive = yaw_to_global(cmd[M.a_drive_x], cmd[M.a_drive_y], heading)
    theta_pose = cmd[M.roll_off:M.roll_off + 3].copy()  # Eq. 5.3 with theta_def = 0, on the track heading
    theta_pose[2] += heading
    p_pose = np.array([new[Q.track], new[Q.track + 1], new[Q.ground] + default_height + cmd[M.height_off] + low])
    p_dot_pose = np.array([0.0, 0.0, cmd[M.height_rate] + low_rate])
    rpy_rate = cmd[M.roll_rate:M.roll_rate + 3].copy()
    # Eq. 5.10: alpha = |v_d + v_g| / comp_speed, bounded.
    vs = v_step + v_drive
    alpha = math.sqrt(vs[0] * vs[0] + vs[1] * vs[1] + vs[2] * vs[2]) / pk[K.comp_speed]
    theta0 = theta_pose.copy()
    for j in range(2):
        theta0[j] += min(max(alpha * new[Q.integral + j], -pk[K.comp_max]), pk[K.comp_max])
    v_yaw = np.array([cmd[M.v_step_x] + cmd[M.v_drive_x], cmd[M.v_step_y] + cmd[M.v_drive_y]])
    x_ref = state_trajectory(theta0, p_pose, rpy_rate, p_dot_pose, v_yaw, heading, cmd[M.v_yaw], n, dt)
    tail = PLAN_STEP * n  # the packed BodyPlan: X_ref, S_ref, then the fields at tail + P_*
    out = np.empty(tail + P_T_PLAN + 1)
    out[:STATE_SIZE * n] = x_ref.ravel()
    out[STATE_SIZE * n:tail] = s_ref.ravel()
    out[tail + P_DT] = dt
    x = out[tail + P_X_CMD:tail + P_X_CMD + COMMAND_SIZE]  # x_cmd of Eq. 5.15
    for j in range(3):
        theta_dot = rpy_rate[j] + (cmd[M.v_yaw] if j == 2 else 0.0)  # Eq. 5.11
        p_dot = p_dot_pose[j] + v_step[j] + v_drive[j]  # Eq. 5.12
        x[CMD_THETA + j], x[CMD_P + j] = theta_pose[j] + theta_dot * dt, p_pose[j] + p_dot * dt
        x[CMD_THETA_DOT + j], x[CMD_P_DOT + j] = theta_dot, p_dot
        x[CMD_THETA_DDOT + j], x[CMD_P_DDOT + j] = 0.0, a_step[j] + a_drive[j]
    x[CMD_THETA_DDOT + 2] = cmd[M.a_yaw]
    for at, part in ((P_V_DRIVE, v_drive), (P_A_DRIVE, a_drive), (P_V_STEP, v_step), (P_A_STEP, a_step)):
        out[tail + at:tail + at + 3] = part
    for at, part in ((P_CONTACT, contact), (P_PHASE, sub), (P_STANCE, stance_s), (P_SWING, swing_s)):
        out[tail + at:tail + at + 4] = part
    out[tail + P_BEHAVIOR], out[tail + P_T_PLAN] = behavior, t
    return new, out


@kernel
def contact_schedule(plan: np.ndarray, n: int) -> np.ndarray:
    """The contact_schedule output (8) from a packed BodyPlan: s_phi per leg, then the sub-phase, or -1
    ("no phase", P(c) = s_phi) for legs that never swing (stand), so pure driving is trusted as contact."""
    tail = PLAN_STEP * n
    out = np.empty(CONTACT_SCHEDULE_SIZE)
    for i in range(4):
        c, swing_s = plan[tail + P_CONTACT + i], plan[tail + P_SWING + i]
        out[i] = c
        out[_SCHEDULE_PHASE + i] = -1.0 if swing_s <= 0.0 and c > 0.5 else plan[tail + P_PHASE + i]
    return out


def warm_up_planner(gc: np.ndarray, gaits: np.ndarray, pk: np.ndarray, n: int) -> None:
    """Compile (or load) driving_plan with the loop's signature (the previous state read-only, as
    Drake's get_value() hands it over), contact_schedule and yaw_to_global."""
    state = np.zeros(PLANNER_STATE_SIZE)
    state[Q.started] = 1.0
    frozen = np.array(state)
    frozen.flags.writeable = False
    target = gait_target(gc, gaits, 1.0, 0.5)
    state[Q.gait + GaitState.stance:Q.gait + GaitState.stance + 4] = 0.5
    state[Q.gait + GaitState.period] = target[GaitTarget.period]
    warm_up((driving_plan, (pk, gc, frozen, state, np.zeros(MODIFIED_COMMAND_SIZE), np.zeros(ESTIMATE_SIZE), target,
                            0.3, 0.0, 0.0, n, 0.0125, 0.0, False, 0.0)),
            (contact_schedule, (np.zeros(BodyPlan.size(n)), n)), (yaw_to_global, (0.0, 0.0, 0.0)))

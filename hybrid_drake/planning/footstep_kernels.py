"""The footstep planner of the driving-stepping behaviour (thesis 5.2) as compiled kernels
(model/jit.py): the feet trajectory P_ref (Eq. 5.28-5.30) and the feet command (Eq. 5.31-5.33), leg by leg over the four
legs (FR, FL, HR, HL). The FootstepPlanner (footstep_system.py) runs `footstep_update` every tick.

Frames: G (world); R = body origin with G's axes. p_sh (4, 3) are the shoulders in B: the abad
joints moved sideways by l1 into the wheel planes (`shoulders`), so a zero landing offset puts the
wheel straight under its shoulder, where the default stance has it.

Stance feet: Eq. 5.30 moves a contact foot by -v_g dt in R, i.e. "only with the driving velocity
in G" as the thesis explains it. We integrate exactly that statement in G (anchor += v_d dt, z on
the ground under the wheel), so a stance wheel does not slide when the body turns or changes height
(Eq. 5.30 as printed would carry it round with R(theta_k) p_sh); for a body that neither turns nor
moves vertically the two agree.

Arguments are float64 arrays and floats: the FootstepConfig packed once (`pack_footstep_config`,
read through `Param`), the packed BodyPlan vector and the estimate as they arrive on the ports. Every
index into them comes from the layouts (model/plan_ports, model/estimated_state), computed here
once. The per-leg equations (landing offsets, f_swing) are in swing_kernels.py.
"""

from __future__ import annotations

import math
from itertools import accumulate

import numpy as np

from hybrid_drake.model.estimated_state import ESTIMATE_SIZE, EstimatedState
from hybrid_drake.model.jit import kernel, read_only, warm_up
from hybrid_drake.model.kinematics import LegGeometry
from hybrid_drake.model.layout import field_indices
from hybrid_drake.model.plan_ports import (
    A_V_ASSIST,
    A_Z_APEX,
    ASSISTANT_SIZE,
    CMD_P,
    CMD_P_DDOT,
    CMD_P_DOT,
    CMD_THETA,
    CMD_THETA_DOT,
    COMMAND_SIZE,
    F_A_CMD,
    F_P_CMD,
    F_SWING_HEIGHT,
    F_V_CMD,
    FEET_STEP,
    FEET_TAIL,
    P_A_DRIVE,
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
from hybrid_drake.model.rotations import rotation_rpy
from hybrid_drake.planning.swing_kernels import Param, landing_offsets, swing_leg

E = field_indices(EstimatedState)
# The footstep state (the FootstepPlanner's Context): stance anchors (4, 3) G, lift-off points (4, 3)
# R, landing targets (4, 3) R, ground heights (4), last contact (4), started, t_plan of the cached
# P_ref, then P_ref (N, 4, 3).
S_ANCHOR, S_LIFT, S_LAND, S_GROUND, S_CONTACT, S_STARTED, S_T_PLAN, S_P_REF = accumulate((12, 12, 12, 4, 4, 1, 1),
                                                                                         initial=0)

def footstep_state_size(n: int) -> int:
    return S_P_REF + FEET_STEP * n  # P_ref as the FeetPlan carries it


def pack_leg_geometry(geom: LegGeometry) -> np.ndarray:
    """(4, 6) rows: hip offset (3), l1, l2, l3 of each leg; a_end, b_end go separately."""
    return np.ascontiguousarray(np.column_stack([geom.hip_offsets, geom.l1, geom.l2, geom.l3]), dtype=float)


def shoulders(geom: LegGeometry) -> np.ndarray:
    """p_sh (4, 3) in B: abad joints plus the lateral offset l1 into each wheel plane."""
    out = np.array(geom.hip_offsets, dtype=float)
    out[:, 1] += geom.l1
    return out


@kernel
def touchdown_points(legs: np.ndarray, r: float, b_end: float, est: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Measured touch-down points (4, 3) in G: Eq. 4.4 on the joint angles q (12), plus the hip offsets,
    rotated and moved by the estimated pose (Eq. 4.1). legs: `pack_leg_geometry`; r = a_end - b_end."""
    rot = rotation_rpy(est[E.roll:E.roll + 3])
    out = np.empty((4, 3))
    p_b = np.empty(3)
    for i in range(4):
        q1, q2, q3 = q[3 * i], q[3 * i + 1], q[3 * i + 2]
        s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
        s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
        l1, l2, l3 = legs[i, 3], legs[i, 4], legs[i, 5]
        h = l3 * c23 + l2 * c2 + r  # leg length in the wheel plane, down to the tire-circle centre
        p_b[0] = l3 * s23 + l2 * s2 + legs[i, 0]
        p_b[1] = l1 * c1 + h * s1 + legs[i, 1]
        p_b[2] = l1 * s1 - h * c1 - b_end + legs[i, 2]
        for k in range(3):
            out[i, k] = est[E.x + k] + (p_b[0] * rot[k, 0] + p_b[1] * rot[k, 1] + p_b[2] * rot[k, 2])
    return out


@kernel
def rotate_rows(p: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """p @ rot.T for p (L, 3): each row rotated."""
    out = np.empty(p.shape)
    for i in range(p.shape[0]):
        for k in range(3):
            out[i, k] = p[i, 0] * rot[k, 0] + p[i, 1] * rot[k, 1] + p[i, 2] * rot[k, 2]
    return out


@kernel
def plan_origin(plan: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(theta, p, theta_dot, p_dot) of the body command at the packed plan's t_plan: its x_cmd
    (Eq. 5.15, one step dt ahead) taken one step back."""
    tail = PLAN_STEP * n
    dt = plan[tail + P_DT]
    x_cmd = plan[tail + P_X_CMD:tail + P_X_CMD + COMMAND_SIZE]
    theta_dot, p_dot = x_cmd[CMD_THETA_DOT:CMD_THETA_DOT + 3], x_cmd[CMD_P_DOT:CMD_P_DOT + 3]
    return x_cmd[CMD_THETA:CMD_THETA + 3] - theta_dot * dt, x_cmd[CMD_P:CMD_P + 3] - p_dot * dt, theta_dot, p_dot


@kernel
def phase_at(plan: np.ndarray, n: int, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(contact, sub-phase) of each leg tau s after the packed plan, between two planner ticks.

    Runs the plan's sub-phase on at its duration; a sub-phase that ends before the next plan hands
    over to the other one (once: a planner period is shorter than any sub-phase). A leg that never
    swings (swing_s 0) is in contact throughout.
    """
    tail = PLAN_STEP * n
    contact, phase = np.empty(4), np.empty(4)
    for i in range(4):
        c0, ph0 = plan[tail + P_CONTACT + i], plan[tail + P_PHASE + i]
        stance_s, swing_s = plan[tail + P_STANCE + i], plan[tail + P_SWING + i]
        dur = stance_s if c0 > 0.5 else swing_s
        ph = ph0 + tau / max(dur, 1e-9)
        c = c0
        if ph >= 1.0 and swing_s > 0.0 and stance_s > 0.0:
            new_dur = swing_s if c0 > 0.5 else stance_s
            ph = (ph - 1.0) * dur / max(new_dur, 1e-9)
            c = 1.0 - c0
        if swing_s <= 0.0:
            contact[i], phase[i] = 1.0, ph % 1.0
        else:
            contact[i], phase[i] = c, min(max(ph, 0.0), 1.0)
    return contact, phase


@kernel
def feet_trajectory(fc: np.ndarray, plan: np.ndarray, n: int, p_sh: np.ndarray, anchor0: np.ndarray,
                    lift_off0: np.ndarray, landing0: np.ndarray, ground: np.ndarray, z_apex: np.ndarray,
                    jump_target: np.ndarray) -> np.ndarray:
    """P_ref (N, 4, 3) of Eq. 5.28-5.30, R frame, at the times of X_ref (t_plan + (k + 1) dt).

    anchor0 (4, 3): planned stance points in G now; lift_off0 (4, 3): p_hat at the lift-off of the legs
    swinging now; landing0 (4, 3): their landing targets (R, relative to the shoulder); ground (4):
    ground height under each wheel, G. The legs' sub-phases run on from the plan's contact and phase
    with the durations of now (a gait change in progress shows up in S_ref, and in P_ref from the next
    plan on), and the lift-off/touch-down recursion goes step by step: stance feet per the module
    docstring, swing feet at R(theta_k) p_sh + f_swing (Eq. 5.29). Later swings land at Eq. 5.23's
    offset from X_ref's step of their lift-off (thesis 5.2.1), on the same ground. While jumping
    (behavior 1) the flight is f_swing towards jump_target (Eq. 5.34's p_planner), landing at the
    height relative to the shoulder it lifted off at.
    """
    tail = PLAN_STEP * n
    dt = plan[tail + P_DT]
    behavior = plan[tail + P_BEHAVIOR]
    theta0, p0, _, _ = plan_origin(plan, n)
    g_mean = (ground[0] + ground[1] + ground[2] + ground[3]) / 4.0
    anchor, lift_off, landing = anchor0.copy(), lift_off0.copy(), landing0.copy()
    prev_c = np.empty(4, dtype=np.bool_)
    for i in range(4):
        prev_c[i] = plan[tail + P_CONTACT + i] > 0.5
    prev_p = p0.copy()
    prev_rsh = rotate_rows(p_sh, rotation_rpy(theta0))
    out = np.empty((n, 4, 3))
    turn_rpy = np.zeros(3)
    v_d, v_g = np.empty(3), np.empty(3)
    pos, vel, acc = np.empty(3), np.empty(3), np.empty(3)
    v_drive, v_step = plan[tail + P_V_DRIVE:tail + P_V_DRIVE + 3], plan[tail + P_V_STEP:tail + P_V_STEP + 3]
    stance_s, swing_s = plan[tail + P_STANCE:tail + P_STANCE + 4], plan[tail + P_SWING:tail + P_SWING + 4]
    jump = behavior > 0.5
    for k in range(n):
        x = plan[STATE_SIZE * k:STATE_SIZE * (k + 1)]
        p_k = x[X_P:X_P + 3]
        rsh = rotate_rows(p_sh, rotation_rpy(x[X_THETA:X_THETA + 3]))
        # Driving and stepping velocities along the planned heading (Eq. 5.2 on the turning track).
        turn_rpy[2] = x[X_THETA + 2] - theta0[2]
        turn = rotation_rpy(turn_rpy)
        for j in range(3):
            v_d[j] = turn[j, 0] * v_drive[0] + turn[j, 1] * v_drive[1] + turn[j, 2] * v_drive[2]
            v_g[j] = turn[j, 0] * v_step[0] + turn[j, 1] * v_step[1] + turn[j, 2] * v_step[2]
        future = landing_offsets(fc, stance_s, x[X_P_DOT:X_P_DOT + 3], x[X_OMEGA:X_OMEGA + 3], rsh, v_g, v_d,
                                 x[X_P + 2] - g_mean)
        t_k = dt * (k + 1.0)
        for i in range(4):
            # Contact and swing phase t_k after the plan: the time since the start of the current
            # cycle, counted from the start of a swing.
            sw = max(swing_s[i], 1e-9)
            since = (sw + plan[tail + P_PHASE + i] * stance_s[i] if plan[tail + P_CONTACT + i] > 0.5 else
                     plan[tail + P_PHASE + i] * swing_s[i]) + t_k
            cyc = since % (stance_s[i] + sw)
            c = swing_s[i] <= 0.0 or not cyc < sw
            phi = 0.0 if c else cyc / sw
            touch = c and not prev_c[i]
            lift = (not c) and prev_c[i]
            if lift:
                for j in range(3):
                    lift_off[i, j] = anchor[i, j] - prev_p[j] - prev_rsh[i, j]
            for j in range(3):
                anchor[i, j] = p_k[j] + rsh[i, j] + landing[i, j] if touch else anchor[i, j] + v_d[j] * dt
            anchor[i, 2] = ground[i]
            if lift:
                landing[i, 0], landing[i, 1] = future[i, 0], future[i, 1]
                landing[i, 2] = ground[i] - x[X_P + 2] - rsh[i, 2]
            if c:
                for j in range(3):
                    out[k, i, j] = anchor[i, j] - p_k[j]
            else:
                if jump:  # lands at the lift-off's height below the shoulder (5.2.3)
                    landing_jump = landing[i].copy()
                    landing_jump[2] = lift_off[i, 2]
                    swing_leg(fc, phi, lift_off[i], landing_jump, 0.0, True, jump_target, pos, vel, acc)
                else:
                    swing_leg(fc, phi, lift_off[i], landing[i], z_apex[i], False, jump_target, pos, vel, acc)
                for j in range(3):
                    out[k, i, j] = rsh[i, j] + pos[j]
            prev_c[i] = c
        prev_p, prev_rsh = p_k, rsh
    return out


@kernel
def footstep_tick(fc: np.ndarray, p_sh: np.ndarray, state: np.ndarray, plan: np.ndarray, est: np.ndarray,
                  assist: np.ndarray, n: int, t: float, dt_tick: float, feet: np.ndarray, has_feet: bool,
                  jump_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One tick at time t: (new footstep state (S_*), FeetPlan vector).

    feet (4, 3): the measured touch-down points in G (`touchdown_points`) if has_feet, else the
    estimate's contact points are used. assist (16): z_apex per leg, then p_dot_assistant (4, 3) in G
    (Eq. 5.37). jump_target (3): p_planner of Eq. 5.34 for a jump's flight (5.2.3).
    Stance anchors per the module docstring, re-anchored on the measured wheel at touch-down, after a
    slip, and every tick when the kinematics are available; landing targets of the swinging legs from
    Eq. 5.23 on the estimate; P_ref (`feet_trajectory`) recomputed when a new plan arrives; then the
    feet command (Eq. 5.31-5.33): contact p on the anchor, p_dot = v_d^cmd + p_dot_assistant, p_ddot =
    a_d^cmd; swing the body command + R(theta) p_sh + f_swing, with f' / T_swing and f'' / T_swing^2.
    """
    tail = PLAN_STEP * n
    behavior, t_plan = plan[tail + P_BEHAVIOR], plan[tail + P_T_PLAN]
    x_cmd = plan[tail + P_X_CMD:tail + P_X_CMD + COMMAND_SIZE]
    v_drive, a_drive = plan[tail + P_V_DRIVE:tail + P_V_DRIVE + 3], plan[tail + P_A_DRIVE:tail + P_A_DRIVE + 3]
    v_step = plan[tail + P_V_STEP:tail + P_V_STEP + 3]
    stance_s, swing_s = plan[tail + P_STANCE:tail + P_STANCE + 4], plan[tail + P_SWING:tail + P_SWING + 4]
    tau = max(0.0, t - t_plan)
    contact, phase = phase_at(plan, n, tau)
    s = state.copy()
    anchor = s[S_ANCHOR:S_ANCHOR + 12].copy().reshape(4, 3)
    lift_off = s[S_LIFT:S_LIFT + 12].copy().reshape(4, 3)
    landing = s[S_LAND:S_LAND + 12].copy().reshape(4, 3)
    ground = s[S_GROUND:S_GROUND + 4].copy()
    cp = feet.copy() if has_feet else est[E.cp_FR_x:E.cp_FR_x + 12].copy().reshape(4, 3)
    p_est = est[E.x:E.x + 3]
    # The shoulders now, R frame (also Eq. 5.27's lever arms), and p_hat of the wheels now.
    rsh_est = rotate_rows(p_sh, rotation_rpy(est[E.roll:E.roll + 3]))
    measured_rel = np.empty((4, 3))
    for i in range(4):
        for j in range(3):
            measured_rel[i, j] = cp[i, j] - p_est[j] - rsh_est[i, j]
    theta0, p0, theta_dot, p_dot = plan_origin(plan, n)
    started = not state[S_STARTED] < 0.5
    now_c, prev_c = np.empty(4, dtype=np.bool_), np.empty(4, dtype=np.bool_)
    lift, touch = np.empty(4, dtype=np.bool_), np.empty(4, dtype=np.bool_)
    for i in range(4):
        now_c[i] = contact[i] > 0.5
        if not started:
            anchor[i, :] = cp[i, :]
            lift_off[i, :] = measured_rel[i, :]
            ground[i] = cp[i, 2]
            prev_c[i] = now_c[i]
        else:
            prev_c[i] = s[S_CONTACT + i] > 0.5
        lift[i] = prev_c[i] and not now_c[i]
        touch[i] = now_c[i] and not prev_c[i]
        if lift[i] or touch[i]:
            ground[i] = cp[i, 2]
        if lift[i]:
            lift_off[i, :] = measured_rel[i, :]
        # Stance: moves with v_d in G (Eq. 5.30 read in G); re-anchored on touch-down or a large slip,
        # and held on the measured wheel every tick when the kinematics are available.
        if prev_c[i] and now_c[i]:
            for j in range(3):
                anchor[i, j] = anchor[i, j] + v_drive[j] * dt_tick
        slip = math.sqrt((anchor[i, 0] - cp[i, 0]) ** 2 + (anchor[i, 1] - cp[i, 1]) ** 2) \
            > fc[Param.reanchor_distance]
        if touch[i] or slip or (has_feet and now_c[i]):
            anchor[i, :] = cp[i, :]
        if now_c[i]:
            anchor[i, 2] = ground[i]
    if not started:
        s[S_STARTED] = 1.0

    # Landing target of the swinging legs (Eq. 5.23 from the estimate), frozen once xy has arrived.
    p_body = p0 + p_dot * tau
    rsh = rotate_rows(p_sh, rotation_rpy(theta0 + theta_dot * tau))
    height = p_body[2] - (ground[0] + ground[1] + ground[2] + ground[3]) / 4.0
    off = landing_offsets(fc, stance_s, est[E.vx:E.vx + 3], est[E.wx_G:E.wx_G + 3], rsh_est, v_step, v_drive,
                          height)
    for i in range(4):
        if behavior > 0.5:  # a jump lands at the leg's height below the shoulder at lift-off (5.2.3)
            off[i, 2] = measured_rel[i, 2] if lift[i] else lift_off[i, 2]
        else:
            off[i, 2] = ground[i] - p_body[2] - rsh[i, 2]
        # From the shoulder where the body is, not where the plan has it (FootstepConfig).
        if fc[Param.landing_from_estimate] > 0.5:
            for j in range(2):
                off[i, j] += p_est[j] + rsh_est[i, j] - p_body[j] - rsh[i, j]
        if (not now_c[i] and phase[i] < fc[Param.xy_finish]) or lift[i]:
            landing[i, :] = off[i, :]

    z_apex = assist[A_Z_APEX:A_Z_APEX + 4].copy()
    if not started or state[S_T_PLAN] != t_plan:
        p_ref = feet_trajectory(fc, plan, n, p_sh, anchor, lift_off, landing, ground, z_apex, jump_target)
        s[S_P_REF:] = p_ref.ravel()
        s[S_T_PLAN] = t_plan

    # Feet command (Eq. 5.31-5.33): stance on the anchor, swing along f_swing from the body command.
    out = np.empty(FEET_STEP * n + FEET_TAIL)
    out[:FEET_STEP * n] = s[S_P_REF:]
    sw_pos, sw_vel, sw_acc = np.empty(3), np.empty(3), np.empty(3)
    zeros = np.zeros(3)
    a_body = x_cmd[CMD_P_DDOT:CMD_P_DDOT + 3]
    for i in range(4):
        at = FEET_STEP * n + 3 * i
        p_at, v_at, a_at = at + F_P_CMD, at + F_V_CMD, at + F_A_CMD
        if now_c[i]:
            for j in range(3):
                out[p_at + j] = anchor[i, j]
                out[v_at + j] = v_drive[j] + assist[A_V_ASSIST + 3 * i + j]
                out[a_at + j] = a_drive[j]
            continue
        sw = max(swing_s[i], 1e-9)
        if behavior > 1.5:  # landing (jump_planner.landing_plan): from the tuck back to the lift-off length
            start = landing[i] + jump_target
            swing_leg(fc, phase[i], start, landing[i], 0.0, True, zeros, sw_pos, sw_vel, sw_acc)
        elif behavior > 0.5:
            swing_leg(fc, phase[i], lift_off[i], landing[i], 0.0, True, jump_target, sw_pos, sw_vel, sw_acc)
        else:
            swing_leg(fc, phase[i], lift_off[i], landing[i], z_apex[i], False, zeros, sw_pos, sw_vel, sw_acc)
        for j in range(3):
            out[p_at + j] = p_body[j] + rsh[i, j] + sw_pos[j]
            out[v_at + j] = p_dot[j] + sw_vel[j] / sw
            out[a_at + j] = a_body[j] + sw_acc[j] / sw**2
    out[FEET_STEP * n + F_SWING_HEIGHT:] = z_apex
    s[S_ANCHOR:S_ANCHOR + 12] = anchor.ravel()
    s[S_LIFT:S_LIFT + 12] = lift_off.ravel()
    s[S_LAND:S_LAND + 12] = landing.ravel()
    s[S_GROUND:S_GROUND + 4] = ground
    s[S_CONTACT:S_CONTACT + 4] = contact
    return s, out


@kernel
def footstep_update(fc: np.ndarray, p_sh: np.ndarray, legs: np.ndarray, r: float, b_end: float, state: np.ndarray,
                    plan: np.ndarray, est: np.ndarray, assist: np.ndarray, q: np.ndarray, has_q: bool, n: int,
                    t: float, dt_tick: float, jump_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The FootstepPlanner's update in one call: the measured feet from the encoders q (12) if has_q and
    every angle is finite (`touchdown_points`), else the estimate's contact points; then `footstep_tick`.

    The kinematic form is exact at touch-down, where the estimator's contact states still carry their
    large swing-phase variance, and it is what the stance anchors (the MPC's moment arms) follow.
    """
    finite = has_q
    for v in q:
        finite = finite and np.isfinite(v)
    feet = touchdown_points(legs, r, b_end, est, q) if finite else np.zeros((4, 3))
    return footstep_tick(fc, p_sh, state, plan, est, assist, n, t, dt_tick, feet, finite, jump_target)


def warm_up_footstep(fc: np.ndarray, p_sh: np.ndarray, n: int, legs: np.ndarray, r: float, b_end: float) -> None:
    """Compile (or load) the footstep kernels with the signatures of the 500 Hz loop (the state as
    Drake's get_value() hands it over: read-only)."""
    state = read_only(np.zeros(footstep_state_size(n)))
    warm_up((footstep_update, (fc, p_sh, legs, r, b_end, state, np.zeros(BodyPlan.size(n)), np.zeros(ESTIMATE_SIZE),
                               np.zeros(ASSISTANT_SIZE), np.zeros(12), True, n, 0.0, 0.002, np.zeros(3))))

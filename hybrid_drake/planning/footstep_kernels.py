"""The footstep planner's tick (thesis 5.2) as compiled kernels (hybrid_drake/model/jit.py, issue 10).

The same arithmetic as the numpy functions of footstep_planner.py, swing_trajectory.py and
footstep_system.footstep_tick, leg by leg in loops: those stay the readable reference that the
tests hold these kernels to (tests/test_planning_kernels.py). Arguments are float64 arrays and
floats: the FootstepConfig packed once by `pack_footstep_config`, the packed BodyPlan vector and
the estimate as they arrive on the ports.

`touchdown_points` repeats Eq. 4.4 of model/kinematics.touchdown_point (that module is not a
kernel), for the measured feet of the footstep planner and the driving assistant.
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.config.locomotion_config import FootstepConfig
from hybrid_drake.model.jit import kernel
from hybrid_drake.model.kinematics import LegGeometry
from hybrid_drake.model.rotations import rotation_rpy

GRAVITY = 9.81  # m/s^2, as footstep_planner.GRAVITY

# pack_footstep_config's layout.
_SWING_H, _PHI_APEX, _K1, _K2, _MAX_OFF, _XY_FIN, _LIFT_SHAPE, _LAND_SHAPE = range(8)
_LAND_OFF, _REANCHOR, _FROM_EST = 8, 11, 12
FOOTSTEP_CONFIG_SIZE = 13
# footstep_system's state layout (its _ANCHOR ... _P_REF).
_S_ANCHOR, _S_LIFT, _S_LAND, _S_GROUND, _S_CONTACT, _S_STARTED, _S_T_PLAN, _S_P_REF = 0, 12, 24, 36, 40, 44, 45, 46
# estimated_state's layout.
_E_POS, _E_VEL, _E_RPY, _E_OMEGA, _E_CP = 0, 3, 10, 13, 19


def pack_footstep_config(cfg: FootstepConfig) -> np.ndarray:
    """The config as the kernels read it (once, in a constructor)."""
    return np.array([cfg.swing_height, cfg.phi_apex, cfg.k1, cfg.k2, cfg.max_offset, cfg.xy_finish, cfg.lift_shape,
                     cfg.land_shape, *cfg.landing_offset, cfg.reanchor_distance,
                     1.0 if cfg.landing_from_estimate else 0.0], dtype=float)


def pack_leg_geometry(geom: LegGeometry) -> np.ndarray:
    """(4, 6) rows: hip offset (3), l1, l2, l3 of each leg; a_end, b_end go separately."""
    return np.ascontiguousarray(np.column_stack([geom.hip_offsets, geom.l1, geom.l2, geom.l3]), dtype=float)


@kernel
def touchdown_points(legs: np.ndarray, r: float, b_end: float, est: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Measured touch-down points (4, 3) in G: Eq. 4.4 on the joint angles q (12), plus the hip offsets,
    rotated and moved by the estimated pose (Eq. 4.1); footstep_system.measured_feet. legs:
    pack_leg_geometry; r = a_end - b_end."""
    rot = rotation_rpy(est[_E_RPY:_E_RPY + 3])
    out = np.empty((4, 3))
    p_b = np.empty(3)
    for i in range(4):
        q1, q2, q3 = q[3 * i], q[3 * i + 1], q[3 * i + 2]
        s1, c1, s2, c2 = math.sin(q1), math.cos(q1), math.sin(q2), math.cos(q2)
        s23, c23 = math.sin(q2 + q3), math.cos(q2 + q3)
        l1, l2, l3 = legs[i, 3], legs[i, 4], legs[i, 5]
        h = l3 * c23 + l2 * c2 + r
        p_b[0] = l3 * s23 + l2 * s2 + legs[i, 0]
        p_b[1] = l1 * c1 + h * s1 + legs[i, 1]
        p_b[2] = l1 * s1 - h * c1 - b_end + legs[i, 2]
        for k in range(3):
            out[i, k] = est[_E_POS + k] + (p_b[0] * rot[k, 0] + p_b[1] * rot[k, 1] + p_b[2] * rot[k, 2])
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
def _cubic(phi: float, end: float) -> tuple[float, float, float]:
    """swing_trajectory._cubic for one phase."""
    s = min(max(phi / end, 0.0), 1.0)
    moving = 1.0 if phi < end else 0.0
    return 3.0 * s**2 - 2.0 * s**3, moving * (6.0 * s - 6.0 * s**2) / end, moving * (6.0 - 12.0 * s) / end**2


@kernel
def swing_leg(fc: np.ndarray, phi: float, p1: np.ndarray, p2: np.ndarray, z_apex: float, jump: bool,
              p_planner: np.ndarray, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray) -> None:
    """f_swing (jump False, z_apex) or f_swing_jump (jump True, p_planner) of one leg, Eq. 5.34 and
    swing_trajectory.py: fills pos, vel, acc (3) with f, f', f'' in the phase."""
    phi = min(max(phi, 0.0), 1.0)
    u, du, ddu = _cubic(phi, fc[_XY_FIN])
    for k in range(2):
        target = p2[k] + (p_planner[k] if jump else fc[_LAND_OFF + k])
        d = target - p1[k]
        pos[k] = p1[k] + d * u
        vel[k] = d * du
        acc[k] = d * ddu
    if jump:
        target_z = p2[2] + p_planner[2]
        u, du, ddu = _cubic(phi, 1.0)
        d_z = target_z - p1[2]
        pos[2] = p1[2] + d_z * u
        vel[2] = d_z * du
        acc[2] = d_z * ddu
        return
    z0, zt = p1[2], p2[2] + fc[_LAND_OFF + 2]
    z_top = max(z0, zt) + z_apex
    pa = fc[_PHI_APEX]
    rising = phi < pa
    s = phi / pa if rising else (phi - pa) / (1.0 - pa)
    c = fc[_LIFT_SHAPE] if rising else fc[_LAND_SHAPE]
    u = (3.0 + c) * s**2 - (2.0 + 2.0 * c) * s**3 + c * s**4  # swing_trajectory.quartic
    du = 2.0 * (3.0 + c) * s - 3.0 * (2.0 + 2.0 * c) * s**2 + 4.0 * c * s**3
    ddu = 2.0 * (3.0 + c) - 6.0 * (2.0 + 2.0 * c) * s + 12.0 * c * s**2
    h = z_top - z0 if rising else zt - z_top
    span = pa if rising else 1.0 - pa
    pos[2] = (z0 if rising else z_top) + h * u
    vel[2] = h * du / span
    acc[2] = h * ddu / span**2


@kernel
def landing_offsets_one(fc: np.ndarray, t_stance: np.ndarray, p_dot: np.ndarray, omega: np.ndarray,
                        rsh: np.ndarray, v_step: np.ndarray, v_drive: np.ndarray, height: float) -> np.ndarray:
    """p_off (4, 3) of Eq. 5.23-5.27 for one body state (footstep_planner.landing_offsets)."""
    out = np.zeros((4, 3))
    v_hat = np.empty(3)
    for k in range(3):
        v_hat[k] = p_dot[k] - v_drive[k]
    scale = height / (2.0 * GRAVITY)
    cen = np.array([p_dot[1] * omega[2] - p_dot[2] * omega[1], p_dot[2] * omega[0] - p_dot[0] * omega[2],
                    p_dot[0] * omega[1] - p_dot[1] * omega[0]])
    lim = fc[_MAX_OFF]
    for i in range(4):
        v_sh = (omega[1] * rsh[i, 2] - omega[2] * rsh[i, 1], omega[2] * rsh[i, 0] - omega[0] * rsh[i, 2])
        for k in range(2):
            sym = 0.5 * t_stance[i] * (v_hat[k] + v_sh[k]) + fc[_K1] * (v_hat[k] - v_step[k]) + fc[_K2] * v_sh[k]
            out[i, k] = min(max(sym + scale * cen[k], -lim), lim)
    return out


@kernel
def plan_layout(n: int) -> tuple[int, int, int, int, int, int, int, int, int, int, int, int, int]:
    """Offsets in a packed BodyPlan (plan_ports.BodyPlan.pack): x_ref, s_ref, dt, x_cmd, v_drive, a_drive,
    v_step, a_step, contact, phase, stance_s, swing_s, behavior (t_plan follows it)."""
    dt = n * 16
    x_cmd = dt + 1
    v_drive = x_cmd + 18
    contact = v_drive + 12
    return 0, n * 12, dt, x_cmd, v_drive, v_drive + 3, v_drive + 6, v_drive + 9, contact, contact + 4, \
        contact + 8, contact + 12, contact + 16


@kernel
def phase_now(plan: np.ndarray, n: int, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """footstep_planner.phase_at on a packed plan: (contact, sub-phase) tau s after the plan."""
    o = plan_layout(n)
    contact, phase = np.empty(4), np.empty(4)
    for i in range(4):
        c0, ph0 = plan[o[8] + i], plan[o[9] + i]
        stance_s, swing_s = plan[o[10] + i], plan[o[11] + i]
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
def feet_trajectory_k(fc: np.ndarray, plan: np.ndarray, n: int, p_sh: np.ndarray, anchor0: np.ndarray,
                      lift_off0: np.ndarray, landing0: np.ndarray, ground: np.ndarray, z_apex: np.ndarray,
                      jump_target: np.ndarray) -> np.ndarray:
    """P_ref (N, 4, 3) of Eq. 5.28-5.30, R frame: footstep_planner.feet_trajectory on a packed plan, from
    the plan's contact and sub-phases (leg_timeline), the lift-off/touch-down recursion step by step."""
    o = plan_layout(n)
    dt = plan[o[2]]
    behavior = plan[o[12]]
    x_cmd = plan[o[3]:o[3] + 18]
    theta0 = x_cmd[0:3] - x_cmd[6:9] * dt
    p0 = x_cmd[3:6] - x_cmd[9:12] * dt
    g_mean = (ground[0] + ground[1] + ground[2] + ground[3]) / 4.0
    anchor, lift_off, landing = anchor0.copy(), lift_off0.copy(), landing0.copy()
    prev_c = np.empty(4, dtype=np.bool_)
    for i in range(4):
        prev_c[i] = plan[o[8] + i] > 0.5
    prev_p = p0.copy()
    prev_rsh = rotate_rows(p_sh, rotation_rpy(theta0))
    out = np.empty((n, 4, 3))
    turn_rpy = np.zeros(3)
    v_d, v_g = np.empty(3), np.empty(3)
    pos, vel, acc = np.empty(3), np.empty(3), np.empty(3)
    v_drive, v_step = plan[o[4]:o[4] + 3], plan[o[6]:o[6] + 3]
    stance_s, swing_s = plan[o[10]:o[10] + 4], plan[o[11]:o[11] + 4]
    jump = behavior > 0.5
    for k in range(n):
        x = plan[o[0] + 12 * k:o[0] + 12 * k + 12]
        p_k = x[3:6]
        rsh = rotate_rows(p_sh, rotation_rpy(x[0:3]))
        # Driving and stepping velocities along the planned heading (Eq. 5.2 on the turning track).
        turn_rpy[2] = x[2] - theta0[2]
        turn = rotation_rpy(turn_rpy)
        for j in range(3):
            v_d[j] = turn[j, 0] * v_drive[0] + turn[j, 1] * v_drive[1] + turn[j, 2] * v_drive[2]
            v_g[j] = turn[j, 0] * v_step[0] + turn[j, 1] * v_step[1] + turn[j, 2] * v_step[2]
        future = landing_offsets_one(fc, stance_s, x[9:12], x[6:9], rsh, v_g, v_d, x[5] - g_mean)
        t_k = dt * (k + 1.0)
        for i in range(4):
            # leg_timeline: contact and swing phase t_k after the plan.
            sw = max(swing_s[i], 1e-9)
            since = (sw + plan[o[9] + i] * stance_s[i] if plan[o[8] + i] > 0.5 else
                     plan[o[9] + i] * swing_s[i]) + t_k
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
                landing[i, 2] = ground[i] - x[5] - rsh[i, 2]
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
def footstep_tick_k(fc: np.ndarray, p_sh: np.ndarray, state: np.ndarray, plan: np.ndarray, est: np.ndarray,
                    assist: np.ndarray, n: int, t: float, dt_tick: float, feet: np.ndarray, has_feet: bool,
                    jump_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """footstep_system.footstep_tick: (new footstep state, FeetPlan vector) at time t. feet (4, 3): the
    measured touch-down points (`touchdown_points`) if has_feet, else the estimate's contact points."""
    o = plan_layout(n)
    dt, behavior, t_plan = plan[o[2]], plan[o[12]], plan[o[12] + 1]
    x_cmd = plan[o[3]:o[3] + 18]
    v_drive, a_drive, v_step = plan[o[4]:o[4] + 3], plan[o[5]:o[5] + 3], plan[o[6]:o[6] + 3]
    stance_s, swing_s = plan[o[10]:o[10] + 4], plan[o[11]:o[11] + 4]
    tau = max(0.0, t - t_plan)
    contact, phase = phase_now(plan, n, tau)
    s = state.copy()
    anchor = s[_S_ANCHOR:_S_ANCHOR + 12].copy().reshape(4, 3)
    lift_off = s[_S_LIFT:_S_LIFT + 12].copy().reshape(4, 3)
    landing = s[_S_LAND:_S_LAND + 12].copy().reshape(4, 3)
    ground = s[_S_GROUND:_S_GROUND + 4].copy()
    cp = feet.copy() if has_feet else est[_E_CP:_E_CP + 12].copy().reshape(4, 3)
    p_est = est[_E_POS:_E_POS + 3]
    rsh_est = rotate_rows(p_sh, rotation_rpy(est[_E_RPY:_E_RPY + 3]))
    measured_rel = np.empty((4, 3))
    for i in range(4):
        for j in range(3):
            measured_rel[i, j] = cp[i, j] - p_est[j] - rsh_est[i, j]
    theta0 = x_cmd[0:3] - x_cmd[6:9] * dt
    p0 = x_cmd[3:6] - x_cmd[9:12] * dt
    theta_dot, p_dot = x_cmd[6:9], x_cmd[9:12]
    started = not state[_S_STARTED] < 0.5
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
            prev_c[i] = s[_S_CONTACT + i] > 0.5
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
        slip = math.sqrt((anchor[i, 0] - cp[i, 0]) ** 2 + (anchor[i, 1] - cp[i, 1]) ** 2) > fc[_REANCHOR]
        if touch[i] or slip or (has_feet and now_c[i]):
            anchor[i, :] = cp[i, :]
        if now_c[i]:
            anchor[i, 2] = ground[i]
    if not started:
        s[_S_STARTED] = 1.0

    # Landing target of the swinging legs (Eq. 5.23 from the estimate), frozen once xy has arrived.
    p_body = p0 + p_dot * tau
    rsh = rotate_rows(p_sh, rotation_rpy(theta0 + theta_dot * tau))
    height = p_body[2] - (ground[0] + ground[1] + ground[2] + ground[3]) / 4.0
    off = landing_offsets_one(fc, stance_s, est[_E_VEL:_E_VEL + 3], est[_E_OMEGA:_E_OMEGA + 3], rsh_est, v_step,
                              v_drive, height)
    for i in range(4):
        if behavior > 0.5:  # a jump lands at the leg's height below the shoulder at lift-off (5.2.3)
            off[i, 2] = measured_rel[i, 2] if lift[i] else lift_off[i, 2]
        else:
            off[i, 2] = ground[i] - p_body[2] - rsh[i, 2]
        if fc[_FROM_EST] > 0.5:  # from the shoulder where the body is, not where the plan has it
            for j in range(2):
                off[i, j] += p_est[j] + rsh_est[i, j] - p_body[j] - rsh[i, j]
        if (not now_c[i] and phase[i] < fc[_XY_FIN]) or lift[i]:
            landing[i, :] = off[i, :]

    z_apex = assist[0:4].copy()
    if not started or state[_S_T_PLAN] != t_plan:
        p_ref = feet_trajectory_k(fc, plan, n, p_sh, anchor, lift_off, landing, ground, z_apex, jump_target)
        s[_S_P_REF:] = p_ref.ravel()
        s[_S_T_PLAN] = t_plan

    # Feet command (Eq. 5.31-5.33): stance on the anchor, swing along f_swing from the body command.
    out = np.empty(12 * n + 40)
    out[:12 * n] = s[_S_P_REF:]
    sw_pos, sw_vel, sw_acc = np.empty(3), np.empty(3), np.empty(3)
    zeros = np.zeros(3)
    a_body = x_cmd[15:18]
    for i in range(4):
        at = 12 * n + 3 * i
        if now_c[i]:
            for j in range(3):
                out[at + j] = anchor[i, j]
                out[at + 12 + j] = v_drive[j] + assist[4 + 3 * i + j]
                out[at + 24 + j] = a_drive[j]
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
            out[at + j] = p_body[j] + rsh[i, j] + sw_pos[j]
            out[at + 12 + j] = p_dot[j] + sw_vel[j] / sw
            out[at + 24 + j] = a_body[j] + sw_acc[j] / sw**2
    out[12 * n + 36:] = z_apex
    s[_S_ANCHOR:_S_ANCHOR + 12] = anchor.ravel()
    s[_S_LIFT:_S_LIFT + 12] = lift_off.ravel()
    s[_S_LAND:_S_LAND + 12] = landing.ravel()
    s[_S_GROUND:_S_GROUND + 4] = ground
    s[_S_CONTACT:_S_CONTACT + 4] = contact
    return s, out


@kernel
def footstep_update_k(fc: np.ndarray, p_sh: np.ndarray, legs: np.ndarray, r: float, b_end: float, state: np.ndarray,
                      plan: np.ndarray, est: np.ndarray, assist: np.ndarray, q: np.ndarray, has_q: bool, n: int,
                      t: float, dt_tick: float, jump_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The FootstepPlanner's update in one call: the measured feet from the encoders q (12) if has_q and
    every angle is finite (`touchdown_points`), else the estimate's contact points; then `footstep_tick_k`."""
    finite = has_q
    for v in q:
        finite = finite and np.isfinite(v)
    feet = touchdown_points(legs, r, b_end, est, q) if finite else np.zeros((4, 3))
    return footstep_tick_k(fc, p_sh, state, plan, est, assist, n, t, dt_tick, feet, finite, jump_target)


def warm_up_footstep(fc: np.ndarray, p_sh: np.ndarray, n: int, legs: np.ndarray, r: float, b_end: float) -> None:
    """Compile (or load) the footstep kernels with the signatures of the 500 Hz loop."""
    from hybrid_drake.model.estimated_state import ESTIMATE_SIZE
    from hybrid_drake.model.jit import warm_up
    from hybrid_drake.model.plan_ports import BodyPlan

    est, plan = np.zeros(ESTIMATE_SIZE), np.zeros(BodyPlan.size(n))
    state = np.zeros(_S_P_REF + 12 * n)
    state.flags.writeable = False  # as Drake's discrete state get_value() hands it over (one signature)
    warm_up((footstep_update_k, (fc, p_sh, legs, r, b_end, state, plan, est, np.zeros(16), np.zeros(12), True, n, 0.0,
                                 0.002, np.zeros(3))))

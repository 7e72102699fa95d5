"""Footstep planner of the driving-stepping behaviour (thesis 5.2): landing offsets, feet
trajectory P_ref and feet command, as numpy functions over the four legs (FR, FL, HR, HL).

Frames: G (world); R = body origin with G's axes. p_sh (4, 3) are the shoulders in B: the abad
joints moved sideways by l1 into the wheel planes (`shoulders`), so a zero landing offset puts
the wheel straight under its shoulder, where the default stance has it.

Stance feet: Eq. 5.30 moves a contact foot by -v_g dt in R, i.e. "only with the driving velocity in
G" as the thesis explains it. We integrate exactly that statement in G (anchor += v_d dt, z on the
ground under the wheel), so a stance wheel does not slide when the body turns or changes height
(Eq. 5.30 as printed would carry it round with R(theta_k) p_sh); for a body that neither turns
nor moves vertically the two agree.
"""

from __future__ import annotations

import numpy as np

from hybrid_drake.config.locomotion_config import FootstepConfig
from hybrid_drake.model.kinematics import LegGeometry
from hybrid_drake.model.plan_ports import BodyPlan
from hybrid_drake.model.rotations import rotation_rpy
from hybrid_drake.model.rotations import rotation_rpy_batch as rotation_stack
from hybrid_drake.planning.swing_trajectory import f_swing, f_swing_jump

GRAVITY = 9.81  # m/s^2


def shoulders(geom: LegGeometry) -> np.ndarray:
    """p_sh (4, 3) in B: abad joints plus the lateral offset l1 into each wheel plane."""
    out = np.array(geom.hip_offsets, dtype=float)
    out[:, 1] += geom.l1
    return out


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b over the last axis (3), broadcasting: np.cross's arithmetic without its per-call axis
    bookkeeping, which costs more than the product on (4, 3) arrays at 500 Hz."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    x = a1 * b2 - a2 * b1
    out = np.empty(x.shape + (3,))  # the broadcast shape, without np.broadcast_shapes' cost
    out[..., 0] = x
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def landing_offset(cfg: FootstepConfig, t_stance: np.ndarray, p_dot: np.ndarray, omega: np.ndarray, rpy: np.ndarray,
                   v_step: np.ndarray, v_drive: np.ndarray, p_sh: np.ndarray, height: float) -> np.ndarray:
    """p_off (4, 3) of Eq. 5.23-5.27, R frame, relative to the shoulder at touch-down.

    p_sym = t_stance / 2 (v_hat + v_sh) + k1 (v_hat - v_g^cmd) + k2 v_sh (Eq. 5.24), v_hat = p_dot - v_d^cmd
    (Eq. 5.26), v_sh = omega x (R p_sh) (Eq. 5.27); p_cen = h / (2 g) p_dot x omega (Eq. 5.25). Only xy
    is an offset (landing height is the ground's); each axis clamped to +-max_offset, as
    Cheetah-Software clamps its footstep, so no target leaves the leg's reach.
    """
    return landing_offsets(cfg, t_stance, p_dot, omega, p_sh @ rotation_rpy(rpy).T, v_step, v_drive, height)


def landing_offsets(cfg: FootstepConfig, t_stance: np.ndarray, p_dot: np.ndarray, omega: np.ndarray,
                    rsh: np.ndarray, v_step: np.ndarray, v_drive: np.ndarray, height) -> np.ndarray:
    """`landing_offset` for K body states at once: p_dot, omega, v_step, v_drive (..., 3), rsh = R p_sh
    (..., 4, 3), height (...) -> (..., 4, 3); with no leading axes, that of one state."""
    p_dot, omega = np.asarray(p_dot)[..., None, :], np.asarray(omega)[..., None, :]
    v_hat = p_dot - np.asarray(v_drive)[..., None, :]
    v_sh = cross(omega, rsh)
    sym = 0.5 * t_stance[:, None] * (v_hat + v_sh) + cfg.k1 * (v_hat - np.asarray(v_step)[..., None, :]) + cfg.k2 * v_sh
    cen = (np.asarray(height)[..., None, None] / (2.0 * GRAVITY)) * cross(p_dot, omega)
    out = sym + cen
    lim = cfg.max_offset
    out[..., :2] = np.minimum(np.maximum(out[..., :2], -lim), lim)
    out[..., 2] = 0.0
    return out


def plan_origin(plan: BodyPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(theta, p, theta_dot, p_dot) of the body command at plan.t_plan (Eq. 5.15 one step back)."""
    x = plan.x_cmd
    return x[0:3] - x[6:9] * plan.dt, x[3:6] - x[9:12] * plan.dt, x[6:9], x[9:12]


def phase_at(plan: BodyPlan, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(contact, sub-phase) of each leg tau seconds after the plan, between two planner ticks.

    Runs the plan's sub-phase on at its duration; a sub-phase that ends before the next plan
    hands over to the other one (once: a planner period is shorter than any sub-phase).
    """
    contact = plan.contact.copy()
    dur = np.where(contact > 0.5, plan.stance_s, plan.swing_s)
    phase = plan.phase + tau / np.maximum(dur, 1e-9)
    flip = (phase >= 1.0) & (plan.swing_s > 0.0) & (plan.stance_s > 0.0)
    new_dur = np.where(contact > 0.5, plan.swing_s, plan.stance_s)
    phase = np.where(flip, (phase - 1.0) * dur / np.maximum(new_dur, 1e-9), phase)
    contact = np.where(flip, 1.0 - contact, contact)
    always = plan.swing_s <= 0.0
    return np.where(always, 1.0, contact), np.where(always, phase % 1.0, np.clip(phase, 0.0, 1.0))


def leg_timeline(contact: np.ndarray, phase: np.ndarray, stance_s: np.ndarray, swing_s: np.ndarray,
                 times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(contact (K, 4), swing phase (K, 4)) at `times` (K,) s from now, from the sub-phases now.

    Sub-phases repeat with the durations of now (a gait change in progress shows up in S_ref, and
    in P_ref from the next plan on). Swing phase is 0 in contact.
    """
    sw = np.maximum(swing_s, 1e-9)
    # Time since the start of the current cycle, counted from the start of a swing.
    since_swing = np.where(contact > 0.5, sw + phase * stance_s, phase * swing_s)[None, :] + times[:, None]
    cyc = since_swing % (stance_s + sw)
    in_swing = cyc < sw
    never = (swing_s <= 0.0)[None, :]
    c = np.where(never | ~in_swing, 1.0, 0.0)
    return c, np.where(c > 0.5, 0.0, cyc / sw)


def feet_trajectory(cfg: FootstepConfig, plan: BodyPlan, p_sh: np.ndarray, anchor: np.ndarray, lift_off: np.ndarray,
                    landing: np.ndarray, ground: np.ndarray, z_apex: np.ndarray, contact: np.ndarray,
                    phase: np.ndarray, jump_target: np.ndarray | None = None) -> np.ndarray:
    """P_ref (N, 4, 3) of Eq. 5.28-5.30, R frame, at the times of X_ref (t_plan + (k + 1) dt).

    anchor (4, 3): planned stance points in G now; lift_off (4, 3): p_hat at the lift-off of the legs
    swinging now; landing (4, 3): their landing targets (R, relative to the shoulder); ground (4,):
    ground height under each wheel, G. contact/phase: the legs' sub-phases at t_plan. Later swings
    land at Eq. 5.23's offset from X_ref's step of their lift-off (thesis 5.2.1), on the same ground.
    While jumping (plan.behavior 1) the flight is f_swing_jump towards jump_target (Eq. 5.34's
    p_planner), landing at the height relative to the shoulder it lifted off at.
    """
    n, dt = plan.x_ref.shape[0], plan.dt
    times = dt * np.arange(1, n + 1)
    c_k, phi_k = leg_timeline(contact, phase, plan.stance_s, plan.swing_s, times)
    theta0, p0, _, _ = plan_origin(plan)
    x_ref = plan.x_ref
    # Everything that does not depend on the lift-off/touch-down recursion, for all N steps at once.
    rsh_k = p_sh @ rotation_stack(x_ref[:, 0:3]).transpose(0, 2, 1)  # (N, 4, 3)
    # Driving and stepping velocities along the planned heading (Eq. 5.2 on the turning track).
    turn = rotation_stack(np.stack([np.zeros(n), np.zeros(n), x_ref[:, 2] - theta0[2]], axis=1))
    v_d, v_g = turn @ plan.v_drive, turn @ plan.v_step
    future_k = landing_offsets(cfg, plan.stance_s, x_ref[:, 9:12], x_ref[:, 6:9], rsh_k, v_g, v_d,
                               x_ref[:, 5] - ground.mean())
    future_k[:, :, 2] = ground - x_ref[:, 5:6] - rsh_k[:, :, 2]
    c_all = c_k > 0.5
    base = np.empty((n, 4, 3))  # stance: the anchor; swing: the shoulder, f_swing added below
    lift_k, land_k = np.empty((n, 4, 3)), np.empty((n, 4, 3))
    anchor, lift_off, landing = anchor.copy(), lift_off.copy(), landing.copy()
    prev_c, prev_p, prev_rsh = contact > 0.5, p0, p_sh @ rotation_rpy(theta0).T
    for k in range(n):
        p_k, rsh, c = x_ref[k, 3:6], rsh_k[k], c_all[k]
        touch = c & ~prev_c
        lift = ~c & prev_c
        lift_off = np.where(lift[:, None], anchor - prev_p - prev_rsh, lift_off)
        anchor = np.where(touch[:, None], p_k + rsh + landing, anchor + v_d[k] * dt)
        anchor[:, 2] = ground
        landing = np.where(lift[:, None], future_k[k], landing)
        lift_k[k], land_k[k] = lift_off, landing
        base[k] = np.where(c[:, None], anchor - p_k, rsh)
        prev_c, prev_p, prev_rsh = c, p_k, rsh
    if plan.behavior > 0.5:
        land_k[:, :, 2] = lift_k[:, :, 2]
        target = np.zeros(3) if jump_target is None else jump_target
        swing_p, _, _ = f_swing_jump(cfg, phi_k.ravel(), lift_k.reshape(-1, 3), land_k.reshape(-1, 3), target)
    else:
        swing_p, _, _ = f_swing(cfg, phi_k.ravel(), lift_k.reshape(-1, 3), land_k.reshape(-1, 3),
                                np.tile(z_apex, n))
    return np.where(c_all[:, :, None], base, base + swing_p.reshape(n, 4, 3))


def feet_command(cfg: FootstepConfig, plan: BodyPlan, tau: float, p_sh: np.ndarray, contact: np.ndarray,
                 phase: np.ndarray, anchor: np.ndarray, lift_off: np.ndarray, landing: np.ndarray, z_apex: np.ndarray,
                 v_assist: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Feet command (p, p_dot, p_ddot), each (4, 3) in G, tau s after the plan (Eq. 5.31-5.33).

    Contact: p on the stance anchor (moving with v_d), p_dot = v_d^cmd + p_dot_assistant, p_ddot = a_d^cmd.
    Swing: body command + R(theta) p_sh + f_swing, with f' / T_swing and f'' / T_swing^2.
    """
    theta0, p0, theta_dot, p_dot = plan_origin(plan)
    theta, p_body = theta0 + theta_dot * tau, p0 + p_dot * tau
    rsh = p_sh @ rotation_rpy(theta).T
    return feet_command_at(cfg, plan, p_body, p_dot, rsh, contact, phase, anchor, lift_off, landing, z_apex, v_assist)


def feet_command_at(cfg: FootstepConfig, plan: BodyPlan, p_body: np.ndarray, p_dot: np.ndarray, rsh: np.ndarray,
                    contact: np.ndarray, phase: np.ndarray, anchor: np.ndarray, lift_off: np.ndarray,
                    landing: np.ndarray, z_apex: np.ndarray,
                    v_assist: np.ndarray,
                    jump_target: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`feet_command` from the body command at that time (p_body, p_dot, rsh = R(theta) p_sh),
    for a caller that has them already; while jumping the swing is f_swing_jump to jump_target."""
    c = (contact > 0.5)[:, None]
    if c.all():  # no swing leg: f_swing would be computed only to be discarded
        return anchor.copy(), np.broadcast_to(plan.v_drive + v_assist, (4, 3)).copy(), \
            np.broadcast_to(plan.a_drive, (4, 3)).copy()
    sw = np.maximum(plan.swing_s, 1e-9)[:, None]
    target = np.zeros(3) if jump_target is None else np.asarray(jump_target)
    if plan.behavior > 1.5:  # landing (jump_planner.landing_plan): from the tuck back to the lift-off length
        f, df, ddf = f_swing_jump(cfg, phase, landing + target, landing, np.zeros(3))
    elif plan.behavior > 0.5:
        f, df, ddf = f_swing_jump(cfg, phase, lift_off, landing, target)
    else:
        f, df, ddf = f_swing(cfg, phase, lift_off, landing, z_apex)
    pos = np.where(c, anchor, p_body + rsh + f)
    vel = np.where(c, plan.v_drive + v_assist, p_dot + df / sw)
    acc = np.where(c, plan.a_drive, plan.x_cmd[15:18] + ddf / sw**2)
    return pos, vel, acc

"""The driving assistant's tick (thesis 5.3, driving_assistant.assistant_tick) as one compiled kernel
(hybrid_drake/model/jit.py, issue 10). Same arithmetic as the numpy functions of driving_assistant.py, which
stay the reference the tests hold it to (tests/test_planning_kernels.py); AssistantConfig packed once
by `pack_assistant_config`.
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.config.locomotion_config import AssistantConfig
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.rotations import rotation_rpy
from hybrid_drake.planning.footstep_kernels import plan_layout, rotate_rows, touchdown_points
from hybrid_drake.planning.gait_kernels import finite_or_zero, gait_target_k

# pack_assistant_config's layout.
_SX, _SY, _FILTER_TC, _KP, _ANCHOR_TC, _SWING_H, _PERIOD_MIN, _PRINTED, _TURN_FF, _MIN_SWING, _STEP_THR = range(11)
# driving_assistant's state: started, p_hat (4, 3) R, filtered error (4, 3) B, held utility (4), last contact (4).
_STARTED, _ANCHOR, _ERR, _U, _CONTACT = 0, 1, 13, 25, 29
# ModifiedCommand fields read here.
_V_STEP_X, _V_STEP_Y, _V_YAW, _GAIT, _CHARACTER = 7, 8, 9, 18, 19


def pack_assistant_config(cfg: AssistantConfig) -> np.ndarray:
    return np.array([cfg.sigma_x, cfg.sigma_y, cfg.filter_time_constant, cfg.k_p, cfg.anchor_time_constant,
                     cfg.swing_height, cfg.period_min, 1.0 if cfg.period_rule == "printed" else 0.0,
                     1.0 if cfg.turn_feedforward else 0.0, cfg.min_swing_s, cfg.step_threshold], dtype=float)


@kernel
def assistant_tick_k(ac: np.ndarray, gc: np.ndarray, gaits: np.ndarray, legs: np.ndarray, r: float, b_end: float,
                     p_sh: np.ndarray, state: np.ndarray, est: np.ndarray, q: np.ndarray, plan: np.ndarray,
                     command: np.ndarray, n: int, dt: float,
                     plain_z: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """driving_assistant.assistant_tick: (new state, assistant_command (16), assistant_gait (5), log (17))."""
    o = plan_layout(n)
    v_step = plan[o[6]:o[6] + 3]
    rpy = est[10:13]
    rot = rotation_rpy(rpy)
    feet = touchdown_points(legs, r, b_end, est, q)
    rsh = rotate_rows(p_sh, rot)
    s = state.copy()
    started = not state[_STARTED] < 0.5
    if not started:
        s[_STARTED] = 1.0
    relax = 1.0 - math.exp(-dt / ac[_ANCHOR_TC])
    alpha = 1.0 - math.exp(-dt / ac[_FILTER_TC])  # low_pass of Eq. 5.35
    v_yaw = finite_or_zero(command[_V_YAW])
    err, u, now_c = np.empty((4, 3)), np.empty(4), np.empty(4, dtype=np.bool_)
    v_assist = np.zeros((4, 3))
    sh, rel, p_hat, raw, d = np.empty(3), np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for i in range(4):
        now_c[i] = plan[o[8] + i] > 0.5
        for j in range(3):
            sh[j] = est[j] + rsh[i, j]  # the measured shoulder, G
            rel[j] = feet[i, j] - sh[j]
        if not started:
            for j in range(3):
                s[_ANCHOR + 3 * i + j], s[_ERR + 3 * i + j] = rel[j], 0.0
            s[_U + i] = 1.0
        prev_c = now_c[i] if not started else s[_CONTACT + i] > 0.5
        stance = prev_c and now_c[i]
        # Eq. 5.30 in R: a contact foot moves by -v_g dt; relaxed towards the measured one.
        for j in range(3):
            a = s[_ANCHOR + 3 * i + j]
            p_hat[j] = a - v_step[j] * dt + relax * (rel[j] - a) if stance else rel[j]
            d[j] = sh[j] + p_hat[j] - feet[i, j]
        for k in range(3):  # Eq. 5.35 unfiltered, in B: (p_cmd - p_foot) R
            raw[k] = d[0] * rot[0, k] + d[1] * rot[1, k] + d[2] * rot[2, k] if stance else 0.0
            prev = s[_ERR + 3 * i + k]
            err[i, k] = prev + alpha * (raw[k] - prev)
            s[_ANCHOR + 3 * i + k] = p_hat[k]
            s[_ERR + 3 * i + k] = err[i, k]
        if now_c[i]:  # Eq. 5.36
            u[i] = math.exp(-err[i, 0] ** 2 / (2.0 * ac[_SX] ** 2) - err[i, 1] ** 2 / (2.0 * ac[_SY] ** 2))
        else:
            u[i] = s[_U + i]
        s[_U + i] = u[i]
        s[_CONTACT + i] = 1.0 if now_c[i] else 0.0
        if now_c[i]:
            # Eq. 5.37 in G: [k_p, 0, 0] (.) p_error in B, rotated; turn_feedforward: the body-x part of
            # omega x (R p_sh) (driving_assistant.turn_rolling).
            x_b = ac[_KP] * err[i, 0]
            if ac[_TURN_FF] > 0.5:
                vx, vy = -v_yaw * rsh[i, 1], v_yaw * rsh[i, 0]
                x_turn = vx * rot[0, 0] + vy * rot[1, 0]
                for k in range(3):
                    v_assist[i, k] = x_b * rot[k, 0] + x_turn * rot[k, 0]
            else:
                for k in range(3):
                    v_assist[i, k] = x_b * rot[k, 0]
    target = gait_target_k(gc, gaits, finite_or_zero(command[_GAIT]), finite_or_zero(command[_CHARACTER]))
    # Eq. 5.38-5.40 (driving_assistant.dynamic_gait); a swing shorter than min_swing_s becomes contact.
    mean = (u[0] + u[1] + u[2] + u[3]) / 4.0
    period = max((mean if ac[_PRINTED] > 0.5 else 1.0 - mean) * target[8], ac[_PERIOD_MIN])
    phi_c, phi_s, z_apex = np.empty(4), np.empty(4), np.empty(4)
    for i in range(4):
        swing_gait = 1.0 - target[4 + i]
        phi_c[i], phi_s[i] = target[4 + i] + swing_gait * u[i], swing_gait * (1.0 - u[i])
        if phi_s[i] * period < ac[_MIN_SWING]:
            phi_c[i], phi_s[i] = 1.0, 0.0
        z_apex[i] = ac[_SWING_H] * (1.0 - u[i])
    if math.hypot(finite_or_zero(command[_V_STEP_X]), finite_or_zero(command[_V_STEP_Y])) > ac[_STEP_THR]:
        for i in range(4):  # stepping: the plain gait (driving_assistant's module docstring)
            phi_c[i], phi_s[i], z_apex[i] = target[4 + i], 1.0 - target[4 + i], plain_z
        period = target[8]
        v_assist[:, :] = 0.0
    command_out = np.empty(16)
    command_out[0:4] = z_apex
    command_out[4:16] = v_assist.ravel()
    gait = np.empty(5)
    gait[0] = period
    gait[1:5] = phi_c
    log = np.empty(17)
    log[0:4], log[4:8], log[8:12], log[12:16], log[16] = u, z_apex, phi_c, phi_s, period
    return s, command_out, gait, log


def warm_up_assistant(ac: np.ndarray, gc: np.ndarray, gaits: np.ndarray, legs: np.ndarray, r: float, b_end: float,
                      p_sh: np.ndarray, n: int) -> None:
    """Compile (or load) the kernel with the loop's signature (the state read-only, as Drake hands it)."""
    from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE
    from hybrid_drake.model.estimated_state import ESTIMATE_SIZE
    from hybrid_drake.model.plan_ports import BodyPlan

    state = np.zeros(33)
    state.flags.writeable = False
    warm_up((assistant_tick_k, (ac, gc, gaits, legs, r, b_end, p_sh, state, np.zeros(ESTIMATE_SIZE), np.zeros(12),
                                np.zeros(BodyPlan.size(n)), np.zeros(MODIFIED_COMMAND_SIZE), n, 0.0125, 0.06)))

"""The WBIC's tasks (thesis 5.5, Eq. 3.18) stacked row-wise for the passes (wbic_passes.py): body
orientation, body position, all swing feet, with their Jacobians, drifts, errors, desired velocities
and commanded accelerations, from `WholeBodyModel`'s quantities of the tick. Kernels (model/jit.py).
"""

from __future__ import annotations

import math

import numpy as np

from hybrid_drake.control.wbic_linalg import log3_into
from hybrid_drake.model.jit import kernel
from hybrid_drake.model.plan_ports import CMD_P, CMD_P_DDOT, CMD_P_DOT, CMD_THETA, CMD_THETA_DDOT, CMD_THETA_DOT
from hybrid_drake.model.rotations import rotation_rpy

MAX_TASK_ROWS = 18  # orientation 3 + position 3 + up to four swing feet 12


@kernel
def euler_to_angular_into(rpy: np.ndarray, rpy_dot: np.ndarray, rpy_ddot: np.ndarray, w: np.ndarray,
                          wd: np.ndarray) -> None:
    """Angular velocity and acceleration in G from Euler angles of Eq. 4.1 and their rates:
    omega = E(theta) theta_dot, omega_dot = E theta_ddot + E_dot theta_dot. The state command of
    Eq. 5.8 carries Euler rates; the orientation task of Eq. 3.18 works on omega."""
    th, ps = rpy[1], rpy[2]
    pd, td, yd = rpy_dot[0], rpy_dot[1], rpy_dot[2]
    pdd, tdd, ydd = rpy_ddot[0], rpy_ddot[1], rpy_ddot[2]
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ps), math.cos(ps)
    w[0], w[1], w[2] = cp * ct * pd - sp * td, sp * ct * pd + cp * td, -st * pd + yd
    wd[0] = cp * ct * pdd - sp * tdd + pd * (-sp * ct * yd - cp * st * td) - cp * yd * td
    wd[1] = sp * ct * pdd + cp * tdd + pd * (cp * ct * yd - sp * st * td) - sp * yd * td
    wd[2] = -st * pdd + ydd - ct * td * pd


@kernel
def stack_tasks(R: np.ndarray, p_base: np.ndarray, w_B: np.ndarray, v_G: np.ndarray, v: np.ndarray,
                contact: np.ndarray, x_cmd: np.ndarray, feet_p: np.ndarray, feet_v: np.ndarray,
                feet_a: np.ndarray, gains: np.ndarray, Jf: np.ndarray, df: np.ndarray, p: np.ndarray,
                Rs: np.ndarray, T_J: np.ndarray, T_drift: np.ndarray, T_err: np.ndarray, T_vel: np.ndarray,
                T_acc: np.ndarray, bounds: np.ndarray) -> int:
    """The tasks of thesis 5.5 in priority order, rows stacked into T_* (MAX_TASK_ROWS, ...): body
    orientation (rotation error in G, omega from the Euler rates), body position, all swing feet in
    one task (they do not overlap), with the commanded accelerations of Eq. 3.18
    acc = a_des + kp e + kd (v_des - v). gains (6, 3): kp, kd of orientation, position, foot.
    Task t is rows bounds[t]:bounds[t + 1]; returns the number of tasks (2, or 3 with a swing foot).
    Rs (2, 3, 3): scratch."""
    nv = v.shape[0]
    rows = 6
    for i in range(4):
        if not contact[i] > 0.5:
            rows += 3
    T_J[:rows] = 0.0
    T_drift[:3] = 0.0
    # Orientation: omega in G = R omega_B; error log(R_cmd R^T) in G.
    R_cmd = rotation_rpy(x_cmd[CMD_THETA:CMD_THETA + 3])
    for a in range(3):
        for b in range(3):
            Rs[0, a, b] = R_cmd[a, 0] * R[b, 0] + R_cmd[a, 1] * R[b, 1] + R_cmd[a, 2] * R[b, 2]
    log3_into(Rs[0], Rs[1], T_err[0:3])
    euler_to_angular_into(x_cmd[CMD_THETA:CMD_THETA + 3], x_cmd[CMD_THETA_DOT:CMD_THETA_DOT + 3],
                          x_cmd[CMD_THETA_DDOT:CMD_THETA_DDOT + 3], T_vel[0:3], T_acc[0:3])
    for k in range(3):
        T_J[k, 3:6] = R[k]
        T_J[3 + k, 0:3] = R[k]
        e = T_err[k]
        T_acc[k] = T_acc[k] + gains[0, k] * e + gains[1, k] * (T_vel[k] - w_B[k])
        # Position: p_dot = R v_B, p_ddot = R (v_B_dot + w_B x v_B).
        e = x_cmd[CMD_P + k] - p_base[k]
        T_err[3 + k] = e
        T_vel[3 + k] = x_cmd[CMD_P_DOT + k]
        T_acc[3 + k] = x_cmd[CMD_P_DDOT + k] + gains[2, k] * e + gains[3, k] * (x_cmd[CMD_P_DOT + k] - v_G[k])
    wv0 = v[4] * v[2] - v[5] * v[1]
    wv1 = v[5] * v[0] - v[3] * v[2]
    wv2 = v[3] * v[1] - v[4] * v[0]
    for k in range(3):
        T_drift[3 + k] = R[k, 0] * wv0 + R[k, 1] * wv1 + R[k, 2] * wv2
    bounds[0], bounds[1], bounds[2] = 0, 3, 6
    if rows == 6:
        return 2
    at = 6
    for i in range(4):
        if contact[i] > 0.5:
            continue
        for k in range(3):
            s = 0.0
            for j in range(nv):
                T_J[at + k, j] = Jf[i, k, j]
                s += Jf[i, k, j] * v[j]
            e = feet_p[i, k] - p[i, k]
            T_drift[at + k] = df[i, k]
            T_err[at + k] = e
            T_vel[at + k] = feet_v[i, k]
            T_acc[at + k] = feet_a[i, k] + gains[4, k] * e + gains[5, k] * (feet_v[i, k] - s)
        at += 3
    bounds[3] = at
    return 3

"""The driving-jumping behaviour of the trajectory and contact planner (thesis 5.1.2 "Hybrid
Driving-Jumping", 5.1.3, Figure 5.3) as plain numpy functions over the jump's elapsed time e
(the thesis's s, in seconds here: the planner runs at 80 Hz, the plan's step dt = T_J / N is
longer).

The plan: only the driving velocity v_d is kept; the body accelerates along z with a_J (Eq. 5.16,
re-solved every tick) until t_acc, then falls with g (Eq. 5.21); the pitch follows two cubic
splines meeting at t_tilt (0 -> theta_tilt -> 0); front legs leave the ground at t_c^front, hind
legs at t_c^hind (5.1.3); the horizon covers what is left of T_J = N dt with dt constant, so it
shrinks from N rows (rows past the end are marked -1 in S_ref: the MPC leaves them out).

Deviations, on purpose:
- Eq. 5.19/5.20 start each tick's plan with zero vertical velocity; here v_0 is the estimated
  vertical velocity, the same one Eq. 5.16 feeds back, so the plan reaches h_J^cmd at t_acc
  instead of restarting from rest every tick (the planner's driving-stepping X_ref also carries
  the velocities in x_0, trajectory_planner.py).
- Eq. 5.20 starts the orientation at the estimate; here roll is 0, pitch the tilt spline and yaw
  the heading at the jump's start, so the MPC and WBIC keep correcting roll and yaw errors while
  there is contact (relative references would let an error made at t = 0 stand).
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np

from hybrid_drake.config.jump_config import JumpConfig
from hybrid_drake.model.constants import GRAVITY
from hybrid_drake.model.estimated_state import POSITION, VELOCITY
from hybrid_drake.model.plan_ports import (
    STATE_SIZE,
    X_OMEGA,
    X_P,
    X_P_DOT,
    X_THETA,
    BodyPlan,
)
from hybrid_drake.planning.trajectory_planner import euler_rate_matrix

# The JumpTrigger's jump_request port, the planner's input: the request's time (-1 before any) and h_J.
JumpRequest = IntEnum("JumpRequest", {"time": 0, "height": 1})
JUMP_REQUEST_SIZE = 2
FRONT = np.array([True, True, False, False])  # FR, FL, HR, HL
_THETA, _P, _OMEGA, _P_DOT = (slice(at, at + 3) for at in (X_THETA, X_P, X_OMEGA, X_P_DOT))  # an X_ref row
OUTSIDE = -1.0  # S_ref entry of a row past the shrinking horizon (control/mpc.py drops those rows)


def jump_acceleration(cfg: JumpConfig, h_cmd: float, h: float, h_dot: float, s: float, min_tau: float) -> float:
    """a_J of Eq. 5.16: k_J (2 (h_cmd - h) / (t_acc - s)^2 - 2 h_dot / (t_acc - s)).

    Without k_J it is the constant acceleration that brings the height from h (moving at h_dot)
    to h_cmd in the t_acc - s left. The time left is at least min_tau (one planner tick), so the
    law stays finite at the end; the result is bounded to [-g, a_max] (the legs only push).
    """
    tau = max(cfg.t_acc - s, min_tau)
    a = cfg.k_j * (2.0 * (h_cmd - h) / tau**2 - 2.0 * h_dot / tau)
    return float(min(max(a, -GRAVITY), cfg.a_max))


def acceleration_target(cfg: JumpConfig, rise: float) -> float:
    """h_J^cmd - h_0 of Eq. 5.16: how far the body must rise during t_acc so that, accelerated
    evenly from rest, its flight apex is `rise` above where it started.

    The thesis leaves h_J^cmd's meaning to the tuning of k_J. Read literally (h_J^cmd = the apex),
    the body would reach the apex height already at t_acc with 2 h_J / t_acc upwards and fly far
    higher. Rising d in t_acc gives a take-off speed 2 d / t_acc, and the apex is
    d + 2 d^2 / (g t_acc^2) above the start: this solves that for d (the positive root).
    """
    c = 2.0 / (GRAVITY * cfg.t_acc**2)
    return (math.sqrt(1.0 + 4.0 * c * max(rise, 0.0)) - 1.0) / (2.0 * c)


def _cubic(x: float, x0: float, x1: float, y0: float, y1: float) -> tuple[float, float, float]:
    """Cubic with zero slope at both ends from (x0, y0) to (x1, y1); value, first, second derivative."""
    span = x1 - x0
    u = min(max((x - x0) / span, 0.0), 1.0)
    inside = 0.0 <= (x - x0) / span <= 1.0
    d = y1 - y0
    return (y0 + d * (3.0 * u**2 - 2.0 * u**3), inside * d * (6.0 * u - 6.0 * u**2) / span,
            inside * d * (6.0 - 12.0 * u) / span**2)


def tilt(cfg: JumpConfig, t: float) -> tuple[float, float, float]:
    """Pitch of the tilt trajectory (5.1.2, Figure 5.3) at jump time t: (theta, theta_dot, theta_ddot).

    Two cubic splines with zero rate at their ends, joined at t_tilt: 0 at t = 0 to theta_tilt at
    t_tilt, then back to 0 at T_J. Angle and rate are continuous at t_tilt (the rate is 0 there).
    """
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t < cfg.t_tilt:
        return _cubic(t, 0.0, cfg.t_tilt, 0.0, cfg.theta_tilt)
    if t < cfg.duration_s:
        return _cubic(t, cfg.t_tilt, cfg.duration_s, cfg.theta_tilt, 0.0)
    return 0.0, 0.0, 0.0


def contact_durations(cfg: JumpConfig) -> np.ndarray:
    """t_c per leg (FR, FL, HR, HL) of 5.1.3: t_c^front for the front pair, t_c^hind for the hind."""
    return np.where(FRONT, cfg.contact_front_s, cfg.contact_hind_s)


def jump_contact(cfg: JumpConfig, e: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(contact, sub-phase, stance_s, swing_s) per leg at jump time e, as BodyPlan carries them:
    a leg is in contact until its t_c, then swings (flies) until T_J, where it lands."""
    t_c = contact_durations(cfg)
    swing = cfg.duration_s - t_c
    contact = e < t_c
    phase = np.where(contact, e / t_c, (e - t_c) / swing)
    return contact.astype(float), np.clip(phase, 0.0, 1.0), t_c, swing


def jump_contact_trajectory(cfg: JumpConfig, e: float, dt: float, n: int) -> tuple[np.ndarray, int]:
    """S_ref (n, 4) of the jump (5.1.3) and the rows still in the horizon: row k is the contact on
    [e + k dt, e + (k + 1) dt), sampled at its start; rows at or past T_J are OUTSIDE."""
    starts = e + dt * np.arange(n)
    active = int(np.count_nonzero(starts < cfg.duration_s - 1e-9))
    s_ref = (starts[:, None] < contact_durations(cfg)[None, :]).astype(float)
    s_ref[active:] = OUTSIDE
    return s_ref, max(active, 1)


def _vertical(z: float, vz: float, t0: float, t1: float, t_acc: float, a_j: float) -> tuple[float, float]:
    """Height and vertical velocity after [t0, t1] under a_J before t_acc and -g after (Eq. 5.21)."""
    for lo, hi, a in ((t0, min(t1, t_acc), a_j), (max(t0, t_acc), t1, -GRAVITY)):
        if hi > lo:
            h = hi - lo
            z, vz = z + vz * h + 0.5 * a * h * h, vz + a * h
    return z, vz


def jump_plan(cfg: JumpConfig, n: int, estimate: np.ndarray, e: float, h_cmd: float, yaw: float,
              v_drive: np.ndarray, a_drive: np.ndarray, t: float, min_tau: float) -> BodyPlan:
    """The BodyPlan of the driving-jumping behaviour at jump time e (Eq. 5.13, 5.16-5.22).

    estimate: the EstimatedState vector; h_cmd: the absolute height h_J^cmd of Eq. 5.16 (height at
    the jump's start + h_J); yaw: the heading held through the jump; v_drive, a_drive (3): the
    driving velocity and acceleration command in G (Eq. 5.18). X_ref row k is at e + (k + 1) dt.
    """
    dt = cfg.duration_s / n
    p_hat, v_hat = np.asarray(estimate[POSITION], dtype=float), np.asarray(estimate[VELOCITY], dtype=float)
    a_j = jump_acceleration(cfg, h_cmd, float(p_hat[2]), float(v_hat[2]), e, min_tau)
    s_ref, active = jump_contact_trajectory(cfg, e, dt, n)
    x_ref = np.empty((n, STATE_SIZE))
    z, vz = float(p_hat[2]), float(v_hat[2])
    xy = p_hat[:2].copy()
    for k in range(n):
        ta, tb = e + k * dt, e + (k + 1) * dt
        if k < active:
            z, vz = _vertical(z, vz, ta, tb, cfg.t_acc, a_j)
            xy = xy + v_drive[:2] * dt
        theta = np.array([0.0, tilt(cfg, min(tb, cfg.duration_s))[0], yaw])
        rate = np.array([0.0, tilt(cfg, min(tb, cfg.duration_s))[1], 0.0])  # Eq. 5.17
        x_ref[k, _THETA] = theta
        x_ref[k, _P] = (xy[0], xy[1], z)
        x_ref[k, _OMEGA] = euler_rate_matrix(theta) @ rate
        x_ref[k, _P_DOT] = (v_drive[0], v_drive[1], vz)  # Eq. 5.18
    th0, th_dot0, th_ddot0 = tilt(cfg, e)
    theta_dot = np.array([0.0, th_dot0, 0.0])
    p_dot = np.array([v_drive[0], v_drive[1], v_hat[2]])
    a_s = np.array([a_drive[0], a_drive[1], a_j if e < cfg.t_acc else -GRAVITY])  # Eq. 5.21 at s
    theta_now = np.array([0.0, th0, yaw])
    x_cmd = np.concatenate([theta_now + theta_dot * dt, p_hat + p_dot * dt, theta_dot, p_dot,
                            [0.0, th_ddot0, 0.0], a_s])  # Eq. 5.22
    contact, phase, stance_s, swing_s = jump_contact(cfg, e)
    zero = np.zeros(3)
    return BodyPlan(x_ref, s_ref, dt, x_cmd, np.asarray(v_drive, dtype=float), np.asarray(a_drive, dtype=float),
                    zero, zero.copy(), contact, phase, stance_s, swing_s, 1.0, float(t))


def landing_plan(cfg: JumpConfig, n: int, estimate: np.ndarray, e: float, yaw: float, v_drive: np.ndarray,
                 a_drive: np.ndarray, t: float) -> BodyPlan:
    """The BodyPlan after T_J until touch-down (behaviour 2, `land`): still flying, so every leg
    swings (the footstep planner stretches them from the tuck back to their lift-off length over
    jump.land_s), the body falls with g, level, on the jump's heading. e: time since T_J."""
    dt = cfg.duration_s / n
    p_hat, v_hat = np.asarray(estimate[POSITION], dtype=float), np.asarray(estimate[VELOCITY], dtype=float)
    x_ref = np.zeros((n, STATE_SIZE))
    for k in range(n):
        tk = (k + 1) * dt
        x_ref[k, _THETA] = (0.0, 0.0, yaw)
        x_ref[k, _P] = (p_hat[0] + v_drive[0] * tk, p_hat[1] + v_drive[1] * tk,
                        p_hat[2] + v_hat[2] * tk - 0.5 * GRAVITY * tk * tk)
        x_ref[k, _P_DOT] = (v_drive[0], v_drive[1], v_hat[2] - GRAVITY * tk)
    p_dot = np.array([v_drive[0], v_drive[1], v_hat[2]])
    x_cmd = np.concatenate([[0.0, 0.0, yaw], p_hat + p_dot * dt, np.zeros(3), p_dot, np.zeros(3),
                            [a_drive[0], a_drive[1], -GRAVITY]])
    s_ref = np.zeros((n, 4))
    s_ref[1:] = OUTSIDE  # nothing to optimise in flight
    # The hind wheels pass the obstacle last: they stay tucked land_hind_delay_s longer.
    delay = np.where(FRONT, 0.0, cfg.land_hind_delay_s)
    phase = np.clip((e - delay) / cfg.land_s, 0.0, 1.0)
    zero = np.zeros(3)
    # stance_s 0: the footstep planner's phase_at never hands this swing over to a contact itself.
    return BodyPlan(x_ref, s_ref, dt, x_cmd, np.asarray(v_drive, dtype=float), np.asarray(a_drive, dtype=float),
                    zero, zero.copy(), np.zeros(4), phase, np.zeros(4), np.full(4, cfg.land_s), 2.0, float(t))


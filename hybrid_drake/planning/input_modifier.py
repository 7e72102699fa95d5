"""Input modifier (thesis 5.1.1): filtered accelerations and velocities, pose offsets.

The math works in the yaw frame; the rotation ^G R_y of Eq. 5.2 into the global frame is
applied by whoever holds the heading estimate (the planner), so this block needs no
estimate and has no feedback loop.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.controller_config import InputModifierConfig
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, USER_COMMAND_SIZE, ModifiedCommand, UserCommand
from hybrid_drake.model.jit import kernel, warm_up


def landing_acceleration(error: np.ndarray, jerk: float, dt: float) -> np.ndarray:
    """Largest acceleration (>= 0) from which decreasing it by `jerk * dt` every tick brings the
    velocity to rest exactly on a target `error` (>= 0) away, never past it.

    In units of u = jerk dt (acceleration) and jerk dt^2 (velocity), from a = x u the steps
    x, x - 1, ..., x - m (m = floor x) cover S(x) = (m + 1) x - m (m + 1) / 2, increasing and
    piecewise linear; this inverts it. Following the cap, a drops by exactly u per tick and
    the last step (x < 1) lands on the target.
    """
    e = np.asarray(error) / (jerk * dt * dt)
    m = np.floor(0.5 * (np.sqrt(1.0 + 8.0 * e) - 1.0))
    return (e + 0.5 * m * (m + 1.0)) / (m + 1.0) * jerk * dt


def filter_velocity(
    a_prev: np.ndarray, v_prev: np.ndarray, v_user: np.ndarray, v_max: float, a_max: float, err_scale: float,
    beta: float, dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of Eq. 5.1 and 5.2 (yaw frame): returns (a_k, v_k), both clamped.

    Eq. 5.1 as printed divides the velocity error by v_max, a dimensionless "acceleration"
    that reaches a_max only for errors near v_max (a 1 m/s step would take seconds). Here the
    normalised error (v_user - v) / err_scale is scaled by a_max: same low-pass form, and any
    error above err_scale asks for the full acceleration. That request is clamped to a_max before
    the low-pass (not only after it), so the acceleration never moves by more than beta a_max
    per tick: a large step starts as smoothly as a small one.

    The filtered acceleration lags, so on its own the velocity would overshoot the target.
    Towards the target the acceleration is therefore capped by `landing_acceleration` with
    the jerk the filter itself uses from rest (beta a_max per tick): it decays linearly to
    zero as the velocity lands on the target, without overshoot and without the jerk of
    cutting it to zero at once, which is what Eq. 5.1 exists to remove.
    """
    error = np.clip(v_user, -v_max, v_max) - v_prev  # land on v_max too, not run into the clamp
    a = (1.0 - beta) * a_prev + beta * np.clip(a_max * error / err_scale, -a_max, a_max)
    towards = np.sign(a) * np.sign(error) >= 0.0  # on the target (error 0) the cap is 0
    cap = landing_acceleration(np.abs(error), beta * a_max / dt, dt)
    a = np.where(towards, np.sign(a) * np.minimum(np.abs(a), cap), a)
    v = v_prev + a * dt
    return a, np.clip(v, -v_max, v_max)


def step_offset(prev: np.ndarray, target: np.ndarray, rate: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 5.4 / 5.5: move each offset towards its target at the maximum pose rate.

    Returns (offset_k, rate_k); the last step lands exactly on the target.
    """
    step = np.clip(target - prev, -rate * dt, rate * dt)
    return prev + step, step / dt


def modify(cfg: InputModifierConfig, state: np.ndarray, user: np.ndarray, dt: float) -> np.ndarray:
    """One tick of the input modifier: previous ModifiedCommand + UserCommand -> new one."""
    s, u = ModifiedCommand(state), UserCommand(user)
    out = ModifiedCommand(np.zeros(MODIFIED_COMMAND_SIZE))
    a, v = filter_velocity(np.array([s.a_drive_x, s.a_drive_y]), np.array([s.v_drive_x, s.v_drive_y]),
                           np.array([u.drive_vx, u.drive_vy]), cfg.v_max_drive, cfg.a_max_drive, cfg.err_scale_drive,
                           cfg.beta, dt)
    out.a_drive_x, out.a_drive_y = a
    out.v_drive_x, out.v_drive_y = v
    a, v = filter_velocity(np.array([s.a_step_x, s.a_step_y]), np.array([s.v_step_x, s.v_step_y]),
                           np.array([u.step_vx, u.step_vy]), cfg.v_max_step, cfg.a_max_step, cfg.err_scale_step,
                           cfg.beta, dt)
    out.a_step_x, out.a_step_y = a
    out.v_step_x, out.v_step_y = v
    a, v = filter_velocity(np.array([s.a_yaw]), np.array([s.v_yaw]), np.array([u.yaw_rate]),
                           cfg.v_max_yaw, cfg.a_max_yaw, cfg.err_scale_yaw, cfg.beta, dt)
    out.a_yaw, out.v_yaw = a[0], v[0]
    rpy_target = np.clip([u.roll_off, u.pitch_off, u.yaw_off], -np.array(cfg.max_rpy), cfg.max_rpy)
    rpy, rpy_rate = step_offset(np.array([s.roll_off, s.pitch_off, s.yaw_off]), rpy_target, cfg.pose_rate_rpy, dt)
    out.roll_off, out.pitch_off, out.yaw_off = rpy
    out.roll_rate, out.pitch_rate, out.yaw_off_rate = rpy_rate
    h_target = np.clip(u.height_off, *cfg.height_range)
    h, h_rate = step_offset(np.array([s.height_off]), np.array([h_target]), cfg.pose_rate_height, dt)
    out.height_off, out.height_rate = h[0], h_rate[0]
    out.gait, out.gait_character, out.behavior = u.gait, u.gait_character, u.behavior
    out.jump_height, out.jump_time = u.jump_height, u.jump_time
    return out[:]


def pack_modifier_config(cfg: InputModifierConfig) -> np.ndarray:
    """The config as `modify_k` reads it (once, in the constructor)."""
    return np.array([cfg.beta, cfg.v_max_drive, cfg.a_max_drive, cfg.err_scale_drive, cfg.v_max_step, cfg.a_max_step,
                     cfg.err_scale_step, cfg.v_max_yaw, cfg.a_max_yaw, cfg.err_scale_yaw, cfg.pose_rate_rpy,
                     cfg.pose_rate_height, *cfg.max_rpy, *cfg.height_range], dtype=float)


@kernel
def _filter_axis(a_prev: float, v_prev: float, v_user: float, v_max: float, a_max: float, err_scale: float,
                 beta: float, dt: float) -> tuple[float, float]:
    """`filter_velocity` (Eq. 5.1, 5.2) of one axis, `landing_acceleration` inlined."""
    error = min(max(v_user, -v_max), v_max) - v_prev
    a = (1.0 - beta) * a_prev + beta * min(max(a_max * error / err_scale, -a_max), a_max)
    if np.sign(a) * np.sign(error) >= 0.0:
        jerk = beta * a_max / dt
        e = abs(error) / (jerk * dt * dt)
        m = math.floor(0.5 * (math.sqrt(1.0 + 8.0 * e) - 1.0))
        cap = (e + 0.5 * m * (m + 1.0)) / (m + 1.0) * jerk * dt
        a = np.sign(a) * min(abs(a), cap)
    return a, min(max(v_prev + a * dt, -v_max), v_max)


@kernel
def modify_k(mc: np.ndarray, state: np.ndarray, user: np.ndarray, dt: float) -> np.ndarray:
    """`modify` as a kernel: previous ModifiedCommand + UserCommand -> new one; mc: pack_modifier_config."""
    out = np.zeros(23)
    beta = mc[0]
    for axis in range(2):  # drive (Eq. 5.1, 5.2), then step
        out[axis], out[5 + axis] = _filter_axis(state[axis], state[5 + axis], user[3 + axis], mc[1], mc[2], mc[3],
                                                beta, dt)
        out[2 + axis], out[7 + axis] = _filter_axis(state[2 + axis], state[7 + axis], user[5 + axis], mc[4], mc[5],
                                                    mc[6], beta, dt)
    out[4], out[9] = _filter_axis(state[4], state[9], user[7], mc[7], mc[8], mc[9], beta, dt)
    for j in range(4):  # Eq. 5.4 / 5.5: pose offsets (roll, pitch, yaw, height) at the maximum pose rate
        if j < 3:
            target, rate = min(max(user[10 + j], -mc[12 + j]), mc[12 + j]), mc[10]
        else:
            target, rate = min(max(user[13], mc[15]), mc[16]), mc[11]
        step = min(max(target - state[10 + j], -rate * dt), rate * dt)
        out[10 + j], out[14 + j] = state[10 + j] + step, step / dt
    out[18], out[19], out[20], out[21], out[22] = user[1], user[2], user[0], user[8], user[9]
    return out


class InputModifier(LeafSystem):
    """Thesis 5.1.1 at the planner rate.

    Input ports:
      user_command (UserCommand layout)
    Output ports:
      modified_command (ModifiedCommand layout, yaw frame), published from discrete state.
    The tick runs as the kernel `modify_k`, `modify`'s arithmetic, the config packed once.
    """

    def __init__(self, cfg: InputModifierConfig, rate_hz: float):
        super().__init__()
        self._cfg, self._dt = cfg, 1.0 / rate_hz
        self._mc = pack_modifier_config(cfg)
        frozen = np.zeros(MODIFIED_COMMAND_SIZE)
        frozen.flags.writeable = False  # the state as Drake's get_value() hands it over
        warm_up((modify_k, (self._mc, frozen, np.zeros(USER_COMMAND_SIZE), self._dt)))
        self._user = self.DeclareVectorInputPort("user_command", USER_COMMAND_SIZE)
        state = self.DeclareDiscreteState(MODIFIED_COMMAND_SIZE)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareStateOutputPort("modified_command", state)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        prev = context.get_discrete_state(0).get_value()
        discrete_state.set_value(0, modify_k(self._mc, prev, self._user.Eval(context), self._dt))

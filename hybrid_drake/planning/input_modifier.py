"""Input modifier (thesis 5.1.1): filtered accelerations and velocities, pose offsets.

The math works in the yaw frame; the rotation ^G R_y of Eq. 5.2 into the global frame is
applied by whoever holds the heading estimate (the planner), so this block needs no
estimate and has no feedback loop. One tick is the kernel `modify`, the config packed once
(`pack_modifier_config`, layout `ModifierParam`).
"""

from __future__ import annotations

import math
from enum import IntEnum

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.controller_config import InputModifierConfig
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, USER_COMMAND_SIZE, ModifiedCommand, UserCommand
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.layout import field_indices

M = field_indices(ModifiedCommand)
U = field_indices(UserCommand)
# pack_modifier_config's layout.
ModifierParam = IntEnum("ModifierParam", [(name, i) for i, name in enumerate((
    "beta", "v_max_drive", "a_max_drive", "err_scale_drive", "v_max_step", "a_max_step", "err_scale_step",
    "v_max_yaw", "a_max_yaw", "err_scale_yaw", "pose_rate_rpy", "pose_rate_height", "max_roll", "max_pitch",
    "max_yaw", "height_min", "height_max"))])
P = ModifierParam
# modify steps the pose offsets as one run: roll, pitch, yaw, height and their rates, in both layouts.
assert M.height_off - M.roll_off == U.height_off - U.roll_off == M.height_rate - M.roll_rate == 3


def pack_modifier_config(cfg: InputModifierConfig) -> np.ndarray:
    """The config as `modify` reads it (once, in the constructor), in ModifierParam's order."""
    return np.array([cfg.beta, cfg.v_max_drive, cfg.a_max_drive, cfg.err_scale_drive, cfg.v_max_step, cfg.a_max_step,
                     cfg.err_scale_step, cfg.v_max_yaw, cfg.a_max_yaw, cfg.err_scale_yaw, cfg.pose_rate_rpy,
                     cfg.pose_rate_height, *cfg.max_rpy, *cfg.height_range], dtype=float)


@kernel
def landing_acceleration(error: float, jerk: float, dt: float) -> float:
    """Largest acceleration (>= 0) from which decreasing it by `jerk * dt` every tick brings the
    velocity to rest exactly on a target `error` (>= 0) away, never past it.

    In units of u = jerk dt (acceleration) and jerk dt^2 (velocity), from a = x u the steps
    x, x - 1, ..., x - m (m = floor x) cover S(x) = (m + 1) x - m (m + 1) / 2, increasing and
    piecewise linear; this inverts it. Following the cap, a drops by exactly u per tick and
    the last step (x < 1) lands on the target.
    """
    e = error / (jerk * dt * dt)
    m = math.floor(0.5 * (math.sqrt(1.0 + 8.0 * e) - 1.0))
    return (e + 0.5 * m * (m + 1.0)) / (m + 1.0) * jerk * dt


@kernel
def filter_velocity(a_prev: float, v_prev: float, v_user: float, v_max: float, a_max: float, err_scale: float,
                    beta: float, dt: float) -> tuple[float, float]:
    """One step of Eq. 5.1 and 5.2 on one axis (yaw frame): returns (a_k, v_k), both clamped.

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
    error = min(max(v_user, -v_max), v_max) - v_prev  # land on v_max too, not run into the clamp
    a = (1.0 - beta) * a_prev + beta * min(max(a_max * error / err_scale, -a_max), a_max)
    if np.sign(a) * np.sign(error) >= 0.0:  # towards the target (on it, error 0, the cap is 0)
        a = np.sign(a) * min(abs(a), landing_acceleration(abs(error), beta * a_max / dt, dt))
    return a, min(max(v_prev + a * dt, -v_max), v_max)


@kernel
def step_offset(prev: float, target: float, rate: float, dt: float) -> tuple[float, float]:
    """Eq. 5.4 / 5.5: move an offset towards its target at the maximum pose rate.

    Returns (offset_k, rate_k); the last step lands exactly on the target.
    """
    step = min(max(target - prev, -rate * dt), rate * dt)
    return prev + step, step / dt


@kernel
def modify(mc: np.ndarray, state: np.ndarray, user: np.ndarray, dt: float) -> np.ndarray:
    """One tick of the input modifier: previous ModifiedCommand + UserCommand -> new one.
    mc: pack_modifier_config. Velocities by Eq. 5.1, 5.2 (`filter_velocity`), the pose offsets by
    Eq. 5.4, 5.5 (`step_offset`) towards the user's, clamped to the posture limits."""
    out = np.zeros(MODIFIED_COMMAND_SIZE)
    beta = mc[P.beta]
    for axis in range(2):  # drive (Eq. 5.1, 5.2), then step
        out[M.a_drive_x + axis], out[M.v_drive_x + axis] = filter_velocity(
            state[M.a_drive_x + axis], state[M.v_drive_x + axis], user[U.drive_vx + axis], mc[P.v_max_drive],
            mc[P.a_max_drive], mc[P.err_scale_drive], beta, dt)
        out[M.a_step_x + axis], out[M.v_step_x + axis] = filter_velocity(
            state[M.a_step_x + axis], state[M.v_step_x + axis], user[U.step_vx + axis], mc[P.v_max_step],
            mc[P.a_max_step], mc[P.err_scale_step], beta, dt)
    out[M.a_yaw], out[M.v_yaw] = filter_velocity(state[M.a_yaw], state[M.v_yaw], user[U.yaw_rate], mc[P.v_max_yaw],
                                                 mc[P.a_max_yaw], mc[P.err_scale_yaw], beta, dt)
    for j in range(4):  # roll, pitch, yaw, height offsets (consecutive in both layouts) at the maximum pose rate
        if j < 3:
            limit = mc[P.max_roll + j]
            target, rate = min(max(user[U.roll_off + j], -limit), limit), mc[P.pose_rate_rpy]
        else:
            target = min(max(user[U.height_off], mc[P.height_min]), mc[P.height_max])
            rate = mc[P.pose_rate_height]
        out[M.roll_off + j], out[M.roll_rate + j] = step_offset(state[M.roll_off + j], target, rate, dt)
    out[M.gait], out[M.gait_character], out[M.behavior] = user[U.gait], user[U.gait_character], user[U.behavior]
    out[M.jump_height], out[M.jump_time] = user[U.jump_height], user[U.jump_time]
    return out


class InputModifier(LeafSystem):
    """Thesis 5.1.1 at the planner rate.

    Input ports:
      user_command (UserCommand layout)
    Output ports:
      modified_command (ModifiedCommand layout, yaw frame), published from discrete state.
    The tick runs as the kernel `modify`, the config packed once.
    """

    def __init__(self, cfg: InputModifierConfig, rate_hz: float):
        super().__init__()
        self._cfg, self._dt = cfg, 1.0 / rate_hz
        self._mc = pack_modifier_config(cfg)
        frozen = np.zeros(MODIFIED_COMMAND_SIZE)
        frozen.flags.writeable = False  # the state as Drake's get_value() hands it over
        warm_up((modify, (self._mc, frozen, np.zeros(USER_COMMAND_SIZE), self._dt)))
        self._user = self.DeclareVectorInputPort("user_command", USER_COMMAND_SIZE)
        state = self.DeclareDiscreteState(MODIFIED_COMMAND_SIZE)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareStateOutputPort("modified_command", state)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        prev = context.get_discrete_state(0).get_value()
        discrete_state.set_value(0, modify(self._mc, prev, self._user.Eval(context), self._dt))

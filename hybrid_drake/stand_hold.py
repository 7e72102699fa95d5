"""Stand-up and hold: joint-space PD from the resting pose to the default pose, then hold it
while the wheels follow the drive command. Start-up behaviour, and the fallback when the
locomotion controller reports a fault. The PD itself runs in the joint drivers (the plant's
actuator PD); this block sends desired joint states and feed-forward torques.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake import kinematics
from hybrid_drake.controller_config import StandHoldConfig
from hybrid_drake.input_modifier import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.robot_interface import N_JOINTS
from hybrid_drake.robot_model import RobotModel

GRAVITY = 9.81


def smoothstep(s: float) -> tuple[float, float]:
    """Quintic ramp 0 -> 1 on s in [0, 1] with zero end velocities: (value, d value / d s)."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2), 30 * s**2 * (1 - s) ** 2


def wheel_speeds(v_forward: float, yaw_rate: float, wheel_y: np.ndarray, r_eff: np.ndarray) -> np.ndarray:
    """Wheel joint rates (rad/s) for skid-steer driving at v_forward with yaw_rate.

    A wheel at lateral position y moves at v - yaw_rate * y along the body x axis. The wheel
    joint turns about -y, so rolling forward is a negative joint rate.
    """
    return -(v_forward - yaw_rate * wheel_y) / r_eff


def limit_command(desired: np.ndarray, tau: np.ndarray, q_lo: np.ndarray, q_hi: np.ndarray, v_max: np.ndarray,
                  tau_max: np.ndarray, q_safe: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Clamps a joint command (32 desired, 16 torques) to the model's limits; a non-finite
    entry becomes the safe value (q_safe, zero velocity, zero torque). Returns (desired, tau,
    clean) where clean is False when anything had to be replaced."""
    n = len(tau)
    q, v = desired[:n], desired[n:]
    clean = bool(np.all(np.isfinite(desired)) and np.all(np.isfinite(tau)))
    q = np.clip(np.where(np.isfinite(q), q, q_safe), q_lo, q_hi)
    v = np.clip(np.where(np.isfinite(v), v, 0.0), -v_max, v_max)
    tau = np.clip(np.where(np.isfinite(tau), tau, 0.0), -tau_max, tau_max)
    return np.concatenate([q, v]), tau, clean


def gravity_feedforward(geom: kinematics.LegGeometry, q: np.ndarray, mass: float) -> np.ndarray:
    """Leg joint torques (4, 3) that hold m g / 4 on each wheel: tau = -J^T f_ground."""
    f_ground = np.array([0.0, 0.0, mass * GRAVITY / 4.0])
    return -np.einsum("lij,i->lj", kinematics.jacobian(geom, q), f_ground)


class StandHold(LeafSystem):
    """Stand up from wherever the legs are, then hold the default pose and drive.

    Input ports:
      modified_command (ModifiedCommand layout): drive velocity, yaw rate, height offset.
      leg_joint_position (12): measured, to start the ramp from the resting pose.
    Output ports (from discrete state, updated at `rate_hz`):
      joint_desired_state (32): desired positions (16) then velocities (16), leg-major.
      joint_feedforward_torque (16)
    Every output is finite and within the URDF's position, velocity and effort limits.
    """

    def __init__(self, robot: RobotModel, cfg: StandHoldConfig, rate_hz: float):
        super().__init__()
        self._geom = robot.leg_geometry
        self._cfg = cfg
        self._mass = robot.total_mass
        self._h_def = robot.params.default_height
        self._lower, self._upper = robot.leg_position_limits
        rest = np.tile(robot.params.rest_pose, (4, 1))
        self._rest = rest
        # Limits of all 16 joints (wheels: unbounded angle) for the final clamp.
        self._q_lo = np.concatenate([self._lower, np.full((4, 1), -np.inf)], axis=1).ravel()
        self._q_hi = np.concatenate([self._upper, np.full((4, 1), np.inf)], axis=1).ravel()
        self._q_safe = np.concatenate([rest, np.zeros((4, 1))], axis=1).ravel()
        self._v_max, self._tau_max = robot.velocity_limits, robot.effort_limits
        self._wheel_y = self._geom.hip_offsets[:, 1] + self._geom.l1
        self._dt = 1.0 / rate_hz
        self._cmd = self.DeclareVectorInputPort("modified_command", MODIFIED_COMMAND_SIZE)
        self._q_meas = self.DeclareVectorInputPort("leg_joint_position", 12)
        # [started flag, start time, q_start (12)]
        self._ramp = self.DeclareDiscreteState(14)
        # Until the first tick, command the resting pose (what the robot starts in), not zeros.
        desired = self.DeclareDiscreteState(np.concatenate([self._q_safe, np.zeros(N_JOINTS)]))
        ff = self.DeclareDiscreteState(N_JOINTS)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareStateOutputPort("joint_desired_state", desired)
        self.DeclareStateOutputPort("joint_feedforward_torque", ff)

    def targets(self, t: float, ramp: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joint_desired_state (32), joint_feedforward_torque (16)) at time t; no Context needed."""
        c = ModifiedCommand(np.where(np.isfinite(cmd), cmd, 0.0))
        q_start = ramp[2:].reshape(4, 3)
        stance = np.stack([np.zeros(4), self._geom.l1, np.full(4, -(self._h_def + c.height_off))], axis=1)
        q_goal, _ = kinematics.inverse_kinematics(self._geom, stance)
        q_goal = np.clip(q_goal, self._lower, self._upper)
        s, ds = smoothstep((t - ramp[1]) / self._cfg.stand_up_duration)
        q_d = q_start + s * (q_goal - q_start)
        v_d = ds / self._cfg.stand_up_duration * (q_goal - q_start)
        if s >= 1.0:
            # Height changes: joint rate from the pose rate through the stance Jacobian.
            v_stance = np.tile([0.0, 0.0, -c.height_rate], (4, 1))[:, :, None]
            v_d = np.linalg.solve(kinematics.jacobian(self._geom, q_d), v_stance)[:, :, 0]
            wheel_v = wheel_speeds(c.v_drive_x, c.v_yaw, self._wheel_y, np.full(4, self._geom.a_end))
        else:
            wheel_v = np.zeros(4)
        tau = gravity_feedforward(self._geom, q_d, self._mass) if self._cfg.gravity_feedforward else np.zeros((4, 3))
        q_all = np.concatenate([q_d, np.zeros((4, 1))], axis=1).ravel()
        v_all = np.concatenate([v_d, wheel_v[:, None]], axis=1).ravel()
        tau_all = np.concatenate([tau, np.zeros((4, 1))], axis=1).ravel()
        desired, tau_all, _ = limit_command(np.concatenate([q_all, v_all]), tau_all, self._q_lo, self._q_hi,
                                            self._v_max, self._tau_max, self._q_safe)
        return desired, tau_all

    def _update(self, context: Context, state: DiscreteValues) -> None:
        ramp = context.get_discrete_state(0).get_value().copy()
        if ramp[0] == 0.0:
            ramp[0], ramp[1] = 1.0, context.get_time()
            q = self._q_meas.Eval(context)
            # A bad encoder sample at start-up must not become the ramp's origin.
            ramp[2:] = np.where(np.isfinite(q), q, self._rest.ravel())
            state.set_value(0, ramp)
        desired, tau = self.targets(context.get_time(), ramp, self._cmd.Eval(context))
        state.set_value(1, desired)
        state.set_value(2, tau)

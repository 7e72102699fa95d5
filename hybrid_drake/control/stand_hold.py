"""Stand-up and hold: joint-space PD from the resting pose to the default pose, then hold it
while the wheels follow the drive command. Start-up behaviour, and the fallback when the
locomotion controller reports a fault. The PD itself runs in the joint drivers (the plant's
actuator PD); this block sends desired joint states and feed-forward torques.

The wheels run the ODrive's velocity loop: a D gain, a velocity integrator and a torque
feed-forward. The integrator is the drive's position term on the wheel's desired angle, the
integral of its desired rate, which this block keeps in its state (with anti-windup).

Work only when it is used (issue 10): each tick's update keeps the state exact (the ramp, the wheel
integrator, and the tick's time and command as `sample`), cheaply; the command itself (`targets`:
IK, Jacobians, limits) is computed from that state only when a reader evaluates the output ports.
The arbiter reads them only while it uses stand/hold (standing up, a fault, the hand-over blend),
so while the locomotion controller drives nothing is computed, and whenever the arbiter switches
back the output is what the tick computed before (the same function of the same state).
"""

from __future__ import annotations

import math
import sys

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem, ValueProducer

from hybrid_drake.config.controller_config import JointGains, StandHoldConfig, WheelConfig
from hybrid_drake.model import kinematics
from hybrid_drake.model.commands import MODIFIED_COMMAND_SIZE, ModifiedCommand
from hybrid_drake.model.contact_velocity import rolling_radius
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.robot_interface import N_JOINTS
from hybrid_drake.model.robot_model import RobotModel

GRAVITY = 9.81
RAMP_SIZE = 39  # see StandHold.__init__
V_DRIVE_X, V_YAW, HEIGHT_OFF, HEIGHT_RATE = (ModifiedCommand.get_fields().index(f)
                                             for f in ("v_drive_x", "v_yaw", "height_off", "height_rate"))


def smoothstep(s: float) -> tuple[float, float]:
    """Quintic ramp 0 -> 1 on s in [0, 1] with zero end velocities: (value, d value / d s)."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2), 30 * s**2 * (1 - s) ** 2


def wheel_speeds(v_forward: float, yaw_rate: float, wheel_y: np.ndarray, r_eff: np.ndarray) -> np.ndarray:
    """Wheel joint rates (rad/s) for skid-steer driving at v_forward with yaw_rate.

    A wheel at lateral position y moves at v - yaw_rate * y along the body x axis. The wheel
    joint turns about -y, so rolling forward is a negative joint rate: Eq. 4.10's driving term
    v = -sigma r_eff solved for the wheel rate, r_eff from `contact_velocity.rolling_radius`.
    """
    return -(v_forward - yaw_rate * wheel_y) / r_eff


def nan_to_num_scalar(x: float) -> float:
    """float(np.nan_to_num(x)) of one number (NaN 0, +-inf the largest finite float) without the
    array wrapper, which costs ~20 us a call on the 500 Hz path."""
    x = float(x)
    if math.isfinite(x):
        return x
    return 0.0 if math.isnan(x) else math.copysign(sys.float_info.max, x)


def integrate_wheel(q_prev: np.ndarray, v_des: np.ndarray, q_meas: np.ndarray, dt: float,
                    limit: float) -> np.ndarray:
    """Desired wheel angles: the integral of the desired rates, so the drive's position gain on
    q_des - q is the ODrive's velocity integrator ki * integral(v_des - v). Anti-windup: when
    the integrated error passes `limit` (a blocked or slipping wheel), q_des is pulled back
    to within `limit` of the measured angle. A non-finite measurement leaves q_des unbounded
    for that tick rather than corrupting it."""
    q = q_prev + v_des * dt
    ref = np.where(np.isfinite(q_meas), q_meas, q)
    return np.minimum(np.maximum(q, ref - limit), ref + limit)  # np.clip's result, without its wrapper


def limit_command(desired: np.ndarray, tau: np.ndarray, q_lo: np.ndarray, q_hi: np.ndarray, v_max: np.ndarray,
                  tau_max: np.ndarray, q_safe: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Clamps a joint command (32 desired, 16 torques) to the model's limits; a non-finite
    entry becomes the safe value (q_safe, zero velocity, zero torque). Returns (desired, tau,
    clean) where clean is False when anything had to be replaced."""
    n = len(tau)
    finite_d, finite_t = np.isfinite(desired), np.isfinite(tau)
    clean = bool(finite_d.all() and finite_t.all())
    # minimum(maximum()) is np.clip's result on these (NaN already replaced) without its wrapper's cost.
    q = np.minimum(np.maximum(np.where(finite_d[:n], desired[:n], q_safe), q_lo), q_hi)
    v = np.minimum(np.maximum(np.where(finite_d[n:], desired[n:], 0.0), -v_max), v_max)
    tau = np.minimum(np.maximum(np.where(finite_t, tau, 0.0), -tau_max), tau_max)
    return np.concatenate([q, v]), tau, clean


def gravity_feedforward(geom: kinematics.LegGeometry, q: np.ndarray, mass: float) -> np.ndarray:
    """Leg joint torques (4, 3) that hold m g / 4 on each wheel: tau = -J^T f_ground."""
    f_ground = np.array([0.0, 0.0, mass * GRAVITY / 4.0])
    return -np.einsum("lij,i->lj", kinematics.jacobian(geom, q), f_ground)


@kernel
def hold_tick(holding: bool, t: float, ramp: np.ndarray, cmd: np.ndarray, consts: np.ndarray, sample: np.ndarray,
              q_meas: np.ndarray) -> np.ndarray:
    """The next `sample` (t, cmd, wheel angles (4)): one tick of the wheel integrator with the desired
    wheel rates `StandHold.targets` sends, i.e. `wheel_speeds` over `rolling_radius` at the goal's
    abad angles, `limit_command`'s clamp, then `integrate_wheel`. Rates are zero while standing up
    (`holding` False); non-finite command entries count as 0, as in `targets`. consts: wheel_y (4),
    r, b_end, the wheels' velocity limits (4), dt, the integrator limit."""
    n_cmd = cmd.shape[0]
    out = np.empty(1 + n_cmd + 4)
    out[0] = t
    out[1:1 + n_cmd] = cmd
    vx = cmd[V_DRIVE_X] if math.isfinite(cmd[V_DRIVE_X]) else 0.0
    wz = cmd[V_YAW] if math.isfinite(cmd[V_YAW]) else 0.0
    r, b_end, dt, limit = consts[4], consts[5], consts[10], consts[11]
    for i in range(4):
        v = 0.0
        if holding:
            v = -(vx - wz * consts[i]) / (r + b_end * math.cos(ramp[15 + 3 * i] + 0.0))
            v = v if math.isfinite(v) else 0.0
            v = min(max(v, -consts[6 + i]), consts[6 + i])
        q = sample[1 + n_cmd + i] + v * dt
        ref = q_meas[i] if math.isfinite(q_meas[i]) else q
        out[1 + n_cmd + i] = min(max(q, ref - limit), ref + limit)
    return out


@kernel
def hold_targets(s: float, ds: float, ramp: np.ndarray, cmd: np.ndarray, legs: np.ndarray, limits: np.ndarray,
                 scalars: np.ndarray) -> np.ndarray:
    """`StandHold.targets_reference` compiled: desired (32) then torque (16), for the smoothstep value
    s and slope ds (`smoothstep`, computed by the caller so that the stand-up's end is decided by one
    function). legs (4, 5): l1, l2, l3, wheel lateral position, wheel damping (0 without the wheel
    feed-forward); limits (5, 16): q_lo, q_hi, v_max, tau_max, q_safe; scalars: stand-up duration,
    m g / 4, 1 if the gravity feed-forward is on, r, b_end. The stance Jacobian is Eq. 4.6 as
    model/kinematics.py `jacobian` has it; the wheel rates `wheel_speeds` over `rolling_radius`."""
    duration, fz, ff_on, r, b_end = scalars[0], scalars[1], scalars[2], scalars[3], scalars[4]
    vx = cmd[V_DRIVE_X] if math.isfinite(cmd[V_DRIVE_X]) else 0.0
    wz = cmd[V_YAW] if math.isfinite(cmd[V_YAW]) else 0.0
    h_rate = cmd[HEIGHT_RATE] if math.isfinite(cmd[HEIGHT_RATE]) else 0.0
    out = np.empty(48)
    J = np.empty((3, 3))
    rhs = np.zeros(3)
    holding = s >= 1.0
    for leg in range(4):
        l1, l2, l3 = legs[leg, 0], legs[leg, 1], legs[leg, 2]
        q = np.empty(3)
        v = np.zeros(3)
        for j in range(3):
            q_start, q_goal = ramp[2 + 3 * leg + j], ramp[15 + 3 * leg + j]
            if holding:
                q[j] = q_goal
            else:
                q[j] = q_start + s * (q_goal - q_start)
                v[j] = ds / duration * (q_goal - q_start)
        s1, c1, s2, c2 = math.sin(q[0]), math.cos(q[0]), math.sin(q[1]), math.cos(q[1])
        s23, c23 = math.sin(q[1] + q[2]), math.cos(q[1] + q[2])
        h = l3 * c23 + l2 * c2 + r
        dh2, dh3 = -l3 * s23 - l2 * s2, -l3 * s23
        J[0, 0], J[0, 1], J[0, 2] = 0.0, l3 * c23 + l2 * c2, l3 * c23
        J[1, 0], J[1, 1], J[1, 2] = -l1 * s1 + h * c1, dh2 * s1, dh3 * s1
        J[2, 0], J[2, 1], J[2, 2] = l1 * c1 + h * s1, -dh2 * c1, -dh3 * c1
        wheel_v = 0.0
        tau = np.zeros(3)
        if holding:
            for j in range(3):
                tau[j] = ramp[27 + 3 * leg + j]
            if h_rate != 0.0:  # joint rates from the pose rate through the stance Jacobian
                rhs[2] = -h_rate
                v = np.linalg.solve(J, rhs)
            wheel_v = -(vx - wz * legs[leg, 3]) / (r + b_end * math.cos(q[0] + 0.0))
        elif ff_on > 0.5:  # tau = -J^T f for f = (0, 0, m g / 4)
            for j in range(3):
                tau[j] = -(J[0, j] * 0.0 + J[1, j] * 0.0 + J[2, j] * fz)
        for j in range(4):  # limit_command: non-finite -> safe value, then the limits
            i = 4 * leg + j
            qi = q[j] if j < 3 else 0.0
            vi = v[j] if j < 3 else wheel_v
            ti = tau[j] if j < 3 else legs[leg, 4] * wheel_v
            qi = qi if math.isfinite(qi) else limits[4, i]
            vi = vi if math.isfinite(vi) else 0.0
            ti = ti if math.isfinite(ti) else 0.0
            out[i] = min(max(qi, limits[0, i]), limits[1, i])
            out[16 + i] = min(max(vi, -limits[2, i]), limits[2, i])
            out[32 + i] = min(max(ti, -limits[3, i]), limits[3, i])
    return out


class StandHold(LeafSystem):
    """Stand up from wherever the legs are, then hold the default pose and drive.

    Input ports:
      modified_command (ModifiedCommand layout): drive velocity, yaw rate, height offset.
      leg_joint_position (12): measured, to start the ramp from the resting pose.
      wheel_position (4): measured (Hall), the anti-windup reference of the wheel integrator.
    Output ports (from discrete state, updated at `rate_hz`):
      joint_desired_state (32): desired positions (16) then velocities (16), leg-major.
      joint_feedforward_torque (16)
      contact_schedule (8): all wheels planned in contact, no phase (the estimator's Eq. 4.9 input).
      joint_gains (32): the drives' kp (16) then kd (16) this behaviour wants: gains.kp_leg/kd_leg,
        wheels kp = wheel.ki (the velocity integrator) and kd = gains.kd_wheel.
    Every output is finite and within the URDF's position, velocity and effort limits.
    The desired state and torque are computed on demand from the state (module docstring): reading
    them costs the command's math, not reading them costs nothing.
    """

    def __init__(self, robot: RobotModel, cfg: StandHoldConfig, rate_hz: float, wheel: WheelConfig | None = None,
                 offset_s: float = 0.0, gains: JointGains | None = None):
        super().__init__()
        self._geom = robot.leg_geometry
        self._cfg = cfg
        self._wheel = wheel or WheelConfig()
        # Feed-forward against the wheel joints' viscous damping, as the URDF (and so the plant) has it.
        self._wheel_damping = robot.joint_damping[3::4] if self._wheel.feedforward else np.zeros(4)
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
        self._wheel_meas = self.DeclareVectorInputPort("wheel_position", 4)
        # [started flag, start time, q_start (12), goal height, q_goal (12), tau_goal (12)]: the
        # goal pose and its feed-forward change only with the height command, so they are
        # computed when it changes and kept here rather than every tick.
        self._ramp = self.DeclareDiscreteState(RAMP_SIZE)
        # The last tick's time (NaN: no tick yet) and command, from which the outputs are computed, and
        # the desired wheel angles (the integral of the desired rates).
        self._sample = self.DeclareDiscreteState(np.concatenate([[np.nan], np.zeros(MODIFIED_COMMAND_SIZE + 4)]))
        self._wheel_q = slice(1 + MODIFIED_COMMAND_SIZE, 1 + MODIFIED_COMMAND_SIZE + 4)
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, offset_s, self._update)
        # Until the first tick, command the resting pose (what the robot starts in), not zeros.
        self._initial = np.concatenate([self._q_safe, np.zeros(N_JOINTS), np.zeros(N_JOINTS)])
        size = 3 * N_JOINTS
        self._command = self.DeclareCacheEntry(
            "joint command (desired state, feed-forward torque)",
            ValueProducer(allocate=lambda: AbstractValue.Make(BasicVector(size)), calc=self._calc_command),
            {self.xd_ticket()})
        self.DeclareVectorOutputPort("joint_desired_state", 2 * N_JOINTS,
                                     lambda c, out: out.SetFromVector(self._command_of(c)[:2 * N_JOINTS]),
                                     {self.xd_ticket()})
        self.DeclareVectorOutputPort("joint_feedforward_torque", N_JOINTS,
                                     lambda c, out: out.SetFromVector(self._command_of(c)[2 * N_JOINTS:]),
                                     {self.xd_ticket()})
        all_contact = self.DeclareDiscreteState(np.array([1.0] * 4 + [-1.0] * 4))  # never updated
        self.DeclareStateOutputPort("contact_schedule", all_contact)
        kp, kd = (gains or JointGains()).per_joint(len(robot.legs))
        kp = [self._wheel.ki if i % 4 == 3 else g for i, g in enumerate(kp)]
        self.DeclareStateOutputPort("joint_gains", self.DeclareDiscreteState(np.array(kp + kd, dtype=float)))
        self._target_consts = (
            np.ascontiguousarray(np.column_stack([self._geom.l1, self._geom.l2, self._geom.l3, self._wheel_y,
                                                  self._wheel_damping]), dtype=float),
            np.ascontiguousarray(np.stack([self._q_lo, self._q_hi, self._v_max, self._tau_max, self._q_safe]),
                                 dtype=float),
            np.array([cfg.stand_up_duration, self._mass * GRAVITY / 4.0, float(cfg.gravity_feedforward), self._geom.r,
                      self._geom.b_end]))
        self._tick_consts = np.concatenate([self._wheel_y, [self._geom.r, self._geom.b_end], self._v_max[3::4],
                                            [self._dt, self._wheel.integrator_limit]]).astype(float)
        # The Context's state arrays reach the kernels read-only (numba types them apart): warm those up too.
        ramp_rw, sample_rw = np.zeros(RAMP_SIZE), np.zeros(1 + MODIFIED_COMMAND_SIZE + 4)
        ramp_ro, sample_ro = ramp_rw.copy(), sample_rw.copy()
        ramp_ro.flags.writeable = sample_ro.flags.writeable = False
        cmd_rw, cmd_ro = np.zeros(MODIFIED_COMMAND_SIZE), sample_ro[1:1 + MODIFIED_COMMAND_SIZE]
        calls = [(hold_tick, (True, 0.0, ramp, cmd_rw, self._tick_consts, sample, np.zeros(4)))
                 for ramp, sample in ((ramp_rw, sample_rw), (ramp_rw, sample_ro), (ramp_ro, sample_ro))]
        calls += [(hold_targets, (1.0, 0.0, ramp, cmd, *self._target_consts))
                  for ramp in (ramp_rw, ramp_ro) for cmd in (cmd_rw, cmd_ro)]
        warm_up(*calls)

    def start_ramp(self, t: float, q_measured: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        """The ramp state for a stand-up starting at t from the measured leg angles."""
        ramp = np.zeros(RAMP_SIZE)
        ramp[0], ramp[1] = 1.0, t
        # A bad encoder sample at start-up must not become the ramp's origin.
        ramp[2:14] = np.where(np.isfinite(q_measured), q_measured, self._rest.ravel())
        ramp[14] = np.nan  # no goal yet
        return self.update_goal(ramp, cmd)

    def update_goal(self, ramp: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        """Ramp state with the goal pose (IK of the stance at the commanded height) and its
        gravity feed-forward; unchanged when the height command has not changed."""
        height = self._h_def + nan_to_num_scalar(cmd[HEIGHT_OFF])
        if ramp[14] == height:
            return ramp
        stance = np.stack([np.zeros(4), self._geom.l1, np.full(4, -height)], axis=1)
        q_goal = np.clip(kinematics.inverse_kinematics(self._geom, stance)[0], self._lower, self._upper)
        out = ramp.copy()
        out[14], out[15:27] = height, q_goal.ravel()
        out[27:39] = self._feedforward(q_goal).ravel()
        return out

    def _feedforward(self, q: np.ndarray) -> np.ndarray:
        if not self._cfg.gravity_feedforward:
            return np.zeros((4, 3))
        return gravity_feedforward(self._geom, q, self._mass)

    def targets(self, t: float, ramp: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joint_desired_state (32), joint_feedforward_torque (16)) at time t for a ramp state
        from `start_ramp` / `update_goal`; no Context needed. By the kernel `hold_targets`;
        `targets_reference` is the same in numpy."""
        s, ds = smoothstep((t - ramp[1]) / self._cfg.stand_up_duration)
        out = hold_targets(s, ds, ramp, cmd, *self._target_consts)
        return out[:32], out[32:]

    def targets_reference(self, t: float, ramp: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`targets` by numpy and model/kinematics.py (the cross-check of the kernel)."""
        c = ModifiedCommand(np.where(np.isfinite(cmd), cmd, 0.0))
        q_start, q_goal = ramp[2:14].reshape(4, 3), ramp[15:27].reshape(4, 3)
        s, ds = smoothstep((t - ramp[1]) / self._cfg.stand_up_duration)
        if s >= 1.0:
            q_d, tau = q_goal, ramp[27:39].reshape(4, 3)
            v_d = np.zeros((4, 3))
            if c.height_rate != 0.0:  # joint rates from the pose rate through the stance Jacobian
                v_stance = np.tile([0.0, 0.0, -c.height_rate], (4, 1))[:, :, None]
                v_d = np.linalg.solve(kinematics.jacobian(self._geom, q_d), v_stance)[:, :, 0]
            # The hold keeps the body level (no roll offset), so the tilt is the abad angle alone.
            wheel_v = wheel_speeds(c.v_drive_x, c.v_yaw, self._wheel_y, rolling_radius(self._geom, q_d[:, 0], 0.0))
        else:
            q_d = q_start + s * (q_goal - q_start)
            v_d = ds / self._cfg.stand_up_duration * (q_goal - q_start)
            tau, wheel_v = self._feedforward(q_d), np.zeros(4)
        q_all = np.concatenate([q_d, np.zeros((4, 1))], axis=1).ravel()
        v_all = np.concatenate([v_d, wheel_v[:, None]], axis=1).ravel()
        tau_all = np.concatenate([tau, (self._wheel_damping * wheel_v)[:, None]], axis=1).ravel()
        desired, tau_all, _ = limit_command(np.concatenate([q_all, v_all]), tau_all, self._q_lo, self._q_hi,
                                            self._v_max, self._tau_max, self._q_safe)
        return desired, tau_all

    def _update(self, context: Context, state: DiscreteValues) -> None:
        """The tick: ramp state, wheel integrator and the sample the outputs are computed from."""
        t = context.get_time()
        ramp = context.get_discrete_state(self._ramp).get_value()
        cmd = self._cmd.Eval(context)
        if ramp[0] == 0.0:
            new = self.start_ramp(t, self._q_meas.Eval(context), cmd)
        else:
            new = self.update_goal(ramp, cmd)
        if new is not ramp:
            state.set_value(self._ramp, new)
        holding = smoothstep((t - new[1]) / self._cfg.stand_up_duration)[0] >= 1.0  # as in `targets`
        sample = context.get_discrete_state(self._sample).get_value()
        state.set_value(self._sample, hold_tick(holding, t, new, cmd, self._tick_consts, sample,
                                                self._wheel_meas.Eval(context)))

    def _command_of(self, context: Context) -> np.ndarray:
        return self._command.Eval(context).get_value()

    def _calc_command(self, context: Context, value: AbstractValue) -> None:
        """desired (32) and torque (16) of the last tick: `targets` at its time and command, the wheel
        angles from the integrator; the resting pose before the first tick."""
        sample = context.get_discrete_state(self._sample).get_value()
        if np.isnan(sample[0]):
            value.get_mutable_value().SetFromVector(self._initial)
            return
        ramp = context.get_discrete_state(self._ramp).get_value()
        desired, tau = self.targets(float(sample[0]), ramp, sample[1:1 + MODIFIED_COMMAND_SIZE])
        desired[3:16:4] = sample[self._wheel_q]
        value.get_mutable_value().SetFromVector(np.concatenate([desired, tau]))

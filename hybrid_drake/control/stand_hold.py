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
from hybrid_drake.model.constants import GRAVITY
from hybrid_drake.model.jit import kernel, warm_up
from hybrid_drake.model.robot_interface import N_JOINTS
from hybrid_drake.model.robot_model import RobotModel

# The ramp state: [started flag, start time, q_start (12), goal height, q_goal (12), tau_goal (12)];
# the goal pose and its feed-forward change only with the height command (StandHold.update_goal).
RAMP_STARTED, RAMP_T0, RAMP_Q_START, RAMP_HEIGHT, RAMP_Q_GOAL, RAMP_TAU_GOAL, RAMP_SIZE = 0, 1, 2, 14, 15, 27, 39
# The sample state: [time of the last tick, its modified command, the desired wheel angles (4)].
SAMPLE_T, SAMPLE_CMD, SAMPLE_WHEEL_Q = 0, 1, 1 + MODIFIED_COMMAND_SIZE
SAMPLE_SIZE = SAMPLE_WHEEL_Q + 4
# hold_tick's consts: wheel lateral positions (4), r, b_end, the wheels' velocity limits (4), dt, the
# integrator limit.
TICK_WHEEL_Y, TICK_R, TICK_B_END, TICK_V_MAX, TICK_DT, TICK_LIMIT = 0, 4, 5, 6, 10, 11
WHEEL_JOINTS = slice(3, N_JOINTS, 4)  # the wheels in a 16-joint vector (per leg abad, hip, knee, wheel)
V_DRIVE_X, V_YAW, HEIGHT_OFF, HEIGHT_RATE = (ModifiedCommand.get_fields().index(f)
                                             for f in ("v_drive_x", "v_yaw", "height_off", "height_rate"))


def smoothstep(s: float) -> tuple[float, float]:
    """Quintic ramp 0 -> 1 on s in [0, 1] with zero end velocities: (value, d value / d s)."""
    s = min(max(s, 0.0), 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2), 30 * s**2 * (1 - s) ** 2


def nan_to_num_scalar(x: float) -> float:
    """float(np.nan_to_num(x)) of one number (NaN 0, +-inf the largest finite float) without the
    array wrapper, which costs ~20 us a call on the 500 Hz path."""
    x = float(x)
    if math.isfinite(x):
        return x
    return 0.0 if math.isnan(x) else math.copysign(sys.float_info.max, x)


@kernel
def stance_jacobian_into(l1: float, l2: float, l3: float, r: float, q: np.ndarray, J: np.ndarray) -> None:
    """d p_cp / d q (3, 3) of one leg at joint angles q (3), Eq. 4.6 as model/kinematics.py `jacobian`
    has it (the end-effector terms in the first column)."""
    s1, c1, s2, c2 = math.sin(q[0]), math.cos(q[0]), math.sin(q[1]), math.cos(q[1])
    s23, c23 = math.sin(q[1] + q[2]), math.cos(q[1] + q[2])
    h = l3 * c23 + l2 * c2 + r
    dh2, dh3 = -l3 * s23 - l2 * s2, -l3 * s23
    J[0, 0], J[0, 1], J[0, 2] = 0.0, l3 * c23 + l2 * c2, l3 * c23
    J[1, 0], J[1, 1], J[1, 2] = -l1 * s1 + h * c1, dh2 * s1, dh3 * s1
    J[2, 0], J[2, 1], J[2, 2] = l1 * c1 + h * s1, -dh2 * c1, -dh3 * c1


@kernel
def gravity_torques_into(J: np.ndarray, fz: float, tau: np.ndarray) -> None:
    """tau = -J^T f for f = (0, 0, fz) on the wheel: the leg joint torques that hold it."""
    for j in range(3):
        tau[j] = -(J[0, j] * 0.0 + J[1, j] * 0.0 + J[2, j] * fz)


def gravity_feedforward(geom: kinematics.LegGeometry, q: np.ndarray, mass: float) -> np.ndarray:
    """Leg joint torques (4, 3) that hold m g / 4 on each wheel at joint angles q (4, 3):
    `gravity_torques_into` with the stance Jacobian, as `hold_targets` computes them."""
    tau, J = np.empty((4, 3)), np.empty((3, 3))
    fz = mass * GRAVITY / 4.0
    for leg in range(4):
        stance_jacobian_into(geom.l1[leg], geom.l2[leg], geom.l3[leg], geom.r,
                             np.ascontiguousarray(q[leg], dtype=float), J)
        gravity_torques_into(J, fz, tau[leg])
    return tau


@kernel
def wheel_rate(v_forward: float, yaw_rate: float, y: float, r: float, b_end: float, q_abad: float) -> float:
    """Wheel joint rate (rad/s) for skid-steer driving at v_forward with yaw_rate, the body level: a
    wheel at lateral position y moves at v - yaw_rate y along the body's x axis, and the wheel joint
    turns about -y, so rolling forward is a negative rate: Eq. 4.10's driving term v = -sigma r_eff
    solved for the rate, r_eff = r + b_end cos(q_abad) (contact_velocity.rolling_radius, roll 0)."""
    return -(v_forward - yaw_rate * y) / (r + b_end * math.cos(q_abad + 0.0))


@kernel
def hold_tick(holding: bool, t: float, ramp: np.ndarray, cmd: np.ndarray, consts: np.ndarray, sample: np.ndarray,
              q_meas: np.ndarray) -> np.ndarray:
    """The next `sample` (SAMPLE_*: t, cmd, wheel angles (4)): one tick of the wheel integrator with
    the desired wheel rates `hold_targets` sends (`wheel_rate` at the goal's abad angles, zero while
    standing up, `holding` False; non-finite command entries count as 0), clamped to the wheels'
    velocity limits. The desired angle is the integral of the desired rate, so the drive's position
    gain on q_des - q is the ODrive's velocity integrator ki * integral(v_des - v); anti-windup: when
    the integrated error passes the limit (a blocked or slipping wheel), q_des is pulled back to
    within the limit of the measured angle, and a non-finite measurement leaves q_des unbounded for
    that tick. consts: TICK_*."""
    n_cmd = cmd.shape[0]
    out = np.empty(SAMPLE_SIZE)
    out[SAMPLE_T] = t
    out[SAMPLE_CMD:SAMPLE_CMD + n_cmd] = cmd
    vx = cmd[V_DRIVE_X] if math.isfinite(cmd[V_DRIVE_X]) else 0.0
    wz = cmd[V_YAW] if math.isfinite(cmd[V_YAW]) else 0.0
    r, b_end, dt, limit = consts[TICK_R], consts[TICK_B_END], consts[TICK_DT], consts[TICK_LIMIT]
    for i in range(4):
        v = 0.0
        if holding:
            v = wheel_rate(vx, wz, consts[TICK_WHEEL_Y + i], r, b_end, ramp[RAMP_Q_GOAL + 3 * i])
            v = v if math.isfinite(v) else 0.0
            v = min(max(v, -consts[TICK_V_MAX + i]), consts[TICK_V_MAX + i])
        q = sample[SAMPLE_WHEEL_Q + i] + v * dt
        ref = q_meas[i] if math.isfinite(q_meas[i]) else q
        out[SAMPLE_WHEEL_Q + i] = min(max(q, ref - limit), ref + limit)
    return out


@kernel
def hold_targets(s: float, ds: float, ramp: np.ndarray, cmd: np.ndarray, legs: np.ndarray, limits: np.ndarray,
                 scalars: np.ndarray) -> np.ndarray:
    """`StandHold.targets`: desired (32) then torque (16), for the smoothstep value s and slope ds
    (`smoothstep`, computed by the caller so that the stand-up's end is decided by one function).
    Standing up (s < 1): the legs from q_start to q_goal along the smoothstep, wheels still, tau the
    gravity feed-forward -J^T (0, 0, m g / 4) (`gravity_torques_into`). Holding: q_goal with its
    feed-forward, joint rates from the height rate through the stance Jacobian (J qdot = (0, 0, -rate)),
    and the skid-steer wheel rates of `wheel_rate` at the goal's abad angles, plus the wheels' damping
    feed-forward. The stance Jacobian is `stance_jacobian_into` (Eq. 4.6).
    Then every entry within the limits, a non-finite one replaced by the safe value (q_safe, zero rate,
    zero torque). legs (4, 5): l1, l2, l3, wheel lateral position, wheel damping (0 without the wheel
    feed-forward); limits (5, 16): q_lo, q_hi, v_max, tau_max, q_safe; scalars: stand-up duration,
    m g / 4, 1 if the gravity feed-forward is on, r, b_end."""
    duration, fz, ff_on, r, b_end = scalars[0], scalars[1], scalars[2], scalars[3], scalars[4]
    vx = cmd[V_DRIVE_X] if math.isfinite(cmd[V_DRIVE_X]) else 0.0
    wz = cmd[V_YAW] if math.isfinite(cmd[V_YAW]) else 0.0
    h_rate = cmd[HEIGHT_RATE] if math.isfinite(cmd[HEIGHT_RATE]) else 0.0
    out = np.empty(3 * N_JOINTS)
    J = np.empty((3, 3))
    rhs = np.zeros(3)
    holding = s >= 1.0
    for leg in range(4):
        l1, l2, l3 = legs[leg, 0], legs[leg, 1], legs[leg, 2]
        q = np.empty(3)
        v = np.zeros(3)
        for j in range(3):
            q_start, q_goal = ramp[RAMP_Q_START + 3 * leg + j], ramp[RAMP_Q_GOAL + 3 * leg + j]
            if holding:
                q[j] = q_goal
            else:
                q[j] = q_start + s * (q_goal - q_start)
                v[j] = ds / duration * (q_goal - q_start)
        stance_jacobian_into(l1, l2, l3, r, q, J)
        wheel_v = 0.0
        tau = np.zeros(3)
        if holding:
            for j in range(3):
                tau[j] = ramp[RAMP_TAU_GOAL + 3 * leg + j]
            if h_rate != 0.0:  # joint rates from the pose rate through the stance Jacobian
                rhs[2] = -h_rate
                v = np.linalg.solve(J, rhs)
            wheel_v = wheel_rate(vx, wz, legs[leg, 3], r, b_end, q[0])
        elif ff_on > 0.5:  # tau = -J^T f for f = (0, 0, m g / 4)
            gravity_torques_into(J, fz, tau)
        for j in range(4):  # non-finite -> safe value, then the limits
            i = 4 * leg + j
            qi = q[j] if j < 3 else 0.0
            vi = v[j] if j < 3 else wheel_v
            ti = tau[j] if j < 3 else legs[leg, 4] * wheel_v
            qi = qi if math.isfinite(qi) else limits[4, i]
            vi = vi if math.isfinite(vi) else 0.0
            ti = ti if math.isfinite(ti) else 0.0
            out[i] = min(max(qi, limits[0, i]), limits[1, i])
            out[N_JOINTS + i] = min(max(vi, -limits[2, i]), limits[2, i])
            out[2 * N_JOINTS + i] = min(max(ti, -limits[3, i]), limits[3, i])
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
        # RAMP_*: the goal pose and its feed-forward are computed when the height command changes
        # and kept here rather than every tick.
        self._ramp = self.DeclareDiscreteState(RAMP_SIZE)
        # SAMPLE_*: the last tick's time (NaN: no tick yet) and command, from which the outputs are
        # computed, and the desired wheel angles (the integral of the desired rates).
        sample = np.zeros(SAMPLE_SIZE)
        sample[SAMPLE_T] = np.nan
        self._sample = self.DeclareDiscreteState(sample)
        self._wheel_q = slice(SAMPLE_WHEEL_Q, SAMPLE_SIZE)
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
        ramp_rw, sample_rw = np.zeros(RAMP_SIZE), np.zeros(SAMPLE_SIZE)
        ramp_ro, sample_ro = ramp_rw.copy(), sample_rw.copy()
        ramp_ro.flags.writeable = sample_ro.flags.writeable = False
        cmd_rw, cmd_ro = np.zeros(MODIFIED_COMMAND_SIZE), sample_ro[SAMPLE_CMD:SAMPLE_WHEEL_Q]
        calls = [(hold_tick, (True, 0.0, ramp, cmd_rw, self._tick_consts, sample, np.zeros(4)))
                 for ramp, sample in ((ramp_rw, sample_rw), (ramp_rw, sample_ro), (ramp_ro, sample_ro))]
        calls += [(hold_targets, (1.0, 0.0, ramp, cmd, *self._target_consts))
                  for ramp in (ramp_rw, ramp_ro) for cmd in (cmd_rw, cmd_ro)]
        calls += [(gravity_feedforward, (self._geom, self._rest, self._mass))]
        warm_up(*calls)

    def start_ramp(self, t: float, q_measured: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        """The ramp state for a stand-up starting at t from the measured leg angles."""
        ramp = np.zeros(RAMP_SIZE)
        ramp[RAMP_STARTED], ramp[RAMP_T0] = 1.0, t
        # A bad encoder sample at start-up must not become the ramp's origin.
        ramp[RAMP_Q_START:RAMP_HEIGHT] = np.where(np.isfinite(q_measured), q_measured, self._rest.ravel())
        ramp[RAMP_HEIGHT] = np.nan  # no goal yet
        return self.update_goal(ramp, cmd)

    def update_goal(self, ramp: np.ndarray, cmd: np.ndarray) -> np.ndarray:
        """Ramp state with the goal pose (IK of the stance at the commanded height) and its
        gravity feed-forward; unchanged when the height command has not changed."""
        height = self._h_def + nan_to_num_scalar(cmd[HEIGHT_OFF])
        if ramp[RAMP_HEIGHT] == height:
            return ramp
        stance = np.stack([np.zeros(4), self._geom.l1, np.full(4, -height)], axis=1)
        q_goal = np.clip(kinematics.inverse_kinematics(self._geom, stance)[0], self._lower, self._upper)
        out = ramp.copy()
        out[RAMP_HEIGHT], out[RAMP_Q_GOAL:RAMP_TAU_GOAL] = height, q_goal.ravel()
        out[RAMP_TAU_GOAL:RAMP_SIZE] = self._feedforward(q_goal).ravel()
        return out

    def _feedforward(self, q: np.ndarray) -> np.ndarray:
        if not self._cfg.gravity_feedforward:
            return np.zeros((4, 3))
        return gravity_feedforward(self._geom, q, self._mass)

    def targets(self, t: float, ramp: np.ndarray, cmd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(joint_desired_state (32), joint_feedforward_torque (16)) at time t for a ramp state
        from `start_ramp` / `update_goal`; no Context needed. By the kernel `hold_targets`."""
        s, ds = smoothstep((t - ramp[RAMP_T0]) / self._cfg.stand_up_duration)
        out = hold_targets(s, ds, ramp, cmd, *self._target_consts)
        return out[:2 * N_JOINTS], out[2 * N_JOINTS:]

    def _update(self, context: Context, state: DiscreteValues) -> None:
        """The tick: ramp state, wheel integrator and the sample the outputs are computed from."""
        t = context.get_time()
        ramp = context.get_discrete_state(self._ramp).get_value()
        cmd = self._cmd.Eval(context)
        if ramp[RAMP_STARTED] == 0.0:
            new = self.start_ramp(t, self._q_meas.Eval(context), cmd)
        else:
            new = self.update_goal(ramp, cmd)
        if new is not ramp:
            state.set_value(self._ramp, new)
        holding = smoothstep((t - new[RAMP_T0]) / self._cfg.stand_up_duration)[0] >= 1.0  # as in `targets`
        sample = context.get_discrete_state(self._sample).get_value()
        state.set_value(self._sample, hold_tick(holding, t, new, cmd, self._tick_consts, sample,
                                                self._wheel_meas.Eval(context)))

    def _command_of(self, context: Context) -> np.ndarray:
        return self._command.Eval(context).get_value()

    def _calc_command(self, context: Context, value: AbstractValue) -> None:
        """desired (32) and torque (16) of the last tick: `targets` at its time and command, the wheel
        angles from the integrator; the resting pose before the first tick."""
        sample = context.get_discrete_state(self._sample).get_value()
        if np.isnan(sample[SAMPLE_T]):
            value.get_mutable_value().SetFromVector(self._initial)
            return
        ramp = context.get_discrete_state(self._ramp).get_value()
        desired, tau = self.targets(float(sample[SAMPLE_T]), ramp, sample[SAMPLE_CMD:SAMPLE_WHEEL_Q])
        desired[WHEEL_JOINTS] = sample[self._wheel_q]
        value.get_mutable_value().SetFromVector(np.concatenate([desired, tau]))

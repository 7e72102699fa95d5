"""Wheel controller (thesis 5.6, Eq. 5.53, 5.54): the kernel `joint_command_into` and the
`WheelController` LeafSystem that assembles the locomotion joint command: legs from the WBIC,
wheels from here.

Signs (checked against pinocchio in tests/test_wbic.py). The wheel joint turns about the leg's -y
axis (URDF axis 0 -1 0); a positive joint rate moves the tire's bottom towards +x relative to the
axle, so rolling forward is a negative joint rate (as in stand_hold.hold_targets). The torque the
motor must apply for a ground reaction force f (on the robot) at the contact is the negative of
the generalised force f produces on the wheel joint: tau = -r_eff (R^T f)_x (Eq. 5.53 in our
axes), and the rate that rolls the contact point at the commanded foot velocity is
qdot = -(R^T p_dot)_x / r_eff (Eq. 5.54). R = G_R_B; r_eff = contact_velocity.rolling_radius.
"""

from __future__ import annotations

import math
import sys

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.model.estimated_state import ESTIMATE_SIZE, EstimatedState, initial_estimate
from hybrid_drake.model.jit import kernel, read_only, warm_up
from hybrid_drake.model.layout import field_indices
from hybrid_drake.model.plan_ports import WBIC_COMMAND_SIZE, WBIC_FORCES, WBIC_Q, WBIC_QD, WBIC_TAU, FeetPlan
from hybrid_drake.model.robot_interface import N_JOINTS
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.rotations import quaternion_to_rotation

FLOAT_MAX = sys.float_info.max
E = field_indices(EstimatedState)
JOINTS_PER_LEG, WHEEL = 4, 3  # joint commands: per leg abad, hip, knee, then the wheel (robot_interface)
# consts of `joint_command_into`: r, b_end, dt, the integrator limit, then the four wheels' damping.
R_WHEEL, B_END, DT, LIMIT, DAMPING = 0, 1, 2, 3, 4


@kernel
def joint_command_into(wbic_command: np.ndarray, v_feet_G: np.ndarray, est: np.ndarray, q_leg: np.ndarray,
                       wheel_q: np.ndarray, wheel_meas: np.ndarray, consts: np.ndarray, q_lo: np.ndarray,
                       q_hi: np.ndarray, v_max: np.ndarray, tau_max: np.ndarray, q_safe: np.ndarray,
                       desired: np.ndarray, tau: np.ndarray, new_q: np.ndarray) -> None:
    """One tick of the joint command: legs from the WBIC (q, qdot, tau), wheels from Eq. 5.53,
    tau = -r_eff (R^T f)_x plus the viscous damping's feed-forward, and Eq. 5.54,
    qdot = -(R^T p_dot)_x / r_eff (module docstring), r_eff = r + b_end cos(q_abad + roll)
    (contact_velocity.rolling_radius). Every entry is clamped to the model's limits, a non-finite one
    replaced by the safe value (q_safe, zero rate, zero torque), as stand/hold's command is; the
    desired wheel angle is the integral of the clamped rate, held within the integrator limit of the
    measured angle (anti-windup; a non-finite measurement leaves it unbounded for that tick).
    consts: R_WHEEL .. DAMPING above. Writes desired (32), tau (16) and new_q (4), the next
    integrated wheel angles (also in desired)."""
    r, b, dt, limit = consts[R_WHEEL], consts[B_END], consts[DT], consts[LIMIT]
    qw, qx, qy, qz = est[E.qw], est[E.qx], est[E.qy], est[E.qz]
    if math.isfinite(qw) and math.isfinite(qx) and math.isfinite(qy) and math.isfinite(qz):
        n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        R = quaternion_to_rotation((qw / n, qx / n, qy / n, qz / n))
    else:
        R = np.eye(3)
    roll = est[E.roll]
    if not math.isfinite(roll):  # np.nan_to_num: NaN 0, +-inf the largest finite float
        roll = 0.0 if math.isnan(roll) else math.copysign(FLOAT_MAX, roll)
    for i in range(4):
        q1 = q_leg[3 * i]  # the abad angle
        if not math.isfinite(q1):
            q1 = 0.0
        r_eff = r + b * math.cos(q1 + roll)  # contact_velocity.rolling_radius
        f_at = WBIC_FORCES + 3 * i
        f, v = wbic_command[f_at:f_at + 3], v_feet_G[3 * i:3 * i + 3]  # (R^T f)_x, (R^T p_dot)_x
        fx = f[0] * R[0, 0] + f[1] * R[1, 0] + f[2] * R[2, 0]
        vx = v[0] * R[0, 0] + v[1] * R[1, 0] + v[2] * R[2, 0]
        rate = -vx / r_eff  # Eq. 5.54
        t_w = -r_eff * fx  # Eq. 5.53
        joint = JOINTS_PER_LEG * i
        for k in range(3):
            desired[joint + k] = wbic_command[WBIC_Q + 3 * i + k]
            desired[N_JOINTS + joint + k] = wbic_command[WBIC_QD + 3 * i + k]
            tau[joint + k] = wbic_command[WBIC_TAU + 3 * i + k]
        desired[joint + WHEEL] = wheel_q[i]
        desired[N_JOINTS + joint + WHEEL] = rate
        tau[joint + WHEEL] = t_w + consts[DAMPING + i] * rate
    for j in range(N_JOINTS):
        x = desired[j]
        x = x if math.isfinite(x) else q_safe[j]
        desired[j] = min(max(x, q_lo[j]), q_hi[j])
        x = desired[N_JOINTS + j]
        x = x if math.isfinite(x) else 0.0
        desired[N_JOINTS + j] = min(max(x, -v_max[j]), v_max[j])
        x = tau[j]
        x = x if math.isfinite(x) else 0.0
        tau[j] = min(max(x, -tau_max[j]), tau_max[j])
    for i in range(4):
        joint = JOINTS_PER_LEG * i + WHEEL
        q = wheel_q[i] + desired[N_JOINTS + joint] * dt
        ref = wheel_meas[i] if math.isfinite(wheel_meas[i]) else q
        q = min(max(q, ref - limit), ref + limit)
        new_q[i] = q
        desired[joint] = q


class WheelController(LeafSystem):
    """Joint command of the locomotion controller: legs from the WBIC, wheels from Eq. 5.53/5.54.

    Input ports:
      wbic_command (WBIC_COMMAND_SIZE = 48): leg q, qdot, tau (12 each) and refined forces (4, 3) in G.
      feet_plan (FeetPlan.size(N)): the commanded foot velocities (Eq. 5.32) drive the wheel rates.
      estimated_state (31): orientation (G_R_B and roll for r_eff).
      leg_joint_position (12): measured abad angles for r_eff.
      wheel_position (4): measured (Hall), the anti-windup reference of the wheel angle integrator.
    Output ports (discrete state, updated at `rate_hz` with `offset_s`; put it just after the WBIC's):
      joint_desired_state (32): q (16) then qdot (16), leg-major FR, FL, HR, HL x (abad, hip, knee, wheel).
      joint_feedforward_torque (16)
      joint_gains (32): the drives' kp (16) then kd (16) while the locomotion controller runs (constant).
    Every output is finite and within the URDF's limits; until the first tick they hold the resting
    pose with zero rates and torques, as StandHold does.
    """

    def __init__(self, robot: RobotModel, horizon_steps: int, rate_hz: float, offset_s: float = 0.0,
                 integrator_limit: float = 0.5, damping_feedforward: bool = True,
                 joint_gains: np.ndarray | None = None):
        super().__init__()
        self._geom = robot.leg_geometry
        self._dt = 1.0 / rate_hz
        self._limit = integrator_limit
        m = robot.pin_model
        wheel_v = [m.joints[m.getJointId(n)].idx_v for n in robot.wheel_joint_names]
        # Feed-forward against the wheel joints' viscous damping, as the plant applies it (URDF).
        self._damping = np.array([m.damping[i] for i in wheel_v]) if damping_feedforward else np.zeros(4)
        lower, upper = robot.leg_position_limits
        rest = np.tile(robot.params.rest_pose, (4, 1))
        self._q_lo = np.concatenate([lower, np.full((4, 1), -np.inf)], axis=1).ravel()
        self._q_hi = np.concatenate([upper, np.full((4, 1), np.inf)], axis=1).ravel()
        self._q_safe = np.concatenate([rest, np.zeros((4, 1))], axis=1).ravel()
        self._v_max = np.ascontiguousarray(robot.velocity_limits, dtype=float)
        self._tau_max = np.ascontiguousarray(robot.effort_limits, dtype=float)
        # R_WHEEL .. DAMPING: the kernel's constants, packed once.
        self._consts = np.concatenate([[self._geom.r, self._geom.b_end, self._dt, integrator_limit], self._damping])
        self._out = (np.zeros(2 * N_JOINTS), np.zeros(N_JOINTS), np.zeros(4))  # scratch of one tick
        est = initial_estimate()
        # wheel_q is a fresh array on the first tick and the Context's read-only state after it
        for wheel_q in (np.zeros(4), read_only(np.zeros(4))):
            warm_up((joint_command_into, (np.zeros(WBIC_COMMAND_SIZE), np.zeros(12), est, np.zeros(12), wheel_q,
                                          np.zeros(4), *self._limits(), *self._out)))
        # Where the feet command's v_cmd (4, 3) sits in FeetPlan.
        v_cmd = FeetPlan.indices(horizon_steps).v_cmd.ravel()
        self._v_cmd = slice(int(v_cmd[0]), int(v_cmd[-1]) + 1)
        self._cmd = self.DeclareVectorInputPort("wbic_command", WBIC_COMMAND_SIZE)
        self._feet = self.DeclareVectorInputPort("feet_plan", FeetPlan.size(horizon_steps))
        self._est = self.DeclareVectorInputPort("estimated_state", ESTIMATE_SIZE)
        self._q_meas = self.DeclareVectorInputPort("leg_joint_position", 12)
        self._wheel_meas = self.DeclareVectorInputPort("wheel_position", 4)
        self._desired = self.DeclareDiscreteState(np.concatenate([self._q_safe, np.zeros(N_JOINTS)]))
        self._tau = self.DeclareDiscreteState(N_JOINTS)
        self._wheel_q = self.DeclareDiscreteState(4)  # desired wheel angles (integral of the rates)
        self._started = self.DeclareDiscreteState(1)  # 0 until the first tick seeds wheel_q from the encoders
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, offset_s, self._update)
        self.DeclareStateOutputPort("joint_desired_state", self._desired)
        self.DeclareStateOutputPort("joint_feedforward_torque", self._tau)
        gains = np.zeros(2 * N_JOINTS) if joint_gains is None else np.asarray(joint_gains, dtype=float)
        self.DeclareStateOutputPort("joint_gains", self.DeclareDiscreteState(gains))  # constant

    def _limits(self) -> tuple[np.ndarray, ...]:
        return self._consts, self._q_lo, self._q_hi, self._v_max, self._tau_max, self._q_safe

    def command(self, wbic_command: np.ndarray, v_feet_G: np.ndarray, est: np.ndarray, q_leg: np.ndarray,
                wheel_q: np.ndarray, wheel_meas: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(joint_desired_state (32), joint_feedforward_torque (16), the next integrated wheel angles (4))
        from the port values (float64 vectors) and the integrated desired wheel angles wheel_q (4); the
        arrays are this block's scratch, valid until the next call. No Context."""
        meas = wheel_q if wheel_meas is None else wheel_meas
        joint_command_into(wbic_command, v_feet_G, est, q_leg, wheel_q, meas, *self._limits(), *self._out)
        return self._out

    def _update(self, context: Context, state: DiscreteValues) -> None:
        wheel_meas = self._wheel_meas.Eval(context)
        wheel_q = context.get_discrete_state(self._wheel_q).get_value()
        if context.get_discrete_state(self._started).GetAtIndex(0) == 0.0:
            wheel_q = np.where(np.isfinite(wheel_meas), wheel_meas, 0.0)  # start where the wheels are
            state.get_mutable_vector(self._started).SetAtIndex(0, 1.0)
        v_feet = self._feet.Eval(context)[self._v_cmd]
        desired, tau, new_q = self.command(self._cmd.Eval(context), v_feet, self._est.Eval(context),
                                           self._q_meas.Eval(context), wheel_q, wheel_meas)
        state.set_value(self._desired, desired)
        state.set_value(self._tau, tau)
        state.set_value(self._wheel_q, new_q)

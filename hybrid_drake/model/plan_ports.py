"""Vector layouts of the ports between the locomotion blocks of Figure 5.1 (issue #7).

Every port is a plain vector so it can be logged, plotted and, on the robot, sent to another
process; these classes pack and unpack them. Frames: G (world), B (body), R (relative: body
origin, G's axes). Legs FR, FL, HR, HL. N is the MPC horizon (ControllerConfig.mpc.horizon_steps),
fixed when the diagram is built, so every size below is known then.

  TrajectoryContactPlanner --body_plan--> FootstepPlanner, Mpc, Wbic
  FootstepPlanner --feet_plan--> Mpc (P_ref), Wbic and WheelController (feet command)
  Mpc --mpc_forces--> Wbic
  Wbic --wbic_command--> WheelController --> arbiter's locomotion_* ports
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import accumulate

import numpy as np

# Body state of Eq. 5.6, x = (theta (roll, pitch, yaw: Eq. 4.1), p, omega (in G), pdot), in G.
STATE_SIZE = 12
# State command of Eq. 5.8: (theta, p, theta_dot, pdot, theta_ddot, pddot), in G.
COMMAND_SIZE = 18
# Where each 3-vector of the state command starts.
CMD_THETA, CMD_P, CMD_THETA_DOT, CMD_P_DOT, CMD_THETA_DDOT, CMD_P_DDOT = range(0, COMMAND_SIZE, 3)


def _take(v: np.ndarray, at: int, n: int) -> tuple[np.ndarray, int]:
    return v[at:at + n], at + n


@dataclass
class BodyPlan:
    """What the trajectory and contact planner (5.1.2, 5.1.3) publishes each planner tick.

    x_ref (N, 12): X_ref of Eq. 5.7, the body states at t + k dt, k = 1..N.
    s_ref (N, 4): S_ref, 1 where a leg is planned in contact during step k, else 0; -1 on the rows
      past a jump's shrinking horizon (5.1.2), which the MPC leaves out.
    dt: the horizon's step, s (N dt covers one full gait cycle, or the jump's T_J).
    x_cmd (18): Eq. 5.15 at the current time.
    v_drive, a_drive, v_step, a_step (3 each): v_d^cmd, a_d^cmd, v_g^cmd, a_g^cmd of Eq. 5.2 in G.
    contact (4): the planned contact state now (s_phi of Eq. 4.8), 1 or 0.
    phase (4): phase through the current contact or swing sub-phase, 0..1 (Eq. 4.8).
    stance_s, swing_s (4 each): durations of each leg's contact and swing sub-phases, s.
    behavior: 0 driving-stepping, 1 driving-jumping (lowering, the jump, settling), 2 its landing
      (in flight after T_J until a touch-down; planning/jump_planner.landing_plan).
    t_plan: the time (s) the plan was made at: contact and phase hold then, x_ref[k] is at t_plan + (k + 1) dt.
      Blocks faster than the planner (footstep planner at the WBIC rate) advance the phase from it.
    """

    x_ref: np.ndarray
    s_ref: np.ndarray
    dt: float
    x_cmd: np.ndarray
    v_drive: np.ndarray
    a_drive: np.ndarray
    v_step: np.ndarray
    a_step: np.ndarray
    contact: np.ndarray
    phase: np.ndarray
    stance_s: np.ndarray
    swing_s: np.ndarray
    behavior: float = 0.0
    t_plan: float = 0.0

    @staticmethod
    def x_cmd_slice(n: int) -> slice:
        """Where x_cmd sits in the packed vector (for logged arrays)."""
        start = n * (STATE_SIZE + 4) + 1
        return slice(start, start + COMMAND_SIZE)

    @staticmethod
    def size(n: int) -> int:
        return n * STATE_SIZE + n * 4 + 1 + COMMAND_SIZE + 4 * 3 + 4 * 4 + 2

    @staticmethod
    def behavior_of(packed: np.ndarray) -> float:
        """The behaviour field of a packed plan without unpacking it (the 500 Hz WBIC reads it each tick)."""
        return float(packed[-2])  # pack() ends with (behavior, t_plan)

    def pack(self) -> np.ndarray:
        return np.concatenate([self.x_ref.ravel(), self.s_ref.ravel(), [self.dt], self.x_cmd, self.v_drive,
                               self.a_drive, self.v_step, self.a_step, self.contact, self.phase, self.stance_s,
                               self.swing_s, [self.behavior, self.t_plan]])

    @classmethod
    def unpack(cls, v: np.ndarray, n: int) -> BodyPlan:
        x_ref, at = _take(v, 0, n * STATE_SIZE)
        s_ref, at = _take(v, at, n * 4)
        dt, at = _take(v, at, 1)
        x_cmd, at = _take(v, at, COMMAND_SIZE)
        parts = []
        for size in (3, 3, 3, 3, 4, 4, 4, 4, 1, 1):
            part, at = _take(v, at, size)
            parts.append(part)
        return cls(x_ref.reshape(n, STATE_SIZE), s_ref.reshape(n, 4), float(dt[0]), x_cmd, *parts[:8],
                   float(parts[8][0]), float(parts[9][0]))

    @classmethod
    def indices(cls, n: int) -> BodyPlan:
        """Where each field sits in a packed plan of horizon n: the plan unpacked from its own
        indices (each number is its position in the vector)."""
        return cls.unpack(np.arange(cls.size(n), dtype=float), n)

    def contact_schedule(self) -> np.ndarray:
        """The estimator's contact_schedule input (8): s_phi then phase (Eq. 4.8/4.9)."""
        return np.concatenate([self.contact, self.phase])


@dataclass
class FeetPlan:
    """What the footstep planner (5.2) publishes.

    p_ref (N, 4, 3): P_ref of Eq. 5.28/5.29, foot positions relative to the body origin, G axes (frame R).
    p_cmd, v_cmd, a_cmd (4, 3): the feet command of Eq. 5.31-5.33 in G.
    swing_height (4): z_apex in use per leg, m (for plots and the assistant).
    """

    p_ref: np.ndarray
    p_cmd: np.ndarray
    v_cmd: np.ndarray
    a_cmd: np.ndarray
    swing_height: np.ndarray

    @staticmethod
    def size(n: int) -> int:
        return n * 12 + 3 * 12 + 4

    def pack(self) -> np.ndarray:
        return np.concatenate([self.p_ref.ravel(), self.p_cmd.ravel(), self.v_cmd.ravel(), self.a_cmd.ravel(),
                               self.swing_height])

    @classmethod
    def unpack(cls, v: np.ndarray, n: int) -> FeetPlan:
        p_ref, at = _take(v, 0, n * 12)
        p, at = _take(v, at, 12)
        vel, at = _take(v, at, 12)
        acc, at = _take(v, at, 12)
        h, _ = _take(v, at, 4)
        return cls(p_ref.reshape(n, 4, 3), p.reshape(4, 3), vel.reshape(4, 3), acc.reshape(4, 3), h)

    @classmethod
    def indices(cls, n: int) -> FeetPlan:
        """Where each field sits in a packed plan of horizon n (as BodyPlan.indices)."""
        return cls.unpack(np.arange(cls.size(n), dtype=float), n)


# mpc_forces: the reaction forces of the first horizon step, (4, 3) in G, then the solve status
# (1 solved, 0 fallback forces), 13 numbers in all.
MPC_FORCES_SIZE = 13
MPC_STATUS = 12  # the forces are [0, MPC_STATUS)
# wbic_command: leg joint q (12), qdot (12), tau (12) in joint order FR, FL, HR, HL x (abad, hip, knee),
# then the refined reaction forces (4, 3) in G, 48 numbers in all; WBIC_*: where each block starts.
WBIC_Q, WBIC_QD, WBIC_TAU, WBIC_FORCES = 0, 12, 24, 36
WBIC_COMMAND_SIZE = 48


# Offsets for kernels, which read the packed vectors without unpacking them.
# Where each 3-vector starts in Eq. 5.6's body state x = (theta, p, omega, p_dot), a row of X_ref
# (STATE_SIZE; the state command's are CMD_*).
X_THETA, X_P, X_OMEGA, X_P_DOT = range(0, STATE_SIZE, 3)

# A packed BodyPlan of horizon n: X_ref's rows at STATE_SIZE k, then S_ref, then the fields below at
# PLAN_STEP n + P_*; read off the layout by unpacking a plan whose every number is its own index.
_PLAN = BodyPlan.indices(0)
PLAN_STEP = BodyPlan.size(1) - BodyPlan.size(0)  # an X_ref row and an S_ref row
P_DT, P_X_CMD, P_V_DRIVE, P_A_DRIVE, P_V_STEP, P_A_STEP, P_CONTACT, P_PHASE, P_STANCE, P_SWING, P_BEHAVIOR, \
    P_T_PLAN = (int(v) for v in (_PLAN.dt, _PLAN.x_cmd[0], _PLAN.v_drive[0], _PLAN.a_drive[0], _PLAN.v_step[0],
                                 _PLAN.a_step[0], _PLAN.contact[0], _PLAN.phase[0], _PLAN.stance_s[0],
                                 _PLAN.swing_s[0], _PLAN.behavior, _PLAN.t_plan))
_TWO = BodyPlan.indices(2)  # the same reading at n = 2
assert (_TWO.x_ref[1, 0], _TWO.dt, _TWO.swing_s[0], _TWO.t_plan) == (STATE_SIZE, 2 * PLAN_STEP + P_DT,
                                                                     2 * PLAN_STEP + P_SWING, 2 * PLAN_STEP + P_T_PLAN)
# A packed FeetPlan: P_ref (n, 4, 3) first, then the feet command and z_apex at FEET_STEP n + F_*.
_FEET = FeetPlan.indices(0)
FEET_STEP = FeetPlan.size(1) - FeetPlan.size(0)
F_P_CMD, F_V_CMD, F_A_CMD, F_SWING_HEIGHT = (int(v) for v in (_FEET.p_cmd[0, 0], _FEET.v_cmd[0, 0], _FEET.a_cmd[0, 0],
                                                              _FEET.swing_height[0]))
FEET_TAIL = FeetPlan.size(0)
# The assistant_command port (the driving assistant's, 5.3): z_apex per leg, then the corrective foot
# velocity p_dot_assistant (4, 3) in G of Eq. 5.37.
A_Z_APEX, A_V_ASSIST, ASSISTANT_SIZE = accumulate((4, 12), initial=0)

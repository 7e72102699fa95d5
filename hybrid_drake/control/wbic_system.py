"""The `Wbic` LeafSystem (thesis 5.5): a thin adapter around control/wbic.py's `WbicSolver.solve`.

Input ports:
  body_plan (BodyPlan.size(N)): x_cmd (Eq. 5.8), the planned contact now, the behaviour.
  feet_plan (FeetPlan.size(N)): feet command p, p_dot, p_ddot (Eq. 5.31-5.33) in G.
  mpc_forces (MPC_FORCES_SIZE = 13): first-step reaction forces (4, 3) in G, then the MPC's status
    (MPC_STATUS, unread).
  estimated_state (31): the estimator's contract (model/estimated_state.py).
  leg_joint_position, leg_joint_velocity (12 each), wheel_velocity (4): the encoders.
Output ports (from state, updated at `rate_hz` with `offset_s`):
  wbic_command (WBIC_COMMAND_SIZE = 48): leg q, qdot, tau (12 each), refined forces (4, 3) in G
    (blocks at WBIC_Q, WBIC_QD, WBIC_TAU, WBIC_FORCES).
  fault (1): 0 ok, else 1 + index into FAULT_CAUSES of this tick's problem.
State: discrete only (command, fault, and the histogram of the update's own time,
`timing_ms(context)`), so the update is a discrete one: an unrestricted update would copy the
histogram twice and make the Simulator re-query every system's witness functions after it.

Failures: a QP that does not solve keeps the MPC's forces unrefined (torques from Eq. 3.20 with
them) and reports "qp_failed"; a non-finite input or result keeps the previous command and reports
"non_finite". Nothing non-finite leaves the block.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from hybrid_drake.config.locomotion_config import WbicConfig
from hybrid_drake.control.wbic import NON_FINITE, OK, WbicSolver, all_finite_inputs
from hybrid_drake.control.wbic_tasks import configuration_into
from hybrid_drake.model.estimated_state import ESTIMATE_SIZE
from hybrid_drake.model.plan_ports import (
    MPC_FORCES_SIZE,
    MPC_STATUS,
    WBIC_COMMAND_SIZE,
    WBIC_Q,
    WBIC_QD,
    BodyPlan,
    FeetPlan,
)
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.tick_timing import TickHistogram

FAULT_CAUSES = ("qp_failed", "non_finite")


TIMING = TickHistogram(bin_us=2.0)  # update-time histogram: 2 us bins up to 4 ms


class Wbic(LeafSystem):
    """See the module docstring for ports and state."""

    def __init__(self, robot: RobotModel, cfg: WbicConfig, horizon_steps: int, rate_hz: float = 500.0,
                 offset_s: float = 0.0):
        super().__init__()
        self.solver = WbicSolver(robot, cfg)
        n = horizon_steps
        # Where x_cmd, contact and the feet command sit in the packed plans, fixed once: no unpacking
        # per tick, read from the layouts themselves.
        body, feet = BodyPlan.indices(n), FeetPlan.indices(n)
        self._x_cmd = slice(int(body.x_cmd[0]), int(body.x_cmd[-1]) + 1)
        self._contact = slice(int(body.contact[0]), int(body.contact[-1]) + 1)
        # p_cmd, v_cmd, a_cmd (4, 3) each, one after the other: one (3, 4, 3) block.
        feet_cmd = np.stack([feet.p_cmd, feet.v_cmd, feet.a_cmd])
        self._feet_cmd = slice(int(feet_cmd.flat[0]), int(feet_cmd.flat[-1]) + 1)
        if not np.array_equal(feet_cmd.ravel(), np.arange(self._feet_cmd.start, self._feet_cmd.stop)):
            raise ValueError("FeetPlan's p_cmd, v_cmd, a_cmd are not one block")
        self._body = self.DeclareVectorInputPort("body_plan", BodyPlan.size(n))
        self._feet = self.DeclareVectorInputPort("feet_plan", FeetPlan.size(n))
        self._mpc = self.DeclareVectorInputPort("mpc_forces", MPC_FORCES_SIZE)
        self._est = self.DeclareVectorInputPort("estimated_state", ESTIMATE_SIZE)
        self._q = self.DeclareVectorInputPort("leg_joint_position", 12)
        self._qd = self.DeclareVectorInputPort("leg_joint_velocity", 12)
        self._wd = self.DeclareVectorInputPort("wheel_velocity", 4)
        initial = np.zeros(WBIC_COMMAND_SIZE)
        initial[WBIC_Q:WBIC_QD] = np.tile(robot.params.rest_pose, 4)  # the resting pose, as StandHold starts
        self._command = self.DeclareDiscreteState(initial)
        self._fault = self.DeclareDiscreteState(1)
        self._timing = self.DeclareDiscreteState(TIMING.empty())
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, offset_s, self._update)
        self.DeclareStateOutputPort("wbic_command", self._command)
        self.DeclareStateOutputPort("fault", self._fault)

    def compute(self, body_plan: np.ndarray, feet_plan: np.ndarray, mpc_forces: np.ndarray, est: np.ndarray,
                q_leg: np.ndarray, qd_leg: np.ndarray, wheel_rate: np.ndarray) -> tuple[np.ndarray | None, int]:
        """(wbic_command (48) or None, fault code) from the port values (float64 vectors); no Context.
        The command is the solver's own array, valid until the next call."""
        if not all_finite_inputs(body_plan, feet_plan, mpc_forces, est, q_leg, qd_leg, wheel_rate):
            return None, 1 + FAULT_CAUSES.index("non_finite")
        s = self.solver
        wb = s.wb
        configuration_into(est, q_leg, qd_leg, wheel_rate, wb._q0, wb.q_leg, wb.v_leg, wb.v_wheel, wb.q, wb.v)
        feet = feet_plan[self._feet_cmd].reshape(3, 4, 3)
        x_cmd = body_plan[self._x_cmd]
        contact = body_plan[self._contact]  # > 0.5: in contact
        behavior = int(round(BodyPlan.behavior_of(body_plan))) >= 1  # 1 jumping, 2 its landing
        f_cmd = mpc_forces[:MPC_STATUS].reshape(4, 3)
        try:
            code = s.tick(wb.q, wb.v, contact, x_cmd, feet[0], feet[1], feet[2], f_cmd, int(behavior))
        except np.linalg.LinAlgError:  # an eigen-decomposition that did not converge
            code = NON_FINITE
        if code == NON_FINITE:  # non-finite numbers, or a mass matrix that is not positive definite
            return None, 1 + FAULT_CAUSES.index("non_finite")
        return s.out, 0 if code == OK else 1 + FAULT_CAUSES.index("qp_failed")

    def _update(self, context: Context, state: DiscreteValues) -> None:
        start = time.perf_counter()
        out, code = self.compute(self._body.Eval(context), self._feet.Eval(context), self._mpc.Eval(context),
                                 self._est.Eval(context), self._q.Eval(context), self._qd.Eval(context),
                                 self._wd.Eval(context))
        if out is not None:
            state.set_value(self._command, out)
        state.get_mutable_vector(self._fault).SetAtIndex(0, float(code))
        # Drake fills `state` with the Context's values before the call: count this tick in place.
        hist = state.get_mutable_vector(self._timing)
        b = TIMING.bin_of(time.perf_counter() - start)
        hist.SetAtIndex(b, hist.GetAtIndex(b) + 1.0)

    def timing_ms(self, context: Context) -> list[float | None]:
        """(p50, p99) of this block's update time in a context, ms (the LeafSystem update, all in)."""
        return TIMING.percentiles_ms(context.get_discrete_state(self._timing).get_value())

"""Mpc: the model predictive controller of thesis 5.4 as a Drake LeafSystem (block "MPC" of Figure 5.1).

Input ports (N = ControllerConfig.mpc.horizon_steps):
  body_plan (BodyPlan.size(N)): the trajectory and contact planner's X_ref, S_ref, dt (plan_ports.BodyPlan).
  feet_plan (FeetPlan.size(N)): the footstep planner's P_ref (plan_ports.FeetPlan).
  estimated_state (31): the estimator's contract (model/estimated_state.py); x_0 of the MPC.
Output ports (state outputs, written by the periodic update, so no direct feedthrough):
  mpc_forces (MPC_FORCES_SIZE = 13): the first step's reaction forces (4, 3) in G, legs FR, FL, HR, HL,
    then the status: 1 solved this tick, 0 fallback (last good forces for one period after a failed
    solve, weight-carrying stance forces after that; also before the first plan arrives).
  fault (1): 0 ok, else 1 + the index into mpc.FAULT_CAUSES of this tick's failure (the arbiter latches).

State: discrete [mpc_forces], [fault], [memory: last good forces (12), have-good flag, failed ticks in a
row] and [a histogram of this block's update times (`timing_ms`)], all written by a periodic
unrestricted update at mpc_hz starting at offset_s. (The histogram is discrete state rather than an
abstract value: the unrestricted update copies the whole state each tick, and a Python value is
deep-copied, ~0.1 ms a tick for its 2000 bins.) The MpcSolver on the system holds the whole-body
model's constants and the per-contact-pattern programs: a cache of a pure function (see control/mpc.py:
every coefficient is overwritten before each solve and OSQP starts cold), so it is not Context state.
A plan with dt = 0 is the planner's initial output: the block then holds stance forces without a fault.
"""

from __future__ import annotations

import logging
import time

import numpy as np
from pydrake.systems.framework import Context, LeafSystem, State

from hybrid_drake.config.locomotion_config import MpcConfig
from hybrid_drake.control.mpc import FAULT_CAUSES, MpcSolver, initial_state, select_output, stance_forces
from hybrid_drake.model import estimated_state as es
from hybrid_drake.model.plan_ports import MPC_FORCES_SIZE, STATE_SIZE, BodyPlan, FeetPlan
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.tick_timing import TickHistogram

TIMING = TickHistogram(bin_us=10.0)  # update-time histogram: 10 us bins up to 20 ms
MEMORY_SIZE = 14
LOG = logging.getLogger(__name__)


class Mpc(LeafSystem):
    """See the module docstring for ports and state."""

    def __init__(self, robot: RobotModel, config: MpcConfig, rate_hz: float = 80.0, offset_s: float = 0.0):
        super().__init__()
        self.solver = MpcSolver(robot, config)
        self.horizon = n = config.horizon_steps
        self._body_plan = self.DeclareVectorInputPort("body_plan", BodyPlan.size(n))
        self._feet_plan = self.DeclareVectorInputPort("feet_plan", FeetPlan.size(n))
        self._estimate = self.DeclareVectorInputPort("estimated_state", es.ESTIMATE_SIZE)
        self._forces_index = self.DeclareDiscreteState(MPC_FORCES_SIZE)
        self._fault_index = self.DeclareDiscreteState(1)
        self._memory_index = self.DeclareDiscreteState(MEMORY_SIZE)
        self._timing_index = self.DeclareDiscreteState(TIMING.empty())
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate_hz, offset_s, self._update)
        self.DeclareStateOutputPort("mpc_forces", self._forces_index)
        self.DeclareStateOutputPort("fault", self._fault_index)

    def _update(self, context: Context, state: State) -> None:
        start = time.perf_counter()
        n = self.horizon
        plan = self._body_plan.Eval(context)
        feet = self._feet_plan.Eval(context)
        est = self._estimate.Eval(context)
        x_ref = plan[:n * STATE_SIZE].reshape(n, STATE_SIZE)
        s_ref = plan[n * STATE_SIZE:n * (STATE_SIZE + 4)].reshape(n, 4)
        dt = float(plan[n * (STATE_SIZE + 4)])
        p_ref = feet[:n * 12].reshape(n, 4, 3)
        # P_ref is relative to the planned body (the global track, up to planner.track_distance from
        # the estimate); the moment arms of Eq. 5.43 need the feet relative to the body as it is, so
        # shift by (planned - estimated) body position at the plan's time, keeping the plan's motion.
        x_cmd = plan[BodyPlan.x_cmd_slice(n)]
        p_ref = p_ref + (x_cmd[3:6] - x_cmd[9:12] * dt - est[es.POSITION])[None, None, :]
        contact_now = s_ref[0]
        memory = context.get_discrete_state(self._memory_index).get_value()
        if dt == 0.0:  # no plan yet: carry the weight, no fault
            forces = np.append(stance_forces(contact_now, self._mass(contact_now)).ravel(), 0.0)
            code = 0
        else:
            x0 = initial_state(est[es.RPY], est[es.POSITION], est[es.ANGULAR_VELOCITY_G], est[es.VELOCITY],
                               float(x_ref[0, 2]))
            solution = self.solver.solve(x0, x_ref, p_ref, s_ref, dt)
            forces, memory, code = select_output(solution, memory, contact_now, self._mass(contact_now))
            if code:
                LOG.warning("Mpc at t = %.4f s: %s (output %s)", context.get_time(), FAULT_CAUSES[code - 1],
                            "held forces" if memory[13] <= 1 else "stance forces")
        state.get_mutable_discrete_state(self._forces_index).SetFromVector(forces)
        state.get_mutable_discrete_state(self._fault_index).SetFromVector([float(code)])
        state.get_mutable_discrete_state(self._memory_index).SetFromVector(memory)
        hist = TIMING.add(context.get_discrete_state(self._timing_index).get_value(), time.perf_counter() - start)
        state.get_mutable_discrete_state(self._timing_index).SetFromVector(hist)

    def _mass(self, contact: np.ndarray) -> float:
        """Effective mass for the legs in contact now (total mass if the plan is not finite)."""
        if not np.isfinite(contact).all():
            return self.solver.whole_body.total_mass
        return float(self.solver.whole_body.contact_mass(contact))

    def timing_ms(self, context: Context) -> list[float | None]:
        """(p50, p99) of this block's update time in a context, ms (the LeafSystem update, all in)."""
        return TIMING.percentiles_ms(context.get_discrete_state(self._timing_index).get_value())

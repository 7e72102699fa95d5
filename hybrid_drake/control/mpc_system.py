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
from hybrid_drake.control.mpc import (
    FAULT_CAUSES,
    MEM_FAILED,
    MEMORY_SIZE,
    ContactMass,
    MpcSolver,
    contact_now_index,
    inputs_from_ports,
    select_output,
    stance_forces,
)
from hybrid_drake.model import estimated_state as es
from hybrid_drake.model.plan_ports import MPC_FORCES_SIZE, BodyPlan, FeetPlan
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.tick_timing import TickHistogram

TIMING = TickHistogram(bin_us=10.0)  # update-time histogram: 10 us bins up to 20 ms
LOG = logging.getLogger(__name__)


class Mpc(LeafSystem):
    """See the module docstring for ports and state."""

    def __init__(self, robot: RobotModel, config: MpcConfig, rate_hz: float = 80.0, offset_s: float = 0.0):
        super().__init__()
        self.solver = MpcSolver(robot, config)
        self._mass = ContactMass(robot)
        self._contact_now = contact_now_index(config.horizon_steps)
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
        plan = self._body_plan.Eval(context)
        inputs = inputs_from_ports(self.horizon, plan, self._feet_plan.Eval(context), self._estimate.Eval(context))
        contact_now = plan[self._contact_now]
        memory = context.get_discrete_state(self._memory_index).get_value()
        if inputs is None:  # no plan yet: carry the weight, no fault
            forces = np.append(stance_forces(contact_now, self._mass(contact_now)).ravel(), 0.0)
            code = 0
        else:
            solution = self.solver.solve(*inputs)
            forces, memory, code = select_output(solution, memory, contact_now, self._mass(contact_now))
            if code:
                LOG.warning("Mpc at t = %.4f s: %s (output %s)", context.get_time(), FAULT_CAUSES[code - 1],
                            "held forces" if memory[MEM_FAILED] <= 1 else "stance forces")
        state.get_mutable_discrete_state(self._forces_index).SetFromVector(forces)
        state.get_mutable_discrete_state(self._fault_index).SetFromVector([float(code)])
        state.get_mutable_discrete_state(self._memory_index).SetFromVector(memory)
        hist = TIMING.add(context.get_discrete_state(self._timing_index).get_value(), time.perf_counter() - start)
        state.get_mutable_discrete_state(self._timing_index).SetFromVector(hist)

    def timing_ms(self, context: Context) -> list[float | None]:
        """(p50, p99) of this block's update time in a context, ms (the LeafSystem update, all in)."""
        return TIMING.percentiles_ms(context.get_discrete_state(self._timing_index).get_value())

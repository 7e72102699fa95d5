"""MpcAsync: block "MPC" of Figure 5.1 with its solve beside the 500 Hz loop, as the thesis runs it
(5.5: the MPC at 80 Hz in parallel with the 500 Hz WBIC), for the robot's clock.

Same ports as `Mpc` (mpc_system.py), so the diagram does not change; the execution is config
(hardware `controller.mpc_execution`; simulation keeps `Mpc`, synchronous and deterministic).

Input ports (N = MpcConfig.horizon_steps): body_plan, feet_plan, estimated_state (as Mpc).
Output ports (state outputs):
  mpc_forces (13): the newest finished solution's forces at the step containing now, "shifted to
    now along the solution": step k = floor((t - t_for) / dt), t_for the time of the estimate the
    problem started from; then the status (1 from a good solution, 0 fallback as in Mpc:
    held forces one MPC period after a failure, then weight-carrying stance forces).
  fault (1): 0 ok, else 1 + index into mpc.FAULT_CAUSES of the newest solution's failure.
  mpc_async_stats (STATS_SIZE): counters, see STATS.

State: discrete [mpc_forces], [fault], [memory (select_output's)], [trajectory: t_for, dt, have,
N x 12 forces], [stats], [schedule: next submit time, job counter], [age histogram]; all written
by one periodic unrestricted update at the WBIC rate (`rate_hz`): take the newest finished
solution, at each MPC period hand the worker a new problem (if the last is still running it is
late: counted, and no new one is started), publish the forces for now. The worker (mpc_worker.py)
is a resource, like a CAN bus.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import Context, LeafSystem, State

from hybrid_drake.config.locomotion_config import MpcConfig
from hybrid_drake.control.mpc import (
    FAULT_CAUSES,
    MEM_FAILED,
    MEM_FORCES,
    MEM_HAVE_GOOD,
    MEMORY_SIZE,
    OUT_FORCES,
    OUT_STATUS,
    ContactMass,
    MpcSolution,
    contact_now_index,
    inputs_from_ports,
    select_output,
    stance_forces,
)
from hybrid_drake.control.mpc_kernels import NU
from hybrid_drake.control.mpc_worker import MpcJob, MpcWorker
from hybrid_drake.model import estimated_state as es
from hybrid_drake.model.plan_ports import MPC_FORCES_SIZE, BodyPlan, FeetPlan
from hybrid_drake.model.robot_model import RobotModel
from hybrid_drake.model.tick_timing import TickHistogram

# The trajectory state: the newest good solution's t_for and dt, 1 if there is one, its forces (N, NU).
T_FOR, T_DT, T_HAVE, T_FORCES = 0, 1, 2, 3
# The schedule state: the next MPC period's start, the job counter.
NEXT_SUBMIT, JOB_COUNT = 0, 1
# submitted, completed, late (an MPC period began with the last solve still running), failed,
# uses (ticks that published a solution's forces), age_sum_s, age_max_s, shifted (uses at k > 0),
# solve_ms_sum, solve_ms_max (where the solve ran)
STATS = ("submitted", "completed", "late", "failed", "uses", "age_sum_s", "age_max_s", "shifted",
         "solve_ms_sum", "solve_ms_max")
STATS_SIZE = len(STATS)
S = {name: i for i, name in enumerate(STATS)}
AGE = TickHistogram(bin_us=100.0, bins=500)  # solution age at use: 0.1 ms bins up to 50 ms


def force_at(trajectory: np.ndarray, t_for: float, dt: float, t: float) -> tuple[np.ndarray, int]:
    """The forces (12) of the solution's step containing time t, and that step's index k
    (clipped to the horizon: a solution older than N dt keeps its last step)."""
    n = trajectory.shape[0]
    k = min(n - 1, max(0, int(math.floor((t - t_for) / dt + 1e-9)))) if dt > 0.0 else 0
    return trajectory[k].ravel(), k


def job_from_inputs(n: int, plan: np.ndarray, feet: np.ndarray, est: np.ndarray, job: int,
                    t: float) -> MpcJob | None:
    """The MPC problem of this tick's inputs (as Mpc prepares it: mpc.inputs_from_ports), None before
    a plan."""
    inputs = inputs_from_ports(n, plan, feet, est)
    if inputs is None:
        return None
    x0, x_ref, p_ref, s_ref, dt = inputs
    return MpcJob(job, t, x0, x_ref.copy(), p_ref, s_ref.copy(), dt)


class MpcAsync(LeafSystem):
    """See the module docstring for ports and state."""

    def __init__(self, robot: RobotModel, config: MpcConfig, worker: MpcWorker, mpc_hz: float = 80.0,
                 rate_hz: float = 500.0, offset_s: float = 0.0):
        super().__init__()
        self.worker = worker
        self.horizon = n = config.horizon_steps
        self._mass = ContactMass(robot)
        self._contact_now = contact_now_index(n)
        self._mpc_period = 1.0 / mpc_hz
        self._body_plan = self.DeclareVectorInputPort("body_plan", BodyPlan.size(n))
        self._feet_plan = self.DeclareVectorInputPort("feet_plan", FeetPlan.size(n))
        self._estimate = self.DeclareVectorInputPort("estimated_state", es.ESTIMATE_SIZE)
        self._forces = self.DeclareDiscreteState(MPC_FORCES_SIZE)
        self._fault = self.DeclareDiscreteState(1)
        self._memory = self.DeclareDiscreteState(MEMORY_SIZE)
        self._traj = self.DeclareDiscreteState(T_FORCES + NU * n)
        self._stats = self.DeclareDiscreteState(STATS_SIZE)
        self._schedule = self.DeclareDiscreteState(np.array([offset_s, 0.0]))  # next submit time, job
        self._age = self.DeclareDiscreteState(AGE.bins)
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / rate_hz, offset_s, self._update)
        self.DeclareStateOutputPort("mpc_forces", self._forces)
        self.DeclareStateOutputPort("fault", self._fault)
        self.DeclareStateOutputPort("mpc_async_stats", self._stats)

    def _update(self, context: Context, state: State) -> None:
        t = context.get_time()
        n = self.horizon
        ds = state.get_mutable_discrete_state
        stats = ds(self._stats).get_mutable_value()
        traj = ds(self._traj).get_mutable_value()
        memory = ds(self._memory).get_mutable_value()
        sched = ds(self._schedule).get_mutable_value()
        fault = ds(self._fault).get_mutable_value()
        plan = self._body_plan.Eval(context)
        contact_now = plan[self._contact_now]
        if t + 1e-9 >= sched[NEXT_SUBMIT]:  # an MPC period begins: a new problem for the worker
            late_periods = math.floor((t - sched[NEXT_SUBMIT]) / self._mpc_period)
            sched[NEXT_SUBMIT] += self._mpc_period * max(1.0, late_periods + 1.0)
            job = job_from_inputs(n, plan, self._feet_plan.Eval(context), self._estimate.Eval(context),
                                  int(sched[JOB_COUNT]), t)
            if job is not None:
                if self.worker.submit(job):
                    sched[JOB_COUNT] += 1.0
                    stats[S["submitted"]] += 1
                else:
                    stats[S["late"]] += 1
        result = self.worker.poll()
        if result is not None:
            stats[S["completed"]] += 1
            stats[S["solve_ms_sum"]] += result.solve_ms
            stats[S["solve_ms_max"]] = max(stats[S["solve_ms_max"]], result.solve_ms)
            sol = MpcSolution(result.forces, None, None if result.code == 0 else _cause(result.code), None, {})
            _, memory[:], code = select_output(sol, memory, contact_now, self._mass(contact_now))
            fault[0] = float(code)
            if code == 0:
                traj[T_FOR], traj[T_DT], traj[T_HAVE] = result.t_for, result.dt, 1.0
                traj[T_FORCES:] = result.forces.ravel()
            else:
                stats[S["failed"]] += 1
                traj[T_HAVE] = 0.0
        out = ds(self._forces).get_mutable_value()
        if traj[T_HAVE] > 0.5:
            f, k = force_at(traj[T_FORCES:].reshape(n, 4, 3), traj[T_FOR], traj[T_DT], t)
            out[OUT_FORCES], out[OUT_STATUS] = f, 1.0
            age = t - traj[T_FOR]
            stats[S["uses"]] += 1
            stats[S["age_sum_s"]] += age
            stats[S["age_max_s"]] = max(stats[S["age_max_s"]], age)
            stats[S["shifted"]] += k > 0
            hist = ds(self._age).get_mutable_value()
            hist[min(AGE.bins - 1, int(age * 1e6 / AGE.bin_us))] += 1
        elif 0.0 < memory[MEM_FAILED] <= 1.0 and memory[MEM_HAVE_GOOD] > 0.5:  # one period of held forces
            out[OUT_FORCES], out[OUT_STATUS] = memory[MEM_FORCES], 0.0
        else:  # no plan yet, or after a failure: carry the weight
            contact = contact_now if np.isfinite(contact_now).all() else np.ones(4)
            out[OUT_FORCES], out[OUT_STATUS] = stance_forces(contact, self._mass(contact)).ravel(), 0.0

    def stats(self, context: Context) -> dict:
        """The counters, and the solution age at use: mean, p50, p99, max (ms)."""
        v = context.get_discrete_state(self._stats).get_value()
        out = {name: float(v[i]) for i, name in enumerate(STATS)}
        p50, p99 = AGE.percentiles_ms(context.get_discrete_state(self._age).get_value(), (50.0, 99.0))
        uses = max(out["uses"], 1.0)
        out.update(age_mean_ms=1e3 * out["age_sum_s"] / uses, age_p50_ms=p50, age_p99_ms=p99,
                   age_max_ms=1e3 * out["age_max_s"], solve_ms_mean=out["solve_ms_sum"] / max(out["completed"], 1.0))
        return out


def _cause(code: int) -> str:
    return FAULT_CAUSES[code - 1]

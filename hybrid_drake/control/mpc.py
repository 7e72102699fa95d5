"""Time-varying convex MPC of thesis 5.4: the condensed QP of 3.1.3 over the contact forces.

One tick (`MpcSolver.solve`): the whole-body model of 5.4.1 at every step of the horizon, the
rigid-body dynamics of Eq. 5.47/5.48 linearised about the planned orientations and discretised
exactly (Eq. 5.50-5.52), condensing (Eq. 3.7) into the QP of Eq. 3.8/3.9 with only the stance legs'
forces as variables, the friction pyramid and force bounds of Eq. 5.49, and a solve by OSQP through
Drake's solver interface. The per-tick arithmetic (whole-body model, dynamics, condensing, cost,
prediction) is the compiled kernels of control/mpc_whole_body.py (5.4.1) and control/mpc_kernels.py
(5.4.2/5.4.3), with the equations in their docstrings; this module builds the programs and calls them.

Indexing: step k = 0..N-1 of the horizon takes u_k from x_k to x_{k+1}; x_0 is the estimate and
X_ref rows are x_1..x_N (plan_ports.BodyPlan; the state layout is mpc_kernels' THETA, POS, OMEGA,
VEL, G_Z). Step k uses S_ref[k] and P_ref[k] and is linearised about the orientation at its start:
the estimate's for k = 0 (so the first, applied step is exact, 5.4.3), X_ref[k - 1]'s after that.

Swing-leg forces are not variables at all (eliminated rather than constrained to zero, 5.4.3): the
QP's size, and hence the program, depends on the S_ref pattern. Programs are built once per
pattern and kept in a bounded cache; each tick only overwrites the cost (H, g) in place. The
friction and force-bound constraint depends only on the pattern, mu and f_max, so it is built with
the program and never changes.

Why the cache is not state: a cached program holds structure only (variables, the constant
constraint, a cost whose every coefficient is overwritten before each solve), and Drake's OSQP
interface creates OSQP's workspace anew in every Solve (no warm start). A solve's result is thus a
function of the tick's inputs alone, whatever the cache held before: the cache is a memo of a pure
function, like a compiled expression, and a re-initialised Simulator or a second Context gets the
same results. (Not thread-safe: one solver object must not solve from two threads at once.)
Prebuilding is not an option: a pattern is the whole N x 4 S_ref, 2^(4N) of them, of which a
periodic gait visits at most N.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

from hybrid_drake.config.locomotion_config import MpcConfig
from hybrid_drake.control import mpc_kernels as mk
from hybrid_drake.control.mpc_whole_body import BodyModel, WholeBodyKernel
from hybrid_drake.model import estimated_state as es
from hybrid_drake.model.plan_ports import MPC_FORCES_SIZE, BodyPlan, FeetPlan
from hybrid_drake.model.robot_model import RobotModel

FAULT_CAUSES = ("solve_failed", "non_finite_solution", "bad_input")
ROWS_PER_FOOT = 5  # Eq. 5.49: four pyramid faces and the normal-force bounds
# mpc_forces (plan_ports): the first step's forces (NU, legs FR, FL, HR, HL in G), then the status.
OUT_FORCES, OUT_STATUS = slice(0, mk.NU), mk.NU
assert MPC_FORCES_SIZE == OUT_STATUS + 1
# select_output's memory: the last good first-step forces, 1 if there are any, failed ticks in a row.
MEM_FORCES, MEM_HAVE_GOOD, MEM_FAILED = slice(0, mk.NU), mk.NU, mk.NU + 1
MEMORY_SIZE = MEM_FAILED + 1
_THETA, _P, _V = slice(mk.THETA, mk.THETA + 3), slice(mk.POS, mk.POS + 3), slice(mk.VEL, mk.VEL + 3)


def friction_constraints(n_feet: int, mu: float, f_max: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C, lower, upper) with lower <= C U <= upper for n_feet stacked 3D forces (Eq. 5.49):
    mu f_z -+ f_x >= 0, mu f_z -+ f_y >= 0 (square pyramid) and 0 <= f_z <= f_max."""
    block = np.array([[-1.0, 0.0, mu], [1.0, 0.0, mu], [0.0, -1.0, mu], [0.0, 1.0, mu], [0.0, 0.0, 1.0]])
    C = np.kron(np.eye(n_feet), block)
    lower = np.zeros(ROWS_PER_FOOT * n_feet)
    upper = np.tile([np.inf, np.inf, np.inf, np.inf, f_max], n_feet)
    return C, lower, upper


def stance_forces(contact: np.ndarray, mass: float) -> np.ndarray:
    """Weight-carrying forces (4, 3) in G: m g shared equally by the legs in contact, zero if none."""
    on = np.asarray(contact) > 0.5
    out = np.zeros((4, 3))
    if on.any():
        out[on, 2] = mass * mk.GRAVITY / on.sum()
    return out


class ContactMass:
    """The effective mass for the contacts now, the m of the weight-carrying fallback (`stance_forces`):
    the robot's mass less the wheels of the legs in contact, which roll on the ground and do not move
    with the body (5.4.1)."""

    def __init__(self, robot: RobotModel):
        model = robot.pin_model
        self.total_mass = robot.total_mass
        self.wheel_mass = np.array([model.inertias[model.getJointId(n)].mass for n in robot.wheel_joint_names])

    def __call__(self, contact: np.ndarray) -> float:
        """For contact (4), 1 or 0 per leg; the total mass if contact is not finite."""
        if not np.isfinite(contact).all():
            return self.total_mass
        return float(self.total_mass - (np.asarray(contact) > 0.5) @ self.wheel_mass)


def initial_state(estimate_rpy: np.ndarray, position: np.ndarray, omega_G: np.ndarray, velocity: np.ndarray,
                  yaw_ref: float) -> np.ndarray:
    """x_0 (13) from the estimate, with the yaw unwrapped to within pi of the plan's first yaw (the
    planner integrates yaw without wrapping, the estimator wraps it to (-pi, pi])."""
    x0 = np.concatenate([estimate_rpy, position, omega_G, velocity, [mk.GRAVITY_STATE]])
    x0[mk.YAW] += 2.0 * np.pi * np.round((yaw_ref - x0[mk.YAW]) / (2.0 * np.pi))
    return x0


def inputs_from_ports(n: int, body_plan: np.ndarray, feet_plan: np.ndarray, est: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float] | None:
    """(x0, X_ref, P_ref, S_ref, dt) of `MpcSolver.solve` from the MPC block's port values (packed
    BodyPlan and FeetPlan of horizon n, the estimated_state); None before the first plan (dt = 0).

    P_ref is relative to the planned body (the global track, up to planner.track_distance from the
    estimate); the moment arms of Eq. 5.43 need the feet relative to the body as it is, so they are
    shifted by (planned - estimated) body position at the plan's time, keeping the plan's motion.
    The state command x_cmd (Eq. 5.15) has p and pdot where the body state has them.
    """
    plan = BodyPlan.unpack(body_plan, n)
    if plan.dt == 0.0:
        return None
    x_cmd, dt = plan.x_cmd, plan.dt
    p_ref = FeetPlan.unpack(feet_plan, n).p_ref + (x_cmd[_P] - x_cmd[_V] * dt - est[es.POSITION])[None, None, :]
    x0 = initial_state(est[es.RPY], est[es.POSITION], est[es.ANGULAR_VELOCITY_G], est[es.VELOCITY],
                       float(plan.x_ref[0, mk.YAW]))
    return x0, plan.x_ref, p_ref, plan.s_ref, dt


def contact_now_index(n: int) -> np.ndarray:
    """Where S_ref's first row (the contacts now) sits in a packed body_plan of horizon n."""
    return BodyPlan.indices(n).s_ref[0].astype(np.int64)


def _kernel_array(a: np.ndarray) -> np.ndarray:
    """float64, C-contiguous and writeable (numba compiles a read-only array as a new signature), copied
    only if it is not already."""
    return np.require(a, dtype=float, requirements=("C", "W"))


@dataclass
class MpcSolution:
    """One tick's result. forces (N, 4, 3) in G, zero on swing legs; x_pred (N, 13) the predicted
    x_1..x_N; cause None or one of FAULT_CAUSES; times_ms the split of the tick (for the bench)."""

    forces: np.ndarray
    x_pred: np.ndarray
    cause: str | None
    model: BodyModel | None
    times_ms: dict[str, float]

    @property
    def ok(self) -> bool:
        return self.cause is None


class _PatternProgram:
    """The condensed QP for one S_ref pattern: its MathematicalProgram, variable map and buffers."""

    def __init__(self, mask: np.ndarray, mu: float, f_max: float):
        n = mask.shape[0]
        self.kept = np.flatnonzero(np.repeat(mask.ravel(), 3))  # indices into the (N*12) force vector
        self.n_u = len(self.kept)
        # The column map of mpc_kernels.condense: each kept input's column within its step, step starts.
        self.cols = np.ascontiguousarray(self.kept % mk.NU, dtype=np.int64)
        self.offsets = np.concatenate([[0], np.cumsum(3 * mask.sum(axis=1))]).astype(np.int64)
        self.Su = np.zeros((n, mk.NX, self.n_u))
        self.prog = MathematicalProgram()
        self.u = self.prog.NewContinuousVariables(self.n_u, "f")
        if self.n_u:
            self.cost = self.prog.AddQuadraticCost(np.eye(self.n_u), np.zeros(self.n_u), self.u, is_convex=True)
            C, lower, upper = friction_constraints(self.n_u // 3, mu, f_max)
            self.prog.AddLinearConstraint(C, lower, upper, self.u)


class MpcSolver:
    """The MPC of 5.4 as a numpy-in, numpy-out object (no Context). See the module docstring."""

    def __init__(self, robot: RobotModel, config: MpcConfig):
        self.config = config
        self.horizon = config.horizon_steps
        self.whole_body = WholeBodyKernel(robot)
        mk.warm_up_kernels()
        self.q_weights = np.array(list(config.state_weights) + [0.0])
        self._solver = OsqpSolver()
        self._options = SolverOptions()
        for key, value in (("eps_abs", config.osqp_eps_abs), ("eps_rel", config.osqp_eps_rel),
                           ("max_iter", int(config.osqp_max_iter)), ("polishing", int(config.osqp_polish)),
                           ("scaling", int(config.osqp_scaling)),
                           ("verbose", 0)):
            self._options.SetOption(self._solver.id(), key, value)
        self._programs: OrderedDict[bytes, _PatternProgram] = OrderedDict()

    def program(self, s_ref: np.ndarray) -> _PatternProgram:
        """The program for this contact pattern, built on first use (least recently used dropped)."""
        mask = np.asarray(s_ref) > 0.5
        key = np.packbits(mask).tobytes() + bytes([mask.shape[0]])  # the rows too: a jump's horizon shrinks
        prog = self._programs.get(key)
        if prog is None:
            prog = _PatternProgram(mask, self.config.mu, self.config.f_max)
            self._programs[key] = prog
            if len(self._programs) > self.config.program_cache_size:
                self._programs.popitem(last=False)
        else:
            self._programs.move_to_end(key)
        return prog

    def dynamics(self, x0: np.ndarray, x_ref: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray,
                 dt: float) -> tuple[BodyModel, np.ndarray, np.ndarray]:
        """Whole-body model (5.4.1) and the discrete (Ad, Bd) of every step (Eq. 5.43-5.52), by the
        kernels mpc_whole_body.whole_body and mpc_kernels.discrete_dynamics."""
        theta = np.vstack([x0[None, _THETA], x_ref[:-1, _THETA]])
        p_ref = _kernel_array(p_ref)
        model = self.whole_body.compute(theta, p_ref, _kernel_array(s_ref))
        Ad, Bd = mk.discrete_dynamics(theta, model.R, model.inertia, model.com, model.mass, p_ref, float(dt))
        return model, Ad, Bd

    def solve(self, x0: np.ndarray, x_ref: np.ndarray, p_ref: np.ndarray, s_ref: np.ndarray,
              dt: float) -> MpcSolution:
        """One MPC tick. x0 (13) from `initial_state`, x_ref (N, 12) X_ref (Eq. 5.7), p_ref (N, 4, 3)
        P_ref in R (Eq. 5.28), s_ref (N, 4) S_ref, dt the step, s."""
        n = self.horizon
        t0 = time.perf_counter()
        zeros = np.zeros((n, 4, 3))
        if not (dt > 0.0 and np.isfinite(dt) and np.isfinite(x0).all() and np.isfinite(x_ref).all()
                and np.isfinite(p_ref).all() and np.isfinite(s_ref).all()):
            return MpcSolution(zeros, np.zeros((n, mk.NX)), "bad_input", None, {})
        x0 = _kernel_array(x0)
        x_ref13 = np.hstack([x_ref, np.full((n, 1), mk.GRAVITY_STATE)])
        # Rows marked -1 lie past a jump's shrinking horizon (5.1.2, planning/jump_planner.py): the QP
        # is solved over the m rows before them only; the dropped rows' forces are zero.
        m = n if s_ref[-1, 0] > -0.5 else int(np.argmax(s_ref[:, 0] < -0.5))
        m = max(m, 1)
        s_in = np.maximum(s_ref, 0.0)
        model, Ad, Bd = self.dynamics(x0, x_ref, p_ref, s_in, dt)
        t1 = time.perf_counter()
        if m < n:
            Ad, Bd, x_ref13, s_in = Ad[:m], Bd[:m], x_ref13[:m], s_in[:m]
        prog = self.program(s_in)
        free = mk.condense(Ad, Bd, x0, prog.cols, prog.offsets, prog.Su)
        Su = prog.Su
        if m < n:
            return self._solve_short(prog, Su, free, x_ref13, model, n, t0, t1)
        times = {"model_ms": (t1 - t0) * 1e3}
        if prog.n_u == 0:  # in flight for the whole horizon: nothing to choose
            times.update(condense_ms=(time.perf_counter() - t1) * 1e3, solve_ms=0.0)
            return MpcSolution(zeros, free, None, model, times)
        # The cost of Eq. 3.9 scaled by 1 / max(diag H): the same minimiser, and OSQP's tolerances stay
        # meaningful (mpc_kernels.qp_cost).
        H, g, _ = mk.qp_cost(Su, free, x_ref13, self.q_weights, float(self.config.force_weight), prog.offsets)
        t2 = time.perf_counter()
        prog.cost.evaluator().UpdateCoefficients(H, g, 0.0, True)
        result = self._solver.Solve(prog.prog, None, self._options)
        t3 = time.perf_counter()
        times.update(condense_ms=(t2 - t1) * 1e3, solve_ms=(t3 - t2) * 1e3)
        if not result.is_success():
            return MpcSolution(zeros, free, "solve_failed", model, times)
        U = result.GetSolution(prog.u)
        if not np.isfinite(U).all():
            return MpcSolution(zeros, free, "non_finite_solution", model, times)
        forces = np.zeros(n * mk.NU)
        forces[prog.kept] = U
        return MpcSolution(forces.reshape(n, 4, 3), mk.predict(Su, free, U), None, model, times)

    def _solve_short(self, prog: _PatternProgram, Su: np.ndarray, free: np.ndarray, x_ref13: np.ndarray,
                     model: BodyModel, n: int, t0: float, t1: float) -> MpcSolution:
        """The QP over a shrunk horizon of m < N rows; forces and x_pred padded back to N rows (the
        last predicted state repeated), as the callers expect."""
        m = free.shape[0]
        forces = np.zeros(n * mk.NU)
        x_pred = np.vstack([free, np.repeat(free[-1:], n - m, axis=0)])
        times = {"model_ms": (t1 - t0) * 1e3}
        if prog.n_u == 0:
            times.update(condense_ms=(time.perf_counter() - t1) * 1e3, solve_ms=0.0)
            return MpcSolution(forces.reshape(n, 4, 3), x_pred, None, model, times)
        H, g, _ = mk.qp_cost(Su, free, x_ref13, self.q_weights, float(self.config.force_weight), prog.offsets)
        t2 = time.perf_counter()
        prog.cost.evaluator().UpdateCoefficients(H, g, 0.0, True)
        result = self._solver.Solve(prog.prog, None, self._options)
        times.update(condense_ms=(t2 - t1) * 1e3, solve_ms=(time.perf_counter() - t2) * 1e3)
        if not result.is_success():
            return MpcSolution(forces.reshape(n, 4, 3), x_pred, "solve_failed", model, times)
        U = result.GetSolution(prog.u)
        if not np.isfinite(U).all():
            return MpcSolution(forces.reshape(n, 4, 3), x_pred, "non_finite_solution", model, times)
        forces[prog.kept] = U
        pred = mk.predict(Su, free, U)
        x_pred = np.vstack([pred, np.repeat(pred[-1:], n - m, axis=0)])
        return MpcSolution(forces.reshape(n, 4, 3), x_pred, None, model, times)


def select_output(solution: MpcSolution, memory: np.ndarray, contact_now: np.ndarray,
                  mass_now: float) -> tuple[np.ndarray, np.ndarray, int]:
    """The block's output after a tick, with the fallback of issue #9.

    memory (MEMORY_SIZE: MEM_FORCES, MEM_HAVE_GOOD, MEM_FAILED): last good first-step forces, 1 if
    there are any, failed ticks in a row. A good solution is passed on (status 1). After a failure:
    the last good forces for one more MPC period (the first failed tick), then weight-carrying stance
    forces (`stance_forces` over contact_now with mass_now); status 0 either way. Returns (mpc_forces
    (OUT_FORCES, OUT_STATUS), new memory, fault code: 0 ok, else 1 + index into FAULT_CAUSES).
    Nothing non-finite is ever returned.
    """
    memory = memory.copy()
    if solution.ok:
        first = solution.forces[0].ravel()
        memory[MEM_FORCES], memory[MEM_HAVE_GOOD], memory[MEM_FAILED] = first, 1.0, 0.0
        return np.append(first, 1.0), memory, 0
    memory[MEM_FAILED] += 1.0
    if memory[MEM_HAVE_GOOD] > 0.5 and memory[MEM_FAILED] <= 1.0 and np.isfinite(memory[MEM_FORCES]).all():
        held = memory[MEM_FORCES]
    else:
        contact = contact_now if np.isfinite(contact_now).all() else np.ones(4)
        held = stance_forces(contact, mass_now).ravel()
    return np.append(held, 0.0), memory, 1 + FAULT_CAUSES.index(solution.cause)
